//! Each energy term on its own: its Jacobian against finite differences, and a known arm pose
//! recovered from its own rendered depth by that term and the solver.

use nalgebra::Vector3;

use super::energy::*;
use super::model::*;
use super::shape::{ArmShape, Palm, PALM_HALF_WIDTH_SHARE};
use super::solver::{solve, SolverOptions};
use crate::arm::DepthView;
use crate::camera::{deproject_pixel_to_point, Intrinsics};
use crate::kinematics::{BodyPoints, Side};

const W: u32 = 200;
const H: u32 = 160;

fn intrinsics() -> Intrinsics {
    Intrinsics::pinhole(W, H, 190.0)
}

/// A subject 1.6 m from the camera, facing it (B's x towards the camera).
fn anchor() -> TorsoAnchor {
    let v = |x, y, z| Some(Vector3::new(x, y, z));
    TorsoAnchor {
        points: BodyPoints {
            neck: v(0.0, -0.25, 1.6),
            mid_hip: v(0.0, 0.25, 1.6),
            r_shoulder: v(-0.18, -0.23, 1.6),
            l_shoulder: v(0.18, -0.23, 1.6),
            ..Default::default()
        },
        side: Side::Right,
        up: Vector3::new(0.0, -1.0, 0.0),
    }
}

/// Upper arm a little abducted and flexed, elbow bent 80°, forearm towards the camera.
fn truth() -> Params {
    let r = f64::to_radians;
    [
        -0.18,
        -0.23,
        1.6,
        r(20.0),
        r(25.0),
        r(15.0),
        r(80.0),
        0.30,
        0.25,
        0.10,
        0.0,
        0.0,
    ]
}

fn shape() -> ArmShape {
    ArmShape::of_lengths(0.30, 0.25)
}

/// Depth (mm) of the arm model at `x` in front of a wall at 2.2 m.
fn render(x: &Params) -> Vec<u16> {
    render_shape(x, &shape())
}

/// Depth (mm) of an arm of shape `s` at `x` in front of a wall at 2.2 m.
fn render_shape(x: &Params, s: &ArmShape) -> Vec<u16> {
    let pose = ArmPose::new(&anchor(), x, false).unwrap();
    let intr = intrinsics();
    let mut out = vec![0u16; (W * H) as usize];
    for v in 0..H {
        for u in 0..W {
            let d = deproject_pixel_to_point(&intr, [u as f32, v as f32], 1.0);
            let ray = Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64).normalize();
            // Sphere tracing of the model's own (tapered) surface, in front of the wall.
            let wall = 2.2 / ray.z;
            let mut t = 0.5;
            while t < wall {
                let d = s.nearest(&pose, &(ray * t)).distance;
                if d < 1e-6 {
                    break;
                }
                t += d * 0.9;
            }
            out[(v * W + u) as usize] = (t.min(wall) * ray.z * 1000.0).round() as u16;
        }
    }
    out
}

fn view(data: &[u16]) -> DepthView<'_> {
    DepthView::whole(W, H, data, intrinsics())
}

/// The arm's depth pixels (nearer than the wall) and their points.
fn arm_pixels(data: &[u16]) -> (Vec<(u32, u32)>, Vec<Vector3<f64>>) {
    let v = view(data);
    let mut pixels = Vec::new();
    let mut points = Vec::new();
    for y in 0..H {
        for x in 0..W {
            let z = data[(y * W + x) as usize] as f64 / 1000.0;
            if z < 2.1 {
                pixels.push((x, y));
                points.push(Vector3::from(v.deproject([x as f64, y as f64], z)));
            }
        }
    }
    (pixels, points)
}

fn perturbed() -> Params {
    perturb(&truth())
}

/// `x` moved by a few centimetres and about ten degrees in every parameter the arm has.
fn perturb(x: &Params) -> Params {
    let mut x = *x;
    let r = f64::to_radians;
    x[0] += 0.02;
    x[2] -= 0.03;
    x[Q] += r(8.0);
    x[Q + 1] -= r(10.0);
    x[Q + 2] += r(10.0);
    x[Q + 3] -= r(12.0);
    x[UPPER] += 0.02;
    x[FORE] -= 0.02;
    x[HAND_LEN] += 0.02;
    x
}

/// The truth's segment lengths, each held with standard deviation `sigma` (m).
fn true_lengths(sigma: f64) -> Lengths {
    Lengths {
        upper: (0.30, sigma),
        fore: (0.25, sigma),
        hand: (0.10, sigma),
    }
}

/// `terms` solved from `x0` with the test subject's torso and shape, with the round hand's
/// wrist held on the forearm's line as the estimator holds it.
fn solve_from(terms: &[&dyn Term], x0: &Params) -> super::solver::Solution {
    let terms = with_wrist(terms);
    solve(&terms, &anchor(), &shape(), x0, &SolverOptions::default()).unwrap()
}

/// `terms` and the round hand's wrist term.
fn with_wrist<'a>(terms: &[&'a dyn Term]) -> Vec<&'a dyn Term> {
    let mut t = terms.to_vec();
    t.push(&WristDeviation::HELD);
    t
}

/// Largest joint position error (m) between two parameter vectors.
fn joint_error(a: &Params, b: &Params) -> f64 {
    let (pa, pb) = (anchor().points(a).unwrap(), anchor().points(b).unwrap());
    (0..3).map(|k| (pa[k] - pb[k]).norm()).fold(0.0, f64::max)
}

/// Every row of `term` against central differences of its residuals.
fn check_jacobian(term: &dyn Term, x: &Params) {
    let a = anchor();
    let s = shape();
    let pose = ArmPose::new(&a, x, true).unwrap();
    let mut out = Residuals::new(true);
    term.evaluate(&pose, &s, &mut out);
    assert_eq!(out.values.len(), term.len(), "{}", term.name());
    let h = 1e-6;
    for i in 0..NP {
        let (mut hi, mut lo) = (*x, *x);
        hi[i] += h;
        lo[i] -= h;
        let eval = |x: &Params| {
            let p = ArmPose::new(&a, x, false).unwrap();
            let mut o = Residuals::new(false);
            term.evaluate(&p, &s, &mut o);
            o.values
        };
        let (rh, rl) = (eval(&hi), eval(&lo));
        for k in 0..out.values.len() {
            let fd = (rh[k] - rl[k]) / (2.0 * h);
            let an = out.rows[k][i];
            assert!(
                (fd - an).abs() <= 1e-4 * (1.0 + fd.abs()),
                "{} residual {k} parameter {i}: analytic {an}, finite difference {fd}",
                term.name()
            );
        }
    }
}

fn surface_of(data: &[u16]) -> Surface {
    let (_, points) = arm_pixels(data);
    Surface::new(points.into_iter().step_by(3).collect(), 0.01, 2.0, None)
}

#[test]
fn surface_term_recovers_the_pose_from_its_own_depth() {
    let data = render(&truth());
    let surface = surface_of(&data);
    assert!(
        surface.points.len() > 120,
        "{} points",
        surface.points.len()
    );
    check_jacobian(&surface, &perturbed());
    // The surface does not fix the lengths (a forearm pointing at the camera may continue
    // behind itself unseen): they are the calibration's, held here at the truth's.
    let lengths = true_lengths(0.005);
    let s = solve_from(&[&surface, &lengths], &perturbed());

    assert!(
        joint_error(&s.x, &truth()) < 0.01,
        "joints {:.3} m off",
        joint_error(&s.x, &truth())
    );
    for k in 0..4 {
        assert!(
            (s.x[Q + k] - truth()[Q + k]).abs().to_degrees() < 2.0,
            "q{}",
            k + 1
        );
    }
}

/// The truth's depth with a flat torso (the front of a chest at 1.56 m, from `x = −0.13` m to
/// the other side) where it is nearer than the arm and the wall.
fn render_with_torso(x: &Params) -> Vec<u16> {
    render_with_flank(x, 0.0)
}

/// The same torso with its flank beside the arm (`x < −0.09` m) turning away from the camera,
/// `slope` metres of depth per metre across.
fn render_with_flank(x: &Params, slope: f64) -> Vec<u16> {
    let intr = intrinsics();
    let mut data = render(x);
    for v in 0..H {
        for u in 0..W {
            let d = deproject_pixel_to_point(&intr, [u as f32, v as f32], 1.56);
            let (tx, ty) = (d[0] as f64, d[1] as f64);
            let torso = ((1.56 + slope * (-0.09 - tx).max(0.0)) * 1000.0).round() as u16;
            let z = &mut data[(v * W + u) as usize];
            if (-0.13..0.15).contains(&tx) && (-0.25..0.30).contains(&ty) && *z > torso {
                *z = torso;
            }
        }
    }
    data
}

/// The arm's points of a scene with a torso as the segmentation's band takes them: the arm and
/// a strip of the torso beside it (`x < −0.09` m), every other point; per point, its gap behind
/// the torso's surface fitted to the core away from the arm (`x > −0.05` m), and whether it
/// lies where the torso's flank may be (towards the centre from the test subject's shoulder).
/// `on_torso` marks the torso's points.
struct BesideTorso {
    points: Vec<Vector3<f64>>,
    gaps: Vec<f64>,
    flank: Vec<bool>,
}

fn beside_torso(data: &[u16], on_torso: impl Fn(&Vector3<f64>) -> bool) -> BesideTorso {
    let (_, all) = arm_pixels(data);
    let points: Vec<Vector3<f64>> = all
        .iter()
        .copied()
        .filter(|p| !on_torso(p) || p.x < -0.09)
        .step_by(2)
        .collect();
    let core: Vec<Vector3<f64>> = all
        .iter()
        .copied()
        .filter(|p| on_torso(p) && p.x > -0.05)
        .collect();
    let torso = crate::arm::torso::TorsoSurface::fit_points(&core, nalgebra::Vector2::x())
        .expect("torso surface");
    let shoulder = shoulder_hold().centre;
    BesideTorso {
        gaps: points.iter().map(|p| torso.gap(p)).collect(),
        flank: points
            .iter()
            .map(|p| torso.within_flank(p, &shoulder))
            .collect(),
        points,
    }
}

/// The test subject's shoulder held where it is (1 cm across its ray, 5 cm along).
fn shoulder_hold() -> ShoulderAnchor {
    ShoulderAnchor {
        centre: Vector3::new(-0.18, -0.23, 1.6),
        across_sigma_m: 0.01,
        along_sigma_m: 0.05,
    }
}

#[test]
fn surface_term_leaves_the_torso_beside_the_arm_to_the_torso() {
    let data = render_with_torso(&truth());
    // What a segmentation band takes: the arm and a strip of the chest beside it (4 cm).
    let chest = |p: &Vector3<f64>| (p.z - 1.56).abs() < 1e-3;
    let BesideTorso {
        points,
        gaps,
        flank,
    } = beside_torso(&data, chest);
    let strip = points.iter().filter(|p| chest(p)).count();
    assert!(strip > 30, "{strip} chest points beside the arm");
    assert!(gaps.iter().filter(|g| g.abs() < 1e-3).count() >= strip);
    let lengths = true_lengths(0.005);
    let hold = shoulder_hold();
    let torso = |gaps| TorsoAlternative {
        gaps,
        flank: &flank,
        prior: 1.0,
        flank_sigma_m: crate::arm::torso::flank_sigma_m(Some(0.36)).unwrap(),
    };
    let fit = |torso: Option<TorsoAlternative>| {
        let surface = Surface::new(points.clone(), 0.01, 2.0, torso);
        solve_from(&[&surface, &lengths, &hold], &perturbed())
    };
    let with = fit(Some(torso(&gaps)));
    let without = fit(None);
    let (e_with, e_without) = (
        joint_error(&with.x, &truth()),
        joint_error(&without.x, &truth()),
    );
    // The chest strip costs the true arm nothing once the torso can take it...
    assert!(e_with < 0.01, "with the torso: joints {e_with:.3} m off");
    // ... and without the torso it pulls the arm onto the chest.
    assert!(
        e_without > 2.0 * e_with.max(0.005),
        "without the torso: {e_without:.3} m off"
    );
    // The capped points give the arm no pull: the Jacobian still matches finite differences
    // away from the switch.
    check_jacobian(
        &Surface::new(points.clone(), 0.01, 2.0, Some(torso(&gaps))),
        &truth(),
    );
}

#[test]
fn a_flank_behind_the_torsos_surface_is_left_to_the_torso() {
    // The config-2 arm, its elbow hidden behind the forearm, hangs beside a torso whose flank
    // turns 3 cm away over its last 4 cm; the surface fitted to the flat core does not follow
    // it, so the strip the segmentation takes beside the arm lies 0–3 cm behind the surface.
    let data = render_with_flank(&forearm_at_camera(), 0.75);
    let on_torso = |p: &Vector3<f64>| p.z < 1.595 && p.x > -0.13;
    let BesideTorso {
        points,
        gaps,
        flank,
    } = beside_torso(&data, on_torso);
    let behind = gaps.iter().filter(|g| (0.01..0.04).contains(*g)).count();
    assert!(
        behind > 15,
        "{behind} flank points 1–4 cm behind the surface"
    );
    let lengths = true_lengths(0.005);
    let hold = shoulder_hold();
    // The strip lies between the torso's centre and the shoulder (x = −0.18 m): the flank's
    // place; the arm beyond it is not.
    let strip = |p: &Vector3<f64>| on_torso(p) && p.x < -0.09;
    assert!(points.iter().zip(&flank).all(|(p, f)| !strip(p) || *f));
    assert!(points.iter().zip(&flank).any(|(p, f)| p.x < -0.19 && !f));
    let fit = |flank_sigma_m| {
        let torso = TorsoAlternative {
            gaps: &gaps,
            flank: &flank,
            prior: 1.0,
            flank_sigma_m,
        };
        let surface = Surface::new(points.clone(), 0.01, 2.0, Some(torso));
        let s = solve_from(&[&surface, &lengths, &hold], &perturb(&forearm_at_camera()));
        joint_error(&s.x, &forearm_at_camera())
    };
    // Behind the surface the torso may be anywhere within its half depth: the flank costs the
    // true arm nothing...
    let flank = fit(crate::arm::torso::flank_sigma_m(Some(0.36)).unwrap());
    assert!(
        flank < 0.005,
        "with the flank's spread: joints {flank:.4} m off"
    );
    // ... where held to the points' noise, the torso leaves the flank to the arm, which moves
    // onto it.
    let noise = fit(0.01);
    assert!(
        noise > 0.005 && noise > 4.0 * flank,
        "with the noise alone: {noise:.4} m off (with the flank's spread {flank:.4})"
    );
}

#[test]
fn free_space_term_is_zero_at_the_truth_and_pulls_the_arm_into_its_silhouette() {
    let data = render(&truth());
    let (pixels, _) = arm_pixels(&data);
    let depth = view(&data);
    let free = FreeSpace {
        depth: &depth,
        map: DistanceMap::new(&pixels, 30).unwrap(),
        samples: 6,
        margin_m: 0.03,
        sigma_m: 0.01,
        kernel: 2.0,
    };
    let cost = |x: &Params| {
        let pose = ArmPose::new(&anchor(), x, false).unwrap();
        let mut o = Residuals::new(false);
        free.evaluate(&pose, &shape(), &mut o);
        o.cost_from(0)
    };
    assert_eq!(cost(&truth()), 0.0);
    // The arm swung sideways (abduction) and folded: much of it over the wall.
    let mut x0 = truth();
    x0[Q] += 25f64.to_radians();
    x0[Q + 3] -= 30f64.to_radians();
    assert!(cost(&x0) > 10.0, "cost {}", cost(&x0));
    check_jacobian(&free, &x0);
    // Free space alone leaves the depth along the rays open: hold the shoulder and lengths.
    let hold = ShoulderAnchor {
        centre: Vector3::new(-0.18, -0.23, 1.6),
        across_sigma_m: 0.005,
        along_sigma_m: 0.005,
    };
    let lengths = true_lengths(0.005);
    let s = solve_from(&[&free, &hold, &lengths], &x0);
    // Inside the silhouette the term is satisfied.
    assert!(
        cost(&s.x) < 0.05 * cost(&x0),
        "{} → {}",
        cost(&x0),
        cost(&s.x)
    );
    // (Alone it only needs the model inside the silhouette: the rest of the way is the
    // surface term's.)
    assert!(
        (s.x[Q] - truth()[Q]).abs() < (x0[Q] - truth()[Q]).abs() - 3f64.to_radians(),
        "q1 {:.1}° → {:.1}°, truth {:.1}°",
        x0[Q].to_degrees(),
        s.x[Q].to_degrees(),
        truth()[Q].to_degrees()
    );
}

fn project(p: &Vector3<f64>) -> [f64; 2] {
    let i = intrinsics();
    let px = crate::camera::project_point_to_pixel(&i, [p.x as f32, p.y as f32, p.z as f32]);
    [px[0] as f64, px[1] as f64]
}

#[test]
fn keypoints_term_brings_the_joints_onto_their_keypoints() {
    let pose = ArmPose::new(&anchor(), &truth(), false).unwrap();
    let targets = [SHOULDER, ELBOW, WRIST].map(|k| {
        Some(KeypointTarget {
            pixel: project(&pose.points[k]),
            weight: 1.0,
        })
    });
    let term = Keypoints {
        intrinsics: intrinsics(),
        targets,
        sigma_m: 0.01,
        hidden_weight: 0.2,
    };
    check_jacobian(&term, &perturbed());
    // Six residuals do not fix ten parameters: hold the lengths and the shoulder's depth.
    let lengths = true_lengths(0.002);
    let depth = ShoulderAnchor {
        centre: pose.points[SHOULDER],
        across_sigma_m: 10.0,
        along_sigma_m: 0.002,
    };
    let s = solve_from(&[&term, &lengths, &depth], &perturbed());
    let fitted = ArmPose::new(&anchor(), &s.x, false).unwrap();
    for k in [SHOULDER, ELBOW, WRIST] {
        let (a, b) = (project(&fitted.points[k]), targets[k].unwrap().pixel);
        assert!(
            (a[0] - b[0]).hypot(a[1] - b[1]) < 0.5,
            "joint {k}: {a:?} vs {b:?}"
        );
    }
}

#[test]
fn a_forearm_pointing_at_the_camera_hides_the_elbow() {
    let a = anchor();
    let s = shape();
    // Upper arm down, forearm straight at the camera (B's x is −z of the camera here).
    let pose = ArmPose::new(&a, &forearm_at_camera(), false).unwrap();
    assert!(pose.points[WRIST].z < pose.points[ELBOW].z - 0.2);
    // Both the elbow and the wrist are behind the hand; the shoulder is in plain view.
    assert!(hidden(&pose, &s, ELBOW) && hidden(&pose, &s, WRIST));
    assert!(!hidden(&pose, &s, SHOULDER));
    // Hanging straight down, nothing hides anything.
    let down = [
        -0.18, -0.23, 1.6, 0.0, 0.0, 0.0, 0.0, 0.30, 0.25, 0.10, 0.0, 0.0,
    ];
    let pose = ArmPose::new(&a, &down, false).unwrap();
    assert!(!(0..3).any(|k| hidden(&pose, &s, k)));
}

#[test]
fn lengths_limits_temporal_and_shoulder_terms_pull_to_their_targets() {
    let x0 = perturbed();
    let lengths = Lengths {
        upper: (0.31, 0.01),
        fore: (0.24, 0.01),
        hand: (0.10, 0.01),
    };
    let limits = Limits::default();
    let prior = ArmPose::new(&anchor(), &truth(), false).unwrap();
    let temporal = Temporal {
        previous: [prior.points[0], prior.points[1], prior.points[2]],
        sigma_m: 0.02,
    };
    let shoulder = ShoulderAnchor {
        centre: Vector3::new(-0.17, -0.22, 1.62),
        across_sigma_m: 0.01,
        along_sigma_m: 0.03,
    };
    for t in [&lengths as &dyn Term, &limits, &temporal, &shoulder] {
        check_jacobian(t, &x0);
    }
    // Each with the other held loosely (the solver wants as many residuals as parameters).
    let loose_temporal = Temporal {
        sigma_m: 1.0,
        ..temporal
    };
    let s = solve_from(&[&lengths, &loose_temporal], &x0);
    assert!((s.x[UPPER] - 0.31).abs() < 1e-3 && (s.x[FORE] - 0.24).abs() < 1e-3);
    assert!((s.x[HAND_LEN] - 0.10).abs() < 1e-3);
    let loose_lengths = Lengths {
        upper: (0.31, 1.0),
        fore: (0.24, 1.0),
        hand: (0.10, 1.0),
    };
    let s = solve_from(&[&temporal, &loose_lengths], &x0);
    assert!(
        joint_error(&s.x, &truth()) < 1e-3,
        "{}",
        joint_error(&s.x, &truth())
    );
    let s = solve_from(&[&shoulder, &lengths, &loose_temporal], &x0);
    assert!((s.pose.points[SHOULDER] - shoulder.centre).norm() < 1e-4);
    // An elbow bent backwards returns to the range of motion.
    let mut hyper = truth();
    hyper[Q + 3] = -20f64.to_radians();
    check_jacobian(&limits, &hyper);
    let s = solve_from(&[&limits, &lengths, &shoulder], &hyper);
    assert!(
        s.x[Q + 3] > -0.5f64.to_radians(),
        "q4 {}",
        s.x[Q + 3].to_degrees()
    );
}

/// The surface term of `clean`'s points, each moved by isotropic Gaussian noise of `noise_m`
/// per axis (drawn from `rng`), assuming `sigma_m`; Gaussian noise has no outliers to
/// discount, so the kernel is made wide enough to be quadratic.
fn noisy_surface(
    clean: &[u16],
    noise_m: f64,
    rng: &mut crate::synth::noise::Rng,
    sigma_m: f64,
) -> Surface {
    let mut surface = surface_of(clean);
    for p in surface.points.iter_mut() {
        *p += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise_m;
    }
    surface.sigma_m = sigma_m;
    surface.kernel = 100.0;
    surface
}

/// The covariance is scaled by the residuals' variance factor: it follows how far the points
/// actually scatter about the model, not the surface term's assumed tolerance.
#[test]
fn the_covariance_follows_the_points_scatter_not_the_assumed_sigma() {
    let clean = render(&truth());
    let lengths = true_lengths(0.01);
    let var = |noise_m: f64, sigma_m: f64| {
        let mut rng = crate::synth::noise::Rng::new(3);
        let surface = noisy_surface(&clean, noise_m, &mut rng, sigma_m);
        let sol = solve_from(&[&surface, &lengths], &truth());
        sol.covariance.unwrap()[(Q + 1, Q + 1)]
    };
    let (base, noisier, tighter) = (var(0.004, 0.015), var(0.008, 0.015), var(0.004, 0.0075));
    // Twice the scatter: four times the variance (the lengths' prior takes a little).
    assert!(
        (3.0..5.0).contains(&(noisier / base)),
        "{noisier} vs {base}"
    );
    // Half the assumed σ, same points: the same variance.
    assert!((tighter / base - 1.0).abs() < 0.25, "{tighter} vs {base}");
}

/// The variance factor is the points' actual scatter over the surface term's assumed σ: the
/// logged `fit_residual` (its square root) reads 0.5 when the depth scatters half as far as the
/// energy allows.
#[test]
fn the_variance_factor_is_the_scatter_over_the_assumed_sigma() {
    let clean = render(&truth());
    let lengths = true_lengths(0.01);
    for noise_m in [0.003, 0.0075] {
        let mut rng = crate::synth::noise::Rng::new(5);
        let surface = noisy_surface(&clean, noise_m, &mut rng, 0.015);
        let s = solve_from(&[&surface, &lengths], &truth())
            .variance_factor
            .unwrap()
            .sqrt();
        // Isotropic noise moves a point off the surface by its normal component: σ per axis.
        let expected = noise_m / 0.015;
        assert!(
            (s / expected - 1.0).abs() < 0.15,
            "noise {noise_m}: s {s:.3}, expected {expected:.3}"
        );
    }
}

/// The fit's covariance, carried to r and l (`assess::uncertainty`), against the spread of r
/// and l over repeated noise draws of the same pose's points (isotropic, the surface term's
/// noise model; depth noise along the viewing rays moves a point off an oblique surface by
/// less, so there the logged σ is conservative); and σ_r/σ_l growing as the elbow
/// straightens (the paper's claim, frame by frame).
#[test]
fn covariance_carried_to_r_and_l_matches_the_spread_over_noise_draws() {
    use crate::assess::uncertainty::{radii_at, radius_sigmas};
    use crate::kinematics::{ArmModel, ArmModelKind};
    use crate::synth::noise::Rng;
    let noise_m = 0.006;
    let arm = ArmModel {
        side: Side::Right,
        upper: 0.30,
        fore: 0.25,
        hand: crate::kinematics::arm::DEFAULT_HAND_M,
    };
    // ν: the subject's left, horizontal (B's y), where r and l differ.
    let nu = Vector3::new(0.0, 1.0, 0.0);
    let mut ratio = Vec::new();
    for elbow_deg in [80.0, 25.0] {
        let mut x_true = truth();
        x_true[Q + 3] = f64::to_radians(elbow_deg);
        let clean = render(&x_true);
        let lengths = true_lengths(0.002);
        let (mut rs, mut ls) = (Vec::new(), Vec::new());
        let mut predicted = None;
        let mut rng = Rng::new(11);
        for draw in 0..40 {
            let surface = noisy_surface(&clean, noise_m, &mut rng, noise_m);
            let s = solve_from(&[&surface, &lengths], &x_true);
            let q = [s.x[Q], s.x[Q + 1], s.x[Q + 2], s.x[Q + 3]];
            let (r, l) = radii_at(&arm, ArmModelKind::Full, &q, &nu).unwrap();
            rs.push(r);
            ls.push(l);
            if draw == 0 {
                let c = s.covariance.unwrap();
                let cov = nalgebra::Matrix4::from_fn(|i, j| c[(Q + i, Q + j)]);
                predicted = Some(radius_sigmas(&arm, ArmModelKind::Full, &q, &nu, &cov).unwrap());
            }
        }
        let sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        let p = predicted.unwrap();
        let (sr, sl) = (p.sigma_r.unwrap(), p.sigma_l);
        for (name, predicted, spread) in [("r", sr, sd(&rs)), ("l", sl, sd(&ls))] {
            assert!(
                (predicted / spread - 1.0).abs() < 0.3,
                "elbow {elbow_deg}°: σ_{name} {predicted:.5} predicted, {spread:.5} over draws"
            );
        }
        ratio.push(sr / sl);
    }
    assert!(ratio[1] > ratio[0], "σ_r/σ_l {ratio:?} (elbow 80°, 25°)");
}

/// A shoulder whose deltoid stands out in front of a slim upper arm (the shoulder's sphere
/// sized from the breadth, 6.1 cm, against the upper arm's 4.8 cm): with the breadth the fit
/// puts the joint centre where it is; with a shape that only knows the upper arm's radius the
/// deltoid's surface pulls the shoulder towards the camera, tilting the upper arm.
#[test]
fn the_shoulder_sphere_from_the_breadth_keeps_the_shoulder_at_its_depth() {
    let a = anchor();
    let breadth = (a.points.r_shoulder.unwrap() - a.points.l_shoulder.unwrap()).norm();
    let deltoid = shape().with_shoulder_breadth(Some(breadth));
    assert!(deltoid.shoulder_radius > shape().upper_radius.0 + 0.01);
    let data = render_shape(&truth(), &deltoid);
    let (_, points) = arm_pixels(&data);
    let surface = Surface::new(points.into_iter().step_by(2).collect(), 0.01, 2.0, None);
    let lengths = true_lengths(0.005);
    let truth_s = a.points(&truth()).unwrap()[SHOULDER];
    let fit = |shape: &ArmShape| {
        // As the estimator anchors it: the surface seen at the shoulder's pixel, one sphere
        // radius in front of the centre, placed back by that shape's radius.
        let ray = truth_s.normalize();
        let seen = truth_s - ray * deltoid.shoulder_radius;
        let anchor_term = ShoulderAnchor {
            centre: seen + ray * shape.shoulder_radius,
            across_sigma_m: 0.01,
            along_sigma_m: 0.05,
        };
        let terms: [&dyn Term; 3] = [&surface, &lengths, &anchor_term];
        solve(
            &with_wrist(&terms),
            &a,
            shape,
            &perturbed(),
            &SolverOptions::default(),
        )
        .unwrap()
    };
    let along = |x: &Params| (a.points(x).unwrap()[SHOULDER] - truth_s).dot(&truth_s.normalize());
    let with = fit(&deltoid);
    assert!(
        along(&with.x).abs() < 0.005,
        "with the breadth: shoulder {:+.3} m along its ray",
        along(&with.x)
    );
    assert!((with.x[Q + 1] - truth()[Q + 1]).abs().to_degrees() < 1.5);
    let without = fit(&shape());
    assert!(
        along(&without.x) < along(&with.x) - 0.004,
        "without: shoulder {:+.3} m along its ray",
        along(&without.x)
    );
}

/// Upper arm hanging, elbow bent 90° with the forearm straight at the camera (config 2).
fn forearm_at_camera() -> Params {
    let r = f64::to_radians;
    [
        -0.18,
        -0.23,
        1.6,
        0.0,
        0.0,
        0.0,
        r(90.0),
        0.30,
        0.25,
        0.10,
        0.0,
        0.0,
    ]
}

/// Upper arm flexed 70° towards the camera, elbow bent 20° (config 1).
fn reaching() -> Params {
    let r = f64::to_radians;
    [
        -0.18,
        -0.23,
        1.6,
        r(5.0),
        r(70.0),
        0.0,
        r(20.0),
        0.30,
        0.25,
        0.10,
        0.0,
        0.0,
    ]
}

#[test]
fn an_upper_arm_pointing_at_the_camera_covers_the_shoulder() {
    let a = anchor();
    let s = shape();
    let pose = ArmPose::new(&a, &reaching(), false).unwrap();
    assert!(pose.points[ELBOW].z < pose.points[SHOULDER].z - 0.2);
    assert!(covered(&pose, &s, SHOULDER, 0.015));
    // A forearm at the camera under a hanging upper arm leaves the shoulder in view.
    let pose = ArmPose::new(&a, &forearm_at_camera(), false).unwrap();
    assert!(!covered(&pose, &s, SHOULDER, 0.015));
}

/// The symmetry term alone: its row against finite differences, and the shoulder brought to
/// the other shoulder's height along the torso's line (and nothing else moved by it).
#[test]
fn symmetry_term_brings_the_shoulder_to_the_other_shoulders_height() {
    let a = anchor();
    let up = Vector3::new(0.0, -1.0, 0.0);
    let other = a.points.l_shoulder.unwrap() + up * 0.02;
    let symmetry = ShoulderSymmetry {
        other,
        up,
        height_sigma_m: 0.01,
    };
    check_jacobian(&symmetry, &perturbed());
    let prior = ArmPose::new(&a, &truth(), false).unwrap();
    let loose = Temporal {
        previous: [prior.points[0], prior.points[1], prior.points[2]],
        sigma_m: 0.5,
    };
    let s = solve_from(&[&symmetry, &loose], &perturbed());
    let height = (s.pose.points[SHOULDER] - other).dot(&up);
    assert!(height.abs() < 1e-3, "height {height:+.4} m");
}

/// With the upper arm pointing at the camera, a shoulder keypoint 1.7 cm low and held to its
/// ray slides the shoulder forward and down along the upper arm (the depth cannot say where
/// along it the joint is). Held only as loosely as any covered keypoint, with the other
/// shoulder's height, the fit puts it back.
#[test]
fn a_covered_shoulder_is_placed_by_the_other_shoulders_height_not_its_keypoint() {
    let a = anchor();
    let breadth = (a.points.r_shoulder.unwrap() - a.points.l_shoulder.unwrap()).norm();
    let s = shape().with_shoulder_breadth(Some(breadth));
    let x = reaching();
    let data = render_shape(&x, &s);
    let truth_s = a.points(&x).unwrap()[SHOULDER];
    // On a body the shoulder's sphere continues into the chest and the trapezius, and the
    // segmentation leaves those to the torso: the arm's points begin past the sphere.
    let (_, points) = arm_pixels(&data);
    let points: Vec<_> = points
        .into_iter()
        .filter(|p| (p - truth_s).norm() > s.shoulder_radius + 0.03)
        .step_by(2)
        .collect();
    let surface = Surface::new(points, 0.01, 2.0, None);
    let lengths = Lengths {
        upper: (0.30, 0.025),
        fore: (0.25, 0.025),
        hand: (0.10, 0.02),
    };
    // The keypoint 1.7 cm low (image down is +y here), at the depth seen along its ray.
    let low = truth_s + Vector3::new(0.0, 0.017, 0.0);
    let anchor_at = |across: f64| ShoulderAnchor {
        centre: low,
        across_sigma_m: across,
        along_sigma_m: 0.05,
    };
    let symmetry = ShoulderSymmetry {
        other: a.points.l_shoulder.unwrap(),
        up: Vector3::new(0.0, -1.0, 0.0),
        height_sigma_m: 0.01,
    };
    let mut start = x;
    start[Q + 1] -= 0.1;
    let fit = |terms: &[&dyn Term]| {
        solve(
            &with_wrist(terms),
            &a,
            &s,
            &start,
            &SolverOptions::default(),
        )
    };
    let err = |sol: &super::solver::Solution| (sol.pose.points[SHOULDER] - truth_s).norm();
    let tight = anchor_at(0.01);
    let held = fit(&[&surface, &lengths, &tight]).unwrap();
    let loose = anchor_at(0.04);
    let placed = fit(&[&surface, &lengths, &loose, &symmetry]).unwrap();
    let q1_error = |sol: &super::solver::Solution| (sol.x[Q] - x[Q]).abs().to_degrees();
    // Measured: held 1.6 cm off with 7.3° of q1; placed 0.9 mm off with 0.4°.
    assert!(
        err(&held) > 0.01 && q1_error(&held) > 4.0,
        "held: {:.3} m, q1 {:.1}° off (the slide this test is about did not happen)",
        err(&held),
        q1_error(&held)
    );
    assert!(
        err(&placed) < 0.005 && q1_error(&placed) < 1.0,
        "placed: {:.3} m, q1 {:.1}° off",
        err(&placed),
        q1_error(&placed)
    );
}

/// The symmetry term compares with the other shoulder only where it was measured in depth: not
/// one the arm assessed before fitted (`--arm both`: measured to pass that fit's error on),
/// placed by constraints, or missing.
#[test]
fn the_symmetry_term_takes_only_a_measured_other_shoulder() {
    use crate::arm::{ArmInput, ArmJoints, DepthSource, Keypoint3d, Length, LengthSource};
    use crate::pose::{Body25, Joint};
    let depth = vec![2000u16; (W * H) as usize];
    let view = view(&depth);
    let body = Body25::default();
    let at = |x: f64, y: f64, z: f64, source| Keypoint3d {
        position: Some([x, y, z]),
        source,
        samples: 9,
    };
    let length = |m| Length {
        m,
        source: LengthSource::Default,
    };
    let estimator = super::DenseEstimator::default();
    for (source, expected) in [
        (DepthSource::Measured, true),
        (DepthSource::Fitted, false),
        (DepthSource::Constrained, false),
        (DepthSource::Missing, false),
    ] {
        let mut skeleton = crate::arm::Skeleton3d::from_fn(|_| Keypoint3d::MISSING);
        skeleton[Joint::Neck] = at(0.0, -0.25, 1.6, DepthSource::Measured);
        skeleton[Joint::MidHip] = at(0.0, 0.25, 1.6, DepthSource::Measured);
        skeleton[Joint::RShoulder] = at(-0.18, -0.23, 1.6, source);
        let input = ArmInput {
            side: Side::Left,
            joints: ArmJoints::of(Side::Left),
            body: &body,
            skeleton: &skeleton,
            depth: &view,
            torso: None,
            upper_arm: length(0.30),
            forearm: length(0.25),
            shoulder_breadth: None,
            up: Vector3::new(0.0, -1.0, 0.0),
            hand: None,
        };
        let term = estimator.symmetry(&input);
        assert_eq!(term.is_some(), expected, "{source:?}");
        if let Some(t) = term {
            assert_eq!(t.other, Vector3::new(-0.18, -0.23, 1.6));
            // Mid-hip to neck: up the image.
            assert!((t.up - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        }
    }
}

/// The config-2 arm with an open palm 11 cm long, bent 25° back at the wrist and turned 15°
/// aside (its two deviations, [`HAND_DEV`]).
fn palm_bent() -> Params {
    let mut x = forearm_at_camera();
    x[HAND_LEN] = 0.11;
    x[HAND_DEV] = 25f64.to_radians();
    x[HAND_DEV + 1] = -15f64.to_radians();
    x
}

/// The flat hand of `x` as the estimator would build it from the pose model's knuckles: the
/// knuckle line across the palm's far end, 30° off the camera's horizontal; the palm's shape
/// in that line's plane, the knuckles' viewing ray, and their midpoint in 3-D.
fn palm_of(x: &Params) -> (ArmShape, KnuckleRay, Vector3<f64>) {
    let pose = ArmPose::new(&anchor(), x, false).unwrap();
    let (w, h) = (pose.points[WRIST], pose.points[HAND]);
    let across = (h - w).cross(&Vector3::new(0.5, -1.0, 0.0)).normalize();
    let half = PALM_HALF_WIDTH_SHARE * (h - w).norm();
    let (index, pinky) = (h + across * half, h - across * half);
    let normal = Palm::knuckle_plane(&index.normalize(), &pinky.normalize()).unwrap();
    let ray = KnuckleRay {
        ray: h.normalize(),
        sigma_rad: 15f64.to_radians(),
        weight: 1.0,
    };
    (shape().with_palm(0.25, Some(normal)), ray, h)
}

/// Angle (deg) between the hand axes (wrist to hand end) of two parameter vectors.
fn hand_axis_error(a: &Params, b: &Params) -> f64 {
    let axis = |x: &Params| {
        let p = anchor().points(x).unwrap();
        (p[HAND] - p[WRIST]).normalize()
    };
    axis(a).angle(&axis(b)).to_degrees()
}

#[test]
fn a_flat_palm_bent_at_the_wrist_is_recovered_from_its_depth_and_knuckles() {
    let truth = palm_bent();
    let (palm, ray, knuckles) = palm_of(&truth);
    let data = render_shape(&truth, &palm);
    let surface = surface_of(&data);
    let point = KnucklePoint {
        point: knuckles,
        sigma_m: 0.02,
    };
    let lengths = Lengths {
        upper: (0.30, 0.005),
        fore: (0.25, 0.005),
        hand: (0.10, 0.03),
    };
    let mut x0 = perturb(&truth);
    x0[HAND_DEV] -= 20f64.to_radians();
    x0[HAND_DEV + 1] += 15f64.to_radians();
    let terms: [&dyn Term; 5] = [&surface, &lengths, &WristDeviation::PALM, &ray, &point];
    let s = solve(&terms, &anchor(), &palm, &x0, &SolverOptions::default()).unwrap();
    let e = joint_error(&s.x, &truth);
    assert!(e < 0.005, "joints {e:.3} m off");
    for k in [0, 1, 3] {
        let d = (s.x[Q + k] - truth[Q + k]).abs().to_degrees();
        assert!(d < 2.0, "q{} {d:.2}° off", k + 1);
    }
    let a = hand_axis_error(&s.x, &truth);
    assert!(a < 2.0, "hand axis {a:.2}° off");

    // The round hand on the same depth must cover the bent palm with the forearm's line: it
    // drags the wrist and bends the elbow (2 cm and 6.5° here).
    let terms: [&dyn Term; 3] = [&surface, &lengths, &WristDeviation::HELD];
    let round = solve(&terms, &anchor(), &shape(), &x0, &SolverOptions::default()).unwrap();
    let e = joint_error(&round.x, &truth);
    assert!(e > 0.01, "the round hand's joints are only {e:.3} m off");
}

#[test]
fn each_hand_term_alone_turns_the_hand_where_it_says() {
    // The joints held where they are (temporal, lengths); only the hand is free to turn.
    let truth = palm_bent();
    let (_, ray, knuckles) = palm_of(&truth);
    let pose = ArmPose::new(&anchor(), &truth, false).unwrap();
    let hold = [
        &Temporal {
            previous: [pose.points[0], pose.points[1], pose.points[2]],
            sigma_m: 0.001,
        } as &dyn Term,
        &Lengths {
            upper: (0.30, 0.001),
            fore: (0.25, 0.001),
            hand: (0.11, 0.001),
        },
    ];
    let mut x0 = truth;
    x0[HAND_DEV] = 0.0;
    x0[HAND_DEV + 1] = 0.0;
    let from = hand_axis_error(&x0, &truth);
    assert!(from > 25.0, "start {from:.1}° off");
    let solve_with = |term: &dyn Term, wrist: &WristDeviation| {
        let mut terms = hold.to_vec();
        terms.extend([term, wrist as &dyn Term]);
        solve(&terms, &anchor(), &shape(), &x0, &SolverOptions::default()).unwrap()
    };
    let free = WristDeviation { sigma_rad: 100.0 };

    // The knuckles' point: the axis passes through it, which fixes both deviations.
    let point = KnucklePoint {
        point: knuckles,
        sigma_m: 0.02,
    };
    check_jacobian(&point, &x0);
    let s = solve_with(&point, &free);
    let a = hand_axis_error(&s.x, &truth);
    assert!(a < 0.5, "knuckle point: hand axis {a:.2}° off");

    // The knuckles' ray: the axis turns into the plane of the ray and the wrist, the least
    // turn that does (the ray says nothing of how far along it the knuckles are). Its row
    // leaves out the plane's own turn with the wrist, so it is checked against finite
    // differences of the hand end alone, in `energy::hand`.
    let s = solve_with(&ray, &free);
    let p = anchor().points(&s.x).unwrap();
    let normal = ray.ray.cross(&p[WRIST]).normalize();
    let out_of_plane = (p[HAND] - p[WRIST])
        .normalize()
        .dot(&normal)
        .asin()
        .to_degrees();
    assert!(
        out_of_plane.abs() < 0.1,
        "{out_of_plane:.3}° out of the plane"
    );
    let p0 = anchor().points(&x0).unwrap();
    let start = (p0[HAND] - p0[WRIST])
        .normalize()
        .dot(&normal)
        .asin()
        .to_degrees();
    assert!(
        start.abs() > 5.0,
        "the start was already {start:.2}° from the plane"
    );

    // The wrist: the palm's range lets the knuckles turn the hand; a round hand's stays put.
    check_jacobian(&WristDeviation::PALM, &truth);
    let s = solve_with(&point, &WristDeviation::PALM);
    let a = hand_axis_error(&s.x, &truth);
    assert!(a < 2.0, "palm: hand axis {a:.2}° off");
    let s = solve_with(&point, &WristDeviation::HELD);
    for i in [HAND_DEV, HAND_DEV + 1] {
        assert!(
            s.x[i].abs().to_degrees() < 0.01,
            "held: {:.3}°",
            s.x[i].to_degrees()
        );
    }
}
