//! Limits term: the joint angles stay within the human arm's range of motion. Zero inside the
//! range; outside it the excess in units of [`Limits::sigma_rad`], so the fit can still pass a
//! limit when the depth insists (the ranges are population extremes, not the subject's).

use super::{Residuals, Term};
use crate::arm::dense::model::{ArmPose, NP, Q};
use crate::arm::dense::shape::ArmShape;

/// Ranges of q1…q4 (rad) and how softly they hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `(lower, upper)` per joint, radians, in the conventions' signs.
    pub ranges: [(f64, f64); 4],
    /// One standard deviation beyond a limit (rad).
    pub sigma_rad: f64,
}

impl Default for Limits {
    /// Active ranges of adults (AAOS; Soucie et al. 2011), widened by 10–20° because the
    /// conventions' angles are not the clinical planes: abduction −45…180°, flexion −60…180°
    /// (extension behind the body to flexion overhead), humeral rotation ±100°, elbow flexion
    /// 0…155° (no hyperextension).
    fn default() -> Self {
        let r = f64::to_radians;
        Limits {
            ranges: [
                (r(-45.0), r(180.0)),
                (r(-60.0), r(180.0)),
                (r(-100.0), r(100.0)),
                (r(0.0), r(155.0)),
            ],
            sigma_rad: r(5.0),
        }
    }
}

impl Term for Limits {
    fn name(&self) -> &'static str {
        "limits"
    }

    fn len(&self) -> usize {
        4
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        for (k, (lo, hi)) in self.ranges.iter().enumerate() {
            let q = pose.x[Q + k];
            let excess = if q > *hi {
                q - hi
            } else if q < *lo {
                q - lo
            } else {
                0.0
            };
            let active = excess != 0.0;
            out.push(excess / self.sigma_rad, || {
                let mut row = [0.0; NP];
                if active {
                    row[Q + k] = 1.0 / self.sigma_rad;
                }
                row
            });
        }
    }
}
