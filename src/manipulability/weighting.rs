//! The weighting Υ of the core matrix `Λ = J Υ Jᵀ`.

use nalgebra::DMatrix;

use super::{ManipulabilityError, Result};

/// Relative tolerance for the symmetry check of user-given matrices.
const SYMMETRY_RTOL: f64 = 1e-10;

/// Which ellipsoid the core matrix describes.
#[derive(Debug, Clone, PartialEq)]
pub enum Weighting {
    /// Υ = I: Yoshikawa's velocity manipulability ellipsoid.
    Identity,
    /// Υ = M⁻¹ (mobility tensor) or any other symmetric positive-definite n×n matrix,
    /// already validated.
    Matrix(DMatrix<f64>),
}

impl Weighting {
    /// Υ = M⁻¹ for a mass matrix `M` (Hogan's mobility tensor). `M` must be SPD.
    pub fn mobility(mass: &DMatrix<f64>) -> Result<Self> {
        check_spd(mass, "mass matrix")?;
        let inverse = mass
            .clone()
            .cholesky()
            .ok_or(ManipulabilityError::NotPositiveDefinite("mass matrix"))?
            .inverse();
        // Re-symmetrise: the inverse is symmetric up to rounding.
        let inverse = (&inverse + inverse.transpose()) * 0.5;
        if !inverse.iter().all(|v| v.is_finite()) {
            return Err(ManipulabilityError::OutOfRange("inverse mass matrix"));
        }
        Ok(Weighting::Matrix(inverse))
    }

    /// Any symmetric positive-definite Υ.
    pub fn spd(upsilon: DMatrix<f64>) -> Result<Self> {
        check_spd(&upsilon, "weighting matrix")?;
        Ok(Weighting::Matrix(upsilon))
    }

    /// Checks that this weighting fits a Jacobian with `n` columns.
    pub(crate) fn check_columns(&self, n: usize) -> Result<()> {
        match self {
            Weighting::Identity => Ok(()),
            Weighting::Matrix(m) if m.nrows() == n && m.ncols() == n => Ok(()),
            Weighting::Matrix(m) => Err(ManipulabilityError::SizeMismatch {
                what: "weighting matrix",
                got_rows: m.nrows(),
                got_cols: m.ncols(),
                want_rows: n,
                want_cols: n,
            }),
        }
    }
}

/// Square, finite, symmetric and Cholesky-factorisable.
fn check_spd(m: &DMatrix<f64>, what: &'static str) -> Result<()> {
    if m.is_empty() {
        return Err(ManipulabilityError::Empty { what });
    }
    if m.nrows() != m.ncols() {
        return Err(ManipulabilityError::SizeMismatch {
            what,
            got_rows: m.nrows(),
            got_cols: m.ncols(),
            want_rows: m.nrows(),
            want_cols: m.nrows(),
        });
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(ManipulabilityError::NonFinite(what));
    }
    let scale = m.amax();
    if (m - m.transpose()).amax() > SYMMETRY_RTOL * scale {
        return Err(ManipulabilityError::NotSymmetric(what));
    }
    if scale == 0.0 || m.clone().cholesky().is_none() {
        return Err(ManipulabilityError::NotPositiveDefinite(what));
    }
    Ok(())
}
