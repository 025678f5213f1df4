//! MCAP session log → per-frame rows, read by topic and JSON field name only (layout
//! [`crate::sink::topics`], version 3 and earlier; field names from [`crate::record::field`]), so logs of older tool versions keep working and custom
//! directions are discovered from the field names.
//!
//! The file is streamed record by record (it may be far larger than memory would like and may
//! have been cut short by a crash): everything up to the first damaged or missing byte is
//! kept, and [`Session::problems`] says why the log is incomplete.

use crate::record::{field, Status};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde_json::Value;

use super::ReportError;
use crate::sink::topics;

/// One scalar field of an arm record.
#[derive(Debug, Clone, PartialEq)]
pub enum Scalar {
    /// A JSON number (f64, exactly as parsed).
    Num(f64),
    /// A JSON boolean.
    Bool(bool),
    /// A JSON string.
    Str(String),
}

/// One `/frame/status` message.
#[derive(Debug, Clone)]
pub struct FrameRow {
    /// Frame index in the capture.
    pub frame: u64,
    /// Log time (ns, the frame's capture time).
    pub time_ns: u64,
    /// Status name (`assessed`, `partial`, `skipped`, `no_person`, …).
    pub status: String,
    /// Why the frame was not (fully) assessed.
    pub reason: String,
}

/// One `/arm/<side>/assessment` message.
#[derive(Debug, Clone)]
pub struct ArmRow {
    /// Frame index.
    pub frame: u64,
    /// Log time (ns).
    pub time_ns: u64,
    /// The arm's status for this frame.
    pub status: String,
    /// Why the arm was not assessed.
    pub reason: String,
    /// Scalar fields as (column index into [`ArmLog::columns`], value).
    pub values: Vec<(u32, Scalar)>,
}

impl ArmRow {
    /// True when the arm was assessed in this frame.
    pub fn assessed(&self) -> bool {
        self.status == Status::Assessed.name()
    }
}

/// All records of one arm.
#[derive(Debug, Clone, Default)]
pub struct ArmLog {
    /// `right`, `left`, … as in the topic name.
    pub side: String,
    /// Names of the scalar fields seen, in first-seen order.
    pub columns: Vec<String>,
    index: HashMap<String, u32>,
    /// Records in file order.
    pub records: Vec<ArmRow>,
}

impl ArmLog {
    fn column(&mut self, name: &str) -> u32 {
        if let Some(&i) = self.index.get(name) {
            return i;
        }
        let i = self.columns.len() as u32;
        self.columns.push(name.to_string());
        self.index.insert(name.to_string(), i);
        i
    }

    /// Index of a column by name.
    pub fn column_index(&self, name: &str) -> Option<u32> {
        self.index.get(name).copied()
    }

    /// The numeric value of column `col` in `rec`.
    pub fn num(rec: &ArmRow, col: Option<u32>) -> Option<f64> {
        match Self::get(rec, col)? {
            Scalar::Num(x) => Some(*x),
            _ => None,
        }
    }

    /// The value of column `col` in `rec`.
    pub fn get(rec: &ArmRow, col: Option<u32>) -> Option<&Scalar> {
        let col = col?;
        let i = rec.values.binary_search_by_key(&col, |v| v.0).ok()?;
        Some(&rec.values[i].1)
    }
}

/// A direction found in the log.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionInfo {
    /// Label as in the field names (`h3`, `v0`, …).
    pub label: String,
    /// Clock hour, for clock directions.
    pub hour: Option<f64>,
}

/// A session log as read.
#[derive(Debug, Clone, Default)]
pub struct Session {
    /// The file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// The `manipulens` metadata record (written at the start).
    pub meta: BTreeMap<String, String>,
    /// The `manipulens.end` metadata record (written at the end; absent after a crash).
    pub end: Option<BTreeMap<String, String>>,
    /// `/frame/status` messages in file order.
    pub frames: Vec<FrameRow>,
    /// Per arm (right first, then left, then others by name).
    pub arms: Vec<ArmLog>,
    /// Directions, in the order of the session options (else as discovered).
    pub directions: Vec<DirectionInfo>,
    /// Why the log is incomplete; empty for a complete log.
    pub problems: Vec<String>,
    /// Fields that could not be interpreted (message count per topic), e.g. invalid JSON.
    pub unreadable_messages: BTreeMap<String, u64>,
}

impl Session {
    /// True when the log ends with its footer and nothing is missing.
    pub fn complete(&self) -> bool {
        self.problems.is_empty()
    }

    /// Time of the first frame (ns), the origin of the report's time axes.
    pub fn t0_ns(&self) -> u64 {
        let a = self.frames.iter().map(|f| f.time_ns).min();
        let b = self
            .arms
            .iter()
            .flat_map(|a| a.records.iter().map(|r| r.time_ns))
            .min();
        match (a, b) {
            (Some(a), Some(b)) => a.min(b),
            (a, b) => a.or(b).unwrap_or(0),
        }
    }

    /// The session options (the metadata's `options` JSON), if readable.
    pub fn options(&self) -> Option<Value> {
        self.meta
            .get("options")
            .and_then(|s| serde_json::from_str(s).ok())
    }

    /// The arm log of `side`.
    pub fn arm(&self, side: &str) -> Option<&ArmLog> {
        self.arms.iter().find(|a| a.side == side)
    }
}

/// Reads a session log, tolerating a truncated or damaged tail.
pub fn read_session(path: &Path) -> Result<Session, ReportError> {
    let file = File::open(path).map_err(|source| ReportError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut session = Session {
        path: path.to_path_buf(),
        bytes,
        ..Default::default()
    };
    let mut state = ReadState::default();
    let stream_end = read_parallel(file, |item| state.item(item, &mut session));
    let mut problems = Vec::new();
    match stream_end {
        StreamEnd::Clean if state.footer => {}
        StreamEnd::Clean => problems.push("the log ends without its footer".to_string()),
        StreamEnd::Damaged(e) => problems.push(format!(
            "the log is cut short or damaged ({e}); everything before the damage was read"
        )),
        StreamEnd::Io(e) => {
            return Err(ReportError::Open {
                path: path.to_path_buf(),
                source: e,
            })
        }
    }
    if !state.header && !starts_with_magic(path) {
        return Err(ReportError::NotALog {
            path: path.to_path_buf(),
            message: "no MCAP magic at the start".into(),
        });
    }
    if session.meta.is_empty() && session.frames.is_empty() && session.arms.is_empty() {
        // A log cut before its first chunk still deserves a report that says so.
        problems.push("the log holds no manipulens session data".into());
    }
    match &session.end {
        None => problems.push(
            "the end-of-session record is missing (the run was killed or crashed)".to_string(),
        ),
        Some(end) => {
            if let Some(n) = end.get("frames_in").and_then(|s| s.parse::<u64>().ok()) {
                if (session.frames.len() as u64) < n {
                    problems.push(format!(
                        "{} of {n} frame statuses are in the log",
                        session.frames.len()
                    ));
                }
            }
            if end.get("interrupted").is_some_and(|s| s == "true") {
                problems.push("the run was interrupted (Ctrl-C)".into());
            }
            if let Some(e) = end.get("input_error") {
                problems.push(format!("the input ended with an error: {e}"));
            }
        }
    }
    session.problems = problems;
    // Arms the session assessed but never logged a record for (e.g. every frame skipped).
    let sides: Vec<String> = session
        .options()
        .and_then(|o| o.get("arms").cloned())
        .and_then(|a| serde_json::from_value(a).ok())
        .unwrap_or_default();
    for side in sides {
        if session.arm(&side).is_none() {
            session.arms.push(ArmLog {
                side,
                ..Default::default()
            });
        }
    }
    session.arms.sort_by_key(|a| {
        (
            match a.side.as_str() {
                "right" => 0,
                "left" => 1,
                _ => 2,
            },
            a.side.clone(),
        )
    });
    session.directions = directions(&session);
    Ok(session)
}

fn starts_with_magic(path: &Path) -> bool {
    let mut buf = [0u8; 8];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut buf))
        .is_ok()
        && buf == mcap::MAGIC
}

enum StreamEnd {
    Clean,
    Damaged(String),
    Io(std::io::Error),
}

/// What the reader hands on, in file order.
enum Item {
    /// A record other than a message (owned).
    Record(Record<'static>),
    /// A JSON message, parsed (None: not valid JSON).
    Json {
        channel: u16,
        time_ns: u64,
        value: Option<JsonObject>,
    },
}

/// A JSON object flattened to its scalar fields: 3-element numeric arrays (3-D points) become
/// `<key>_x/_y/_z`, other arrays and objects (matrices) are skipped. Parsed this way rather than
/// into a `serde_json::Value` tree, which costs a map and an allocation per field.
#[derive(Debug, Default)]
struct JsonObject(Vec<(String, Scalar)>);

impl JsonObject {
    fn get(&self, key: &str) -> Option<&Scalar> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }
    fn str(&self, key: &str) -> Option<&str> {
        match self.get(key)? {
            Scalar::Str(s) => Some(s),
            _ => None,
        }
    }
    fn index(&self, key: &str) -> Option<u64> {
        match self.get(key)? {
            Scalar::Num(x) if *x >= 0.0 && x.fract() == 0.0 && *x < 9.0e15 => Some(*x as u64),
            _ => None,
        }
    }
}

/// One JSON value as far as [`JsonObject`] keeps it.
enum Field {
    Scalar(Scalar),
    Triple([f64; 3]),
    Other,
}

impl<'de> serde::Deserialize<'de> for Field {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Field;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Bool(v)))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Num(v as f64)))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Num(v as f64)))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Num(v)))
            }
            fn visit_str<E>(self, v: &str) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Str(v.to_string())))
            }
            fn visit_string<E>(self, v: String) -> Result<Field, E> {
                Ok(Field::Scalar(Scalar::Str(v)))
            }
            fn visit_unit<E>(self) -> Result<Field, E> {
                Ok(Field::Other)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Field, A::Error> {
                let mut xs = [0.0; 3];
                let mut n = 0usize;
                let mut numeric = true;
                while let Some(f) = seq.next_element::<Field>()? {
                    match f {
                        Field::Scalar(Scalar::Num(x)) if n < 3 => xs[n] = x,
                        _ => numeric = false,
                    }
                    n += 1;
                }
                Ok(if numeric && n == 3 {
                    Field::Triple(xs)
                } else {
                    Field::Other
                })
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Field, A::Error> {
                while m
                    .next_entry::<serde::de::IgnoredAny, serde::de::IgnoredAny>()?
                    .is_some()
                {}
                Ok(Field::Other)
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de> serde::Deserialize<'de> for JsonObject {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = JsonObject;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut m: A,
            ) -> Result<JsonObject, A::Error> {
                let mut out = Vec::with_capacity(m.size_hint().unwrap_or(96));
                while let Some(k) = m.next_key::<String>()? {
                    match m.next_value::<Field>()? {
                        Field::Scalar(v) => out.push((k, v)),
                        Field::Triple(xs) => {
                            for (axis, x) in AXES.iter().zip(xs) {
                                out.push((format!("{k}_{axis}"), Scalar::Num(x)));
                            }
                        }
                        Field::Other => {}
                    }
                }
                Ok(JsonObject(out))
            }
        }
        d.deserialize_map(V)
    }
}

/// Feeds every record of the file to `f` (chunks whole), stopping at the first error.
fn stream_records(mut file: File, mut f: impl FnMut(Record<'_>) -> bool) -> StreamEnd {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(false)
            .with_emit_chunks(true)
            // Chunks are a few MiB; a corrupt length must not make us allocate gigabytes.
            .with_record_length_limit(1 << 30),
    );
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let want = n.max(1 << 20);
                let buf = reader.insert(want);
                let got = loop {
                    match file.read(buf) {
                        Ok(k) => break k,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return StreamEnd::Io(e),
                    }
                };
                reader.notify_read(got);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(r) => {
                        if !f(r) {
                            return StreamEnd::Clean;
                        }
                    }
                    Err(e) => return StreamEnd::Damaged(e.to_string()),
                }
            }
            Err(e) => return StreamEnd::Damaged(e.to_string()),
        }
    }
    StreamEnd::Clean
}

/// The records of one chunk: decompressed, JSON messages parsed. Protobuf messages (images,
/// scenes: most of the bytes) are skipped without a copy; no topic this reader uses has them.
fn unpack_chunk(header: mcap::records::ChunkHeader, data: &[u8]) -> (Vec<Item>, Option<String>) {
    let plain;
    let records: &[u8] = match header.compression.as_str() {
        "" => data,
        "zstd" => {
            let cap = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
            if cap > 1 << 30 {
                return (Vec::new(), Some("chunk too large".into()));
            }
            match zstd::bulk::decompress(data, cap) {
                Ok(v) => {
                    plain = v;
                    &plain
                }
                Err(e) => return (Vec::new(), Some(format!("zstd: {e}"))),
            }
        }
        // Other compressions: the library's (copying) chunk reader.
        _ => return unpack_chunk_generic(header, data),
    };
    let mut items = Vec::new();
    let mut rest = records;
    while !rest.is_empty() {
        if rest.len() < 9 {
            return (items, Some("chunk ends inside a record".into()));
        }
        let opcode = rest[0];
        let len = u64::from_le_bytes(rest[1..9].try_into().unwrap_or([0; 8]));
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|n| rest.get(9..9usize.saturating_add(n)))
        else {
            return (items, Some("chunk ends inside a record".into()));
        };
        rest = &rest[9 + body.len()..];
        if opcode == mcap::records::op::MESSAGE {
            // channel u16, sequence u32, log time u64, publish time u64, data.
            if body.len() >= 22 && body.get(22) == Some(&b'{') {
                let channel = u16::from_le_bytes([body[0], body[1]]);
                let time_ns = u64::from_le_bytes(body[6..14].try_into().unwrap_or([0; 8]));
                items.push(Item::Json {
                    channel,
                    time_ns,
                    value: serde_json::from_slice(&body[22..]).ok(),
                });
            }
            continue;
        }
        match mcap::parse_record(opcode, body) {
            Ok(r) => items.push(Item::Record(r.into_owned())),
            Err(e) => return (items, Some(e.to_string())),
        }
    }
    (items, None)
}

fn unpack_chunk_generic(
    header: mcap::records::ChunkHeader,
    data: &[u8],
) -> (Vec<Item>, Option<String>) {
    let mut items = Vec::new();
    let reader = match mcap::read::ChunkReader::new(header, data) {
        Ok(r) => r,
        Err(e) => return (items, Some(e.to_string())),
    };
    for r in reader {
        match r {
            Ok(Record::Message { header, data }) => {
                if data.first() == Some(&b'{') {
                    items.push(Item::Json {
                        channel: header.channel_id,
                        time_ns: header.log_time,
                        value: serde_json::from_slice(&data).ok(),
                    });
                }
            }
            Ok(other) => items.push(Item::Record(other.into_owned())),
            Err(e) => return (items, Some(e.to_string())),
        }
    }
    (items, None)
}

/// Streams the file with chunk decompression and JSON parsing spread over the cores, handing
/// the items to `f` in file order.
fn read_parallel(file: File, mut f: impl FnMut(Item)) -> StreamEnd {
    use std::sync::mpsc::{channel, sync_channel};
    use std::sync::{Arc, Mutex};
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .clamp(1, 8);
    type Job = (u64, mcap::records::ChunkHeader, Vec<u8>);
    type Done = (u64, Vec<Item>, Option<String>);
    std::thread::scope(|scope| {
        let (job_tx, job_rx) = sync_channel::<Job>(workers * 2);
        let job_rx = Arc::new(Mutex::new(job_rx));
        let (done_tx, done_rx) = channel::<Done>();
        for _ in 0..workers {
            let rx = Arc::clone(&job_rx);
            let tx = done_tx.clone();
            scope.spawn(move || loop {
                let job = rx.lock().map(|r| r.recv());
                let Ok(Ok((seq, header, data))) = job else {
                    break;
                };
                let (items, err) = unpack_chunk(header, &data);
                if tx.send((seq, items, err)).is_err() {
                    break;
                }
            });
        }
        let reader_done = done_tx.clone();
        let reader = scope.spawn(move || {
            let mut seq = 0u64;
            let end = stream_records(file, |r| {
                let ok = match r {
                    Record::Chunk { header, data } => {
                        job_tx.send((seq, header, data.into_owned())).is_ok()
                    }
                    // Unchunked files: messages outside chunks.
                    Record::Message { header, data } => {
                        let items = if data.first() == Some(&b'{') {
                            vec![Item::Json {
                                channel: header.channel_id,
                                time_ns: header.log_time,
                                value: serde_json::from_slice(&data).ok(),
                            }]
                        } else {
                            Vec::new()
                        };
                        reader_done.send((seq, items, None)).is_ok()
                    }
                    other => reader_done
                        .send((seq, vec![Item::Record(other.into_owned())], None))
                        .is_ok(),
                };
                seq += 1;
                ok
            });
            (seq, end)
        });
        drop(done_tx);
        // Reassemble in file order; stop at the first damaged chunk.
        let mut pending: BTreeMap<u64, (Vec<Item>, Option<String>)> = BTreeMap::new();
        let mut next = 0u64;
        let mut damaged: Option<String> = None;
        for (seq, items, err) in done_rx.iter() {
            pending.insert(seq, (items, err));
            while let Some((items, err)) = pending.remove(&next) {
                next += 1;
                if damaged.is_some() {
                    continue;
                }
                items.into_iter().for_each(&mut f);
                damaged = err;
            }
        }
        let (_, end) = reader
            .join()
            .unwrap_or((0, StreamEnd::Damaged("reader thread panicked".into())));
        match (damaged, end) {
            (_, StreamEnd::Io(e)) => StreamEnd::Io(e),
            (Some(e), _) => StreamEnd::Damaged(e),
            (None, end) => end,
        }
    })
}

#[derive(Default)]
struct ReadState {
    header: bool,
    footer: bool,
    /// Channel id → what it carries.
    channels: HashMap<u16, Topic>,
}

#[derive(Clone)]
enum Topic {
    Status,
    Arm(usize),
    Other,
}

impl ReadState {
    fn record(&mut self, record: Record<'_>, s: &mut Session) {
        match record {
            Record::Header(_) => self.header = true,
            Record::Footer(_) => self.footer = true,
            Record::Channel(c) => {
                let topic = if c.topic == topics::FRAME_STATUS {
                    Topic::Status
                } else if let Some(side) = c
                    .topic
                    .strip_prefix("/arm/")
                    .and_then(|t| t.strip_suffix("/assessment"))
                {
                    let i = match s.arms.iter().position(|a| a.side == side) {
                        Some(i) => i,
                        None => {
                            s.arms.push(ArmLog {
                                side: side.to_string(),
                                ..Default::default()
                            });
                            s.arms.len() - 1
                        }
                    };
                    Topic::Arm(i)
                } else {
                    Topic::Other
                };
                self.channels.insert(c.id, topic);
            }
            Record::Metadata(m) => {
                if m.name == "manipulens" {
                    s.meta = m.metadata;
                } else if m.name == "manipulens.end" {
                    s.end = Some(m.metadata);
                }
            }
            _ => {}
        }
    }

    fn item(&mut self, item: Item, s: &mut Session) {
        let (channel, t, value) = match item {
            Item::Record(r) => return self.record(r, s),
            Item::Json {
                channel,
                time_ns,
                value,
            } => (channel, time_ns, value),
        };
        let Some(topic) = self.channels.get(&channel) else {
            return;
        };
        match topic {
            Topic::Status => match value.as_ref().and_then(|v| parse_status(v, t)) {
                Some(f) => s.frames.push(f),
                None => {
                    *s.unreadable_messages
                        .entry(topics::FRAME_STATUS.into())
                        .or_default() += 1
                }
            },
            Topic::Arm(i) => {
                let arm = &mut s.arms[*i];
                if !value.is_some_and(|v| parse_arm(v, t, arm)) {
                    *s.unreadable_messages
                        .entry(format!("/arm/{}/assessment", arm.side))
                        .or_default() += 1;
                }
            }
            Topic::Other => {}
        }
    }
}

fn parse_status(v: &JsonObject, time_ns: u64) -> Option<FrameRow> {
    Some(FrameRow {
        frame: v.index(field::FRAME)?,
        time_ns,
        status: v.str(field::STATUS)?.to_string(),
        reason: v.str(field::REASON).unwrap_or("").to_string(),
    })
}

/// Axis suffixes of short numeric arrays (3-D points) expanded into scalar columns.
const AXES: [&str; 3] = ["x", "y", "z"];

fn parse_arm(v: JsonObject, time_ns: u64, arm: &mut ArmLog) -> bool {
    let Some(frame) = v.index(field::FRAME) else {
        return false;
    };
    let mut rec = ArmRow {
        frame,
        time_ns,
        status: v.str(field::STATUS).unwrap_or("").to_string(),
        reason: v.str(field::REASON).unwrap_or("").to_string(),
        values: Vec::with_capacity(v.0.len()),
    };
    for (k, val) in v.0 {
        if [field::FRAME, field::STATUS, field::REASON, field::SIDE].contains(&k.as_str()) {
            continue;
        }
        let c = arm.column(&k);
        rec.values.push((c, val));
    }
    // Sorted by column for the binary search in `ArmLog::get`.
    rec.values.sort_unstable_by_key(|v| v.0);
    arm.records.push(rec);
    true
}

/// The clock hour of a label `h<hour>`.
pub fn hour_of_label(label: &str) -> Option<f64> {
    label
        .strip_prefix('h')
        .and_then(|h| h.parse::<f64>().ok())
        .filter(|h| h.is_finite())
}

/// Directions: the options' list where the log has it, plus any others found in field names
/// (`r_<label>` with a matching `l_<label>`).
fn directions(s: &Session) -> Vec<DirectionInfo> {
    let mut out: Vec<DirectionInfo> = s
        .options()
        .and_then(|o| o.pointer("/assess/directions").cloned())
        .and_then(|d| d.as_array().cloned())
        .unwrap_or_default()
        .iter()
        .filter_map(|d| {
            let label = d.get("label")?.as_str()?.to_string();
            let hour = d
                .get("hour")
                .and_then(Value::as_f64)
                .or_else(|| hour_of_label(&label));
            Some(DirectionInfo { label, hour })
        })
        .collect();
    let mut found = Vec::new();
    for arm in &s.arms {
        for c in &arm.columns {
            if let Some(label) = field::r_label(c) {
                if arm.column_index(&field::l(label)).is_some()
                    && !out.iter().any(|d| d.label == label)
                    && !found.iter().any(|d: &DirectionInfo| d.label == label)
                {
                    found.push(DirectionInfo {
                        label: label.to_string(),
                        hour: hour_of_label(label),
                    });
                }
            }
        }
    }
    found.sort_by(|a, b| {
        (a.hour.is_none(), a.hour.unwrap_or(0.0), &a.label)
            .partial_cmp(&(b.hour.is_none(), b.hour.unwrap_or(0.0), &b.label))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out.extend(found);
    out
}
