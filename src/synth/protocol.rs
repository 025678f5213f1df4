//! Motion protocols: the paper's clock-face strokes solved by inverse kinematics, and free-form
//! joint trajectories from CSV.
//!
//! Paper protocol (Shahriari et al., IROS 2024, "Experiment"): the right arm starts in
//! configuration 1 or 2; for each clock hour the hand moves `d` = 10 cm along that horizontal
//! direction (docs/CONVENTIONS.md, in the assessment frame A) in 1 s with the minimum-jerk profile
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, holds, and returns along the same path (the return stroke is the
//! exact time reversal of the outgoing one). Per hour: `hold` frames at the start, the outgoing
//! stroke, `hold` frames at the end, the return stroke.
//!
//! The paper gives the two configurations only qualitatively; the values used here:
//! * configuration 1 — close to the reduced model's singularity, elbow almost straight: arm
//!   raised forward and slightly out, `q = (15°, 55°, 0°, 10°)`;
//! * configuration 2 — elbow about 90°, upper arm hanging, forearm forward with the hand at
//!   table height: `q = (12°, 5°, 0°, 85°)` (as in the mannequin fixtures).
//!
//! IK is Newton's method on the analytic Jacobians of [`ArmModel`], warm-started from the
//! previous frame and iterated to a wrist error below 1e-12 m: the reduced model moves
//! (q1, q2, q4) with q3 fixed (3×3 solve); the full model moves all four joints with the
//! minimum-norm step `Jᵀ(JJᵀ)⁻¹e`, i.e. resolved-rate motion with the least joint speed.

use std::path::Path;

use nalgebra::{Matrix3, Vector3, Vector4};
use serde::Serialize;

use super::SynthError;
use crate::kinematics::{ArmModel, AssessmentFrame};

/// Starting configuration of the paper's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum StartConfig {
    /// Near the singularity, elbow almost straight.
    One,
    /// Elbow about 90°, hand at table height.
    Two,
}

impl StartConfig {
    /// The configuration number (1 or 2).
    pub fn number(self) -> u8 {
        match self {
            StartConfig::One => 1,
            StartConfig::Two => 2,
        }
    }
    /// Joint angles (rad) of the configuration.
    pub fn q(self) -> [f64; 4] {
        let d = match self {
            StartConfig::One => [0.0, 60.0, 0.0, 25.0],
            StartConfig::Two => [12.0, 5.0, 0.0, 85.0],
        };
        d.map(f64::to_radians)
    }
}

/// Which model the inverse kinematics moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum IkModel {
    /// q1, q2, q4 (q3 fixed at its start value).
    Reduced,
    /// q1…q4, minimum-norm.
    Full,
}

/// A motion protocol for the right arm.
#[derive(Debug, Clone, PartialEq)]
pub enum Protocol {
    /// The paper's clock-face strokes.
    Paper {
        /// Starting configurations, performed in order.
        configs: Vec<StartConfig>,
        /// IK model.
        ik: IkModel,
        /// Clock hours (default 3…9).
        hours: Vec<f64>,
        /// Hand displacement (m).
        displacement: f64,
        /// Duration of a stroke (s).
        move_s: f64,
        /// Duration of each hold (s).
        hold_s: f64,
    },
    /// Joint angles over time, linearly interpolated: `(t_s, q_rad)` with increasing t.
    Joints(Vec<(f64, [f64; 4])>),
}

impl Protocol {
    /// The paper's protocol with the default hours, 10 cm strokes of 1 s and 0.5 s holds.
    pub fn paper(configs: Vec<StartConfig>, ik: IkModel) -> Self {
        Protocol::Paper {
            configs,
            ik,
            hours: crate::assess::DEFAULT_HOURS.to_vec(),
            displacement: crate::assess::DEFAULT_DISPLACEMENT_M,
            move_s: 1.0,
            hold_s: 0.5,
        }
    }

    /// Reads a CSV of `t_s, q1_deg, q2_deg, q3_deg, q4_deg` rows (a header line and `#`
    /// comments are skipped).
    pub fn from_csv(path: &Path) -> Result<Self, SynthError> {
        let text = std::fs::read_to_string(path).map_err(|source| SynthError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_csv(&text)
            .map_err(|what| SynthError::Protocol(format!("{}: {what}", path.display())))
    }

    /// Parses the CSV text of [`Protocol::from_csv`].
    pub fn parse_csv(text: &str) -> Result<Self, String> {
        let mut rows: Vec<(f64, [f64; 4])> = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            let nums: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
            let nums = match nums {
                Ok(v) => v,
                Err(_) if rows.is_empty() && n == 0 => continue, // header
                Err(e) => return Err(format!("line {}: {e}", n + 1)),
            };
            if nums.len() != 5 || !nums.iter().all(|v| v.is_finite()) {
                return Err(format!(
                    "line {}: expected 5 finite numbers (t_s, q1..q4 in degrees)",
                    n + 1
                ));
            }
            if let Some(last) = rows.last() {
                if nums[0] <= last.0 {
                    return Err(format!("line {}: time must increase", n + 1));
                }
            }
            rows.push((
                nums[0],
                [nums[1], nums[2], nums[3], nums[4]].map(f64::to_radians),
            ));
        }
        if rows.is_empty() {
            return Err("no rows".into());
        }
        Ok(Protocol::Joints(rows))
    }
}

/// What the arm is doing in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Holding the start configuration.
    HoldStart,
    /// Outgoing stroke.
    Out,
    /// Holding at the end of the stroke.
    HoldEnd,
    /// Return stroke.
    Back,
    /// Joint-space move between two starting configurations.
    Transition,
    /// Free-form (CSV) motion.
    Free,
}

/// One planned frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannedFrame {
    /// Time since the first frame (s).
    pub t_s: f64,
    /// Right-arm joint angles (rad).
    pub q_right: [f64; 4],
    /// Phase.
    pub phase: Phase,
    /// Configuration number (paper protocol).
    pub config: Option<u8>,
    /// Clock hour of the current stroke (paper protocol).
    pub hour: Option<f64>,
    /// Path parameter s ∈ [0, 1] of the stroke (0 at the start configuration).
    pub s: f64,
    /// |wrist − commanded wrist| (m), where a path is commanded.
    pub wrist_error_m: f64,
}

/// One stroke.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Segment {
    /// Configuration number.
    pub config: u8,
    /// Clock hour.
    pub hour: f64,
    /// `Out` or `Back`.
    pub phase: Phase,
    /// Last frame before the motion starts.
    pub start_frame: usize,
    /// First frame at the end of the stroke.
    pub end_frame: usize,
    /// Direction of the hand motion in B (the return stroke points back).
    pub nu_b: [f64; 3],
}

/// A planned motion: frames and strokes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Motion {
    /// Frames at the capture rate.
    pub frames: Vec<PlannedFrame>,
    /// Strokes (paper protocol).
    pub segments: Vec<Segment>,
}

/// Minimum-jerk profile `10τ³ − 15τ⁴ + 6τ⁵` on [0, 1].
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Solves the wrist position `target` (B) from `q0`; returns the angles and the final error.
///
/// Newton steps (3×3 solve or minimum-norm), each limited to 0.1 rad and halved until the
/// error decreases, so the solver stays on the branch it starts on near the singularity.
pub fn solve_ik(
    arm: &ArmModel,
    ik: IkModel,
    q0: &[f64; 4],
    target: &Vector3<f64>,
) -> ([f64; 4], f64) {
    let error = |q: &[f64; 4]| (target - arm.forward(q).1).norm();
    let mut q = *q0;
    let mut err = error(&q);
    for _ in 0..200 {
        if err < 1e-13 {
            break;
        }
        let e = target - arm.forward(&q).1;
        let j = arm.jacobian_full(&q);
        let mut dq = [0.0; 4];
        match ik {
            IkModel::Reduced => {
                let jr = Matrix3::from_columns(&[
                    j.column(0).into_owned(),
                    j.column(1).into_owned(),
                    j.column(3).into_owned(),
                ]);
                let d = jr.lu().solve(&e).unwrap_or_else(|| {
                    // Damped least squares where the 3×3 solve fails (exact singularity).
                    let a = jr * jr.transpose() + Matrix3::identity() * 1e-8;
                    jr.transpose() * a.lu().solve(&e).unwrap_or_default()
                });
                dq = [d[0], d[1], 0.0, d[2]];
            }
            IkModel::Full => {
                let jjt = j * j.transpose() + Matrix3::identity() * 1e-14;
                let y = jjt.lu().solve(&e).unwrap_or_default();
                let d: Vector4<f64> = j.transpose() * y;
                dq.copy_from_slice(d.as_slice());
            }
        }
        let big = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut alpha = if big > 0.1 { 0.1 / big } else { 1.0 };
        let mut improved = false;
        for _ in 0..30 {
            let cand: [f64; 4] = std::array::from_fn(|k| q[k] + alpha * dq[k]);
            let ce = error(&cand);
            if ce < err {
                q = cand;
                err = ce;
                improved = true;
                break;
            }
            alpha *= 0.5;
        }
        if !improved {
            break;
        }
    }
    (q, err)
}

/// Right-arm joint angles at time `t` of a CSV trajectory (linear interpolation, clamped).
fn interpolate(rows: &[(f64, [f64; 4])], t: f64) -> [f64; 4] {
    let i = rows.partition_point(|r| r.0 <= t);
    if i == 0 {
        return rows[0].1;
    }
    if i >= rows.len() {
        return rows[rows.len() - 1].1;
    }
    let (t0, q0) = rows[i - 1];
    let (t1, q1) = rows[i];
    let a = (t - t0) / (t1 - t0);
    std::array::from_fn(|k| q0[k] + a * (q1[k] - q0[k]))
}

/// Plans the frames of a protocol at `fps` for the right arm `arm`.
pub fn plan(protocol: &Protocol, arm: &ArmModel, fps: u32) -> Result<Motion, SynthError> {
    let fps_f = f64::from(fps);
    let mut frames = Vec::new();
    let mut segments = Vec::new();
    match protocol {
        Protocol::Joints(rows) => {
            let (t0, t1) = (rows[0].0, rows[rows.len() - 1].0);
            let n = ((t1 - t0) * fps_f).floor() as usize + 1;
            for i in 0..n {
                let t = i as f64 / fps_f;
                frames.push(PlannedFrame {
                    t_s: t,
                    q_right: interpolate(rows, t0 + t),
                    phase: Phase::Free,
                    config: None,
                    hour: None,
                    s: 0.0,
                    wrist_error_m: 0.0,
                });
            }
        }
        Protocol::Paper {
            configs,
            ik,
            hours,
            displacement,
            move_s,
            hold_s,
        } => {
            if configs.is_empty() || hours.is_empty() {
                return Err(SynthError::Protocol("no configuration or no hour".into()));
            }
            let hold = ((hold_s * fps_f).round() as usize).max(1);
            let moves = ((move_s * fps_f).round() as usize).max(1);
            let push = |frames: &mut Vec<PlannedFrame>, f: PlannedFrame| {
                let t = frames.len() as f64 / fps_f;
                frames.push(PlannedFrame { t_s: t, ..f });
            };
            let mut prev_q: Option<[f64; 4]> = None;
            for &cfg in configs {
                let q0 = cfg.q();
                let c = Some(cfg.number());
                if let Some(pq) = prev_q {
                    for i in 1..=moves {
                        let s = minimum_jerk(i as f64 / moves as f64);
                        let q = std::array::from_fn(|k| pq[k] + s * (q0[k] - pq[k]));
                        push(
                            &mut frames,
                            PlannedFrame {
                                t_s: 0.0,
                                q_right: q,
                                phase: Phase::Transition,
                                config: c,
                                hour: None,
                                s: 0.0,
                                wrist_error_m: 0.0,
                            },
                        );
                    }
                }
                let (_, w0) = arm.forward(&q0);
                for &h in hours {
                    let nu = AssessmentFrame::clock_direction(h);
                    let still = |phase, q, s| PlannedFrame {
                        t_s: 0.0,
                        q_right: q,
                        phase,
                        config: c,
                        hour: Some(h),
                        s,
                        wrist_error_m: 0.0,
                    };
                    for _ in 0..hold {
                        push(&mut frames, still(Phase::HoldStart, q0, 0.0));
                    }
                    let out_start = frames.len() - 1;
                    let mut q = q0;
                    let mut stroke = Vec::with_capacity(moves);
                    for i in 1..=moves {
                        let s = minimum_jerk(i as f64 / moves as f64);
                        let target = w0 + nu * (displacement * s);
                        let (qs, err) = solve_ik(arm, *ik, &q, &target);
                        if err.is_nan() || err >= 1e-9 {
                            return Err(SynthError::Protocol(format!(
                                "IK did not converge at hour {h}, s = {s:.3} (error {err:.2e} m): \
                                 the target is out of reach"
                            )));
                        }
                        q = qs;
                        stroke.push((qs, s, err));
                        push(
                            &mut frames,
                            PlannedFrame {
                                wrist_error_m: err,
                                ..still(Phase::Out, qs, s)
                            },
                        );
                    }
                    let out_end = frames.len() - 1;
                    for _ in 0..hold {
                        push(&mut frames, still(Phase::HoldEnd, q, 1.0));
                    }
                    let back_start = frames.len() - 1;
                    // Exact time reversal: frame k of the return is frame moves−1−k of the
                    // outgoing stroke, ending at the start configuration.
                    for i in (0..moves).rev() {
                        let (qs, s, err) = if i == 0 {
                            (q0, 0.0, 0.0)
                        } else {
                            stroke[i - 1]
                        };
                        push(
                            &mut frames,
                            PlannedFrame {
                                wrist_error_m: err,
                                ..still(Phase::Back, qs, s)
                            },
                        );
                    }
                    let back_end = frames.len() - 1;
                    let cfg_n = cfg.number();
                    segments.push(Segment {
                        config: cfg_n,
                        hour: h,
                        phase: Phase::Out,
                        start_frame: out_start,
                        end_frame: out_end,
                        nu_b: [nu.x, nu.y, nu.z],
                    });
                    segments.push(Segment {
                        config: cfg_n,
                        hour: h,
                        phase: Phase::Back,
                        start_frame: back_start,
                        end_frame: back_end,
                        nu_b: [-nu.x, -nu.y, -nu.z],
                    });
                }
                prev_q = Some(q0);
            }
        }
    }
    Ok(Motion { frames, segments })
}

/// The right forearm's and wrist's motion of `synth --wrist` at time `t_s`: q5, q6, q7 (rad),
/// three sines of incommensurate periods (5.0 s, 3.7 s, 4.3 s) with amplitudes 35°, 25° and
/// 12° about a slight radial deviation (5°) — smooth, within the joints' active ranges, and
/// independent of the arm's strokes (the hand centre moves with them, the wrist point does not).
pub fn wrist_motion(t_s: f64) -> [f64; 3] {
    use std::f64::consts::TAU;
    [
        35f64.to_radians() * (TAU * t_s / 5.0).sin(),
        25f64.to_radians() * (TAU * t_s / 3.7 + 1.0).sin(),
        5f64.to_radians() + 12f64.to_radians() * (TAU * t_s / 4.3 + 2.0).sin(),
    ]
}
