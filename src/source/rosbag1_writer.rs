//! Writer for ROS1 bag files, format 2.0, laid out as rosbag's C++ `Bag` (and so librealsense's
//! recorder) writes them: the magic line, a bag header record padded to 4 KiB, chunks (op 5,
//! `none` or `lz4` — the LZ4 *frame* format roslz4 reads: independent blocks, no block
//! checksums, content checksum, 1 MB blocks) each followed by one index record (op 4) per
//! connection in it, then every connection record (op 7) and one chunk-info record (op 6) per
//! chunk; finally the header is rewritten with the index position and counts.
//!
//! Connection records are written inside the chunk where a connection first appears and again
//! in the index section, as rosbag does. A chunk is closed once its uncompressed size passes
//! [`CHUNK_THRESHOLD`] (rosbag's default 768 KiB).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Uncompressed size after which a chunk is closed (rosbag's default).
pub const CHUNK_THRESHOLD: usize = 768 * 1024;
const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// The bag header record (header + data) takes exactly this many bytes, as in rosbag.
const HEADER_RECORD_BYTES: usize = 4096;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Stored as is.
    None,
    /// LZ4 frame format (what `rosbag record --lz4` and the RealSense SDK write).
    #[default]
    Lz4,
}

impl Compression {
    fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
        }
    }
}

/// A connection to declare: topic, type, md5sum and the full message definition text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConnectionSpec {
    /// Topic name.
    pub topic: String,
    /// Message type, e.g. `sensor_msgs/Image`.
    pub msg_type: String,
    /// MD5 of the message definition (as ROS computes it).
    pub md5sum: String,
    /// The message definition text (with dependencies, as `gendeps --cat` prints).
    pub definition: String,
}

/// Writer errors.
#[derive(Debug, thiserror::Error)]
pub enum BagWriteError {
    /// The file could not be written.
    #[error("{path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A record would not fit the format's 32-bit lengths.
    #[error("{path}: record of {bytes} bytes exceeds the 4 GiB limit of ROS bag records")]
    TooLarge {
        /// File.
        path: PathBuf,
        /// Size of the offending record.
        bytes: usize,
    },
}

struct ChunkIndex {
    pos: u64,
    start: u64,
    end: u64,
    /// conn → message count in this chunk.
    counts: BTreeMap<u32, u32>,
}

/// Streaming ROS1 bag writer (see the module docs).
pub struct BagWriter {
    path: PathBuf,
    file: BufWriter<File>,
    pos: u64,
    compression: Compression,
    connections: Vec<ConnectionSpec>,
    /// Connections already written into some chunk.
    declared: Vec<bool>,
    chunk: Vec<u8>,
    /// Per connection in the open chunk: (time ns, offset in the chunk).
    chunk_entries: BTreeMap<u32, Vec<(u64, u32)>>,
    chunk_start: u64,
    chunk_end: u64,
    chunks: Vec<ChunkIndex>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// Appends one `len=name=value` header field.
fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

/// Appends a record: header length, header, data length, data.
fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

/// ROS time as the 8-byte `time` field: `u32` seconds then `u32` nanoseconds.
fn ros_time(ns: u64) -> [u8; 8] {
    let sec = (ns / 1_000_000_000) as u32;
    let nsec = (ns % 1_000_000_000) as u32;
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&sec.to_le_bytes());
    b[4..].copy_from_slice(&nsec.to_le_bytes());
    b
}

impl BagWriter {
    /// Creates (truncates) the file and writes the magic line and a placeholder header.
    pub fn create(path: &Path, compression: Compression) -> Result<Self, BagWriteError> {
        let file = File::create(path).map_err(|source| BagWriteError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: BufWriter::with_capacity(1 << 20, file),
            pos: 0,
            compression,
            connections: Vec::new(),
            declared: Vec::new(),
            chunk: Vec::with_capacity(CHUNK_THRESHOLD * 2),
            chunk_entries: BTreeMap::new(),
            chunk_start: u64::MAX,
            chunk_end: 0,
            chunks: Vec::new(),
        };
        w.write(MAGIC)?;
        let hdr = Self::header_record(0, 0, 0);
        w.write(&hdr)?;
        Ok(w)
    }

    fn io(&self, source: std::io::Error) -> BagWriteError {
        BagWriteError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), BagWriteError> {
        self.file.write_all(bytes).map_err(|e| self.io(e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn header_record(index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
        let mut h = Vec::new();
        field(&mut h, "index_pos", &index_pos.to_le_bytes());
        field(&mut h, "conn_count", &conn_count.to_le_bytes());
        field(&mut h, "chunk_count", &chunk_count.to_le_bytes());
        field(&mut h, "op", &[3]);
        let pad = HEADER_RECORD_BYTES - 8 - h.len();
        let mut out = Vec::with_capacity(HEADER_RECORD_BYTES);
        record(&mut out, &h, &vec![b' '; pad]);
        out
    }

    /// Declares a connection and returns its id (messages name it).
    pub fn add_connection(&mut self, spec: ConnectionSpec) -> u32 {
        self.connections.push(spec);
        self.declared.push(false);
        (self.connections.len() - 1) as u32
    }

    fn connection_record(&self, id: u32, out: &mut Vec<u8>) {
        let c = &self.connections[id as usize];
        let mut h = Vec::new();
        field(&mut h, "conn", &id.to_le_bytes());
        field(&mut h, "op", &[7]);
        field(&mut h, "topic", c.topic.as_bytes());
        let mut d = Vec::new();
        field(&mut d, "md5sum", c.md5sum.as_bytes());
        field(&mut d, "message_definition", c.definition.as_bytes());
        field(&mut d, "type", c.msg_type.as_bytes());
        record(out, &h, &d);
    }

    /// Writes one serialised message on connection `conn` with record time `time_ns`.
    pub fn write_message(
        &mut self,
        conn: u32,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagWriteError> {
        if data.len() > u32::MAX as usize - 64 {
            return Err(BagWriteError::TooLarge {
                path: self.path.clone(),
                bytes: data.len(),
            });
        }
        if !self.declared[conn as usize] {
            self.declared[conn as usize] = true;
            let mut rec = Vec::new();
            self.connection_record(conn, &mut rec);
            self.chunk.extend_from_slice(&rec);
        }
        let offset = self.chunk.len() as u32;
        let mut h = Vec::with_capacity(48);
        field(&mut h, "conn", &conn.to_le_bytes());
        field(&mut h, "op", &[2]);
        field(&mut h, "time", &ros_time(time_ns));
        record(&mut self.chunk, &h, data);
        self.chunk_entries
            .entry(conn)
            .or_default()
            .push((time_ns, offset));
        self.chunk_start = self.chunk_start.min(time_ns);
        self.chunk_end = self.chunk_end.max(time_ns);
        if self.chunk.len() >= CHUNK_THRESHOLD {
            self.flush_chunk()?;
        }
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<(), BagWriteError> {
        if self.chunk_entries.is_empty() && self.chunk.is_empty() {
            return Ok(());
        }
        let size = self.chunk.len();
        let stored = match self.compression {
            Compression::None => std::mem::take(&mut self.chunk),
            Compression::Lz4 => {
                let info = lz4_flex::frame::FrameInfo::new()
                    .block_size(lz4_flex::frame::BlockSize::Max1MB)
                    .block_mode(lz4_flex::frame::BlockMode::Independent)
                    .content_checksum(true);
                let mut enc = lz4_flex::frame::FrameEncoder::with_frame_info(
                    info,
                    Vec::with_capacity(size / 2),
                );
                enc.write_all(&self.chunk).map_err(|e| self.io(e))?;
                enc.finish()
                    .map_err(|e| self.io(std::io::Error::other(e)))?
            }
        };
        let mut h = Vec::new();
        field(&mut h, "compression", self.compression.name().as_bytes());
        field(&mut h, "op", &[5]);
        field(&mut h, "size", &(size as u32).to_le_bytes());
        let pos = self.pos;
        let mut rec = Vec::with_capacity(stored.len() + 64);
        record(&mut rec, &h, &stored);
        self.write(&rec)?;
        let mut counts = BTreeMap::new();
        let entries = std::mem::take(&mut self.chunk_entries);
        for (conn, list) in &entries {
            let mut h = Vec::new();
            field(&mut h, "conn", &conn.to_le_bytes());
            field(&mut h, "count", &(list.len() as u32).to_le_bytes());
            field(&mut h, "op", &[4]);
            field(&mut h, "ver", &1u32.to_le_bytes());
            let mut d = Vec::with_capacity(list.len() * 12);
            for (t, off) in list {
                d.extend_from_slice(&ros_time(*t));
                d.extend_from_slice(&off.to_le_bytes());
            }
            let mut rec = Vec::new();
            record(&mut rec, &h, &d);
            self.write(&rec)?;
            counts.insert(*conn, list.len() as u32);
        }
        self.chunks.push(ChunkIndex {
            pos,
            start: self.chunk_start,
            end: self.chunk_end,
            counts,
        });
        self.chunk.clear();
        self.chunk_start = u64::MAX;
        self.chunk_end = 0;
        Ok(())
    }

    /// Closes the last chunk, writes the index section and the final header; returns the
    /// number of bytes written.
    pub fn finish(mut self) -> Result<u64, BagWriteError> {
        self.flush_chunk()?;
        let index_pos = self.pos;
        let mut out = Vec::new();
        for id in 0..self.connections.len() as u32 {
            self.connection_record(id, &mut out);
        }
        for c in &self.chunks {
            let mut h = Vec::new();
            field(&mut h, "chunk_pos", &c.pos.to_le_bytes());
            field(&mut h, "count", &(c.counts.len() as u32).to_le_bytes());
            field(&mut h, "end_time", &ros_time(c.end));
            field(&mut h, "op", &[6]);
            field(&mut h, "start_time", &ros_time(c.start));
            field(&mut h, "ver", &1u32.to_le_bytes());
            let mut d = Vec::new();
            for (conn, n) in &c.counts {
                d.extend_from_slice(&conn.to_le_bytes());
                d.extend_from_slice(&n.to_le_bytes());
            }
            record(&mut out, &h, &d);
        }
        self.write(&out)?;
        let total = self.pos;
        let hdr = Self::header_record(
            index_pos,
            self.connections.len() as u32,
            self.chunks.len() as u32,
        );
        self.file.flush().map_err(|e| self.io(e))?;
        let file = self.file.get_mut();
        file.seek(SeekFrom::Start(MAGIC.len() as u64))
            .and_then(|_| file.write_all(&hdr))
            .and_then(|_| file.sync_data())
            .map_err(|source| BagWriteError::Io {
                path: self.path.clone(),
                source,
            })?;
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::super::rosbag1::BagReader;
    use super::*;

    #[test]
    fn round_trips_through_the_reader() {
        for comp in [Compression::None, Compression::Lz4] {
            let dir = tempfile::tempdir().expect("tempdir");
            let p = dir.path().join("t.bag");
            let mut w = BagWriter::create(&p, comp).expect("create");
            let a = w.add_connection(ConnectionSpec {
                topic: "/a".into(),
                msg_type: "std_msgs/UInt32".into(),
                md5sum: "304a39449588c7f8ce2df6e8001c5fce".into(),
                definition: "uint32 data\n".into(),
            });
            // Big payloads force several chunks.
            let big = vec![7u8; 300_000];
            for i in 0..10u64 {
                w.write_message(a, 1 + i * 1000, &big[..(i as usize + 1) * 20_000])
                    .expect("msg");
            }
            w.finish().expect("finish");
            let mut r = BagReader::open(&p).expect("open");
            assert!(r.header().chunk_count >= 2, "{:?}", r.header());
            assert_eq!(r.header().conn_count, 1);
            let mut n = 0;
            while let Some(m) = r.next_message().expect("read") {
                assert_eq!(m.time_ns, 1 + n * 1000);
                assert_eq!(m.data.len(), (n as usize + 1) * 20_000);
                assert_eq!(m.connection.map(|c| c.topic.as_str()), Some("/a"));
                n += 1;
            }
            assert_eq!(n, 10);
            let len = std::fs::metadata(&p).expect("meta").len();
            assert!(r.header().index_pos > 4096 && r.header().index_pos < len);
        }
    }
}
