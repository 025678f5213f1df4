//! The mobility tensor: the paper's core matrix with `Υ = M⁻¹(q)` (Hogan), beside the velocity
//! ellipsoid (`Υ = I`) every assessment has.
//!
//! `M(q)` is the joint-space inertia of the shipped 4-DoF arm description
//! (`models/chains/arm4_*.toml`) bound to the frame's segment lengths and the subject's de Leva
//! segments ([`crate::kinematics::anthropometry`]); the reduced model's locked q3 drops its row
//! and column. With the Cholesky factor `M = L Lᵀ`, `Λ = J M⁻¹ Jᵀ = J' J'ᵀ` for
//! `J' = J L⁻ᵀ`, so the mobility ellipsoid is the velocity ellipsoid of `J'` and takes the same
//! allocation-free path.
//!
//! Units and meaning: `Λ` maps an impulse at the hand to the hand velocity it causes, so r and
//! l are in m/s per N·s. For a hand velocity of `d` (m/s) along ν, `d / r` is the smallest
//! inertia-weighted joint speed `sqrt(q̇ᵀ M q̇)` (√kg·m/s, i.e. `sqrt(2 T)` for the kinetic
//! energy T) that produces it — the mobility counterpart of δr — and `d / l` its
//! pseudo-ellipsoid estimate.

use nalgebra::{SMatrix, Vector3};
use serde::Serialize;

use super::{joint_motion, AssessError};
use crate::kinematics::anthropometry::{Segment, Subject};
use crate::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
use crate::kinematics::chain::Chain;
use crate::kinematics::{ArmAngles, ArmModel, ArmModelKind};
use crate::manipulability::{Ellipsoid, Tolerance};

/// The mobility ellipsoid of one arm in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MobilityAssessment {
    /// Principal radii, descending (m/s per N·s).
    pub radii: [f64; 3],
    /// `sqrt(det Λ)`.
    pub determinant_root: f64,
    /// Per direction, in the session's order.
    pub directions: Vec<MobilityDirection>,
}

/// r, l and their joint-motion counterparts along one direction, mobility weighting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MobilityDirection {
    /// The direction's label.
    pub label: String,
    /// Ellipsoid radius (m/s per N·s).
    pub r: f64,
    /// Pseudo-ellipsoid radius (m/s per N·s).
    pub l: f64,
    /// `d / r` (√kg·m/s): the least `sqrt(q̇ᵀ M q̇)` for the hand speed d; `None` when r = 0.
    pub delta_r: Option<f64>,
    /// `d / l`; `None` when l = 0.
    pub delta_l: Option<f64>,
}

/// `J' = J L⁻ᵀ` with `M = L Lᵀ`, so that `J' J'ᵀ = J M⁻¹ Jᵀ`. `None` when `M` is not
/// positive definite.
pub fn mobility_jacobian<const N: usize>(
    j: &SMatrix<f64, 3, N>,
    m: &SMatrix<f64, N, N>,
) -> Option<SMatrix<f64, 3, N>> {
    let chol = m.cholesky()?;
    // L X = Jᵀ  ⇒  X = L⁻¹ Jᵀ = J'ᵀ.
    let x = chol.l_dirty().solve_lower_triangular(&j.transpose())?;
    Some(x.transpose())
}

/// The mobility ellipsoid of any chain with `N` joints at `q`, fixed size, no allocation: the
/// hot path of a 7-DoF arm assessment (`benches/manipulability.rs`).
pub fn chain_mobility_ellipsoid<const N: usize>(
    chain: &Chain,
    q: &[f64; N],
) -> Result<Ellipsoid, AssessError> {
    let state = chain
        .state(q)
        .map_err(|e| AssessError::Inertia(e.to_string()))?;
    let j = state
        .position_jacobian::<N>()
        .ok_or_else(|| AssessError::Inertia(format!("the chain has not {N} joints")))?;
    let m = chain
        .mass_matrix(&state)
        .map_err(|e| AssessError::Inertia(e.to_string()))?;
    let keep: [usize; N] = std::array::from_fn(|i| i);
    let m = m.select(&keep).expect("N joints");
    let jw = mobility_jacobian(&j, &m)
        .ok_or_else(|| AssessError::Inertia("the joint-space inertia is singular".into()))?;
    Ok(Ellipsoid::from_static_jacobian(&jw, Tolerance::default())?)
}

/// Hand length for the arm's hand mass: from the stature when known, else de Leva's mean.
fn arm_lengths(arm: &ArmModel, subject: &Subject) -> ArmLengths {
    ArmLengths {
        upper_arm: arm.upper,
        forearm: arm.fore,
        hand: subject.segment_length(Segment::Hand),
    }
}

/// The mobility ellipsoid at `q` (q3 = 0 for the reduced model), along `directions_b` (unit,
/// in B) with labels.
pub(crate) fn assess_mobility(
    arm: &ArmModel,
    kind: ArmModelKind,
    q: &[f64; 4],
    angles: &ArmAngles,
    subject: &Subject,
    directions_b: &[(String, Vector3<f64>)],
    displacement: f64,
) -> Result<MobilityAssessment, AssessError> {
    let inertia = |e: crate::kinematics::chain::ChainError| AssessError::Inertia(e.to_string());
    let not_spd = || AssessError::Inertia("the arm's joint-space inertia is singular".into());
    let ellipsoid = match kind {
        ArmModelKind::Arm7 => {
            // The 7-DoF arm carries the hand on its own joints, with the session's hand length.
            let lengths = ArmLengths {
                upper_arm: arm.upper,
                forearm: arm.fore,
                hand: arm.hand,
            };
            let chain =
                human_arm(HumanArm::Seven, arm.side, lengths, Some(*subject)).map_err(inertia)?;
            chain_mobility_ellipsoid(&chain, &super::arm7::joint_angles(angles))?
        }
        ArmModelKind::Reduced | ArmModelKind::Full => {
            let chain = human_arm(
                HumanArm::Four,
                arm.side,
                arm_lengths(arm, subject),
                Some(*subject),
            )
            .map_err(inertia)?;
            let state = chain.state(q).map_err(inertia)?;
            let m = chain.mass_matrix(&state).map_err(inertia)?;
            let j4 = state
                .position_jacobian::<4>()
                .ok_or_else(|| AssessError::Inertia("the 4-DoF arm has not 4 joints".into()))?;
            if kind == ArmModelKind::Reduced {
                let keep = [0, 1, 3];
                let j = SMatrix::<f64, 3, 3>::from_fn(|r, c| j4[(r, keep[c])]);
                let m3 = m.select(&keep).ok_or_else(not_spd)?;
                let jw = mobility_jacobian(&j, &m3).ok_or_else(not_spd)?;
                Ellipsoid::from_static_jacobian(&jw, Tolerance::default())?
            } else {
                let m4 = m.select(&[0, 1, 2, 3]).ok_or_else(not_spd)?;
                let jw = mobility_jacobian(&j4, &m4).ok_or_else(not_spd)?;
                Ellipsoid::from_static_jacobian(&jw, Tolerance::default())?
            }
        }
    };
    along(&ellipsoid, directions_b, displacement)
}

/// r, l, d/r, d/l of the mobility ellipsoid along every direction.
fn along(
    ellipsoid: &Ellipsoid,
    directions_b: &[(String, Vector3<f64>)],
    displacement: f64,
) -> Result<MobilityAssessment, AssessError> {
    let mut directions = Vec::with_capacity(directions_b.len());
    for (label, nu) in directions_b {
        let rl = ellipsoid.radii_along(nu.as_slice())?;
        directions.push(MobilityDirection {
            label: label.clone(),
            r: rl.r,
            l: rl.l,
            delta_r: joint_motion(displacement, rl.r),
            delta_l: joint_motion(displacement, rl.l),
        });
    }
    let radii = ellipsoid.radii();
    Ok(MobilityAssessment {
        radii: [radii[0], radii[1], radii[2]],
        determinant_root: ellipsoid.yoshikawa()?,
        directions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::anthropometry::Sex;
    use crate::kinematics::Side;
    use crate::manipulability::Weighting;
    use nalgebra::DMatrix;

    /// The 7-DoF arm's mobility ellipsoid is the general weighted ellipsoid of its 3×7
    /// Jacobian with the 7×7 `M⁻¹`, and heavier subjects shrink it as 1/sqrt(mass).
    #[test]
    fn arm7_mobility_equals_the_general_weighted_ellipsoid() {
        let subject = Subject::new(Some(65.0), Some(1.7), Sex::Female).unwrap();
        let arm = ArmModel {
            side: Side::Right,
            upper: 0.29,
            fore: 0.25,
            hand: 0.075,
        };
        let wrist = crate::kinematics::wrist::WristAngles {
            q: [0.3, -0.2, 0.1],
            undefined: [false; 3],
            hold: None,
        };
        let a = ArmAngles {
            wrist: Some(wrist),
            ..angles([0.5, 0.7, 0.2, 1.1])
        };
        let nu = Vector3::new(-0.6, 0.3, 0.2).normalize();
        let got = assess_mobility(
            &arm,
            ArmModelKind::Arm7,
            &a.q,
            &a,
            &subject,
            &[("v0".into(), nu)],
            0.1,
        )
        .unwrap();
        let lengths = ArmLengths {
            upper_arm: 0.29,
            forearm: 0.25,
            hand: 0.075,
        };
        let chain = human_arm(HumanArm::Seven, Side::Right, lengths, Some(subject)).unwrap();
        let q = [0.5, 0.7, 0.2, 1.1, 0.3, -0.2, 0.1];
        let state = chain.state(&q).unwrap();
        let m = chain.mass_matrix(&state).unwrap().to_dmatrix();
        let j = chain.position_jacobian(&q).unwrap();
        let e =
            Ellipsoid::from_jacobian(&j, &Weighting::mobility(&m).unwrap(), Tolerance::default())
                .unwrap();
        let rl = e.radii_along(nu.as_slice()).unwrap();
        assert!((got.directions[0].r - rl.r).abs() < 1e-12 * rl.r);
        assert!((got.directions[0].l - rl.l).abs() < 1e-12 * rl.l);
    }

    #[test]
    fn weighted_jacobian_gives_the_core_j_minv_jt() {
        let j = SMatrix::<f64, 3, 4>::from_fn(|r, c| ((r * 5 + c * 3) % 7) as f64 * 0.1 - 0.2);
        let a = SMatrix::<f64, 4, 4>::from_fn(|r, c| ((r * 3 + c * 7) % 5) as f64 * 0.2 + 0.1);
        let m = a * a.transpose() + SMatrix::<f64, 4, 4>::identity() * 0.3;
        let jw = mobility_jacobian(&j, &m).unwrap();
        let want = j * m.try_inverse().unwrap() * j.transpose();
        assert!((jw * jw.transpose() - want).amax() < 1e-13);
        let bad = SMatrix::<f64, 4, 4>::zeros();
        assert!(mobility_jacobian(&j, &bad).is_none());
    }

    fn angles(q: [f64; 4]) -> ArmAngles {
        ArmAngles {
            q,
            q1_undefined: false,
            q3_undefined: false,
            wrist: None,
        }
    }

    #[test]
    fn arm_mobility_equals_the_general_weighted_ellipsoid() {
        let subject = Subject::new(Some(72.0), Some(1.75), Sex::Male).unwrap();
        let arm = ArmModel {
            side: Side::Left,
            upper: 0.3,
            fore: 0.27,
            hand: 0.08,
        };
        let q = [0.4, 0.9, 0.0, 1.3];
        let nu = Vector3::new(0.3, -0.8, 0.2).normalize();
        let got = assess_mobility(
            &arm,
            ArmModelKind::Reduced,
            &q,
            &angles(q),
            &subject,
            &[("v0".into(), nu)],
            0.1,
        )
        .unwrap();
        // Independent route: the dynamic Weighting::mobility on the 3×3 submatrix.
        let chain = human_arm(
            HumanArm::Four,
            Side::Left,
            arm_lengths(&arm, &subject),
            Some(subject),
        )
        .unwrap();
        let state = chain.state(&q).unwrap();
        let m = chain.mass_matrix(&state).unwrap().to_dmatrix();
        let keep = [0, 1, 3];
        let m3 = DMatrix::from_fn(3, 3, |r, c| m[(keep[r], keep[c])]);
        let j = DMatrix::from_fn(3, 3, |r, c| arm.jacobian_reduced(q[0], q[1], q[3])[(r, c)]);
        let e =
            Ellipsoid::from_jacobian(&j, &Weighting::mobility(&m3).unwrap(), Tolerance::default())
                .unwrap();
        let rl = e.radii_along(nu.as_slice()).unwrap();
        let d = &got.directions[0];
        assert!((d.r - rl.r).abs() < 1e-12 * rl.r, "{} vs {}", d.r, rl.r);
        assert!((d.l - rl.l).abs() < 1e-12 * rl.l);
        assert!((d.delta_r.unwrap() - 0.1 / rl.r).abs() < 1e-12);
        // The energy reading: d/r is the least M-norm of q̇ with J q̇ = d ν.
        let minv = m3.clone().try_inverse().unwrap();
        let lam = &j * &minv * j.transpose();
        let x = nalgebra::DVector::from_column_slice((nu * 0.1).as_slice());
        let qd = &minv * j.transpose() * lam.clone().try_inverse().unwrap() * &x;
        let mnorm = (qd.transpose() * &m3 * &qd)[(0, 0)].sqrt();
        assert!(
            (mnorm - d.delta_r.unwrap()).abs() < 1e-10,
            "{mnorm} vs {:?}",
            d.delta_r
        );
        // Heavier subject: radii shrink as 1/sqrt(mass).
        let heavy = Subject::new(Some(144.0), Some(1.75), Sex::Male).unwrap();
        let h = assess_mobility(
            &arm,
            ArmModelKind::Reduced,
            &q,
            &angles(q),
            &heavy,
            &[("v0".into(), nu)],
            0.1,
        )
        .unwrap();
        assert!((h.directions[0].r * 2f64.sqrt() - d.r).abs() < 1e-12);
    }
}
