//! Two-pass smoothing of the joint angles over a recording (`assess` without `--causal`).
//!
//! A recording is assessed offline, so each frame may use the frames after it. Each joint
//! angle of each arm is a constant-velocity state (angle, rate) driven by white acceleration;
//! a Kalman filter runs forward with the arm fit's per-frame variances as the measurement
//! noise, and a Rauch–Tung–Striebel pass runs backward over a fixed lag of frames before a
//! frame leaves ([`SessionSmoother`]). A fixed lag keeps memory bounded for any capture length;
//! a lag of half a second is long against the fit's noise and short against a stroke.
//! Because the smoother uses the frames on both sides, a stroke's start is not delayed, only
//! its corner rounded. The assessment (Jacobian, radii, r, l, δr, δl, σ) is then recomputed
//! from the smoothed angles in the frame's own torso and assessment frames; the logged joints
//! stay the fitted ones. Only angles that come with the fit's variances (the dense fit) are
//! smoothed: the rays placement and 3-D keypoints given by the backend have no noise model,
//! and their frames keep their own angles.

use std::collections::VecDeque;

use nalgebra::{Matrix2, Vector2};

use super::uncertainty::direction_sigmas;
use super::{assess_arm, AssessOptions, AssessedArm};
use crate::kinematics::{ArmAngles, ArmModel, AssessmentFrame, Side, TorsoFrame};
use crate::record::{ArmNumbers, FrameRecord, Status};

/// How the smoother models the arm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SmootherOptions {
    /// Frames a frame waits for the frames after it.
    pub lag: usize,
    /// Standard deviation of a joint's angular acceleration (rad/s²): brisk reaching peaks
    /// at a few tens.
    pub acceleration_sigma: f64,
    /// A gap without measurements longer than this (s) restarts the joint's filter.
    pub max_gap_s: f64,
}

impl Default for SmootherOptions {
    fn default() -> Self {
        SmootherOptions {
            lag: 15,
            acceleration_sigma: 30.0,
            max_gap_s: 0.5,
        }
    }
}

/// One joint angle's forward pass at one frame.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// Predicted mean and covariance (before this frame's measurement).
    predicted: (Vector2<f64>, Matrix2<f64>),
    /// Filtered mean and covariance (after it).
    filtered: (Vector2<f64>, Matrix2<f64>),
    /// The transition from the previous frame (identity at a restart).
    transition: Matrix2<f64>,
    /// Whether this frame restarted the filter (the backward pass stops here).
    restart: bool,
}

/// One joint angle's forward filter.
#[derive(Debug, Clone, Default)]
struct Joint {
    state: Option<(Vector2<f64>, Matrix2<f64>)>,
    last_time_s: f64,
}

impl Joint {
    /// Advances to `t` (s) and takes the measurement `z` with variance `var`, if any.
    fn step(&mut self, t: f64, z: Option<(f64, f64)>, o: &SmootherOptions) -> Option<Step> {
        let gap = t - self.last_time_s;
        if self.state.is_some() && gap > o.max_gap_s {
            self.state = None;
        }
        let (m, p, f, restart) = match self.state {
            Some((m, p)) => {
                let dt = gap.max(0.0);
                let f = Matrix2::new(1.0, dt, 0.0, 1.0);
                let a2 = o.acceleration_sigma * o.acceleration_sigma;
                let q = Matrix2::new(
                    dt.powi(4) / 4.0,
                    dt.powi(3) / 2.0,
                    dt.powi(3) / 2.0,
                    dt * dt,
                ) * a2;
                (f * m, f * p * f.transpose() + q, f, false)
            }
            None => {
                let (z, var) = z?;
                // Unknown rate: a wide prior, so the first measurements set it.
                let p = Matrix2::new(var, 0.0, 0.0, 100.0);
                (Vector2::new(z, 0.0), p, Matrix2::identity(), true)
            }
        };
        self.last_time_s = t;
        let predicted = (m, p);
        let filtered = match z {
            Some((z, var)) => {
                // Angles wrap: measure against the prediction.
                let tau = std::f64::consts::TAU;
                let z = z + ((m.x - z) / tau).round() * tau;
                let s = p[(0, 0)] + var;
                let k = Vector2::new(p[(0, 0)], p[(1, 0)]) / s;
                let m = m + k * (z - m.x);
                let p = p - k * Vector2::new(p[(0, 0)], p[(0, 1)]).transpose();
                (m, p)
            }
            None => predicted,
        };
        self.state = Some(filtered);
        Some(Step {
            predicted,
            filtered,
            transition: f,
            restart,
        })
    }
}

/// A joint's smoothed mean and covariance at one frame, with its forward step.
type Smoothed = ((Vector2<f64>, Matrix2<f64>), Step);

/// What the smoother keeps of a buffered frame.
struct Entry<T> {
    item: T,
    record: FrameRecord,
    /// Per arm, per joint: its forward step (`None`: no filter running).
    steps: Vec<[Option<Step>; 4]>,
}

/// The fixed-lag smoother of a session: frames go in in order and come out `lag` frames
/// later with their arms' angles smoothed and re-assessed. `T` is whatever travels with the
/// record (the frame's images for the log).
pub struct SessionSmoother<T> {
    options: SmootherOptions,
    assess: AssessOptions,
    sides: Vec<Side>,
    joints: Vec<[Joint; 4]>,
    buffer: VecDeque<Entry<T>>,
}

impl<T> SessionSmoother<T> {
    /// A smoother for the arms `sides` (the records' arm order) assessed with `assess`.
    pub fn new(sides: &[Side], assess: AssessOptions, options: SmootherOptions) -> Self {
        SessionSmoother {
            options,
            assess,
            sides: sides.to_vec(),
            joints: sides.iter().map(|_| Default::default()).collect(),
            buffer: VecDeque::with_capacity(options.lag + 1),
        }
    }

    /// Takes the next frame; returns the frame that leaves (at most one), smoothed.
    pub fn push(&mut self, item: T, record: FrameRecord) -> Option<(T, FrameRecord)> {
        let t = record.time_ns as f64 * 1e-9;
        let mut steps = Vec::with_capacity(self.sides.len());
        for (k, joints) in self.joints.iter_mut().enumerate() {
            let numbers = record
                .arms
                .get(k)
                .and_then(|a| a.record.numbers.as_ref())
                .filter(|_| record.arms[k].record.status == Status::Assessed);
            let mut s = [None; 4];
            for (i, j) in joints.iter_mut().enumerate() {
                let z = numbers.and_then(|n| {
                    let held = (i == 0 && n.q1_undefined) || (i == 2 && n.q3_undefined);
                    // Only angles with the fit's own variance are smoothed: without a noise
                    // model (the rays placement, 3-D keypoints given by the backend) a frame's
                    // angles are kept as they are.
                    let var = n.q_covariance?[i][i];
                    (!held && var.is_finite() && var > 0.0).then_some((n.q_rad[i], var))
                });
                s[i] = j.step(t, z, &self.options);
            }
            steps.push(s);
        }
        self.buffer.push_back(Entry {
            item,
            record,
            steps,
        });
        (self.buffer.len() > self.options.lag).then(|| self.release())
    }

    /// The frames still waiting, smoothed with what is known (at the end of the input, a stop
    /// or an error).
    pub fn finish(&mut self) -> Vec<(T, FrameRecord)> {
        let mut out = Vec::with_capacity(self.buffer.len());
        while !self.buffer.is_empty() {
            out.push(self.release());
        }
        out
    }

    /// The oldest frame, its angles from the backward pass over the buffer.
    fn release(&mut self) -> (T, FrameRecord) {
        let n = self.buffer.len();
        let mut smoothed: Vec<[Option<(f64, f64)>; 4]> = vec![[None; 4]; self.sides.len()];
        for (k, arm) in smoothed.iter_mut().enumerate() {
            for (i, slot) in arm.iter_mut().enumerate() {
                // Backward from the newest frame of the running filter to the oldest.
                let mut next: Option<Smoothed> = None;
                let mut value = None;
                for idx in (0..n).rev() {
                    let Some(step) = self.buffer[idx].steps[k][i] else {
                        next = None;
                        continue;
                    };
                    let here = match next {
                        Some(((ms, ps), after)) if !after.restart => {
                            let (mf, pf) = step.filtered;
                            let (mp, pp) = after.predicted;
                            let c = pf
                                * after.transition.transpose()
                                * pp.try_inverse().unwrap_or_else(Matrix2::zeros);
                            (mf + c * (ms - mp), pf + c * (ps - pp) * c.transpose())
                        }
                        _ => step.filtered,
                    };
                    if idx == 0 {
                        value = Some((here.0.x, here.1[(0, 0)]));
                    }
                    next = Some((here, step));
                }
                *slot = value;
            }
        }
        let mut e = self.buffer.pop_front().expect("a buffered frame");
        for (k, q) in smoothed.iter().enumerate() {
            if let (Some(arm), true) = (e.record.arms.get_mut(k), q.iter().any(Option::is_some)) {
                self.reassess(k, arm, q);
            }
        }
        (e.item, e.record)
    }

    /// Arm `k`'s numbers recomputed from the smoothed angles `q` (mean, variance).
    fn reassess(&self, k: usize, arm: &mut crate::record::ArmOutcome, q: &[Option<(f64, f64)>; 4]) {
        let (Some(n), Some(g)) = (arm.record.numbers.as_mut(), arm.geometry.as_ref()) else {
            return;
        };
        let mut angles = ArmAngles {
            q: n.q_rad,
            q1_undefined: n.q1_undefined,
            q3_undefined: n.q3_undefined,
            wrist: n.wrist.map(|w| crate::kinematics::WristAngles {
                q: w.q_rad,
                undefined: w.undefined,
                hold: w.hold,
            }),
        };
        for (i, s) in q.iter().enumerate() {
            if let Some((m, _)) = s {
                angles.q[i] = *m;
            }
        }
        let covariance = n.q_covariance.map(|c| smoothed_covariance(&c, q));
        let torso = TorsoFrame {
            rotation: g.torso_rotation,
            origin: g.shoulder_c,
            z_from_world_up: false,
        };
        let frame_a = AssessmentFrame {
            rotation: g.assessment_rotation,
        };
        let side = self.sides[k];
        let model = ArmModel {
            side,
            upper: n.upper_arm_m,
            fore: n.forearm_m,
            hand: n
                .wrist
                .as_ref()
                .map_or(crate::kinematics::arm::DEFAULT_HAND_M, |w| w.hand_m),
        };
        let Ok(assessment) = assess_arm(&torso, &frame_a, &angles, &model, &self.assess) else {
            return; // the unsmoothed numbers stay
        };
        let assessed = AssessedArm {
            shoulder_c: g.shoulder_c,
            wrist_c: g.wrist_c,
            torso_rotation: g.torso_rotation,
            assessment_rotation: g.assessment_rotation,
            angles,
            lengths_m: (n.upper_arm_m, n.forearm_m),
            assessment,
            hand: None,
        };
        let sigmas =
            covariance.and_then(|cov| direction_sigmas(&assessed, side, &self.assess, &cov));
        let mut smoothed = ArmNumbers::new(
            &assessed.assessment,
            &angles,
            n.model,
            assessed.lengths_m,
            n.joints,
            sigmas.as_deref(),
        );
        smoothed.q_covariance = covariance;
        smoothed.wrist = n.wrist;
        // How well the frame's own fit explained its depth: the smoother does not change it.
        smoothed.fit_residual = n.fit_residual;
        *n = smoothed;
    }
}

/// The fit's covariance `fit` of q1…q4 with each smoothed joint's variance (`smoothed[i]`:
/// mean and variance) in place of the fit's, and the fit's correlations kept.
///
/// Each joint is smoothed on its own, so the smoother knows no cross-covariances; but the
/// correlations are the fit's geometry (in config 2 the shoulder's abduction and the elbow's
/// flexion trade against each other along the camera's rays), and a diagonal covariance
/// would misstate σ_r and σ_l along every direction that mixes them. So `Σ_s = D·Σ·D` with
/// `Dᵢ = sqrt(var_smoothedᵢ / var_fitᵢ)`: the smoothed variances on the diagonal, the fit's
/// correlation coefficients off it.
fn smoothed_covariance(fit: &[[f64; 4]; 4], smoothed: &[Option<(f64, f64)>; 4]) -> [[f64; 4]; 4] {
    let d: [f64; 4] = std::array::from_fn(|i| match smoothed[i] {
        Some((_, v)) if fit[i][i] > 0.0 => (v / fit[i][i]).sqrt(),
        _ => 1.0,
    });
    std::array::from_fn(|i| std::array::from_fn(|j| d[i] * fit[i][j] * d[j]))
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Vector3};

    use super::*;
    use crate::record::{ArmGeometry, ArmOutcome, ArmRecord, FrameStatusRecord};
    use crate::synth::noise::Rng;

    const NOISE: f64 = 0.035; // 2°

    /// A frame whose right arm was assessed with q2 = `q2` (the rest fixed).
    fn record(i: u64, q2: f64) -> FrameRecord {
        let mut numbers = ArmNumbers::template(&["h3".to_string()], false, false);
        numbers.q_rad = [0.2, q2, 0.0, 1.4];
        numbers.upper_arm_m = 0.3;
        numbers.forearm_m = 0.25;
        numbers.q_covariance = Some(std::array::from_fn(|i| {
            std::array::from_fn(|j| if i == j { NOISE * NOISE } else { 0.0 })
        }));
        FrameRecord {
            time_ns: i * 33_333_333,
            status: FrameStatusRecord {
                frame: i,
                status: Status::Assessed,
                reason: String::new(),
            },
            aligned_depth: None,
            body: None,
            hands: Default::default(),
            skeleton: None,
            arms: vec![ArmOutcome {
                record: ArmRecord {
                    frame: i,
                    side: Side::Right,
                    status: Status::Assessed,
                    reason: String::new(),
                    numbers: Some(numbers),
                },
                geometry: Some(ArmGeometry {
                    shoulder_c: Vector3::new(-0.2, -0.2, 2.0),
                    wrist_c: Vector3::new(-0.2, 0.1, 1.8),
                    torso_rotation: Rotation3::identity(),
                    assessment_rotation: Rotation3::identity(),
                }),
                cloud: None,
            }],
        }
    }

    /// Smoothed q2 of every frame, for the true q2 of each frame plus `noise` (rad) of noise
    /// (the filter is told 2°).
    fn smooth(truth: &[f64], noise: f64) -> Vec<f64> {
        let mut s =
            SessionSmoother::new(&[Side::Right], AssessOptions::default(), Default::default());
        let mut rng = Rng::new(3);
        let mut out = Vec::new();
        for (i, q) in truth.iter().enumerate() {
            if let Some((j, r)) = s.push(i, record(i as u64, q + noise * rng.normal())) {
                out.push((j, r));
            }
        }
        out.extend(s.finish());
        assert!(
            out.iter().enumerate().all(|(k, (j, _))| k == *j),
            "order kept"
        );
        out.iter()
            .map(|(_, r)| r.arms[0].record.numbers.as_ref().unwrap().q_rad[1])
            .collect()
    }

    fn rms(a: &[f64], b: &[f64]) -> f64 {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    }

    #[test]
    fn a_ramp_is_followed_without_lag_and_the_noise_shrinks() {
        // Still, a ramp of 1 rad/s for a second, still again.
        let truth: Vec<f64> = (0..150)
            .map(|i| (((i as f64) - 40.0) / 30.0).clamp(0.0, 1.0))
            .collect();
        // Without noise: no lag on the ramp (a constant-velocity model follows it exactly), only
        // the corners rounded.
        let clean = smooth(&truth, 0.0);
        assert_eq!(clean.len(), truth.len());
        for i in 45..65 {
            let e = (clean[i] - truth[i]).abs().to_degrees();
            assert!(e < 0.05, "frame {i}: {e:.3}° off the ramp");
        }
        let corner = (clean[40] - truth[40])
            .abs()
            .max((clean[70] - truth[70]).abs());
        assert!(
            corner.to_degrees() < 3.0,
            "corner {:.2}°",
            corner.to_degrees()
        );
        let got = smooth(&truth, NOISE);
        let e = rms(&got[80..140], &truth[80..140]);
        assert!(
            e < 0.7 * NOISE,
            "rms {:.2}° against 2° noise",
            e.to_degrees()
        );
    }

    #[test]
    fn a_step_is_not_delayed() {
        let truth: Vec<f64> = (0..120).map(|i| if i < 60 { 0.0 } else { 0.5 }).collect();
        let got = smooth(&truth, NOISE);
        let onset = got.iter().position(|q| *q > 0.25).unwrap();
        assert!(
            (58..=62).contains(&onset),
            "half of the step reached at frame {onset}"
        );
    }

    #[test]
    fn a_gap_restarts_the_filter_and_unassessed_frames_pass_through() {
        let mut s =
            SessionSmoother::new(&[Side::Right], AssessOptions::default(), Default::default());
        let mut out = Vec::new();
        for i in 0..40u64 {
            let mut r = record(
                i * if i >= 20 { 2 } else { 1 } + if i >= 20 { 20 } else { 0 },
                0.3,
            );
            if i == 10 {
                r.arms[0].record.status = Status::NoDepth;
                r.arms[0].record.numbers = None;
            }
            out.extend(s.push(i, r));
        }
        out.extend(s.finish());
        assert_eq!(out.len(), 40);
        assert!(out[10].1.arms[0].record.numbers.is_none());
        for (_, r) in &out {
            if let Some(n) = &r.arms[0].record.numbers {
                assert!((n.q_rad[1] - 0.3).abs() < 1e-9, "{}", n.q_rad[1]);
            }
        }
    }

    #[test]
    fn the_smoothed_covariance_keeps_the_fits_correlations() {
        // q1 and q4 correlated at −0.6 in the fit; the smoother quarters q1's variance.
        let mut fit = [[0.0; 4]; 4];
        fit[0][0] = 4e-4;
        fit[3][3] = 9e-4;
        fit[0][3] = -0.6 * (4e-4f64 * 9e-4).sqrt();
        fit[3][0] = fit[0][3];
        fit[1][1] = 1e-4;
        let smoothed = [Some((0.2, 1e-4)), None, None, Some((1.4, 9e-4))];
        let c = smoothed_covariance(&fit, &smoothed);
        assert!((c[0][0] - 1e-4).abs() < 1e-15 && (c[3][3] - 9e-4).abs() < 1e-15);
        // Unsmoothed joints keep the fit's variance.
        assert_eq!(c[1][1], 1e-4);
        let rho = c[0][3] / (c[0][0] * c[3][3]).sqrt();
        assert!((rho + 0.6).abs() < 1e-12, "{rho}");
        assert_eq!(c[0][3], c[3][0]);
    }
}
