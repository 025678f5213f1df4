//! `manipulens pose <capture>`: a pose backend on every colour frame of a recorded capture,
//! writing OpenPose's `--write_json` files, so a capture's 2-D keypoints can be handed to other
//! tools without running `assess`.
//!
//! Frames are read in order (with `--frames START:END` only those are decoded) and the backend
//! keeps its tracking state from frame to frame, as in `assess`. Frame `i` of capture
//! `<stem>.<ext>` goes to `<out_dir>/<stem>_<i:012>_keypoints.json` with every person found
//! (no 3-D: nothing is lifted here; `assess --write-json` adds `pose_keypoints_3d`). A capture
//! that breaks off mid-way keeps every file written before the damage, and the error says so.

use std::path::{Path, PathBuf};

use super::openpose_json::{self, JsonPerson};
use super::{PoseError, PoseModel, RgbImage};
use crate::source::{self, SourceError};

/// A failure of a capture run.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The capture could not be opened or read.
    #[error("{0} (after {1} frame(s) written)")]
    Source(#[source] SourceError, u64),
    /// The pose backend or an output file failed.
    #[error(transparent)]
    Pose(#[from] PoseError),
}

/// What a capture run wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureResult {
    /// The capture.
    pub capture: PathBuf,
    /// JSON files written (one per processed frame).
    pub files: u64,
    /// Frames in which at least one person was found.
    pub frames_with_people: u64,
}

/// Whether `path` is a capture (a recording, or an image folder with `calibration.toml`)
/// rather than still images.
pub fn is_capture(path: &Path) -> bool {
    if path.is_dir() {
        return path.join("calibration.toml").is_file();
    }
    matches!(
        source::sniff(path),
        Ok(source::CaptureFormat::RosBag1
            | source::CaptureFormat::Sqlite
            | source::CaptureFormat::Mcap)
    )
}

/// The file of frame `index` of the capture named `stem`.
pub fn frame_file(out_dir: &Path, stem: &str, index: u64) -> PathBuf {
    out_dir.join(openpose_json::file_name(&format!("{stem}_{index:012}")))
}

/// Runs `backend` on the frames of `capture` (all, or `frames` = START..END) and writes one
/// OpenPose JSON file per frame into `out_dir`.
pub fn run_on_capture(
    capture: &Path,
    frames: Option<(u64, u64)>,
    backend: &mut dyn PoseModel,
    out_dir: &Path,
) -> Result<CaptureResult, CaptureError> {
    std::fs::create_dir_all(out_dir).map_err(|source| PoseError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut src = source::open(capture).map_err(|e| CaptureError::Source(e, 0))?;
    if let Some((a, b)) = frames {
        src.decode_only(a..b);
    }
    let stem = capture
        .file_stem()
        .map_or_else(|| "capture".into(), |s| s.to_string_lossy().into_owned());
    backend.reset();
    let mut result = CaptureResult {
        capture: capture.to_path_buf(),
        files: 0,
        frames_with_people: 0,
    };
    loop {
        let frame = match src.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err(CaptureError::Source(e, result.files)),
        };
        if let Some((a, b)) = frames {
            if frame.index < a {
                continue;
            }
            if frame.index >= b {
                break;
            }
        }
        let c = &frame.color;
        let persons = backend.estimate(RgbImage::new(c.width, c.height, &c.data)?)?;
        let people: Vec<JsonPerson> = persons.iter().map(JsonPerson::from).collect();
        openpose_json::write_frame(&frame_file(out_dir, &stem, frame.index), &people)?;
        result.files += 1;
        result.frames_with_people += u64::from(!people.is_empty());
    }
    tracing::info!(capture = %capture.display(), files = result.files,
        with_people = result.frames_with_people, backend = backend.name(), "pose on capture done");
    Ok(result)
}
