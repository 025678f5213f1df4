//! Capture sources: RealSense recordings and other RGB-D captures as a stream of paired frames.
//!
//! Design:
//! * [`Source`] yields time-ordered [`RgbdFrame`]s one at a time. Sources stream: a ROS1 bag is
//!   read chunk by chunk (one decompressed chunk in memory), so memory stays bounded whatever
//!   the file size.
//! * Colour and depth are paired by timestamp ([`pairing`]): nearest neighbours within half a
//!   frame period; unpaired and dropped frames are counted in [`PairingStats`], never reused.
//! * Errors are values ([`SourceError`]) that name the file and what is wrong. A damaged file
//!   yields every frame before the damage and then the error, then `None`.
//! * [`open`] picks the reader by content (magic bytes), never by file name.
//!
//! Modules: [`rosbag1`] (container), [`rosmsg`] (ROS1 message decoding), [`realsense_bag`]
//! (RealSense topic layout → frames), [`rosbag2`] (SDK ≥ 2.58.1 `.db3` recordings, with
//! [`cdr`] for ROS 2 message decoding and [`pngdec`] for their PNG images), [`ros2_driver`]
//! (realsense-ros bags in sqlite or MCAP storage), [`lz4frame`] (LZ4 frames of bag chunks), [`pixels`] (encodings → RGB8 / raw depth), [`pairing`],
//! [`librealsense`] (live cameras and SDK playback through librealsense, loaded at run time),
//! [`image_folder`] (PNG/JPEG + depth PNG folders with a calibration TOML), [`fuzzing`]
//! (byte-slice entry points for the fuzz target), [`frame`] (output types), [`inspect`] (capture summary for `manipulens inspect`), [`digest`]
//! (the input's SHA-256, also of an image folder).

pub(crate) mod assembly;
pub mod cdr;
pub mod damage;
pub mod digest;
pub mod frame;
pub mod fuzzing;
pub mod image_folder;
pub mod inspect;
pub mod librealsense;
pub mod lz4frame;
pub mod mcap_walk;
pub mod pairing;
pub mod pixels;
pub mod pngdec;
pub mod realsense_bag;
pub mod realsense_writer;
pub mod ros2_driver;
pub mod rosbag1;
pub mod rosbag1_writer;
pub mod rosbag2;
pub mod rosmsg;
pub mod rows;
pub mod sqlite_recover;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
pub use image_folder::ImageFolder;
pub use pairing::{PairingStats, StreamCounts};
pub use realsense_bag::RealSenseBag;
pub use rosbag1::BagError;
pub use rosbag2::RealSenseDb3;

/// Errors of the sources; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The file could not be opened or read.
    #[error("{path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The SQLite database (rosbag2 `.db3`) could not be read.
    #[error("{path}: sqlite")]
    Sqlite {
        /// File.
        path: PathBuf,
        /// Cause.
        source: rusqlite::Error,
    },
    /// The MCAP container could not be read (truncation, corrupt record …).
    #[error("{path}: mcap")]
    Mcap {
        /// File.
        path: PathBuf,
        /// Cause.
        source: mcap::McapError,
    },
    /// Container-level damage (truncation, corrupt chunk …).
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The content is not a capture format this crate reads.
    #[error("{path}: unknown capture format: {what}")]
    UnknownFormat {
        /// File.
        path: PathBuf,
        /// What was found.
        what: String,
    },
    /// A required stream is absent.
    #[error("{path}: no {stream} stream in the capture (streams found: {found})")]
    MissingStream {
        /// File.
        path: PathBuf,
        /// "depth" or "colour".
        stream: &'static str,
        /// The streams that are there.
        found: String,
    },
    /// A stream uses a pixel encoding this crate does not convert.
    #[error("{path}: {stream} stream has unsupported encoding {encoding:?}")]
    UnknownEncoding {
        /// File.
        path: PathBuf,
        /// Which stream.
        stream: String,
        /// The encoding name.
        encoding: String,
    },
    /// A message could not be decoded.
    #[error("{path}: bad message on {topic}: {reason}")]
    Message {
        /// File.
        path: PathBuf,
        /// Topic of the message.
        topic: String,
        /// What is wrong.
        reason: String,
    },
    /// librealsense is missing or failed (live cameras, SDK playback).
    #[error("{path}")]
    RealSense {
        /// The camera or file.
        path: PathBuf,
        /// Cause.
        source: librealsense::RealSenseError,
    },
    /// Calibration is missing or inconsistent.
    #[error("{path}: calibration: {what}")]
    Calibration {
        /// File.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// A capture as a stream of paired colour + depth frames in time order.
pub trait Source: Send + std::fmt::Debug {
    /// The next pair; `Ok(None)` at the end. After an error that ends the capture (truncation,
    /// corrupt chunk) the following calls return `Ok(None)`.
    fn next_frame(&mut self) -> Result<Option<RgbdFrame>, SourceError>;
    /// Calibration shared by all frames.
    fn calibration(&self) -> &Arc<Calibration>;
    /// Pairing counters so far (final once `next_frame` returned `None`).
    fn stats(&self) -> PairingStats;
    /// The capture's path.
    fn path(&self) -> &Path;
    /// Human-readable format name.
    fn format_name(&self) -> &'static str;
    /// How much of the capture has been consumed, in `[0, 1]`, for progress and ETA; `None`
    /// when the format cannot tell.
    fn progress(&self) -> Option<f64> {
        None
    }
    /// Only frames with an index in `range` need their pixels: the others are only accounted
    /// for (counted, timed, paired, with their motion samples), with [`RgbdFrame::pixels`]
    /// false and empty image data. A `--frames` range uses it, so that the rest of a long
    /// recording costs reading, not decoding. Every frame in `range` keeps its pixels; a
    /// source may also decode a few frames outside it (those read before their pairing is
    /// decided), or ignore the call.
    fn decode_only(&mut self, range: std::ops::Range<u64>) {
        let _ = range;
    }
    /// Asks the source to hash its input file (SHA-256) as it reads it, so that the digest
    /// costs no second pass over the file; call before the first [`Source::next_frame`].
    /// `false` when this source cannot (the caller then hashes the file itself).
    fn hash_input(&mut self) -> bool {
        false
    }
    /// With [`Source::hash_input`] on: reads what the source has not read yet and returns the
    /// whole input's SHA-256 in hex; the source gives no more frames afterwards. `None` when
    /// hashing is off.
    fn input_sha256(&mut self) -> Option<std::io::Result<String>> {
        None
    }
    /// The damage the source read past so far, with the frames it cost (final once
    /// `next_frame` returned `None`); empty for an undamaged capture.
    fn damage(&self) -> Vec<damage::DamagedRange> {
        Vec::new()
    }
}

/// Capture formats recognised by [`sniff`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum CaptureFormat {
    /// ROS1 bag v2.0 (RealSense SDK ≤ 2.57).
    RosBag1,
    /// SQLite database (rosbag2 `.db3`, RealSense SDK ≥ 2.58.1 or realsense-ros).
    Sqlite,
    /// MCAP file (rosbag2 with MCAP storage).
    Mcap,
    /// A directory (image folder).
    Directory,
}

/// Identifies a capture by its content.
pub fn sniff(path: &Path) -> Result<CaptureFormat, SourceError> {
    let io = |source| SourceError::Io {
        path: path.to_path_buf(),
        source,
    };
    if path.is_dir() {
        return Ok(CaptureFormat::Directory);
    }
    let mut head = [0u8; 16];
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut n = 0;
    while n < head.len() {
        match f.read(&mut head[n..]).map_err(io)? {
            0 => break,
            k => n += k,
        }
    }
    let head = &head[..n];
    if head.is_empty() {
        return Err(SourceError::UnknownFormat {
            path: path.to_path_buf(),
            what: "the file is empty (0 bytes): an interrupted copy or recording?".into(),
        });
    }
    if head.starts_with(b"#ROSBAG V2.0") {
        Ok(CaptureFormat::RosBag1)
    } else if head.starts_with(b"SQLite format 3\0") {
        Ok(CaptureFormat::Sqlite)
    } else if head.starts_with(b"\x89MCAP") {
        Ok(CaptureFormat::Mcap)
    } else if head.starts_with(b"#ROSBAG") {
        Err(SourceError::UnknownFormat {
            path: path.to_path_buf(),
            what: format!(
                "ROS bag version {:?} (only 2.0 is supported)",
                String::from_utf8_lossy(head).trim()
            ),
        })
    } else {
        Err(SourceError::UnknownFormat {
            path: path.to_path_buf(),
            what: format!(
                "unrecognised leading bytes {head:02x?} (expected a RealSense .bag, a rosbag2 \
                 .db3 or .mcap, or a folder of images)"
            ),
        })
    }
}

/// Opens any supported capture, choosing the reader by content.
pub fn open(path: &Path) -> Result<Box<dyn Source>, SourceError> {
    match sniff(path)? {
        CaptureFormat::RosBag1 => Ok(Box::new(RealSenseBag::open(path)?)),
        // The same storage holds SDK recordings and realsense-ros bags: decide by topics.
        CaptureFormat::Sqlite if ros2_driver::is_driver_db3(path)? => {
            Ok(Box::new(ros2_driver::RosDriverBag::open(path)?))
        }
        CaptureFormat::Sqlite => Ok(Box::new(RealSenseDb3::open(path)?)),
        CaptureFormat::Mcap => Ok(Box::new(ros2_driver::RosDriverBag::open(path)?)),
        CaptureFormat::Directory => Ok(Box::new(ImageFolder::open(path)?)),
    }
}
