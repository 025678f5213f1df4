//! Typed errors of the manipulability math.

use thiserror::Error;

/// Everything that can be wrong with the input of the manipulability math.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ManipulabilityError {
    /// The task-space dimension m must be 1..=6.
    #[error("task-space dimension {0} is not supported (1 ≤ m ≤ 6)")]
    UnsupportedDimension(usize),
    /// A matrix has no columns or rows.
    #[error("{what} is empty")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// Sizes of two inputs do not fit together.
    #[error("size mismatch: {what} is {got_rows}×{got_cols}, expected {want_rows}×{want_cols}")]
    SizeMismatch {
        /// Which input.
        what: &'static str,
        /// Rows given.
        got_rows: usize,
        /// Columns given.
        got_cols: usize,
        /// Rows expected.
        want_rows: usize,
        /// Columns expected.
        want_cols: usize,
    },
    /// An input holds NaN or ±∞.
    #[error("{0} contains a non-finite value")]
    NonFinite(&'static str),
    /// A weighting or core matrix is not symmetric.
    #[error("{0} is not symmetric")]
    NotSymmetric(&'static str),
    /// A weighting (or mass) matrix is not positive definite.
    #[error("{0} is not symmetric positive definite")]
    NotPositiveDefinite(&'static str),
    /// A core matrix has a clearly negative eigenvalue.
    #[error("core matrix is not positive semi-definite (eigenvalue {0:e})")]
    NotPositiveSemidefinite(f64),
    /// A direction has zero length.
    #[error("direction is the zero vector")]
    ZeroDirection,
    /// A direction is not of unit length.
    #[error("direction is not a unit vector (norm {0})")]
    NotUnit(f64),
    /// The result is not representable in f64 (inputs near the overflow range).
    #[error("result out of the range of f64: {0}")]
    OutOfRange(&'static str),
    /// The dual (force) ellipsoid of a singular ellipsoid is unbounded.
    #[error("the ellipsoid is singular (rank {rank} < {dim}); its dual is unbounded")]
    Singular {
        /// Numerical rank.
        rank: usize,
        /// Dimension.
        dim: usize,
    },
    /// A mesh needs a resolution of at least 3 and a 3-D ellipsoid.
    #[error("mesh: {0}")]
    Mesh(&'static str),
}
