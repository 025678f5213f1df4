//! MCAP files read front to back, past damage: the records a rosbag2 MCAP bag needs
//! (schemas, channels, messages, chunks of them) from the file, one decompressed chunk in
//! memory.
//!
//! A record is an opcode, a `u64` length and its content. The content of every record used
//! is parsed here with bounds checks against the record (no length read from the file is
//! trusted for an allocation beyond the record itself); a chunk is decompressed (none, zstd,
//! lz4) to the size its header declares and checked against its CRC when it has one.
//!
//! A record that fails is damage: the file is scanned from the next byte for the next
//! plausible record — a known opcode, a length that fits the file and content that parses
//! (a chunk's header with a known compression and a records length that adds up, a channel
//! on a declared schema, a message on a declared channel …) — and reading resumes there; a
//! damaged record inside a chunk is read past to the next plausible record of the chunk.
//! The damage is reported with its byte range ([`McapWalker::take_damage`]). A length that
//! runs past the end with no valid record after it, or a file without its footer, is
//! truncation: every message before it, then the error.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::rosbag1::BagError;
use super::SourceError;

/// Largest record accepted (bounds the reader's buffers).
pub const MAX_RECORD_BYTES: u64 = 1 << 30;
/// The MCAP magic at both ends of the file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Bytes a scan looks at for one candidate record.
const SCAN_NEED: usize = 9 + 4096;

const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_DATA_END: u8 = 0x0F;

/// A channel as declared.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name (the ROS 2 message type), empty when the schema is unknown.
    pub schema: String,
    /// `cdr`, …
    pub message_encoding: String,
}

/// What the walker hands out.
#[derive(Debug)]
pub enum Item {
    /// A channel was declared (in the data or the summary section).
    Channel(ChannelInfo),
    /// A message: channel id and payload.
    Message(u16, Vec<u8>),
}

/// Damage read past: bytes `[start, end)`, what was wrong, and how many messages of each
/// channel a damaged chunk held when the message index records after it say so.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapDamage {
    /// First damaged byte.
    pub start: u64,
    /// Where reading resumed.
    pub end: u64,
    /// What was wrong.
    pub what: String,
    /// Channel id → messages the damaged chunk held (from its message index records).
    pub messages: BTreeMap<u16, u64>,
}

/// A little-endian reader over a record's content.
struct Fields<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn new(b: &'a [u8]) -> Self {
        Fields { b, at: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| format!("field of {n} bytes runs past the record"))?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16, String> {
        let s = self.take(2)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }
    fn u32(&mut self) -> Result<u32, String> {
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self) -> Result<u64, String> {
        let s = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let s = self.take(n)?;
        String::from_utf8(s.to_vec()).map_err(|_| "string is not UTF-8".to_string())
    }
    fn rest(&self) -> &'a [u8] {
        &self.b[self.at..]
    }
}

/// A schema's id and name.
fn parse_schema(b: &[u8]) -> Result<(u16, String), String> {
    let mut f = Fields::new(b);
    let id = f.u16()?;
    let name = f.string()?;
    let _encoding = f.string()?;
    let n = f.u32()? as usize;
    f.take(n)?;
    if !f.rest().is_empty() {
        return Err("schema record longer than its fields".into());
    }
    Ok((id, name))
}

/// A channel: id, schema id, topic, message encoding.
fn parse_channel(b: &[u8]) -> Result<(u16, u16, String, String), String> {
    let mut f = Fields::new(b);
    let id = f.u16()?;
    let schema = f.u16()?;
    let topic = f.string()?;
    let encoding = f.string()?;
    let n = f.u32()? as usize;
    f.take(n)?;
    if !f.rest().is_empty() {
        return Err("channel record longer than its fields".into());
    }
    Ok((id, schema, topic, encoding))
}

/// A message: channel id and payload.
fn parse_message(b: &[u8]) -> Result<(u16, &[u8]), String> {
    let mut f = Fields::new(b);
    let channel = f.u16()?;
    f.take(4 + 8 + 8)?;
    Ok((channel, f.rest()))
}

/// A chunk's header: uncompressed size, CRC, compression; and its records as stored.
fn parse_chunk(b: &[u8]) -> Result<(u64, u32, String, &[u8]), String> {
    let mut f = Fields::new(b);
    let start = f.u64()?;
    let end = f.u64()?;
    if start > end {
        return Err(format!("chunk ends ({end}) before it starts ({start})"));
    }
    let size = f.u64()?;
    let crc = f.u32()?;
    let compression = f.string()?;
    let n = f.u64()?;
    let rest = f.rest();
    if n != rest.len() as u64 {
        return Err(format!(
            "chunk records of {n} bytes in a record with {} left",
            rest.len()
        ));
    }
    if !matches!(compression.as_str(), "" | "zstd" | "lz4") {
        return Err(format!("unknown chunk compression {compression:?}"));
    }
    if size > MAX_RECORD_BYTES {
        return Err(format!("chunk claims {size} uncompressed bytes"));
    }
    Ok((size, crc, compression, rest))
}

/// Decompresses a chunk's records into `out` and checks them against the CRC.
fn decompress(
    compression: &str,
    data: &[u8],
    size: u64,
    crc: u32,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    let size = usize::try_from(size).map_err(|_| "chunk too large")?;
    let got = match compression {
        "" => {
            out.clear();
            out.extend_from_slice(data);
            out.len()
        }
        "lz4" => super::lz4frame::decode_into(data, out, size)
            .map_err(|e| format!("lz4 chunk does not decode: {e}"))?,
        "zstd" => {
            out.clear();
            let d = zstd::stream::read::Decoder::new(data)
                .map_err(|e| format!("zstd chunk does not decode: {e}"))?;
            d.take(size as u64 + 1)
                .read_to_end(out)
                .map_err(|e| format!("zstd chunk does not decode: {e}"))?
        }
        other => return Err(format!("unknown chunk compression {other:?}")),
    };
    if got != size {
        return Err(format!(
            "chunk decompresses to {got} bytes, its header says {size}"
        ));
    }
    if crc != 0 {
        let c = crc32fast::hash(&out[..got]);
        if c != crc {
            return Err(format!("chunk CRC {c:#010x}, its header says {crc:#010x}"));
        }
    }
    Ok(())
}

/// Why a top-level record could not be read (as in the bag reader).
enum Fail {
    /// A length runs past the end of the file.
    Overrun(String),
    /// The record is damaged.
    Corrupt(String),
    /// The record's content is damaged, but its length holds: a plausible record follows at
    /// this offset.
    Contents(String, u64),
}

/// MCAP records from a file, front to back, past damage (see the module docs).
pub struct McapWalker {
    path: PathBuf,
    file: BufReader<File>,
    file_len: u64,
    /// Offset of the next top-level record.
    pos: u64,
    /// Offset the buffered file is at.
    file_pos: u64,
    started: bool,
    done: bool,
    footer_seen: bool,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
    /// The current chunk's records, the read position in them, its file range.
    chunk: Vec<u8>,
    chunk_len: usize,
    chunk_pos: usize,
    chunk_range: (u64, u64),
    record: Vec<u8>,
    damage: Vec<McapDamage>,
    open_damage: Option<McapDamage>,
    /// The file range of the last message handed out.
    msg_range: (u64, u64),
    /// The channels the summary section declares (read once damage is met, which may have
    /// cost the records that declared them in the data section).
    summary_channels: Option<HashMap<u16, ChannelInfo>>,
    /// The open damage began at a chunk: the message index records after it count what it
    /// held.
    open_is_chunk: bool,
    /// Items to hand out before reading on (a channel declared by the summary, before its
    /// first message).
    queued: std::collections::VecDeque<Item>,
}

impl std::fmt::Debug for McapWalker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapWalker")
            .field("path", &self.path)
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

/// Whether `head` is the MCAP magic with at most one byte damaged.
pub fn magic_is_damaged_at_most_once(head: &[u8]) -> bool {
    head.len() >= MAGIC.len() && head.iter().zip(MAGIC).filter(|(a, b)| a != b).count() <= 1
}

impl McapWalker {
    /// Opens an MCAP file.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let io = |source| SourceError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        Ok(McapWalker {
            path: path.to_path_buf(),
            file: BufReader::with_capacity(1 << 16, file),
            file_len,
            pos: 0,
            file_pos: 0,
            started: false,
            done: false,
            footer_seen: false,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            chunk: Vec::new(),
            chunk_len: 0,
            chunk_pos: 0,
            chunk_range: (0, 0),
            record: Vec::new(),
            damage: Vec::new(),
            open_damage: None,
            msg_range: (0, 0),
            summary_channels: None,
            open_is_chunk: false,
            queued: std::collections::VecDeque::new(),
        })
    }

    /// The damage read past since the last call.
    pub fn take_damage(&mut self) -> Vec<McapDamage> {
        std::mem::take(&mut self.damage)
    }

    /// The file bytes that held the last message (its chunk's, for a message in a chunk).
    pub fn message_range(&self) -> (u64, u64) {
        self.msg_range
    }

    /// How much of the file has been read, in `[0, 1]`.
    pub fn progress(&self) -> f64 {
        if self.file_len == 0 {
            1.0
        } else {
            (self.pos as f64 / self.file_len as f64).clamp(0.0, 1.0)
        }
    }

    fn truncated(&self, offset: u64, what: &str) -> SourceError {
        SourceError::Bag(BagError::Truncated {
            path: self.path.clone(),
            offset,
            what: what.to_string(),
        })
    }

    fn io(&self, source: std::io::Error) -> SourceError {
        SourceError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Reads `buf.len()` bytes at `at`.
    fn read_at(&mut self, at: u64, buf: &mut [u8]) -> Result<(), SourceError> {
        if at != self.file_pos {
            let delta = at as i128 - self.file_pos as i128;
            match i64::try_from(delta) {
                Ok(d) => self.file.seek_relative(d),
                Err(_) => self.file.seek(SeekFrom::Start(at)).map(|_| ()),
            }
            .map_err(|e| self.io(e))?;
        }
        self.file.read_exact(buf).map_err(|e| self.io(e))?;
        self.file_pos = at + buf.len() as u64;
        Ok(())
    }

    fn note_damage(&mut self, start: u64, end: u64, what: String) {
        self.load_summary_channels();
        match &mut self.open_damage {
            Some(d) => d.end = d.end.max(end),
            None => {
                self.open_damage = Some(McapDamage {
                    start,
                    end,
                    what,
                    messages: BTreeMap::new(),
                });
            }
        }
    }

    fn close_damage(&mut self) {
        self.open_is_chunk = false;
        if let Some(d) = self.open_damage.take() {
            self.damage.push(d);
        }
    }

    /// Reads the schemas and channels of the summary section, which the footer locates (none
    /// when the footer or the summary is damaged, or the file has none).
    fn load_summary_channels(&mut self) {
        if self.summary_channels.is_some() {
            return;
        }
        let found = self.read_summary_channels().unwrap_or_default();
        self.summary_channels = Some(found);
    }

    fn read_summary_channels(&mut self) -> Option<HashMap<u16, ChannelInfo>> {
        // Footer: opcode, length 20, summary start, summary offset start, CRC; then the magic.
        const FOOTER: u64 = 1 + 8 + 20;
        let at = self.file_len.checked_sub(FOOTER + MAGIC.len() as u64)?;
        let mut footer = [0u8; FOOTER as usize];
        self.read_at(at, &mut footer).ok()?;
        let mut f = Fields::new(&footer);
        let (op, len, start) = (f.take(1).ok()?[0], f.u64().ok()?, f.u64().ok()?);
        if op != OP_FOOTER || len != 20 || start == 0 || start >= at {
            return None;
        }
        let mut summary = vec![0u8; usize::try_from(at - start).ok()?];
        self.read_at(start, &mut summary).ok()?;
        let (mut schemas, mut channels) = (HashMap::new(), HashMap::new());
        let mut f = Fields::new(&summary);
        while !f.rest().is_empty() {
            let op = f.take(1).ok()?[0];
            let n = usize::try_from(f.u64().ok()?).ok()?;
            let rec = f.take(n).ok()?;
            match op {
                OP_SCHEMA => {
                    if let Ok((id, name)) = parse_schema(rec) {
                        schemas.insert(id, name);
                    }
                }
                OP_CHANNEL => {
                    if let Ok((id, schema, topic, message_encoding)) = parse_channel(rec) {
                        let schema = schemas.get(&schema).cloned().unwrap_or_default();
                        let c = ChannelInfo {
                            id,
                            topic,
                            schema,
                            message_encoding,
                        };
                        channels.insert(id, c);
                    }
                }
                _ => {}
            }
        }
        Some(channels)
    }

    /// Channel `id` as declared so far, or by the summary section (read once damage was met).
    pub fn channel_info(&self, id: u16) -> Option<&ChannelInfo> {
        self.channels
            .get(&id)
            .or_else(|| self.summary_channels.as_ref()?.get(&id))
    }

    /// Whether messages on channel `id` can be read: declared so far, or by the summary once
    /// damage was met.
    fn channel_known(&self, id: u16) -> bool {
        self.channels.contains_key(&id)
            || self
                .summary_channels
                .as_ref()
                .is_some_and(|m| m.contains_key(&id))
    }

    /// A message on channel `id`: when only the summary declares it (damage cost its record),
    /// the declaration is handed out first. `Err` for a channel nothing declares.
    fn message_channel(&mut self, id: u16) -> Result<(), String> {
        if self.channels.contains_key(&id) {
            return Ok(());
        }
        match self.summary_channels.as_ref().and_then(|m| m.get(&id)) {
            Some(c) => {
                let c = c.clone();
                self.channels.insert(id, c.clone());
                self.queued.push_back(Item::Channel(c));
                Ok(())
            }
            None => Err(format!("message on undeclared channel {id}")),
        }
    }

    /// The next channel or message; `Ok(None)` at the end. After an error (truncation, a
    /// failing disk) the walker is finished.
    pub fn next_item(&mut self) -> Result<Option<Item>, SourceError> {
        if let Some(item) = self.queued.pop_front() {
            return Ok(Some(item));
        }
        if self.done {
            return Ok(None);
        }
        let r = self.advance();
        if !matches!(r, Ok(Some(_))) {
            self.done = true;
            self.close_damage();
        }
        r
    }

    fn advance(&mut self) -> Result<Option<Item>, SourceError> {
        if !self.started {
            self.started = true;
            let mut head = [0u8; 8];
            if self.file_len < 8 {
                return Err(self.truncated(0, "file shorter than the MCAP magic"));
            }
            self.read_at(0, &mut head)?;
            if !magic_is_damaged_at_most_once(&head) {
                return Err(SourceError::UnknownFormat {
                    path: self.path.clone(),
                    what: "not an MCAP file (magic missing)".into(),
                });
            }
            self.pos = 8;
            if head != *MAGIC {
                self.note_damage(0, 8, "damaged MCAP magic".into());
                self.close_damage();
            }
        }
        loop {
            if let Some(item) = self.next_in_chunk() {
                return Ok(Some(item));
            }
            if self.footer_seen {
                return Ok(None);
            }
            if self.pos >= self.file_len {
                return Err(self.truncated(self.pos, "file ends before the MCAP footer"));
            }
            let start = self.pos;
            let failed = match self.record_at(start) {
                Ok(Some(item)) => return Ok(Some(item)),
                Ok(None) => continue,
                Err(f) => f,
            };
            // A chunk's message index records follow it: they tell what a lost one held.
            let mut op = [0u8; 1];
            let chunk = self.read_at(start, &mut op).is_ok() && op[0] == OP_CHUNK;
            let (what, overrun) = match failed {
                Fail::Overrun(w) => (w, true),
                Fail::Corrupt(w) => (w, false),
                Fail::Contents(w, end) => {
                    self.note_damage(start, end, w);
                    self.open_is_chunk |= chunk;
                    self.pos = end;
                    continue;
                }
            };
            match self.scan(start + 1)? {
                Some(at) => {
                    self.note_damage(start, at, what);
                    self.open_is_chunk |= chunk;
                    self.pos = at;
                }
                // A length past the end with nothing valid after it: the file was cut.
                None if overrun => {
                    self.close_damage();
                    return Err(self.truncated(start, &what));
                }
                None => {
                    self.note_damage(start, self.file_len, what);
                    self.close_damage();
                    self.pos = self.file_len;
                    self.footer_seen = true;
                }
            }
        }
    }

    /// Reads the top-level record at `start`: a channel or an unchunked message, or `None`
    /// after anything else (a chunk is loaded and its records are handed out next).
    fn record_at(&mut self, start: u64) -> Result<Option<Item>, Fail> {
        let left = self.file_len - start;
        if left < 9 {
            return Err(Fail::Overrun(format!("record at byte {start} cut short")));
        }
        let mut head = [0u8; 9];
        self.read_at(start, &mut head)
            .map_err(|e| Fail::Overrun(e.to_string()))?;
        let op = head[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(l);
        if len > left - 9 {
            return Err(Fail::Overrun(format!(
                "record at byte {start} claims {len} bytes, {} left in the file",
                left - 9
            )));
        }
        if len > MAX_RECORD_BYTES {
            return Err(Fail::Corrupt(format!(
                "record of {len} bytes exceeds {MAX_RECORD_BYTES}"
            )));
        }
        let end = start + 9 + len;
        match op {
            OP_SCHEMA | OP_CHANNEL | OP_MESSAGE | OP_CHUNK => {}
            OP_FOOTER => {
                if self.file_len - end < MAGIC.len() as u64 {
                    return Err(Fail::Overrun("file ends inside the closing magic".into()));
                }
                self.pos = end;
                self.footer_seen = true;
                self.close_damage();
                return Ok(None);
            }
            OP_MESSAGE_INDEX if self.open_is_chunk && len <= 16 << 20 => {
                // Right after a lost chunk: how many messages of a channel it held.
                let mut rec = vec![0u8; len as usize];
                self.read_at(start + 9, &mut rec)
                    .map_err(|e| Fail::Overrun(e.to_string()))?;
                let mut f = Fields::new(&rec);
                if let (Ok(channel), Ok(n)) = (f.u16(), f.u32()) {
                    if n as usize == f.rest().len() && n % 16 == 0 {
                        if let Some(d) = &mut self.open_damage {
                            *d.messages.entry(channel).or_default() += u64::from(n / 16);
                            d.end = end;
                        }
                    }
                }
                self.pos = end;
                return Ok(None);
            }
            OP_HEADER | OP_MESSAGE_INDEX | 0x08..=OP_DATA_END => {
                self.pos = end;
                self.close_damage();
                return Ok(None);
            }
            other => return Err(Fail::Corrupt(format!("unknown record opcode {other:#04x}"))),
        }
        let mut rec = std::mem::take(&mut self.record);
        rec.resize(len as usize, 0);
        let read = self.read_at(start + 9, &mut rec);
        let r = match read {
            Err(e) => Err(Fail::Overrun(e.to_string())),
            Ok(()) => match self.absorb(op, &rec, (start, end)) {
                Ok(item) => Ok(item),
                Err(w) if self.plausible_at(end).unwrap_or(false) => Err(Fail::Contents(w, end)),
                Err(w) => Err(Fail::Corrupt(w)),
            },
        };
        self.record = rec;
        let item = r?;
        self.pos = end;
        self.close_damage();
        Ok(item)
    }

    /// A schema, channel, message or chunk record's content.
    fn absorb(&mut self, op: u8, rec: &[u8], range: (u64, u64)) -> Result<Option<Item>, String> {
        match op {
            OP_SCHEMA => {
                let (id, name) = parse_schema(rec)?;
                self.schemas.insert(id, name);
                Ok(None)
            }
            OP_CHANNEL => self.channel(rec).map(Some),
            OP_MESSAGE => {
                let (channel, data) = parse_message(rec)?;
                self.message_channel(channel)?;
                self.msg_range = range;
                Ok(Some(
                    self.queue_behind(Item::Message(channel, data.to_vec())),
                ))
            }
            _ => {
                let (size, crc, compression, data) = parse_chunk(rec)?;
                let mut out = std::mem::take(&mut self.chunk);
                let r = decompress(&compression, data, size, crc, &mut out);
                self.chunk = out;
                r?;
                self.chunk_len = size as usize;
                self.chunk_pos = 0;
                self.chunk_range = range;
                Ok(None)
            }
        }
    }

    /// `item`, or the first queued item with `item` queued behind it.
    fn queue_behind(&mut self, item: Item) -> Item {
        match self.queued.pop_front() {
            Some(first) => {
                self.queued.push_back(item);
                first
            }
            None => item,
        }
    }

    fn channel(&mut self, rec: &[u8]) -> Result<Item, String> {
        let (id, schema_id, topic, message_encoding) = parse_channel(rec)?;
        let schema = self.schemas.get(&schema_id).cloned().unwrap_or_default();
        let c = ChannelInfo {
            id,
            topic,
            schema,
            message_encoding,
        };
        self.channels.insert(id, c.clone());
        Ok(Item::Channel(c))
    }

    /// The next channel or message of the current chunk; damaged records in it are read
    /// past to the next plausible one.
    fn next_in_chunk(&mut self) -> Option<Item> {
        while self.chunk_pos < self.chunk_len {
            let at = self.chunk_pos;
            let parsed = self.inner_at(at);
            match parsed {
                Ok((next, item)) => {
                    self.chunk_pos = next;
                    if let Some(item) = item {
                        return Some(item);
                    }
                }
                Err(what) => {
                    self.load_summary_channels();
                    let buf = &self.chunk[..self.chunk_len];
                    let next = (at + 1..buf.len())
                        .find(|&p| self.plausible_inner(&buf[p..]))
                        .unwrap_or(buf.len());
                    let (start, end) = self.chunk_range;
                    self.damage.push(McapDamage {
                        start,
                        end,
                        what: format!("chunk at byte {start}, record at chunk byte {at}: {what}"),
                        messages: BTreeMap::new(),
                    });
                    self.chunk_pos = next;
                }
            }
        }
        None
    }

    /// The record at `at` of the current chunk: where the next one starts, and the item.
    fn inner_at(&mut self, at: usize) -> Result<(usize, Option<Item>), String> {
        let buf = &self.chunk[..self.chunk_len];
        let head = buf.get(at..at + 9).ok_or("record cut short")?;
        let op = head[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(l);
        let end = (at as u64 + 9)
            .checked_add(len)
            .filter(|&e| e <= buf.len() as u64)
            .ok_or("record runs past the chunk")? as usize;
        let rec = buf[at + 9..end].to_vec();
        let item = match op {
            OP_SCHEMA => {
                let (id, name) = parse_schema(&rec)?;
                self.schemas.insert(id, name);
                None
            }
            OP_CHANNEL => Some(self.channel(&rec)?),
            OP_MESSAGE => {
                let (channel, data) = parse_message(&rec)?;
                self.message_channel(channel)?;
                self.msg_range = self.chunk_range;
                Some(self.queue_behind(Item::Message(channel, data.to_vec())))
            }
            other => return Err(format!("record opcode {other:#04x} in a chunk")),
        };
        Ok((end, item))
    }

    /// Whether `b` (inside a chunk) starts with a plausible schema, channel or message.
    fn plausible_inner(&self, b: &[u8]) -> bool {
        let Some(head) = b.get(..9) else {
            return false;
        };
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(l);
        let Some(rec) = usize::try_from(len)
            .ok()
            .and_then(|n| b.get(9..9usize.checked_add(n)?))
        else {
            return false;
        };
        match head[0] {
            OP_SCHEMA => parse_schema(rec).is_ok(),
            OP_CHANNEL => parse_channel(rec).is_ok(),
            OP_MESSAGE => parse_message(rec).is_ok_and(|(c, _)| self.channel_known(c)),
            _ => false,
        }
    }

    /// Scans from byte `from` for the next plausible top-level record; `None` at the end.
    fn scan(&mut self, from: u64) -> Result<Option<u64>, SourceError> {
        let mut at = from;
        let mut win: Vec<u8> = Vec::new();
        let mut base = from;
        while at < self.file_len {
            // Keep the window holding [at, at + SCAN_NEED) (or to the end of the file).
            let want_end = (at + SCAN_NEED as u64).min(self.file_len);
            if at < base || want_end > base + win.len() as u64 {
                let start = at;
                let end = (start + (1 << 16).max(SCAN_NEED as u64)).min(self.file_len);
                win.resize((end - start) as usize, 0);
                self.read_at(start, &mut win)?;
                base = start;
            }
            let off = (at - base) as usize;
            if self.plausible_record(&win[off..], at)? {
                return Ok(Some(at));
            }
            at += 1;
        }
        Ok(None)
    }

    /// Whether a plausible record (or the footer's end) starts at byte `at`.
    fn plausible_at(&mut self, at: u64) -> Result<bool, SourceError> {
        if at >= self.file_len {
            return Ok(false);
        }
        let n = (self.file_len - at).min(SCAN_NEED as u64) as usize;
        let mut b = vec![0u8; n];
        self.read_at(at, &mut b)?;
        self.plausible_record(&b, at)
    }

    /// Whether `b` (the file from byte `at`) starts with a record that looks valid.
    fn plausible_record(&mut self, b: &[u8], at: u64) -> Result<bool, SourceError> {
        let Some(head) = b.get(..9) else {
            return Ok(false);
        };
        let op = head[0];
        let mut l = [0u8; 8];
        l.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(l);
        if len > self.file_len - at - 9 || len > MAX_RECORD_BYTES {
            return Ok(false);
        }
        let mut whole = usize::try_from(len)
            .ok()
            .and_then(|n| b.get(9..9usize.checked_add(n)?))
            .map(<[u8]>::to_vec);
        if whole.is_none() && matches!(op, OP_SCHEMA | OP_CHANNEL) && len <= 1 << 20 {
            // A long schema (message definitions run to kilobytes): read it whole.
            let mut rec = vec![0u8; len as usize];
            self.read_at(at + 9, &mut rec)?;
            whole = Some(rec);
        }
        let whole = whole.as_deref();
        Ok(match op {
            OP_CHUNK => {
                // The header is at the front; the records length must add up.
                let mut f = Fields::new(&b[9..]);
                (|| -> Result<bool, String> {
                    let (s, e) = (f.u64()?, f.u64()?);
                    let size = f.u64()?;
                    f.u32()?;
                    let c = f.string()?;
                    let n = f.u64()?;
                    Ok(s <= e
                        && size <= MAX_RECORD_BYTES
                        && matches!(c.as_str(), "" | "zstd" | "lz4")
                        && (8 + 8 + 8 + 4 + 4 + c.len() as u64 + 8).checked_add(n) == Some(len))
                })()
                .unwrap_or(false)
            }
            OP_MESSAGE => {
                len >= 22 && b.len() >= 11 && self.channel_known(u16::from_le_bytes([b[9], b[10]]))
            }
            OP_SCHEMA => whole.is_some_and(|r| parse_schema(r).is_ok()),
            OP_CHANNEL => whole.is_some_and(|r| {
                parse_channel(r).is_ok_and(|(_, s, t, _)| {
                    t.starts_with('/') && (s == 0 || self.schemas.contains_key(&s))
                })
            }),
            OP_MESSAGE_INDEX => whole.is_some_and(|r| {
                let mut f = Fields::new(r);
                f.u16().is_ok()
                    && f.u32()
                        .is_ok_and(|n| n as usize == f.rest().len() && n % 16 == 0)
            }),
            OP_DATA_END => len == 4,
            OP_FOOTER => len == 20,
            _ => false,
        })
    }
}
