//! Temporal term: the joints move little from one frame to the next. Held on the joints'
//! positions, not on the angles, so that it means the same everywhere (the angles' own
//! singularities — q1 with the arm straight forward — would make an angle prior arbitrary).

use nalgebra::Vector3;

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, ELBOW, SHOULDER, WRIST};
use crate::arm::dense::shape::ArmShape;

/// The previous frame's shoulder, elbow and wrist (camera frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Temporal {
    /// Shoulder, elbow, wrist.
    pub previous: [Vector3<f64>; 3],
    /// One standard deviation of a joint's move in one frame (m, per axis).
    pub sigma_m: f64,
}

impl Term for Temporal {
    fn name(&self) -> &'static str {
        "temporal"
    }

    fn len(&self) -> usize {
        9
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        for (k, prev) in [SHOULDER, ELBOW, WRIST].into_iter().zip(&self.previous) {
            let d = pose.points[k] - prev;
            for axis in 0..3 {
                out.push(d[axis] / self.sigma_m, || {
                    let mut g = Vector3::zeros();
                    g[axis] = 1.0 / self.sigma_m;
                    pose.row(k, &g)
                });
            }
        }
    }
}
