//! Model-based placement of the elbow and wrist along their viewing rays.
//!
//! When the forearm points at the camera, the pixels of the elbow and of the wrist both show
//! the hand or forearm in front of them, and the upper-arm length alone barely fixes the elbow:
//! with the upper arm across the image the elbow ray is nearly tangent to the sphere of
//! upper-arm length around the shoulder, so a 9 cm error in range changes that length by only a
//! few millimetres. What *does* carry the information is the depth seen along the whole arm.
//!
//! So the arm is modelled as three capsules — upper arm (shoulder–elbow), forearm
//! (elbow–wrist) and hand (continuing the forearm beyond the wrist) — and the elbow and wrist
//! ranges `(te, tw)` are chosen so that the first surface each probe ray hits on the model
//! matches the depth measured at that probe's pixel (probes along the 2-D skeleton from the
//! shoulder through the elbow to the wrist), with the segment lengths and the previous frame as
//! soft priors. A measured surface nearer than the model (an unmodelled occluder) costs little;
//! one farther than the model (the model would hide it) costs fully.

use nalgebra::Vector3;
use serde::Serialize;

/// Capsule radii and hand extent (m): typical adult values, not fitted to any capture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmShape {
    /// Upper-arm radius.
    pub upper_radius: f64,
    /// Forearm radius.
    pub fore_radius: f64,
    /// Hand radius (half the palm's thickness/width blend).
    pub hand_radius: f64,
    /// Wrist centre to the hand capsule's far centre, along the forearm direction.
    pub hand_length: f64,
}

impl Default for ArmShape {
    fn default() -> Self {
        ArmShape {
            upper_radius: 0.045,
            fore_radius: 0.04,
            hand_radius: 0.04,
            hand_length: 0.08,
        }
    }
}

/// One probe: a unit viewing ray and the range (m, along the ray) of the surface measured at its
/// pixel, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    /// Unit ray from the camera centre.
    pub ray: Vector3<f64>,
    /// Measured surface range along the ray.
    pub range: Option<f64>,
}

/// What the fit knows about one arm in one frame.
#[derive(Debug, Clone)]
pub struct ArmObservation {
    /// Shoulder centre (camera frame, m): its own depth pushed to the joint centre.
    pub shoulder: Vector3<f64>,
    /// When set, the shoulder may slide along its ray: the measured surface range at its pixel.
    /// It cannot be nearer than its surface plus its offset (tight), but may be farther (loose:
    /// the raised upper arm in front of it hides it).
    pub shoulder_surface: Option<f64>,
    /// Measured surface range at the wrist's pixel: the wrist can hide behind its own hand,
    /// but not by more than a hand's length ([`MAX_BEHIND_HAND_M`]).
    pub wrist_surface: Option<f64>,
    /// Unit ray through the elbow's pixel.
    pub elbow_ray: Vector3<f64>,
    /// Unit ray through the wrist's pixel.
    pub wrist_ray: Vector3<f64>,
    /// Depth probes along the 2-D arm.
    pub probes: Vec<Probe>,
}

/// Soft priors of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPriors {
    /// Upper-arm length (m) and its standard deviation.
    pub upper: (f64, f64),
    /// Forearm length (m) and its standard deviation.
    pub fore: (f64, f64),
    /// Previous frame's `(te, tw)`, if any, and the standard deviation of a frame's change.
    pub previous: Option<((f64, f64), f64)>,
    /// Depth noise (m) of a probe.
    pub depth_sigma: f64,
}

/// The fitted shoulder and the ranges along the elbow and wrist rays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFit {
    /// Shoulder centre (m): the observation's, or moved along its ray.
    pub shoulder: Vector3<f64>,
    /// Elbow range (m).
    pub elbow_range: f64,
    /// Wrist range (m).
    pub wrist_range: f64,
}

/// First range `t > 0` at which the ray `t·d` (unit `d`) enters the capsule of radius `rho`
/// around segment `a`–`b`; `None` when it misses. The capsule is convex, so its entry is the
/// earliest entry into its cylinder or either end sphere.
pub fn ray_capsule(d: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>, rho: f64) -> Option<f64> {
    // Most probe rays miss most capsules: reject those that miss the bounding sphere (which
    // holds the capsule, slightly inflated against rounding) before the exact tests.
    let centre = (a + b) * 0.5;
    let bound = ((b - a).norm() * 0.5 + rho) * (1.0 + 1e-9) + 1e-12;
    let along = d.dot(&centre);
    if along + bound < 0.0 || centre.norm_squared() - along * along > bound * bound {
        return None;
    }
    let mut best: Option<f64> = None;
    let mut keep = |t: f64| {
        if t > 0.0 && t.is_finite() && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    for c in [a, b] {
        let dc = d.dot(c);
        let disc = dc * dc - c.norm_squared() + rho * rho;
        if disc >= 0.0 {
            keep(dc - disc.sqrt());
        }
    }
    let axis = b - a;
    let len = axis.norm();
    if len > 1e-9 {
        let u = axis / len;
        let w = -a;
        let dp = d - u * d.dot(&u);
        let wp = w - u * w.dot(&u);
        let qa = dp.norm_squared();
        let qb = 2.0 * dp.dot(&wp);
        let qc = wp.norm_squared() - rho * rho;
        let disc = qb * qb - 4.0 * qa * qc;
        if qa > 1e-15 && disc >= 0.0 {
            let t = (-qb - disc.sqrt()) / (2.0 * qa);
            let s = (d * t - a).dot(&u);
            if (0.0..=len).contains(&s) {
                keep(t);
            }
        }
    }
    best
}

/// Range along `d` of the first surface of the arm model.
fn model_range(
    d: &Vector3<f64>,
    s: &Vector3<f64>,
    e: &Vector3<f64>,
    w: &Vector3<f64>,
    shape: &ArmShape,
) -> Option<f64> {
    let fore = w - e;
    let hand_end = w + fore.try_normalize(1e-9)? * shape.hand_length;
    [
        ray_capsule(d, s, e, shape.upper_radius),
        ray_capsule(d, e, w, shape.fore_radius),
        ray_capsule(d, w, &hand_end, shape.hand_radius),
    ]
    .into_iter()
    .flatten()
    .min_by(f64::total_cmp)
}

/// Cost of one hypothesis `(te, tw)` (sum of squared normalised residuals), except that once
/// the running sum reaches `bound` it gives up and returns infinity (`bound = ∞`: the whole
/// cost): every term is non-negative, so the hypothesis cannot come below `bound` any more.
/// The searches below only ever ask "is this cheaper than the best so far", so skipping the
/// rest of the probes — most hypotheses are rejected by the length terms alone — leaves their
/// result unchanged.
fn cost_below(
    obs: &ArmObservation,
    priors: &ArmPriors,
    shape: &ArmShape,
    s: &Vector3<f64>,
    te: f64,
    tw: f64,
    bound: f64,
) -> f64 {
    let e = obs.elbow_ray * te;
    let w = obs.wrist_ray * tw;
    let mut c = (((e - s).norm() - priors.upper.0) / priors.upper.1).powi(2)
        + (((w - e).norm() - priors.fore.0) / priors.fore.1).powi(2);
    if let Some(((pe, pw), sigma)) = priors.previous {
        c += ((te - pe) / sigma).powi(2) + ((tw - pw) / sigma).powi(2);
    }
    if let Some(m) = obs.wrist_surface {
        let hidden = tw - m - MAX_BEHIND_HAND_M;
        if hidden > 0.0 {
            c += (hidden / 0.02).powi(2);
        }
    }
    // An occluder in front of the model is plausible (low cap); the model hiding a surface is
    // not (higher cap), but a probe a few pixels off a thin limb sees what is behind it, so
    // neither may dominate.
    const NEARER_CAP: f64 = 4.0;
    const FARTHER_CAP: f64 = 9.0;
    const MISS: f64 = 4.0;
    for p in &obs.probes {
        if c >= bound {
            return f64::INFINITY;
        }
        let Some(m) = p.range else { continue };
        match model_range(&p.ray, s, &e, &w, shape) {
            Some(pred) => {
                let r = (m - pred) / priors.depth_sigma;
                c += (r * r).min(if r > 0.0 { FARTHER_CAP } else { NEARER_CAP });
            }
            None => c += MISS,
        }
    }
    c
}

/// How far (m) a wrist may lie behind the surface seen at its pixel: a hand's length (wrist to
/// fingertips, ~0.19 m for adults) plus its thickness. Without it, a pose model's misplaced
/// keypoints can make "wrist far behind, hand unexplained" the cheaper hypothesis.
pub const MAX_BEHIND_HAND_M: f64 = 0.25;

/// The searched ranges reach this many segment lengths either side of the closest approach.
const SPAN: f64 = 1.25;

/// Exhaustive search over `te` in `te_span` and `tw` in `tw_span` (default: the forearm's reach
/// around each elbow hypothesis), keeping the lowest `(cost, te, tw)` in `best`.
#[allow(clippy::too_many_arguments)]
fn grid(
    obs: &ArmObservation,
    priors: &ArmPriors,
    shape: &ArmShape,
    s: &Vector3<f64>,
    te_span: (f64, f64),
    tw_span: Option<(f64, f64)>,
    step: f64,
    best: &mut (f64, f64, f64),
) {
    let mut te = te_span.0.max(0.1);
    while te <= te_span.1 {
        let e = obs.elbow_ray * te;
        let (tw_lo, tw_hi) = tw_span.unwrap_or_else(|| {
            let mid = obs.wrist_ray.dot(&e);
            (mid - SPAN * priors.fore.0, mid + SPAN * priors.fore.0)
        });
        let mut tw = tw_lo.max(0.1);
        while tw <= tw_hi {
            let c = cost_below(obs, priors, shape, s, te, tw, best.0);
            if c < best.0 {
                *best = (c, te, tw);
            }
            tw += step;
        }
        te += step;
    }
}

/// Searches `(te, tw)` on a coarse grid around the length-consistent region, then refines.
/// `None` when the observation is degenerate (non-finite).
pub fn fit_arm(obs: &ArmObservation, priors: &ArmPriors, shape: &ArmShape) -> Option<ArmFit> {
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !(finite(&obs.shoulder) && finite(&obs.elbow_ray) && finite(&obs.wrist_ray)) {
        return None;
    }
    let s0 = obs.shoulder;
    let (te, tw, mut c) = search_elbow_wrist(obs, priors, shape, &s0, None)?;
    let mut fit = ArmFit {
        shoulder: s0,
        elbow_range: te,
        wrist_range: tw,
    };
    let Some(surface) = obs.shoulder_surface else {
        return Some(fit);
    };
    // The shoulder may hide behind the raised upper arm: alternate a line search of its range
    // with the elbow/wrist search until the cost stops falling. Along the line the elbow and
    // wrist follow on their rays at the segment lengths (the strong priors), else the length
    // terms would pin the shoulder where it started.
    let ray = s0.try_normalize(1e-12)?;
    let ts0 = s0.norm();
    let shoulder_prior = |ts: f64| {
        let d = ts - ts0;
        let sigma = if d < 0.0 { 0.01 } else { 0.08 };
        (d / sigma).powi(2)
    };
    for _ in 0..3 {
        let (mut best_ts, mut best_c) = (fit.shoulder.norm(), c);
        let mut near = (fit.elbow_range, fit.wrist_range);
        let mut ts = (surface - 0.01).max(0.1);
        while ts <= ts0 + 0.25 {
            let s = ray * ts;
            // Candidates: the elbow and wrist where they are, and moved onto their length
            // spheres (either root).
            let mut cands = vec![(fit.elbow_range, fit.wrist_range)];
            for te in super::ray_sphere(&obs.elbow_ray, &s, priors.upper.0) {
                let e = obs.elbow_ray * te;
                for tw in super::ray_sphere(&obs.wrist_ray, &e, priors.fore.0) {
                    cands.push((te, tw));
                }
            }
            for (te, tw) in cands {
                let prior = shoulder_prior(ts);
                // A hair above `best_c - prior`, so that rounding in `+ prior` cannot turn a
                // given-up hypothesis into one that would have won.
                let bound = (best_c - prior) + 1e-12 * best_c.abs().max(1.0);
                let cs = cost_below(obs, priors, shape, &s, te, tw, bound) + prior;
                if cs < best_c {
                    (best_ts, best_c, near) = (ts, cs, (te, tw));
                }
            }
            ts += 0.005;
        }
        if best_c >= c - 1e-9 {
            break;
        }
        // The line's best point, or better nearby off the length spheres.
        let s = ray * best_ts;
        let (mut te, mut tw, mut total) = (near.0, near.1, best_c);
        if let Some((e2, w2, ce)) = search_elbow_wrist(obs, priors, shape, &s, Some(near)) {
            if ce + shoulder_prior(best_ts) < total {
                (te, tw, total) = (e2, w2, ce + shoulder_prior(best_ts));
            }
        }
        c = total;
        fit = ArmFit {
            shoulder: s,
            elbow_range: te,
            wrist_range: tw,
        };
    }
    Some(fit)
}

/// Elbow and wrist ranges for a given shoulder: a coarse grid (over the whole reach, or ±10 cm
/// around `near`), then finer ones around the best cell. Returns `(te, tw, cost)`.
fn search_elbow_wrist(
    obs: &ArmObservation,
    priors: &ArmPriors,
    shape: &ArmShape,
    s: &Vector3<f64>,
    near: Option<(f64, f64)>,
) -> Option<(f64, f64, f64)> {
    let mut best = (f64::INFINITY, 0.0, 0.0);
    // 2 cm is fine enough for the coarse pass: the depth residuals vary on the scale of the
    // probes' noise (1.5 cm) and the refinements below reach ±12 mm around the best cell.
    match near {
        None => {
            let te_mid = obs.elbow_ray.dot(s);
            let reach = SPAN * priors.upper.0;
            let span = (te_mid - reach, te_mid + reach);
            grid(obs, priors, shape, s, span, None, 0.02, &mut best);
        }
        Some((te, tw)) => {
            let (span, tw_span) = ((te - 0.1, te + 0.1), Some((tw - 0.1, tw + 0.1)));
            grid(obs, priors, shape, s, span, tw_span, 0.02, &mut best);
        }
    }
    if !best.0.is_finite() {
        return None;
    }
    for step in [0.004, 0.001, 0.00025] {
        let (_, te, tw) = best;
        let h = 6.0 * step;
        let span = (te - h, te + h);
        grid(
            obs,
            priors,
            shape,
            s,
            span,
            Some((tw - h, tw + h)),
            step,
            &mut best,
        );
    }
    Some((best.1, best.2, best.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Priors with the arm's true segment lengths, no previous frame.
    fn true_length_priors(s: &Vector3<f64>, e: &Vector3<f64>, w: &Vector3<f64>) -> ArmPriors {
        ArmPriors {
            upper: ((e - s).norm(), 0.01),
            fore: ((w - e).norm(), 0.02),
            previous: None,
            depth_sigma: 0.015,
        }
    }

    #[test]
    fn ray_capsule_matches_closed_forms() {
        let d = Vector3::new(0.0, 0.0, 1.0);
        // Capsule across the ray (axis along x at z = 2): entry at 2 − ρ.
        let (a, b) = (Vector3::new(-0.3, 0.0, 2.0), Vector3::new(0.3, 0.0, 2.0));
        assert!((ray_capsule(&d, &a, &b, 0.05).unwrap() - 1.95).abs() < 1e-12);
        // Capsule along the ray (axis along z from 2 to 2.3): its near cap, at 2 − ρ.
        let (a, b) = (Vector3::new(0.0, 0.0, 2.3), Vector3::new(0.0, 0.0, 2.0));
        assert!((ray_capsule(&d, &a, &b, 0.05).unwrap() - 1.95).abs() < 1e-12);
        // Offset ray at 0.03 from a cross axis: cylinder entry at 2 − √(ρ² − 0.03²).
        let (a, b) = (Vector3::new(-0.3, 0.03, 2.0), Vector3::new(0.3, 0.03, 2.0));
        let t = ray_capsule(&d, &a, &b, 0.05).unwrap();
        assert!((t - (2.0 - (0.05f64.powi(2) - 0.03f64.powi(2)).sqrt())).abs() < 1e-12);
        // A miss.
        let (a, b) = (Vector3::new(-0.3, 0.2, 2.0), Vector3::new(0.3, 0.2, 2.0));
        assert_eq!(ray_capsule(&d, &a, &b, 0.05), None);
    }

    /// Renders the probes' depths from a known arm with the same model and checks that the fit
    /// recovers the true ranges, even with the forearm pointing at the camera (the case the
    /// sphere constraint alone cannot resolve).
    #[test]
    fn recovers_a_forearm_pointing_at_the_camera() {
        let shape = ArmShape::default();
        let s = Vector3::new(-0.17, -0.19, 2.06);
        let e = Vector3::new(-0.25, 0.12, 2.06);
        let w = Vector3::new(-0.275, 0.14, 1.82);
        let probes = probes_between(&s, &e, &w, &shape);
        let obs = ArmObservation {
            shoulder: s,
            elbow_ray: e.normalize(),
            wrist_ray: w.normalize(),
            probes,
            shoulder_surface: None,
            wrist_surface: None,
        };
        let priors = true_length_priors(&s, &e, &w);
        let fit = fit_arm(&obs, &priors, &shape).unwrap();
        assert!(
            (fit.elbow_range - e.norm()).abs() < 0.005,
            "{fit:?} vs {}",
            e.norm()
        );
        assert!(
            (fit.wrist_range - w.norm()).abs() < 0.005,
            "{fit:?} vs {}",
            w.norm()
        );
    }

    /// Upper arm raised towards the camera: the shoulder's pixel sees the upper arm, so its own
    /// depth puts it 8 cm too near; the fit must slide it back along its ray.
    #[test]
    fn slides_a_shoulder_hidden_by_the_raised_upper_arm() {
        let shape = ArmShape::default();
        let s = Vector3::new(-0.17, -0.19, 2.06);
        let e = Vector3::new(-0.20, -0.05, 1.78);
        let w = Vector3::new(-0.22, 0.05, 1.58);
        let probes = probes_between(&s, &e, &w, &shape);
        let surface = probes[0].range.unwrap();
        // The pipeline's first guess: the shoulder pixel's surface plus the typical offset.
        let guess = s.normalize() * (surface + 0.045);
        assert!(
            (guess - s).norm() > 0.06,
            "the test must start from an occluded shoulder"
        );
        let obs = ArmObservation {
            shoulder: guess,
            elbow_ray: e.normalize(),
            wrist_ray: w.normalize(),
            probes: probes[1..].to_vec(),
            shoulder_surface: Some(surface),
            wrist_surface: None,
        };
        let priors = true_length_priors(&s, &e, &w);
        let fit = fit_arm(&obs, &priors, &shape).unwrap();
        assert!(
            (fit.shoulder - s).norm() < 0.01,
            "{:?} vs {s:?}",
            fit.shoulder
        );
        assert!((fit.elbow_range - e.norm()).abs() < 0.01, "{fit:?}");
        // Held fixed, the same observation leaves the shoulder where it was.
        let fixed = fit_arm(
            &ArmObservation {
                shoulder_surface: None,
                ..obs.clone()
            },
            &priors,
            &shape,
        )
        .unwrap();
        assert_eq!(fixed.shoulder, guess);
    }

    #[test]
    fn a_wrist_may_hide_behind_its_hand_but_not_farther() {
        let obs = ArmObservation {
            shoulder: Vector3::new(0.0, -0.2, 2.0),
            shoulder_surface: None,
            wrist_surface: Some(1.5),
            elbow_ray: Vector3::new(0.0, 0.0, 1.0),
            wrist_ray: Vector3::new(0.0, 0.0, 1.0),
            probes: Vec::new(),
        };
        let priors = ArmPriors {
            upper: (0.3, 1e9),
            fore: (0.3, 1e9),
            previous: None,
            depth_sigma: 0.015,
        };
        let shape = ArmShape::default();
        let s = obs.shoulder;
        let at = |tw: f64| cost_below(&obs, &priors, &shape, &s, 2.0, tw, f64::INFINITY);
        // Within a hand's length behind the surface: free; beyond: (excess / 2 cm)².
        assert!(at(1.5 + MAX_BEHIND_HAND_M) < 1e-9);
        assert!((at(1.5 + MAX_BEHIND_HAND_M + 0.04) - 4.0).abs() < 1e-6);
    }

    fn probes_between(
        s: &Vector3<f64>,
        e: &Vector3<f64>,
        w: &Vector3<f64>,
        shape: &ArmShape,
    ) -> Vec<Probe> {
        // Pixels along the projected skeleton ≈ rays through points along the segments.
        let mut out = Vec::new();
        for (a, b) in [(s, e), (e, w)] {
            for k in 0..=4 {
                let p = a + (b - a) * (k as f64 / 4.0);
                let ray = p.normalize();
                out.push(Probe {
                    ray,
                    range: model_range(&ray, s, e, w, shape),
                });
            }
        }
        out
    }
}
