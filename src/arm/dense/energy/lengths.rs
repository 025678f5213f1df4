//! Lengths term: the segment lengths stay near the subject calibration's
//! ([`crate::arm::subject`]), each held as tightly as its source deserves, and the hand's
//! extent near its typical share of the forearm (loosely: fists and open hands differ).

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, FORE, HAND_LEN, NP, UPPER};
use crate::arm::dense::shape::ArmShape;

/// The subject's lengths (m) and their standard deviations (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lengths {
    /// Upper arm: length and standard deviation.
    pub upper: (f64, f64),
    /// Forearm: length and standard deviation.
    pub fore: (f64, f64),
    /// Hand capsule axis: length and standard deviation.
    pub hand: (f64, f64),
}

impl Term for Lengths {
    fn name(&self) -> &'static str {
        "lengths"
    }

    fn len(&self) -> usize {
        3
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        for (i, (m, sigma)) in [
            (UPPER, self.upper),
            (FORE, self.fore),
            (HAND_LEN, self.hand),
        ] {
            out.push((pose.x[i] - m) / sigma, || {
                let mut row = [0.0; NP];
                row[i] = 1.0 / sigma;
                row
            });
        }
    }
}
