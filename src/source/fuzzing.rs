//! Entry points for fuzzing and robustness tests: whole-file readers fed from a byte slice.
//!
//! The readers stream from files, so the bytes go to a temporary file (unique per process and
//! call) that is removed afterwards. The functions exist so that `fuzz/` can drive the
//! readers through the public API exactly as `source::open` does: [`parse_bag_bytes`] for
//! ROS1 bags, [`parse_capture_bytes`] for any capture (the `.db3` and MCAP targets).

use std::sync::atomic::{AtomicU64, Ordering};

use super::realsense_bag::RealSenseBag;
use super::rosbag1::BagReader;
use super::{Source, SourceError};

/// Frames and messages a byte slice yielded before its end or its first error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParseCounts {
    /// Container messages read by [`BagReader`].
    pub messages: u64,
    /// Paired frames produced by [`RealSenseBag`].
    pub frames: u64,
}

fn temp_path() -> std::path::PathBuf {
    temp_path_with("bag")
}

fn temp_path_with(ext: &str) -> std::path::PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("manipulens-bytes-{}-{n}.{ext}", std::process::id()))
}

/// Parses `data` as any capture file [`super::open`] reads (the reader chosen by content, as
/// for a file on disk: a rosbag2 `.db3` of the SDK or of realsense-ros, an MCAP bag, a ROS1
/// bag) and drains its frames; also summarises it as `manipulens inspect` does. Returns the
/// frames (lost ones included) and the first error, if any.
pub fn parse_capture_bytes(data: &[u8], ext: &str) -> (u64, Option<SourceError>) {
    let path = temp_path_with(ext);
    if let Err(source) = std::fs::write(&path, data) {
        return (0, Some(SourceError::Io { path, source }));
    }
    let mut frames = 0;
    let mut first_err = None;
    match super::open(&path) {
        Ok(mut s) => loop {
            match s.next_frame() {
                Ok(Some(_)) => frames += 1,
                Ok(None) => break,
                Err(e) => {
                    first_err = Some(e);
                    break;
                }
            }
        },
        Err(e) => first_err = Some(e),
    }
    if let Err(e) = super::inspect::inspect(&path) {
        first_err.get_or_insert(e);
    }
    let _ = std::fs::remove_file(&path);
    (frames, first_err)
}

/// Parses `data` as a ROS1 bag twice: with the container reader (every message) and as a
/// RealSense recording (every frame). Returns the counts and the first error, if any.
pub fn parse_bag_bytes(data: &[u8]) -> (ParseCounts, Option<SourceError>) {
    let path = temp_path();
    let mut counts = ParseCounts::default();
    if let Err(source) = std::fs::write(&path, data) {
        return (
            counts,
            Some(SourceError::Io {
                path: path.clone(),
                source,
            }),
        );
    }
    let mut first_err = None;
    match BagReader::open(&path) {
        Ok(mut r) => loop {
            match r.next_message() {
                Ok(Some(_)) => counts.messages += 1,
                Ok(None) => break,
                Err(e) => {
                    first_err = Some(e.into());
                    break;
                }
            }
        },
        Err(e) => first_err = Some(e.into()),
    }
    match RealSenseBag::open(&path) {
        Ok(mut s) => loop {
            match s.next_frame() {
                Ok(Some(_)) => counts.frames += 1,
                Ok(None) => break,
                Err(e) => {
                    first_err.get_or_insert(e);
                    break;
                }
            }
        },
        Err(e) => {
            first_err.get_or_insert(e);
        }
    }
    let _ = std::fs::remove_file(&path);
    (counts, first_err)
}
