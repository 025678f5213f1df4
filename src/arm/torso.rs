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
//! torso 20 cm across. Before the first round, the core's pixels far in front of its median
//! depth are set aside: an arm raised in front of the chest is nearer than the torso by more
//! than the chest's relief, and covering a share of the core it would tilt a least-squares
//! plane past what the second round's outlier test can undo.
//!
//! The same surface places the torso's own line ([`TorsoSurface::place_torso_line`]): the
//! torso frame's z axis runs from the mid-hip to the neck (docs/CONVENTIONS.md), so its tilt
//! towards the camera is the difference of those two points' depths over about 47 cm. Read at
//! single pixels, those depths follow the pose model's 2-D errors — a neck keypoint 3 px
//! high at 240 px reads the recessed throat instead of the chest, and the flexion q2 of every
//! arm moves by the torso's tilt error (2.6° on the developer mannequin's human-mesh subject).
//! The fitted surface varies smoothly under the keypoints instead, and the two joint centres
//! are put the same distance behind it: the torso as a slab whose joint line (the shoulders'
//! and the hips' centres) runs parallel to its front.

use nalgebra::{Matrix4, Vector2, Vector3, Vector4};

use crate::arm::segment::torso_core;
use crate::arm::{DepthSource, DepthView, Skeleton3d};
use crate::pose::{Body25, Joint};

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
/// Core pixels nearer than the core's median depth by more than this (m) are not the torso's
/// front (the chest's relief over the core is a few centimetres): an arm in front of it.
const IN_FRONT_M: f64 = 0.08;
/// The joint centres of the torso's line (neck, mid-hip) behind its front surface (m): the
/// neck's typical offset ([`crate::arm::depth::surface_offset_m`]), used for both ends so that
/// the line runs parallel to the surface.
pub const LINE_DEPTH_M: f64 = crate::arm::depth::surface_offset_m(Joint::Neck);

/// Half the torso's depth, front to back, as a share of the shoulder breadth (the shoulders'
/// joint centres apart, [`crate::arm::subject::ArmSubject::shoulder_breadth`]): adult chests
/// are about 24 cm deep over a joint-centre breadth of about 35 cm (ANSUR-type means; the
/// breadth as in [`crate::arm::dense::shape::SHOULDER_RADIUS_PER_BREADTH`]).
pub const HALF_DEPTH_PER_BREADTH: f64 = 0.34;

/// How far (one standard deviation, m) the torso's flank may lie behind its fitted surface:
/// the surface is fitted to the core between the shoulders and hips and only extrapolated to
/// the flanks, which turn away from the camera by up to the torso's half depth. `None` until
/// the subject's shoulder breadth is measured.
pub fn flank_sigma_m(shoulder_breadth: Option<f64>) -> Option<f64> {
    shoulder_breadth.map(|b| HALF_DEPTH_PER_BREADTH * b)
}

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
        let mut depths: Vec<f64> = points.iter().map(|p| p.z).collect();
        depths.sort_by(f64::total_cmp);
        let front = depths[depths.len() / 2] - IN_FRONT_M;
        let mut keep: Vec<bool> = points.iter().map(|p| p.z >= front).collect();
        if keep.iter().filter(|k| **k).count() < MIN_POINTS {
            return None;
        }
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

    /// Whether `p` lies across the body no farther from the core's centre than the arm's
    /// `shoulder` (camera frame): where the torso's flank may turn away behind the surface
    /// ([`flank_sigma_m`]). The shoulder's joint centre sits over the torso's edge, so beyond
    /// it is the arm's side, where the torso is not.
    pub fn within_flank(&self, p: &Vector3<f64>, shoulder: &Vector3<f64>) -> bool {
        self.across_offset(p).abs() < self.across_offset(shoulder).abs()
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

    /// Where the viewing ray along unit `ray` (camera frame) meets the surface; `None` when it
    /// does not (a ray nearly parallel to it).
    pub fn intersect(&self, ray: &Vector3<f64>) -> Option<Vector3<f64>> {
        if ray.z <= 1e-6 {
            return None;
        }
        // z = f(x, y) with gentle slopes: fixed-point steps along the ray converge in a few.
        let mut p = ray * (self.coefficients[0] / ray.z);
        for _ in 0..20 {
            let next = ray * (self.depth_at(&p) / ray.z);
            let moved = (next - p).norm();
            p = next;
            if moved < 1e-9 {
                break;
            }
        }
        (p.z > 0.0 && p.iter().all(|v| v.is_finite())).then_some(p)
    }

    /// Moves the skeleton's measured neck and mid-hip onto the torso's line: along their own
    /// viewing rays to [`LINE_DEPTH_M`] behind the surface. The 2-D keypoints keep their pixels;
    /// only how deep the two points lie changes. Points without depth, or whose rays miss the
    /// surface, keep what the lifting gave them.
    pub fn place_torso_line(&self, skeleton: &mut Skeleton3d, view: &DepthView, body: &Body25) {
        for joint in [Joint::Neck, Joint::MidHip] {
            let k = &body[joint];
            if !k.is_present() || skeleton[joint].source != DepthSource::Measured {
                continue;
            }
            let ray = view.ray([k.x as f64, k.y as f64]);
            if let Some(front) = self.intersect(&ray) {
                let p = front + ray * LINE_DEPTH_M;
                skeleton[joint].position = Some([p.x, p.y, p.z]);
            }
        }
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
        let mut body = Body25::from_pixels(
            &[
                (Joint::RShoulder, 70.0, 40.0),
                (Joint::LShoulder, 130.0, 40.0),
                (Joint::LHip, 120.0, 130.0),
                (Joint::RHip, 80.0, 130.0),
            ],
            0.9,
        );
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

    /// A torso keypoint set on a 200×160 image: shoulders, hips, neck and mid-hip.
    fn torso_body() -> Body25 {
        Body25::from_pixels(
            &[
                (Joint::RShoulder, 70.0, 30.0),
                (Joint::LShoulder, 130.0, 30.0),
                (Joint::LHip, 120.0, 135.0),
                (Joint::RHip, 80.0, 135.0),
                (Joint::Neck, 100.0, 30.0),
                (Joint::MidHip, 100.0, 135.0),
            ],
            0.9,
        )
    }

    /// Depth (mm) of the plane `z = a + c·y` seen through `intr`, per pixel.
    fn tilted_plane(intr: &crate::camera::Intrinsics, a: f64, c: f64) -> Vec<u16> {
        let (w, h) = (intr.width as usize, intr.height as usize);
        let mut d = vec![0u16; w * h];
        for v in 0..h {
            for u in 0..w {
                // The ray through (u, v) at unit depth is (xn, yn, 1): z = a + c·yn·z.
                let yn = (v as f64 - intr.ppy as f64) / intr.fy as f64;
                d[v * w + u] = (1000.0 * a / (1.0 - c * yn)).round() as u16;
            }
        }
        d
    }

    #[test]
    fn an_arm_in_front_of_a_third_of_the_core_does_not_tilt_the_surface() {
        // A chest tilted 10° (top nearer), the upper right third of the core covered by an arm
        // 30 cm in front: the surface is the chest's.
        let truth = [1.8, 0.0, 0.176, 0.0];
        let mut pts = grid(truth);
        let (covered, total) = (
            pts.iter().filter(|p| p.x < 0.0 && p.y < 0.05).count(),
            pts.len(),
        );
        assert!(covered * 4 > total, "{covered} of {total}");
        for p in pts.iter_mut().filter(|p| p.x < 0.0 && p.y < 0.05) {
            p.z -= 0.30;
        }
        let s = TorsoSurface::fit_points(&pts, Vector2::x()).unwrap();
        for p in grid(truth) {
            assert!((s.depth_at(&p) - p.z).abs() < 1e-6, "{s:?}");
        }
        assert_eq!(s.inliers, total - covered, "{s:?}");
    }

    #[test]
    fn a_ray_meets_the_surface_where_the_closed_form_says() {
        let s = TorsoSurface {
            coefficients: [1.6, 0.1, 0.2, 3.0],
            centre: Vector2::new(0.02, -0.05),
            across: Vector2::x(),
            inliers: 100,
        };
        for ray in [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.1, -0.2, 1.0).normalize(),
            Vector3::new(-0.15, 0.25, 1.0).normalize(),
        ] {
            let p = s.intersect(&ray).unwrap();
            assert!((p.normalize() - ray).norm() < 1e-9, "{p} not on {ray}");
            assert!(
                s.gap(&p).abs() < 1e-7,
                "{p} off the surface by {}",
                s.gap(&p)
            );
        }
        // A ray that never reaches the camera's front.
        assert!(s.intersect(&Vector3::new(1.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn the_torso_line_follows_the_surface_not_a_recess_under_the_neck_keypoint() {
        use crate::camera::Intrinsics;
        let intr = Intrinsics::pinhole(200, 160, 190.0);
        let (a, c) = (1.7, 0.2);
        let mut depth = tilted_plane(&intr, a, c);
        // A 4 cm recess (the throat) in a 9×9 window around the neck keypoint.
        for v in 26..=34 {
            for u in 96..=104 {
                depth[v * 200 + u] += 40;
            }
        }
        let view = DepthView::whole(200, 160, &depth, intr);
        let body = torso_body();
        let skeleton = view.lift(&body);
        for joint in [Joint::Neck, Joint::MidHip] {
            let k = &body[joint];
            let ray = view.ray([k.x as f64, k.y as f64]);
            // z = a + c·y on the ray t·u: t = a / (u_z − c·u_y); then LINE_DEPTH_M further.
            let t = a / (ray.z - c * ray.y);
            let want = ray * (t + LINE_DEPTH_M);
            let got = skeleton[joint].vector().unwrap();
            assert!((got - want).norm() < 0.004, "{joint:?}: {got} vs {want}");
        }
        // The neck–mid-hip line runs parallel to the plane: its tilt is the plane's, where the
        // neck's own pixels would have tilted it by the recess.
        let z_b = (skeleton[Joint::Neck].vector().unwrap()
            - skeleton[Joint::MidHip].vector().unwrap())
        .normalize();
        let along_plane = Vector3::new(0.0, -1.0, -c).normalize();
        assert!(z_b.angle(&along_plane).to_degrees() < 0.5, "{z_b}");
    }
}
