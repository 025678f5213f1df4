//! `simulate chain`: the paper's metrics for any chain at given configurations, so a robot arm
//! (the shipped Franka Panda, a user's URDF) is assessed with the same numbers as the human arm.
//!
//! Per configuration: the end frame, the position rows of the geometric Jacobian (and the full
//! twist Jacobian on request), the ellipsoid of `Λ = J Υ Jᵀ` (Υ = I, or `M⁻¹(q)` for chains
//! with inertial data), and along every direction r, l, δr = d/r, δl = d/l. Directions are in
//! the chain's base frame; clock hours use the conventions' formula with the base's x forward
//! and y left. `--force` adds the dual (force) ellipsoid, core `Λ⁻¹`, whose radius along ν is
//! `1/l` and whose pseudo-ellipsoid radius is `1/r` of the chosen ellipsoid.

use nalgebra::DMatrix;
use serde::Serialize;

use crate::assess::{joint_motion, Direction};
use crate::kinematics::chain::{Chain, ChainError};
use crate::manipulability::{Ellipsoid, ManipulabilityError, Tolerance, Weighting};

/// Which core matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CoreWeighting {
    /// Υ = I (Yoshikawa's velocity ellipsoid; r, l in m/rad).
    Velocity,
    /// Υ = M⁻¹(q), the mobility tensor (r, l in m/s per N·s).
    Mobility,
}

/// A failure of the study.
#[derive(Debug, thiserror::Error)]
pub enum ChainStudyError {
    /// The chain rejected the configuration.
    #[error(transparent)]
    Chain(#[from] ChainError),
    /// The ellipsoid math rejected its input.
    #[error(transparent)]
    Math(#[from] ManipulabilityError),
    /// The displacement is not a positive finite number.
    #[error("invalid hand displacement {0} m")]
    Displacement(f64),
}

/// One chain's metrics at one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChainAssessment {
    /// Joint values (rad), as given.
    pub q: Vec<f64>,
    /// Joints outside their limits (names).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub outside_limits: Vec<String>,
    /// End point in the base frame (m).
    pub position: [f64; 3],
    /// End frame orientation in the base frame, row-major.
    pub rotation: [[f64; 3]; 3],
    /// Position rows of the geometric Jacobian (3 rows × dof).
    pub jacobian: Vec<Vec<f64>>,
    /// Full geometric Jacobian (linear rows, then angular), when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub twist_jacobian: Option<Vec<Vec<f64>>>,
    /// Joint-space inertia `M(q)` (kg m²), with the mobility weighting.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_matrix: Option<Vec<Vec<f64>>>,
    /// `sqrt(det Λ)`: Yoshikawa's measure for the velocity weighting.
    pub yoshikawa: f64,
    /// Principal radii, descending.
    pub radii: [f64; 3],
    /// Unit principal axes in the base frame, same order.
    pub axes: [[f64; 3]; 3],
    /// Per direction.
    pub directions: Vec<ChainDirection>,
    /// The dual (force) ellipsoid, core `Λ⁻¹`, when asked for and `Λ` is not singular.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force: Option<ForceEllipsoid>,
}

/// The force ellipsoid: the dual of the chosen core matrix (radii `1/rᵢ` on the same axes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceEllipsoid {
    /// Principal radii, descending (N per N·m for the velocity weighting).
    pub radii: [f64; 3],
    /// Unit principal axes, same order.
    pub axes: [[f64; 3]; 3],
    /// Per direction: the force ellipsoid's radius (`1/l` of the chosen ellipsoid) and its
    /// pseudo-ellipsoid radius (`1/r`).
    pub directions: Vec<ForceDirection>,
}

/// The force ellipsoid along one direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceDirection {
    /// The direction's label.
    pub label: String,
    /// Radius along the direction.
    pub r: f64,
    /// Pseudo-ellipsoid radius along the direction.
    pub l: f64,
}

/// r, l, δr, δl along one direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChainDirection {
    /// `h3`, `v0`…
    pub label: String,
    /// Unit vector in the base frame.
    pub vector: [f64; 3],
    /// Ellipsoid radius.
    pub r: f64,
    /// Pseudo-ellipsoid radius.
    pub l: f64,
    /// `d / r`; `None` when r = 0.
    pub delta_r: Option<f64>,
    /// `d / l`; `None` when l = 0.
    pub delta_l: Option<f64>,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|r| m.row(r).iter().copied().collect())
        .collect()
}

/// The metrics of `chain` at `q` along `directions` (their `vector_a` read in the base frame).
pub fn assess_chain(
    chain: &Chain,
    q: &[f64],
    directions: &[Direction],
    weighting: CoreWeighting,
    displacement: f64,
    twist: bool,
    force: bool,
) -> Result<ChainAssessment, ChainStudyError> {
    if !(displacement.is_finite() && displacement > 0.0) {
        return Err(ChainStudyError::Displacement(displacement));
    }
    let state = chain.state(q)?;
    let j = state.position_jacobian_dyn();
    let (weights, mass_matrix) = match weighting {
        CoreWeighting::Velocity => (Weighting::Identity, None),
        CoreWeighting::Mobility => {
            let m = chain.mass_matrix(&state)?.to_dmatrix();
            let w = Weighting::mobility(&m).map_err(|_| ChainError::SingularInertia {
                chain: chain.name.clone(),
                joint: first_massless_joint(chain, &m),
            })?;
            (w, Some(rows(&m)))
        }
    };
    let ellipsoid = Ellipsoid::from_jacobian(&j, &weights, Tolerance::default())?;
    let mut out_dirs = Vec::with_capacity(directions.len());
    for d in directions {
        let rl = ellipsoid.radii_along(&d.vector_a)?;
        out_dirs.push(ChainDirection {
            label: d.label.clone(),
            vector: d.vector_a,
            r: rl.r,
            l: rl.l,
            delta_r: joint_motion(displacement, rl.r),
            delta_l: joint_motion(displacement, rl.l),
        });
    }
    let end = state.end();
    let rot = end.rotation.to_rotation_matrix();
    // The dual exists unless Λ is singular; it is only formed when asked for.
    let force = match force.then(|| ellipsoid.dual()) {
        Some(Ok(dual)) => {
            let mut dirs = Vec::with_capacity(directions.len());
            for d in directions {
                let rl = dual.radii_along(&d.vector_a)?;
                dirs.push(ForceDirection {
                    label: d.label.clone(),
                    r: rl.r,
                    l: rl.l,
                });
            }
            Some(ForceEllipsoid {
                radii: radii3(&dual),
                axes: axes3(&dual),
                directions: dirs,
            })
        }
        _ => None,
    };
    let outside_limits = chain
        .joints
        .iter()
        .zip(q)
        .filter(|(jt, v)| jt.limits.is_some_and(|(lo, hi)| **v < lo || **v > hi))
        .map(|(jt, _)| jt.name.clone())
        .collect();
    Ok(ChainAssessment {
        q: q.to_vec(),
        outside_limits,
        position: end.translation.vector.into(),
        rotation: std::array::from_fn(|r| std::array::from_fn(|c| rot[(r, c)])),
        jacobian: rows(&j),
        twist_jacobian: if twist {
            Some(rows(&chain.twist_jacobian(q)?))
        } else {
            None
        },
        mass_matrix,
        yoshikawa: ellipsoid.yoshikawa()?,
        radii: radii3(&ellipsoid),
        axes: axes3(&ellipsoid),
        directions: out_dirs,
        force,
    })
}

/// The principal radii of a 3-D ellipsoid, descending.
fn radii3(e: &Ellipsoid) -> [f64; 3] {
    let r = e.radii();
    [r[0], r[1], r[2]]
}

/// Its unit principal axes, in the radii's order.
fn axes3(e: &Ellipsoid) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| {
        let a = e.axis(i);
        [a[0], a[1], a[2]]
    })
}

/// The first joint whose diagonal of `M` vanishes (for the error message).
fn first_massless_joint(chain: &Chain, m: &DMatrix<f64>) -> String {
    let scale = m.amax().max(f64::MIN_POSITIVE);
    (0..m.nrows())
        .find(|&i| m[(i, i)] <= 1e-12 * scale)
        .map_or_else(
            || "(a combination of joints)".to_string(),
            |i| chain.joints[i].name.clone(),
        )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::chain::builtin::builtin;

    #[test]
    fn the_force_ellipsoid_is_the_inverse_core_and_swaps_r_and_l() {
        let chain = builtin("panda").unwrap().chain().unwrap();
        let q = [0.1, -0.4, 0.2, -2.0, 0.3, 1.8, 0.5];
        let dirs = [
            Direction::hour(4.0),
            Direction::vector(0, [0.2, 0.5, 0.8]).unwrap(),
        ];
        let a = assess_chain(&chain, &q, &dirs, CoreWeighting::Velocity, 0.1, false, true).unwrap();
        let f = a.force.as_ref().unwrap();
        // Λ⁻¹ from the Jacobian, independently: its radii are 1/sqrt(eig(J Jᵀ)).
        let j = chain.position_jacobian(&q).unwrap();
        let core = &j * j.transpose();
        let inv = core.try_inverse().unwrap();
        let mut want: Vec<f64> = inv
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .map(|e| e.sqrt())
            .collect();
        want.sort_by(|x, y| y.partial_cmp(x).unwrap());
        for (got, want) in f.radii.iter().zip(&want) {
            assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
        }
        for (d, fd) in a.directions.iter().zip(&f.directions) {
            assert!((fd.r - 1.0 / d.l).abs() < 1e-9 * fd.r);
            assert!((fd.l - 1.0 / d.r).abs() < 1e-9 * fd.l);
        }
        let none = assess_chain(
            &chain,
            &q,
            &dirs,
            CoreWeighting::Velocity,
            0.1,
            false,
            false,
        )
        .unwrap();
        assert!(none.force.is_none());
    }
}
