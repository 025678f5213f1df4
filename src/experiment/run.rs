//! One assessment run of a capture with ground truth, and its comparison with the truth.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::assess::{AssessOptions, Direction};
use crate::kinematics::{ArmModelKind, Side};
use crate::pipeline::{self, AssessConfig, ImageLogging, Lengths, StopFlag, WorldUp};
use crate::pose::PoseModel;

use super::{ExperimentError, KeypointNoise, NoisyTruthPose, Truth};

/// Which keypoints a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum KeypointChoice {
    /// The bundled pose model on the images, lifted with depth (what a user runs).
    Bundled,
    /// The ground-truth 3-D keypoints with this noise (no lifting).
    Truth {
        /// The injected noise.
        noise: KeypointNoise,
        /// Seed of the noise.
        seed: u64,
    },
}

/// δr and δl of one stroke against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentResult {
    /// Start configuration.
    pub config: Option<u8>,
    /// Clock hour of the hand's direction.
    pub hour: f64,
    /// Clock hour of the stroke pair.
    pub stroke_hour: f64,
    /// `out` or `back`.
    pub phase: String,
    /// Frame where δ is read.
    pub start_frame: u64,
    /// True ‖Δq‖ (deg) over the model's joints.
    pub dq_true_deg: f64,
    /// True δr (deg) from the true configuration, when the ground truth gives it.
    pub delta_r_true_deg: Option<f64>,
    /// Estimated δr (deg); `None` when that frame was not assessed or r = 0.
    pub delta_r_deg: Option<f64>,
    /// Estimated δl (deg).
    pub delta_l_deg: Option<f64>,
}

/// One run's result.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// The capture.
    pub capture: PathBuf,
    /// The keypoints used.
    pub keypoints: KeypointChoice,
    /// Arm model.
    pub model: ArmModelKind,
    /// Per stroke.
    pub segments: Vec<SegmentResult>,
    /// Frames assessed / in.
    pub assessed: (u64, u64),
}

impl RunResult {
    /// Mean |δr − ‖Δq‖| and |δl − ‖Δq‖| (deg) over the strokes of `config` (all when `None`)
    /// that were assessed, and how many those were.
    pub fn mean_abs_errors(&self, config: Option<u8>) -> (Option<f64>, Option<f64>, usize) {
        let mut n = 0;
        let (mut er, mut el) = (0.0, 0.0);
        for s in self
            .segments
            .iter()
            .filter(|s| config.is_none() || s.config == config)
        {
            if let (Some(r), Some(l)) = (s.delta_r_deg, s.delta_l_deg) {
                er += (r - s.dq_true_deg).abs();
                el += (l - s.dq_true_deg).abs();
                n += 1;
            }
        }
        if n == 0 {
            return (None, None, 0);
        }
        (Some(er / n as f64), Some(el / n as f64), n)
    }
}

/// Assesses `capture` with the chosen keypoints and compares every stroke with the truth. The
/// session log goes to `log`.
pub fn run_capture(
    capture: &Path,
    truth: &Truth,
    keypoints: KeypointChoice,
    model: ArmModelKind,
    log: &Path,
) -> Result<RunResult, ExperimentError> {
    let mut hours: Vec<f64> = truth.segments.iter().map(|s| s.hour).collect();
    hours.sort_by(f64::total_cmp);
    hours.dedup();
    let (mut pose, lengths, world_up): (Box<dyn PoseModel>, _, _) = match keypoints {
        KeypointChoice::Bundled => (
            Box::new(crate::pose::BlazePose::bundled().map_err(ExperimentError::Pose)?),
            Lengths::Session,
            WorldUp::Auto,
        ),
        // Exact keypoints carry exact per-frame lengths, and the true up: nothing but the
        // injected noise separates the run from the truth.
        KeypointChoice::Truth { noise, seed } => (
            Box::new(NoisyTruthPose::new(
                truth.color,
                truth.keypoints.clone(),
                noise,
                seed,
            )),
            Lengths::Frame,
            WorldUp::Vector(truth.up_color),
        ),
    };
    let config = AssessConfig {
        input: capture.to_path_buf(),
        output: log.to_path_buf(),
        arms: vec![Side::Right],
        assess: AssessOptions {
            model,
            directions: hours.iter().map(|&h| Direction::hour(h)).collect(),
            ..Default::default()
        },
        frames: None,
        world_up,
        images: ImageLogging::None,
        lengths,
        crash_safe: false,
        pose_backend: pose.name().to_string(),
        smoothing: None,
    };
    let summary = pipeline::run_assess(&config, pose.as_mut(), &StopFlag::default())
        .map_err(ExperimentError::Assess)?;
    let records = read_right_arm(log)?;
    let segments = truth
        .segments
        .iter()
        .map(|s| {
            let label = Direction::hour(s.hour).label;
            let rec = records.get(&s.start_frame);
            let deg = |key: String| {
                rec.and_then(|v| v.get(&key))
                    .and_then(serde_json::Value::as_f64)
            };
            let (dq, true_r) = match model {
                ArmModelKind::Reduced => (s.dq_reduced_rad, s.delta_r_reduced_rad),
                ArmModelKind::Full => (s.dq_all_rad, s.delta_r_full_rad),
            };
            SegmentResult {
                config: s.config,
                hour: s.hour,
                stroke_hour: s.stroke_hour,
                phase: s.phase.clone(),
                start_frame: s.start_frame,
                dq_true_deg: dq.to_degrees(),
                delta_r_true_deg: true_r.map(f64::to_degrees),
                delta_r_deg: deg(format!("delta_r_{label}_deg")),
                delta_l_deg: deg(format!("delta_l_{label}_deg")),
            }
        })
        .collect();
    Ok(RunResult {
        capture: capture.to_path_buf(),
        keypoints,
        model,
        segments,
        assessed: (
            summary.arms.first().map_or(0, |a| a.assessed),
            summary.frames_in,
        ),
    })
}

/// The assessed right-arm records of a session log, by frame.
fn read_right_arm(log: &Path) -> Result<BTreeMap<u64, serde_json::Value>, ExperimentError> {
    let bad = |what: String| ExperimentError::Log {
        path: log.to_path_buf(),
        what,
    };
    let bytes = std::fs::read(log).map_err(|e| bad(e.to_string()))?;
    let topic = crate::sink::topics::arm_topic("right", "assessment");
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).map_err(|e| bad(e.to_string()))? {
        let m = m.map_err(|e| bad(e.to_string()))?;
        if m.channel.topic != topic {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
        if v["status"] == "assessed" {
            if let Some(f) = v["frame"].as_u64() {
                out.insert(f, v);
            }
        }
    }
    Ok(out)
}
