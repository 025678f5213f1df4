//! Streaming reader for ROS1 bag files, format 2.0.
//!
//! A bag is a magic line (`#ROSBAG V2.0\n`) followed by records: `u32` header length, header
//! fields (`u32` length + `name=value`), `u32` data length, data. The record kinds used here are
//! the bag header (op 3, padded to 4 KiB), chunks (op 5; `compression` = `none`, `lz4` — the
//! LZ4 *frame* format — or `bz2`), connections (op 7) and messages (op 2, inside chunks); index
//! records (ops 4 and 6) at the end are skipped.
//!
//! Design: the reader walks the file front to back and holds one decompressed chunk at a time,
//! so memory is bounded by the largest chunk whatever the file size, and it needs no index —
//! a truncated or still-being-written bag yields every message before the damage, then one
//! [`BagError::Truncated`]. Every length read from the file is checked against the bytes left
//! in the file (compressed data) or a hard cap ([`MAX_CHUNK_BYTES`], decompressed data) before
//! anything is allocated, and decompression output grows only with data actually produced, so
//! a header claiming 4 GB costs nothing. The trade-off is that random access by time is not
//! offered (the pipeline consumes captures sequentially).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// Largest decompressed chunk accepted (the SDK writes chunks of a few MB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Largest record header accepted (connection headers carry message definitions of a few KB).
const MAX_HEADER_BYTES: u64 = 16 << 20;
const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Errors of the bag reader; each names the file and the byte offset of the problem.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file could not be opened or read.
    #[error("{path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file does not start with the ROS bag 2.0 magic.
    #[error("{path}: not a ROS1 bag v2.0 (magic line missing)")]
    NotABag {
        /// File.
        path: PathBuf,
    },
    /// The file ends inside a record.
    #[error("{path}: truncated at byte {offset}: {what}")]
    Truncated {
        /// File.
        path: PathBuf,
        /// Offset of the record that is cut short.
        offset: u64,
        /// What was being read.
        what: String,
    },
    /// A record or chunk is malformed.
    #[error("{path}: corrupt data at byte {offset}: {what}")]
    Corrupt {
        /// File.
        path: PathBuf,
        /// Offset of the bad record.
        offset: u64,
        /// What is wrong.
        what: String,
    },
}

/// A connection (topic + message type) declared in the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connection {
    /// Connection id used by message records.
    pub id: u32,
    /// Topic name.
    pub topic: String,
    /// Message type, e.g. `sensor_msgs/Image`.
    pub msg_type: String,
    /// MD5 of the message definition.
    pub md5sum: String,
}

/// A message borrowed from the reader's current chunk.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    /// Connection id (see [`BagReader::connection`]).
    pub conn: u32,
    /// Record time in nanoseconds (wall clock at recording; not the frame timestamp).
    pub time_ns: u64,
    /// Serialised message.
    pub data: &'a [u8],
    /// The message's connection, if it was declared before the message (it always is in
    /// well-formed bags).
    pub connection: Option<&'a Connection>,
}

/// Parsed record header: the fields as byte slices.
struct Header<'a> {
    fields: Vec<(&'a [u8], &'a [u8])>,
}

impl<'a> Header<'a> {
    fn parse(buf: &'a [u8]) -> Result<Self, String> {
        let mut fields = Vec::new();
        let mut p = 0usize;
        while p < buf.len() {
            let len = read_u32(buf, p).ok_or("header field length cut short")? as usize;
            p += 4;
            let field = buf
                .get(p..p.checked_add(len).ok_or("header field too long")?)
                .ok_or("header field runs past the header")?;
            let eq = field
                .iter()
                .position(|&b| b == b'=')
                .ok_or("header field without '='")?;
            fields.push((&field[..eq], &field[eq + 1..]));
            p += len;
        }
        Ok(Self { fields })
    }
    fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.fields
            .iter()
            .find(|(k, _)| *k == name.as_bytes())
            .map(|(_, v)| *v)
    }
    fn op(&self) -> Result<u8, String> {
        match self.get("op") {
            Some([op]) => Ok(*op),
            _ => Err("record without a one-byte 'op' field".into()),
        }
    }
    fn u32(&self, name: &str) -> Result<u32, String> {
        match self.get(name) {
            Some(v) if v.len() == 4 => Ok(u32::from_le_bytes([v[0], v[1], v[2], v[3]])),
            _ => Err(format!("missing or malformed '{name}' field")),
        }
    }
    fn u64(&self, name: &str) -> Result<u64, String> {
        match self.get(name) {
            Some(v) if v.len() == 8 => {
                let mut b = [0u8; 8];
                b.copy_from_slice(v);
                Ok(u64::from_le_bytes(b))
            }
            _ => Err(format!("missing or malformed '{name}' field")),
        }
    }
    fn string(&self, name: &str) -> Result<String, String> {
        self.get(name)
            .map(|v| String::from_utf8_lossy(v).into_owned())
            .ok_or_else(|| format!("missing '{name}' field"))
    }
    /// ROS time (`u32` sec, `u32` nsec) as nanoseconds.
    fn time(&self, name: &str) -> Result<u64, String> {
        let t = self.u64(name)?;
        Ok((t & 0xffff_ffff) * 1_000_000_000 + (t >> 32))
    }
}

fn read_u32(buf: &[u8], p: usize) -> Option<u32> {
    let b = buf.get(p..p.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn parse_connection(h: &Header<'_>, data: &[u8]) -> Result<Connection, String> {
    let id = h.u32("conn")?;
    let topic = h.string("topic")?;
    let dh = Header::parse(data)?;
    Ok(Connection {
        id,
        topic,
        msg_type: dh.string("type").unwrap_or_default(),
        md5sum: dh.string("md5sum").unwrap_or_default(),
    })
}

/// Summary of the bag header record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BagHeaderInfo {
    /// Offset of the index section (0 while a bag is being written).
    pub index_pos: u64,
    /// Number of connections the index declares.
    pub conn_count: u32,
    /// Number of chunks the index declares.
    pub chunk_count: u32,
}

/// The file under the reader's buffer. Once [`BagReader::hash_input`] is on, every byte read
/// from the file goes through SHA-256 as it passes, so the input's digest costs no second
/// pass over the file; skips are then reads (the bytes must be hashed anyway).
#[derive(Debug)]
struct HashedFile {
    file: File,
    sha: Option<Sha256>,
}

impl Read for HashedFile {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.file.read(buf)?;
        if let Some(h) = &mut self.sha {
            h.update(&buf[..n]);
        }
        Ok(n)
    }
}

impl Seek for HashedFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match (pos, self.sha.is_some()) {
            (_, false) => self.file.seek(pos),
            (SeekFrom::Current(n), true) if n >= 0 => {
                std::io::copy(&mut (&mut *self).take(n as u64), &mut std::io::sink())?;
                self.file.stream_position()
            }
            _ => Err(std::io::Error::new(
                std::io::ErrorKind::Unsupported,
                "a bag being hashed is read front to back only",
            )),
        }
    }
}

/// Lower-case hex of a finished SHA-256.
pub fn sha256_hex(h: Sha256) -> String {
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The file as the reader consumes it: bytes already read but given back (after a failed
/// record, to scan them again for the next valid one) come first, then the file. The file
/// itself is only ever read forwards, so hashing it as it is read stays exact.
#[derive(Debug)]
struct Input {
    file: BufReader<HashedFile>,
    back: Vec<u8>,
    back_pos: usize,
}

impl Input {
    fn back_left(&self) -> usize {
        self.back.len() - self.back_pos
    }

    fn read_exact(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        let n = self.back_left().min(buf.len());
        if n > 0 {
            buf[..n].copy_from_slice(&self.back[self.back_pos..self.back_pos + n]);
            self.back_pos += n;
            if self.back_pos == self.back.len() {
                self.back.clear();
                self.back_pos = 0;
            }
        }
        if n < buf.len() {
            self.file.read_exact(&mut buf[n..])?;
        }
        Ok(())
    }

    fn skip(&mut self, n: u64) -> std::io::Result<()> {
        let k = (self.back_left() as u64).min(n);
        self.back_pos += k as usize;
        if self.back_pos == self.back.len() {
            self.back.clear();
            self.back_pos = 0;
        }
        let rest = n - k;
        if rest > 0 {
            self.file.seek_relative(rest as i64)?;
        }
        Ok(())
    }

    /// Puts `bytes` back in front of what is left to read.
    fn unread(&mut self, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        let mut v = Vec::with_capacity(bytes.len() + self.back_left());
        v.extend_from_slice(bytes);
        v.extend_from_slice(&self.back[self.back_pos..]);
        self.back = v;
        self.back_pos = 0;
    }
}

/// Damaged data the reader read past: bytes `[start, end)` of the file, what was wrong, and
/// how many messages of each connection the damaged chunks held when the index records after
/// them say so.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagDamage {
    /// First damaged byte (the start of the record that failed).
    pub start: u64,
    /// Where reading resumed.
    pub end: u64,
    /// What was wrong.
    pub what: String,
    /// Connection id → messages the damaged chunks held (from their index data records).
    pub messages: BTreeMap<u32, u64>,
}

/// Largest record header considered when scanning for the next valid record after damage
/// (real headers are under 200 bytes).
const MAX_SCAN_HEADER: usize = 4096;
/// Bytes a scan looks at for one candidate record: lengths and the header.
const SCAN_NEED: usize = 8 + MAX_SCAN_HEADER;

/// Why a top-level record could not be read, and where reading goes on.
enum Fail {
    /// A length runs past the end of the file: truncation, unless valid records follow. The
    /// reader is back at the record's start.
    Overrun(String),
    /// The record is malformed; the reader is back at its start, to scan from the next byte.
    Corrupt(String),
    /// The record's contents are damaged but its lengths hold (a valid record follows where
    /// it says it ends): the reader is after it.
    Contents(String),
}

/// Whether `head` is the bag magic line with at most one byte damaged; a different version
/// number (another format) is not damage.
pub fn magic_is_damaged_at_most_once(head: &[u8]) -> bool {
    let differing: Vec<usize> = (0..MAGIC.len())
        .filter(|&i| head.get(i) != MAGIC.get(i))
        .collect();
    match differing.as_slice() {
        [] => true,
        // "V2.0": a digit or dot there would be another version.
        [i] if (9..12).contains(i) => !head[*i].is_ascii_digit() && head[*i] != b'.',
        [_] => head.len() >= MAGIC.len(),
        _ => false,
    }
}

/// Compressions of bag chunks.
const COMPRESSIONS: [&str; 3] = ["none", "lz4", "bz2"];

/// Whether a field name is one rosbag writes (lower case and underscores).
fn plain_name(k: &[u8]) -> bool {
    !k.is_empty() && k.iter().all(|&c| c.is_ascii_lowercase() || c == b'_')
}

/// Whether the most a chunk's stored data can be for `size` uncompressed bytes holds.
fn stored_len_fits(compression: &[u8], stored: u64, size: u64) -> bool {
    match compression {
        b"none" => stored == size,
        b"lz4" => (15..=size + size / 128 + 64).contains(&stored),
        b"bz2" => (14..=size + size / 64 + 1024).contains(&stored),
        _ => false,
    }
}

/// Sequential message reader over a ROS1 bag (see the module docs).
pub struct BagReader {
    path: PathBuf,
    input: Input,
    file_len: u64,
    pos: u64,
    header: BagHeaderInfo,
    connections: HashMap<u32, Connection>,
    /// Current decompressed chunk (`chunk[..chunk_len]`; the buffer is kept between chunks and
    /// only grows, so it is not zeroed for every chunk) and the read position inside it.
    chunk: Vec<u8>,
    chunk_len: usize,
    chunk_pos: usize,
    chunk_offset: u64,
    /// File range of the current chunk record, and where its data starts when it is stored
    /// uncompressed (so messages in it have exact file offsets).
    chunk_range: (u64, u64),
    chunk_plain_data: Option<u64>,
    /// Scratch buffer for compressed chunk data.
    raw: Vec<u8>,
    compressions: Vec<String>,
    chunks_read: u64,
    done: bool,
    /// The file range of the last message returned.
    msg_range: (u64, u64),
    /// The last message returned: connection, time, range in `chunk`.
    current: Option<(u32, u64, usize, usize)>,
    /// Damage read past, not yet taken ([`BagReader::take_damage`]).
    damage: Vec<BagDamage>,
    /// Damage still growing: failures right after it join it, and the index records after a
    /// lost chunk add their counts; it is closed when a record is read again.
    open_damage: Option<BagDamage>,
    /// Damage read past in all.
    damage_count: u64,
    /// Chunk-info records (op 6) read.
    chunk_infos: u64,
    /// The longest stored chunk data read so far.
    largest_chunk: u64,
    /// The connection records of the bag's index section (the copies rosbag writes at the
    /// end), read once damage has cost a chunk that may have declared connections.
    index_connections: Option<HashMap<u32, Connection>>,
    /// Read what decodes of damaged chunks ([`BagReader::salvage`]).
    salvage: bool,
    /// The current chunk is one of those.
    chunk_salvaged: bool,
}

impl std::fmt::Debug for BagReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagReader")
            .field("path", &self.path)
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

/// A message record inside a chunk at a known place, or a connection record.
enum Inner {
    Message(u32, u64, usize, usize),
    Connection(Connection, usize),
    Other(usize),
}

/// Parses the record at `at` of a chunk's contents.
fn parse_inner(buf: &[u8], at: usize) -> Result<Inner, String> {
    let hlen = read_u32(buf, at).ok_or("record header length cut short")? as usize;
    let hs = at + 4;
    let he = hs
        .checked_add(hlen)
        .filter(|&e| e <= buf.len())
        .ok_or("record header runs past the chunk")?;
    let dlen = read_u32(buf, he).ok_or("record data length cut short")? as usize;
    let ds = he + 4;
    let de = ds
        .checked_add(dlen)
        .filter(|&e| e <= buf.len())
        .ok_or("record data runs past the chunk")?;
    let h = Header::parse(&buf[hs..he])?;
    match h.op()? {
        2 => Ok(Inner::Message(h.u32("conn")?, h.time("time")?, ds, de)),
        7 => Ok(Inner::Connection(parse_connection(&h, &buf[ds..de])?, de)),
        _ => Ok(Inner::Other(de)),
    }
}

impl BagReader {
    /// Opens a bag and reads its header record. A damaged header record is read past (the
    /// index position and counts are then unknown, 0).
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let io = |source| BagError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut r = Self {
            path: path.to_path_buf(),
            input: Input {
                file: BufReader::with_capacity(1 << 16, HashedFile { file, sha: None }),
                back: Vec::new(),
                back_pos: 0,
            },
            file_len,
            pos: 0,
            header: BagHeaderInfo {
                index_pos: 0,
                conn_count: 0,
                chunk_count: 0,
            },
            connections: HashMap::new(),
            chunk: Vec::new(),
            chunk_len: 0,
            chunk_pos: 0,
            chunk_offset: 0,
            chunk_range: (0, 0),
            chunk_plain_data: None,
            raw: Vec::new(),
            compressions: Vec::new(),
            chunks_read: 0,
            done: false,
            msg_range: (0, 0),
            current: None,
            damage: Vec::new(),
            open_damage: None,
            damage_count: 0,
            chunk_infos: 0,
            largest_chunk: 0,
            index_connections: None,
            salvage: false,
            chunk_salvaged: false,
        };
        let mut magic = [0u8; 13];
        if file_len < MAGIC.len() as u64 {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
            });
        }
        r.input.read_exact(&mut magic).map_err(io)?;
        if !magic_is_damaged_at_most_once(&magic) {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
            });
        }
        r.pos = MAGIC.len() as u64;
        if magic != MAGIC {
            r.note_damage(0, "damaged magic line".into());
            r.close_damage();
        }
        let start = r.pos;
        match r.bag_header(start) {
            Ok(()) => {}
            Err(Fail::Overrun(w)) => r.resync(start, format!("bag header record: {w}"), true)?,
            Err(Fail::Corrupt(w) | Fail::Contents(w)) => {
                r.resync(start, format!("bag header record: {w}"), false)?;
            }
        }
        Ok(r)
    }

    fn bag_header(&mut self, start: u64) -> Result<(), Fail> {
        let mut got = Vec::new();
        let read = self.read_record_header(&mut got);
        let parsed = read.and_then(|(hbuf, data_len)| {
            let h = Header::parse(&hbuf).map_err(Fail::Corrupt)?;
            if h.op().map_err(Fail::Corrupt)? != 3 {
                return Err(Fail::Corrupt("first record is not the bag header".into()));
            }
            let header = BagHeaderInfo {
                index_pos: h.u64("index_pos").map_err(Fail::Corrupt)?,
                conn_count: h.u32("conn_count").map_err(Fail::Corrupt)?,
                chunk_count: h.u32("chunk_count").map_err(Fail::Corrupt)?,
            };
            Ok((header, data_len))
        });
        match parsed {
            Ok((header, data_len)) => {
                // The padding fits the file (`read_len` checked it).
                self.skip(data_len, "bag header padding")
                    .map_err(|e| Fail::Overrun(e.to_string()))?;
                self.header = header;
                Ok(())
            }
            Err(e) => {
                self.rewind(start, &[&got]);
                Err(e)
            }
        }
    }

    /// Path of the bag.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The bag header fields.
    pub fn header(&self) -> BagHeaderInfo {
        self.header
    }

    /// Size of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// Byte offset of the next record to read.
    pub fn position(&self) -> u64 {
        self.pos
    }

    /// A connection seen so far (connections precede their messages).
    pub fn connection(&self, id: u32) -> Option<&Connection> {
        self.connections.get(&id)
    }

    /// All connections seen so far.
    pub fn connections(&self) -> impl Iterator<Item = &Connection> {
        self.connections.values()
    }

    /// Chunk compression names seen so far (`none`, `lz4`, `bz2`).
    pub fn compressions(&self) -> &[String] {
        &self.compressions
    }

    /// Number of chunks decompressed so far.
    pub fn chunks_read(&self) -> u64 {
        self.chunks_read
    }

    /// The file bytes that held the last message returned: exact for messages stored
    /// uncompressed, else those of its chunk.
    pub fn message_range(&self) -> (u64, u64) {
        self.msg_range
    }

    /// The damage read past since the last call, in file order; damage is handed out once
    /// reading has resumed after it (with the index counts of what it held).
    pub fn take_damage(&mut self) -> Vec<BagDamage> {
        std::mem::take(&mut self.damage)
    }

    /// Damaged parts read past so far.
    pub fn damage_count(&self) -> u64 {
        self.damage_count
    }

    /// From now on, a damaged chunk whose length holds is not skipped whole: what decodes of
    /// it is read, up to its first malformed record, and its messages are marked
    /// ([`BagReader::current_is_salvaged`]). Their bytes are not vouched for: this is for the
    /// static description of a recording (which exists once, in its first chunks), whose
    /// values the caller checks, never for frames.
    pub fn salvage(&mut self) {
        self.salvage = true;
    }

    /// Whether the message [`BagReader::current`] returns came from a damaged chunk.
    pub fn current_is_salvaged(&self) -> bool {
        self.current.is_some() && self.chunk_salvaged
    }

    fn truncated(&self, offset: u64, what: &str) -> BagError {
        BagError::Truncated {
            path: self.path.clone(),
            offset,
            what: what.to_string(),
        }
    }

    fn io(&self, source: std::io::Error) -> BagError {
        BagError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn remaining(&self) -> u64 {
        self.file_len.saturating_sub(self.pos)
    }

    fn read_exact_into(&mut self, buf: &mut [u8], what: &str) -> Result<(), Fail> {
        match self.input.read_exact(buf) {
            Ok(()) => {
                self.pos += buf.len() as u64;
                Ok(())
            }
            Err(e) => Err(Fail::Overrun(format!("{what}: {e}"))),
        }
    }

    fn read_len(&mut self, what: &str, cap: u64, got: &mut Vec<u8>) -> Result<u64, Fail> {
        let mut b = [0u8; 4];
        if self.remaining() < 4 {
            return Err(Fail::Overrun(format!("{what} length cut short")));
        }
        self.read_exact_into(&mut b, what)?;
        got.extend_from_slice(&b);
        let len = u64::from(u32::from_le_bytes(b));
        if len > self.remaining() {
            return Err(Fail::Overrun(format!(
                "{what} claims {len} bytes, {} left in the file",
                self.remaining()
            )));
        }
        if len > cap {
            return Err(Fail::Corrupt(format!(
                "{what} of {len} bytes exceeds {cap}"
            )));
        }
        Ok(len)
    }

    /// From now on, hashes the file (SHA-256) as it is read; the bytes already read are hashed
    /// first, from the start of the file. [`BagReader::finish_hash`] gives the digest.
    pub fn hash_input(&mut self) -> std::io::Result<()> {
        let inner = self.input.file.get_mut();
        if inner.sha.is_some() {
            return Ok(());
        }
        let read = inner.file.stream_position()?;
        let mut h = Sha256::new();
        let mut head = File::open(&self.path)?.take(read);
        let copied = std::io::copy(&mut head, &mut h)?;
        if copied != read {
            return Err(std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                "the file shrank while it was being read",
            ));
        }
        inner.sha = Some(h);
        Ok(())
    }

    /// With [`BagReader::hash_input`] on: reads the rest of the file (whatever the reader has
    /// not read yet, e.g. after a `--frames` range, damage or a stop), and returns the whole
    /// file's SHA-256 in hex. The reader returns no more messages afterwards. `None` when
    /// hashing is off.
    pub fn finish_hash(&mut self) -> Option<std::io::Result<String>> {
        self.input.file.get_ref().sha.as_ref()?;
        self.done = true;
        let inner = self.input.file.get_mut();
        let rest = std::io::copy(inner, &mut std::io::sink());
        let h = inner.sha.take()?;
        Some(rest.map(|_| sha256_hex(h)))
    }

    /// Reads a record's header bytes and its data length (data not consumed); `got` receives
    /// the bytes read, for a scan after a failure.
    fn read_record_header(&mut self, got: &mut Vec<u8>) -> Result<(Vec<u8>, u64), Fail> {
        let hlen = self.read_len("record header", MAX_HEADER_BYTES, got)?;
        let mut hbuf = vec![0u8; hlen as usize];
        self.read_exact_into(&mut hbuf, "record header")?;
        got.extend_from_slice(&hbuf);
        let dlen = self.read_len("record data", u64::MAX, got)?;
        Ok((hbuf, dlen))
    }

    fn skip(&mut self, n: u64, what: &str) -> Result<(), BagError> {
        if n > self.remaining() {
            return Err(self.truncated(self.pos, what));
        }
        self.input.skip(n).map_err(|e| self.io(e))?;
        self.pos += n;
        Ok(())
    }

    /// Gives back the bytes `parts` read since `start`, so that reading continues at `start`.
    fn rewind(&mut self, start: u64, parts: &[&[u8]]) {
        let n: usize = parts.iter().map(|p| p.len()).sum();
        let mut all = Vec::with_capacity(n);
        for p in parts {
            all.extend_from_slice(p);
        }
        self.input.unread(&all);
        self.pos = start;
    }

    /// Starts or extends the damage being read past.
    fn note_damage(&mut self, start: u64, what: String) {
        match &mut self.open_damage {
            Some(d) => d.end = d.end.max(self.pos),
            None => {
                self.damage_count += 1;
                self.open_damage = Some(BagDamage {
                    start,
                    end: self.pos.max(start),
                    what,
                    messages: BTreeMap::new(),
                });
            }
        }
    }

    /// Reading resumed: the open damage, if any, is complete.
    fn close_damage(&mut self) {
        if let Some(d) = self.open_damage.take() {
            self.damage.push(d);
        }
    }

    /// The record at `start` failed (`what`); the reader is positioned at `start`. Scans
    /// forward for the next plausible record and resumes there. `truncation`: the failure was
    /// a length running past the end of the file, which is truncation — an error, as before
    /// damage was read past — when no valid record follows.
    fn resync(&mut self, start: u64, what: String, truncation: bool) -> Result<(), BagError> {
        // Scan from the byte after the failed record's start.
        self.skip(1.min(self.remaining()), "damaged record")?;
        let found = self.scan()?;
        if found.is_none() && truncation {
            self.close_damage();
            self.done = true;
            return Err(self.truncated(start, &what));
        }
        self.note_damage(start, what);
        if found.is_none() {
            self.close_damage();
        }
        Ok(())
    }

    /// Scans forward from the current position for the next plausible top-level record and
    /// leaves the reader there; `None` (at the end of the file) when there is none.
    fn scan(&mut self) -> Result<Option<u64>, BagError> {
        let mut win: Vec<u8> = Vec::new();
        let mut base = self.pos;
        let mut off = 0usize;
        loop {
            while win.len() - off < SCAN_NEED && self.remaining() > 0 {
                let n = self.remaining().min(1 << 16) as usize;
                let old = win.len();
                win.resize(old + n, 0);
                if let Err(e) = self.input.read_exact(&mut win[old..]) {
                    return Err(self.io(e));
                }
                self.pos += n as u64;
            }
            let eof = self.remaining() == 0;
            let limit = if eof {
                win.len()
            } else {
                win.len() + 1 - SCAN_NEED
            };
            while off < limit {
                if self.plausible_record(&win[off..], base + off as u64) {
                    self.input.unread(&win[off..]);
                    self.pos = base + off as u64;
                    return Ok(Some(self.pos));
                }
                off += 1;
            }
            if eof {
                return Ok(None);
            }
            win.drain(..off);
            base += off as u64;
            off = 0;
        }
    }

    /// Whether `b` (the file from byte `at`) starts with a record that looks valid: a chunk,
    /// index or connection record with sane lengths, a header of well-formed fields with the
    /// fields its op needs, data that fits the file and, where the header tells, its size.
    /// Lengths of a damaged header are never trusted otherwise.
    fn plausible_record(&self, b: &[u8], at: u64) -> bool {
        let Some(hlen) = read_u32(b, 0).map(|v| v as usize) else {
            return false;
        };
        if !(8..=MAX_SCAN_HEADER).contains(&hlen) {
            return false;
        }
        let (Some(hb), Some(dlen)) = (b.get(4..4 + hlen), read_u32(b, 4 + hlen)) else {
            return false;
        };
        let dlen = u64::from(dlen);
        if at + 8 + hlen as u64 + dlen > self.file_len {
            return false;
        }
        let Ok(h) = Header::parse(hb) else {
            return false;
        };
        if !h.fields.iter().all(|(k, _)| plain_name(k)) {
            return false;
        }
        let four = |k: &str| h.get(k).is_some_and(|v| v.len() == 4);
        let eight = |k: &str| h.get(k).is_some_and(|v| v.len() == 8);
        let ver1 = h.u32("ver").is_ok_and(|v| v == 1);
        match h.op() {
            Ok(5) => {
                let (Some(c), Ok(size)) = (h.get("compression"), h.u32("size")) else {
                    return false;
                };
                COMPRESSIONS.iter().any(|x| x.as_bytes() == c)
                    && u64::from(size) <= MAX_CHUNK_BYTES
                    && stored_len_fits(c, dlen, u64::from(size))
            }
            Ok(4) => {
                ver1 && four("conn") && h.u32("count").is_ok_and(|n| u64::from(n) * 12 == dlen)
            }
            Ok(6) => {
                ver1 && h.u64("chunk_pos").is_ok_and(|p| p < at)
                    && eight("start_time")
                    && eight("end_time")
                    && h.u32("count").is_ok_and(|n| u64::from(n) * 8 == dlen)
            }
            Ok(7) => four("conn") && h.get("topic").is_some_and(|t| t.starts_with(b"/")),
            // Not a message: records inside chunks (whose compressed data can hold them as
            // literal runs) are never where reading resumes.
            _ => false,
        }
    }

    /// Reads and decompresses the chunk whose header has been parsed (the header and length
    /// bytes read are `got`). On `Err` the reader is placed as [`Fail`] says. `Ok(Some(what))`:
    /// the chunk's header is damaged but its data was read by what it holds (see
    /// [`BagReader::recover_chunk`]).
    fn load_chunk(
        &mut self,
        h: &Header<'_>,
        data_len: u64,
        offset: u64,
        got: &[u8],
    ) -> Result<Option<String>, Fail> {
        let fields = (|| {
            let compression = h.string("compression")?;
            let size = u64::from(h.u32("size")?);
            if size > MAX_CHUNK_BYTES {
                return Err(format!(
                    "chunk claims {size} uncompressed bytes (limit {MAX_CHUNK_BYTES})"
                ));
            }
            if COMPRESSIONS.contains(&compression.as_str())
                && !stored_len_fits(compression.as_bytes(), data_len, size)
            {
                return Err(format!(
                    "{compression} chunk of {size} bytes cannot be stored in {data_len}"
                ));
            }
            Ok((compression, size))
        })();
        // A damaged header's data is read only if it is no longer than chunks are.
        if fields.is_err() && data_len > self.recover_cap() {
            self.rewind(offset, &[got]);
            return Err(Fail::Corrupt(fields.err().unwrap_or_default()));
        }
        // Both buffers only grow (`data_len` is bounded by the file, `size` by the cap), so
        // steady-state chunks cost no allocation and no zeroing.
        let data_len = data_len as usize;
        let mut raw = std::mem::take(&mut self.raw);
        if raw.len() < data_len {
            raw.resize(data_len, 0);
        }
        let res = self.read_exact_into(&mut raw[..data_len], "chunk data");
        self.raw = raw;
        if let Err(e) = res {
            self.rewind(offset, &[got]);
            return Err(e);
        }
        let data_start = self.pos - data_len as u64;
        let decoded = match &fields {
            Ok((compression, size)) => self
                .decode_chunk(compression, *size, data_len)
                .map(|()| compression.clone()),
            Err(w) => Err(w.clone()),
        };
        let (compression, recovered) = match decoded {
            Ok(c) => (c, None),
            // The record ends where it says (the next one is there): only the header or the
            // data is damaged; the data may still be whole.
            Err(w) if self.next_is_plausible()? => match self.recover_chunk(data_len) {
                Some(c) => {
                    let what = format!("chunk header damaged ({w}); its data read as {c}");
                    (c, Some(what))
                }
                None => {
                    if self.salvage {
                        self.salvage_chunk(fields.ok().map(|f| f.0), data_len, offset);
                    }
                    return Err(Fail::Contents(w));
                }
            },
            Err(w) => {
                // Scan its bytes again for the next record.
                let raw = std::mem::take(&mut self.raw);
                self.rewind(offset, &[got, &raw[..data_len]]);
                self.raw = raw;
                return Err(Fail::Corrupt(w));
            }
        };
        self.chunk_offset = offset;
        self.chunk_range = (offset, self.pos);
        self.chunk_salvaged = false;
        self.chunk_plain_data = (compression == "none").then_some(data_start);
        if !self.compressions.contains(&compression) {
            self.compressions.push(compression);
        }
        self.chunks_read += 1;
        self.largest_chunk = self.largest_chunk.max(data_len as u64);
        Ok(recovered)
    }

    /// Makes what decodes of a damaged chunk's data the current chunk, marked salvaged.
    fn salvage_chunk(&mut self, compression: Option<String>, data_len: usize, offset: u64) {
        let raw = &self.raw[..data_len];
        let mut out = std::mem::take(&mut self.chunk);
        let n = match compression.as_deref() {
            Some("lz4") => super::lz4frame::decode_partial(raw, &mut out, MAX_CHUNK_BYTES as usize),
            Some("bz2") => {
                out.clear();
                let _ = bzip2::read::BzDecoder::new(raw)
                    .take(MAX_CHUNK_BYTES)
                    .read_to_end(&mut out);
                out.len()
            }
            Some("none") => {
                out.clear();
                out.extend_from_slice(raw);
                out.len()
            }
            _ => 0,
        };
        self.chunk = out;
        self.chunk_len = n.min(self.chunk.len());
        self.chunk_pos = 0;
        self.chunk_offset = offset;
        self.chunk_range = (offset, self.pos);
        self.chunk_plain_data = None;
        self.chunk_salvaged = true;
    }

    /// The longest data a chunk with a damaged header may have to be read for recovery.
    fn recover_cap(&self) -> u64 {
        (2 * self.largest_chunk).max(16 << 20)
    }

    /// A chunk whose header is damaged, read by what its data holds: an LZ4 frame with its
    /// content checksum, a bzip2 stream (which has its CRCs), or records that parse as a
    /// chunk's, back to back to the last byte. The compression found, when one is.
    fn recover_chunk(&mut self, data_len: usize) -> Option<String> {
        let raw = &self.raw[..data_len];
        let mut out = std::mem::take(&mut self.chunk);
        let got = if super::lz4frame::has_content_checksum(raw) {
            super::lz4frame::decode_into(raw, &mut out, MAX_CHUNK_BYTES as usize)
                .ok()
                .map(|n| (n, "lz4"))
        } else if raw.starts_with(b"BZh") {
            out.clear();
            bzip2::read::BzDecoder::new(raw)
                .take(MAX_CHUNK_BYTES + 1)
                .read_to_end(&mut out)
                .ok()
                .filter(|&n| n as u64 <= MAX_CHUNK_BYTES)
                .map(|n| (n, "bz2"))
        } else {
            out.clear();
            out.extend_from_slice(raw);
            Some((raw.len(), "none"))
        };
        let ok = got.filter(|&(n, _)| parses_as_records(&out[..n], &self.connections));
        self.chunk = out;
        let (n, c) = ok?;
        self.chunk_len = n;
        self.chunk_pos = 0;
        Some(c.to_string())
    }

    /// Decodes `self.raw[..data_len]` into the chunk buffer.
    fn decode_chunk(
        &mut self,
        compression: &str,
        size: u64,
        data_len: usize,
    ) -> Result<(), String> {
        let raw_data = &self.raw[..data_len];
        let mut out = std::mem::take(&mut self.chunk);
        self.chunk_len = 0;
        let result = match compression {
            "none" => {
                if size != data_len as u64 {
                    Err(format!(
                        "uncompressed chunk of {data_len} bytes declares size {size}"
                    ))
                } else {
                    out.clear();
                    out.extend_from_slice(raw_data);
                    Ok(out.len())
                }
            }
            "lz4" => super::lz4frame::decode_into(raw_data, &mut out, size as usize)
                .map_err(|e| format!("lz4 chunk does not decode: {e}")),
            "bz2" => {
                out.clear();
                bzip2::read::BzDecoder::new(raw_data)
                    .take(size + 1)
                    .read_to_end(&mut out)
                    .map_err(|e| format!("bz2 chunk does not decode: {e}"))
            }
            other => Err(format!("unknown chunk compression {other:?}")),
        };
        let got = match result {
            Ok(n) => n,
            Err(w) => {
                self.chunk = out;
                return Err(w);
            }
        };
        self.chunk = out;
        if got as u64 != size {
            return Err(format!(
                "{compression} chunk decodes to {got} bytes, header says {size}"
            ));
        }
        self.chunk_len = got;
        self.chunk_pos = 0;
        Ok(())
    }

    /// Whether a plausible record (or the end of the file) follows at the current position;
    /// the bytes looked at are given back.
    fn next_is_plausible(&mut self) -> Result<bool, Fail> {
        if self.remaining() == 0 {
            return Ok(true);
        }
        let n = self.remaining().min(SCAN_NEED as u64) as usize;
        let mut b = vec![0u8; n];
        self.read_exact_into(&mut b, "record")?;
        let at = self.pos - n as u64;
        let ok = self.plausible_record(&b, at);
        self.rewind(at, &[&b]);
        Ok(ok)
    }

    /// Next message in file order, or `None` at the end of the file. Damage is read past
    /// ([`BagReader::take_damage`]); after an error (truncation, a failing disk) the reader is
    /// finished and returns `None`.
    pub fn next_message(&mut self) -> Result<Option<MessageRef<'_>>, BagError> {
        if self.done {
            return Ok(None);
        }
        self.current = None;
        match self.advance() {
            Ok(Some(m)) => {
                self.current = Some(m);
                Ok(self.current())
            }
            Ok(None) => {
                self.done = true;
                self.close_damage();
                Ok(None)
            }
            Err(e) => {
                self.done = true;
                self.close_damage();
                Err(e)
            }
        }
    }

    /// The message [`BagReader::next_message`] returned last (so that a caller can take the
    /// damage read past before it, [`BagReader::take_damage`], and then look at it).
    pub fn current(&self) -> Option<MessageRef<'_>> {
        let (conn, time_ns, start, end) = self.current?;
        Some(MessageRef {
            conn,
            time_ns,
            data: &self.chunk[start..end],
            connection: self.connections.get(&conn),
        })
    }

    /// The file range of the chunk contents `[a, b)` of the current chunk.
    fn inner_range(&self, a: usize, b: usize) -> (u64, u64) {
        match self.chunk_plain_data {
            Some(d) => (d + a as u64, d + b as u64),
            None => self.chunk_range,
        }
    }

    /// After damage, a connection the lost data declared: from the copies in the bag's index
    /// section (read on first need with a handle of its own, so the bag is still read front to
    /// back). Whether `conn` is known now.
    fn known_connection(&mut self, conn: u32) -> bool {
        if self.connections.contains_key(&conn) {
            return true;
        }
        if self.damage_count == 0 {
            return false;
        }
        if self.index_connections.is_none() {
            self.index_connections = Some(read_index_connections(
                &self.path,
                self.header.index_pos,
                self.file_len,
            ));
        }
        match self.index_connections.as_ref().and_then(|m| m.get(&conn)) {
            Some(c) => {
                self.connections.insert(conn, c.clone());
                true
            }
            None => false,
        }
    }

    /// Records in the current chunk: the next message, connections absorbed; damaged records
    /// are read past to the next plausible one.
    fn advance_in_chunk(&mut self) -> Option<(u32, u64, usize, usize)> {
        while self.chunk_pos < self.chunk_len {
            let at = self.chunk_pos;
            let parsed = parse_inner(&self.chunk[..self.chunk_len], at);
            if let Ok(Inner::Message(conn, ..)) = parsed {
                self.known_connection(conn);
            }
            match parsed {
                Ok(Inner::Message(conn, time, ds, de)) if self.connections.contains_key(&conn) => {
                    self.chunk_pos = de;
                    self.msg_range = self.inner_range(at, de);
                    return Some((conn, time, ds, de));
                }
                Ok(Inner::Connection(c, de)) => {
                    self.chunk_pos = de;
                    self.connections.insert(c.id, c);
                }
                Ok(Inner::Other(de)) => self.chunk_pos = de,
                // A salvaged chunk ends at its first malformed record.
                _ if self.chunk_salvaged => self.chunk_pos = self.chunk_len,
                Ok(Inner::Message(conn, ..)) => {
                    self.inner_damage(at, format!("message on undeclared connection {conn}"))
                }
                Err(w) => self.inner_damage(at, w),
            }
        }
        None
    }

    /// A damaged record at `at` of the current chunk: read past to the next plausible one.
    fn inner_damage(&mut self, at: usize, what: String) {
        let buf = &self.chunk[..self.chunk_len];
        let next = (at + 1..buf.len())
            .find(|&p| plausible_inner(buf, p, &self.connections))
            .unwrap_or(buf.len());
        let (start, _) = self.inner_range(at, next);
        let (_, end) = self.inner_range(at, next);
        self.damage_count += 1;
        self.damage.push(BagDamage {
            start,
            end,
            what: format!(
                "chunk at byte {}, record at chunk byte {at}: {what}",
                self.chunk_offset
            ),
            messages: BTreeMap::new(),
        });
        self.chunk_pos = next;
    }

    /// Finds the next message; returns (conn, time, range in `self.chunk`).
    fn advance(&mut self) -> Result<Option<(u32, u64, usize, usize)>, BagError> {
        loop {
            if let Some(m) = self.advance_in_chunk() {
                return Ok(Some(m));
            }
            // Next top-level record.
            if self.pos >= self.file_len {
                return self.at_end().map(|()| None);
            }
            let start = self.pos;
            match self.top_record(start) {
                Ok(Some(m)) => return Ok(Some(m)),
                Ok(None) => {}
                Err(Fail::Overrun(w)) => self.resync(start, w, true)?,
                Err(Fail::Corrupt(w)) => self.resync(start, w, false)?,
                Err(Fail::Contents(w)) => self.note_damage(start, w),
            }
        }
    }

    /// The end of the file: a bag whose header places the index beyond it is truncated,
    /// unless the index is there (then the header is what is damaged).
    fn at_end(&mut self) -> Result<(), BagError> {
        if self.header.index_pos > self.file_len {
            if self.chunk_infos > 0 && self.chunk_infos >= self.chunks_read {
                self.note_damage(
                    MAGIC.len() as u64,
                    format!(
                        "the bag header places the index at byte {}, past the end, but the \
                         index is there",
                        self.header.index_pos
                    ),
                );
                if let Some(d) = &mut self.open_damage {
                    d.end = MAGIC.len() as u64;
                }
                self.close_damage();
                return Ok(());
            }
            return Err(self.truncated(
                self.pos,
                &format!(
                    "file ends before the index the header places at byte {}",
                    self.header.index_pos
                ),
            ));
        }
        Ok(())
    }

    /// Reads the top-level record at `start`: a message (unchunked), or `None` after a chunk,
    /// connection or index record. `Err`: the record is damaged and the reader is positioned
    /// for the scan that follows.
    fn top_record(&mut self, start: u64) -> Result<Option<(u32, u64, usize, usize)>, Fail> {
        let mut got = Vec::new();
        let (hbuf, dlen) = match self.read_record_header(&mut got) {
            Ok(v) => v,
            Err(e) => {
                self.rewind(start, &[&got]);
                return Err(e);
            }
        };
        let corrupt = |r: &mut Self, w: String| {
            r.rewind(start, &[&got]);
            Fail::Corrupt(w)
        };
        let h = match Header::parse(&hbuf) {
            Ok(h) => h,
            Err(w) => return Err(corrupt(self, w)),
        };
        let op = match h.op() {
            Ok(op) => op,
            Err(w) => return Err(corrupt(self, w)),
        };
        match op {
            5 => {
                let recovered = self.load_chunk(&h, dlen, start, &got)?;
                self.close_damage();
                if let Some(what) = recovered {
                    self.damage_count += 1;
                    self.damage.push(BagDamage {
                        start,
                        end: start + got.len() as u64,
                        what,
                        messages: BTreeMap::new(),
                    });
                }
            }
            7 => {
                if dlen > MAX_HEADER_BYTES {
                    return Err(corrupt(self, format!("connection data of {dlen} bytes")));
                }
                let mut data = vec![0u8; dlen as usize];
                if let Err(e) = self.read_exact_into(&mut data, "connection record") {
                    self.rewind(start, &[&got]);
                    return Err(e);
                }
                match parse_connection(&h, &data) {
                    Ok(c) => {
                        self.connections.insert(c.id, c);
                        self.close_damage();
                    }
                    Err(w) if self.next_is_plausible()? => return Err(Fail::Contents(w)),
                    Err(w) => {
                        self.rewind(start, &[&got, &data]);
                        return Err(Fail::Corrupt(w));
                    }
                }
            }
            2 => {
                // Unchunked message: hold it as a one-message "chunk". Only in a bag read
                // without chunks and damage so far: after either, a message record at the top
                // level is a copy of a chunk's (a literal run of its compressed data), whose
                // length would take bytes that are not its data.
                if self.chunks_read > 0 || self.damage_count > 0 {
                    return Err(corrupt(self, "message record outside a chunk".into()));
                }
                let msg = h.u32("conn").and_then(|c| Ok((c, h.time("time")?)));
                let (conn, time) = match msg {
                    Ok(m) if self.connections.contains_key(&m.0) => m,
                    Ok(m) => {
                        return Err(corrupt(
                            self,
                            format!("message on undeclared connection {}", m.0),
                        ))
                    }
                    Err(w) => return Err(corrupt(self, w)),
                };
                let n = dlen as usize;
                let mut data = std::mem::take(&mut self.chunk);
                if data.len() < n {
                    data.resize(n, 0);
                }
                let r = self.read_exact_into(&mut data[..n], "message record");
                self.chunk = data;
                self.chunk_len = if r.is_ok() { n } else { 0 };
                if let Err(e) = r {
                    self.rewind(start, &[&got]);
                    return Err(e);
                }
                self.chunk_pos = n;
                self.chunk_plain_data = Some(self.pos - n as u64);
                self.msg_range = (start, self.pos);
                self.close_damage();
                return Ok(Some((conn, time, 0, n)));
            }
            3 => return Err(corrupt(self, "second bag header record".into())),
            4 => {
                let fields = (h.u32("ver"), h.u32("conn"), h.u32("count"));
                let (Ok(1), Ok(conn), Ok(count)) = fields else {
                    return Err(corrupt(self, "malformed index data record".into()));
                };
                if let Err(e) = self.skip(dlen, "index record") {
                    self.rewind(start, &[&got]);
                    return Err(Fail::Overrun(e.to_string()));
                }
                // Index data right after a lost chunk tells what the chunk held (and the
                // connection it names may have been declared there).
                if self.open_damage.is_some() {
                    self.known_connection(conn);
                }
                if let Some(d) = &mut self.open_damage {
                    if u64::from(count) * 12 == dlen {
                        *d.messages.entry(conn).or_default() += u64::from(count);
                    }
                    d.end = self.pos;
                }
            }
            6 => {
                if let Err(e) = self.skip(dlen, "index record") {
                    self.rewind(start, &[&got]);
                    return Err(Fail::Overrun(e.to_string()));
                }
                self.chunk_infos += 1;
                self.close_damage();
            }
            other => return Err(corrupt(self, format!("unknown record op {other}"))),
        }
        Ok(None)
    }
}

/// The connection records of a bag's index section, from `index_pos` to the end of the file
/// (at most 64 MiB of it), read with a handle of its own; none when there is no index or it
/// does not parse.
fn read_index_connections(path: &Path, index_pos: u64, file_len: u64) -> HashMap<u32, Connection> {
    let mut out = HashMap::new();
    if index_pos <= MAGIC.len() as u64 || index_pos >= file_len {
        return out;
    }
    let n = (file_len - index_pos).min(64 << 20) as usize;
    let mut buf = vec![0u8; n];
    let read = File::open(path).and_then(|mut f| {
        f.seek(SeekFrom::Start(index_pos))?;
        f.read_exact(&mut buf)
    });
    if read.is_err() {
        return out;
    }
    let mut at = 0;
    while at < buf.len() {
        let Some(hlen) = read_u32(&buf, at).map(|v| v as usize) else {
            break;
        };
        let hs = at + 4;
        let Some(he) = hs.checked_add(hlen).filter(|&e| e + 4 <= buf.len()) else {
            break;
        };
        let Some(dlen) = read_u32(&buf, he).map(|v| v as usize) else {
            break;
        };
        let ds = he + 4;
        let Some(de) = ds.checked_add(dlen).filter(|&e| e <= buf.len()) else {
            break;
        };
        let Ok(h) = Header::parse(&buf[hs..he]) else {
            break;
        };
        if h.op() == Ok(7) {
            if let Ok(c) = parse_connection(&h, &buf[ds..de]) {
                out.insert(c.id, c);
            }
        }
        at = de;
    }
    out
}

/// Whether `buf` is a chunk's contents: records back to back to its last byte, each message
/// on a connection declared before it.
fn parses_as_records(buf: &[u8], connections: &HashMap<u32, Connection>) -> bool {
    let mut declared: Vec<u32> = Vec::new();
    let mut at = 0;
    while at < buf.len() {
        match parse_inner(buf, at) {
            Ok(Inner::Message(conn, _, _, de)) => {
                if !connections.contains_key(&conn) && !declared.contains(&conn) {
                    return false;
                }
                at = de;
            }
            Ok(Inner::Connection(c, de)) => {
                declared.push(c.id);
                at = de;
            }
            Ok(Inner::Other(_)) | Err(_) => return false,
        }
    }
    !buf.is_empty()
}

/// Whether a chunk's contents hold a plausible message or connection record at `at`.
fn plausible_inner(buf: &[u8], at: usize, connections: &HashMap<u32, Connection>) -> bool {
    let Some(hlen) = read_u32(buf, at).map(|v| v as usize) else {
        return false;
    };
    if !(8..=MAX_SCAN_HEADER).contains(&hlen) {
        return false;
    }
    let (Some(hb), Some(dlen)) = (buf.get(at + 4..at + 4 + hlen), read_u32(buf, at + 4 + hlen))
    else {
        return false;
    };
    if at + 8 + hlen + dlen as usize > buf.len() {
        return false;
    }
    let Ok(h) = Header::parse(hb) else {
        return false;
    };
    if !h.fields.iter().all(|(k, _)| plain_name(k)) {
        return false;
    }
    match h.op() {
        Ok(2) => {
            h.get("time").is_some_and(|t| t.len() == 8)
                && h.u32("conn").is_ok_and(|c| connections.contains_key(&c))
        }
        Ok(7) => h.u32("conn").is_ok() && h.get("topic").is_some_and(|t| t.starts_with(b"/")),
        _ => false,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The digest of a bag hashed as it is read equals a plain SHA-256 of the file, whether
    /// hashing starts right after opening or after some messages, and whether the reader
    /// reads to the end or stops early (the rest is read by `finish_hash`).
    #[test]
    fn hashing_as_read_equals_the_files_sha256() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/realsense/d435i_imu_424x240_5f_lz4.bag");
        let bytes = std::fs::read(&path).expect("fixture");
        let want = sha256_hex(Sha256::new_with_prefix(&bytes));
        for (before, after) in [(0, usize::MAX), (3, usize::MAX), (0, 5), (10, 2)] {
            let mut r = BagReader::open(&path).expect("opens");
            for _ in 0..before {
                r.next_message().expect("reads").expect("a message");
            }
            r.hash_input().expect("hashing starts");
            let mut n = 0;
            while n < after && r.next_message().expect("reads").is_some() {
                n += 1;
            }
            let got = r
                .finish_hash()
                .expect("hashing is on")
                .expect("reads the rest");
            assert_eq!(got, want, "{before} messages before, {after} after");
            assert!(r.next_message().expect("no error").is_none());
        }
        let mut r = BagReader::open(&path).expect("opens");
        assert!(r.finish_hash().is_none(), "hashing was never asked for");
    }

    /// Builds a record: header fields then data.
    pub(crate) fn record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
        let mut h = Vec::new();
        for (k, v) in fields {
            h.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
            h.extend_from_slice(k.as_bytes());
            h.push(b'=');
            h.extend_from_slice(v);
        }
        let mut r = (h.len() as u32).to_le_bytes().to_vec();
        r.extend_from_slice(&h);
        r.extend_from_slice(&(data.len() as u32).to_le_bytes());
        r.extend_from_slice(data);
        r
    }

    /// The connection record (op `op`: 7) of the test bags' one connection, `/x`.
    fn connection_record(op: u8) -> Vec<u8> {
        let mut conn_data = Vec::new();
        for (k, v) in [("type", "std_msgs/UInt32"), ("md5sum", "abc")] {
            let f = format!("{k}={v}");
            conn_data.extend_from_slice(&(f.len() as u32).to_le_bytes());
            conn_data.extend_from_slice(f.as_bytes());
        }
        record(
            &[
                ("op", &[op]),
                ("conn", &0u32.to_le_bytes()),
                ("topic", b"/x"),
            ],
            &conn_data,
        )
    }

    /// A message record on connection 0 holding `v` at ROS time `t`.
    fn message_record(v: u32, t: u64) -> Vec<u8> {
        record(
            &[
                ("op", &[2]),
                ("conn", &0u32.to_le_bytes()),
                ("time", &t.to_le_bytes()),
            ],
            &v.to_le_bytes(),
        )
    }

    /// Length of the test bags' header record (its four fields and 64 bytes of padding): the
    /// offsets of everything after it depend on it.
    fn bag_header_len() -> usize {
        record(
            &[
                ("op", &[3]),
                ("index_pos", &[0; 8]),
                ("conn_count", &[0; 4]),
                ("chunk_count", &[0; 4]),
            ],
            &[b' '; 64],
        )
        .len()
    }

    /// A chunk's records as stored with `compression` (LZ4 frames with their content
    /// checksum when `checksum`).
    fn compress(compression: &str, inner: &[u8], checksum: bool) -> Vec<u8> {
        match compression {
            "none" => inner.to_vec(),
            "lz4" => {
                let info = lz4_flex::frame::FrameInfo::new().content_checksum(checksum);
                let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
                std::io::Write::write_all(&mut enc, inner).expect("in memory");
                enc.finish().expect("in memory")
            }
            "bz2" => {
                let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
                std::io::Write::write_all(&mut enc, inner).expect("in memory");
                enc.finish().expect("in memory")
            }
            other => unreachable!("{other}"),
        }
    }

    /// A small bag with one connection and `n` messages in one chunk of the given compression.
    pub(crate) fn tiny_bag(compression: &str, n: u32) -> Vec<u8> {
        let mut inner = connection_record(7);
        for i in 0..n {
            inner.extend(message_record(i, (u64::from(i) << 32) | 5));
        }
        let stored = compress(compression, &inner, false);
        let chunk = record(
            &[
                ("op", &[5]),
                ("compression", compression.as_bytes()),
                ("size", &(inner.len() as u32).to_le_bytes()),
            ],
            &stored,
        );
        let mut bag = MAGIC.to_vec();
        // The index would start right after the chunk (this bag has no index records).
        let index_pos = (MAGIC.len() + bag_header_len() + chunk.len()) as u64;
        let hdr = record(
            &[
                ("op", &[3]),
                ("index_pos", &index_pos.to_le_bytes()),
                ("conn_count", &1u32.to_le_bytes()),
                ("chunk_count", &1u32.to_le_bytes()),
            ],
            &[b' '; 64],
        );
        bag.extend(hdr);
        bag.extend(chunk);
        bag
    }

    /// Messages read (conn, time, first u32 of the data), the error that ended the bag, the
    /// damage read past.
    /// A message as the tests see it: connection, time, the first `u32` of its data.
    type Seen = (u32, u64, u32);

    fn read_damaged(bytes: &[u8]) -> (Vec<Seen>, Option<BagError>, Vec<BagDamage>) {
        let dir = std::env::temp_dir().join(format!("mlens-bag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = dir.join(format!("t{n}.bag"));
        std::fs::write(&p, bytes).expect("write temp bag");
        let mut out = Vec::new();
        let mut err = None;
        let mut damage = Vec::new();
        match BagReader::open(&p) {
            Ok(mut r) => loop {
                let next = r.next_message();
                let m = match next {
                    Ok(Some(m)) => {
                        Some((m.conn, m.time_ns, read_u32(m.data, 0).unwrap_or(u32::MAX)))
                    }
                    Ok(None) => None,
                    Err(e) => {
                        err = Some(e);
                        None
                    }
                };
                damage.extend(r.take_damage());
                match m {
                    Some(m) => out.push(m),
                    None => break,
                }
            },
            Err(e) => err = Some(e),
        }
        let _ = std::fs::remove_file(&p);
        (out, err, damage)
    }

    fn read_all(bytes: &[u8]) -> (Vec<Seen>, Option<BagError>) {
        let (m, e, _) = read_damaged(bytes);
        (m, e)
    }

    #[test]
    fn reads_all_compressions() {
        for c in ["none", "lz4", "bz2"] {
            let (msgs, err) = read_all(&tiny_bag(c, 5));
            assert!(err.is_none(), "{c}: {err:?}");
            assert_eq!(msgs.len(), 5, "{c}");
            for (i, (conn, t, v)) in msgs.iter().enumerate() {
                assert_eq!((*conn, *v), (0, i as u32));
                // time field: sec = 5 (low word), nsec = i (high word).
                assert_eq!(*t, 5_000_000_000 + i as u64);
            }
        }
    }

    #[test]
    fn rejects_non_bags_and_reads_a_damaged_compression_name_by_the_data() {
        let (_, err) = read_all(b"#ROSBAG V1.2\nxxxxxxxx");
        assert!(matches!(err, Some(BagError::NotABag { .. })));
        for c in ["none", "lz4", "bz2"] {
            let (mut bag, offsets) = chunked_bag(c, 2, 3);
            let at = offsets[1]
                + bag[offsets[1]..]
                    .windows(12)
                    .position(|w| w == b"compression=")
                    .expect("field");
            bag[at + 12..at + 12 + c.len()].fill(b'z');
            let (msgs, err, damage) = read_damaged(&bag);
            assert!(err.is_none(), "{c}: {err:?}");
            // The data is whole: every message is read, and the header's damage is reported.
            assert_eq!(msgs.len(), 6, "{c}");
            assert_eq!(damage.len(), 1, "{c}: {damage:?}");
            assert!(
                damage[0].what.contains("zzz") && damage[0].what.contains(c),
                "{damage:?}"
            );
        }
    }

    #[test]
    fn huge_size_claim_costs_the_chunk_without_allocating() {
        // The LZ4 frame carries its content checksum: the data is read by itself.
        let (mut bag, offsets) = chunked_bag("lz4", 2, 3);
        let at = offsets[0]
            + bag[offsets[0]..]
                .windows(5)
                .position(|w| w == b"size=")
                .unwrap();
        bag[at + 5..at + 9].copy_from_slice(&u32::MAX.to_le_bytes());
        let (msgs, err, damage) = read_damaged(&bag);
        assert!(err.is_none(), "{err:?}");
        assert_eq!(msgs.len(), 6);
        assert!(
            damage.len() == 1 && damage[0].what.contains("4294967295"),
            "{damage:?}"
        );
        // Without the checksum the data vouches for nothing: the chunk is lost.
        let mut bag = tiny_bag("lz4", 3);
        let key = b"size=";
        let at = bag.windows(5).position(|w| w == key).expect("size field") + 5;
        bag[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let (msgs, err, damage) = read_damaged(&bag);
        assert!(err.is_none(), "{err:?}");
        assert!(msgs.is_empty(), "{msgs:?}");
        assert!(
            damage.len() == 1 && damage[0].what.contains("4294967295"),
            "{damage:?}"
        );
    }

    #[test]
    fn every_truncation_is_a_clean_error() {
        let bag = tiny_bag("none", 4);
        for cut in 0..bag.len() {
            let (_, err) = read_all(&bag[..cut]);
            assert!(err.is_some(), "cut at {cut} gave no error");
        }
    }

    /// A bag of `chunks` chunks of `per` messages each (values counting up), each chunk
    /// followed by its index data record, and the index section (connection and chunk info
    /// records) at the end, as rosbag writes them. Returns the bag and each chunk's offset.
    fn chunked_bag(compression: &str, chunks: u32, per: u32) -> (Vec<u8>, Vec<usize>) {
        let conn = connection_record;
        let mut body = Vec::new();
        let mut offsets = Vec::new();
        let hdr_len = MAGIC.len() + bag_header_len();
        for c in 0..chunks {
            let mut inner = if c == 0 { conn(7) } else { Vec::new() };
            let mut index = Vec::new();
            for i in 0..per {
                let v = c * per + i;
                let t = (u64::from(v) << 32) | 5;
                index.extend_from_slice(&t.to_le_bytes());
                index.extend_from_slice(&(inner.len() as u32).to_le_bytes());
                inner.extend(message_record(v, t));
            }
            let stored = compress(compression, &inner, true);
            offsets.push(hdr_len + body.len());
            body.extend(record(
                &[
                    ("compression", compression.as_bytes()),
                    ("op", &[5]),
                    ("size", &(inner.len() as u32).to_le_bytes()),
                ],
                &stored,
            ));
            body.extend(record(
                &[
                    ("conn", &0u32.to_le_bytes()),
                    ("count", &per.to_le_bytes()),
                    ("op", &[4]),
                    ("ver", &1u32.to_le_bytes()),
                ],
                &index,
            ));
        }
        let index_pos = (hdr_len + body.len()) as u64;
        body.extend(conn(7));
        for (c, &off) in offsets.iter().enumerate() {
            let mut d = Vec::new();
            d.extend_from_slice(&0u32.to_le_bytes());
            d.extend_from_slice(&per.to_le_bytes());
            let t = |v: u32| (u64::from(v) << 32) | 5;
            body.extend(record(
                &[
                    ("chunk_pos", &(off as u64).to_le_bytes()),
                    ("count", &1u32.to_le_bytes()),
                    ("end_time", &t(c as u32 * per + per - 1).to_le_bytes()),
                    ("op", &[6]),
                    ("start_time", &t(c as u32 * per).to_le_bytes()),
                    ("ver", &1u32.to_le_bytes()),
                ],
                &d,
            ));
        }
        let mut bag = MAGIC.to_vec();
        bag.extend(record(
            &[
                ("op", &[3]),
                ("index_pos", &index_pos.to_le_bytes()),
                ("conn_count", &1u32.to_le_bytes()),
                ("chunk_count", &chunks.to_le_bytes()),
            ],
            &[b' '; 64],
        ));
        assert_eq!(bag.len(), hdr_len);
        bag.extend(body);
        (bag, offsets)
    }

    #[test]
    fn a_damaged_chunk_costs_its_messages_only() {
        for compression in ["lz4", "none"] {
            let (bag, offsets) = chunked_bag(compression, 4, 3);
            let (all, err, damage) = read_damaged(&bag);
            assert!(err.is_none() && damage.is_empty(), "{err:?} {damage:?}");
            assert_eq!(all.len(), 12);
            // Damage the second chunk's header length, its data length, its data.
            let c = offsets[1];
            let hlen = u32::from_le_bytes([bag[c], bag[c + 1], bag[c + 2], bag[c + 3]]) as usize;
            let data = c + 8 + hlen;
            let op = c + bag[c..]
                .windows(4)
                .position(|w| w == b"op=\x05")
                .expect("op");
            // Stored uncompressed, a damaged record in a chunk costs that record only;
            // compressed, the chunk's data is lost with it, as it is with its header.
            let plain = compression == "none";
            for (what, at, lost) in [
                ("header length", c + 1, 3),
                ("data length", c + 4 + hlen + 2, 3),
                ("op field name", op, 3),
                ("data", data + 6, if plain { 1 } else { 3 }),
            ] {
                let mut b = bag.clone();
                b[at] ^= 0x40;
                let (got, err, damage) = read_damaged(&b);
                assert!(err.is_none(), "{compression} {what}: {err:?}");
                assert_eq!(damage.len(), 1, "{compression} {what}: {damage:?}");
                let d = &damage[0];
                assert!(
                    d.start <= at as u64 && at as u64 <= d.end,
                    "{compression} {what}: {d:?} does not hold byte {at}"
                );
                // Every message outside the damaged chunk is read, in order.
                let values: Vec<u32> = got.iter().map(|m| m.2).collect();
                let want: Vec<u32> = (0..12).filter(|v| !(3..6).contains(v)).collect();
                assert!(
                    want.iter().all(|v| values.contains(v)),
                    "{compression} {what}: {values:?}"
                );
                assert_eq!(12 - got.len(), lost, "{compression} {what}: {values:?}");
                assert!(values.windows(2).all(|w| w[0] < w[1]), "{values:?}");
                // The lost chunk's index record says what it held.
                if lost == 3 {
                    assert_eq!(d.messages.get(&0), Some(&3), "{compression} {what}: {d:?}");
                }
            }
        }
    }

    #[test]
    fn a_damaged_bag_header_is_read_past() {
        let (bag, _) = chunked_bag("lz4", 3, 2);
        let mut b = bag.clone();
        b[13 + 4 + 2] ^= 0x01; // the bag header's first field name
        let (got, err, damage) = read_damaged(&b);
        assert!(err.is_none(), "{err:?}");
        assert_eq!(got.len(), 6);
        assert!(damage.len() == 1 && damage[0].start == 13, "{damage:?}");
        // One damaged byte of the magic line is damage too; another version is not a bag.
        let mut b = bag.clone();
        b[3] = b'x';
        let (got, err, damage) = read_damaged(&b);
        assert!(
            err.is_none() && got.len() == 6 && damage.len() == 1,
            "{err:?}"
        );
        let mut b = bag;
        b[9..12].copy_from_slice(b"1.2");
        assert!(matches!(read_damaged(&b).1, Some(BagError::NotABag { .. })));
    }

    #[test]
    fn truncation_after_damage_is_still_an_error() {
        let (bag, offsets) = chunked_bag("lz4", 4, 2);
        let mut b = bag[..offsets[3] + 30].to_vec();
        b[offsets[1] + 60] ^= 0x01;
        let (got, err, damage) = read_damaged(&b);
        assert!(matches!(err, Some(BagError::Truncated { .. })), "{err:?}");
        assert_eq!(got.len(), 4, "chunks 1 and 3 of 4");
        assert_eq!(damage.len(), 1);
    }
}
