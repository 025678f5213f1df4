//! The manipulability ellipsoid and the pseudo-ellipsoid of Shahriari et al. (IROS 2024).
//!
//! Pure math, no I/O. For a Jacobian `J` (m×n, 1 ≤ m ≤ 6) and a weighting `Υ` (n×n) the core
//! matrix is `Λ = J Υ Jᵀ` (paper eq. "core"). Its eigenpairs `(λᵢ, νᵢ)` give the principal radii
//! `rᵢ = sqrt(λᵢ)`; along a unit direction `ν`:
//!
//! * the ellipsoid radius `r = 1/sqrt(Σ_{rᵢ≠0} (νᵢᵀν)²/rᵢ²)` (eq. "R"), which is 0 when `ν` has a
//!   component along a collapsed axis;
//! * the pseudo-ellipsoid radius `l = sqrt(Σ rᵢ² (νᵢᵀν)²) = sqrt(νᵀΛν)` (eq. "l"), bounded by
//!   `r_min ≤ l ≤ r_max` and equal to `1 / (force-ellipsoid radius along ν)`.
//!
//! Design:
//! * [`Ellipsoid`] stores the sorted radii and axes in fixed-capacity storage (m ≤ 6), so the hot
//!   path (3×3 arm Jacobians, see [`Ellipsoid::from_jacobian3`]) never allocates.
//! * Rank is decided once, at construction, with an explicit [`Tolerance`]; `r` and `l` are then
//!   computed in a scaled form that cannot overflow, underflow to 0/0, or return NaN/∞.
//! * Every input is validated; bad input is a [`ManipulabilityError`], never a panic.

pub(crate) mod ellipsoid;
mod error;
mod jacobi;
mod mesh;
mod sensitivity;
mod weighting;

pub use ellipsoid::{DirectionalRadii, Ellipsoid, Tolerance, MAX_DIM, UNIT_NORM_TOLERANCE};
pub use error::ManipulabilityError;
pub use mesh::{unit_sphere, TriangleMesh};
pub use sensitivity::{paper_sensitivity, Sensitivity};
pub use weighting::Weighting;

/// Result alias for this module.
pub type Result<T> = std::result::Result<T, ManipulabilityError>;
