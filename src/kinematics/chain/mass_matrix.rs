//! The joint-space inertia `M(q)` of a chain, by the composite-rigid-body algorithm.
//!
//! `M` is the matrix of the kinetic energy `T = ½ q̇ᵀ M q̇`. Walking from the end towards the
//! base, the bodies moved by joint k (those on joints ≥ k) are lumped into one composite
//! (mass m, first moment h = Σ mᵢcᵢ, rotational inertia J about the base origin). Joint i's unit
//! motion is the twist `Sᵢ = (ω = aᵢ, v₀ = pᵢ × aᵢ)` (v₀: velocity of the body point at the base
//! origin); for i ≤ k the entry is the composite's kinetic-energy form
//!
//! ```text
//! M_ik = m v₀ᵢ·v₀ₖ + v₀ᵢ·(ωₖ × h) + v₀ₖ·(ωᵢ × h) + ωᵢᵀ J ωₖ
//! ```
//!
//! (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 6, in base coordinates). A joint
//! held fixed (the reduced arm model's q3) removes its row and column: the submatrix is the
//! inertia of the remaining joints.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::{Chain, ChainError, ChainState, MAX_JOINTS};

/// `M(q)` in fixed-capacity storage: `m[i][k]` for i, k < `dof`.
#[derive(Debug, Clone, Copy)]
pub struct MassMatrix {
    n: usize,
    m: [[f64; MAX_JOINTS]; MAX_JOINTS],
}

impl MassMatrix {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// Entry (i, k).
    pub fn get(&self, i: usize, k: usize) -> f64 {
        self.m[i][k]
    }

    /// As a dynamic matrix.
    pub fn to_dmatrix(&self) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(self.n, self.n, |i, k| self.m[i][k])
    }

    /// The submatrix of the joints in `keep` (indices into the chain), fixed size. `None` when
    /// `keep` has not `N` entries or names a joint the chain lacks.
    pub fn select<const N: usize>(&self, keep: &[usize; N]) -> Option<SMatrix<f64, N, N>> {
        if keep.iter().any(|&i| i >= self.n) {
            return None;
        }
        Some(SMatrix::from_fn(|r, c| self.m[keep[r]][keep[c]]))
    }
}

impl Chain {
    /// `M(q)` at the geometry `state` (from [`Chain::state`] at the same q). Errors when the
    /// chain carries no mass at all.
    pub fn mass_matrix(&self, state: &ChainState) -> Result<MassMatrix, ChainError> {
        if !self.has_inertia() {
            return Err(ChainError::NoInertia(self.name.clone()));
        }
        let n = state.dof();
        let mut out = MassMatrix {
            n,
            m: [[0.0; MAX_JOINTS]; MAX_JOINTS],
        };
        let (mut mass, mut h, mut jo) = (0.0, Vector3::zeros(), Matrix3::zeros());
        for k in (0..n).rev() {
            let frame = state.frame(k);
            let rot = frame.rotation.to_rotation_matrix();
            for b in &self.joints[k].bodies {
                let c = frame * nalgebra::Point3::from(b.com);
                let c = c.coords;
                let ic = rot.matrix() * b.inertia * rot.matrix().transpose();
                mass += b.mass;
                h += c * b.mass;
                jo += ic + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * b.mass;
            }
            let (wk, vk) = unit_twist(state, k);
            let jwk = jo * wk;
            let hk = wk.cross(&h);
            for i in 0..=k {
                let (wi, vi) = unit_twist(state, i);
                let v = mass * vi.dot(&vk) + vi.dot(&hk) + vk.dot(&wi.cross(&h)) + wi.dot(&jwk);
                out.m[i][k] = v;
                out.m[k][i] = v;
            }
        }
        Ok(out)
    }
}

/// Joint i's unit twist in base coordinates: angular velocity and the velocity of the point at
/// the base origin.
fn unit_twist(state: &ChainState, i: usize) -> (Vector3<f64>, Vector3<f64>) {
    let a = state.axis(i);
    (a, state.pivot(i).cross(&a))
}
