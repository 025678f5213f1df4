//! `assess --write-json DIR`: the subject's keypoints of every frame as OpenPose `--write_json`
//! files, so other tools (Pose2Sim-style pipelines, OpenPose viewers) can take a capture's
//! keypoints.
//!
//! One file per read frame, `<capture stem>_<frame:012>_keypoints.json`, in the format of
//! [`crate::pose::openpose_json`]: `pose_keypoints_2d` in colour-image pixels (OpenPose's
//! corner-based convention on disk), the hand arrays where the pose model gave hand
//! landmarks, and `pose_keypoints_3d` in metres in the colour camera frame C for the keypoints
//! the arm stage placed in 3-D. A frame without a subject gets a file with no people, so the
//! folder replays frame for frame (`--keypoints-json`); frames outside `--frames` get no file.
//! The 2-D keypoints are the ones the arm stage used (after `--smooth` when it is on), written
//! with the shortest decimal that reads back to the same `f32`, so replaying the folder with
//! `--keypoints-json DIR --ignore-3d` gives the same assessment.

use std::path::{Path, PathBuf};

use super::{SessionEnd, SessionSink, SinkError};
use crate::pose::openpose_json::{self, JsonPerson, Keypoint3d};
use crate::pose::BODY25_LEN;
use crate::record::FrameRecord;
use crate::source::RgbdFrame;

/// Writes one OpenPose JSON file per frame into a folder.
#[derive(Debug)]
pub struct KeypointJsonSink {
    dir: PathBuf,
    stem: String,
    written: u64,
}

impl KeypointJsonSink {
    /// Creates `dir` (and its parents) for the frames of the capture named `capture`.
    pub fn create(dir: &Path, capture: &Path) -> Result<Self, SinkError> {
        std::fs::create_dir_all(dir).map_err(|source| SinkError::Create {
            path: dir.to_path_buf(),
            source,
        })?;
        let stem = capture
            .file_stem()
            .map_or_else(|| "capture".into(), |s| s.to_string_lossy().into_owned());
        Ok(KeypointJsonSink {
            dir: dir.to_path_buf(),
            stem,
            written: 0,
        })
    }

    /// The file of frame `index`.
    pub fn path_of(&self, index: u64) -> PathBuf {
        crate::pose::capture::frame_file(&self.dir, &self.stem, index)
    }

    /// Files written so far.
    pub fn written(&self) -> u64 {
        self.written
    }
}

/// The frame's subject as one OpenPose person (none when no subject was found).
pub fn frame_people(record: &FrameRecord) -> Vec<JsonPerson> {
    let Some(body) = &record.body else {
        return Vec::new();
    };
    let keypoints_3d = record.skeleton.as_ref().map(|s| {
        let mut k = [Keypoint3d::default(); BODY25_LEN];
        for (out, p) in k.iter_mut().zip(s.0.iter()) {
            if let Some([x, y, z]) = p.position {
                *out = Keypoint3d {
                    x: x as f32,
                    y: y as f32,
                    z: z as f32,
                    confidence: 1.0,
                };
            }
        }
        k
    });
    vec![JsonPerson {
        person_id: -1,
        body: body.clone(),
        keypoints_3d,
        hands: record.hands,
    }]
}

impl SessionSink for KeypointJsonSink {
    fn frame(&mut self, frame: &RgbdFrame, record: &FrameRecord) -> Result<(), SinkError> {
        if record.is_skipped() || record.is_lost() {
            return Ok(());
        }
        let path = self.path_of(frame.index);
        openpose_json::write_frame(&path, &frame_people(record)).map_err(|e| {
            SinkError::Create {
                path: path.clone(),
                source: std::io::Error::other(e.to_string()),
            }
        })?;
        self.written += 1;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        Ok(()) // every file is complete when written
    }

    fn finish(&mut self, _end: &SessionEnd) -> Result<(), SinkError> {
        tracing::info!(dir = %self.dir.display(), files = self.written, "OpenPose JSON written");
        Ok(())
    }
}

/// The session log and, when asked for, the keypoint files: one sink for the writer thread.
/// A failing keypoint file never costs the log: the files stop, the log goes on, and the
/// failure is the run's error once the log is finished.
pub struct Sinks<S: SessionSink> {
    log: S,
    json: Option<KeypointJsonSink>,
    json_error: Option<SinkError>,
}

impl<S: SessionSink> Sinks<S> {
    /// The log, and the keypoint files if any.
    pub fn new(log: S, json: Option<KeypointJsonSink>) -> Self {
        Sinks {
            log,
            json,
            json_error: None,
        }
    }
}

impl<S: SessionSink> SessionSink for Sinks<S> {
    fn frame(&mut self, frame: &RgbdFrame, record: &FrameRecord) -> Result<(), SinkError> {
        self.log.frame(frame, record)?;
        if let Some(j) = &mut self.json {
            if let Err(e) = j.frame(frame, record) {
                tracing::error!(
                    error = %crate::error_chain(&e),
                    "writing OpenPose JSON failed; the log goes on without it"
                );
                self.json = None;
                self.json_error = Some(e);
            }
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), SinkError> {
        self.log.flush()?;
        if let Some(j) = &mut self.json {
            j.flush()?;
        }
        Ok(())
    }

    fn finish(&mut self, end: &SessionEnd) -> Result<(), SinkError> {
        self.log.finish(end)?;
        if let Some(j) = &mut self.json {
            j.finish(end)?;
        }
        match self.json_error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
