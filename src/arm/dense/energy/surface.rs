//! Surface term: every arm point the camera saw lies on the model's surface.
//!
//! The residual of a point is its signed distance to the nearest capsule's surface, in units
//! of [`Surface::sigma_m`], through the Cauchy kernel. Its derivative is analytic given the
//! bones' ends: the distance `d = |p − c(t)| − r(t)` to a tapered segment moves with its
//! nearest axis point `c = (1 − t)·a + t·b`, so
//! `∂d/∂x = −nᵀ((1 − t)·∂a/∂x + t·∂b/∂x) − (r_b − r_a)·∂t/∂x` with `n` the unit vector from `c`
//! to the point (`t` minimises `|p − c|`, so it enters only through the taper).
//!
//! A point the torso's own surface ([`crate::arm::torso`]) explains better goes to the
//! torso: its cost is capped at the torso's (plus [`TorsoAlternative::prior`]), with no pull on
//! the arm. So a strip of the flank beside the arm costs the true arm nothing, while an arm
//! hanging against the torso keeps its points (it explains them as well as the torso does).
//!
//! The torso's surface is fitted to its core and only extrapolated to the flanks, where the
//! body turns away faster than the fit's curvature: a point a few centimetres behind the
//! extrapolated surface, between the torso's centre and the arm's shoulder, is as likely the
//! flank as the arm. So there the torso's residual is measured against the torso's own depth
//! ([`TorsoAlternative::flank_sigma_m`]); in front of the surface, and beyond the shoulder
//! (the arm's side: the shoulder's joint centre sits over the torso's edge), against the
//! points' noise. Measured against the noise alone, the flank beside an adducted arm whose
//! elbow the hand hides cost the true arm 2.5 per point, and the fit moved the elbow 4–6 cm
//! medially and forwards onto it (the developer mannequin's full-IK capture, frames
//! 120–160).

use nalgebra::Vector3;

use super::{cauchy, Residuals, Term};
use crate::arm::dense::model::{add_scaled, ArmPose, NP};
use crate::arm::dense::shape::ArmShape;

/// The arm's points and how far from the surface they may lie.
#[derive(Debug, Clone)]
pub struct Surface {
    /// Points on the arm (colour camera frame, m).
    pub points: Vec<Vector3<f64>>,
    /// One standard deviation of a point's distance to the model (m): depth noise plus how far
    /// a real arm's surface departs from a capsule.
    pub sigma_m: f64,
    /// The Cauchy kernel's scale (in standard deviations).
    pub kernel: f64,
    /// Per point, the squared residual at which the torso explains it better (`∞`: no torso
    /// surface, or none near the point); empty when there is no torso.
    pub torso_caps: Vec<f64>,
}

/// How the torso's own surface explains the arm's points instead of the arm.
#[derive(Debug, Clone, Copy)]
pub struct TorsoAlternative<'a> {
    /// Per point, its depth behind the torso's surface (m; negative in front of it, `∞` for a
    /// point the torso may not take).
    pub gaps: &'a [f64],
    /// Per point, whether it lies where the torso's flank may be
    /// ([`crate::arm::torso::TorsoSurface::within_flank`]).
    pub flank: &'a [bool],
    /// How much better (squared standard deviations) the torso must explain a point to take
    /// it.
    pub prior: f64,
    /// One standard deviation (m) of a flank point behind the surface: how far the flank may
    /// turn away from the extrapolated surface ([`crate::arm::torso::flank_sigma_m`]).
    pub flank_sigma_m: f64,
}

impl Surface {
    /// `points` with `sigma_m` and the Cauchy `kernel`; `torso`, when the frame has a torso
    /// surface, says how well it explains each point.
    pub fn new(
        points: Vec<Vector3<f64>>,
        sigma_m: f64,
        kernel: f64,
        torso: Option<TorsoAlternative>,
    ) -> Self {
        let torso_caps = torso.map_or_else(Vec::new, |t| {
            t.gaps
                .iter()
                .zip(t.flank)
                .map(|(&g, &flank)| {
                    let sigma = match flank && g > 0.0 {
                        true => t.flank_sigma_m,
                        false => sigma_m,
                    };
                    cauchy(g / sigma, kernel).0.powi(2) + t.prior
                })
                .collect()
        });
        Surface {
            points,
            sigma_m,
            kernel,
            torso_caps,
        }
    }
}

impl Term for Surface {
    fn name(&self) -> &'static str {
        "surface"
    }

    fn len(&self) -> usize {
        self.points.len()
    }

    fn evaluate(&self, pose: &ArmPose, shape: &ArmShape, out: &mut Residuals) {
        let capsules = shape.capsules();
        for (i, p) in self.points.iter().enumerate() {
            let near = shape.nearest(pose, p);
            let (v, dv) = cauchy(near.distance / self.sigma_m, self.kernel);
            if let Some(&cap) = self.torso_caps.get(i) {
                if v * v > cap {
                    out.push(cap.sqrt(), || [0.0; NP]);
                    continue;
                }
            }
            out.push(v, || {
                let off = p - near.axis_point;
                let len = off.norm();
                if len < 1e-12 {
                    return [0.0; NP];
                }
                let n = off / len;
                let c = capsules[near.capsule];
                let scale = dv / self.sigma_m;
                let g = -n * scale;
                let mut row = pose.row(c.a, &(g * (1.0 - near.t)));
                add_scaled(&mut row, &pose.row(c.b, &g), near.t);
                let taper = c.radius.1 - c.radius.0;
                if taper != 0.0 && near.t > 0.0 && near.t < 1.0 {
                    // t = (p − a)·u / |u|², u = b − a.
                    let (a, b) = (pose.points[c.a], pose.points[c.b]);
                    let u = b - a;
                    let l2 = u.norm_squared();
                    let pa = p - a;
                    let dt_da = (-(u + pa) + u * (2.0 * near.t)) / l2;
                    let dt_db = (pa - u * (2.0 * near.t)) / l2;
                    let k = -taper * scale;
                    add_scaled(&mut row, &pose.row(c.a, &dt_da), k);
                    add_scaled(&mut row, &pose.row(c.b, &dt_db), k);
                }
                row
            });
        }
    }
}
