//! The articulated arm the dense fit moves: twelve parameters → shoulder, elbow, wrist and the
//! hand's far end in the colour camera frame, with their derivatives.
//!
//! The parameters are the shoulder centre (3, camera frame), the joint angles q1…q4 of
//! docs/CONVENTIONS.md (4, in the torso frame B), the two segment lengths (2), the hand's
//! extent beyond the wrist (1: a fist and an open hand differ by 8 cm, and a forearm pointing
//! at the camera shows mostly its hand, so a fixed hand would move the wrist) and the hand's two
//! deviations from the forearm's line at the wrist (2: a round hand holds them at zero, a flat
//! palm lets them move, [`super::energy::WristDeviation`]). B is rebuilt from the fitted
//! shoulder on every evaluation, exactly as the assessment builds it afterwards, so the angles
//! the fit reports are the angles the assessment computes from its joints.

use nalgebra::Vector3;

use crate::kinematics::{ArmAngles, ArmModel, BodyPoints, Side, TorsoFrame};

/// Number of fit parameters.
pub const NP: usize = 12;
/// The fit's parameter vector: shoulder (x, y, z), q1…q4, upper-arm and forearm length, hand
/// capsule axis length, the hand's two deviations from the forearm's line.
pub type Params = [f64; NP];
/// One residual's derivative with respect to the parameters.
pub type Row = [f64; NP];

/// Index of the first joint angle in [`Params`].
pub const Q: usize = 3;
/// Index of the upper-arm length in [`Params`].
pub const UPPER: usize = 7;
/// Index of the forearm length in [`Params`].
pub const FORE: usize = 8;
/// Index of the hand capsule's axis length in [`Params`].
pub const HAND_LEN: usize = 9;
/// Index of the first of the hand's two deviation angles in [`Params`]: about the forearm
/// frame's y axis (in the elbow's flexion plane), then about its x axis.
pub const HAND_DEV: usize = 10;

/// The model's points, in [`ArmPose::points`] order.
pub const SHOULDER: usize = 0;
/// The elbow.
pub const ELBOW: usize = 1;
/// The wrist.
pub const WRIST: usize = 2;
/// The far end of the hand capsule's axis.
pub const HAND: usize = 3;

/// Shortest segment (m) the model accepts: shorter ones are degenerate.
const MIN_LENGTH_M: f64 = 0.02;
/// Central-difference step of the forward kinematics (m or rad).
const STEP: f64 = 1e-6;

/// What the torso frame B is built from besides the fitted shoulder: the other shoulder, the
/// neck, the mid-hip (or the world up), as lifted for this frame.
#[derive(Debug, Clone, Copy)]
pub struct TorsoAnchor {
    /// The frame's 3-D torso keypoints (the fitted arm's shoulder is replaced per evaluation).
    pub points: BodyPoints,
    /// The fitted arm.
    pub side: Side,
    /// World up in the camera frame (B's z when the mid-hip is missing).
    pub up: Vector3<f64>,
}

impl TorsoAnchor {
    /// The frame's torso points, as lifted, for `input`'s arm.
    pub fn of(input: &crate::arm::ArmInput) -> Self {
        TorsoAnchor {
            points: input.skeleton.body_points(),
            side: input.side,
            up: input.up,
        }
    }

    /// B with the fitted arm's shoulder at `shoulder`.
    pub fn frame(&self, shoulder: &Vector3<f64>) -> Option<TorsoFrame> {
        let mut p = self.points;
        match self.side {
            Side::Right => p.r_shoulder = Some(*shoulder),
            Side::Left => p.l_shoulder = Some(*shoulder),
        }
        TorsoFrame::new(&p, self.side, &self.up).ok()
    }

    /// The parameters that place the joints at `s`, `e`, `w` (camera frame), with a hand
    /// `hand` (m) long.
    pub fn params_of(
        &self,
        s: &Vector3<f64>,
        e: &Vector3<f64>,
        w: &Vector3<f64>,
        hand: f64,
        previous: Option<&ArmAngles>,
    ) -> Option<Params> {
        let b = self.frame(s)?;
        let (eb, wb) = (b.to_torso(e), b.to_torso(w));
        let a = ArmAngles::from_keypoints(&Vector3::zeros(), &eb, &wb, self.side, previous).ok()?;
        Some([
            s.x,
            s.y,
            s.z,
            a.q[0],
            a.q[1],
            a.q[2],
            a.q[3],
            eb.norm(),
            (wb - eb).norm(),
            hand,
            0.0,
            0.0,
        ])
    }

    /// Shoulder, elbow, wrist and hand end for `x`.
    pub fn points(&self, x: &Params) -> Option<[Vector3<f64>; 4]> {
        if x[UPPER] < MIN_LENGTH_M || x[FORE] < MIN_LENGTH_M || x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let s = Vector3::new(x[0], x[1], x[2]);
        let b = self.frame(&s)?;
        let model = ArmModel {
            side: self.side,
            upper: x[UPPER],
            fore: x[FORE],
            hand: crate::kinematics::arm::DEFAULT_HAND_M,
        };
        let q = [x[Q], x[Q + 1], x[Q + 2], x[Q + 3]];
        let (eb, wb) = model.forward(&q);
        let e = b.rotation * eb + s;
        let w = b.rotation * wb + s;
        // The hand leaves the wrist along the forearm's line turned by its two deviations. A
        // hand of negative extent would fold back along the forearm: |extent| keeps every
        // parameter vector a real arm (and the solver's steps free of dead ends).
        let fore_frame = model.chain(&q)[3];
        let hand_dir = fore_frame
            * crate::kinematics::arm::ry(-x[HAND_DEV])
            * crate::kinematics::arm::rx(x[HAND_DEV + 1])
            * Vector3::new(0.0, 0.0, -1.0);
        let h = w + b.rotation * hand_dir * x[HAND_LEN].abs();
        Some([s, e, w, h])
    }
}

/// The model at one parameter vector.
#[derive(Debug, Clone)]
pub struct ArmPose {
    /// The parameters.
    pub x: Params,
    /// Shoulder, elbow, wrist, hand end (camera frame, m).
    pub points: [Vector3<f64>; 4],
    /// `∂points[k] / ∂x[i]`, when asked for.
    pub derivatives: Option<Box<[[Vector3<f64>; NP]; 4]>>,
}

impl ArmPose {
    /// The pose at `x`, with the points' derivatives when `derivatives` (central differences
    /// of the forward kinematics: ten parameters, a few rotations each); `None` when `x` is
    /// degenerate (a segment shorter than 2 cm, a torso frame that cannot be built).
    pub fn new(anchor: &TorsoAnchor, x: &Params, derivatives: bool) -> Option<Self> {
        let points = anchor.points(x)?;
        let derivatives = if derivatives {
            let mut d = Box::new([[Vector3::zeros(); NP]; 4]);
            for i in 0..NP {
                let (mut hi, mut lo) = (*x, *x);
                hi[i] += STEP;
                lo[i] -= STEP;
                let (ph, pl) = (anchor.points(&hi)?, anchor.points(&lo)?);
                for k in 0..4 {
                    d[k][i] = (ph[k] - pl[k]) / (2.0 * STEP);
                }
            }
            Some(d)
        } else {
            None
        };
        Some(ArmPose {
            x: *x,
            points,
            derivatives,
        })
    }

    /// `gᵀ · ∂points[k]/∂x`: a residual's row when it depends on point `k` through gradient `g`.
    pub fn row(&self, k: usize, g: &Vector3<f64>) -> Row {
        let mut row = [0.0; NP];
        if let Some(d) = &self.derivatives {
            for (r, dp) in row.iter_mut().zip(d[k].iter()) {
                *r = g.dot(dp);
            }
        }
        row
    }
}

/// `a + s·b`, row by row.
pub fn add_scaled(a: &mut Row, b: &Row, s: f64) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += s * y;
    }
}
