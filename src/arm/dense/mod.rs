//! The dense estimator (`--arm-fit dense`, the default): the arm fitted to its own depth.
//!
//! The pose model's 2-D elbow of a forearm pointing at the camera is a guess (13–24 px off at
//! 480 px), and an estimator that keeps each joint on its keypoint's viewing ray inherits it.
//! But the camera sees far more of the arm than its keypoints: the front of the upper arm, the
//! foreshortened forearm, the hand. This estimator fits an articulated three-capsule arm to all
//! of those depth pixels, and lets the 2-D keypoints only guide it:
//!
//! 1. [`crate::arm::segment`] grows the arm's depth pixels from the 2-D skeleton, and
//!    [`points`] drops the torso beside the shoulder and thins them; [`crate::arm::torso`] fits the
//!    torso's own surface, which takes the points of its flank that the arm's band also took
//!    (the surface term lets each point go to whichever of the two explains it);
//! 2. [`shape`] sizes the capsules from the subject's segment lengths, and [`calibrate`] from
//!    the width of the arm's silhouette once the session has measured it;
//! 3. [`model`] maps the parameters (shoulder centre, q1…q4, lengths, hand) to the joints;
//! 4. [`energy`] holds the terms — surface, free space, keypoints, lengths, limits, temporal,
//!    shoulder, symmetry — each its own file;
//! 5. [`solver`] minimises them with Levenberg–Marquardt: from the previous frame's solution
//!    while tracking, and — every 10th frame or without a previous frame —
//!    also from the rays estimator's placement and from the lifted keypoints (the lowest cost
//!    wins); when the solution hides other joints than its start, once more with the keypoints
//!    re-weighted; its covariance is scaled by the residuals' variance factor;
//! 6. [`torso_noise`] adds what the torso points' noise (the other shoulder, the neck, the
//!    mid-hip that B is built from, held fixed by the fit) adds to the angles' covariance.
//!
//! **Where q2 comes from**: [`DenseEstimator::estimate`] → the winning [`solver::Solution`]'s
//! parameters place the joints ([`model::TorsoAnchor::points`]); the assessment then computes
//! q1…q4 from those joints exactly as the fit's parameters hold them.
//!
//! When the arm shows too few depth pixels, the rays estimate is used as it is (its joints say
//! so: measured or constrained, not fitted).

pub mod calibrate;
pub mod energy;
pub mod hand_model;
pub mod model;
pub mod points;
pub mod shape;
pub mod solver;
pub mod torso_noise;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;
use tracing::{debug, info};

use self::calibrate::WidthCalibration;
use self::energy::{
    covered, DistanceMap, FreeSpace, KeypointTarget, Keypoints, KnuckleRay, Lengths, Limits,
    ShoulderAnchor, ShoulderSymmetry, Surface, Temporal, Term, TorsoAlternative, WristDeviation,
};
use self::hand_model::{HandChoice, HandModel};
use self::model::{ArmPose, Params, TorsoAnchor, ELBOW, FORE, Q, SHOULDER, UPPER, WRIST};
use self::shape::{ArmShape, Palm};
use self::solver::{solve, Solution, SolverOptions};
use super::depth::surface_offset_m;
use super::rays::RaysEstimator;
use super::segment::{arm_points, ArmPoints, SegmentOptions};
use super::subject::LengthSource;
use super::torso::TorsoSurface;
use super::{ArmEstimate, ArmEstimator, ArmFailure, ArmInput, DepthSource, Keypoint3d, Length};

/// The dense fit's noise model and settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseOptions {
    /// How the arm's pixels are grown.
    pub segment: SegmentOptions,
    /// At most this many arm points enter the surface term (evenly thinned).
    pub max_points: usize,
    /// Fewer arm points than this (segmented, or left beside the torso): the rays estimate is
    /// used.
    pub min_points: usize,
    /// Surface term: one standard deviation (m).
    pub surface_sigma_m: f64,
    /// Surface and free-space terms: Cauchy scale (standard deviations).
    pub kernel: f64,
    /// Surface term: how much better (squared standard deviations) the torso's surface must
    /// explain a point to take it from the arm.
    pub torso_prior: f64,
    /// Free space: samples per capsule.
    pub free_space_samples: usize,
    /// Free space: the margin (m) behind the model before a surface counts as seen past it.
    pub free_space_margin_m: f64,
    /// Free space: one standard deviation (m).
    pub free_space_sigma_m: f64,
    /// Keypoints: one standard deviation (m at the joint's depth).
    pub keypoint_sigma_m: f64,
    /// Keypoints: relative weight of a keypoint the model hides.
    pub hidden_weight: f64,
    /// Lengths: standard deviation of a measured or side-on length (m).
    pub calibrated_length_sigma_m: f64,
    /// Lengths: of a length from the subject's height (m).
    pub height_length_sigma_m: f64,
    /// Lengths: of a default length (m).
    pub default_length_sigma_m: f64,
    /// Temporal: a joint's move in one frame (m).
    pub temporal_sigma_m: f64,
    /// Shoulder: how far across its viewing ray from the centre behind its keypoint (m).
    pub shoulder_across_sigma_m: f64,
    /// Shoulder: how far across its viewing ray when the arm hides the shoulder (m): the upper
    /// arm pointing at the camera covers it, and its 2-D keypoint is a guess like any other.
    pub hidden_shoulder_across_sigma_m: f64,
    /// Shoulder: how far along its viewing ray (m).
    pub shoulder_along_sigma_m: f64,
    /// Symmetry: how far the two shoulders' heights along the torso's line differ (m).
    pub symmetry_height_sigma_m: f64,
    /// Hand: standard deviation of its extent, as a share of the forearm.
    pub hand_sigma_share: f64,
    /// Flat hand: how far (m) the palm's axis may pass from the knuckles' midpoint, read in
    /// depth half a palm behind the knuckles' surface: the hand's depth pixel and the palm's
    /// half thickness are each good to about a centimetre.
    pub knuckle_point_sigma_m: f64,
    /// Flat hand: one standard deviation (rad) of the palm's axis out of the knuckles' viewing
    /// plane ([`KnuckleRay`]): BlazePose's index and pinky landmarks lie a centimetre or two off
    /// on a hand 10 cm long (15°).
    pub knuckle_ray_sigma_rad: f64,
    /// The solver's limits.
    pub solver: SolverOptions,
}

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            segment: SegmentOptions::default(),
            max_points: 200,
            min_points: 30,
            surface_sigma_m: 0.015,
            kernel: 2.0,
            torso_prior: 1.0,
            free_space_samples: 6,
            free_space_margin_m: 0.03,
            free_space_sigma_m: 0.02,
            keypoint_sigma_m: 0.04,
            hidden_weight: 0.2,
            calibrated_length_sigma_m: 0.01,
            height_length_sigma_m: 0.025,
            default_length_sigma_m: 0.03,
            temporal_sigma_m: 0.05,
            shoulder_across_sigma_m: 0.01,
            hidden_shoulder_across_sigma_m: 0.04,
            shoulder_along_sigma_m: 0.05,
            symmetry_height_sigma_m: 0.01,
            hand_sigma_share: 0.15,
            knuckle_point_sigma_m: 0.02,
            knuckle_ray_sigma_rad: 15f64.to_radians(),
            solver: SolverOptions::default(),
        }
    }
}

/// Within this many upper-arm radii of the shoulder's keypoint the points stay the arm's, even
/// where the torso's surface would explain them: the shoulder's sphere and the deltoid beside
/// it, which continue the chest without a depth edge.
const SHOULDER_OWN_RADII: f64 = 2.0;

/// What the fit knows of the hand: how freely it turns at the wrist, the knuckles that orient
/// it, and the track it continues.
#[derive(Debug, Clone, Copy)]
struct HandFit<'a> {
    /// The wrist's deviations.
    wrist: WristDeviation,
    /// The knuckles' ray and their midpoint's colour pixel (the flat hand).
    knuckles: Option<(KnuckleRay, [f64; 2])>,
    /// The previous frame's solution of this hand's track.
    previous: Option<&'a Previous>,
}

/// The fitted joints of the previous frame.
#[derive(Debug, Clone, Copy)]
struct Previous {
    x: Params,
    joints: [Vector3<f64>; 3],
}

impl Previous {
    /// The track's state after solution `s`.
    fn of(s: &Solution) -> Self {
        let p = s.pose.points;
        Previous {
            x: s.x,
            joints: [p[SHOULDER], p[ELBOW], p[WRIST]],
        }
    }
}

/// The dense estimator of one arm.
#[derive(Debug, Clone, Default)]
pub struct DenseEstimator {
    options: DenseOptions,
    rays: RaysEstimator,
    previous: Option<Previous>,
    widths: WidthCalibration,
    /// Frames tracked since the fresh starts were last tried.
    tracked_frames: usize,
    /// The session's hand model, and the residuals it is chosen from.
    hand: HandChoice,
    /// While the hand is being chosen, the flat hand's own track (its previous frame).
    flat_previous: Option<Previous>,
}

/// The flat hand of this frame: the viewing ray through the knuckles' midpoint, that midpoint's
/// pixel and the plane of the knuckle line, when the pose model marks both knuckles.
fn knuckles(input: &ArmInput, sigma_rad: f64) -> Option<(KnuckleRay, [f64; 2], Vector3<f64>)> {
    let h = input.hand?;
    let min = crate::arm::hand::HandLift::default().min_confidence;
    let seen = |k: &crate::pose::Keypoint| {
        (k.confidence >= min)
            .then(|| k.position())
            .flatten()
            .map(|p| [p[0] as f64, p[1] as f64])
    };
    let (i, p) = (seen(&h.index)?, seen(&h.pinky)?);
    let normal = Palm::knuckle_plane(&input.depth.ray(i), &input.depth.ray(p))?;
    let mid = [(i[0] + p[0]) / 2.0, (i[1] + p[1]) / 2.0];
    let ray = KnuckleRay {
        ray: input.depth.ray(mid),
        sigma_rad,
        weight: f64::from(h.index.confidence + h.pinky.confidence) / 2.0,
    };
    Some((ray, mid, normal))
}

/// While tracking, the fresh starts (rays placement, lifted keypoints) compete with the
/// previous frame's solution every this many frames, so a wrong solution cannot hold on for
/// the rest of the session (a third of a second at 30 frames/s; about 0.5 ms per frame).
const FRESH_STARTS_EVERY: usize = 10;

impl DenseEstimator {
    /// An estimator with `options`.
    pub fn new(options: DenseOptions) -> Self {
        DenseEstimator {
            options,
            ..Default::default()
        }
    }

    fn length_sigma(&self, l: Length) -> f64 {
        match l.source {
            LengthSource::Measured | LengthSource::SideOn => self.options.calibrated_length_sigma_m,
            LengthSource::Height | LengthSource::OtherArm => self.options.height_length_sigma_m,
            LengthSource::Default => self.options.default_length_sigma_m,
        }
    }

    /// The subject's arm shape now: proportional to the lengths until the silhouette has
    /// been measured on enough frames.
    pub fn shape(&self, input: &ArmInput) -> ArmShape {
        let prior = ArmShape::of_lengths(input.upper_arm.m, input.forearm.m);
        let (upper, fore) = self.widths.radii(&prior);
        prior
            .with_widths(upper, fore)
            .with_shoulder_breadth(input.shoulder_breadth)
    }

    /// The fit of this frame's arm of `shape` to `points` (thinned arm points), from `starts`
    /// (shoulder, elbow, wrist) and the previous frame's solution of `hand_fit`'s track, with
    /// the points the `torso`'s surface explains better left to it; `None` when no start could
    /// be solved.
    #[allow(clippy::too_many_arguments)]
    fn fit(
        &self,
        input: &ArmInput,
        shape: &ArmShape,
        arm: &ArmPoints,
        points: &[Vector3<f64>],
        torso: Option<&TorsoSurface>,
        starts: &[[Vector3<f64>; 3]],
        hand_fit: HandFit,
    ) -> Option<Solution> {
        let o = &self.options;
        let j = input.joints;
        let lifted_shoulder = input.skeleton[j.shoulder].vector()?;
        let anchor = TorsoAnchor::of(input);
        // Around the shoulder the deltoid continues the chest's surface: those points are the
        // arm's depth there (the chest beside and above was dropped in `points`), not the torso's.
        let own = SHOULDER_OWN_RADII * shape.upper_radius.0;
        let (gaps, flank): (Vec<f64>, Vec<bool>) = match torso {
            Some(t) => points
                .iter()
                .map(|p| match (p - lifted_shoulder).norm() < own {
                    true => (f64::INFINITY, false),
                    false => (t.gap(p), t.within_flank(p, &lifted_shoulder)),
                })
                .unzip(),
            None => Default::default(),
        };
        let surface = Surface::new(
            points.to_vec(),
            o.surface_sigma_m,
            o.kernel,
            torso.map(|_| TorsoAlternative {
                gaps: &gaps,
                flank: &flank,
                prior: o.torso_prior,
                // Until the subject's breadth is measured the flank is held to the noise.
                flank_sigma_m: crate::arm::torso::flank_sigma_m(input.shoulder_breadth)
                    .map_or(o.surface_sigma_m, |s| s.max(o.surface_sigma_m)),
            }),
        );
        let margin = (input.depth.intrinsics.fx as f64 * 0.15 / lifted_shoulder.z).ceil() as u32;
        let free = FreeSpace {
            depth: input.depth,
            map: DistanceMap::new(&arm.pixels, margin.max(4))?,
            samples: o.free_space_samples,
            margin_m: o.free_space_margin_m,
            sigma_m: o.free_space_sigma_m,
            kernel: o.kernel,
        };
        let kp = |joint: crate::pose::Joint| {
            let k = &input.body[joint];
            k.is_present().then_some(KeypointTarget {
                pixel: [k.x as f64, k.y as f64],
                weight: 1.0,
            })
        };
        let confidence = j.all().map(|joint| input.body[joint].confidence as f64);
        let keypoints = Keypoints {
            intrinsics: input.depth.intrinsics,
            targets: j.all().map(kp),
            sigma_m: o.keypoint_sigma_m,
            hidden_weight: o.hidden_weight,
        };
        let hand = shape.hand_share * input.forearm.m;
        let lengths = Lengths {
            upper: (input.upper_arm.m, self.length_sigma(input.upper_arm)),
            fore: (input.forearm.m, self.length_sigma(input.forearm)),
            hand: (hand, o.hand_sigma_share * input.forearm.m),
        };
        let limits = Limits::default();
        // The keypoint sees the shoulder's surface: the joint centre lies one shoulder-sphere
        // radius behind it, not the lifting's typical offset.
        let ray = lifted_shoulder.normalize();
        let shoulder = ShoulderAnchor {
            centre: lifted_shoulder + ray * (shape.shoulder_radius - surface_offset_m(j.shoulder)),
            across_sigma_m: o.shoulder_across_sigma_m,
            along_sigma_m: o.shoulder_along_sigma_m,
        };
        let knuckle_point = match hand_fit.knuckles {
            Some((k, px)) => {
                crate::arm::depth::depth_at(&input.depth.aligned, px[0], px[1], &input.depth.window)
                    .map(|(z, _)| {
                        let surface = k.ray * (z / k.ray.z);
                        energy::KnucklePoint {
                            point: surface + k.ray * shape.palm.map_or(0.0, |p| p.radius),
                            sigma_m: o.knuckle_point_sigma_m,
                        }
                    })
            }
            None => None,
        };
        let symmetry = self.symmetry(input);
        let temporal = hand_fit.previous.map(|p| Temporal {
            previous: p.joints,
            sigma_m: o.temporal_sigma_m,
        });
        let mut x0s: Vec<Params> = hand_fit.previous.iter().map(|p| p.x).collect();
        for [s, e, w] in starts {
            if let Some(mut x) = anchor.params_of(s, e, w, hand, None) {
                x[UPPER] = input.upper_arm.m;
                x[FORE] = input.forearm.m;
                x0s.push(x);
            }
        }
        let mut best: Option<Solution> = None;
        for x0 in x0s {
            let Some(start) = ArmPose::new(&anchor, &x0, false) else {
                continue;
            };
            let mut x = x0;
            let mut pose = start;
            let mut solution = None;
            let mut last: Option<Keypoints> = None;
            for _round in 0..2 {
                let weighted = keypoints.weighted(&pose, shape, confidence);
                if last == Some(weighted) {
                    break; // the solution hides the same joints as its start
                }
                last = Some(weighted);
                // Under an upper arm pointing at the camera the shoulder's keypoint is a guess:
                // covered by more than the depth's noise, it is held no tighter than the others.
                let shoulder = ShoulderAnchor {
                    across_sigma_m: match covered(&pose, shape, SHOULDER, o.surface_sigma_m) {
                        true => o.hidden_shoulder_across_sigma_m,
                        false => o.shoulder_across_sigma_m,
                    },
                    ..shoulder
                };
                let mut terms: Vec<&dyn Term> =
                    vec![&surface, &free, &weighted, &lengths, &limits, &shoulder];
                if let Some(t) = &temporal {
                    terms.push(t);
                }
                if let Some(t) = &symmetry {
                    terms.push(t);
                }
                terms.push(&hand_fit.wrist);
                if let Some((t, _)) = &hand_fit.knuckles {
                    terms.push(t);
                }
                if let Some(t) = &knuckle_point {
                    terms.push(t);
                }
                let Some(s) = solve(&terms, &anchor, shape, &x, &o.solver) else {
                    break;
                };
                x = s.x;
                pose = s.pose.clone();
                solution = Some(s);
            }
            if let Some(s) = solution {
                if best.as_ref().is_none_or(|b| s.cost < b.cost) {
                    best = Some(s);
                }
            }
        }
        best
    }
}

impl DenseEstimator {
    /// The symmetry term of this frame: when the other shoulder was measured in depth, along
    /// B's z axis (the torso's line from the mid-hip to the neck, else the world up). With
    /// `--arm both` the arm assessed second finds the first one's shoulder fitted and goes
    /// without: tied to it, the resting left arm of the config-1 and config-2 synth captures
    /// lost 0.3–0.6° of q4 (s3 2.13 → 2.41°, s1 1.69 → 2.28°), the first fit's error passed on.
    fn symmetry(&self, input: &ArmInput) -> Option<ShoulderSymmetry> {
        let other = &input.skeleton[super::ArmJoints::of(input.side.other()).shoulder];
        if other.source != DepthSource::Measured {
            return None;
        }
        let (up, _) =
            crate::kinematics::spine_axis(&input.skeleton.body_points(), &input.up).ok()?;
        Some(ShoulderSymmetry {
            other: other.vector()?,
            up,
            height_sigma_m: self.options.symmetry_height_sigma_m,
        })
    }

    /// How noisy the torso points that B is built from are, this frame: each measured one's
    /// pixel jitter as its lifting turns it into 3-D, and its depth window's stereo noise; the
    /// neck and mid-hip on the torso's line behind its fitted surface (when there is one) have
    /// no depth noise of their own.
    fn torso_noise(&self, input: &ArmInput) -> torso_noise::TorsoNoise {
        use crate::pose::Joint;
        let view = input.depth;
        // The lifting again at a shifted pixel: the window's depth behind it, or the torso's
        // line behind its fitted surface.
        let from_window = |px: [f64; 2]| {
            super::depth::depth_at(&view.aligned, px[0], px[1], &view.window)
                .map(|(d, _)| Vector3::from(view.deproject(px, d)))
        };
        let line = |px: [f64; 2]| {
            let ray = view.ray(px);
            input
                .torso?
                .intersect(&ray)
                .map(|f| f + ray * super::torso::LINE_DEPTH_M)
        };
        let noise = |joint: Joint| {
            let (k, p) = (&input.body[joint], input.skeleton[joint]);
            let point = Vector3::from(p.position?);
            if !k.is_present() || p.source != DepthSource::Measured {
                return None;
            }
            let on_line = matches!(joint, Joint::Neck | Joint::MidHip) && input.torso.is_some();
            let lift: &dyn Fn([f64; 2]) -> Option<Vector3<f64>> = match on_line {
                true => &line,
                false => &from_window,
            };
            // On the torso's line the depth has no noise of its own.
            let samples = if on_line { 0 } else { p.samples as usize };
            Some(torso_noise::TorsoPointNoise::from_lifting(
                &view.intrinsics,
                [k.x as f64, k.y as f64],
                &point,
                samples,
                lift,
            ))
        };
        torso_noise::TorsoNoise {
            other_shoulder: noise(super::ArmJoints::of(input.side.other()).shoulder),
            neck: noise(Joint::Neck),
            mid_hip: noise(Joint::MidHip),
        }
    }

    /// The rays placement (computed now if it was not yet), when the fit cannot run; the next
    /// frame starts afresh.
    fn fallback(
        &mut self,
        input: &ArmInput,
        rays: Option<ArmEstimate>,
    ) -> Result<ArmEstimate, ArmFailure> {
        self.previous = None;
        self.flat_previous = None;
        match rays {
            Some(r) => Ok(r),
            None => self.rays.estimate(input),
        }
    }
}

impl ArmEstimator for DenseEstimator {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn estimate(&mut self, input: &ArmInput) -> Result<ArmEstimate, ArmFailure> {
        let j = input.joints;
        let lifted = j.all().map(|k| input.skeleton[k]);
        if let [None, ..] | [_, _, None] = lifted.map(|k| k.vector()) {
            // Without the shoulder's or the wrist's depth the rays estimator says why.
            return self.fallback(input, None);
        }
        // The rays placement starts a fit without a previous frame, and is the answer when the
        // depth shows too little of the arm.
        let fresh = self.previous.is_none() || self.tracked_frames + 1 >= FRESH_STARTS_EVERY;
        self.tracked_frames = if fresh { 0 } else { self.tracked_frames + 1 };
        let rays = match fresh {
            false => None,
            true => Some(self.rays.estimate(input)?),
        };
        let arm = match arm_points(input.depth, input.body, input.side, &self.options.segment) {
            Ok(a) if a.points.len() >= self.options.min_points => a,
            Ok(a) => {
                debug!(
                    points = a.points.len(),
                    "too few arm points; rays estimate used"
                );
                return self.fallback(input, rays);
            }
            Err(f) => {
                debug!(reason = %f.reason, "no arm points; rays estimate used");
                return self.fallback(input, rays);
            }
        };
        let mut starts = Vec::with_capacity(2);
        if let Some(r) = &rays {
            if let [Some(s), Some(e), Some(w)] = r.joints.map(|k| k.vector()) {
                starts.push([s, e, w]);
            }
            if let [Some(s), Some(e), Some(w)] = lifted.map(|k| k.vector()) {
                starts.push([s, e, w]);
            }
        }
        // Which points are the arm's is judged against the arm as last placed.
        let guide = match (&self.previous, starts.first()) {
            (Some(p), _) => [p.joints[0], p.joints[1]],
            (None, Some([s, e, _])) => [*s, *e],
            (None, None) => return self.fallback(input, rays),
        };
        // One shape for the whole frame: the one the fit uses labels its points and judges
        // what it hides (the silhouette learns from this frame only afterwards).
        let shape = self.shape(input);
        let other = super::ArmJoints::of(input.side.other()).shoulder;
        let points = points::fit_points(
            &arm.points,
            &guide[0],
            &guide[1],
            input.skeleton[other].vector().as_ref(),
            shape.upper_radius.0,
            self.options.max_points,
        );
        if points.len() < self.options.min_points {
            debug!(
                points = points.len(),
                "too few arm points beside the torso; rays estimate used"
            );
            return self.fallback(input, rays);
        }
        // The session's flat hand this frame, oriented by the knuckles where the pose model
        // marks them, else by the widest spread of the depth beyond the previous frame's wrist.
        let flat = match knuckles(input, self.options.knuckle_ray_sigma_rad) {
            Some((ray, px, normal)) => Some((
                Some((ray, px)),
                shape.with_palm(input.forearm.m, Some(normal)),
            )),
            None => self
                .previous
                .as_ref()
                .and_then(|p| Palm::plane_from_depth(&points, &p.joints[1], &p.joints[2]))
                .map(|normal| (None, shape.with_palm(input.forearm.m, Some(normal)))),
        };
        let round_fit = |previous| HandFit {
            wrist: WristDeviation::HELD,
            knuckles: None,
            previous,
        };
        let flat_fit = |knuckles, previous| HandFit {
            wrist: WristDeviation::PALM,
            knuckles,
            previous,
        };
        let previous = self.previous.as_ref();
        let (shape, solution) = match (self.hand.model(), &flat) {
            (HandModel::Flat, Some((knuckles, flat_shape))) => {
                let fit = flat_fit(*knuckles, previous);
                let s = self.fit(input, flat_shape, &arm, &points, input.torso, &starts, fit);
                (*flat_shape, s)
            }
            (HandModel::Flat, None) => {
                // Neither the knuckles nor the depth orient the palm this frame: it keeps
                // turning freely, held level.
                let flat_shape = shape.with_palm(input.forearm.m, None);
                let fit = flat_fit(None, previous);
                let s = self.fit(input, &flat_shape, &arm, &points, input.torso, &starts, fit);
                (flat_shape, s)
            }
            _ => {
                let fit = round_fit(previous);
                let s = self.fit(input, &shape, &arm, &points, input.torso, &starts, fit);
                (shape, s)
            }
        };
        let Some(solution) = solution else {
            return self.fallback(input, rays);
        };
        // While the hand is being chosen the flat hand runs its own track beside it, and the
        // frame's answer is the hand the frames so far prefer ([`HandChoice::tentative`]).
        let mut switch_to_flat = false;
        let mut flat_answer = None;
        if let (true, Some((knuckles, flat_shape))) = (self.hand.deciding(), &flat) {
            let fit = flat_fit(*knuckles, self.flat_previous.as_ref());
            match self.fit(input, flat_shape, &arm, &points, input.torso, &starts, fit) {
                Some(f) => {
                    let s = |x: &Solution| x.variance_factor.map_or(f64::NAN, f64::sqrt);
                    if let Some(choice) = self.hand.observe(s(&solution), s(&f), points.len()) {
                        info!(
                            side = input.side.as_str(),
                            hand = choice.as_str(),
                            "hand model chosen"
                        );
                        switch_to_flat = choice == HandModel::Flat;
                    }
                    self.flat_previous = Some(Previous::of(&f));
                    flat_answer = Some((*flat_shape, f));
                }
                None => self.flat_previous = None,
            }
        }
        // The session's own track continues the hand it fits until the choice is made.
        self.previous = Some(Previous::of(&solution));
        if switch_to_flat {
            self.previous = self.flat_previous.take();
        }
        let (shape, solution) = match flat_answer {
            Some(flat) if switch_to_flat || self.hand.tentative() == HandModel::Flat => flat,
            _ => (shape, solution),
        };
        let prior = ArmShape::of_lengths(input.upper_arm.m, input.forearm.m);
        self.widths.observe(&solution.pose, &shape, &prior, &points);
        let p = solution.pose.points;
        let mut joints = lifted;
        for (k, point) in joints.iter_mut().zip([p[SHOULDER], p[ELBOW], p[WRIST]]) {
            *k = Keypoint3d {
                position: Some([point.x, point.y, point.z]),
                source: DepthSource::Fitted,
                samples: k.samples,
            };
        }
        // The fit's own covariance, plus what the torso points' noise adds through B.
        let torso_cov = torso_noise::angle_covariance(
            &TorsoAnchor::of(input),
            &[p[SHOULDER], p[ELBOW], p[WRIST]],
            &self.torso_noise(input),
        );
        let covariance = solution.covariance.map(|c| {
            std::array::from_fn(|a| std::array::from_fn(|b| c[(Q + a, Q + b)] + torso_cov[a][b]))
        });
        let capsules = shape.capsules();
        let cloud = super::ArmCloud {
            points: points
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect(),
            segments: points
                .iter()
                .map(|p| capsules[shape.nearest(&solution.pose, p).capsule].segment)
                .collect(),
        };
        Ok(ArmEstimate {
            joints,
            fit_residual: solution.variance_factor.map(f64::sqrt),
            covariance,
            elbow_visible: Some(!energy::hidden(&solution.pose, &shape, ELBOW)),
            cloud: Some(std::sync::Arc::new(cloud)),
        })
    }

    fn learns_from_lifted(&self) -> bool {
        false
    }

    fn hand_decision(&self) -> Option<super::HandDecision> {
        self.hand.decision()
    }
}
