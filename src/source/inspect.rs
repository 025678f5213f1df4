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

use super::pairing::{Pairer, PairingStats, Pending};
use super::realsense_bag::{classify, read_metadata, Topic};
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
    /// Damage found while reading (the summary covers what precedes it).
    pub error: Option<String>,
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
    let meta = read_metadata(path)?;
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
    let mut pairer: Pairer<(), ()> =
        Pairer::new(Pairer::<(), ()>::tolerance_for_fps(color_fps, depth_fps));
    let mut error = None;
    loop {
        let m = match reader.next_message() {
            Ok(Some(m)) => m,
            Ok(None) => break,
            Err(e) => {
                error = Some(crate::error_chain(&e));
                break;
            }
        };
        let topic = roles
            .entry(m.conn)
            .or_insert_with(|| m.connection.map_or(Topic::Other, |c| classify(&c.topic)));
        let (id, header) = match topic {
            Topic::ImageData(id) | Topic::ImuData(id) => {
                let mut c = rosmsg::Cursor::new(m.data);
                match rosmsg::Header::read(&mut c) {
                    Ok(h) => (id.clone(), h),
                    Err(e) => {
                        error = Some(format!("{}: {e}", path.display()));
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
            let p = Pending {
                t,
                frame_number: n,
                item: (),
            };
            match id.kind.as_str() {
                "Color" => pairer.push_color(p),
                "Depth" => pairer.push_depth(p),
                _ => {}
            }
            while pairer.pop().is_some() {}
        }
    }
    pairer.finish();
    while pairer.pop().is_some() {}

    Ok(summarise(
        path,
        format,
        format!(
            "librealsense ROS1 bag (SDK <= 2.57), file version {}",
            meta.file_version.map_or("?".into(), |v| v.to_string())
        ),
        &meta,
        acc,
        &pairer,
        reader.compressions().to_vec(),
        reader.file_len(),
        error,
    ))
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
    pairer: &Pairer<(), ()>,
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
        pairing: (has("Color") && has("Depth")).then(|| *pairer.stats()),
        error,
    }
}

/// Summary of a rosbag2 `.db3` recording: static topics plus one pass over the per-frame
/// metadata strings (no image is decoded).
fn inspect_db3(path: &Path) -> Result<CaptureInfo, SourceError> {
    use super::rosbag2;
    let (conn, topics) = rosbag2::open_db(path)?;
    let meta = rosbag2::read_metadata(path, &conn, &topics)?;
    let fps_of = |id: &super::realsense_bag::StreamId| meta.streams.get(id).map_or(0, |s| s.fps);
    let color_fps = meta.stream("Color").map_or(0, |(_, s)| s.fps);
    let depth_fps = meta.stream("Depth").map_or(0, |(_, s)| s.fps);
    let mut pairer: Pairer<(), ()> =
        Pairer::new(Pairer::<(), ()>::tolerance_for_fps(color_fps, depth_fps));
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let scan = rosbag2::scan_frame_metadata(path, &conn, &topics, |id, is_image, n, t| {
        acc.entry(format!("{}_{}", id.kind, id.index))
            .or_default()
            .record(t, n, fps_of(id));
        if is_image {
            let p = Pending {
                t,
                frame_number: n,
                item: (),
            };
            match id.kind.as_str() {
                "Color" => pairer.push_color(p),
                "Depth" => pairer.push_depth(p),
                _ => {}
            }
            while pairer.pop().is_some() {}
        }
    });
    let error = scan.err().map(|e| crate::error_chain(&e));
    pairer.finish();
    while pairer.pop().is_some() {}
    let size = std::fs::metadata(path).map_or(0, |m| m.len());
    let formats: Vec<String> = topics
        .iter()
        .filter(|t| t.kind.ends_with("CompressedImage"))
        .map(|t| t.name.rsplit('/').next().unwrap_or("").to_string())
        .collect();
    Ok(summarise(
        path,
        CaptureFormat::Sqlite,
        format!(
            "librealsense rosbag2 sqlite (SDK >= 2.58.1), file version {}",
            meta.file_version.map_or("?".into(), |v| v.to_string())
        ),
        &meta,
        acc,
        &pairer,
        formats,
        size,
        error,
    ))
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
