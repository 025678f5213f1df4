//! RealSense recordings in ROS1 bag format (SDK ≤ 2.57) as a [`Source`].
//!
//! Layout (device 0): `/device_0/sensor_N/<Stream>_<i>/info` (StreamInfo: fps, encoding),
//! `…/info/camera_info` (CameraInfo: K, D, distortion model name), `…/tf/<group>` (Transform
//! from the group's reference to the stream), `/device_0/sensor_N/option/Depth_Units/value`
//! (float32 metres per unit), `…/image/data` (Image with the SDK's 4-byte trailer),
//! `/device_0/sensor_N/Accel_0/imu/data` and `Gyro_0` (Imu).
//!
//! Opening makes a short first pass that reads the static topics (all written at 1 ns, before
//! the first frame) and stops at the first image of each stream; the frame pass then reopens
//! the file and streams chunks one at a time through the [`Pairer`]. Frame timestamps are the
//! header stamps with the SDK's formula (see [`rosmsg::Header::timestamp_ms`]); the bag's own
//! record times (wall clock) are ignored. Frame numbers are `header.seq`, per stream.
//!
//! The extrinsic depth → colour is derived from the two `tf` transforms exactly as the SDK's
//! playback device does (`inverse(relative(colour, depth))`, see [`Extrinsics::relative`]), so
//! it matches pyrealsense2 bit for bit (the naive `relative(depth, colour)` differs in the last
//! bit of the translation for rotated cameras).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use super::assembly::{self, FrameAssembly, MessagePump};
use super::damage::{DamageLocation, DamagedRange};
use super::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use super::pairing::{Pairer, PairingStats, Pending};
use super::pixels::{self, ColorEncoding};
use super::rosbag1::{BagDamage, BagError, BagReader, MessageRef};
use super::rosmsg::{self, CameraInfo, StreamInfo};
use super::{Source, SourceError};
use crate::camera::{DistortionModel, Extrinsics, Intrinsics};

/// A stream as named in topics: sensor index, stream type name, stream index.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct StreamId {
    /// `sensor_N`.
    pub sensor: u32,
    /// `Depth`, `Color`, `Infrared`, `Accel`, `Gyro`, …
    pub kind: String,
    /// `_<i>` suffix.
    pub index: u32,
}

impl std::fmt::Display for StreamId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}_{} (sensor {})", self.kind, self.index, self.sensor)
    }
}

/// What a topic carries.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Topic {
    /// `/file_version`.
    FileVersion,
    /// `/device_0/info`.
    DeviceInfo,
    /// `/device_0/sensor_N/info`.
    SensorInfo(u32),
    /// `/device_0/sensor_N/option/<name>/value`.
    SensorOption(u32, String),
    /// `…/<Stream>_<i>/info`.
    StreamInfo(StreamId),
    /// `…/<Stream>_<i>/info/camera_info`.
    CameraInfo(StreamId),
    /// `…/<Stream>_<i>/tf/<group>`.
    Tf(StreamId, u32),
    /// `…/<Stream>_<i>/image/data`.
    ImageData(StreamId),
    /// `…/<Stream>_<i>/imu/data`.
    ImuData(StreamId),
    /// Anything else.
    Other,
}

fn split_suffix(s: &str, prefix_sep: char) -> Option<(&str, u32)> {
    let (a, b) = s.rsplit_once(prefix_sep)?;
    Some((a, b.parse().ok()?))
}

/// Classifies a RealSense topic name.
pub fn classify(topic: &str) -> Topic {
    let parts: Vec<&str> = topic.trim_start_matches('/').split('/').collect();
    match parts.as_slice() {
        ["file_version"] => Topic::FileVersion,
        [dev, "info"] if dev.starts_with("device_") => Topic::DeviceInfo,
        [_, sensor, rest @ ..] => {
            let Some(("sensor", s)) = split_suffix(sensor, '_') else {
                return Topic::Other;
            };
            match rest {
                ["info"] => Topic::SensorInfo(s),
                ["option", name, "value"] => Topic::SensorOption(s, (*name).to_string()),
                [stream, tail @ ..] => {
                    let Some((kind, index)) = split_suffix(stream, '_') else {
                        return Topic::Other;
                    };
                    let id = StreamId {
                        sensor: s,
                        kind: kind.to_string(),
                        index,
                    };
                    match tail {
                        ["info"] => Topic::StreamInfo(id),
                        ["info", "camera_info"] => Topic::CameraInfo(id),
                        ["tf", g] => g.parse().map_or(Topic::Other, |g| Topic::Tf(id, g)),
                        ["image", "data"] => Topic::ImageData(id),
                        ["imu", "data"] => Topic::ImuData(id),
                        _ => Topic::Other,
                    }
                }
                _ => Topic::Other,
            }
        }
        _ => Topic::Other,
    }
}

/// Static description of one stream, read from the recording.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StreamMeta {
    /// Nominal frame rate.
    pub fps: u32,
    /// Encoding as recorded (`mono16`, `rgb8`, `MOTION_XYZ32F`, …).
    pub encoding: String,
    /// Camera info, for video streams.
    #[serde(skip)]
    pub camera_info: Option<CameraInfo>,
    /// Intrinsics derived from the camera info.
    pub intrinsics: Option<Intrinsics>,
    /// `(group, reference → stream)` extrinsic from `tf/<group>`.
    pub tf: Option<(u32, Extrinsics)>,
}

/// Everything static a RealSense bag declares.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BagMetadata {
    /// `/file_version`.
    pub file_version: Option<u32>,
    /// `/device_0/info` key/value pairs (name, serial number, firmware …).
    pub device_info: Vec<(String, String)>,
    /// Sensor names by index.
    pub sensor_names: BTreeMap<u32, String>,
    /// Option values by sensor index and option name.
    pub options: BTreeMap<u32, BTreeMap<String, f32>>,
    /// Streams.
    pub streams: BTreeMap<StreamId, StreamMeta>,
}

impl BagMetadata {
    /// The first stream of the given type (`Depth`, `Color`, …).
    pub fn stream(&self, kind: &str) -> Option<(&StreamId, &StreamMeta)> {
        self.streams.iter().find(|(id, _)| id.kind == kind)
    }

    /// `Depth_Units` of the depth sensor, if recorded.
    pub fn depth_units(&self) -> Option<f32> {
        let (id, _) = self.stream("Depth")?;
        self.options.get(&id.sensor)?.get("Depth_Units").copied()
    }

    fn absorb(&mut self, topic: &Topic, data: &[u8]) -> Result<(), rosmsg::MsgError> {
        match topic {
            Topic::FileVersion => {
                self.file_version = Some(rosmsg::Cursor::new(data).u32("file_version")?);
            }
            Topic::DeviceInfo => self.device_info.push(rosmsg::read_key_value(data)?),
            Topic::SensorInfo(s) => {
                let (k, v) = rosmsg::read_key_value(data)?;
                if k == "Name" {
                    self.sensor_names.insert(*s, v);
                }
            }
            Topic::SensorOption(s, name) => {
                let v = rosmsg::Cursor::new(data).f32("option value")?;
                self.options.entry(*s).or_default().insert(name.clone(), v);
            }
            Topic::StreamInfo(id) => {
                let si = StreamInfo::read(data)?;
                let m = self.streams.entry(id.clone()).or_default();
                m.fps = si.fps;
                m.encoding = si.encoding;
            }
            Topic::CameraInfo(id) => {
                let ci = CameraInfo::read(data)?;
                let m = self.streams.entry(id.clone()).or_default();
                m.intrinsics = Some(intrinsics_from_camera_info(&ci)?);
                m.camera_info = Some(ci);
            }
            Topic::Tf(id, g) => {
                let (t, q) = rosmsg::read_transform(data)?;
                self.streams.entry(id.clone()).or_default().tf =
                    Some((*g, Extrinsics::from_ros_transform(t, q)));
            }
            _ => {}
        }
        Ok(())
    }
}

/// Intrinsics from a camera-info message (`f64` values holding the SDK's `f32`s).
pub(crate) fn intrinsics_from_camera_info(ci: &CameraInfo) -> Result<Intrinsics, rosmsg::MsgError> {
    let model = DistortionModel::parse(&ci.distortion_model)
        .map_err(|e| rosmsg::MsgError(e.to_string()))?;
    let mut coeffs = [0f32; 5];
    for (c, d) in coeffs.iter_mut().zip(&ci.d) {
        *c = *d as f32;
    }
    Ok(Intrinsics {
        width: ci.width,
        height: ci.height,
        fx: ci.k[0] as f32,
        fy: ci.k[4] as f32,
        ppx: ci.k[2] as f32,
        ppy: ci.k[5] as f32,
        model,
        coeffs,
    })
}

fn msg_err(path: &Path, m: &MessageRef<'_>, e: impl std::fmt::Display) -> SourceError {
    SourceError::Message {
        path: path.to_path_buf(),
        topic: m
            .connection
            .map_or_else(|| format!("connection {}", m.conn), |c| c.topic.clone()),
        reason: e.to_string(),
    }
}

/// Reads the static topics up to the first image of every video stream.
pub fn read_metadata(path: &Path) -> Result<BagMetadata, SourceError> {
    read_metadata_past_damage(path).map(|(meta, _)| meta)
}

/// The damage [`read_metadata_past_damage`] read past.
#[derive(Debug, Clone, Default)]
pub struct StaticDamage {
    /// Damaged records (the frame pass meets them again).
    pub records: Vec<BagDamage>,
    /// Static messages that do not decode, left out of the description, and notes of the
    /// ones taken from a damaged chunk.
    pub messages: Vec<BagDamage>,
}

/// Whether a static message read from a damaged chunk holds values a recording can have: it
/// decodes, and its rates, sizes, focal lengths, principal point, distortion, translation and
/// rotation (a unit quaternion) are in range. A message that fails is left out.
fn plausible_static(topic: &Topic, data: &[u8]) -> bool {
    let finite_in = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
    match topic {
        Topic::FileVersion => rosmsg::Cursor::new(data).u32("file_version").is_ok(),
        Topic::DeviceInfo | Topic::SensorInfo(_) => rosmsg::read_key_value(data)
            .is_ok_and(|(k, v)| !k.is_empty() && (k + &v).chars().all(|c| !c.is_control())),
        Topic::SensorOption(..) => rosmsg::Cursor::new(data)
            .f32("option value")
            .is_ok_and(|v| v.is_finite()),
        Topic::StreamInfo(_) => StreamInfo::read(data).is_ok_and(|si| {
            (1..=1000).contains(&si.fps)
                && !si.encoding.is_empty()
                && si.encoding.chars().all(|c| c.is_ascii_graphic())
        }),
        Topic::CameraInfo(_) => CameraInfo::read(data)
            .ok()
            .and_then(|ci| intrinsics_from_camera_info(&ci).ok())
            .is_some_and(|k| {
                let (w, h) = (f64::from(k.width), f64::from(k.height));
                (1.0..=16384.0).contains(&w)
                    && (1.0..=16384.0).contains(&h)
                    && finite_in(k.fx.into(), 1.0, 1e5)
                    && finite_in(k.fy.into(), 1.0, 1e5)
                    && finite_in(k.ppx.into(), 0.0, w)
                    && finite_in(k.ppy.into(), 0.0, h)
                    && k.coeffs.iter().all(|&c| finite_in(c.into(), -100.0, 100.0))
            }),
        Topic::Tf(..) => rosmsg::read_transform(data).is_ok_and(|(t, q)| {
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            t.iter().all(|&v| finite_in(v, -10.0, 10.0)) && (norm - 1.0).abs() < 1e-4
        }),
        _ => true,
    }
}

impl StaticDamage {
    /// The first damage of either kind.
    pub fn first(&self) -> Option<&BagDamage> {
        self.records.first().or(self.messages.first())
    }
}

/// [`read_metadata`], and the damage read past on the way.
pub fn read_metadata_past_damage(path: &Path) -> Result<(BagMetadata, StaticDamage), SourceError> {
    let mut reader = BagReader::open(path)?;
    // The description exists once: what decodes of a damaged chunk holding it is checked
    // and used (its frames are lost all the same).
    reader.salvage();
    let mut meta = BagMetadata::default();
    let mut topics: HashMap<u32, Topic> = HashMap::new();
    let mut seen_images: HashMap<StreamId, u32> = HashMap::new();
    let mut damage = StaticDamage::default();
    let mut salvaged: Option<(u64, u64, Vec<String>)> = None;
    loop {
        let next = reader.next_message().map(|m| m.is_some());
        damage.records.extend(reader.take_damage());
        match next {
            Ok(true) => {}
            Ok(false) => break,
            // Damage after the header: use what was read; the frame pass reports the error.
            Err(e) if !meta.streams.is_empty() => {
                tracing::warn!("{e}");
                break;
            }
            Err(e) => return Err(e.into()),
        }
        let Some(m) = reader.current() else { break };
        let topic = topics
            .entry(m.conn)
            .or_insert_with(|| m.connection.map_or(Topic::Other, |c| classify(&c.topic)));
        if let Topic::ImageData(id) = topic {
            *seen_images.entry(id.clone()).or_insert(0) += 1;
            // The SDK writes each stream's tf right after its first frame: stop once every
            // video stream has an image and a tf, or after a few frames if a tf never comes.
            let video: Vec<_> = meta
                .streams
                .iter()
                .filter(|(_, s)| s.camera_info.is_some())
                .collect();
            let count = |id: &StreamId| seen_images.get(id).copied().unwrap_or(0);
            let complete = video.iter().all(|(id, s)| s.tf.is_some() && count(id) >= 1);
            let hopeless = video.iter().all(|(id, _)| count(id) >= 3);
            if !video.is_empty() && (complete || hopeless) {
                break;
            }
            continue;
        }
        if reader.current_is_salvaged() {
            let (start, end) = reader.message_range();
            let topic_name = m
                .connection
                .map_or_else(|| format!("connection {}", m.conn), |c| c.topic.clone());
            if matches!(topic, Topic::Other) || !plausible_static(topic, m.data) {
                continue;
            }
            let s = salvaged.get_or_insert((start, end, Vec::new()));
            s.2.push(topic_name);
        }
        if let Err(e) = meta.absorb(topic, m.data) {
            // A damaged static message is left out; what it described may be missing.
            let (start, end) = reader.message_range();
            damage.messages.push(BagDamage {
                start,
                end,
                what: msg_err(path, &m, e).to_string(),
                messages: Default::default(),
            });
        }
    }
    if let Some((start, end, topics)) = salvaged {
        damage.messages.push(BagDamage {
            start,
            end,
            what: format!(
                "the recording's description was read from damaged data ({} messages: {}); \
                 its values were checked for range only",
                topics.len(),
                topics.join(", ")
            ),
            messages: Default::default(),
        });
    }
    Ok((meta, damage))
}

/// An error from the static description of a recording whose description was damaged: it
/// names the damage, which is the likelier cause.
fn described_by_damage(path: &Path, damage: &StaticDamage, e: SourceError) -> SourceError {
    match damage.first() {
        Some(d) => SourceError::Bag(BagError::Corrupt {
            path: path.to_path_buf(),
            offset: d.start,
            what: format!(
                "{} (the recording's description is damaged, and without it: {e})",
                d.what
            ),
        }),
        None => e,
    }
}

/// What the frame pass does with a connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Color,
    Depth,
    Accel,
    Gyro,
    Ignore,
}

/// A RealSense ROS1 bag as a stream of paired frames.
pub struct RealSenseBag {
    path: PathBuf,
    reader: BagReader,
    meta: BagMetadata,
    color_id: StreamId,
    depth_id: StreamId,
    depth_units: f32,
    roles: HashMap<u32, Role>,
    frames: FrameAssembly,
}

impl std::fmt::Debug for RealSenseBag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RealSenseBag")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl RealSenseBag {
    /// Opens a recording: reads its static description and prepares the frame pass.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let (meta, damage) = read_metadata_past_damage(path)?;
        let mut bag =
            Self::with_metadata(path, meta).map_err(|e| described_by_damage(path, &damage, e))?;
        // Static messages the frame pass does not decode again.
        for d in damage.messages {
            let location = DamageLocation::Bytes {
                start: d.start,
                end: d.end,
            };
            bag.frames.damaged(location, d.what, [None, None]);
        }
        Ok(bag)
    }

    fn with_metadata(path: &Path, meta: BagMetadata) -> Result<Self, SourceError> {
        let p = || path.to_path_buf();
        let missing = |stream: &'static str, meta: &BagMetadata| SourceError::MissingStream {
            path: p(),
            stream,
            found: meta
                .streams
                .keys()
                .map(|k| format!("{}_{}", k.kind, k.index))
                .collect::<Vec<_>>()
                .join(", "),
        };
        let (depth_id, depth) = meta
            .stream("Depth")
            .ok_or_else(|| missing("depth", &meta))?;
        let (color_id, color) = meta
            .stream("Color")
            .ok_or_else(|| missing("colour", &meta))?;
        let calib_err = |what: String| SourceError::Calibration { path: p(), what };
        let depth_intr = depth
            .intrinsics
            .ok_or_else(|| calib_err("depth stream has no camera_info".into()))?;
        let color_intr = color
            .intrinsics
            .ok_or_else(|| calib_err("colour stream has no camera_info".into()))?;
        ColorEncoding::parse(&color.encoding).ok_or_else(|| SourceError::UnknownEncoding {
            path: p(),
            stream: "colour".into(),
            encoding: color.encoding.clone(),
        })?;
        if !pixels::is_depth_encoding(&depth.encoding) {
            return Err(SourceError::UnknownEncoding {
                path: p(),
                stream: "depth".into(),
                encoding: depth.encoding.clone(),
            });
        }
        let depth_to_color = depth_to_color_from_tf(depth.tf, color.tf).map_err(calib_err)?;
        let depth_units = match meta.depth_units() {
            Some(u) if u > 0.0 => u,
            _ => {
                tracing::warn!(
                    "{}: no Depth_Units option; using per-frame trailer or 0.001",
                    path.display()
                );
                0.0
            }
        };
        let pairer = Pairer::new(Pairer::<(), ()>::tolerance_for_fps(color.fps, depth.fps));
        let calibration = Arc::new(Calibration {
            color: color_intr,
            depth: depth_intr,
            depth_to_color,
            depth_aligned_to_color: false,
        });
        let (color_id, depth_id) = (color_id.clone(), depth_id.clone());
        let fps = (color.fps, depth.fps);
        Ok(Self {
            path: p(),
            reader: BagReader::open(path)?,
            meta,
            color_id,
            depth_id,
            depth_units,
            roles: HashMap::new(),
            frames: FrameAssembly::new(pairer, calibration, path, fps),
        })
    }

    /// The static description read at open.
    pub fn metadata(&self) -> &BagMetadata {
        &self.meta
    }

    /// The role of a connection (cached).
    fn role(&mut self, conn: u32) -> Role {
        if let Some(r) = self.roles.get(&conn) {
            return *r;
        }
        // A connection not declared yet (damage cost its record) is not cached.
        let Some(c) = self.reader.connection(conn) else {
            return Role::Ignore;
        };
        let r = match classify(&c.topic) {
            Topic::ImageData(id) if id == self.color_id => Role::Color,
            Topic::ImageData(id) if id == self.depth_id => Role::Depth,
            Topic::ImuData(id) if id.kind == "Accel" => Role::Accel,
            Topic::ImuData(id) if id.kind == "Gyro" => Role::Gyro,
            _ => Role::Ignore,
        };
        self.roles.insert(conn, r);
        r
    }

    /// Hands the damage the container read past to the frame assembly, with the colour and
    /// depth frames the bag's index says it held.
    fn forward_damage(&mut self) {
        for d in self.reader.take_damage() {
            let counts = if d.messages.is_empty() {
                [None, None]
            } else {
                let mut c = [0u64; 2];
                for (&conn, &n) in &d.messages {
                    match self.role(conn) {
                        Role::Color => c[0] += n,
                        Role::Depth => c[1] += n,
                        _ => {}
                    }
                }
                [Some(c[0]), Some(c[1])]
            };
            let location = DamageLocation::Bytes {
                start: d.start,
                end: d.end,
            };
            self.frames.damaged(location, d.what, counts);
        }
    }

    /// Reads one message and feeds it to the frame assembly; `Ok(false)` at the end of the
    /// file. A message that does not decode is damage: it costs its frame, not the run.
    fn read_message(&mut self) -> Result<bool, SourceError> {
        let next = self.reader.next_message().map(|m| m.map(|m| m.conn));
        self.forward_damage();
        let Some(conn) = next? else {
            return Ok(false);
        };
        let role = self.role(conn);
        if let Err(e) = self.absorb_message(role) {
            let (start, end) = self.reader.message_range();
            self.frames.damaged(
                DamageLocation::Bytes { start, end },
                e.to_string(),
                [None, None],
            );
        }
        Ok(true)
    }

    /// Decodes the current message into the frame assembly.
    fn absorb_message(&mut self, role: Role) -> Result<(), SourceError> {
        let Some(m) = self.reader.current() else {
            return Ok(());
        };
        let path = &self.path;
        match role {
            Role::Ignore => {}
            Role::Color | Role::Depth => {
                let img = rosmsg::Image::read(m.data).map_err(|e| msg_err(path, &m, e))?;
                let t = img.header.timestamp_ms();
                let frame_number = u64::from(img.header.seq);
                if role == Role::Color {
                    let enc = ColorEncoding::parse(&img.encoding).ok_or_else(|| {
                        SourceError::UnknownEncoding {
                            path: path.clone(),
                            stream: "colour".into(),
                            encoding: img.encoding.clone(),
                        }
                    })?;
                    let rgb = if self.frames.wants_pixels() {
                        pixels::to_rgb(enc, img.data, img.width, img.height, img.step)
                            .map_err(|e| msg_err(path, &m, e))?
                    } else {
                        RgbImage::without_pixels(img.width, img.height)
                    };
                    self.frames.push_color(Pending {
                        t,
                        frame_number,
                        item: rgb,
                    });
                } else {
                    if !pixels::is_depth_encoding(&img.encoding) {
                        return Err(SourceError::UnknownEncoding {
                            path: path.clone(),
                            stream: "depth".into(),
                            encoding: img.encoding.clone(),
                        });
                    }
                    let data = if self.frames.wants_pixels() {
                        pixels::to_depth(
                            img.data,
                            img.width,
                            img.height,
                            img.step,
                            img.is_bigendian != 0,
                        )
                        .map_err(|e| msg_err(path, &m, e))?
                    } else {
                        Vec::new()
                    };
                    let scale = match img.trailer_depth_units {
                        Some(u) if u > 0.0 => u,
                        _ if self.depth_units > 0.0 => self.depth_units,
                        _ => 0.001,
                    };
                    self.frames.push_depth(Pending {
                        t,
                        frame_number,
                        item: DepthImage {
                            width: img.width,
                            height: img.height,
                            data,
                            scale,
                        },
                    });
                }
            }
            Role::Accel | Role::Gyro => {
                let imu = rosmsg::Imu::read(m.data).map_err(|e| msg_err(path, &m, e))?;
                let v = if role == Role::Accel {
                    imu.linear_acceleration
                } else {
                    imu.angular_velocity
                };
                let s = ImuSample {
                    timestamp_ms: imu.header.timestamp_ms(),
                    frame_number: u64::from(imu.header.seq),
                    xyz: v.map(|x| x as f32),
                };
                if role == Role::Accel {
                    self.frames.accel.push_back(s);
                } else {
                    self.frames.gyro.push_back(s);
                }
            }
        }
        Ok(())
    }
}

impl MessagePump for RealSenseBag {
    fn assembly(&mut self) -> &mut FrameAssembly {
        &mut self.frames
    }

    fn pump(&mut self) -> Result<bool, SourceError> {
        self.read_message()
    }
}

impl Source for RealSenseBag {
    fn hash_input(&mut self) -> bool {
        match self.reader.hash_input() {
            Ok(()) => true,
            Err(e) => {
                tracing::warn!("cannot hash {} while reading it: {e}", self.path.display());
                false
            }
        }
    }

    fn input_sha256(&mut self) -> Option<std::io::Result<String>> {
        self.reader.finish_hash()
    }

    fn damage(&self) -> Vec<DamagedRange> {
        self.frames.damage().to_vec()
    }

    fn next_frame(&mut self) -> Result<Option<RgbdFrame>, SourceError> {
        assembly::next_frame(self)
    }

    fn calibration(&self) -> &Arc<Calibration> {
        self.frames.calibration()
    }

    fn stats(&self) -> PairingStats {
        self.frames.stats()
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn format_name(&self) -> &'static str {
        "RealSense ROS1 bag"
    }

    fn decode_only(&mut self, range: std::ops::Range<u64>) {
        self.frames.decode_only(range);
    }

    fn progress(&self) -> Option<f64> {
        let len = self.reader.file_len();
        (len > 0).then(|| (self.reader.position() as f64 / len as f64).clamp(0.0, 1.0))
    }
}

/// The depth→colour extrinsic from the two streams' `tf` registrations (group, transform).
///
/// The SDK's playback registers both directions of every stream pair in its extrinsics graph;
/// the colour→depth registration comes last and its inverse is what
/// `depth.get_extrinsics_to(color)` returns (bit-identical to it).
pub(crate) fn depth_to_color_from_tf(
    depth: Option<(u32, Extrinsics)>,
    color: Option<(u32, Extrinsics)>,
) -> Result<Extrinsics, String> {
    match (depth, color) {
        (Some((gd, td)), Some((gc, tc))) if gd == gc => {
            Ok(Extrinsics::relative(&tc, &td).inverse())
        }
        (Some((gd, _)), Some((gc, _))) => Err(format!(
            "depth and colour extrinsics belong to different groups ({gd} vs {gc})"
        )),
        _ => Err("depth or colour stream has no tf extrinsic".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_realsense_topics() {
        let d = StreamId {
            sensor: 0,
            kind: "Depth".into(),
            index: 0,
        };
        assert_eq!(classify("/file_version"), Topic::FileVersion);
        assert_eq!(classify("/device_0/info"), Topic::DeviceInfo);
        assert_eq!(classify("/device_0/sensor_0/info"), Topic::SensorInfo(0));
        assert_eq!(
            classify("/device_0/sensor_0/option/Depth_Units/value"),
            Topic::SensorOption(0, "Depth_Units".into())
        );
        assert_eq!(
            classify("/device_0/sensor_0/Depth_0/info"),
            Topic::StreamInfo(d.clone())
        );
        assert_eq!(
            classify("/device_0/sensor_0/Depth_0/info/camera_info"),
            Topic::CameraInfo(d.clone())
        );
        assert_eq!(
            classify("/device_0/sensor_0/Depth_0/tf/1"),
            Topic::Tf(d.clone(), 1)
        );
        assert_eq!(
            classify("/device_0/sensor_0/Depth_0/image/data"),
            Topic::ImageData(d)
        );
        assert_eq!(
            classify("/device_0/sensor_0/Depth_0/image/metadata"),
            Topic::Other
        );
        assert!(
            matches!(classify("/device_0/sensor_2/Accel_0/imu/data"), Topic::ImuData(ref s) if s.kind == "Accel")
        );
        assert_eq!(classify("/camera/color/image_raw"), Topic::Other);
    }
}
