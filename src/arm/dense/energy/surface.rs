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
//! torso: its cost is capped at the torso's (plus [`Surface::torso_prior`]), with no pull on
//! the arm. So a strip of the flank beside the arm costs the true arm nothing, while an arm
//! hanging against the torso keeps its points (it explains them as well as the torso does).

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

impl Surface {
    /// `points` of which `torso_gaps` (m, each point's depth behind the torso's surface; empty:
    /// no torso) say how well the torso explains them; `torso_prior` (squared standard
    /// deviations) is how much better the torso must explain a point to take it.
    pub fn new(
        points: Vec<Vector3<f64>>,
        sigma_m: f64,
        kernel: f64,
        torso_gaps: &[f64],
        torso_prior: f64,
    ) -> Self {
        let torso_caps = torso_gaps
            .iter()
            .map(|g| cauchy(g / sigma_m, kernel).0.powi(2) + torso_prior)
            .collect();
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
