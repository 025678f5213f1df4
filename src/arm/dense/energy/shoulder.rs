//! Shoulder term: the shoulder centre stays near the point behind its own keypoint. Across the
//! viewing ray it is held tightly (the keypoint sees the shoulder in plain view); along the ray
//! only loosely, because how deep the joint centre lies behind the visible surface is the
//! shape's business: the upper arm's capsule, fitted to the shoulder's surface, decides it.

use nalgebra::Vector3;

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, SHOULDER};
use crate::arm::dense::shape::ArmShape;

/// The shoulder centre expected behind its keypoint, and how far the fit may move it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoulderAnchor {
    /// The expected shoulder centre (camera frame, m).
    pub centre: Vector3<f64>,
    /// One standard deviation across the viewing ray (m).
    pub across_sigma_m: f64,
    /// One standard deviation along the viewing ray (m).
    pub along_sigma_m: f64,
}

impl ShoulderAnchor {
    /// The residuals' axes and standard deviations: the viewing ray, then two across it.
    fn axes(&self) -> [(Vector3<f64>, f64); 3] {
        let ray = self.centre.normalize();
        let side = if ray.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let a = ray.cross(&side).normalize();
        let b = ray.cross(&a);
        [
            (ray, self.along_sigma_m),
            (a, self.across_sigma_m),
            (b, self.across_sigma_m),
        ]
    }
}

impl Term for ShoulderAnchor {
    fn name(&self) -> &'static str {
        "shoulder"
    }

    fn len(&self) -> usize {
        3
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        let d = pose.points[SHOULDER] - self.centre;
        for (axis, sigma) in self.axes() {
            out.push(d.dot(&axis) / sigma, || pose.row(SHOULDER, &(axis / sigma)));
        }
    }
}
