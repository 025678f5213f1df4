//! The MCAP session writer.
//!
//! Channels are created on first use. Protobuf messages carry the schema descriptor that the
//! `foxglove` crate ships; JSON channels carry a JSON schema. Every timestamp is the frame's
//! capture time.
//!
//! Robustness: [`McapSession::finish`] writes summary and footer (call it, also after an error
//! upstream: everything written so far stays in the file). In crash-safe mode the writer never
//! seeks back and closes a chunk at every [`McapSession::flush`], so a killed process leaves a
//! file whose complete chunks a streaming reader can read.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use thiserror::Error;

/// Failures writing the session log.
#[derive(Debug, Error)]
pub enum SinkError {
    /// The output file could not be created.
    #[error("cannot create {path}")]
    Create {
        /// Output path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The MCAP library failed.
    #[error("MCAP write to {path} failed")]
    Mcap {
        /// Output path.
        path: PathBuf,
        /// What failed.
        source: mcap::McapError,
    },
    /// A write after the log was finished (a bug of the caller).
    #[error("MCAP write to {path} failed: the log is already finished")]
    Finished {
        /// Output path.
        path: PathBuf,
    },
    /// A message could not be encoded.
    #[error("cannot encode a message for {topic}: {message}")]
    Encode {
        /// Topic.
        topic: String,
        /// What failed.
        message: String,
    },
}

/// How to write.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinkOptions {
    /// Never seek; chunks are closed at every flush, so a killed process leaves a readable file.
    pub crash_safe: bool,
    /// Chunk compression (zstd) on or off.
    pub compress: bool,
}

impl Default for SinkOptions {
    fn default() -> Self {
        SinkOptions {
            crash_safe: true,
            compress: true,
        }
    }
}

/// An open session log.
pub struct McapSession {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

impl McapSession {
    /// Creates the file and writes the header.
    pub fn create(path: &Path, options: SinkOptions) -> Result<Self, SinkError> {
        // `-o out/session.mcap` in a fresh checkout: make the folder rather than fail.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| SinkError::Create {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let file = File::create(path).map_err(|source| SinkError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let opts = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("manipulens ", env!("CARGO_PKG_VERSION")))
            .compression(options.compress.then_some(mcap::Compression::Zstd))
            // Level 1: about a third less CPU than the default (3) for about 10 % more bytes
            // (depth images dominate), and the writer shares the cores with inference.
            .compression_level(1)
            .chunk_size(Some(4 << 20))
            .disable_seeking(options.crash_safe);
        let writer = opts
            .create(BufWriter::new(file))
            .map_err(|source| SinkError::Mcap {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(McapSession {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    /// The output path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_err(&self, e: impl Into<mcap::McapError>) -> SinkError {
        SinkError::Mcap {
            path: self.path.clone(),
            source: e.into(),
        }
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, SinkError> {
        let path = self.path.clone();
        self.writer.as_mut().ok_or(SinkError::Finished { path })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: (&str, &str, &[u8]),
        message_encoding: &str,
    ) -> Result<u16, SinkError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let (name, encoding, data) = schema;
        let w = self.writer()?;
        let schema_id = w.add_schema(name, encoding, data);
        let id = schema_id
            .and_then(|sid| w.add_channel(sid, topic, message_encoding, &Default::default()))
            .map_err(|e| self.mcap_err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write_raw(&mut self, channel: u16, time_ns: u64, data: &[u8]) -> Result<(), SinkError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        let res = self.writer()?.write_to_known_channel(&header, data);
        res.map_err(|e| self.mcap_err(e))
    }

    /// Writes a Foxglove well-known message (protobuf).
    pub fn write_foxglove<T: Encode>(
        &mut self,
        topic: &str,
        time_ns: u64,
        msg: &T,
    ) -> Result<(), SinkError> {
        let schema = T::get_schema().ok_or_else(|| SinkError::Encode {
            topic: topic.into(),
            message: "message type has no schema".into(),
        })?;
        let channel = self.channel(
            topic,
            (&schema.name, &schema.encoding, &schema.data),
            &T::get_message_encoding(),
        )?;
        let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(256));
        msg.encode(&mut buf).map_err(|e| SinkError::Encode {
            topic: topic.into(),
            message: e.to_string(),
        })?;
        self.write_raw(channel, time_ns, &buf)
    }

    /// Writes a JSON message on a channel with the given JSON schema (serialised only when the
    /// channel is new). A non-finite number has become null on its way into a `Value`, and is
    /// refused here rather than logged as a silent hole.
    pub fn write_json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
        time_ns: u64,
        value: &serde_json::Value,
    ) -> Result<(), SinkError> {
        if contains_null_number(value) {
            return Err(SinkError::Encode {
                topic: topic.into(),
                message: "a numeric field is not finite".into(),
            });
        }
        let channel = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let schema_bytes = serde_json::to_vec(schema).map_err(|e| SinkError::Encode {
                    topic: topic.into(),
                    message: e.to_string(),
                })?;
                self.channel(topic, (schema_name, "jsonschema", &schema_bytes), "json")?
            }
        };
        let data = serde_json::to_vec(value).map_err(|e| SinkError::Encode {
            topic: topic.into(),
            message: e.to_string(),
        })?;
        self.write_raw(channel, time_ns, &data)
    }

    /// Writes a metadata record (string key/values).
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: std::collections::BTreeMap<String, String>,
    ) -> Result<(), SinkError> {
        let md = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        };
        let res = self.writer()?.write_metadata(&md);
        res.map_err(|e| self.mcap_err(e))
    }

    /// Closes the current chunk and pushes it to the OS: after this, a killed process loses
    /// nothing written before.
    pub fn flush(&mut self) -> Result<(), SinkError> {
        let res = self.writer()?.flush();
        res.map_err(|e| self.mcap_err(e))?;
        Ok(())
    }

    /// Writes the summary and footer and closes the file.
    pub fn finish(&mut self) -> Result<(), SinkError> {
        let Some(mut w) = self.writer.take() else {
            return Ok(());
        };
        w.finish().map_err(|e| self.mcap_err(e))?;
        let mut inner = w.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| self.mcap_err(e))?;
        Ok(())
    }
}

impl Drop for McapSession {
    fn drop(&mut self) {
        if self.writer.is_some() {
            if let Err(e) = self.finish() {
                tracing::error!("{e}");
            }
        }
    }
}

/// serde_json serialises NaN/∞ as null: catch that rather than log a silent hole.
fn contains_null_number(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => true,
        serde_json::Value::Array(a) => a.iter().any(contains_null_number),
        serde_json::Value::Object(o) => o.values().any(contains_null_number),
        _ => false,
    }
}
