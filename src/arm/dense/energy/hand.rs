//! Hand term: a flat palm's axis points where the pose model sees the knuckles.
//!
//! An open palm is broad and flat and turned off the forearm's line by the wrist; a model that
//! lets it turn ([`super::WristDeviation::PALM`]) needs to know which way it turned. The pose
//! model marks the index and pinky knuckles, and their midpoint lies on the palm's centre line,
//! so the palm's axis from the wrist must pass through that pixel's viewing ray: the axis lies
//! in the plane through the camera centre, the ray and the model's wrist. The residual is the
//! sine of the axis's angle out of that plane over its standard deviation, weighted by the
//! landmarks' confidence. The depth decides how far the palm points at the camera; the two
//! landmarks only say which way it turns in the image.

use nalgebra::Vector3;

use super::{Residuals, Term};
use crate::arm::dense::model::{add_scaled, ArmPose, HAND, WRIST};
use crate::arm::dense::shape::ArmShape;

/// The viewing ray through the knuckles' midpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnuckleRay {
    /// Unit viewing ray (colour camera frame).
    pub ray: Vector3<f64>,
    /// One standard deviation of the axis's angle out of the ray's plane (rad).
    pub sigma_rad: f64,
    /// The landmarks' confidence (0…1), weighting the residual.
    pub weight: f64,
}

impl Term for KnuckleRay {
    fn name(&self) -> &'static str {
        "knuckles"
    }

    fn len(&self) -> usize {
        1
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        let (w, h) = (pose.points[WRIST], pose.points[HAND]);
        let d = h - w;
        let len = d.norm();
        let Some(n) = self
            .ray
            .cross(&w)
            .try_normalize(1e-12)
            .filter(|_| len > 1e-9)
        else {
            out.zero();
            return;
        };
        let s = self.weight.sqrt() / self.sigma_rad.sin();
        out.push(n.dot(&d) / len * s, || {
            // ∂(n·d/|d|)/∂h = (n − (n·u)u)/|d|, u = d/|d|, and the wrist the other way; the
            // plane's own turn with the wrist is left out (the ray passes near the wrist).
            let u = d / len;
            let g = (n - u * n.dot(&u)) * (s / len);
            let mut row = pose.row(HAND, &g);
            add_scaled(&mut row, &pose.row(WRIST, &g), -1.0);
            row
        });
    }
}

/// The knuckles' midpoint in 3-D (its depth, half a palm behind the surface): the palm's axis
/// passes through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnucklePoint {
    /// The point (colour camera frame, m).
    pub point: Vector3<f64>,
    /// One standard deviation of its distance from the axis (m).
    pub sigma_m: f64,
}

impl Term for KnucklePoint {
    fn name(&self) -> &'static str {
        "knuckle_point"
    }

    fn len(&self) -> usize {
        1
    }

    fn evaluate(&self, pose: &ArmPose, _shape: &ArmShape, out: &mut Residuals) {
        let (w, h) = (pose.points[WRIST], pose.points[HAND]);
        let d = h - w;
        let l2 = d.norm_squared();
        if l2 < 1e-18 {
            out.zero();
            return;
        }
        let t = (self.point - w).dot(&d) / l2;
        let c = w + d * t;
        let off = self.point - c;
        let dist = off.norm();
        out.push(dist / self.sigma_m, || {
            if dist < 1e-12 {
                return [0.0; crate::arm::dense::model::NP];
            }
            let g = -off / (dist * self.sigma_m);
            let mut row = pose.row(WRIST, &(g * (1.0 - t)));
            add_scaled(&mut row, &pose.row(HAND, &g), t);
            row
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::dense::model::NP;

    fn pose(hand: Vector3<f64>) -> ArmPose {
        let w = Vector3::new(0.0, 0.1, 2.0);
        ArmPose {
            x: [0.0; NP],
            points: [Vector3::zeros(), Vector3::zeros(), w, hand],
            derivatives: None,
        }
    }

    #[test]
    fn zero_when_the_palm_points_through_the_ray_and_the_sine_of_its_turn_otherwise() {
        let shape = ArmShape::of_lengths(0.3, 0.25);
        let w = Vector3::new(0.0, 0.1, 2.0);
        // Knuckles 8 cm to the image's right of the wrist, 3 cm nearer the camera.
        let k = w + Vector3::new(0.08, 0.0, -0.03);
        let t = KnuckleRay {
            ray: k.normalize(),
            sigma_rad: 0.1,
            weight: 1.0,
        };
        let mut r = Residuals::new(false);
        // Any point of the ray's plane through the wrist, e.g. past the knuckles.
        t.evaluate(&pose(w + (k - w) * 1.3), &shape, &mut r);
        assert!(r.values[0].abs() < 1e-9, "{}", r.values[0]);
        // Turned straight down (the image's y) the axis leaves the plane: its residual is the
        // sine of the angle between the axis and the plane, over sigma.
        let down = Vector3::new(0.0, 0.1, 0.0);
        let mut r = Residuals::new(false);
        t.evaluate(&pose(w + down), &shape, &mut r);
        let n = k.normalize().cross(&w).normalize();
        let expected = n.dot(&down.normalize()) / 0.1f64.sin();
        assert!((r.values[0] - expected).abs() < 1e-12);
        assert!(expected.abs() > 1.0);
    }

    #[test]
    fn its_row_matches_finite_differences_of_the_hand_end() {
        let shape = ArmShape::of_lengths(0.3, 0.25);
        let w = Vector3::new(0.0, 0.1, 2.0);
        let t = KnuckleRay {
            ray: Vector3::new(0.05, 0.12, 1.95).normalize(),
            sigma_rad: 0.2,
            weight: 0.8,
        };
        let h = w + Vector3::new(0.03, 0.07, -0.05);
        // Derivatives: the hand end moves with x[0..3], the wrist stays.
        let mut p = pose(h);
        let mut d = Box::new([[Vector3::zeros(); NP]; 4]);
        for (i, e) in [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .enumerate()
        {
            d[HAND][i] = *e;
        }
        p.derivatives = Some(d);
        let mut r = Residuals::new(true);
        t.evaluate(&p, &shape, &mut r);
        let eps = 1e-7;
        for (i, e) in [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .enumerate()
        {
            let (mut a, mut b) = (Residuals::new(false), Residuals::new(false));
            t.evaluate(&pose(h + e * eps), &shape, &mut a);
            t.evaluate(&pose(h - e * eps), &shape, &mut b);
            let fd = (a.values[0] - b.values[0]) / (2.0 * eps);
            assert!(
                (r.rows[0][i] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                "{i}: {} vs {fd}",
                r.rows[0][i]
            );
        }
    }

    /// A pose with the wrist at `w` and the hand's end at `h`, whose points move one for one
    /// with x[0..3] (wrist) and x[3..6] (hand end).
    fn moving(w: Vector3<f64>, h: Vector3<f64>) -> ArmPose {
        let mut d = Box::new([[Vector3::zeros(); NP]; 4]);
        for (i, e) in [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .enumerate()
        {
            d[WRIST][i] = *e;
            d[HAND][3 + i] = *e;
        }
        ArmPose {
            x: [0.0; NP],
            points: [Vector3::zeros(), Vector3::zeros(), w, h],
            derivatives: Some(d),
        }
    }

    #[test]
    fn knuckle_point_costs_its_distance_from_the_palms_axis() {
        let shape = ArmShape::of_lengths(0.3, 0.25);
        let (w, h) = (Vector3::new(0.0, 0.1, 2.0), Vector3::new(0.0, 0.1, 1.9));
        // 2 cm beside the axis (along x), anywhere along it, even past the hand's end.
        for along in [0.03, 0.1, 0.15] {
            let t = KnucklePoint {
                point: Vector3::new(0.02, 0.1, 2.0 - along),
                sigma_m: 0.01,
            };
            let mut r = Residuals::new(false);
            t.evaluate(&pose(h), &shape, &mut r);
            assert!((r.values[0] - 2.0).abs() < 1e-9, "{along}: {}", r.values[0]);
        }
        // On the axis: nothing.
        let on = KnucklePoint {
            point: Vector3::new(0.0, 0.1, 1.95),
            sigma_m: 0.01,
        };
        let mut r = Residuals::new(false);
        on.evaluate(&pose(h), &shape, &mut r);
        assert!(r.values[0].abs() < 1e-12);
        // Degenerate hand (no axis): a zero residual, not a NaN.
        let mut r = Residuals::new(true);
        on.evaluate(&moving(w, w), &shape, &mut r);
        assert_eq!(r.values, [0.0]);
    }

    #[test]
    fn knuckle_points_row_matches_finite_differences_of_wrist_and_hand() {
        let shape = ArmShape::of_lengths(0.3, 0.25);
        let (w, h) = (Vector3::new(0.01, 0.1, 2.0), Vector3::new(0.04, 0.16, 1.93));
        let t = KnucklePoint {
            point: Vector3::new(0.06, 0.12, 1.95),
            sigma_m: 0.02,
        };
        let mut r = Residuals::new(true);
        t.evaluate(&moving(w, h), &shape, &mut r);
        let eps = 1e-7;
        for i in 0..6 {
            let mut e = Vector3::zeros();
            e[i % 3] = eps;
            let (wa, ha, wb, hb) = match i < 3 {
                true => (w + e, h, w - e, h),
                false => (w, h + e, w, h - e),
            };
            let (mut a, mut b) = (Residuals::new(false), Residuals::new(false));
            t.evaluate(&pose_at(wa, ha), &shape, &mut a);
            t.evaluate(&pose_at(wb, hb), &shape, &mut b);
            let fd = (a.values[0] - b.values[0]) / (2.0 * eps);
            assert!(
                (r.rows[0][i] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                "{i}: {} vs {fd}",
                r.rows[0][i]
            );
        }
    }

    fn pose_at(w: Vector3<f64>, h: Vector3<f64>) -> ArmPose {
        ArmPose {
            x: [0.0; NP],
            points: [Vector3::zeros(), Vector3::zeros(), w, h],
            derivatives: None,
        }
    }
}
