//! The paper's sensitivity analysis: derivatives of `r` and `l` with respect to each principal
//! radius `rᵢ` and each angle `θᵢ` between `ν` and the axis `νᵢ` (eqs. r_ri, l_ri, r_thetai,
//! l_thetai), treating the `rᵢ` and `θᵢ` as independent variables as the paper does.

use super::{Ellipsoid, Result, MAX_DIM};

/// `∂r/∂rᵢ, ∂l/∂rᵢ, ∂r/∂θᵢ, ∂l/∂θᵢ` along one direction, indexed like [`Ellipsoid::radii`].
///
/// A derivative family is `None` where its metric is not differentiable: `r = 0` (the
/// direction leans on a collapsed axis) for the `r` family, `l = 0` for the `l` family. Collapsed
/// axes orthogonal to `ν` do not enter eq. R, so their `r` derivatives are 0.
/// `θᵢ ∈ [0, π]` is measured from the oriented axis `νᵢ`, so the sign of the `θ` derivatives
/// follows the axis orientation of [`Ellipsoid`].
#[derive(Debug, Clone, PartialEq)]
pub struct Sensitivity {
    /// The ellipsoid radius `r` at the point of evaluation.
    pub r: f64,
    /// The pseudo-ellipsoid radius `l` at the point of evaluation.
    pub l: f64,
    /// `∂r/∂rᵢ = r³ cos²θᵢ / rᵢ³`.
    pub dr_dradius: Option<Vec<f64>>,
    /// `∂l/∂rᵢ = rᵢ cos²θᵢ / l`.
    pub dl_dradius: Option<Vec<f64>>,
    /// `∂r/∂θᵢ = r³ sin 2θᵢ / (2 rᵢ²)`.
    pub dr_dangle: Option<Vec<f64>>,
    /// `∂l/∂θᵢ = −rᵢ² sin 2θᵢ / (2 l)`.
    pub dl_dangle: Option<Vec<f64>>,
}

/// Evaluates the paper's closed forms from radii and angles directly (no ellipsoid needed).
/// `radii[i] = 0` marks a collapsed axis. Returns `(dr_dradius, dl_dradius, dr_dangle,
/// dl_dangle)` as in [`Sensitivity`].
pub fn paper_sensitivity(radii: &[f64], cos_theta: &[f64], r: f64, l: f64) -> Sensitivity {
    let n = radii.len().min(cos_theta.len()).min(MAX_DIM);
    let sin2 = |c: f64| 2.0 * c * (1.0 - c * c).max(0.0).sqrt();
    let r_family = (r > 0.0).then(|| {
        let dr_dradius = (0..n)
            .map(|i| match radii[i] {
                ri if ri > 0.0 => (r / ri).powi(3) * cos_theta[i].powi(2),
                _ => 0.0,
            })
            .collect();
        let dr_dangle = (0..n)
            .map(|i| match radii[i] {
                ri if ri > 0.0 => r * (r / ri).powi(2) * sin2(cos_theta[i]) / 2.0,
                _ => 0.0,
            })
            .collect();
        (dr_dradius, dr_dangle)
    });
    let l_family = (l > 0.0).then(|| {
        let dl_dradius = (0..n)
            .map(|i| radii[i] * cos_theta[i].powi(2) / l)
            .collect();
        let dl_dangle = (0..n)
            .map(|i| -radii[i] * radii[i] * sin2(cos_theta[i]) / (2.0 * l))
            .collect();
        (dl_dradius, dl_dangle)
    });
    let (dr_dradius, dr_dangle) = r_family.unzip();
    let (dl_dradius, dl_dangle) = l_family.unzip();
    Sensitivity {
        r,
        l,
        dr_dradius,
        dl_dradius,
        dr_dangle,
        dl_dangle,
    }
}

impl Ellipsoid {
    /// The sensitivities of `r` and `l` along unit `ν`.
    pub fn sensitivity(&self, nu: &[f64]) -> Result<Sensitivity> {
        let c = self.cosines(nu)?;
        let r = self.radius_from_cosines(&c);
        let l = self.pseudo_radius_from_cosines(&c);
        Ok(paper_sensitivity(self.radii(), &c[..self.dim()], r, l))
    }
}
