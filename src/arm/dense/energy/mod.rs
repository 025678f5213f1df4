//! The dense fit's energy, one named term per file (after DART: each term its own piece, with
//! its own weight and test). Every term writes normalised residuals — a residual of 1 is one
//! standard deviation of what the term measures — and, when asked, their rows of the Jacobian.
//!
//! * [`surface`]: every arm point's robust distance to the model's surface;
//! * [`free_space`]: model surface where the camera saw something farther away;
//! * [`keypoints`]: the 2-D keypoints, down-weighted where the model hides the joint;
//! * [`lengths`]: the segment lengths of the subject calibration;
//! * [`limits`]: anatomical joint limits;
//! * [`temporal`]: the previous frame's joints;
//! * [`shoulder`]: the shoulder's own lifted centre;
//! * [`symmetry`]: the fitted shoulder against the other one, on the torso's surface.

pub mod free_space;
pub mod hand;
pub mod keypoints;
pub mod lengths;
pub mod limits;
pub mod shoulder;
pub mod surface;
pub mod symmetry;
pub mod temporal;
pub mod wrist;

pub use free_space::{DistanceMap, FreeSpace};
pub use hand::{KnucklePoint, KnuckleRay};
pub use keypoints::{covered, hidden, KeypointTarget, Keypoints};
pub use lengths::Lengths;
pub use limits::Limits;
pub use shoulder::ShoulderAnchor;
pub use surface::{Surface, TorsoAlternative};
pub use symmetry::ShoulderSymmetry;
pub use temporal::Temporal;
pub use wrist::WristDeviation;

use super::model::{ArmPose, Row, NP};
use super::shape::ArmShape;

/// Residuals and, when asked for, their Jacobian rows.
#[derive(Debug, Clone, Default)]
pub struct Residuals {
    /// Normalised residuals.
    pub values: Vec<f64>,
    /// Their rows (empty unless `rows` was asked for).
    pub rows: Vec<Row>,
    with_rows: bool,
}

impl Residuals {
    /// Empty, with rows when `with_rows`.
    pub fn new(with_rows: bool) -> Self {
        Residuals {
            values: Vec::new(),
            rows: Vec::new(),
            with_rows,
        }
    }

    /// Whether rows are being collected.
    pub fn with_rows(&self) -> bool {
        self.with_rows
    }

    /// Appends one residual; `row` is only called when rows are collected.
    pub fn push(&mut self, value: f64, row: impl FnOnce() -> Row) {
        self.values.push(value);
        if self.with_rows {
            self.rows.push(row());
        }
    }

    /// Appends an inactive residual (0, with a zero row).
    pub fn zero(&mut self) {
        self.push(0.0, || [0.0; NP]);
    }

    /// Sum of squares of the residuals from `start` on.
    pub fn cost_from(&self, start: usize) -> f64 {
        self.values[start..].iter().map(|r| r * r).sum()
    }
}

/// One term of the energy.
pub trait Term {
    /// Its name, for the log and the tests.
    fn name(&self) -> &'static str;
    /// How many residuals it writes (the same at every evaluation of one solve).
    fn len(&self) -> usize;
    /// Whether it writes none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes its residuals at `pose`.
    fn evaluate(&self, pose: &ArmPose, shape: &ArmShape, out: &mut Residuals);
}

/// Projection in the fit: the pinhole part of the colour camera's model, in f64. The fit needs
/// derivatives, which the SDK's f32 projection is too coarse for; the colour streams of
/// RealSense cameras report zero distortion coefficients, so nothing else is lost.
pub use crate::camera::project_pinhole as project;

/// The Cauchy kernel as a least-squares residual: `ρ(r) = c²·ln(1 + r²/c²)` written as
/// `sign(r)·√ρ(r)`, with its derivative. Near 0 it is `r`; far out it grows only
/// logarithmically, so stray points (a sleeve, the torso's edge) cannot pull the arm.
pub fn cauchy(r: f64, c: f64) -> (f64, f64) {
    let s = r / c;
    let rho = c * c * (s * s).ln_1p();
    if rho < 1e-24 {
        return (r, 1.0);
    }
    let v = rho.sqrt().copysign(r);
    (v, r / (1.0 + s * s) / v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cauchy_matches_its_closed_form_and_finite_differences() {
        for &r in &[-7.0, -1.0, -0.01, 0.0, 1e-9, 0.5, 3.0, 40.0] {
            let (v, d) = cauchy(r, 2.0);
            assert!((v * v - 4.0 * (1.0 + r * r / 4.0_f64).ln()).abs() < 1e-12);
            assert!(v.signum() * r.signum() >= 0.0);
            let h = 1e-6;
            let fd = (cauchy(r + h, 2.0).0 - cauchy(r - h, 2.0).0) / (2.0 * h);
            assert!((fd - d).abs() < 1e-5, "r={r}: {d} vs {fd}");
        }
        // Robust: 40 σ costs less than 5 σ would unrobustified.
        assert!(cauchy(40.0, 2.0).0 < 5.0);
    }
}
