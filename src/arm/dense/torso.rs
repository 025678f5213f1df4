//! The torso's own surface: what explains the depth pixels beside the arm that are not the arm.
//!
//! Where the arm hangs against the torso, or is pulled back beside it, the torso's flank
//! continues the arm's surface without a depth edge, and the segmentation's band takes a strip
//! of it along the arm's medial side. A fit that must explain that strip with the arm moves the
//! elbow onto the torso (6 cm medially and 10 cm forwards on the developer mannequin's hour-6
//! strokes). So the torso gets a model of its own: a smooth surface fitted to the torso's core
//! (the shoulder–hip quadrilateral shrunk away from the arms), and the surface term lets a
//! point go to whichever of the two explains it ([`crate::arm::dense::energy::Surface`]).
//!
//! The surface is depth as a function of the camera's `x`, `y`: a plane, plus a curvature
//! across the body (the chest and belly round off towards the flanks) along the shoulder line
//! — `z = a + b·x + c·y + d·l²`, `l` the offset across the body from the core's centre. Two
//! least-squares rounds, the second without the first's outliers (a forearm in front of the
//! chest, depth noise); the curvature is kept convex towards the camera and no sharper than a
//! torso 20 cm across.

use nalgebra::{Matrix4, Vector2, Vector3, Vector4};

use crate::arm::segment::torso_core;
use crate::arm::DepthView;
use crate::pose::Body25;

/// Core pixels needed for a fit.
const MIN_POINTS: usize = 30;
/// Share of the quadrilateral cut from each side towards its centre.
const SHRINK: f64 = 0.15;
/// Largest curvature `d` (1/m): a circle of 10 cm radius (a torso 20 cm across).
const MAX_CURVATURE: f64 = 5.0;
/// Second round: residuals beyond this many robust standard deviations are outliers...
const OUTLIER_SIGMAS: f64 = 3.0;
/// ... but never below this (m): the core is smooth and the depth quantised.
const MIN_OUTLIER_M: f64 = 0.01;

/// The fitted torso surface, in the colour camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorsoSurface {
    /// `a, b, c, d` of `z = a + b·x + c·y + d·l²`.
    pub coefficients: [f64; 4],
    /// The core's centre `(x, y)` (m).
    pub centre: Vector2<f64>,
    /// Unit direction across the body in the `x`–`y` plane (along the shoulder line).
    pub across: Vector2<f64>,
    /// Core points the second round kept.
    pub inliers: usize,
}

impl TorsoSurface {
    /// The surface of the torso in this frame, when the shoulders, the hips and enough depth
    /// between them are visible.
    pub fn fit(depth: &DepthView, body: &Body25) -> Option<Self> {
        // A few hundred points fix four coefficients: a pixel in four in each direction at
        // 640×480 (a quarter of the segmentation's reads).
        let stride = (depth.aligned.width as usize / 160).max(1);
        let (quad, core) = torso_core(depth, body, SHRINK, stride)?;
        let points: Vec<Vector3<f64>> = core
            .iter()
            .map(|&[u, v, z]| Vector3::from(depth.deproject([u, v], z)))
            .collect();
        let across =
            Vector2::new(quad[1][0] - quad[0][0], quad[1][1] - quad[0][1]).try_normalize(1e-9)?;
        Self::fit_points(&points, across)
    }

    /// The surface through camera-frame `points` of the torso's core, `across` the unit
    /// direction of the shoulder line in the image.
    pub fn fit_points(points: &[Vector3<f64>], across: Vector2<f64>) -> Option<Self> {
        if points.len() < MIN_POINTS {
            return None;
        }
        let n = points.len() as f64;
        let centre = points
            .iter()
            .fold(Vector2::zeros(), |s, p| s + Vector2::new(p.x, p.y) / n);
        let mut surface = TorsoSurface {
            coefficients: [0.0; 4],
            centre,
            across,
            inliers: points.len(),
        };
        let mut keep = vec![true; points.len()];
        for round in 0..2 {
            surface.coefficients = surface.least_squares(points, &keep)?;
            if round == 0 {
                let mut res: Vec<f64> = points.iter().map(|p| surface.gap(p).abs()).collect();
                let mut sorted = res.clone();
                sorted.sort_by(f64::total_cmp);
                let sigma = 1.4826 * sorted[sorted.len() / 2];
                let limit = (OUTLIER_SIGMAS * sigma).max(MIN_OUTLIER_M);
                for (k, r) in keep.iter_mut().zip(res.drain(..)) {
                    *k = r <= limit;
                }
                surface.inliers = keep.iter().filter(|k| **k).count();
                if surface.inliers < MIN_POINTS {
                    return None;
                }
            }
        }
        Some(surface)
    }

    fn across_offset(&self, p: &Vector3<f64>) -> f64 {
        (Vector2::new(p.x, p.y) - self.centre).dot(&self.across)
    }

    fn basis(&self, p: &Vector3<f64>) -> Vector4<f64> {
        let l = self.across_offset(p);
        Vector4::new(1.0, p.x, p.y, l * l)
    }

    /// Least squares over the kept points; the curvature clamped to `[0, MAX_CURVATURE]` (the
    /// plane refitted with the clamped value).
    fn least_squares(&self, points: &[Vector3<f64>], keep: &[bool]) -> Option<[f64; 4]> {
        let solve = |fixed_d: Option<f64>| -> Option<Vector4<f64>> {
            let mut ata = Matrix4::zeros();
            let mut atb = Vector4::zeros();
            for (p, _) in points.iter().zip(keep).filter(|(_, k)| **k) {
                let mut a = self.basis(p);
                let mut z = p.z;
                if let Some(d) = fixed_d {
                    z -= d * a[3];
                    a[3] = 0.0;
                }
                ata += a * a.transpose();
                atb += a * z;
            }
            if let Some(d) = fixed_d {
                ata[(3, 3)] = 1.0;
                atb[3] = d;
            }
            ata.try_inverse().map(|inv| inv * atb)
        };
        let mut c = solve(None)?;
        if !(0.0..=MAX_CURVATURE).contains(&c[3]) {
            c = solve(Some(c[3].clamp(0.0, MAX_CURVATURE)))?;
        }
        c.iter()
            .all(|v| v.is_finite())
            .then(|| [c[0], c[1], c[2], c[3]])
    }

    /// The surface's depth (m) at camera `x`, `y` of `p`.
    pub fn depth_at(&self, p: &Vector3<f64>) -> f64 {
        self.basis(p).dot(&Vector4::from(self.coefficients))
    }

    /// How far `p` lies behind the surface (m; negative in front of it).
    pub fn gap(&self, p: &Vector3<f64>) -> f64 {
        p.z - self.depth_at(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of `z = a + b·x + c·y + d·x²` on a grid (across = x).
    fn grid(c: [f64; 4]) -> Vec<Vector3<f64>> {
        let mut v = Vec::new();
        for i in 0..20 {
            for j in 0..30 {
                let (x, y) = (-0.12 + 0.012 * i as f64, -0.2 + 0.015 * j as f64);
                v.push(Vector3::new(
                    x,
                    y,
                    c[0] + c[1] * x + c[2] * y + c[3] * x * x,
                ));
            }
        }
        v
    }

    #[test]
    fn a_curved_torso_is_recovered_and_a_forearm_in_front_does_not_move_it() {
        let truth = [1.8, 0.2, -0.1, 2.0];
        let mut pts = grid(truth);
        // Centre the grid at x = 0 so that l = x exactly.
        let n = pts.len() as f64;
        let mx = pts.iter().map(|p| p.x).sum::<f64>() / n;
        for p in pts.iter_mut() {
            p.x -= mx;
            p.z = truth[0] + truth[1] * p.x + truth[2] * p.y + truth[3] * p.x * p.x;
        }
        let clean = TorsoSurface::fit_points(&pts, Vector2::x()).unwrap();
        // A forearm 15 cm in front of the chest over a tenth of the core.
        for p in pts.iter_mut().take(60) {
            p.z -= 0.15;
        }
        let s = TorsoSurface::fit_points(&pts, Vector2::x()).unwrap();
        for fit in [clean, s] {
            for p in grid(truth).iter().map(|p| Vector3::new(p.x - mx, p.y, 0.0)) {
                let want = truth[0] + truth[1] * p.x + truth[2] * p.y + truth[3] * p.x * p.x;
                assert!((fit.depth_at(&p) - want).abs() < 1e-6, "{fit:?}");
            }
        }
        // The forearm is not part of the surface (some chest beside it went with it in the
        // first round's pull, which the second round does not need).
        assert!(
            s.inliers <= pts.len() - 60 && s.inliers > pts.len() / 2,
            "{s:?}"
        );
    }

    #[test]
    fn a_frame_without_torso_depth_or_hips_gives_no_surface() {
        use crate::camera::Intrinsics;
        use crate::pose::{Joint, Keypoint};
        let intr = Intrinsics::pinhole(200, 160, 190.0);
        let mut body = Body25::default();
        for (j, x, y) in [
            (Joint::RShoulder, 70.0, 40.0),
            (Joint::LShoulder, 130.0, 40.0),
            (Joint::LHip, 120.0, 130.0),
            (Joint::RHip, 80.0, 130.0),
        ] {
            body.keypoints[j as usize] = Keypoint::new(x, y, 0.9);
        }
        // All depth zero (no reading anywhere): no surface, no panic.
        let zero = vec![0u16; 200 * 160];
        assert!(TorsoSurface::fit(&DepthView::whole(200, 160, &zero, intr), &body).is_none());
        // A flat chest at 1.5 m: its plane.
        let flat = vec![1500u16; 200 * 160];
        let s = TorsoSurface::fit(&DepthView::whole(200, 160, &flat, intr), &body).unwrap();
        assert!(
            (s.depth_at(&Vector3::new(0.1, -0.2, 0.0)) - 1.5).abs() < 1e-6,
            "{s:?}"
        );
        // Without the hips there is no torso quadrilateral.
        body.keypoints[Joint::LHip as usize] = Keypoint::default();
        assert!(TorsoSurface::fit(&DepthView::whole(200, 160, &flat, intr), &body).is_none());
    }

    #[test]
    fn curvature_is_clamped_to_a_plausible_torso() {
        // A surface curving towards the camera at the flanks (not a torso): held flat.
        let pts: Vec<Vector3<f64>> = grid([1.8, 0.0, 0.0, -3.0]);
        let s = TorsoSurface::fit_points(&pts, Vector2::x()).unwrap();
        assert_eq!(s.coefficients[3], 0.0);
        // Too few points: no surface.
        assert!(TorsoSurface::fit_points(&pts[..10], Vector2::x()).is_none());
    }
}
