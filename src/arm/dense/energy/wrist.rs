//! Wrist term: the hand's two deviations from the forearm's line stay small.
//!
//! The hand leaves the wrist along the forearm's line turned by two angles
//! ([`crate::arm::dense::model::HAND_DEV`]): flexion/extension and radial/ulnar deviation,
//! which together span the wrist's range (about ±70° and −30…+20°). A round hand, a fist or a
//! capsule, shows no direction of its own in the depth, so its model holds them at the
//! forearm's line ([`WristDeviation::HELD`]); a flat palm does show its direction (its depth,
//! and the knuckles it passes through, [`super::KnucklePoint`]), so its model only keeps them
//! within the wrist's range ([`WristDeviation::PALM`]).

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, HAND_DEV, NP};
use crate::arm::dense::shape::ArmShape;

/// How far the hand may turn off the forearm's line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristDeviation {
    /// One standard deviation of each angle (rad).
    pub sigma_rad: f64,
}

impl WristDeviation {
    /// A round hand: held on the forearm's line (a thousandth of a degree).
    pub const HELD: WristDeviation = WristDeviation {
        sigma_rad: 1.745_329_251_994_33e-5,
    };
    /// A flat palm: 70°, the wrist's range of flexion. Held at a relaxed wrist's spread
    /// (20°), the palm cannot follow a hand bent at the wrist: on the skinned human body the
    /// elbow flexion's median error was 6.8° at 20°, 5.3° at 35° and 4.0° at 70°.
    pub const PALM: WristDeviation = WristDeviation {
        sigma_rad: 1.221_730_476_396_030_6,
    };
}

impl Term for WristDeviation {
    fn name(&self) -> &'static str {
        "wrist"
    }

    fn len(&self) -> usize {
        2
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        for i in [HAND_DEV, HAND_DEV + 1] {
            out.push(pose.x[i] / self.sigma_rad, || {
                let mut row = [0.0; NP];
                row[i] = 1.0 / self.sigma_rad;
                row
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::dense::model::NP;
    use nalgebra::Vector3;

    #[test]
    fn each_deviation_costs_its_angle_over_sigma() {
        let mut x = [0.0; NP];
        x[HAND_DEV] = 0.2;
        x[HAND_DEV + 1] = -0.1;
        let pose = ArmPose {
            x,
            points: [Vector3::zeros(); 4],
            derivatives: None,
        };
        let shape = ArmShape::of_lengths(0.3, 0.25);
        let t = WristDeviation { sigma_rad: 0.1 };
        let mut r = Residuals::new(true);
        t.evaluate(&pose, &shape, &mut r);
        assert_eq!(r.values.len(), 2);
        assert!((r.values[0] - 2.0).abs() < 1e-12 && (r.values[1] + 1.0).abs() < 1e-12);
        assert_eq!(r.rows[0][HAND_DEV], 10.0);
        assert_eq!(r.rows[1][HAND_DEV + 1], 10.0);
        assert!((WristDeviation::PALM.sigma_rad - 70f64.to_radians()).abs() < 1e-12);
        assert!((WristDeviation::HELD.sigma_rad - 1e-3f64.to_radians()).abs() < 1e-15);
    }
}
