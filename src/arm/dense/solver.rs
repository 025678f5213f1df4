//! Levenberg–Marquardt over the energy's terms (the `levenberg-marquardt` crate, MINPACK's
//! trust-region algorithm) and the covariance of the solution.
//!
//! The terms' standard deviations are tolerances for how far a real arm departs from capsules
//! (1.5 cm for the surface), not the sensor's noise, so `(JᵀJ)⁻¹` alone is the covariance of a
//! sensor as bad as those tolerances. The covariance is therefore scaled by the a-posteriori
//! variance factor `s² = Σ rᵢ² / (m − n)` over the residuals that constrain the fit (rows not
//! all zero: a free-space sample the model keeps clear of, or a point the torso took, carries
//! no information): a frame whose points scatter less than the tolerances say gets a smaller
//! σ, one the model explains badly a larger one. On rendered captures with RealSense-like
//! noise `s²` is 0.13–0.37, and without it the logged σ of r and l were 1.5–2.5 times their
//! spread over repeated noise draws (`tests/sigma.rs` holds them to that spread).
//!
//! The crate is built on nalgebra 0.34, the project on 0.35: the residuals and the Jacobian are
//! assembled here in plain arrays and copied into the solver's types, and nothing of 0.34
//! leaves this file.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::SMatrix;
use nalgebra_lm as na34;

use super::energy::{Residuals, Term};
use super::model::{ArmPose, Params, TorsoAnchor, NP};
use super::shape::ArmShape;

/// How long the solver may work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Relative tolerance on the cost and the step.
    pub tolerance: f64,
    /// At most this many residual evaluations per parameter (MINPACK's `maxfev / (n + 1)`).
    pub patience: usize,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            tolerance: 1e-6,
            patience: 12,
        }
    }
}

/// A solved fit.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The parameters reached.
    pub x: Params,
    /// The pose there.
    pub pose: ArmPose,
    /// Sum of squared normalised residuals.
    pub cost: f64,
    /// Each term's share of the cost.
    pub term_costs: Vec<(&'static str, f64)>,
    /// `s²·(JᵀJ)⁻¹` of the normalised residuals: the parameters' covariance (Gauss–Newton,
    /// scaled by the variance factor), when the fit constrains every parameter.
    pub covariance: Option<SMatrix<f64, NP, NP>>,
    /// The variance factor `s² = Σr²/(m − n)` over the informative residuals, when there are
    /// more of them than parameters: 1 when the data depart from the model as far as the
    /// terms' standard deviations say, 0.1 when a tenth as far.
    pub variance_factor: Option<f64>,
    /// Residual evaluations the solver used.
    pub evaluations: usize,
}

struct Problem<'a> {
    terms: &'a [&'a dyn Term],
    anchor: &'a TorsoAnchor,
    shape: &'a ArmShape,
    x: Params,
    m: usize,
    /// The lowest cost evaluated and where: the solver stops where an evaluation fails (a
    /// trial step into a degenerate arm), which need not be where it was best.
    best: std::cell::Cell<(f64, Params)>,
}

impl Problem<'_> {
    /// The pose at `x` and the terms' residuals there (with rows when `rows`).
    fn evaluate(&self, x: &Params, rows: bool) -> Option<(ArmPose, Residuals)> {
        let pose = ArmPose::new(self.anchor, x, rows)?;
        let mut out = Residuals::new(rows);
        for t in self.terms {
            t.evaluate(&pose, self.shape, &mut out);
        }
        (out.values.len() == self.m && out.values.iter().all(|v| v.is_finite()))
            .then_some((pose, out))
    }
}

type Storage<R, C> = na34::base::storage::Owned<f64, R, C>;

impl LeastSquaresProblem<f64, na34::Dyn, na34::Const<NP>> for Problem<'_> {
    type ResidualStorage = Storage<na34::Dyn, na34::U1>;
    type JacobianStorage = Storage<na34::Dyn, na34::Const<NP>>;
    type ParameterStorage = Storage<na34::Const<NP>, na34::U1>;

    fn set_params(&mut self, x: &na34::SVector<f64, NP>) {
        self.x.copy_from_slice(x.as_slice());
    }

    fn params(&self) -> na34::SVector<f64, NP> {
        na34::SVector::from_column_slice(&self.x)
    }

    fn residuals(&self) -> Option<na34::DVector<f64>> {
        let (_, r) = self.evaluate(&self.x, false)?;
        let cost = r.cost_from(0);
        if cost < self.best.get().0 {
            self.best.set((cost, self.x));
        }
        Some(na34::DVector::from_vec(r.values))
    }

    fn jacobian(&self) -> Option<na34::OMatrix<f64, na34::Dyn, na34::Const<NP>>> {
        let (_, r) = self.evaluate(&self.x, true)?;
        Some(na34::OMatrix::<f64, na34::Dyn, na34::Const<NP>>::from_fn(
            self.m,
            |i, j| r.rows[i][j],
        ))
    }
}

/// Minimises the sum of the terms' squared residuals from `x0`. `None` when `x0` is
/// degenerate or the terms write no residuals.
pub fn solve(
    terms: &[&dyn Term],
    anchor: &TorsoAnchor,
    shape: &ArmShape,
    x0: &Params,
    options: &SolverOptions,
) -> Option<Solution> {
    let m: usize = terms.iter().map(|t| t.len()).sum();
    if m < NP {
        return None;
    }
    let problem = Problem {
        terms,
        anchor,
        shape,
        x: *x0,
        m,
        best: std::cell::Cell::new((f64::INFINITY, *x0)),
    };
    // The start must be evaluable: the solver reports a bad start only as a failure.
    problem.evaluate(x0, false)?;
    let (problem, report) = LevenbergMarquardt::new()
        .with_tol(options.tolerance)
        .with_patience(options.patience)
        .minimize(problem);
    let x = problem.best.get().1;
    tracing::trace!(?report.termination, evaluations = report.number_of_evaluations, "arm fit");
    let (mut pose, r) = problem.evaluate(&x, true)?;
    pose.derivatives = None;
    let mut term_costs = Vec::with_capacity(terms.len());
    let mut start = 0;
    for t in terms {
        let end = start + t.len();
        term_costs.push((t.name(), r.cost_from(start) - r.cost_from(end)));
        start = end;
    }
    let factor = variance_factor(&r);
    let covariance = factor.and_then(|f| covariance(&r, f));
    Some(Solution {
        x,
        pose,
        cost: r.cost_from(0),
        term_costs,
        covariance,
        variance_factor: factor,
        evaluations: report.number_of_evaluations,
    })
}

/// The parameters' covariance `s²·(JᵀJ)⁻¹` from the residuals `r` at the solution, with the
/// variance factor `s²` ([`variance_factor`]). Rows that are all zero carry no information and
/// do not count.
fn covariance(r: &Residuals, factor: f64) -> Option<SMatrix<f64, NP, NP>> {
    let mut jtj = SMatrix::<f64, NP, NP>::zeros();
    for row in informative(r).map(|(_, row)| row) {
        let row = SMatrix::<f64, 1, NP>::from_row_slice(row);
        jtj += row.transpose() * row;
    }
    jtj.try_inverse()
        .map(|c| c * factor)
        .filter(|c| c.iter().all(|v| v.is_finite()))
}

/// `s² = Σr²/(m − n)` over the informative residuals; `None` without redundancy (then the
/// residuals say nothing about the noise, and there is no covariance either).
fn variance_factor(r: &Residuals) -> Option<f64> {
    let (mut squares, mut m) = (0.0, 0usize);
    for (v, _) in informative(r) {
        squares += v * v;
        m += 1;
    }
    (m > NP).then(|| squares / (m - NP) as f64)
}

/// The residuals whose rows are not all zero, with their rows.
fn informative(r: &Residuals) -> impl Iterator<Item = (f64, &[f64; NP])> {
    r.values
        .iter()
        .zip(&r.rows)
        .filter(|(_, row)| row.iter().any(|d| *d != 0.0))
        .map(|(v, row)| (*v, row))
}
