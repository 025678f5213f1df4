//! How uncertain r and l are, given how uncertain the joint angles are.
//!
//! With a covariance `Σ_q` of the estimated joint angles (from an arm fit's normal matrix),
//! the first-order standard deviations along a direction ν are `σ_r = sqrt(∇r Σ_q ∇rᵀ)` and
//! `σ_l = sqrt(∇l Σ_q ∇lᵀ)`. The gradients go through the whole chain q → J(q) → Λ → (rᵢ, νᵢ)
//! → r, l, which is the paper's sensitivities (∂r/∂rᵢ, ∂r/∂θᵢ, …) times the derivatives of the
//! radii and axes with respect to q; it is evaluated here by central differences of that
//! chain. This is where the paper's claim shows frame by frame: near a singularity σ_r
//! explodes while σ_l stays small.

use nalgebra::{Matrix4, Vector3};

use crate::kinematics::{ArmModel, ArmModelKind};
use crate::manipulability::{Ellipsoid, ManipulabilityError, Tolerance};

/// Step of the central differences (rad): small against any angle error, large against
/// rounding (r and l are smooth away from r = 0).
const STEP_RAD: f64 = 1e-6;

/// First-order standard deviations of r and l along one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusSigmas {
    /// σ of the ellipsoid radius r (m/rad); `None` where r = 0 nearby (not differentiable).
    pub sigma_r: Option<f64>,
    /// σ of the pseudo-ellipsoid radius l (m/rad).
    pub sigma_l: f64,
}

/// σ_r and σ_l along every direction of `options`, for an assessed arm whose joint angles
/// have covariance `cov_q` (rad², q1…q4, e.g. the dense fit's); `None` when some direction's
/// radii cannot be evaluated (then no σ is logged for the frame).
pub fn direction_sigmas(
    assessed: &super::AssessedArm,
    side: crate::kinematics::Side,
    options: &super::AssessOptions,
    cov_q: &[[f64; 4]; 4],
) -> Option<Vec<RadiusSigmas>> {
    if options.model == ArmModelKind::Arm7 {
        return None;
    }
    let arm = ArmModel {
        side,
        upper: assessed.lengths_m.0,
        fore: assessed.lengths_m.1,
        hand: crate::kinematics::arm::DEFAULT_HAND_M,
    };
    let cov = Matrix4::from_fn(|i, j| cov_q[i][j]);
    let to_b = assessed.torso_rotation.inverse() * assessed.assessment_rotation;
    options
        .directions
        .iter()
        .map(|d| {
            let nu_b = to_b * Vector3::from(d.vector_a);
            radius_sigmas(&arm, options.model, &assessed.assessment.q, &nu_b, &cov).ok()
        })
        .collect()
}

/// r and l along `nu_b` (unit, torso frame B) at configuration `q`.
pub fn radii_at(
    arm: &ArmModel,
    kind: ArmModelKind,
    q: &[f64; 4],
    nu_b: &Vector3<f64>,
) -> Result<(f64, f64), ManipulabilityError> {
    let e = match kind {
        ArmModelKind::Reduced => {
            Ellipsoid::from_jacobian3(&arm.jacobian_reduced(q[0], q[1], q[3]))?
        }
        // The 7-DoF arm's σ are not computed (`direction_sigmas` gives none): the fit's
        // covariance covers q1…q4 only.
        ArmModelKind::Full | ArmModelKind::Arm7 => {
            Ellipsoid::from_static_jacobian(&arm.jacobian_full(q), Tolerance::default())?
        }
    };
    let rl = e.radii_along(nu_b.as_slice())?;
    Ok((rl.r, rl.l))
}

/// σ_r and σ_l along `nu_b` for joint angles `q` with covariance `cov_q` (rad², q1…q4; the
/// reduced model ignores q3, which it holds at 0).
pub fn radius_sigmas(
    arm: &ArmModel,
    kind: ArmModelKind,
    q: &[f64; 4],
    nu_b: &Vector3<f64>,
    cov_q: &Matrix4<f64>,
) -> Result<RadiusSigmas, ManipulabilityError> {
    let mut grad_r = nalgebra::Vector4::zeros();
    let mut grad_l = nalgebra::Vector4::zeros();
    let mut r_defined = true;
    for i in 0..4 {
        if kind == ArmModelKind::Reduced && i == 2 {
            continue;
        }
        let (mut lo, mut hi) = (*q, *q);
        lo[i] -= STEP_RAD;
        hi[i] += STEP_RAD;
        let (r_lo, l_lo) = radii_at(arm, kind, &lo, nu_b)?;
        let (r_hi, l_hi) = radii_at(arm, kind, &hi, nu_b)?;
        r_defined &= r_lo > 0.0 && r_hi > 0.0;
        grad_r[i] = (r_hi - r_lo) / (2.0 * STEP_RAD);
        grad_l[i] = (l_hi - l_lo) / (2.0 * STEP_RAD);
    }
    let sigma = |g: &nalgebra::Vector4<f64>| (g.transpose() * cov_q * g)[0].max(0.0).sqrt();
    Ok(RadiusSigmas {
        sigma_r: r_defined.then(|| sigma(&grad_r)),
        sigma_l: sigma(&grad_l),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Side;

    fn arm() -> ArmModel {
        ArmModel {
            side: Side::Right,
            upper: 0.30,
            fore: 0.26,
            hand: crate::kinematics::arm::DEFAULT_HAND_M,
        }
    }

    /// xorshift + Box–Muller: reproducible normal draws without a dependency.
    struct Normal(u64);
    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn sample(&mut self) -> f64 {
            let (u, v) = (self.uniform().max(1e-300), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// The first-order σ agree with the spread of r and l over sampled joint errors (small
    /// errors, away from a singularity: there first order is exact to a few per cent).
    #[test]
    fn first_order_sigmas_match_sampling() {
        let q = [0.3, 0.4, 0.0, 1.2];
        let nu = Vector3::new(0.3, -0.8, 0.2).normalize();
        let sd = [0.01, 0.015, 0.0, 0.02];
        let cov = Matrix4::from_diagonal(&nalgebra::Vector4::from(sd.map(|s| s * s)));
        let s = radius_sigmas(&arm(), ArmModelKind::Reduced, &q, &nu, &cov).unwrap();
        let mut rng = Normal(0x9e37_79b9_7f4a_7c15);
        let (mut rs, mut ls) = (Vec::new(), Vec::new());
        for _ in 0..20_000 {
            let mut qq = q;
            for i in 0..4 {
                qq[i] += sd[i] * rng.sample();
            }
            let (r, l) = radii_at(&arm(), ArmModelKind::Reduced, &qq, &nu).unwrap();
            rs.push(r);
            ls.push(l);
        }
        let spread = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        let (sr, sl) = (spread(&rs), spread(&ls));
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        assert!(
            rel(s.sigma_r.unwrap(), sr) < 0.05,
            "σ_r {:?} vs sampled {sr}",
            s.sigma_r
        );
        assert!(
            rel(s.sigma_l, sl) < 0.05,
            "σ_l {} vs sampled {sl}",
            s.sigma_l
        );
    }

    /// The paper's point, frame by frame: as the elbow straightens (configuration 1 against
    /// configuration 2), the worst σ_r over the clock directions grows against the worst σ_l.
    #[test]
    fn sigma_r_over_sigma_l_grows_as_the_elbow_straightens() {
        let cov = Matrix4::from_diagonal(&nalgebra::Vector4::new(1e-4, 1e-4, 0.0, 1e-4));
        let ratio = |q4_deg: f64| {
            let q = [0.2, 0.3, 0.0, q4_deg.to_radians()];
            let (mut worst_r, mut worst_l) = (0.0f64, 0.0f64);
            for h in 3..=9 {
                let a = (30.0 * h as f64).to_radians();
                let nu = Vector3::new(a.cos(), -a.sin(), 0.0);
                let s = radius_sigmas(&arm(), ArmModelKind::Reduced, &q, &nu, &cov).unwrap();
                worst_r = worst_r.max(s.sigma_r.unwrap_or(f64::INFINITY));
                worst_l = worst_l.max(s.sigma_l);
            }
            worst_r / worst_l
        };
        let r: Vec<f64> = [85.0, 45.0, 20.0, 8.0].map(ratio).to_vec();
        assert!(r.windows(2).all(|w| w[0] < w[1]), "{r:?}");
        assert!(r[3] > 3.0 * r[0], "{r:?}");
    }

    /// No uncertainty in q, none in r and l; the reduced model ignores q3's variance.
    #[test]
    fn zero_and_ignored_variances() {
        let q = [0.3, 0.4, 0.0, 1.2];
        let nu = Vector3::new(1.0, 0.0, 0.0);
        let s = radius_sigmas(&arm(), ArmModelKind::Reduced, &q, &nu, &Matrix4::zeros()).unwrap();
        assert_eq!((s.sigma_r, s.sigma_l), (Some(0.0), 0.0));
        let q3_only = Matrix4::from_diagonal(&nalgebra::Vector4::new(0.0, 0.0, 0.1, 0.0));
        let s = radius_sigmas(&arm(), ArmModelKind::Reduced, &q, &nu, &q3_only).unwrap();
        assert_eq!((s.sigma_r, s.sigma_l), (Some(0.0), 0.0));
    }
}
