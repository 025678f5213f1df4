//! Capture summary for `manipulens inspect`: format and SDK hints, device, streams,
//! calibration, depth units, IMU presence, per-stream frame counts, duration, gaps and drops.
//!
//! The summary makes one pass over the file that decodes message headers only (no pixel
//! conversion), so it costs about one decompression of the capture; for rosbag2 `.db3` files
//! the pass reads only the per-frame metadata strings. `CaptureInfo` serialises
//! to JSON (`--json`) and implements `Display` for the human-readable form.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::Path;

use serde::Serialize;

use super::damage::{DamageLocation, DamagedRange, LossTracker, Stream};
use super::pairing::{Pairer, PairingStats, Pending};
use super::realsense_bag::{classify, read_metadata_past_damage, Topic};
use super::rosbag1::BagReader;
use super::rosmsg;
use super::{sniff, CaptureFormat, SourceError};
use crate::camera::{Extrinsics, Intrinsics};

/// Per-stream summary.
#[derive(Debug, Clone, Serialize)]
pub struct StreamSummary {
    /// Stream name, e.g. `Depth_0`.
    pub name: String,
    /// Sensor index.
    pub sensor: u32,
    /// Recorded encoding.
    pub encoding: String,
    /// Nominal frame rate.
    pub fps: u32,
    /// Intrinsics (video streams).
    pub intrinsics: Option<Intrinsics>,
    /// Frames (or motion samples) in the file.
    pub frames: u64,
    /// First and last SDK timestamps (ms).
    pub first_timestamp_ms: Option<f64>,
    /// Last SDK timestamp (ms).
    pub last_timestamp_ms: Option<f64>,
    /// Frames missing according to frame-number gaps.
    pub dropped: u64,
    /// Intervals longer than 1.5 nominal periods.
    pub timestamp_gaps: u64,
}

/// Summary of a capture.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureInfo {
    /// File path.
    pub path: String,
    /// Container format.
    pub format: CaptureFormat,
    /// Which SDK generation wrote it.
    pub sdk_hint: String,
    /// `/file_version` of RealSense ROS1 bags.
    pub file_version: Option<u32>,
    /// Chunk compressions found.
    pub compression: Vec<String>,
    /// File size in bytes.
    pub size_bytes: u64,
    /// Device info key/values (name, serial, firmware, product line …).
    pub device: BTreeMap<String, String>,
    /// Sensor names by index.
    pub sensors: BTreeMap<u32, String>,
    /// Streams.
    pub streams: Vec<StreamSummary>,
    /// Depth → colour extrinsic, when both streams exist.
    pub depth_to_color: Option<Extrinsics>,
    /// Metres per depth unit.
    pub depth_units: Option<f32>,
    /// Accelerometer present.
    pub has_accel: bool,
    /// Gyroscope present.
    pub has_gyro: bool,
    /// Duration between the first and last frame of any stream (seconds).
    pub duration_s: f64,
    /// Colour/depth pairing result.
    pub pairing: Option<PairingStats>,
    /// The error that ended the reading (truncation): the summary covers what precedes it.
    pub error: Option<String>,
    /// Damaged parts read past, with the frames each cost (absent when there were none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub damage: Vec<DamagedRange>,
}

/// The damage met while summarising a capture and the frames it cost, found as `assess`
/// finds them: frame numbers around the damage, and frames paired with placeholders for the
/// lost ones.
pub(crate) struct DamageBook {
    damage: Vec<DamagedRange>,
    losses: LossTracker,
    pairer: Pairer<(), ()>,
    next_index: u64,
}

impl DamageBook {
    /// A book for streams of the given rates.
    pub fn new(color_fps: u32, depth_fps: u32) -> Self {
        DamageBook {
            damage: Vec::new(),
            losses: LossTracker::new(color_fps, depth_fps),
            pairer: Pairer::new(Pairer::<(), ()>::tolerance_for_fps(color_fps, depth_fps)),
            next_index: 0,
        }
    }

    /// Damaged data at `location`; `counts`: the colour and depth frames it held, where the
    /// container says.
    pub fn damaged(&mut self, location: DamageLocation, what: String, counts: [Option<u64>; 2]) {
        self.losses.damaged(self.damage.len(), counts);
        self.damage.push(DamagedRange::new(location, what));
    }

    /// Whether damage was met since the last frame of `stream`, and how many frames of it a
    /// gap to `t` holds by the nominal rate (for streams whose frames are counted).
    pub fn lost_by_time(&self, stream: Stream, t: f64) -> u64 {
        self.losses.lost_by_time(stream, t)
    }

    /// A colour or depth frame.
    pub fn frame(&mut self, stream: Stream, t: f64, n: u64) {
        for ph in self.losses.frame(stream, t, n) {
            self.lost(stream, ph);
        }
        let p = Pending {
            t,
            frame_number: n,
            item: (),
        };
        match stream {
            Stream::Color => self.pairer.push_color(p),
            Stream::Depth => self.pairer.push_depth(p),
        }
        self.pop();
    }

    fn lost(&mut self, stream: Stream, ph: super::damage::Placeholder) {
        let p = Pending {
            t: ph.t,
            frame_number: ph.frame_number,
            item: (),
        };
        let d = &mut self.damage[ph.damage];
        match stream {
            Stream::Color => {
                d.color_frames_lost.add(ph.frame_number);
                self.pairer.push_color_lost(p, ph.damage as u32);
            }
            Stream::Depth => {
                d.depth_frames_lost.add(ph.frame_number);
                self.pairer.push_depth_lost(p, ph.damage as u32);
            }
        }
    }

    fn pop(&mut self) {
        while let Some(p) = self.pairer.pop_tagged() {
            for tag in [p.color_lost, p.depth_lost].into_iter().flatten() {
                self.damage[tag as usize].frames_lost.add(self.next_index);
            }
            self.next_index += 1;
        }
    }

    /// The end of the capture: the damage, with every frame it cost, and the pairing.
    pub fn finish(mut self) -> (Vec<DamagedRange>, PairingStats) {
        let (tc, td) = (
            self.losses.last_time(Stream::Color),
            self.losses.last_time(Stream::Depth),
        );
        for ph in self.losses.finish(Stream::Color, td) {
            self.lost(Stream::Color, ph);
        }
        for ph in self.losses.finish(Stream::Depth, tc) {
            self.lost(Stream::Depth, ph);
        }
        self.pairer.finish();
        self.pop();
        (self.damage, *self.pairer.stats())
    }
}

#[derive(Default)]
struct Acc {
    frames: u64,
    first: Option<f64>,
    last: Option<f64>,
    last_n: Option<u64>,
    dropped: u64,
    gaps: u64,
}

/// Summarises a capture (see the module docs).
pub fn inspect(path: &Path) -> Result<CaptureInfo, SourceError> {
    let format = sniff(path)?;
    if format == CaptureFormat::Mcap
        || (format == CaptureFormat::Sqlite && super::ros2_driver::is_driver_db3(path)?)
    {
        return super::ros2_driver::inspect(path);
    }
    if format == CaptureFormat::Sqlite {
        return inspect_db3(path);
    }
    if format == CaptureFormat::Directory {
        return inspect_folder(path);
    }
    if format != CaptureFormat::RosBag1 {
        return Err(SourceError::UnknownFormat {
            path: path.to_path_buf(),
            what: format!("inspect does not read {format:?} captures yet"),
        });
    }
    let (meta, static_damage) = read_metadata_past_damage(path)?;
    let mut reader = BagReader::open(path)?;
    let mut roles: HashMap<u32, Topic> = HashMap::new();
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let fps_of = |kind: &str, index: u32| {
        meta.streams
            .iter()
            .find(|(id, _)| id.kind == kind && id.index == index)
            .map_or(0, |(_, s)| s.fps)
    };
    let color_fps = meta.stream("Color").map_or(0, |(_, s)| s.fps);
    let depth_fps = meta.stream("Depth").map_or(0, |(_, s)| s.fps);
    let mut book = DamageBook::new(color_fps, depth_fps);
    // Damage of the static description that the frame pass does not meet again (a static
    // message that does not decode).
    for d in static_damage.messages {
        let location = DamageLocation::Bytes {
            start: d.start,
            end: d.end,
        };
        book.damaged(location, d.what, [None, None]);
    }
    let mut error = None;
    loop {
        let next = reader.next_message().map(|m| m.is_some());
        for d in reader.take_damage() {
            let stream_of = |conn: u32| {
                reader
                    .connection(conn)
                    .map(|c| classify(&c.topic))
                    .and_then(|t| match t {
                        Topic::ImageData(id) if id.kind == "Color" => Some(0),
                        Topic::ImageData(id) if id.kind == "Depth" => Some(1),
                        _ => None,
                    })
            };
            let counts = if d.messages.is_empty() {
                [None, None]
            } else {
                let mut c = [0u64; 2];
                for (&conn, &n) in &d.messages {
                    if let Some(k) = stream_of(conn) {
                        c[k] += n;
                    }
                }
                [Some(c[0]), Some(c[1])]
            };
            let location = DamageLocation::Bytes {
                start: d.start,
                end: d.end,
            };
            book.damaged(location, d.what, counts);
        }
        match next {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                error = Some(crate::error_chain(&e));
                break;
            }
        }
        let Some(m) = reader.current() else { break };
        let topic = roles
            .entry(m.conn)
            .or_insert_with(|| m.connection.map_or(Topic::Other, |c| classify(&c.topic)));
        let (id, header) = match topic {
            Topic::ImageData(id) | Topic::ImuData(id) => {
                let mut c = rosmsg::Cursor::new(m.data);
                match rosmsg::Header::read(&mut c) {
                    Ok(h) => (id.clone(), h),
                    Err(e) => {
                        let (start, end) = reader.message_range();
                        let location = DamageLocation::Bytes { start, end };
                        book.damaged(location, format!("{}: {e}", path.display()), [None, None]);
                        continue;
                    }
                }
            }
            _ => continue,
        };
        let t = header.timestamp_ms();
        let n = u64::from(header.seq);
        let name = format!("{}_{}", id.kind, id.index);
        let a = acc.entry(name).or_default();
        a.record(t, n, fps_of(&id.kind, id.index));
        if matches!(topic, Topic::ImageData(_)) {
            match id.kind.as_str() {
                "Color" => book.frame(Stream::Color, t, n),
                "Depth" => book.frame(Stream::Depth, t, n),
                _ => {}
            }
        }
    }
    let (damage, pairing) = book.finish();
    let mut info = summarise(
        path,
        format,
        format!(
            "librealsense ROS1 bag (SDK <= 2.57), file version {}",
            meta.file_version.map_or("?".into(), |v| v.to_string())
        ),
        &meta,
        acc,
        pairing,
        reader.compressions().to_vec(),
        reader.file_len(),
        error,
    );
    info.damage = damage;
    Ok(info)
}

impl Acc {
    /// Counts one frame (or motion sample) of a stream with nominal rate `fps`.
    fn record(&mut self, t: f64, n: u64, fps: u32) {
        let period = match fps {
            0 => f64::INFINITY,
            f => 1000.0 / f64::from(f),
        };
        if let (Some(l), Some(ln)) = (self.last, self.last_n) {
            if n > ln + 1 {
                self.dropped += n - ln - 1;
            }
            if t - l > 1.5 * period {
                self.gaps += 1;
            }
        }
        self.frames += 1;
        self.first.get_or_insert(t);
        self.last = Some(t);
        self.last_n = Some(n);
    }
}

/// Builds the summary from static metadata and per-stream counters (shared by the formats).
#[allow(clippy::too_many_arguments)]
fn summarise(
    path: &Path,
    format: CaptureFormat,
    sdk_hint: String,
    meta: &super::realsense_bag::BagMetadata,
    mut acc: BTreeMap<String, Acc>,
    pairing: PairingStats,
    compression: Vec<String>,
    size_bytes: u64,
    error: Option<String>,
) -> CaptureInfo {
    let mut streams = Vec::new();
    for (id, s) in &meta.streams {
        let name = format!("{}_{}", id.kind, id.index);
        let a = acc.remove(&name).unwrap_or_default();
        streams.push(StreamSummary {
            name,
            sensor: id.sensor,
            encoding: s.encoding.clone(),
            fps: s.fps,
            intrinsics: s.intrinsics,
            frames: a.frames,
            first_timestamp_ms: a.first,
            last_timestamp_ms: a.last,
            dropped: a.dropped,
            timestamp_gaps: a.gaps,
        });
    }
    let first = streams
        .iter()
        .filter_map(|s| s.first_timestamp_ms)
        .fold(f64::INFINITY, f64::min);
    let last = streams
        .iter()
        .filter_map(|s| s.last_timestamp_ms)
        .fold(f64::NEG_INFINITY, f64::max);
    let depth_to_color = match (meta.stream("Depth"), meta.stream("Color")) {
        (Some((_, d)), Some((_, c))) => match (d.tf, c.tf) {
            (Some((gd, td)), Some((gc, tc))) if gd == gc => {
                Some(Extrinsics::relative(&tc, &td).inverse())
            }
            _ => None,
        },
        _ => None,
    };
    let has = |k: &str| meta.streams.keys().any(|id| id.kind == k);
    CaptureInfo {
        path: path.display().to_string(),
        format,
        sdk_hint,
        file_version: meta.file_version,
        compression,
        size_bytes,
        device: meta.device_info.iter().cloned().collect(),
        sensors: meta.sensor_names.clone(),
        streams,
        depth_to_color,
        depth_units: meta.depth_units(),
        has_accel: has("Accel"),
        has_gyro: has("Gyro"),
        duration_s: if last >= first {
            (last - first) / 1000.0
        } else {
            0.0
        },
        pairing: (has("Color") && has("Depth")).then_some(pairing),
        error,
        damage: Vec::new(),
    }
}

/// Summary of a rosbag2 `.db3` recording: static topics plus one pass over the per-frame
/// metadata strings (no image is decoded).
fn inspect_db3(path: &Path) -> Result<CaptureInfo, SourceError> {
    use super::rosbag2;
    let (conn, topics) = rosbag2::open_db(path)?;
    let (meta, _, static_damage) = rosbag2::read_metadata_past_damage(path, &conn, &topics)?;
    let fps_of = |id: &super::realsense_bag::StreamId| meta.streams.get(id).map_or(0, |s| s.fps);
    let color_fps = meta.stream("Color").map_or(0, |(_, s)| s.fps);
    let depth_fps = meta.stream("Depth").map_or(0, |(_, s)| s.fps);
    let book = std::cell::RefCell::new(DamageBook::new(color_fps, depth_fps));
    for d in static_damage {
        book.borrow_mut().damaged(d.location, d.what, [None, None]);
    }
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let scan = rosbag2::scan_frame_metadata(
        path,
        &conn,
        &topics,
        |id, is_image, n, t| {
            acc.entry(format!("{}_{}", id.kind, id.index))
                .or_default()
                .record(t, n, fps_of(id));
            if is_image {
                match id.kind.as_str() {
                    "Color" => book.borrow_mut().frame(Stream::Color, t, n),
                    "Depth" => book.borrow_mut().frame(Stream::Depth, t, n),
                    _ => {}
                }
            }
        },
        |d| book.borrow_mut().damaged(d.location, d.what, [None, None]),
    );
    let error = scan.err().map(|e| crate::error_chain(&e));
    let (damage, pairing) = book.into_inner().finish();
    let size = std::fs::metadata(path).map_or(0, |m| m.len());
    let formats: Vec<String> = topics
        .iter()
        .filter(|t| t.kind.ends_with("CompressedImage"))
        .map(|t| t.name.rsplit('/').next().unwrap_or("").to_string())
        .collect();
    let mut info = summarise(
        path,
        CaptureFormat::Sqlite,
        format!(
            "librealsense rosbag2 sqlite (SDK >= 2.58.1), file version {}",
            meta.file_version.map_or("?".into(), |v| v.to_string())
        ),
        &meta,
        acc,
        pairing,
        formats,
        size,
        error,
    );
    info.damage = damage;
    Ok(info)
}

/// Summary of an image folder from its calibration and file list (no image is decoded; the
/// pairing counts are those of the file names).
fn inspect_folder(path: &Path) -> Result<CaptureInfo, SourceError> {
    use super::Source;
    let f = super::image_folder::ImageFolder::open(path)?;
    let cal = f.calibration().clone();
    let mut stats = f.stats();
    stats.color.paired = stats.color.received - stats.color.unpaired;
    stats.depth.paired = stats.depth.received - stats.depth.unpaired;
    let (n_color, span) = f.color_span();
    let fps = f.fps().map_or(0, |v| v.round() as u32);
    let stream = |name: &str, k: Intrinsics, frames: u64, dropped: u64, enc: &str| StreamSummary {
        name: name.into(),
        sensor: 0,
        encoding: enc.into(),
        fps,
        intrinsics: Some(k),
        frames,
        first_timestamp_ms: span.map(|s| s.0),
        last_timestamp_ms: span.map(|s| s.1),
        dropped,
        timestamp_gaps: 0,
    };
    Ok(CaptureInfo {
        path: path.display().to_string(),
        format: CaptureFormat::Directory,
        sdk_hint: "image folder (PNG/JPEG colour, 16-bit PNG depth, calibration.toml)".into(),
        file_version: None,
        compression: Vec::new(),
        size_bytes: 0,
        device: BTreeMap::new(),
        sensors: BTreeMap::new(),
        streams: vec![
            stream(
                "Color_0",
                cal.color,
                n_color as u64,
                stats.color.dropped,
                "png/jpeg",
            ),
            stream(
                "Depth_0",
                cal.depth,
                stats.depth.received,
                stats.depth.dropped,
                "png16",
            ),
        ],
        depth_to_color: Some(cal.depth_to_color),
        depth_units: Some(f.depth_scale()),
        has_accel: false,
        has_gyro: false,
        duration_s: span.map_or(0.0, |s| (s.1 - s.0) / 1000.0),
        pairing: Some(stats),
        error: None,
        damage: Vec::new(),
    })
}

impl fmt::Display for CaptureInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.path)?;
        writeln!(f, "  format:      {:?} — {}", self.format, self.sdk_hint)?;
        writeln!(
            f,
            "  size:        {} bytes, chunks {}",
            self.size_bytes,
            self.compression.join(", ")
        )?;
        for (k, v) in &self.device {
            writeln!(f, "  device:      {k}: {v}")?;
        }
        writeln!(f, "  duration:    {:.3} s", self.duration_s)?;
        if let Some(u) = self.depth_units {
            writeln!(f, "  depth units: {u} m")?;
        }
        writeln!(
            f,
            "  IMU:         accel {}, gyro {}",
            self.has_accel, self.has_gyro
        )?;
        for s in &self.streams {
            write!(
                f,
                "  stream {:<10} sensor {} {} @ {} fps: {} frames",
                s.name, s.sensor, s.encoding, s.fps, s.frames
            )?;
            if s.dropped > 0 || s.timestamp_gaps > 0 {
                write!(f, " ({} dropped, {} gaps)", s.dropped, s.timestamp_gaps)?;
            }
            writeln!(f)?;
            if let Some(k) = &s.intrinsics {
                writeln!(
                    f,
                    "    {}x{} fx {} fy {} ppx {} ppy {} {} {:?}",
                    k.width, k.height, k.fx, k.fy, k.ppx, k.ppy, k.model, k.coeffs
                )?;
            }
        }
        if let Some(e) = &self.depth_to_color {
            writeln!(
                f,
                "  depth→colour: R {:?} t {:?} m",
                e.rotation_row_major(),
                e.translation
            )?;
        }
        if let Some(p) = &self.pairing {
            writeln!(
                f,
                "  pairing:     {} pairs; unpaired colour {} depth {}; dropped colour {} depth {}",
                p.color.paired,
                p.color.unpaired,
                p.depth.unpaired,
                p.color.dropped,
                p.depth.dropped
            )?;
        }
        for d in &self.damage {
            writeln!(f, "  damaged:     {d}")?;
        }
        if let Some(e) = &self.error {
            writeln!(f, "  DAMAGE:      {e}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inspects_the_imu_fixture() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/realsense/d435i_imu_424x240_5f_lz4.bag");
        let info = inspect(&p).expect("inspect");
        assert_eq!(info.file_version, Some(4));
        assert!(info.has_accel && info.has_gyro);
        assert_eq!(info.compression, vec!["lz4".to_string()]);
        let count = |n: &str| info.streams.iter().find(|s| s.name == n).map(|s| s.frames);
        assert_eq!(count("Depth_0"), Some(5));
        assert_eq!(count("Color_0"), Some(5));
        assert_eq!(count("Accel_0"), Some(15));
        assert_eq!(count("Gyro_0"), Some(30));
        assert_eq!(info.depth_units, Some(0.001));
        assert_eq!(
            info.device.get("Serial Number").map(String::as_str),
            Some("000000000001")
        );
        let pairing = info.pairing.expect("pairing");
        assert_eq!((pairing.color.paired, pairing.color.unpaired), (5, 0));
        let text = info.to_string();
        assert!(
            text.contains("Depth_0") && text.contains("Inverse Brown Conrady"),
            "{text}"
        );
        let json = serde_json::to_string(&info).expect("json");
        assert!(json.contains("\"has_accel\":true"));
    }
}
