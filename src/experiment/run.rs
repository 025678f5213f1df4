//! One assessment run of a capture with ground truth, and its comparison with the truth.

use crate::record::field;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::assess::{AssessOptions, Direction};
use crate::kinematics::anthropometry::Subject;
use crate::kinematics::{ArmModelKind, Side};
use crate::pipeline::{self, AssessConfig, Lengths, StopFlag, WorldUp};
use crate::pose::PoseModel;
use crate::report::read::{ArmLog, ArmRow};

use super::{ExperimentError, KeypointNoise, NoisyTruthPose, Truth};

/// Which keypoints a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum KeypointChoice {
    /// The bundled pose model on the images, lifted with depth (what a user runs).
    Bundled,
    /// The ground-truth keypoints with this noise: in 3-D (no lifting), or in 2-D and lifted
    /// from the capture's depth like a pose model's (which isolates the lifting).
    Truth {
        /// The injected noise.
        noise: KeypointNoise,
        /// Seed of the noise.
        seed: u64,
        /// Serve 2-D only and lift from depth.
        lift: bool,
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
    /// The same comparison with the mobility weighting, in runs that ask for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mobility: Option<MobilitySegment>,
}

/// One stroke with the mobility weighting: `d/r_M`, `d/l_M` against the true inertia-weighted
/// joint motion `‖Δq‖_M = sqrt(Δqᵀ M(q_start) Δq)` (√kg·m; docs/CONVENTIONS.md, "Metrics").
#[derive(Debug, Clone, Serialize)]
pub struct MobilitySegment {
    /// True ‖Δq‖_M over the model's joints, with the true segment lengths at the start.
    pub dq_true: Option<f64>,
    /// Estimated `d / r_M` at the start frame.
    pub delta_r: Option<f64>,
    /// Estimated `d / l_M`.
    pub delta_l: Option<f64>,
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
    /// |q − q_true| (deg) of q1…q4 over the assessed frames: (median, 95th percentile).
    pub angle_errors_deg: [Option<(f64, f64)>; 4],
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

    /// The same with the mobility weighting: mean |d/r_M − ‖Δq‖_M| and |d/l_M − ‖Δq‖_M|
    /// (√kg·m).
    pub fn mean_abs_errors_mobility(
        &self,
        config: Option<u8>,
    ) -> (Option<f64>, Option<f64>, usize) {
        let mut n = 0;
        let (mut er, mut el) = (0.0, 0.0);
        for m in self
            .segments
            .iter()
            .filter(|s| config.is_none() || s.config == config)
            .filter_map(|s| s.mobility.as_ref())
        {
            if let (Some(t), Some(r), Some(l)) = (m.dq_true, m.delta_r, m.delta_l) {
                er += (r - t).abs();
                el += (l - t).abs();
                n += 1;
            }
        }
        if n == 0 {
            return (None, None, 0);
        }
        (Some(er / n as f64), Some(el / n as f64), n)
    }
}

/// `sqrt(Δqᵀ M Δq)` of the true stroke over the model's joints, with the right arm's true
/// segment lengths at the start frame.
fn true_inertia_weighted_motion(
    truth: &Truth,
    start_frame: u64,
    q: ([f64; 4], [f64; 4]),
    model: ArmModelKind,
    subject: &Subject,
) -> Option<f64> {
    use crate::kinematics::anthropometry::Segment;
    use crate::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
    let k = truth.keypoints.get(start_frame as usize)?;
    let (s, e, w) = (k[2]?, k[3]?, k[4]?);
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let lengths = ArmLengths {
        upper_arm: dist(s, e),
        forearm: dist(e, w),
        hand: subject.segment_length(Segment::Hand),
    };
    let chain = human_arm(HumanArm::Four, Side::Right, lengths, Some(*subject)).ok()?;
    let (mut q0, q1) = q;
    let joints: &[usize] = match model {
        ArmModelKind::Reduced => {
            q0[2] = 0.0;
            &[0, 1, 3]
        }
        ArmModelKind::Full => &[0, 1, 2, 3],
        // The experiment's ground truth has no wrist motion to weigh.
        ArmModelKind::Arm7 => return None,
    };
    let m = chain.mass_matrix(&chain.state(&q0).ok()?).ok()?;
    let mut quad = 0.0;
    for &a in joints {
        for &b in joints {
            quad += (q1[a] - q0[a]) * m.get(a, b) * (q1[b] - q0[b]);
        }
    }
    (quad >= 0.0).then(|| quad.sqrt())
}

/// Assesses `capture` with the chosen keypoints and compares every stroke with the truth. The
/// session log goes to `log`.
pub fn run_capture(
    capture: &Path,
    truth: &Truth,
    keypoints: KeypointChoice,
    model: ArmModelKind,
    mobility: Option<&Subject>,
    log: &Path,
) -> Result<RunResult, ExperimentError> {
    let mut hours: Vec<f64> = truth.segments.iter().map(|s| s.hour).collect();
    hours.sort_by(f64::total_cmp);
    hours.dedup();
    let (mut pose, lengths, world_up): (Box<dyn PoseModel>, _, _) = match keypoints {
        KeypointChoice::Bundled => (
            Box::new(
                crate::pose::BlazePose::new(crate::pose::BlazePoseConfig {
                    threads: crate::runtime::Threads::pipelined(),
                    ..Default::default()
                })
                .map_err(ExperimentError::Pose)?,
            ),
            Lengths::Session,
            WorldUp::Auto,
        ),
        // Exact 3-D keypoints carry exact per-frame lengths, and the true up: nothing but the
        // injected noise separates the run from the truth. Lifted ones use session lengths,
        // as a pose model's would.
        KeypointChoice::Truth { noise, seed, lift } => (
            Box::new(NoisyTruthPose::new(
                truth.color,
                truth.keypoints.clone(),
                noise,
                seed,
                lift,
            )),
            if lift {
                Lengths::Session
            } else {
                Lengths::Frame
            },
            WorldUp::Vector(truth.up_color),
        ),
    };
    let config = AssessConfig {
        assess: AssessOptions {
            model,
            directions: hours.iter().map(|&h| Direction::hour(h)).collect(),
            mobility: mobility.copied(),
            ..Default::default()
        },
        world_up,
        lengths,
        ..AssessConfig::new(capture.to_path_buf(), log.to_path_buf(), pose.name())
    };
    let summary = pipeline::run_assess(&config, pose.as_mut(), &StopFlag::default(), &mut |_| {})
        .map_err(ExperimentError::Assess)?;
    // Read back with the report's reader: the log, not internal structures, is the record.
    let session = crate::report::read::read_session(log).map_err(|e| ExperimentError::Log {
        path: log.to_path_buf(),
        what: e.to_string(),
    })?;
    let arm = session.arm("right");
    let records: BTreeMap<u64, &ArmRow> = arm
        .map(|a| {
            a.records
                .iter()
                .filter(|r| r.assessed())
                .map(|r| (r.frame, r))
                .collect()
        })
        .unwrap_or_default();
    let num = |rec: &ArmRow, key: &str| arm.and_then(|a| ArmLog::num(rec, a.column_index(key)));
    let mut errors: [Vec<f64>; 4] = Default::default();
    for (frame, rec) in &records {
        let Some(Some(q)) = truth.q_right.get(*frame as usize) else {
            continue;
        };
        for (k, e) in errors.iter_mut().enumerate() {
            if let Some(got) = num(rec, &field::q_deg(k + 1)) {
                e.push((got - q[k].to_degrees()).abs());
            }
        }
    }
    let angle_errors_deg = errors.map(|mut e| {
        e.sort_by(f64::total_cmp);
        let at = |p: f64| e[((e.len() - 1) as f64 * p).round() as usize];
        (!e.is_empty()).then(|| (at(0.5), at(0.95)))
    });
    let segments = truth
        .segments
        .iter()
        .map(|s| {
            let label = Direction::hour(s.hour).label;
            let rec = records.get(&s.start_frame);
            let deg = |key: String| rec.and_then(|r| num(r, &key));
            let (dq, true_r) = match model {
                ArmModelKind::Reduced => (s.dq_reduced_rad, s.delta_r_reduced_rad),
                // `experiment --model` offers reduced and full only.
                ArmModelKind::Full | ArmModelKind::Arm7 => (s.dq_all_rad, s.delta_r_full_rad),
            };
            SegmentResult {
                config: s.config,
                hour: s.hour,
                stroke_hour: s.stroke_hour,
                phase: s.phase.clone(),
                start_frame: s.start_frame,
                dq_true_deg: dq.to_degrees(),
                delta_r_true_deg: true_r.map(f64::to_degrees),
                delta_r_deg: deg(field::delta_r_deg(&label)),
                delta_l_deg: deg(field::delta_l_deg(&label)),
                mobility: mobility.map(|subject| MobilitySegment {
                    dq_true: s.q_start_end_rad.and_then(|q| {
                        true_inertia_weighted_motion(truth, s.start_frame, q, model, subject)
                    }),
                    delta_r: deg(field::delta_r_mobility(&label)),
                    delta_l: deg(field::delta_l_mobility(&label)),
                }),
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
        angle_errors_deg,
    })
}
