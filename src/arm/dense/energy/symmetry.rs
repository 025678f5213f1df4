//! Symmetry term: the fitted shoulder lies as high along the torso's line as the other
//! shoulder.
//!
//! With the upper arm pointing forward (config 1), the fit cannot tell where along the upper
//! arm's axis the shoulder lies: the capsule's surface is the same when the shoulder slides
//! forward and down along it, the shoulder's sphere merges into the capsule, and the ray of the
//! shoulder's keypoint meets the top of the upper arm 5–10 cm in front of the joint instead of
//! the shoulder itself. Held to that keypoint's ray, a 2-D shoulder 1.7 cm low became a
//! shoulder 2–4 cm too far forward and 7–8° of abduction error on 424×240 synth captures. The
//! other shoulder, its arm at rest, sits as high as this one on a subject standing upright
//! (a shrug or the scapula's rise in a reach moves it about a centimetre), and its height
//! along the torso's line — unlike its depth, which the lifting's typical surface offset
//! places 0.4–2.7 cm off on the developer captures — follows its pixel directly. Tying the
//! heights stops the slide's downward half, and with it the forward half.

use nalgebra::Vector3;

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, SHOULDER};
use crate::arm::dense::shape::ArmShape;

/// The other shoulder and the torso's line it is compared along.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoulderSymmetry {
    /// The other arm's shoulder centre, as lifted (camera frame, m).
    pub other: Vector3<f64>,
    /// Unit direction of the torso's line (mid-hip to neck, or the world up), camera frame.
    pub up: Vector3<f64>,
    /// One standard deviation of the two shoulders' difference in height (m).
    pub height_sigma_m: f64,
}

impl Term for ShoulderSymmetry {
    fn name(&self) -> &'static str {
        "symmetry"
    }

    fn len(&self) -> usize {
        1
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        let height = (pose.points[SHOULDER] - self.other).dot(&self.up);
        out.push(height / self.height_sigma_m, || {
            pose.row(SHOULDER, &(self.up / self.height_sigma_m))
        });
    }
}
