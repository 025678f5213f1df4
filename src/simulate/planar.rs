//! The paper's planar simulation study (section "Simulation — Influence of Configuration
//! Variation").
//!
//! A 2-DoF planar arm with links `l₁ = l₂ = 0.3 m`. For a true configuration `q†` and every
//! estimate `q = q† + (a, b)` on a grid of offsets, the study takes the largest deviation over a
//! set of directions `θₖ = 2πk/N`:
//!
//! `max_k |r†(νₖ) − r(νₖ)|` and `max_k |l†(νₖ) − l(νₖ)|`  (metres, Υ = I).

use nalgebra::{Matrix2, Vector2};
use serde::Serialize;
use thiserror::Error;

use crate::manipulability::{Ellipsoid, ManipulabilityError, Tolerance};

/// Invalid study parameters or math failures.
#[derive(Debug, Error)]
pub enum PlanarError {
    /// A parameter is out of range.
    #[error("invalid planar-study parameter: {0}")]
    Parameter(String),
    /// The manipulability math rejected an input.
    #[error(transparent)]
    Math(#[from] ManipulabilityError),
}

/// A planar two-link arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanarArm {
    /// Upper link length (m).
    pub l1: f64,
    /// Lower link length (m).
    pub l2: f64,
}

impl Default for PlanarArm {
    /// The paper's arm: two 30 cm links.
    fn default() -> Self {
        PlanarArm { l1: 0.3, l2: 0.3 }
    }
}

impl PlanarArm {
    /// Hand position for joint angles `(q1, q2)` in radians (`q2` relative to link 1).
    pub fn forward(&self, q1: f64, q2: f64) -> Vector2<f64> {
        Vector2::new(
            self.l1 * q1.cos() + self.l2 * (q1 + q2).cos(),
            self.l1 * q1.sin() + self.l2 * (q1 + q2).sin(),
        )
    }

    /// Analytic Jacobian `∂x/∂q` of [`PlanarArm::forward`].
    pub fn jacobian(&self, q1: f64, q2: f64) -> Matrix2<f64> {
        let (s1, c1) = q1.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        Matrix2::new(
            -self.l1 * s1 - self.l2 * s12,
            -self.l2 * s12,
            self.l1 * c1 + self.l2 * c12,
            self.l2 * c12,
        )
    }

    /// Velocity ellipse at `(q1, q2)`.
    pub fn ellipse(&self, q1: f64, q2: f64) -> Result<Ellipsoid, ManipulabilityError> {
        Ellipsoid::from_static_jacobian(&self.jacobian(q1, q2), Tolerance::default())
    }
}

/// Parameters of the study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanarStudy {
    /// The arm.
    pub arm: PlanarArm,
    /// Grid half-width in degrees (offsets −range…+range on both joints).
    pub range_deg: f64,
    /// Grid step in degrees.
    pub step_deg: f64,
    /// Number of directions `N` (θₖ = 2πk/N).
    pub directions: usize,
}

impl Default for PlanarStudy {
    /// ±5° in 0.5° steps, 360 directions, as the paper's figure.
    fn default() -> Self {
        PlanarStudy {
            arm: PlanarArm::default(),
            range_deg: 5.0,
            step_deg: 0.5,
            directions: 360,
        }
    }
}

/// The paper's three configurations (degrees): near the singularity, intermediate,
/// well conditioned.
pub const DEFAULT_CONFIGURATIONS_DEG: [(f64, f64); 3] = [(45.0, 5.0), (45.0, 30.0), (45.0, 90.0)];

/// The deviation grid of one true configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviationGrid {
    /// True configuration (degrees).
    pub q_true_deg: (f64, f64),
    /// Offsets applied to both joints (degrees), ascending.
    pub offsets_deg: Vec<f64>,
    /// `max_k |Δr|` in metres; index `[i1 * n + i2]` for offsets `(offsets[i1], offsets[i2])`.
    pub max_abs_dr: Vec<f64>,
    /// `max_k |Δl|` in metres, same layout.
    pub max_abs_dl: Vec<f64>,
}

/// One line of the summary table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudySummary {
    /// True q1 (degrees).
    pub q1_deg: f64,
    /// True q2 (degrees).
    pub q2_deg: f64,
    /// Largest `|Δr|` over the grid and directions (m).
    pub max_abs_dr: f64,
    /// Largest `|Δl|` over the grid and directions (m).
    pub max_abs_dl: f64,
    /// `max |Δr| / max |Δl|` (0 when both are 0).
    pub ratio: f64,
}

impl PlanarStudy {
    /// Validates the parameters and returns the grid offsets in degrees.
    pub fn offsets_deg(&self) -> Result<Vec<f64>, PlanarError> {
        let bad = |m: &str| Err(PlanarError::Parameter(m.to_string()));
        if !(self.range_deg.is_finite() && self.range_deg >= 0.0 && self.range_deg <= 180.0) {
            return bad("range must be in [0, 180] degrees");
        }
        if !(self.step_deg.is_finite() && self.step_deg > 0.0) {
            return bad("step must be a positive number of degrees");
        }
        if !(1..=1_000_000).contains(&self.directions) {
            return bad("directions must be in 1..=1000000");
        }
        if !(self.arm.l1 > 0.0
            && self.arm.l2 > 0.0
            && self.arm.l1.is_finite()
            && self.arm.l2.is_finite())
        {
            return bad("link lengths must be positive");
        }
        let half = (self.range_deg / self.step_deg + 1e-9).floor() as usize;
        if half > 2000 {
            return bad("grid too fine: at most 4001 offsets per joint");
        }
        // Offsets as integer multiples of the step: exact −5, −4.5, … with no accumulated error.
        Ok((0..=2 * half)
            .map(|k| (k as f64 - half as f64) * self.step_deg)
            .collect())
    }

    /// The unit directions `νₖ = (cos θₖ, sin θₖ)`, `θₖ = 2πk/N`.
    pub fn direction_set(&self) -> Vec<[f64; 2]> {
        (0..self.directions)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / self.directions as f64;
                [t.cos(), t.sin()]
            })
            .collect()
    }

    /// Runs the study for one true configuration (degrees).
    pub fn run(&self, q_true_deg: (f64, f64)) -> Result<DeviationGrid, PlanarError> {
        if !(q_true_deg.0.is_finite() && q_true_deg.1.is_finite()) {
            return Err(PlanarError::Parameter(
                "configuration must be finite".into(),
            ));
        }
        let offsets = self.offsets_deg()?;
        let dirs = self.direction_set();
        let (q1, q2) = (q_true_deg.0.to_radians(), q_true_deg.1.to_radians());
        let truth = self.arm.ellipse(q1, q2)?;
        let reference: Vec<_> = dirs
            .iter()
            .map(|d| truth.radii_along(d))
            .collect::<Result<_, _>>()?;
        let n = offsets.len();
        let mut max_abs_dr = vec![0.0; n * n];
        let mut max_abs_dl = vec![0.0; n * n];
        for (i1, a) in offsets.iter().enumerate() {
            for (i2, b) in offsets.iter().enumerate() {
                let est = self.arm.ellipse(q1 + a.to_radians(), q2 + b.to_radians())?;
                let (mut dr, mut dl) = (0.0_f64, 0.0_f64);
                for (d, truth) in dirs.iter().zip(&reference) {
                    let e = est.radii_along(d)?;
                    dr = dr.max((truth.r - e.r).abs());
                    dl = dl.max((truth.l - e.l).abs());
                }
                max_abs_dr[i1 * n + i2] = dr;
                max_abs_dl[i1 * n + i2] = dl;
            }
        }
        Ok(DeviationGrid {
            q_true_deg,
            offsets_deg: offsets,
            max_abs_dr,
            max_abs_dl,
        })
    }
}

impl DeviationGrid {
    /// The summary line of this grid.
    pub fn summary(&self) -> StudySummary {
        let max = |v: &[f64]| v.iter().fold(0.0_f64, |a, &b| a.max(b));
        let (dr, dl) = (max(&self.max_abs_dr), max(&self.max_abs_dl));
        StudySummary {
            q1_deg: self.q_true_deg.0,
            q2_deg: self.q_true_deg.1,
            max_abs_dr: dr,
            max_abs_dl: dl,
            ratio: if dl > 0.0 { dr / dl } else { 0.0 },
        }
    }

    /// CSV with one row per grid point: offsets, estimated angles (degrees) and both maxima (m).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("dq1_deg,dq2_deg,q1_deg,q2_deg,max_abs_dr_m,max_abs_dl_m\n");
        let n = self.offsets_deg.len();
        for (i1, a) in self.offsets_deg.iter().enumerate() {
            for (i2, b) in self.offsets_deg.iter().enumerate() {
                out.push_str(&format!(
                    "{a},{b},{},{},{:.12e},{:.12e}\n",
                    self.q_true_deg.0 + a,
                    self.q_true_deg.1 + b,
                    self.max_abs_dr[i1 * n + i2],
                    self.max_abs_dl[i1 * n + i2]
                ));
            }
        }
        out
    }

    /// A file-name stem such as `planar_q1_45_q2_5` (`.` → `p`, `-` → `m`).
    pub fn file_stem(&self) -> String {
        let f = |v: f64| format!("{v}").replace('.', "p").replace('-', "m");
        format!(
            "planar_q1_{}_q2_{}",
            f(self.q_true_deg.0),
            f(self.q_true_deg.1)
        )
    }
}
