//! [`Ellipsoid`]: principal radii and axes of a core matrix, and the radii `r` and `l` along a
//! direction.

use nalgebra::{DMatrix, Matrix3, SMatrix};

use super::jacobi::{symmetric_eigen, Square};
use super::{ManipulabilityError, Result};

/// Largest supported task-space dimension (a full spatial twist).
pub const MAX_DIM: usize = 6;

/// A direction is accepted as unit when `| ‖ν‖ − 1 | ≤ UNIT_NORM_TOLERANCE`.
pub const UNIT_NORM_TOLERANCE: f64 = 1e-9;

/// A negative eigenvalue of a user-given core matrix larger than this fraction of `λ_max` is an
/// error rather than rounding noise.
const NEGATIVE_EIGEN_RTOL: f64 = 1e-9;

/// The explicit numerical tolerances of the rank decision and of the zero-radius rule.
///
/// * An axis is **collapsed** (`rᵢ = 0`) when `λᵢ ≤ rank_rtol · λ_max`. The default `1e-12` is
///   about 4500 ε: above the eigensolver's rounding (a few ε·λ_max) yet only
///   `sqrt(1e-12) = 1e-6` in radius ratio, so a genuinely thin ellipsoid is not declared singular.
/// * `ν` counts as **orthogonal** to a collapsed axis `νᵢ` when `|νᵢᵀν| ≤ orthogonality`
///   (default `1e-8`, about √ε: the accuracy of a computed eigenvector).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    rank_rtol: f64,
    orthogonality: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            rank_rtol: 1e-12,
            orthogonality: 1e-8,
        }
    }
}

impl Tolerance {
    /// Custom tolerances. `rank_rtol` must lie in `[ε, 1)` (below ε the rank decision would be
    /// rounding noise and `r` could overflow), `orthogonality` in `[0, 1)`.
    pub fn new(rank_rtol: f64, orthogonality: f64) -> Result<Self> {
        if !(f64::EPSILON..1.0).contains(&rank_rtol) {
            return Err(ManipulabilityError::OutOfRange(
                "rank tolerance must be in [ε, 1)",
            ));
        }
        if !(0.0..1.0).contains(&orthogonality) {
            return Err(ManipulabilityError::OutOfRange(
                "orthogonality tolerance must be in [0, 1)",
            ));
        }
        Ok(Tolerance {
            rank_rtol,
            orthogonality,
        })
    }

    /// Relative eigenvalue threshold below which an axis is collapsed.
    pub fn rank_rtol(&self) -> f64 {
        self.rank_rtol
    }

    /// Cosine threshold below which a direction is orthogonal to a collapsed axis.
    pub fn orthogonality(&self) -> f64 {
        self.orthogonality
    }
}

/// The ellipsoid radius `r` and the pseudo-ellipsoid radius `l` along one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalRadii {
    /// Ellipsoid radius (eq. R); 0 when `ν` leans on a collapsed axis.
    pub r: f64,
    /// Pseudo-ellipsoid radius (eq. l) = `sqrt(νᵀΛν)`.
    pub l: f64,
}

/// A manipulability ellipsoid: principal radii `r₀ ≥ r₁ ≥ … ≥ 0` and orthonormal axes `νᵢ`
/// of the core matrix `Λ`, with the numerical rank decided by a [`Tolerance`].
///
/// Eigenvectors are only defined up to sign; each axis is oriented so that its
/// largest-magnitude component is positive, which makes results reproducible.
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipsoid {
    dim: usize,
    rank: usize,
    radii: [f64; MAX_DIM],
    /// `axes[i][..dim]` is the unit axis of `radii[i]`.
    axes: [[f64; MAX_DIM]; MAX_DIM],
    tolerance: Tolerance,
}

impl Ellipsoid {
    /// Velocity ellipsoid (Υ = I) of a Jacobian.
    pub fn velocity(jacobian: &DMatrix<f64>) -> Result<Self> {
        Self::from_jacobian(jacobian, &super::Weighting::Identity, Tolerance::default())
    }

    /// Ellipsoid of `Λ = J Υ Jᵀ` for any m×n Jacobian (1 ≤ m ≤ 6) and weighting.
    ///
    /// `J` and `Υ` are scaled to unit max-norm before forming `Λ`, so that neither overflow nor
    /// underflow in `Λ` changes the radii for any finite input.
    pub fn from_jacobian(
        jacobian: &DMatrix<f64>,
        weighting: &super::Weighting,
        tolerance: Tolerance,
    ) -> Result<Self> {
        let (m, n) = jacobian.shape();
        if m == 0 || n == 0 {
            return Err(ManipulabilityError::Empty { what: "Jacobian" });
        }
        check_dim(m)?;
        if !jacobian.iter().all(|v| v.is_finite()) {
            return Err(ManipulabilityError::NonFinite("Jacobian"));
        }
        weighting.check_columns(n)?;
        let j_scale = jacobian.amax();
        if j_scale == 0.0 {
            return Ok(Self::zero(m, tolerance));
        }
        let js = jacobian / j_scale;
        let (core, radius_scale) = match weighting {
            super::Weighting::Identity => (&js * js.transpose(), j_scale),
            super::Weighting::Matrix(upsilon) => {
                let u_scale = upsilon.amax();
                let core = &js * (upsilon / u_scale) * js.transpose();
                (core, j_scale * u_scale.sqrt())
            }
        };
        Self::from_scaled_core(m, &core, radius_scale, false, tolerance)
    }

    /// Ellipsoid of a given symmetric positive semi-definite core matrix `Λ`.
    pub fn from_core(core: &DMatrix<f64>, tolerance: Tolerance) -> Result<Self> {
        let (m, n) = core.shape();
        if m == 0 {
            return Err(ManipulabilityError::Empty {
                what: "core matrix",
            });
        }
        if m != n {
            return Err(ManipulabilityError::SizeMismatch {
                what: "core matrix",
                got_rows: m,
                got_cols: n,
                want_rows: m,
                want_cols: m,
            });
        }
        check_dim(m)?;
        if !core.iter().all(|v| v.is_finite()) {
            return Err(ManipulabilityError::NonFinite("core matrix"));
        }
        let scale = core.amax();
        if scale == 0.0 {
            return Ok(Self::zero(m, tolerance));
        }
        let cs = core / scale;
        if (&cs - cs.transpose()).amax() > 1e-10 {
            return Err(ManipulabilityError::NotSymmetric("core matrix"));
        }
        Self::from_scaled_core(m, &cs, scale.sqrt(), true, tolerance)
    }

    /// Fast path for the arm models: velocity ellipsoid of a 3×3 Jacobian, without allocation.
    pub fn from_jacobian3(jacobian: &Matrix3<f64>) -> Result<Self> {
        Self::from_static_jacobian(jacobian, Tolerance::default())
    }

    /// Velocity ellipsoid of a fixed-size m×n Jacobian, without allocation.
    #[allow(clippy::needless_range_loop)] // (a, b) index the symmetric core
    pub fn from_static_jacobian<const M: usize, const N: usize>(
        jacobian: &SMatrix<f64, M, N>,
        tolerance: Tolerance,
    ) -> Result<Self> {
        check_dim(M)?;
        if N == 0 {
            return Err(ManipulabilityError::Empty { what: "Jacobian" });
        }
        if !jacobian.iter().all(|v| v.is_finite()) {
            return Err(ManipulabilityError::NonFinite("Jacobian"));
        }
        let scale = jacobian.amax();
        if scale == 0.0 {
            return Ok(Self::zero(M, tolerance));
        }
        let js = jacobian / scale;
        let mut core: Square = [[0.0; MAX_DIM]; MAX_DIM];
        for a in 0..M {
            for b in a..M {
                let v = js.row(a).dot(&js.row(b));
                core[a][b] = v;
                core[b][a] = v;
            }
        }
        let (values, vectors) = symmetric_eigen(&mut core, M);
        Self::from_eigen(
            M,
            &values,
            |row, col| vectors[row][col],
            scale,
            false,
            tolerance,
        )
    }

    /// Decomposes a scaled core matrix given as a dynamic matrix (symmetrised on the way).
    fn from_scaled_core(
        dim: usize,
        core: &DMatrix<f64>,
        radius_scale: f64,
        user_core: bool,
        tolerance: Tolerance,
    ) -> Result<Self> {
        let mut a: Square = [[0.0; MAX_DIM]; MAX_DIM];
        for (i, row) in a.iter_mut().enumerate().take(dim) {
            for (j, x) in row.iter_mut().enumerate().take(dim) {
                *x = 0.5 * (core[(i, j)] + core[(j, i)]);
            }
        }
        let (values, vectors) = symmetric_eigen(&mut a, dim);
        Self::from_eigen(
            dim,
            &values,
            |row, col| vectors[row][col],
            radius_scale,
            user_core,
            tolerance,
        )
    }

    /// An ellipsoid from given principal axes (the columns of `axes`, orthonormal) and radii
    /// (≥ 0, any order). Used to build ellipsoids of known shape, e.g. in studies and tests.
    pub fn from_principal(
        axes: &DMatrix<f64>,
        radii: &[f64],
        tolerance: Tolerance,
    ) -> Result<Self> {
        let m = radii.len();
        check_dim(m)?;
        if axes.shape() != (m, m) {
            return Err(ManipulabilityError::SizeMismatch {
                what: "axes",
                got_rows: axes.nrows(),
                got_cols: axes.ncols(),
                want_rows: m,
                want_cols: m,
            });
        }
        if !axes.iter().chain(radii).all(|v| v.is_finite()) {
            return Err(ManipulabilityError::NonFinite("principal axes or radii"));
        }
        if radii.iter().any(|&r| r < 0.0) {
            return Err(ManipulabilityError::OutOfRange("radii must be ≥ 0"));
        }
        if (axes.transpose() * axes - DMatrix::identity(m, m)).amax() > 1e-9 {
            return Err(ManipulabilityError::OutOfRange("axes must be orthonormal"));
        }
        let scale = radii.iter().fold(0.0_f64, |a, &b| a.max(b));
        if scale == 0.0 {
            return Ok(Self::zero(m, tolerance));
        }
        let eigenvalues: Vec<f64> = radii.iter().map(|r| (r / scale).powi(2)).collect();
        Self::from_eigen(
            m,
            &eigenvalues,
            |row, col| axes[(row, col)],
            scale,
            false,
            tolerance,
        )
    }

    /// All radii zero (J = 0); axes are the coordinate axes.
    fn zero(dim: usize, tolerance: Tolerance) -> Self {
        let mut axes = [[0.0; MAX_DIM]; MAX_DIM];
        for (i, axis) in axes.iter_mut().enumerate().take(dim) {
            axis[i] = 1.0;
        }
        Ellipsoid {
            dim,
            rank: 0,
            radii: [0.0; MAX_DIM],
            axes,
            tolerance,
        }
    }

    /// Sorts an eigen-decomposition of the scaled core (`λ_true = radius_scale² · λ`), decides
    /// the rank and orients the axes.
    fn from_eigen(
        dim: usize,
        eigenvalues: &[f64],
        vector: impl Fn(usize, usize) -> f64,
        radius_scale: f64,
        user_core: bool,
        tolerance: Tolerance,
    ) -> Result<Self> {
        let mut order = [0usize, 1, 2, 3, 4, 5];
        let order = &mut order[..dim];
        order.sort_by(|&a, &b| eigenvalues[b].total_cmp(&eigenvalues[a]));
        let lambda_max = eigenvalues[order[0]].max(0.0);
        let mut out = Self::zero(dim, tolerance);
        let mut rank = 0;
        for (slot, &k) in order.iter().enumerate() {
            let lambda = eigenvalues[k];
            if !lambda.is_finite() {
                return Err(ManipulabilityError::OutOfRange("eigenvalue"));
            }
            if user_core && lambda < -NEGATIVE_EIGEN_RTOL * lambda_max {
                return Err(ManipulabilityError::NotPositiveSemidefinite(
                    lambda * radius_scale * radius_scale,
                ));
            }
            if lambda > tolerance.rank_rtol * lambda_max {
                let radius = radius_scale * lambda.sqrt();
                if !radius.is_finite() {
                    return Err(ManipulabilityError::OutOfRange("principal radius"));
                }
                out.radii[slot] = radius;
                rank += 1;
            }
            let axis = &mut out.axes[slot];
            let mut norm2 = 0.0;
            let mut biggest = 0.0_f64;
            for (row, a) in axis.iter_mut().enumerate().take(dim) {
                *a = vector(row, k);
                norm2 += *a * *a;
                if a.abs() > biggest.abs() {
                    biggest = *a;
                }
            }
            let inv = biggest.signum() / norm2.sqrt();
            axis[..dim].iter_mut().for_each(|a| *a *= inv);
        }
        out.rank = rank;
        Ok(out)
    }

    /// Task-space dimension m.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Numerical rank: the number of radii that are not collapsed.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// True when at least one axis is collapsed.
    pub fn is_singular(&self) -> bool {
        self.rank < self.dim
    }

    /// The tolerances this ellipsoid was built with.
    pub fn tolerance(&self) -> Tolerance {
        self.tolerance
    }

    /// Principal radii `rᵢ = sqrt(λᵢ)`, descending; collapsed radii are exactly 0.
    pub fn radii(&self) -> &[f64] {
        &self.radii[..self.dim]
    }

    /// Unit principal axis `νᵢ` of `radii()[i]`.
    pub fn axis(&self, i: usize) -> &[f64] {
        &self.axes[i][..self.dim]
    }

    /// Largest principal radius.
    pub fn largest_radius(&self) -> f64 {
        self.radii[0]
    }

    /// Smallest principal radius (0 when singular).
    pub fn smallest_radius(&self) -> f64 {
        self.radii[self.dim - 1]
    }

    /// The core matrix `Λ = Σ rᵢ² νᵢνᵢᵀ` rebuilt from the decomposition (m×m).
    pub fn core_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.dim, self.dim, |a, b| {
            (0..self.dim)
                .map(|i| self.radii[i] * self.radii[i] * self.axes[i][a] * self.axes[i][b])
                .sum()
        })
    }

    /// Yoshikawa's manipulability `w = sqrt(det Λ) = Π rᵢ` (= sqrt(det JJᵀ) for Υ = I).
    pub fn yoshikawa(&self) -> Result<f64> {
        let w: f64 = self.radii().iter().product();
        if w.is_finite() {
            Ok(w)
        } else {
            Err(ManipulabilityError::OutOfRange("Yoshikawa index"))
        }
    }

    /// Condition number `r_max / r_min`; `None` when singular (it is unbounded).
    pub fn condition_number(&self) -> Option<f64> {
        (!self.is_singular()).then(|| self.largest_radius() / self.smallest_radius())
    }

    /// Inverse condition number `r_min / r_max` ∈ [0, 1]; 0 when singular. Always finite.
    pub fn inverse_condition_number(&self) -> f64 {
        if self.is_singular() {
            0.0
        } else {
            self.smallest_radius() / self.largest_radius()
        }
    }

    /// The dual ellipsoid, core `Λ⁻¹`: radii `1/rᵢ` on the same axes (for Υ = I this is the
    /// force manipulability ellipsoid). Unbounded, hence an error, when singular.
    pub fn dual(&self) -> Result<Self> {
        if self.is_singular() {
            return Err(ManipulabilityError::Singular {
                rank: self.rank,
                dim: self.dim,
            });
        }
        let mut out = self.clone();
        for slot in 0..self.dim {
            let src = self.dim - 1 - slot;
            let radius = 1.0 / self.radii[src];
            if !radius.is_finite() {
                return Err(ManipulabilityError::OutOfRange("dual radius"));
            }
            out.radii[slot] = radius;
            out.axes[slot] = self.axes[src];
        }
        Ok(out)
    }

    /// Direction cosines `cos θᵢ = νᵢᵀν`, after validating `ν` (right size, finite, unit).
    /// They are renormalised to unit sum of squares, so bounds hold to rounding.
    pub fn cosines(&self, nu: &[f64]) -> Result<[f64; MAX_DIM]> {
        if nu.len() != self.dim {
            return Err(ManipulabilityError::SizeMismatch {
                what: "direction",
                got_rows: nu.len(),
                got_cols: 1,
                want_rows: self.dim,
                want_cols: 1,
            });
        }
        if !nu.iter().all(|v| v.is_finite()) {
            return Err(ManipulabilityError::NonFinite("direction"));
        }
        let norm = nu.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            return Err(ManipulabilityError::ZeroDirection);
        }
        if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
            return Err(ManipulabilityError::NotUnit(norm));
        }
        Ok(match self.dim {
            1 => self.unit_cosines::<1>(nu),
            2 => self.unit_cosines::<2>(nu),
            3 => self.unit_cosines::<3>(nu),
            4 => self.unit_cosines::<4>(nu),
            5 => self.unit_cosines::<5>(nu),
            _ => self.unit_cosines::<6>(nu),
        })
    }

    /// `νᵢᵀν` for all axes, scaled to unit sum of squares; size-specialised so the common
    /// 3-D case unrolls.
    fn unit_cosines<const N: usize>(&self, nu: &[f64]) -> [f64; MAX_DIM] {
        let mut c = [0.0; MAX_DIM];
        let mut sum2 = 0.0;
        for (ci, axis) in c.iter_mut().zip(&self.axes).take(N) {
            *ci = axis[..N].iter().zip(&nu[..N]).map(|(a, b)| a * b).sum();
            sum2 += *ci * *ci;
        }
        let inv = 1.0 / sum2.sqrt();
        c.iter_mut().take(N).for_each(|ci| *ci *= inv);
        c
    }

    /// Ellipsoid radius `r` along unit `ν` (eq. R), with the zero-radius rule: `r = 0` unless
    /// `ν` is orthogonal (see [`Tolerance`]) to every collapsed axis. Always finite.
    pub fn radius(&self, nu: &[f64]) -> Result<f64> {
        Ok(self.radius_from_cosines(&self.cosines(nu)?))
    }

    /// Pseudo-ellipsoid radius `l = sqrt(Σ rᵢ² (νᵢᵀν)²)` along unit `ν` (eq. l). Always finite.
    pub fn pseudo_radius(&self, nu: &[f64]) -> Result<f64> {
        Ok(self.pseudo_radius_from_cosines(&self.cosines(nu)?))
    }

    /// Both `r` and `l` along `ν`, sharing the direction cosines.
    pub fn radii_along(&self, nu: &[f64]) -> Result<DirectionalRadii> {
        let c = self.cosines(nu)?;
        Ok(DirectionalRadii {
            r: self.radius_from_cosines(&c),
            l: self.pseudo_radius_from_cosines(&c),
        })
    }

    /// `r` from unit direction cosines. Computed as `r_min / sqrt(Σ (cᵢ r_min/rᵢ)²)`: every term
    /// is ≤ 1 and, because `rᵢ/r_max ≥ sqrt(rank_rtol) ≥ sqrt(ε)`, the sum cannot underflow.
    pub(crate) fn radius_from_cosines(&self, c: &[f64; MAX_DIM]) -> f64 {
        let orth = self.tolerance.orthogonality;
        if self.rank == 0 || c[self.rank..self.dim].iter().any(|ci| ci.abs() > orth) {
            return 0.0;
        }
        let r_min = self.radii[self.rank - 1];
        let sum: f64 = (0..self.rank)
            .map(|i| {
                let t = c[i] * (r_min / self.radii[i]);
                t * t
            })
            .sum();
        r_min / sum.sqrt()
    }

    /// `l` from unit direction cosines, as `r_max · sqrt(Σ (cᵢ rᵢ/r_max)²)` (no overflow).
    pub(crate) fn pseudo_radius_from_cosines(&self, c: &[f64; MAX_DIM]) -> f64 {
        let r_max = self.radii[0];
        if r_max == 0.0 {
            return 0.0;
        }
        let sum: f64 = (0..self.dim)
            .map(|i| {
                let t = c[i] * (self.radii[i] / r_max);
                t * t
            })
            .sum();
        r_max * sum.sqrt()
    }
}

fn check_dim(m: usize) -> Result<()> {
    if (1..=MAX_DIM).contains(&m) {
        Ok(())
    } else {
        Err(ManipulabilityError::UnsupportedDimension(m))
    }
}
