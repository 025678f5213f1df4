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

use std::collections::HashMap;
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

/// A record inside a chunk: message (conn, time) or connection, and its data range.
type InnerRecord = (Option<(u32, u64)>, Option<Connection>, usize, usize);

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

/// Sequential message reader over a ROS1 bag (see the module docs).
pub struct BagReader {
    path: PathBuf,
    file: BufReader<HashedFile>,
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
    /// Scratch buffer for compressed chunk data.
    raw: Vec<u8>,
    compressions: Vec<String>,
    chunks_read: u64,
    done: bool,
}

impl std::fmt::Debug for BagReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagReader")
            .field("path", &self.path)
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

impl BagReader {
    /// Opens a bag and reads its header record.
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let io = |source| BagError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut r = Self {
            path: path.to_path_buf(),
            file: BufReader::with_capacity(1 << 16, HashedFile { file, sha: None }),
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
            raw: Vec::new(),
            compressions: Vec::new(),
            chunks_read: 0,
            done: false,
        };
        let mut magic = [0u8; 13];
        if file_len < MAGIC.len() as u64 {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
            });
        }
        r.file.read_exact(&mut magic).map_err(io)?;
        if magic != MAGIC {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
            });
        }
        r.pos = MAGIC.len() as u64;
        let start = r.pos;
        let (hbuf, data_len) = r.read_record_header()?;
        let h = Header::parse(&hbuf).map_err(|w| r.corrupt(start, w))?;
        if h.op().map_err(|w| r.corrupt(start, w))? != 3 {
            return Err(r.corrupt(start, "first record is not the bag header".into()));
        }
        r.header = BagHeaderInfo {
            index_pos: h.u64("index_pos").map_err(|w| r.corrupt(start, w))?,
            conn_count: h.u32("conn_count").map_err(|w| r.corrupt(start, w))?,
            chunk_count: h.u32("chunk_count").map_err(|w| r.corrupt(start, w))?,
        };
        r.skip(data_len, start, "bag header padding")?;
        Ok(r)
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

    fn corrupt(&self, offset: u64, what: String) -> BagError {
        BagError::Corrupt {
            path: self.path.clone(),
            offset,
            what,
        }
    }

    fn truncated(&self, offset: u64, what: &str) -> BagError {
        BagError::Truncated {
            path: self.path.clone(),
            offset,
            what: what.to_string(),
        }
    }

    fn remaining(&self) -> u64 {
        self.file_len.saturating_sub(self.pos)
    }

    fn read_exact_into(&mut self, buf: &mut [u8], offset: u64, what: &str) -> Result<(), BagError> {
        match self.file.read_exact(buf) {
            Ok(()) => {
                self.pos += buf.len() as u64;
                Ok(())
            }
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                Err(self.truncated(offset, what))
            }
            Err(source) => Err(BagError::Io {
                path: self.path.clone(),
                source,
            }),
        }
    }

    fn read_len(&mut self, offset: u64, what: &str, cap: u64) -> Result<u64, BagError> {
        let mut b = [0u8; 4];
        self.read_exact_into(&mut b, offset, what)?;
        let len = u64::from(u32::from_le_bytes(b));
        if len > self.remaining() {
            return Err(self.truncated(
                offset,
                &format!(
                    "{what} claims {len} bytes, {} left in the file",
                    self.remaining()
                ),
            ));
        }
        if len > cap {
            return Err(self.corrupt(offset, format!("{what} of {len} bytes exceeds {cap}")));
        }
        Ok(len)
    }

    /// From now on, hashes the file (SHA-256) as it is read; the bytes already read are hashed
    /// first, from the start of the file. [`BagReader::finish_hash`] gives the digest.
    pub fn hash_input(&mut self) -> std::io::Result<()> {
        let inner = self.file.get_mut();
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
        self.file.get_ref().sha.as_ref()?;
        self.done = true;
        let inner = self.file.get_mut();
        let rest = std::io::copy(inner, &mut std::io::sink());
        let h = inner.sha.take()?;
        Some(rest.map(|_| sha256_hex(h)))
    }

    /// Reads a record's header bytes and its data length (data not consumed).
    fn read_record_header(&mut self) -> Result<(Vec<u8>, u64), BagError> {
        let start = self.pos;
        let hlen = self.read_len(start, "record header", MAX_HEADER_BYTES)?;
        let mut hbuf = vec![0u8; hlen as usize];
        self.read_exact_into(&mut hbuf, start, "record header")?;
        let dlen = self.read_len(start, "record data", u64::MAX)?;
        Ok((hbuf, dlen))
    }

    fn skip(&mut self, n: u64, offset: u64, what: &str) -> Result<(), BagError> {
        if n > self.remaining() {
            return Err(self.truncated(offset, what));
        }
        self.file
            .seek_relative(n as i64)
            .map_err(|source| BagError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.pos += n;
        Ok(())
    }

    /// Reads and decompresses the chunk whose header has been parsed.
    fn load_chunk(&mut self, h: &Header<'_>, data_len: u64, offset: u64) -> Result<(), BagError> {
        let compression = h
            .string("compression")
            .map_err(|w| self.corrupt(offset, w))?;
        let size = u64::from(h.u32("size").map_err(|w| self.corrupt(offset, w))?);
        if size > MAX_CHUNK_BYTES {
            return Err(self.corrupt(
                offset,
                format!("chunk claims {size} uncompressed bytes (limit {MAX_CHUNK_BYTES})"),
            ));
        }
        // Both buffers only grow (`data_len` is bounded by the file, `size` by the cap), so
        // steady-state chunks cost no allocation and no zeroing.
        let data_len = data_len as usize;
        let mut raw = std::mem::take(&mut self.raw);
        if raw.len() < data_len {
            raw.resize(data_len, 0);
        }
        let res = self.read_exact_into(&mut raw[..data_len], offset, "chunk data");
        if let Err(e) = res {
            self.raw = raw;
            return Err(e);
        }
        let raw_data = &raw[..data_len];
        let mut out = std::mem::take(&mut self.chunk);
        self.chunk_len = 0;
        let result = match compression.as_str() {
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
        self.raw = raw;
        let got = match result {
            Ok(n) => n,
            Err(w) => {
                self.chunk = out;
                return Err(self.corrupt(offset, w));
            }
        };
        if got as u64 != size {
            self.chunk = out;
            return Err(self.corrupt(
                offset,
                format!("{compression} chunk decodes to {got} bytes, header says {size}"),
            ));
        }
        if !self.compressions.contains(&compression) {
            self.compressions.push(compression);
        }
        self.chunk = out;
        self.chunk_len = got;
        self.chunk_pos = 0;
        self.chunk_offset = offset;
        self.chunks_read += 1;
        Ok(())
    }

    /// Next message in file order, or `None` at the end of the file. After an error the
    /// reader is finished and returns `None`.
    pub fn next_message(&mut self) -> Result<Option<MessageRef<'_>>, BagError> {
        if self.done {
            return Ok(None);
        }
        match self.advance() {
            Ok(Some((conn, time_ns, start, end))) => Ok(Some(MessageRef {
                conn,
                time_ns,
                data: &self.chunk[start..end],
                connection: self.connections.get(&conn),
            })),
            Ok(None) => {
                self.done = true;
                Ok(None)
            }
            Err(e) => {
                self.done = true;
                Err(e)
            }
        }
    }

    /// Finds the next message; returns (conn, time, range in `self.chunk`).
    fn advance(&mut self) -> Result<Option<(u32, u64, usize, usize)>, BagError> {
        loop {
            // Records inside the current chunk.
            while self.chunk_pos < self.chunk_len {
                let at = self.chunk_pos;
                let off = self.chunk_offset;
                let buf = &self.chunk[..self.chunk_len];
                let parse = || -> Result<InnerRecord, String> {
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
                        2 => Ok((Some((h.u32("conn")?, h.time("time")?)), None, ds, de)),
                        7 => Ok((None, Some(parse_connection(&h, &buf[ds..de])?), ds, de)),
                        _ => Ok((None, None, ds, de)),
                    }
                };
                let (msg, conn, ds, de) = parse().map_err(|w| {
                    self.corrupt(off, format!("in chunk, record at chunk byte {at}: {w}"))
                })?;
                self.chunk_pos = de;
                if let Some(c) = conn {
                    self.connections.insert(c.id, c);
                }
                if let Some((conn, time)) = msg {
                    return Ok(Some((conn, time, ds, de)));
                }
            }
            // Next top-level record.
            if self.pos >= self.file_len {
                if self.header.index_pos > self.file_len {
                    return Err(self.truncated(
                        self.pos,
                        &format!(
                            "file ends before the index the header places at byte {}",
                            self.header.index_pos
                        ),
                    ));
                }
                return Ok(None);
            }
            let start = self.pos;
            let (hbuf, dlen) = self.read_record_header()?;
            let h = Header::parse(&hbuf).map_err(|w| self.corrupt(start, w))?;
            match h.op().map_err(|w| self.corrupt(start, w))? {
                5 => self.load_chunk(&h, dlen, start)?,
                7 => {
                    let mut data = vec![0u8; dlen as usize];
                    self.read_exact_into(&mut data, start, "connection record")?;
                    let c = parse_connection(&h, &data).map_err(|w| self.corrupt(start, w))?;
                    self.connections.insert(c.id, c);
                }
                2 => {
                    // Unchunked message: hold it as a one-message "chunk".
                    let conn = h.u32("conn").map_err(|w| self.corrupt(start, w))?;
                    let time = h.time("time").map_err(|w| self.corrupt(start, w))?;
                    let n = dlen as usize;
                    let mut data = std::mem::take(&mut self.chunk);
                    if data.len() < n {
                        data.resize(n, 0);
                    }
                    let r = self.read_exact_into(&mut data[..n], start, "message record");
                    self.chunk = data;
                    self.chunk_len = if r.is_ok() { n } else { 0 };
                    r?;
                    self.chunk_pos = n;
                    return Ok(Some((conn, time, 0, n)));
                }
                3 => {
                    return Err(self.corrupt(start, "second bag header record".into()));
                }
                _ => self.skip(dlen, start, "index record")?,
            }
        }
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

    /// A small bag with one connection and `n` messages in one chunk of the given compression.
    pub(crate) fn tiny_bag(compression: &str, n: u32) -> Vec<u8> {
        let mut conn_data = Vec::new();
        for (k, v) in [("type", "std_msgs/UInt32"), ("md5sum", "abc")] {
            let f = format!("{k}={v}");
            conn_data.extend_from_slice(&(f.len() as u32).to_le_bytes());
            conn_data.extend_from_slice(f.as_bytes());
        }
        let mut inner = record(
            &[
                ("op", &[7]),
                ("conn", &0u32.to_le_bytes()),
                ("topic", b"/x"),
            ],
            &conn_data,
        );
        for i in 0..n {
            let t = (u64::from(i) << 32) | 5;
            inner.extend(record(
                &[
                    ("op", &[2]),
                    ("conn", &0u32.to_le_bytes()),
                    ("time", &t.to_le_bytes()),
                ],
                &i.to_le_bytes(),
            ));
        }
        let stored = match compression {
            "none" => inner.clone(),
            "lz4" => {
                let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
                std::io::Write::write_all(&mut enc, &inner).expect("in memory");
                enc.finish().expect("in memory")
            }
            "bz2" => {
                let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
                std::io::Write::write_all(&mut enc, &inner).expect("in memory");
                enc.finish().expect("in memory")
            }
            _ => unreachable!(),
        };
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
        let hdr_len = record(
            &[
                ("op", &[3]),
                ("index_pos", &[0; 8]),
                ("conn_count", &[0; 4]),
                ("chunk_count", &[0; 4]),
            ],
            &[b' '; 64],
        )
        .len();
        let index_pos = (MAGIC.len() + hdr_len + chunk.len()) as u64;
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

    fn read_all(bytes: &[u8]) -> (Vec<(u32, u64, u32)>, Option<BagError>) {
        let dir = std::env::temp_dir().join(format!("mlens-bag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = dir.join(format!("t{n}.bag"));
        std::fs::write(&p, bytes).expect("write temp bag");
        let mut out = Vec::new();
        let mut err = None;
        match BagReader::open(&p) {
            Ok(mut r) => loop {
                match r.next_message() {
                    Ok(Some(m)) => {
                        let v = read_u32(m.data, 0).unwrap_or(u32::MAX);
                        out.push((m.conn, m.time_ns, v));
                    }
                    Ok(None) => break,
                    Err(e) => {
                        err = Some(e);
                        break;
                    }
                }
            },
            Err(e) => err = Some(e),
        }
        let _ = std::fs::remove_file(&p);
        (out, err)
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
    fn rejects_non_bags_and_bad_compression() {
        let (_, err) = read_all(b"#ROSBAG V1.2\nxxxxxxxx");
        assert!(matches!(err, Some(BagError::NotABag { .. })));
        let mut bag = tiny_bag("none", 2);
        let at = bag
            .windows(16)
            .position(|w| w == b"compression=none")
            .expect("field");
        bag[at + 12..at + 16].copy_from_slice(b"zzzz");
        let (_, err) = read_all(&bag);
        assert!(
            matches!(err, Some(BagError::Corrupt { ref what, .. }) if what.contains("zzzz")),
            "{err:?}"
        );
    }

    #[test]
    fn huge_size_claim_is_rejected_without_allocating() {
        let mut bag = tiny_bag("lz4", 3);
        let key = b"size=";
        let at = bag.windows(5).position(|w| w == key).expect("size field") + 5;
        bag[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let (msgs, err) = read_all(&bag);
        assert!(msgs.is_empty());
        assert!(
            matches!(err, Some(BagError::Corrupt { ref what, .. }) if what.contains("4294967295")),
            "{err:?}"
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
}
