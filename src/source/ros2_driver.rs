//! ROS 2 bags recorded from the realsense-ros driver (`ros2 bag record` of its topics), in
//! rosbag2 sqlite (`.db3`) or MCAP storage, as a [`Source`].
//!
//! Detection is by content ([`super::open`]): an MCAP file, or an sqlite rosbag2 database
//! without the SDK's `/device_0/…` layout ([`super::rosbag2`]), whose topics include a
//! `sensor_msgs/msg/Image` colour stream. Streams are found by message type and topic suffix,
//! so any namespace works (`/camera/…`, `/camera/camera/…`, `/<name>/…`):
//!
//! | suffix | type | use |
//! |---|---|---|
//! | `color/image_raw` | `sensor_msgs/msg/Image` | colour (rgb8, bgr8, rgba8, bgra8, yuv422_yuy2/yuyv, uyvy) |
//! | `aligned_depth_to_color/image_raw` | `Image` | depth already in colour pixels (preferred) |
//! | `depth/image_rect_raw`, `depth/image_raw` | `Image` | raw depth, aligned later by [`crate::camera::align`] |
//! | `…/camera_info` of each | `sensor_msgs/msg/CameraInfo` | intrinsics |
//! | `extrinsics/depth_to_color` | `realsense2_camera_msgs/msg/Extrinsics` | depth → colour, the SDK's values |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | depth → colour from the frame tree, when the above is absent |
//! | `accel/sample`, `gyro/sample`, `imu` | `sensor_msgs/msg/Imu` | motion samples |
//!
//! Assumptions, since a driver bag does not record them:
//! * Depth: `16UC1` / `mono16` values are the camera's raw Z16 units, which realsense-ros
//!   publishes unscaled; their scale is taken as 0.001 m (the D400 default `Depth_Units`).
//!   `32FC1` depth is metres and is stored as millimetres (rounded; 0 where not finite,
//!   not positive or beyond the 16-bit range).
//! * Distortion: realsense-ros writes `plumb_bob` with the SDK's five coefficients for every
//!   model except Kannala-Brandt (`equidistant`, four coefficients), so the SDK model is lost.
//!   RealSense colour sensors report Inverse Brown-Conrady and depth sensors Brown-Conrady, so
//!   `plumb_bob` maps to [`DistortionModel::InverseBrownConrady`] for colour (and aligned
//!   depth, which carries the colour intrinsics) and to [`DistortionModel::BrownConrady`] for
//!   depth; `rational_polynomial` maps to Brown-Conrady when k4..k6 are zero.
//! * Time: `header.stamp` gives the timestamp, `sec · 1000 + nanosec / 10⁶` ms (f64); ROS 2
//!   headers have no sequence number, so frame numbers count the frames of each stream from 0
//!   (pairing then reports no dropped frames). Pairing tolerance comes from the frame period
//!   of the first two colour and depth frames.
//!
//! Streaming: opening makes a short pass that stops once calibration and the first two frames
//! of each stream are known; the frame pass then streams from the start. sqlite rows are
//! fetched in batches in `id` (insertion) order, which walks the table b-tree front to back,
//! so a truncated database yields every row before the damage; MCAP is read with the
//! `mcap` crate's sans-io linear reader from the file (one chunk in memory), so a truncated
//! MCAP yields every complete chunk. The damage is then reported as an error after the frames.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rusqlite::Connection;

use super::assembly::{self, FrameAssembly, MessagePump};
use super::cdr::{self, CameraInfo, Image, Imu, TransformStamped};
use super::damage::{DamageLocation, DamagedRange, Stream};
use super::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use super::inspect::{CaptureInfo, DamageBook, StreamSummary};
use super::mcap_walk::{Item, McapWalker};
use super::pairing::{Pairer, PairingStats, Pending};
use super::pixels::{self, ColorEncoding};
use super::rosbag2;
use super::rows::{RowCursor, RowItem};
use super::{sniff, CaptureFormat, Source, SourceError};
use crate::camera::{DistortionModel, Extrinsics, Intrinsics};

/// Depth scale assumed for 16-bit depth (metres per unit; see the module docs).
pub const DEPTH_SCALE: f32 = 0.001;

/// What a realsense-ros topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DriverTopic {
    /// `…/color/image_raw`.
    ColorImage,
    /// `…/color/camera_info`.
    ColorInfo,
    /// `…/aligned_depth_to_color/image_raw`.
    AlignedDepthImage,
    /// `…/aligned_depth_to_color/camera_info`.
    AlignedDepthInfo,
    /// `…/depth/image_rect_raw` or `…/depth/image_raw`.
    DepthImage,
    /// `…/depth/camera_info`.
    DepthInfo,
    /// `…/extrinsics/depth_to_color`.
    DepthToColor,
    /// `/tf_static`.
    TfStatic,
    /// `…/accel/sample`.
    Accel,
    /// `…/gyro/sample`.
    Gyro,
    /// `…/imu` (united accel + gyro).
    Imu,
    /// Anything else.
    Other,
}

/// Classifies a topic by message type and name suffix; returns the role and the namespace
/// (the name without the suffix; empty for `/tf_static`).
pub fn classify(name: &str, msg_type: &str) -> (DriverTopic, String) {
    use DriverTopic as T;
    let table: &[(&str, &str, T)] = &[
        (
            "sensor_msgs/msg/Image",
            "/aligned_depth_to_color/image_raw",
            T::AlignedDepthImage,
        ),
        ("sensor_msgs/msg/Image", "/color/image_raw", T::ColorImage),
        (
            "sensor_msgs/msg/Image",
            "/color/image_rect_raw",
            T::ColorImage,
        ),
        (
            "sensor_msgs/msg/Image",
            "/depth/image_rect_raw",
            T::DepthImage,
        ),
        ("sensor_msgs/msg/Image", "/depth/image_raw", T::DepthImage),
        (
            "sensor_msgs/msg/CameraInfo",
            "/aligned_depth_to_color/camera_info",
            T::AlignedDepthInfo,
        ),
        (
            "sensor_msgs/msg/CameraInfo",
            "/color/camera_info",
            T::ColorInfo,
        ),
        (
            "sensor_msgs/msg/CameraInfo",
            "/depth/camera_info",
            T::DepthInfo,
        ),
        (
            "realsense2_camera_msgs/msg/Extrinsics",
            "/extrinsics/depth_to_color",
            T::DepthToColor,
        ),
        ("sensor_msgs/msg/Imu", "/accel/sample", T::Accel),
        ("sensor_msgs/msg/Imu", "/gyro/sample", T::Gyro),
        ("sensor_msgs/msg/Imu", "/imu", T::Imu),
    ];
    let name = name.trim_end_matches('/');
    if msg_type == "tf2_msgs/msg/TFMessage" && name == "/tf_static" {
        return (T::TfStatic, String::new());
    }
    for (ty, suffix, role) in table {
        if msg_type == *ty {
            if let Some(ns) = name.strip_suffix(suffix) {
                return (*role, ns.to_string());
            }
        }
    }
    (T::Other, String::new())
}

/// A topic of the bag.
#[derive(Debug, Clone)]
struct TopicEntry {
    name: String,
    role: DriverTopic,
    namespace: String,
}

/// Whether an sqlite rosbag2 database holds realsense-ros topics rather than the SDK layout.
pub fn is_driver_db3(path: &Path) -> Result<bool, SourceError> {
    let (_, topics) = rosbag2::open_db(path)?;
    let sdk = topics.iter().any(|t| t.topic != rosbag2::Db3Topic::Other);
    Ok(!sdk
        && topics
            .iter()
            .any(|t| classify(&t.name, &t.kind).0 != DriverTopic::Other))
}

fn msg_err(path: &Path, topic: &str, reason: impl std::fmt::Display) -> SourceError {
    SourceError::Message {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        reason: reason.to_string(),
    }
}

/// sqlite messages in `id` order, in batches, past damaged pages.
struct SqliteMessages {
    conn: Connection,
    /// `topics.id` → index into the topic list, for the wanted topics.
    ids: HashMap<i64, usize>,
    rows: RowCursor,
    batch: VecDeque<RowItem>,
    /// The error that ends a truncated file's rows; reported once the batch is consumed.
    pending: Option<SourceError>,
    /// A truncated file: reported after the last row read.
    damage: Option<rosbag2::Damage>,
    /// The id of the last row handed out.
    last_id: i64,
}

/// MCAP records read front to back, past damage.
struct McapMessages {
    walker: McapWalker,
    /// Channel id → index into the topic list.
    channels: HashMap<u16, usize>,
}

enum Container {
    Sqlite(SqliteMessages),
    Mcap(McapMessages),
}

/// A message stream over either storage, with the topic list (which grows while an MCAP file
/// is read, as channels appear).
struct Messages {
    path: PathBuf,
    topics: Vec<TopicEntry>,
    /// Roles whose messages are returned; others are skipped without copying.
    wanted: Vec<DriverTopic>,
    container: Container,
    /// Damage read past, not yet taken.
    damage: Vec<Met>,
}

/// Damage a container read past: where, what was wrong, and the messages of each topic
/// (role and namespace) that a lost MCAP chunk held, from its message index records.
struct Met {
    location: DamageLocation,
    what: String,
    held: Vec<(DriverTopic, String, u64)>,
}

impl Met {
    fn new(location: DamageLocation, what: String) -> Self {
        Met {
            location,
            what,
            held: Vec::new(),
        }
    }

    /// The colour and depth images of the camera in `namespace` it held (depth being
    /// `depth_role`), when the container says.
    fn counts(&self, depth_role: DriverTopic, namespace: &str) -> [Option<u64>; 2] {
        if self.held.is_empty() {
            return [None, None];
        }
        let count = |role: DriverTopic| {
            self.held
                .iter()
                .filter(|(r, ns, _)| *r == role && ns == namespace)
                .map(|(_, _, n)| n)
                .sum::<u64>()
        };
        [
            Some(count(DriverTopic::ColorImage)),
            Some(count(depth_role)),
        ]
    }
}

impl Messages {
    fn open(path: &Path, wanted: &[DriverTopic]) -> Result<Self, SourceError> {
        let container;
        let mut topics = Vec::new();
        match sniff(path)? {
            CaptureFormat::Sqlite => {
                let (conn, rows) = rosbag2::open_db(path)?;
                let mut ids = HashMap::new();
                for t in rows {
                    let (role, namespace) = classify(&t.name, &t.kind);
                    ids.insert(t.id, topics.len());
                    topics.push(TopicEntry {
                        name: t.name,
                        role,
                        namespace,
                    });
                }
                ids.retain(|_, i| wanted.contains(&topics[*i].role));
                let list: Vec<String> = ids.keys().map(i64::to_string).collect();
                let damage = if rosbag2::is_damaged(&conn) {
                    rosbag2::detect_damage(path)?
                } else {
                    None
                };
                // Id (insertion) order streams the table b-tree front to back; every row is
                // checked, so damage shows up instead of missing rows.
                let rows = RowCursor::by_id(&conn, &list.join(","), damage.as_ref());
                container = Container::Sqlite(SqliteMessages {
                    conn,
                    ids,
                    rows,
                    batch: VecDeque::new(),
                    pending: None,
                    damage,
                    last_id: i64::MIN,
                });
            }
            CaptureFormat::Mcap => {
                container = Container::Mcap(McapMessages {
                    walker: McapWalker::open(path)?,
                    channels: HashMap::new(),
                });
            }
            other => {
                return Err(SourceError::UnknownFormat {
                    path: path.to_path_buf(),
                    what: format!("{other:?} is not a rosbag2 storage"),
                })
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            topics,
            wanted: wanted.to_vec(),
            container,
            damage: Vec::new(),
        })
    }

    /// The damage read past since the last call.
    fn take_damage(&mut self) -> Vec<Met> {
        std::mem::take(&mut self.damage)
    }

    /// Where the last message returned was stored.
    fn message_location(&self) -> DamageLocation {
        match &self.container {
            Container::Sqlite(s) => DamageLocation::Rows {
                first: s.last_id,
                last: s.last_id,
            },
            Container::Mcap(m) => {
                let (start, end) = m.walker.message_range();
                DamageLocation::Bytes { start, end }
            }
        }
    }

    /// The next wanted message as (topic index, payload); `Ok(None)` at the end. Damage is
    /// read past ([`Messages::take_damage`]); after an error (truncation) the stream is
    /// finished.
    fn next(&mut self) -> Result<Option<(usize, Vec<u8>)>, SourceError> {
        let path = &self.path;
        match &mut self.container {
            Container::Sqlite(s) => loop {
                if s.batch.is_empty() && s.pending.is_none() {
                    match s.rows.next_batch(&s.conn, path) {
                        Ok(b) => s.batch.extend(b),
                        Err(e) => s.pending = Some(e),
                    }
                }
                match s.batch.pop_front() {
                    Some(RowItem::Row(r)) => {
                        s.last_id = r.id;
                        let Some(&i) = s.ids.get(&r.topic_id) else {
                            continue;
                        };
                        match r.data {
                            Some(data) => return Ok(Some((i, data))),
                            None => self.damage.push(Met::new(
                                DamageLocation::Rows {
                                    first: r.id,
                                    last: r.id,
                                },
                                msg_err(path, &self.topics[i].name, "message too large")
                                    .to_string(),
                            )),
                        }
                    }
                    Some(RowItem::Damaged { first, last, what }) => {
                        self.damage
                            .push(Met::new(DamageLocation::Rows { first, last }, what));
                    }
                    Some(RowItem::End(e)) => s.pending = Some(e),
                    None => {
                        return match (s.pending.take(), s.damage.take()) {
                            (Some(e), _) => Err(e),
                            (None, Some(d)) => Err(d.error(path)),
                            (None, None) => Ok(None),
                        }
                    }
                }
            },
            Container::Mcap(m) => {
                let r = m.next(path, &mut self.topics, &self.wanted);
                for d in m.walker.take_damage() {
                    let location = DamageLocation::Bytes {
                        start: d.start,
                        end: d.end,
                    };
                    let held = d
                        .messages
                        .iter()
                        .filter_map(|(&ch, &n)| {
                            let c = m.walker.channel_info(ch)?;
                            let (role, ns) = classify(&c.topic, &c.schema);
                            Some((role, ns, n))
                        })
                        .collect();
                    self.damage.push(Met {
                        location,
                        what: d.what,
                        held,
                    });
                }
                r
            }
        }
    }
}

impl McapMessages {
    fn next(
        &mut self,
        path: &Path,
        topics: &mut Vec<TopicEntry>,
        wanted: &[DriverTopic],
    ) -> Result<Option<(usize, Vec<u8>)>, SourceError> {
        loop {
            match self.walker.next_item()? {
                None => return Ok(None),
                Some(Item::Channel(ch)) => {
                    let (mut role, namespace) = classify(&ch.topic, &ch.schema);
                    if ch.message_encoding != "cdr" && role != DriverTopic::Other {
                        tracing::warn!(
                            "{}: {}: message encoding {:?} (only cdr is read); ignored",
                            path.display(),
                            ch.topic,
                            ch.message_encoding
                        );
                        role = DriverTopic::Other;
                    }
                    self.channels.insert(ch.id, topics.len());
                    topics.push(TopicEntry {
                        name: ch.topic,
                        role,
                        namespace,
                    });
                }
                Some(Item::Message(channel, data)) => {
                    // The walker hands out messages on declared channels only.
                    let Some(&i) = self.channels.get(&channel) else {
                        continue;
                    };
                    if wanted.contains(&topics[i].role) {
                        return Ok(Some((i, data)));
                    }
                }
            }
        }
    }
}

/// Milliseconds of a ROS 2 `header.stamp`.
pub fn stamp_ms(h: &cdr::Header) -> f64 {
    f64::from(h.sec) * 1000.0 + f64::from(h.nanosec) / 1e6
}

/// Intrinsics from a realsense-ros `CameraInfo` (see the module docs for the model mapping).
pub fn intrinsics_from_camera_info(ci: &CameraInfo, color: bool) -> Result<Intrinsics, String> {
    let d = |i: usize| ci.d.get(i).copied().unwrap_or(0.0) as f32;
    let model = match ci.distortion_model.to_ascii_lowercase().as_str() {
        "plumb_bob" | "" if color => DistortionModel::InverseBrownConrady,
        "plumb_bob" | "" => DistortionModel::BrownConrady,
        "rational_polynomial" => {
            if ci.d.iter().skip(5).any(|&v| v != 0.0) {
                return Err("rational_polynomial with non-zero k4..k6 is not supported".into());
            }
            DistortionModel::BrownConrady
        }
        "equidistant" => DistortionModel::KannalaBrandt4,
        other => DistortionModel::parse(other).map_err(|e| e.to_string())?,
    };
    let n = if model == DistortionModel::KannalaBrandt4 {
        4
    } else {
        5
    };
    let mut coeffs = [0f32; 5];
    for (i, c) in coeffs.iter_mut().enumerate().take(n) {
        *c = d(i);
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

/// The transform taking points of frame `from` to frame `to` through a static frame tree, in
/// `f64`, rounded to `f32` at the end; `None` unless both frames reach the same root.
pub fn extrinsic_from_tf(tf: &[TransformStamped], from: &str, to: &str) -> Option<Extrinsics> {
    let parent: HashMap<&str, (&str, Isometry3<f64>)> = tf
        .iter()
        .map(|t| {
            let [x, y, z, w] = t.rotation;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let tr = Translation3::new(t.translation[0], t.translation[1], t.translation[2]);
            (
                t.child_frame_id.trim_start_matches('/'),
                (
                    t.header.frame_id.trim_start_matches('/'),
                    Isometry3::from_parts(tr, q),
                ),
            )
        })
        .collect();
    // root ← frame, walking up (bounded, in case of a cycle).
    let to_root = |frame: &str| -> (String, Isometry3<f64>) {
        let mut f = frame.trim_start_matches('/');
        let mut acc = Isometry3::identity();
        for _ in 0..64 {
            match parent.get(f) {
                Some((p, iso)) => {
                    acc = iso * acc;
                    f = p;
                }
                None => break,
            }
        }
        (f.to_string(), acc)
    };
    let (root_a, root_from) = to_root(from);
    let (root_b, root_to) = to_root(to);
    if root_a != root_b {
        return None;
    }
    let m = (root_to.inverse() * root_from).to_homogeneous();
    let mut rotation = [0f32; 9];
    for j in 0..3 {
        for i in 0..3 {
            rotation[3 * j + i] = m[(i, j)] as f32;
        }
    }
    Some(Extrinsics {
        rotation,
        translation: [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32],
    })
}

/// First messages seen for one image stream.
#[derive(Debug, Default, Clone)]
struct FirstFrames {
    topic: Option<usize>,
    frame_id: String,
    encoding: String,
    stamps: Vec<f64>,
}

/// What the opening pass learns.
#[derive(Debug, Default)]
struct Survey {
    color: FirstFrames,
    aligned: FirstFrames,
    depth: FirstFrames,
    color_info: Option<CameraInfo>,
    aligned_info: Option<CameraInfo>,
    depth_info: Option<CameraInfo>,
    extrinsics: Option<([f64; 9], [f64; 3])>,
    tf: Vec<TransformStamped>,
}

fn period_fps(stamps: &[f64]) -> u32 {
    match stamps {
        [a, b, ..] if b > a => (1000.0 / (b - a)).round().clamp(1.0, 1000.0) as u32,
        _ => 0,
    }
}

/// Roles the opening pass reads.
const SURVEY_ROLES: &[DriverTopic] = &[
    DriverTopic::ColorImage,
    DriverTopic::ColorInfo,
    DriverTopic::AlignedDepthImage,
    DriverTopic::AlignedDepthInfo,
    DriverTopic::DepthImage,
    DriverTopic::DepthInfo,
    DriverTopic::DepthToColor,
    DriverTopic::TfStatic,
];

/// Everything needed to read frames, decided at open.
#[derive(Debug, Clone)]
struct Plan {
    namespace: String,
    /// The depth stream read: `AlignedDepthImage` or `DepthImage`.
    depth_role: DriverTopic,
    color_fps: u32,
    depth_fps: u32,
    calibration: Arc<Calibration>,
}

fn survey(path: &Path) -> Result<(Plan, Vec<String>, CaptureFormat), SourceError> {
    let format = sniff(path)?;
    let mut msgs = Messages::open(path, SURVEY_ROLES)?;
    let mut s = Survey::default();
    let mut namespace: Option<String> = None;
    let mut error = None;
    // The first damage read past, which a missing stream or calibration is blamed on.
    let mut damage: Option<String> = None;
    loop {
        let next = msgs.next();
        let met = msgs.take_damage();
        if let Some(d) = met.first() {
            damage.get_or_insert_with(|| format!("damaged data at {}: {}", d.location, d.what));
            // The frame period comes from two consecutive frames: not across the damage.
            for f in [&mut s.color, &mut s.aligned, &mut s.depth] {
                if f.stamps.len() == 1 {
                    f.stamps.clear();
                }
            }
        }
        let (i, data) = match next {
            Ok(Some(m)) => m,
            Ok(None) => break,
            Err(e) => {
                // Decide with what came before the damage; the frame pass reports it.
                error = Some(e);
                break;
            }
        };
        if namespace.is_none() {
            // The first colour stream declared picks the camera; other namespaces (a second
            // camera) are ignored from then on.
            namespace = msgs
                .topics
                .iter()
                .find(|t| t.role == DriverTopic::ColorImage)
                .map(|t| t.namespace.clone());
        }
        let t = &msgs.topics[i];
        let ns_ok = |ns: &Option<String>| ns.as_ref().is_none_or(|n| *n == t.namespace);
        let err = |e: cdr::CdrError| msg_err(path, &t.name, e);
        let decoded = (|| -> Result<(), SourceError> {
            match t.role {
                DriverTopic::TfStatic => s.tf.extend(cdr::read_tf_message(&data).map_err(err)?),
                _ if !ns_ok(&namespace) => {}
                DriverTopic::ColorImage
                | DriverTopic::AlignedDepthImage
                | DriverTopic::DepthImage => {
                    let img = Image::read(&data).map_err(err)?;
                    let f = match t.role {
                        DriverTopic::ColorImage => &mut s.color,
                        DriverTopic::AlignedDepthImage => &mut s.aligned,
                        _ => &mut s.depth,
                    };
                    if f.topic.is_none() {
                        *f = FirstFrames {
                            topic: Some(i),
                            frame_id: img.header.frame_id.clone(),
                            encoding: img.encoding.clone(),
                            stamps: Vec::new(),
                        };
                    }
                    if f.topic == Some(i) && f.stamps.len() < 2 {
                        f.stamps.push(stamp_ms(&img.header));
                    }
                }
                DriverTopic::ColorInfo | DriverTopic::AlignedDepthInfo | DriverTopic::DepthInfo => {
                    let slot = match t.role {
                        DriverTopic::ColorInfo => &mut s.color_info,
                        DriverTopic::AlignedDepthInfo => &mut s.aligned_info,
                        _ => &mut s.depth_info,
                    };
                    if slot.is_none() {
                        *slot = Some(CameraInfo::read(&data).map_err(err)?);
                    }
                }
                DriverTopic::DepthToColor if s.extrinsics.is_none() => {
                    s.extrinsics = Some(cdr::read_extrinsics(&data).map_err(err)?);
                }
                _ => {}
            }
            Ok(())
        })();
        if let Err(e) = decoded {
            // A message that does not decode is damage: the next one of its topic serves.
            damage.get_or_insert_with(|| e.to_string());
            for f in [&mut s.color, &mut s.aligned, &mut s.depth] {
                if f.stamps.len() == 1 {
                    f.stamps.clear();
                }
            }
        }
        let has = |r: DriverTopic| {
            msgs.topics
                .iter()
                .any(|t| t.role == r && namespace.as_ref().is_none_or(|n| *n == t.namespace))
        };
        let color_ready = s.color.stamps.len() >= 2 && s.color_info.is_some();
        let aligned_ready = s.aligned.stamps.len() >= 2
            && (s.aligned_info.is_some() || !has(DriverTopic::AlignedDepthInfo));
        let raw_ready = s.depth.stamps.len() >= 2
            && s.depth_info.is_some()
            && (s.extrinsics.is_some() || !s.tf.is_empty());
        if color_ready && (aligned_ready || (raw_ready && !has(DriverTopic::AlignedDepthImage))) {
            break;
        }
    }
    let planned = (|| -> Result<(Plan, Vec<String>, CaptureFormat), SourceError> {
        let found = || {
            msgs.topics
                .iter()
                .map(|t| t.name.clone())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let p = || path.to_path_buf();
        let calib_err = |what: String| SourceError::Calibration { path: p(), what };
        if s.color.topic.is_none() {
            if let Some(e) = error {
                return Err(e);
            }
            return Err(SourceError::MissingStream {
                path: p(),
                stream: "colour",
                found: found(),
            });
        }
        let use_aligned = s.aligned.topic.is_some();
        if !use_aligned && s.depth.topic.is_none() {
            if let Some(e) = error {
                return Err(e);
            }
            return Err(SourceError::MissingStream {
                path: p(),
                stream: "depth",
                found: found(),
            });
        }
        let color_info = s.color_info.as_ref().ok_or_else(|| {
            calib_err("no color/camera_info message for the colour stream".into())
        })?;
        let color = intrinsics_from_camera_info(color_info, true).map_err(&calib_err)?;
        ColorEncoding::parse(&s.color.encoding).ok_or_else(|| SourceError::UnknownEncoding {
            path: p(),
            stream: "colour".into(),
            encoding: s.color.encoding.clone(),
        })?;
        let (depth_role, first, depth, depth_to_color) = if use_aligned {
            let depth = match &s.aligned_info {
                Some(ci) => intrinsics_from_camera_info(ci, true).map_err(&calib_err)?,
                None => color,
            };
            if (depth.width, depth.height) != (color.width, color.height) {
                return Err(calib_err(format!(
                    "aligned depth is {}x{}, colour {}x{}",
                    depth.width, depth.height, color.width, color.height
                )));
            }
            (
                DriverTopic::AlignedDepthImage,
                &s.aligned,
                depth,
                Extrinsics::identity(),
            )
        } else {
            let ci = s.depth_info.as_ref().ok_or_else(|| {
                calib_err("no depth/camera_info message for the depth stream".into())
            })?;
            let depth = intrinsics_from_camera_info(ci, false).map_err(&calib_err)?;
            let e = match s.extrinsics {
                // The driver copies the SDK's `rs2_extrinsics` (f32) into float64: exact.
                Some((r, t)) => Extrinsics {
                    rotation: r.map(|v| v as f32),
                    translation: t.map(|v| v as f32),
                },
                None => extrinsic_from_tf(&s.tf, &s.depth.frame_id, &s.color.frame_id).ok_or_else(
                    || {
                        calib_err(format!(
                            "no depth→colour extrinsic: neither an extrinsics/depth_to_color topic \
                             nor /tf_static transforms linking {:?} and {:?}",
                            s.depth.frame_id, s.color.frame_id
                        ))
                    },
                )?,
            };
            (DriverTopic::DepthImage, &s.depth, depth, e)
        };
        if !(pixels::is_depth_encoding(&first.encoding)
            || first.encoding.eq_ignore_ascii_case("32FC1"))
        {
            return Err(SourceError::UnknownEncoding {
                path: p(),
                stream: "depth".into(),
                encoding: first.encoding.clone(),
            });
        }
        let names = msgs.topics.iter().map(|t| t.name.clone()).collect();
        Ok((
            Plan {
                namespace: namespace.unwrap_or_default(),
                depth_role,
                color_fps: period_fps(&s.color.stamps),
                depth_fps: period_fps(&first.stamps),
                calibration: Arc::new(Calibration {
                    color,
                    depth,
                    depth_to_color,
                    depth_aligned_to_color: use_aligned,
                }),
            },
            names,
            format,
        ))
    })();
    // Without its description a damaged bag cannot be read: say that the damage is why.
    planned.map_err(|e| match damage {
        Some(d) => msg_err(
            path,
            "(bag)",
            format!("{d} (the bag's description is damaged, and without it: {e})"),
        ),
        None => e,
    })
}

/// 32FC1 metres → millimetre units (see the module docs).
fn depth_from_f32(img: &Image<'_>) -> Result<Vec<u16>, String> {
    let row = img.width as usize * 4;
    let step = if img.step == 0 {
        row
    } else {
        img.step as usize
    };
    if step < row {
        return Err(format!("step {step} is smaller than a row of {row} bytes"));
    }
    let h = img.height as usize;
    if h > 0 && img.data.len() < step * (h - 1) + row {
        return Err(format!(
            "{}x{} 32FC1 image needs {} bytes, message has {}",
            img.width,
            img.height,
            step * (h - 1) + row,
            img.data.len()
        ));
    }
    let mut out = Vec::with_capacity(img.width as usize * h);
    for y in 0..h {
        for b in img.data[y * step..y * step + row].chunks_exact(4) {
            let b = [b[0], b[1], b[2], b[3]];
            let m = if img.is_bigendian != 0 {
                f32::from_be_bytes(b)
            } else {
                f32::from_le_bytes(b)
            };
            let mm = m / DEPTH_SCALE;
            out.push(if mm.is_finite() && mm > 0.0 && mm <= 65535.0 {
                mm.round() as u16
            } else {
                0
            });
        }
    }
    Ok(out)
}

/// A realsense-ros ROS 2 bag as a stream of paired frames.
pub struct RosDriverBag {
    path: PathBuf,
    format: CaptureFormat,
    plan: Plan,
    msgs: Messages,
    frames: FrameAssembly,
    counters: [u64; 4],
}

impl std::fmt::Debug for RosDriverBag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosDriverBag")
            .field("path", &self.path)
            .field("namespace", &self.plan.namespace)
            .finish_non_exhaustive()
    }
}

const FRAME_ROLES: &[DriverTopic] = &[
    DriverTopic::ColorImage,
    DriverTopic::AlignedDepthImage,
    DriverTopic::DepthImage,
    DriverTopic::Accel,
    DriverTopic::Gyro,
    DriverTopic::Imu,
];

impl RosDriverBag {
    /// Opens a bag: surveys calibration and streams, prepares the frame pass.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let (plan, _, format) = survey(path)?;
        let pairer = Pairer::new(Pairer::<(), ()>::tolerance_for_fps(
            plan.color_fps,
            plan.depth_fps,
        ));
        Ok(Self {
            path: path.to_path_buf(),
            format,
            msgs: Messages::open(path, FRAME_ROLES)?,
            frames: FrameAssembly::new(
                pairer,
                plan.calibration.clone(),
                path,
                (plan.color_fps, plan.depth_fps),
            ),
            plan,
            counters: [0; 4],
        })
    }

    /// The topic namespace read (e.g. `/camera/camera`).
    pub fn namespace(&self) -> &str {
        &self.plan.namespace
    }

    /// Next message of the chosen streams, with its role (ignoring other namespaces and the
    /// depth stream not chosen).
    fn next_message(&mut self) -> Result<Option<(DriverTopic, usize, Vec<u8>)>, SourceError> {
        loop {
            let Some((i, data)) = self.msgs.next()? else {
                return Ok(None);
            };
            let t = &self.msgs.topics[i];
            let role = match t.role {
                DriverTopic::AlignedDepthImage | DriverTopic::DepthImage
                    if t.role != self.plan.depth_role =>
                {
                    continue
                }
                r => r,
            };
            if t.namespace != self.plan.namespace {
                continue;
            }
            return Ok(Some((role, i, data)));
        }
    }

    /// Reads one message into the frame assembly; `Ok(false)` at the end. A message that
    /// does not decode is damage: it costs its frame, not the run.
    fn read_message(&mut self) -> Result<bool, SourceError> {
        let next = self.next_message();
        for d in self.msgs.take_damage() {
            let counts = d.counts(self.plan.depth_role, &self.plan.namespace);
            self.frames.damaged(d.location, d.what, counts);
        }
        let Some((role, i, data)) = next? else {
            return Ok(false);
        };
        if let Err(e) = self.absorb_message(role, i, &data) {
            let location = self.msgs.message_location();
            self.frames.damaged(location, e.to_string(), [None, None]);
        }
        Ok(true)
    }

    /// The frame number of the next frame of `stream` at `t` (ms): ROS 2 headers have no
    /// sequence number, so frames are counted, and frames lost to damage by the time.
    fn frame_number(&mut self, stream: Stream, t: f64) -> u64 {
        let k = stream as usize;
        self.counters[k] += self.frames.lost_by_time(stream, t);
        let n = self.counters[k];
        self.counters[k] += 1;
        n
    }

    fn absorb_message(
        &mut self,
        role: DriverTopic,
        i: usize,
        data: &[u8],
    ) -> Result<(), SourceError> {
        let path = &self.path;
        let name = &self.msgs.topics[i].name;
        let err = |e: String| msg_err(path, name, e);
        match role {
            DriverTopic::ColorImage => {
                let img = Image::read(data).map_err(|e| err(e.to_string()))?;
                let k = &self.plan.calibration.color;
                if (img.width, img.height) != (k.width, k.height) {
                    return Err(err(format!(
                        "{}x{} image, camera_info says {}x{}",
                        img.width, img.height, k.width, k.height
                    )));
                }
                let enc = ColorEncoding::parse(&img.encoding).ok_or_else(|| {
                    SourceError::UnknownEncoding {
                        path: path.clone(),
                        stream: "colour".into(),
                        encoding: img.encoding.clone(),
                    }
                })?;
                let rgb = if self.frames.wants_pixels() {
                    pixels::to_rgb(enc, img.data, img.width, img.height, img.step).map_err(err)?
                } else {
                    RgbImage::without_pixels(img.width, img.height)
                };
                let t = stamp_ms(&img.header);
                let frame_number = self.frame_number(Stream::Color, t);
                self.frames.push_color(Pending {
                    t,
                    frame_number,
                    item: rgb,
                });
            }
            DriverTopic::AlignedDepthImage | DriverTopic::DepthImage => {
                let img = Image::read(data).map_err(|e| err(e.to_string()))?;
                let k = &self.plan.calibration.depth;
                if (img.width, img.height) != (k.width, k.height) {
                    return Err(err(format!(
                        "{}x{} depth image, camera_info says {}x{}",
                        img.width, img.height, k.width, k.height
                    )));
                }
                let metres = img.encoding.eq_ignore_ascii_case("32FC1");
                if !metres && !pixels::is_depth_encoding(&img.encoding) {
                    return Err(SourceError::UnknownEncoding {
                        path: path.clone(),
                        stream: "depth".into(),
                        encoding: img.encoding.clone(),
                    });
                }
                let values = if !self.frames.wants_pixels() {
                    Vec::new()
                } else if metres {
                    depth_from_f32(&img).map_err(err)?
                } else {
                    pixels::to_depth(
                        img.data,
                        img.width,
                        img.height,
                        img.step,
                        img.is_bigendian != 0,
                    )
                    .map_err(err)?
                };
                let t = stamp_ms(&img.header);
                let frame_number = self.frame_number(Stream::Depth, t);
                self.frames.push_depth(Pending {
                    t,
                    frame_number,
                    item: DepthImage {
                        width: img.width,
                        height: img.height,
                        data: values,
                        scale: DEPTH_SCALE,
                    },
                });
            }
            DriverTopic::Accel | DriverTopic::Gyro | DriverTopic::Imu => {
                let imu = Imu::read(data).map_err(|e| err(e.to_string()))?;
                let mut h = cdr::CdrReader::new(data).map_err(|e| err(e.to_string()))?;
                let t = stamp_ms(&cdr::Header::read(&mut h).map_err(|e| err(e.to_string()))?);
                if role != DriverTopic::Gyro {
                    self.frames.accel.push_back(ImuSample {
                        timestamp_ms: t,
                        frame_number: self.counters[2],
                        xyz: imu.linear_acceleration.map(|v| v as f32),
                    });
                    self.counters[2] += 1;
                }
                if role != DriverTopic::Accel {
                    self.frames.gyro.push_back(ImuSample {
                        timestamp_ms: t,
                        frame_number: self.counters[3],
                        xyz: imu.angular_velocity.map(|v| v as f32),
                    });
                    self.counters[3] += 1;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

impl MessagePump for RosDriverBag {
    fn assembly(&mut self) -> &mut FrameAssembly {
        &mut self.frames
    }

    fn pump(&mut self) -> Result<bool, SourceError> {
        self.read_message()
    }
}

impl Source for RosDriverBag {
    fn next_frame(&mut self) -> Result<Option<RgbdFrame>, SourceError> {
        assembly::next_frame(self)
    }

    fn calibration(&self) -> &Arc<Calibration> {
        &self.plan.calibration
    }

    fn stats(&self) -> PairingStats {
        self.frames.stats()
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn format_name(&self) -> &'static str {
        match self.format {
            CaptureFormat::Mcap => "realsense-ros ROS 2 bag (MCAP)",
            _ => "realsense-ros ROS 2 bag (sqlite)",
        }
    }

    fn decode_only(&mut self, range: std::ops::Range<u64>) {
        self.frames.decode_only(range);
    }

    fn damage(&self) -> Vec<DamagedRange> {
        self.frames.damage().to_vec()
    }
}

#[derive(Default)]
struct Acc {
    frames: u64,
    first: Option<f64>,
    last: Option<f64>,
    gaps: u64,
    encoding: String,
}

/// Summary of a realsense-ros bag for `manipulens inspect`: one pass that decodes message
/// headers only.
pub fn inspect(path: &Path) -> Result<CaptureInfo, SourceError> {
    let (plan, names, format) = survey(path)?;
    let mut msgs = Messages::open(path, FRAME_ROLES)?;
    let mut book = DamageBook::new(plan.color_fps, plan.depth_fps);
    let mut acc: HashMap<usize, Acc> = HashMap::new();
    let (mut has_accel, mut has_gyro) = (false, false);
    let mut error = None;
    let mut counts = [0u64; 2];
    loop {
        let next = msgs.next();
        for d in msgs.take_damage() {
            let counts = d.counts(plan.depth_role, &plan.namespace);
            book.damaged(d.location, d.what, counts);
        }
        let (i, data) = match next {
            Ok(Some(m)) => m,
            Ok(None) => break,
            Err(e) => {
                error = Some(crate::error_chain(&e));
                break;
            }
        };
        let t = &msgs.topics[i];
        if t.namespace != plan.namespace {
            continue;
        }
        let image = matches!(
            t.role,
            DriverTopic::ColorImage | DriverTopic::AlignedDepthImage | DriverTopic::DepthImage
        );
        let header = if image {
            Image::read(&data).map(|img| (img.header, img.encoding))
        } else {
            has_accel |= t.role != DriverTopic::Gyro;
            has_gyro |= t.role != DriverTopic::Accel;
            cdr::CdrReader::new(&data)
                .and_then(|mut c| cdr::Header::read(&mut c))
                .map(|h| (h, "MOTION_XYZ32F".to_string()))
        };
        let (h, encoding) = match header {
            Ok(v) => v,
            Err(e) => {
                let what = msg_err(path, &t.name, e).to_string();
                book.damaged(msgs.message_location(), what, [None, None]);
                continue;
            }
        };
        let ts = stamp_ms(&h);
        let fps = match t.role {
            DriverTopic::ColorImage => plan.color_fps,
            r if r == plan.depth_role => plan.depth_fps,
            _ => 0,
        };
        let a = acc.entry(i).or_default();
        if let Some(last) = a.last {
            if fps > 0 && ts - last > 1.5 * 1000.0 / f64::from(fps) {
                a.gaps += 1;
            }
        }
        a.frames += 1;
        a.first.get_or_insert(ts);
        a.last = Some(ts);
        a.encoding = encoding;
        let (slot, stream) = match t.role {
            DriverTopic::ColorImage => (0, Stream::Color),
            r if r == plan.depth_role => (1, Stream::Depth),
            _ => continue,
        };
        counts[slot] += book.lost_by_time(stream, ts);
        book.frame(stream, ts, counts[slot]);
        counts[slot] += 1;
    }
    let (damage, pairing) = book.finish();
    let cal = &plan.calibration;
    let mut streams: Vec<StreamSummary> = acc
        .iter()
        .map(|(&i, a)| {
            let t = &msgs.topics[i];
            let (intrinsics, fps) = match t.role {
                DriverTopic::ColorImage => (Some(cal.color), plan.color_fps),
                r if r == plan.depth_role => (Some(cal.depth), plan.depth_fps),
                _ => (None, 0),
            };
            StreamSummary {
                name: t.name.clone(),
                sensor: 0,
                encoding: a.encoding.clone(),
                fps,
                intrinsics,
                frames: a.frames,
                first_timestamp_ms: a.first,
                last_timestamp_ms: a.last,
                dropped: 0,
                timestamp_gaps: a.gaps,
            }
        })
        .collect();
    streams.sort_by(|a, b| a.name.cmp(&b.name));
    let first = streams
        .iter()
        .filter_map(|s| s.first_timestamp_ms)
        .reduce(f64::min);
    let last = streams
        .iter()
        .filter_map(|s| s.last_timestamp_ms)
        .reduce(f64::max);
    let storage = if format == CaptureFormat::Mcap {
        "MCAP"
    } else {
        "sqlite"
    };
    Ok(CaptureInfo {
        path: path.display().to_string(),
        format,
        sdk_hint: format!(
            "realsense-ros driver bag (rosbag2 {storage}), namespace {:?}, {} depth; {} topics",
            plan.namespace,
            if cal.depth_aligned_to_color {
                "aligned"
            } else {
                "raw"
            },
            names.len()
        ),
        file_version: None,
        compression: Vec::new(),
        size_bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
        device: Default::default(),
        sensors: Default::default(),
        streams,
        depth_to_color: Some(cal.depth_to_color),
        depth_units: Some(DEPTH_SCALE),
        has_accel,
        has_gyro,
        duration_s: match (first, last) {
            (Some(a), Some(b)) => (b - a) / 1000.0,
            _ => 0.0,
        },
        pairing: Some(pairing),
        error,
        damage,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_by_type_and_suffix_in_any_namespace() {
        let img = "sensor_msgs/msg/Image";
        assert_eq!(
            classify("/camera/camera/color/image_raw", img),
            (DriverTopic::ColorImage, "/camera/camera".into())
        );
        assert_eq!(
            classify("/front/aligned_depth_to_color/image_raw", img),
            (DriverTopic::AlignedDepthImage, "/front".into())
        );
        assert_eq!(
            classify("/camera/depth/image_rect_raw", img).0,
            DriverTopic::DepthImage
        );
        // Right suffix, wrong type.
        assert_eq!(
            classify("/camera/color/image_raw", "sensor_msgs/msg/CompressedImage").0,
            DriverTopic::Other
        );
        assert_eq!(
            classify("/tf_static", "tf2_msgs/msg/TFMessage").0,
            DriverTopic::TfStatic
        );
    }

    #[test]
    fn tf_chain_through_a_common_parent() {
        let tf = |parent: &str, child: &str, t: [f64; 3], q: [f64; 4]| TransformStamped {
            header: cdr::Header {
                sec: 0,
                nanosec: 0,
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            translation: t,
            rotation: q,
        };
        let id = [0.0, 0.0, 0.0, 1.0];
        let tfs = vec![
            tf("link", "depth", [0.0; 3], id),
            tf("link", "color", [0.0, 0.015, 0.0], id),
        ];
        // p_color = p_depth - (0, 0.015, 0).
        let e = extrinsic_from_tf(&tfs, "depth", "color").expect("linked");
        assert_eq!(e.rotation, Extrinsics::identity().rotation);
        assert_eq!(e.translation, [0.0, -0.015, 0.0]);
        assert!(extrinsic_from_tf(&tfs, "depth", "elsewhere").is_none());
    }
}
