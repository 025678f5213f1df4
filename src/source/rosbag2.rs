//! RealSense recordings in rosbag2 sqlite format (`.db3`, SDK ≥ 2.58.1) as a [`Source`].
//!
//! Container: an SQLite database with tables `topics(id, name, type, serialization_format, …)`
//! and `messages(id, topic_id, timestamp, data)`; every message is CDR ([`super::cdr`]).
//! Layout written by the SDK (device 0):
//!
//! | topic | type | content |
//! |---|---|---|
//! | `/file_version` | `std_msgs/msg/UInt32` | |
//! | `/device_0/info`, `/device_0/sensor_N/info` | `String` | `Name=…;Serial Number=…;` |
//! | `/device_0/sensor_N/option/<Name>/value` | `String` | the value printed with 6 decimals |
//! | `…/<Stream>_<i>/info` | `String` | `encoding=Z16;fps=30` |
//! | `…/<Stream>_<i>/camera_info` | `String` | `width=…;height=…;fx=…;ppx=…;fy=…;ppy=…;model=…;coeffs=a,b,c,d,e` |
//! | `…/<Stream>_<i>/tf/ref_<g>` | `String` | `rotation=` 9 values (column-major, as `rs2_extrinsics`) `;translation=` 3 |
//! | `…/<Stream>_<i>/image/data/compressed…` | `sensor_msgs/msg/CompressedImage` | PNG (depth: after the 12-byte `compressedDepth` header) |
//! | `…/<Stream>_<i>/image/metadata`, `…/imu/metadata` | `String` | `Frame number=…;timestamp=…;…` |
//! | `…/Accel_0/imu/data`, `Gyro_0` | `sensor_msgs/msg/Imu` | |
//!
//! `header.stamp` of images and IMU samples is the record time; the SDK's frame timestamp
//! (ms) and frame number are in the metadata message written right after each data message,
//! so a decoded frame waits for its metadata before it reaches the [`Pairer`]. Calibration
//! values are only as precise as their 6-decimal printing.
//!
//! Streaming: static topics are read once at open; frames are then fetched in batches of
//! [`BATCH`] rows (or [`BATCH_BYTES`]) ordered by `(timestamp, id)` with a keyset condition, so
//! at most one batch of messages is in memory and the statement borrows nothing across calls. A message larger than
//! [`MAX_MESSAGE_BYTES`] is an error, not an allocation.
//!
//! Damage: a file shorter than its pages (truncated copy) is detected from the SQLite header
//! and read in id order with every row checked ([`Damage`]); the frames before the damage
//! are delivered, then the error.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rusqlite::{Connection, OpenFlags};

use super::assembly::{self, FrameAssembly, MessagePump};
use super::cdr::{self, CompressedImage, Imu};
use super::damage::{DamageLocation, DamagedRange, Stream};
use super::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use super::pairing::{Pairer, PairingStats, Pending};
use super::pngdec;
use super::realsense_bag::{depth_to_color_from_tf, BagMetadata, StreamId};
use super::rows::{RowCursor, RowItem};
use super::{Source, SourceError};
use crate::camera::{DistortionModel, Extrinsics, Intrinsics};

/// Rows fetched per query in the frame pass.
pub const BATCH: usize = 32;
/// A batch stops early once it holds this many bytes of messages.
pub const BATCH_BYTES: usize = 32 << 20;
/// Largest message accepted (a 4K RGB frame as PNG is far below this).
pub const MAX_MESSAGE_BYTES: i64 = 128 << 20;

/// What a rosbag2 RealSense topic carries.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Db3Topic {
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
    /// `…/<Stream>_<i>/camera_info` (the `key=value` string, not `image/camera_info`).
    CameraInfo(StreamId),
    /// `…/<Stream>_<i>/tf/ref_<g>`.
    Tf(StreamId, u32),
    /// `…/<Stream>_<i>/image/data…`.
    ImageData(StreamId),
    /// `…/<Stream>_<i>/image/metadata`.
    ImageMetadata(StreamId),
    /// `…/<Stream>_<i>/imu/data`.
    ImuData(StreamId),
    /// `…/<Stream>_<i>/imu/metadata`.
    ImuMetadata(StreamId),
    /// Anything else.
    Other,
}

fn split_num(s: &str) -> Option<(&str, u32)> {
    let (a, b) = s.rsplit_once('_')?;
    Some((a, b.parse().ok()?))
}

/// Classifies a topic name of a RealSense rosbag2 recording.
pub fn classify(topic: &str) -> Db3Topic {
    let parts: Vec<&str> = topic.trim_start_matches('/').split('/').collect();
    match parts.as_slice() {
        ["file_version"] => Db3Topic::FileVersion,
        [dev, "info"] if dev.starts_with("device_") => Db3Topic::DeviceInfo,
        [dev, sensor, rest @ ..] if dev.starts_with("device_") => {
            let Some(("sensor", s)) = split_num(sensor) else {
                return Db3Topic::Other;
            };
            match rest {
                ["info"] => Db3Topic::SensorInfo(s),
                ["option", name, "value"] => Db3Topic::SensorOption(s, (*name).to_string()),
                [stream, tail @ ..] => {
                    let Some((kind, index)) = split_num(stream) else {
                        return Db3Topic::Other;
                    };
                    let id = StreamId {
                        sensor: s,
                        kind: kind.to_string(),
                        index,
                    };
                    match tail {
                        ["info"] => Db3Topic::StreamInfo(id),
                        ["camera_info"] => Db3Topic::CameraInfo(id),
                        ["tf", g] => match g.strip_prefix("ref_").unwrap_or(g).parse() {
                            Ok(g) => Db3Topic::Tf(id, g),
                            Err(_) => Db3Topic::Other,
                        },
                        ["image", "data", ..] => Db3Topic::ImageData(id),
                        ["image", "metadata"] => Db3Topic::ImageMetadata(id),
                        ["imu", "data"] => Db3Topic::ImuData(id),
                        ["imu", "metadata"] => Db3Topic::ImuMetadata(id),
                        _ => Db3Topic::Other,
                    }
                }
                _ => Db3Topic::Other,
            }
        }
        _ => Db3Topic::Other,
    }
}

fn get<'a>(kv: &'a [(String, String)], key: &str) -> Result<&'a str, String> {
    kv.iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
        .ok_or_else(|| format!("missing key {key:?}"))
}

fn num<T: std::str::FromStr>(kv: &[(String, String)], key: &str) -> Result<T, String> {
    let v = get(kv, key)?;
    v.parse()
        .map_err(|_| format!("key {key:?}: cannot parse {v:?} as a number"))
}

fn list<const N: usize>(kv: &[(String, String)], key: &str) -> Result<[f32; N], String> {
    let v = get(kv, key)?;
    let vals: Vec<&str> = v.split(',').map(str::trim).collect();
    if vals.len() != N {
        return Err(format!(
            "key {key:?}: expected {N} values, found {}",
            vals.len()
        ));
    }
    let mut out = [0f32; N];
    for (o, s) in out.iter_mut().zip(vals) {
        *o = s
            .parse()
            .map_err(|_| format!("key {key:?}: cannot parse {s:?}"))?;
    }
    Ok(out)
}

/// Parses the SDK's `camera_info` string into intrinsics.
pub fn parse_intrinsics(s: &str) -> Result<Intrinsics, String> {
    let kv = cdr::key_values(s);
    let model_name = get(&kv, "model")?;
    Ok(Intrinsics {
        width: num(&kv, "width")?,
        height: num(&kv, "height")?,
        fx: num(&kv, "fx")?,
        fy: num(&kv, "fy")?,
        ppx: num(&kv, "ppx")?,
        ppy: num(&kv, "ppy")?,
        model: DistortionModel::parse(model_name).map_err(|e| e.to_string())?,
        coeffs: list::<5>(&kv, "coeffs")?,
    })
}

/// Parses the SDK's `tf` string (`rotation` column-major, `translation` in metres).
pub fn parse_extrinsics(s: &str) -> Result<Extrinsics, String> {
    let kv = cdr::key_values(s);
    Ok(Extrinsics {
        rotation: list::<9>(&kv, "rotation")?,
        translation: list::<3>(&kv, "translation")?,
    })
}

/// Frame number and SDK timestamp (ms) from a `…/metadata` string.
pub fn parse_frame_metadata(s: &str) -> Result<(u64, f64), String> {
    let kv = cdr::key_values(s);
    let n: u64 = num(&kv, "Frame number")?;
    let t: f64 = num(&kv, "timestamp")?;
    if !t.is_finite() {
        return Err(format!("timestamp {t} is not finite"));
    }
    Ok((n, t))
}

/// An SQLite error naming the file.
pub(crate) fn sql_err(path: &Path, source: rusqlite::Error) -> SourceError {
    SourceError::Sqlite {
        path: path.to_path_buf(),
        source,
    }
}

fn msg_err(path: &Path, topic: &str, reason: impl std::fmt::Display) -> SourceError {
    SourceError::Message {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        reason: reason.to_string(),
    }
}

/// One topic of the database.
#[derive(Debug, Clone)]
pub struct TopicRow {
    /// `topics.id`.
    pub id: i64,
    /// Topic name.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/msg/CompressedImage`.
    pub kind: String,
    /// Classification.
    pub topic: Db3Topic,
}

/// A database file shorter than its pages say (a truncated copy, an interrupted download).
///
/// SQLite refuses such a file as malformed unless `writable_schema` is on, and then reads
/// missing pages as corrupt (an error at the first row stored there) but a page cut in the
/// middle as zero-filled, which can make rows vanish or blobs end in zeros without an error.
/// So a damaged file is read in row-id (insertion) order, which walks the table front to back,
/// every row is checked (ids increasing, `NOT NULL` columns present), the newest row (the one
/// most likely to own the cut page) is left out when a page is cut, and the damage is
/// reported as an error after the frames.
#[derive(Debug, Clone)]
pub struct Damage {
    /// File length.
    pub file_len: u64,
    /// What is wrong.
    pub what: String,
    /// The file ends inside a page.
    pub mid_page: bool,
}

impl Damage {
    /// The error reported after the frames read before the damage.
    pub fn error(&self, path: &Path) -> SourceError {
        SourceError::Bag(super::BagError::Truncated {
            path: path.to_path_buf(),
            offset: self.file_len,
            what: self.what.clone(),
        })
    }
}

/// Compares the file length with the page size and page count in the SQLite header.
pub fn detect_damage(path: &Path) -> Result<Option<Damage>, SourceError> {
    let io = |source| SourceError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let file_len = f.metadata().map_err(io)?.len();
    let mut h = [0u8; 100];
    if std::io::Read::read_exact(&mut f, &mut h).is_err() {
        return Ok(Some(Damage {
            file_len,
            what: "file ends inside the 100-byte SQLite header".into(),
            mid_page: true,
        }));
    }
    let be32 = |o: usize| u32::from_be_bytes([h[o], h[o + 1], h[o + 2], h[o + 3]]);
    let page_size = match u16::from_be_bytes([h[16], h[17]]) {
        1 => 65536u64,
        n => u64::from(n),
    };
    if page_size < 512 {
        return Ok(None); // not a database sqlite would open; let it say so
    }
    // The header's page count is valid only when the two change counters agree.
    let declared = (be32(24) == be32(92)).then(|| u64::from(be32(28)) * page_size);
    let mid_page = file_len % page_size != 0;
    let short = declared.is_some_and(|d| d > file_len);
    if !mid_page && !short {
        return Ok(None);
    }
    Ok(Some(Damage {
        file_len,
        what: format!(
            "SQLite database cut short: {file_len} bytes{}, pages of {page_size} bytes; rows stored after the cut are lost",
            declared.map_or(String::new(), |d| format!(" of {d}"))
        ),
        mid_page,
    }))
}

/// Whether the connection was opened on a damaged file ([`Damage`]; `writable_schema` is
/// turned on for those alone), so queries must walk rows in id order.
pub fn is_damaged(conn: &Connection) -> bool {
    conn.pragma_query_value(None, "writable_schema", |r| r.get::<_, i64>(0))
        .is_ok_and(|v| v != 0)
}

/// A row of the `messages` table as [`super::rows::RowCursor`] reads it.
#[derive(Debug)]
pub struct IdRow {
    /// `messages.id`.
    pub id: i64,
    /// Record time (ns).
    pub timestamp: i64,
    /// `messages.topic_id`.
    pub topic_id: i64,
    /// Payload (wanted topics only; `None` for other topics or a message over the limit).
    pub data: Option<Vec<u8>>,
}

/// Reads and checks a row read in id order (`id, timestamp, topic_id, data, data IS NULL`):
/// ids must increase and the `NOT NULL` columns
/// be present, which is how rows zero-filled by SQLite on a truncated file show up.
pub fn read_id_row(
    path: &Path,
    row: &rusqlite::Row<'_>,
    last_id: i64,
) -> Result<IdRow, SourceError> {
    let get = |e| sql_err(path, e);
    let id: Option<i64> = row.get(0).map_err(get)?;
    let timestamp: Option<i64> = row.get(1).map_err(get)?;
    let topic_id: Option<i64> = row.get(2).map_err(get)?;
    let data: Option<Vec<u8>> = row.get(3).map_err(get)?;
    let data_null: bool = row.get(4).map_err(get)?;
    let damaged = |what: String| msg_err(path, "(messages table)", what);
    match (id, timestamp, topic_id) {
        (Some(id), Some(timestamp), Some(topic_id)) if id > last_id && !data_null => Ok(IdRow {
            id,
            timestamp,
            topic_id,
            data,
        }),
        _ => Err(damaged(format!(
            "damaged message row after id {last_id} (id {id:?}, topic {topic_id:?}, \
             timestamp {timestamp:?}, data {})",
            if data_null { "missing" } else { "present" }
        ))),
    }
}

/// Opens the database read-only and lists its topics; fails with [`SourceError::UnknownFormat`]
/// when the tables are not those of a rosbag2 file. A truncated file ([`Damage`]) is opened
/// so that the rows before the damage can be read.
pub fn open_db(path: &Path) -> Result<(Connection, Vec<TopicRow>), SourceError> {
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sql_err(path, e))?;
    if let Some(d) = detect_damage(path)? {
        tracing::warn!("{}: {}", path.display(), d.what);
        // Without it SQLite rejects the whole file when pages are missing.
        conn.pragma_update(None, "writable_schema", true)
            .map_err(|e| sql_err(path, e))?;
    }
    let tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")
        .and_then(|mut s| s.query_map([], |r| r.get(0))?.collect())
        .map_err(|e| sql_err(path, e))?;
    if !["topics", "messages"]
        .iter()
        .all(|t| tables.iter().any(|x| x == t))
    {
        return Err(SourceError::UnknownFormat {
            path: path.to_path_buf(),
            what: format!(
                "SQLite database without rosbag2 tables `topics` and `messages` (tables: {})",
                tables.join(", ")
            ),
        });
    }
    let topics = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .and_then(|mut s| {
            // Names read lossily: a damaged byte in one topic's row then costs that topic
            // (its name no longer classifies), not the whole database.
            let text = |r: &rusqlite::Row<'_>, i| -> rusqlite::Result<String> {
                let v = r.get_ref(i)?;
                let b = v.as_bytes().map_err(|e| {
                    rusqlite::Error::FromSqlConversionFailure(i, v.data_type(), Box::new(e))
                })?;
                Ok(String::from_utf8_lossy(b).into_owned())
            };
            s.query_map([], |r| {
                Ok((r.get::<_, i64>(0)?, text(r, 1)?, text(r, 2)?, text(r, 3)?))
            })?
            .collect::<Result<Vec<_>, _>>()
        })
        .map_err(|e| sql_err(path, e))?;
    let mut out = Vec::new();
    for (id, name, kind, ser) in topics {
        if ser != "cdr" {
            return Err(msg_err(
                path,
                &name,
                format!("serialization format {ser:?} (only cdr is read)"),
            ));
        }
        out.push(TopicRow {
            id,
            topic: classify(&name),
            name,
            kind,
        });
    }
    Ok((conn, out))
}

fn is_static(t: &Db3Topic) -> bool {
    matches!(
        t,
        Db3Topic::FileVersion
            | Db3Topic::DeviceInfo
            | Db3Topic::SensorInfo(_)
            | Db3Topic::SensorOption(..)
            | Db3Topic::StreamInfo(_)
            | Db3Topic::CameraInfo(_)
            | Db3Topic::Tf(..)
    )
}

fn id_list(ids: impl Iterator<Item = i64>) -> String {
    ids.map(|i| i.to_string()).collect::<Vec<_>>().join(",")
}

/// Reads the static description (device, sensors, options, streams) from the static topics.
pub fn read_metadata(
    path: &Path,
    conn: &Connection,
    topics: &[TopicRow],
) -> Result<BagMetadata, SourceError> {
    read_metadata_past_damage(path, conn, topics).map(|(meta, ..)| meta)
}

/// [`read_metadata`], and the damage read past on the way: rows that could not be read
/// (which the frame pass, walking the same table, meets again), and static messages that do
/// not decode, left out of the description — `(description, rows, messages)`.
pub fn read_metadata_past_damage(
    path: &Path,
    conn: &Connection,
    topics: &[TopicRow],
) -> Result<(BagMetadata, Vec<DamagedRange>, Vec<DamagedRange>), SourceError> {
    let by_id: HashMap<i64, &TopicRow> = topics
        .iter()
        .filter(|t| is_static(&t.topic))
        .map(|t| (t.id, t))
        .collect();
    let mut meta = BagMetadata::default();
    let (mut damage, mut bad) = (Vec::new(), Vec::new());
    if by_id.is_empty() {
        return Ok((meta, damage, bad));
    }
    let damaged = is_damaged(conn);
    let truncation = if damaged { detect_damage(path)? } else { None };
    let mut rows = RowCursor::new(conn, &id_list(by_id.keys().copied()), truncation.as_ref());
    loop {
        let batch = rows.next_batch(conn, path)?;
        if batch.is_empty() {
            break;
        }
        for item in batch {
            let r = match item {
                RowItem::Row(r) => r,
                RowItem::Damaged { first, last, what } => {
                    damage.push(DamagedRange::new(
                        DamageLocation::Rows { first, last },
                        what,
                    ));
                    continue;
                }
                // The static topics come first; the frame pass reports the damage after the
                // frames before it.
                RowItem::End(e) => {
                    tracing::debug!(
                        "{}: static topics read up to the damage: {e}",
                        path.display()
                    );
                    return Ok((meta, damage, bad));
                }
            };
            let Some(t) = by_id.get(&r.topic_id) else {
                continue;
            };
            let result = match &r.data {
                Some(data) => absorb(&mut meta, &t.topic, data),
                None => Err("message too large".to_string()),
            };
            if let Err(e) = result {
                // A damaged static message is left out; what it described may be missing.
                let location = DamageLocation::Rows {
                    first: r.id,
                    last: r.id,
                };
                bad.push(DamagedRange::new(
                    location,
                    msg_err(path, &t.name, e).to_string(),
                ));
            }
        }
    }
    Ok((meta, damage, bad))
}

fn absorb(meta: &mut BagMetadata, topic: &Db3Topic, data: &[u8]) -> Result<(), String> {
    if let Db3Topic::FileVersion = topic {
        meta.file_version = Some(cdr::read_u32(data).map_err(|e| e.to_string())?);
        return Ok(());
    }
    let s = cdr::read_string(data).map_err(|e| e.to_string())?;
    match topic {
        Db3Topic::DeviceInfo => meta.device_info.extend(cdr::key_values(&s)),
        Db3Topic::SensorInfo(n) => {
            if let Some((_, v)) = cdr::key_values(&s).into_iter().find(|(k, _)| k == "Name") {
                meta.sensor_names.insert(*n, v);
            }
        }
        Db3Topic::SensorOption(n, name) => {
            let v: f32 = s
                .trim()
                .parse()
                .map_err(|_| format!("option value {s:?} is not a number"))?;
            meta.options.entry(*n).or_default().insert(name.clone(), v);
        }
        Db3Topic::StreamInfo(id) => {
            let kv = cdr::key_values(&s);
            let m = meta.streams.entry(id.clone()).or_default();
            m.fps = num(&kv, "fps")?;
            m.encoding = get(&kv, "encoding")?.to_string();
        }
        Db3Topic::CameraInfo(id) => {
            let k = parse_intrinsics(&s)?;
            meta.streams.entry(id.clone()).or_default().intrinsics = Some(k);
        }
        Db3Topic::Tf(id, g) => {
            let e = parse_extrinsics(&s)?;
            meta.streams.entry(id.clone()).or_default().tf = Some((*g, e));
        }
        _ => {}
    }
    Ok(())
}

/// Streams the per-frame metadata messages (images and IMU) in record order, calling
/// `visit(stream, is_image, frame_number, timestamp_ms)` for each; no pixels are decoded.
/// Rows that cannot be read and messages that do not decode are read past and handed to
/// `damaged` where they are met; a truncated database ends with its error after all messages
/// before it.
pub fn scan_frame_metadata(
    path: &Path,
    conn: &Connection,
    topics: &[TopicRow],
    mut visit: impl FnMut(&StreamId, bool, u64, f64),
    mut damaged: impl FnMut(DamagedRange),
) -> Result<(), SourceError> {
    let by_id: HashMap<i64, (&TopicRow, &StreamId, bool)> = topics
        .iter()
        .filter_map(|t| match &t.topic {
            Db3Topic::ImageMetadata(id) => Some((t.id, (t, id, true))),
            Db3Topic::ImuMetadata(id) => Some((t.id, (t, id, false))),
            _ => None,
        })
        .collect();
    if by_id.is_empty() {
        return Ok(());
    }
    let truncation = if is_damaged(conn) {
        detect_damage(path)?
    } else {
        None
    };
    let mut rows = RowCursor::new(conn, &id_list(by_id.keys().copied()), truncation.as_ref());
    loop {
        let batch = rows.next_batch(conn, path)?;
        if batch.is_empty() {
            return Ok(());
        }
        for item in batch {
            let r = match item {
                RowItem::Row(r) => r,
                RowItem::Damaged { first, last, what } => {
                    damaged(DamagedRange::new(
                        DamageLocation::Rows { first, last },
                        what,
                    ));
                    continue;
                }
                RowItem::End(e) => return Err(e),
            };
            let Some((t, id, is_image)) = by_id.get(&r.topic_id) else {
                continue;
            };
            let parsed = match &r.data {
                Some(data) => cdr::read_string(data)
                    .map_err(|e| e.to_string())
                    .and_then(|s| parse_frame_metadata(&s)),
                None => Err("message too large".to_string()),
            };
            match parsed {
                Ok((n, ts)) => visit(id, *is_image, n, ts),
                Err(e) => {
                    let location = DamageLocation::Rows {
                        first: r.id,
                        last: r.id,
                    };
                    damaged(DamagedRange::new(
                        location,
                        msg_err(path, &t.name, e).to_string(),
                    ));
                }
            }
        }
    }
}

/// What the frame pass does with a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    ColorData,
    ColorMeta,
    DepthData,
    DepthMeta,
    AccelData,
    AccelMeta,
    GyroData,
    GyroMeta,
}

/// A decoded message waiting for its metadata.
#[derive(Debug)]
enum Waiting {
    Color(RgbImage),
    Depth(DepthImage),
    Imu([f32; 3]),
    /// An image whose data row was damaged: its metadata row names the frame lost.
    Lost,
}

/// The image stream of a waiting slot (0 colour, 1 depth).
fn stream_of(slot: usize) -> Stream {
    if slot == 0 {
        Stream::Color
    } else {
        Stream::Depth
    }
}

/// A RealSense rosbag2 (`.db3`) recording as a stream of paired frames.
pub struct RealSenseDb3 {
    path: PathBuf,
    conn: Connection,
    meta: BagMetadata,
    depth_units: f32,
    roles: HashMap<i64, (Role, String)>,
    rows: RowCursor,
    batch: VecDeque<RowItem>,
    /// Set for a truncated file: rows are read in id order and this is reported at the end.
    damage: Option<Damage>,
    /// A read error that ends the rows (a truncated file's damaged page), reported after the
    /// frames before it.
    read_error: Option<SourceError>,
    /// Static messages that do not decode, reported with the frames' damage.
    static_damage: Vec<DamagedRange>,
    waiting: [Option<Waiting>; 4],
    frames: FrameAssembly,
    /// Data messages that never got their metadata message.
    orphans: u64,
    /// First and last message timestamps (ns), for progress.
    time_span: Option<(i64, i64)>,
    /// The record time of the last row read (ns), for progress.
    position: i64,
}

impl std::fmt::Debug for RealSenseDb3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RealSenseDb3")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// An error from the static description of a database whose description was damaged: it
/// names the damage, which is the likelier cause.
fn described_by_damage(path: &Path, damage: &[DamagedRange], e: SourceError) -> SourceError {
    match damage.first() {
        Some(d) => msg_err(
            path,
            "(messages table)",
            format!(
                "damaged {}: {} (the recording's description is damaged, and without it: {e})",
                d.location, d.what
            ),
        ),
        None => e,
    }
}

impl RealSenseDb3 {
    /// Opens a recording: reads topics and static description, prepares the frame pass.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let (conn, topics) = open_db(path)?;
        let (meta, rows, bad) = read_metadata_past_damage(path, &conn, &topics)?;
        let all: Vec<DamagedRange> = rows.into_iter().chain(bad.iter().cloned()).collect();
        Self::with_metadata(path, conn, &topics, meta, bad)
            .map_err(|e| described_by_damage(path, &all, e))
    }

    fn with_metadata(
        path: &Path,
        conn: Connection,
        topics: &[TopicRow],
        meta: BagMetadata,
        static_damage: Vec<DamagedRange>,
    ) -> Result<Self, SourceError> {
        let p = || path.to_path_buf();
        let missing = |stream: &'static str| SourceError::MissingStream {
            path: p(),
            stream,
            found: topics
                .iter()
                .map(|t| t.name.clone())
                .collect::<Vec<_>>()
                .join(", "),
        };
        let (depth_id, depth) = meta.stream("Depth").ok_or_else(|| missing("depth"))?;
        let (color_id, color) = meta.stream("Color").ok_or_else(|| missing("colour"))?;
        let calib_err = |what: String| SourceError::Calibration { path: p(), what };
        let depth_intr = depth
            .intrinsics
            .ok_or_else(|| calib_err("depth stream has no camera_info".into()))?;
        let color_intr = color
            .intrinsics
            .ok_or_else(|| calib_err("colour stream has no camera_info".into()))?;
        let depth_to_color = depth_to_color_from_tf(depth.tf, color.tf).map_err(calib_err)?;
        let depth_units = match meta.depth_units() {
            Some(u) if u > 0.0 => u,
            _ => {
                tracing::warn!("{}: no Depth_Units option; using 0.001", path.display());
                0.001
            }
        };
        let mut roles = HashMap::new();
        for t in topics {
            let role = match &t.topic {
                Db3Topic::ImageData(id) if id == color_id => Role::ColorData,
                Db3Topic::ImageMetadata(id) if id == color_id => Role::ColorMeta,
                Db3Topic::ImageData(id) if id == depth_id => Role::DepthData,
                Db3Topic::ImageMetadata(id) if id == depth_id => Role::DepthMeta,
                Db3Topic::ImuData(id) if id.kind == "Accel" => Role::AccelData,
                Db3Topic::ImuMetadata(id) if id.kind == "Accel" => Role::AccelMeta,
                Db3Topic::ImuData(id) if id.kind == "Gyro" => Role::GyroData,
                Db3Topic::ImuMetadata(id) if id.kind == "Gyro" => Role::GyroMeta,
                _ => continue,
            };
            roles.insert(t.id, (role, t.name.clone()));
        }
        let damage = if is_damaged(&conn) {
            detect_damage(path)?
        } else {
            None
        };
        let rows = RowCursor::new(&conn, &id_list(roles.keys().copied()), damage.as_ref());
        let pairer = Pairer::new(Pairer::<(), ()>::tolerance_for_fps(color.fps, depth.fps));
        let fps = (color.fps, depth.fps);
        // Only for progress: a damaged file may not answer, which is fine.
        let time_span = conn
            .query_row(
                "SELECT MIN(timestamp), MAX(timestamp) FROM messages",
                [],
                |r| Ok((r.get::<_, Option<i64>>(0)?, r.get::<_, Option<i64>>(1)?)),
            )
            .ok()
            .and_then(|(a, b)| Some((a?, b?)))
            .filter(|(a, b)| b > a);
        let calibration = Arc::new(Calibration {
            color: color_intr,
            depth: depth_intr,
            depth_to_color,
            depth_aligned_to_color: false,
        });
        Ok(Self {
            path: p(),
            conn,
            meta,
            depth_units,
            roles,
            rows,
            batch: VecDeque::new(),
            damage,
            read_error: None,
            static_damage,
            waiting: [None, None, None, None],
            frames: FrameAssembly::new(pairer, calibration, path, fps),
            orphans: 0,
            time_span,
            position: i64::MIN,
        })
    }

    /// The static description read at open.
    pub fn metadata(&self) -> &BagMetadata {
        &self.meta
    }

    /// Data messages dropped because no metadata message (frame timestamp) followed them.
    pub fn orphaned_messages(&self) -> u64 {
        self.orphans
    }

    /// Handles one row; `Ok(false)` at the end of the database. Rows that cannot be read and
    /// messages that do not decode are damage: they cost their frames, not the run.
    fn read_message(&mut self) -> Result<bool, SourceError> {
        for d in std::mem::take(&mut self.static_damage) {
            self.frames.damaged(d.location, d.what, [None, None]);
        }
        if self.batch.is_empty() && self.read_error.is_none() {
            match self.rows.next_batch(&self.conn, &self.path) {
                Ok(b) => self.batch.extend(b),
                Err(e) => self.read_error = Some(e),
            }
        }
        let r = match self.batch.pop_front() {
            Some(RowItem::Row(r)) => r,
            Some(RowItem::Damaged { first, last, what }) => {
                self.frames
                    .damaged(DamageLocation::Rows { first, last }, what, [None, None]);
                return Ok(true);
            }
            Some(RowItem::End(e)) => {
                self.read_error = Some(e);
                return Ok(true);
            }
            None => {
                return match (self.read_error.take(), self.damage.take()) {
                    (Some(e), _) => Err(e),
                    (None, Some(d)) => Err(d.error(&self.path)),
                    (None, None) => Ok(false),
                };
            }
        };
        self.position = r.timestamp;
        let Some((role, name)) = self.roles.get(&r.topic_id) else {
            return Ok(true);
        };
        let (role, name) = (*role, name.clone());
        if let Err(e) = self.absorb_row(role, &name, r.data) {
            let location = DamageLocation::Rows {
                first: r.id,
                last: r.id,
            };
            self.frames.damaged(location, e.to_string(), [None, None]);
            // The image's own metadata row follows and names the frame it cost.
            match role {
                Role::ColorData => self.waiting[0] = Some(Waiting::Lost),
                Role::DepthData => self.waiting[1] = Some(Waiting::Lost),
                _ => {}
            }
        }
        Ok(true)
    }

    /// Decodes one message into the frame assembly.
    fn absorb_row(
        &mut self,
        role: Role,
        name: &str,
        data: Option<Vec<u8>>,
    ) -> Result<(), SourceError> {
        let path = &self.path;
        let data = data.ok_or_else(|| msg_err(path, name, "message too large"))?;
        let slot = match role {
            Role::ColorData | Role::ColorMeta => 0,
            Role::DepthData | Role::DepthMeta => 1,
            Role::AccelData | Role::AccelMeta => 2,
            Role::GyroData | Role::GyroMeta => 3,
        };
        let err = |e: String| msg_err(path, name, e);
        let waiting = match role {
            Role::ColorData => {
                let m = CompressedImage::read(&data).map_err(|e| err(e.to_string()))?;
                let k = &self.frames.calibration().color;
                let img = if self.frames.wants_pixels() {
                    pngdec::decode_rgb(m.data, u64::from(k.width) * u64::from(k.height))
                        .map_err(err)?
                } else {
                    RgbImage::without_pixels(k.width, k.height)
                };
                Some(Waiting::Color(img))
            }
            Role::DepthData => {
                let m = CompressedImage::read(&data).map_err(|e| err(e.to_string()))?;
                // `compressedDepth` payloads start with a 12-byte config header (format,
                // two quantisation floats) before the PNG signature.
                let png = if m.data.starts_with(b"\x89PNG") {
                    m.data
                } else if m.format.contains("compressedDepth") && m.data.len() > 12 {
                    &m.data[12..]
                } else {
                    return Err(err(format!("depth format {:?} is not PNG", m.format)));
                };
                let k = &self.frames.calibration().depth;
                if !self.frames.wants_pixels() {
                    Some(Waiting::Depth(DepthImage::without_pixels(
                        k.width,
                        k.height,
                        self.depth_units,
                    )))
                } else {
                    let d = pngdec::decode_depth(png, u64::from(k.width) * u64::from(k.height))
                        .map_err(err)?;
                    Some(Waiting::Depth(DepthImage {
                        width: d.width,
                        height: d.height,
                        data: d.data,
                        scale: self.depth_units,
                    }))
                }
            }
            Role::AccelData | Role::GyroData => {
                let imu = Imu::read(&data).map_err(|e| err(e.to_string()))?;
                let v = if role == Role::AccelData {
                    imu.linear_acceleration
                } else {
                    imu.angular_velocity
                };
                Some(Waiting::Imu(v.map(|x| x as f32)))
            }
            _ => None,
        };
        // After damage a missing partner is what the damage cost, not news.
        let damaged = !self.frames.damage().is_empty();
        if let Some(w) = waiting {
            if self.waiting[slot].replace(w).is_some() {
                self.orphans += 1;
                if damaged {
                    tracing::debug!("{}: {name}: data message without metadata", path.display());
                } else {
                    tracing::warn!("{}: {name}: data message without metadata", path.display());
                }
            }
            return Ok(());
        }
        // A metadata message: completes the data message before it.
        let s = cdr::read_string(&data).map_err(|e| err(e.to_string()))?;
        let (frame_number, t) = parse_frame_metadata(&s).map_err(err)?;
        match self.waiting[slot].take() {
            Some(Waiting::Color(item)) => self.frames.push_color(Pending {
                t,
                frame_number,
                item,
            }),
            Some(Waiting::Depth(item)) => self.frames.push_depth(Pending {
                t,
                frame_number,
                item,
            }),
            Some(Waiting::Imu(xyz)) => {
                let s = ImuSample {
                    timestamp_ms: t,
                    frame_number,
                    xyz,
                };
                if slot == 2 {
                    self.frames.accel.push_back(s);
                } else {
                    self.frames.gyro.push_back(s);
                }
            }
            Some(Waiting::Lost) => self.frames.push_lost(stream_of(slot), t, frame_number),
            // Damage since this stream's last image cost the data row: the frame is lost.
            None if slot < 2 && self.frames.pending(stream_of(slot)) => {
                self.frames.push_lost(stream_of(slot), t, frame_number)
            }
            None if damaged => {
                tracing::debug!("{}: {name}: metadata without data", path.display())
            }
            None => tracing::warn!("{}: {name}: metadata without data", path.display()),
        }
        Ok(())
    }
}

impl MessagePump for RealSenseDb3 {
    fn assembly(&mut self) -> &mut FrameAssembly {
        &mut self.frames
    }

    fn pump(&mut self) -> Result<bool, SourceError> {
        self.read_message()
    }

    fn at_end(&mut self) {
        // Metadata messages whose data never came.
        self.orphans += self.waiting.iter_mut().filter_map(Option::take).count() as u64;
    }
}

impl Source for RealSenseDb3 {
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
        "RealSense rosbag2 (sqlite)"
    }

    fn decode_only(&mut self, range: std::ops::Range<u64>) {
        self.frames.decode_only(range);
    }

    fn progress(&self) -> Option<f64> {
        let (a, b) = self.time_span?;
        if self.frames.input_ended() {
            return Some(1.0);
        }
        Some(((self.position.max(a) - a) as f64 / (b - a) as f64).clamp(0.0, 1.0))
    }

    fn damage(&self) -> Vec<DamagedRange> {
        self.frames.damage().to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_sdk_topics() {
        let c = StreamId {
            sensor: 1,
            kind: "Color".into(),
            index: 0,
        };
        assert_eq!(
            classify("/device_0/sensor_1/Color_0/image/data/compressed"),
            Db3Topic::ImageData(c.clone())
        );
        assert_eq!(
            classify("/device_0/sensor_1/Color_0/tf/ref_1"),
            Db3Topic::Tf(c.clone(), 1)
        );
        assert_eq!(
            classify("/device_0/sensor_1/Color_0/camera_info"),
            Db3Topic::CameraInfo(c)
        );
        assert_eq!(classify("/tf_static"), Db3Topic::Other);
    }

    #[test]
    fn parses_sdk_strings() {
        let k = parse_intrinsics(
            "width=424;height=240;fx=193.25;ppx=212.625;fy=193;ppy=118.875;model=Brown Conrady;coeffs=0,0,0,0,0",
        )
        .expect("intrinsics");
        assert_eq!((k.width, k.fx, k.fy, k.ppy), (424, 193.25, 193.0, 118.875));
        assert!(parse_intrinsics("width=4;model=None")
            .unwrap_err()
            .contains("height"));
        assert_eq!(
            parse_frame_metadata("Frame number=502;timestamp=1719000000033.333252;x=1;"),
            Ok((502, 1_719_000_000_000.0 + 100.0 / 3.0)) // t0 + 1/30 s, printed with 6 decimals
        );
        assert!(parse_extrinsics("rotation=1,0;translation=0,0,0")
            .unwrap_err()
            .contains("expected 9"));
    }
}
