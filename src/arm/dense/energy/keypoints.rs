//! Keypoints term: the model's joints project onto the pose model's 2-D keypoints.
//!
//! Each joint's residual is its reprojection error in units of its standard deviation, which
//! is metric (a few centimetres at the joint's depth, so the same at any distance and
//! resolution) and widened by the keypoint's confidence. A joint the model itself hides from
//! the camera — the elbow behind a forearm pointing at the lens — is where a 2-D model guesses,
//! so its keypoint counts only [`Keypoints::hidden_weight`] as much ([`hidden`]).

use nalgebra::Vector3;

use super::{project, Residuals, Term};
use crate::arm::dense::model::{ArmPose, ELBOW, SHOULDER, WRIST};
use crate::arm::dense::shape::ArmShape;
use crate::arm::rays::ray_capsule;
use crate::camera::Intrinsics;

/// A joint hidden by another part of the arm by more than this (m) in front of its own
/// surface is taken to be hidden.
const HIDDEN_BY_M: f64 = 0.03;

/// One joint's 2-D keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointTarget {
    /// Colour pixel.
    pub pixel: [f64; 2],
    /// Weight (the keypoint's confidence, times [`Keypoints::hidden_weight`] when hidden).
    pub weight: f64,
}

/// The shoulder's, elbow's and wrist's keypoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoints {
    /// The colour camera.
    pub intrinsics: Intrinsics,
    /// Shoulder, elbow, wrist (`None`: not used).
    pub targets: [Option<KeypointTarget>; 3],
    /// One standard deviation of a keypoint (m at the joint's depth).
    pub sigma_m: f64,
    /// The weight of a hidden joint's keypoint relative to a visible one's.
    pub hidden_weight: f64,
}

/// Whether model joint `k` (shoulder, elbow or wrist) is hidden by another part of the arm:
/// the viewing ray to it enters a capsule clearly in front of the joint's own surface.
pub fn hidden(pose: &ArmPose, shape: &ArmShape, k: usize) -> bool {
    covered(pose, shape, k, HIDDEN_BY_M)
}

/// Whether the viewing ray to model joint `k` enters a capsule more than `margin_m` in front
/// of the joint's own surface.
pub fn covered(pose: &ArmPose, shape: &ArmShape, k: usize, margin_m: f64) -> bool {
    let p = pose.points[k];
    let range = p.norm();
    if range <= 0.0 {
        return false;
    }
    let ray = p / range;
    let capsules = shape.capsules();
    let own = capsules
        .iter()
        .filter(|c| c.a == k || c.b == k)
        .map(|c| c.max_radius())
        .fold(0.0, f64::max);
    capsules.iter().any(|c| {
        ray_capsule(&ray, &pose.points[c.a], &pose.points[c.b], c.max_radius())
            .is_some_and(|t| t < range - own - margin_m)
    })
}

impl Keypoints {
    /// The same keypoints, each weighted by `confidence` and down-weighted where `pose`
    /// hides its joint.
    pub fn weighted(mut self, pose: &ArmPose, shape: &ArmShape, confidence: [f64; 3]) -> Self {
        for (k, t) in self.targets.iter_mut().enumerate() {
            if let Some(t) = t {
                let w = if hidden(pose, shape, k) {
                    self.hidden_weight
                } else {
                    1.0
                };
                t.weight = confidence[k].clamp(0.0, 1.0) * w;
            }
        }
        self
    }
}

impl Term for Keypoints {
    fn name(&self) -> &'static str {
        "keypoints"
    }

    fn len(&self) -> usize {
        6
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        let (fx, fy) = (self.intrinsics.fx as f64, self.intrinsics.fy as f64);
        for (k, target) in [SHOULDER, ELBOW, WRIST].into_iter().zip(&self.targets) {
            let p = pose.points[k];
            let Some(t) = target.filter(|_| p.z > 1e-3) else {
                out.zero();
                out.zero();
                continue;
            };
            let px = project(&self.intrinsics, &p);
            // Metric standard deviation at the joint's depth, in pixels.
            let scale = t.weight.sqrt() * p.z / (self.sigma_m * fx);
            let z2 = p.z * p.z;
            // The residual is (projection − keypoint)·scale, and the scale grows with depth.
            let dscale = Vector3::new(0.0, 0.0, scale / p.z);
            let (eu, ev) = (px[0] - t.pixel[0], px[1] - t.pixel[1]);
            let du = Vector3::new(fx / p.z, 0.0, -fx * p.x / z2) * scale + dscale * eu;
            let dv = Vector3::new(0.0, fy / p.z, -fy * p.y / z2) * scale + dscale * ev;
            out.push(eu * scale, || pose.row(k, &du));
            out.push(ev * scale, || pose.row(k, &dv));
        }
    }
}
