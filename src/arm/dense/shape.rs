//! The arm's shape: three tapered capsules (upper arm, forearm, hand) around the model's
//! bones, sized from the subject.
//!
//! A limb is thicker at its proximal end (the deltoid, the forearm's muscles below the elbow)
//! than at its distal end, and a cylinder fitted to a cone tilts its axis: nearer the camera at
//! the thick end, farther at the thin one — a few degrees of flexion. So each capsule's radius
//! varies linearly from one end to the other. Radii scale with the segment lengths, from
//! anthropometric proportions (circumferences as shares of stature, ANSUR-type means: about
//! 0.19 at the axilla, 0.15 above the elbow, 0.154 below it, 0.097 at the wrist; segment
//! lengths 0.186 and 0.146 of stature, Winter 2009, as in [`crate::arm::subject`]): radii of
//! 0.16 and 0.13 of the upper arm's length at its ends, 0.17 and 0.105 of the forearm's. The
//! hand (Winter: 0.108 × stature long, palm about half) is a capsule from the wrist along the
//! forearm, about 0.4 forearm lengths long (the fit adjusts it), with the wrist's radius plus a
//! third (the palm is about 3 cm thick and 8 cm wide). Where the depth shows the arm's width,
//! the radii come from the silhouette instead ([`ArmShape::with_widths`]).
//!
//! The shoulder is a fourth primitive: a sphere around the shoulder's joint centre, the
//! deltoid over the humeral head. The camera sees the front of the deltoid about 6 cm in front
//! of the joint centre while the upper arm below it is much slimmer (3.5–5 cm), a bulge a
//! linear taper cannot follow; a capsule end of the upper arm's radius there would pull the
//! fitted shoulder that much towards the camera (and tilt the upper arm back: q2 5° low on a
//! skinned human body). The sphere's radius scales with the subject's shoulder breadth (the
//! distance between the two shoulder joint centres, measured in depth by
//! [`crate::arm::subject::ArmSubject::shoulder_breadth`]), not with the upper arm's length:
//! the shoulder girdle's depth follows its width ([`SHOULDER_RADIUS_PER_BREADTH`]).

use nalgebra::Vector3;

use super::model::{ArmPose, ELBOW, HAND, SHOULDER, WRIST};
use crate::arm::segment::ArmSegment;

/// Upper-arm radius at the shoulder and at the elbow, as shares of its length.
pub const UPPER_RADIUS_SHARE: (f64, f64) = (0.16, 0.13);
/// Forearm radius at the elbow and at the wrist, as shares of its length.
pub const FORE_RADIUS_SHARE: (f64, f64) = (0.17, 0.105);
/// Radius of the shoulder's sphere (joint centre to the front of the deltoid) as a share of the
/// shoulder breadth (joint centre to joint centre). Adult means: a shoulder about 12 cm deep
/// from the front of the deltoid to its back at the humeral head, over a joint-centre breadth
/// of about 35 cm (biacromial breadth, 36–40 cm in ANSUR II, less the acromia's 2 × 2 cm over
/// the joint centres): 0.17. Measured on the developer captures' ground truth, the depth
/// behind the shoulder's keypoint pixel over the true breadth is 0.167–0.173 for both of
/// their body models (capsule mannequins and a skinned human mesh).
pub const SHOULDER_RADIUS_PER_BREADTH: f64 = 0.17;
/// Hand capsule radius as a share of the forearm's length.
pub const HAND_RADIUS_SHARE: f64 = 0.14;
/// Hand capsule axis as a share of the forearm's length: the prior of the fit's hand length
/// (between a fist, about 0.25, and an open hand, about 0.55).
pub const HAND_SHARE: f64 = 0.4;

/// Half the palm's width beside its axis, as a share of the hand capsule's axis: an adult palm
/// is about 8–9 cm across the knuckles (Winter's hand breadth, 0.058 × stature, less the
/// surface's own rounding) on a hand axis of about 10 cm.
pub const PALM_HALF_WIDTH_SHARE: f64 = 0.3;
/// The palm's half thickness as a share of the forearm: about 2.2 cm for a 25 cm forearm (a
/// palm and its fingers' bases are 3–4 cm thick; the fitted points lie on its visible side).
pub const PALM_RADIUS_SHARE: f64 = 0.088;

/// Arm points within this distance (m) of the wrist and beyond it are the hand's: a palm and
/// fingers are about 19 cm long (Winter's hand, 0.108 × stature), and the fitted wrist is a
/// frame old.
const HAND_REACH_M: f64 = 0.15;
/// Fewer hand points than this leave the palm without an orientation from the depth.
const MIN_HAND_POINTS: usize = 15;

/// A flat hand: the hand capsule's axis swept sideways by ±`half_width_share` of its length
/// along `across`, then rounded by `radius` — a rounded rectangle where the round hand is a
/// capsule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Palm {
    /// Half width beside the axis, as a share of the axis's length.
    pub half_width_share: f64,
    /// Half thickness (m).
    pub radius: f64,
    /// The normal of the plane the palm's width lies in, through the camera centre: the plane
    /// of the pose model's index–pinky knuckle line ([`Palm::knuckle_plane`]), or of the
    /// depth's widest spread ([`Palm::plane_from_depth`]); the palm's width runs across its
    /// axis within that plane. `None`: horizontal (across the axis and the camera's up).
    pub plane_normal: Option<Vector3<f64>>,
}

impl Palm {
    /// The normal of the plane through the camera centre and the two knuckles' viewing rays
    /// (unit rays, colour camera frame); `None` when the rays coincide.
    pub fn knuckle_plane(index: &Vector3<f64>, pinky: &Vector3<f64>) -> Option<Vector3<f64>> {
        index.cross(pinky).try_normalize(1e-12)
    }

    /// The plane through the camera centre that holds a flat palm's width, from the depth
    /// alone, for a pose model that marks no knuckles (OpenPose JSON without hands, the true
    /// 2-D keypoints): the direction across the forearm's line (`elbow` to `wrist`, camera
    /// frame) in which the points beyond the wrist spread widest. A palm is 8–9 cm across and
    /// 3–4 cm thick, and whether the camera sees its face or its edge its points spread along
    /// the width; the fit's residuals decide whether the hand is flat at all
    /// ([`crate::arm::dense::hand_model`]). On the developer mannequin's skinned body with the
    /// true 2-D keypoints, a palm held level put q4 13° off, one laid this way 3.8° (the round
    /// hand: 5.8°).
    pub fn plane_from_depth(
        points: &[Vector3<f64>],
        elbow: &Vector3<f64>,
        wrist: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let d = (wrist - elbow).try_normalize(1e-9)?;
        let hand: Vec<&Vector3<f64>> = points
            .iter()
            .filter(|p| (*p - wrist).dot(&d) > 0.0 && (*p - wrist).norm() < HAND_REACH_M)
            .collect();
        if hand.len() < MIN_HAND_POINTS {
            return None;
        }
        let n = hand.len() as f64;
        let mean = hand.iter().fold(Vector3::zeros(), |s, p| s + *p) / n;
        let mut c = nalgebra::Matrix3::zeros();
        for p in &hand {
            let q = *p - mean;
            let q = q - d * q.dot(&d);
            c += q * q.transpose();
        }
        let e = c.symmetric_eigen();
        let k = e.eigenvalues.imax();
        let w = e.eigenvectors.column(k).into_owned();
        mean.cross(&w).try_normalize(1e-9)
    }

    /// The direction of the palm's width for a hand axis `axis`.
    fn across(&self, axis: &Vector3<f64>) -> Option<Vector3<f64>> {
        let normal = self.plane_normal.unwrap_or(Vector3::new(0.0, -1.0, 0.0));
        axis.cross(&normal).try_normalize(1e-9)
    }
}

/// One capsule of the model: the segment between two of the pose's points, and its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// Which arm segment.
    pub segment: ArmSegment,
    /// Index of the first end in [`ArmPose::points`].
    pub a: usize,
    /// Index of the second end.
    pub b: usize,
    /// Radius (m) at `a` and at `b`.
    pub radius: (f64, f64),
}

impl Capsule {
    /// The radius at `t` between the ends (0 = `a`, 1 = `b`).
    pub fn radius_at(&self, t: f64) -> f64 {
        self.radius.0 + (self.radius.1 - self.radius.0) * t
    }

    /// The larger end radius.
    pub fn max_radius(&self) -> f64 {
        self.radius.0.max(self.radius.1)
    }
}

/// Where a point is nearest the model's surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Index of the capsule.
    pub capsule: usize,
    /// Position of the nearest axis point between the capsule's ends (0 = `a`, 1 = `b`).
    pub t: f64,
    /// The nearest axis point (of a palm: the nearest point of its rectangle).
    pub axis_point: Vector3<f64>,
    /// Signed distance to the surface (m, negative inside): from the nearest axis point, less
    /// the radius there.
    pub distance: f64,
}

/// The subject's arm shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmShape {
    /// Upper-arm radius at the shoulder and at the elbow (m).
    pub upper_radius: (f64, f64),
    /// Forearm radius at the elbow and at the wrist (m).
    pub fore_radius: (f64, f64),
    /// Hand radius (m).
    pub hand_radius: f64,
    /// Hand capsule axis as a share of the forearm (the fit's prior; the fit moves it).
    pub hand_share: f64,
    /// Radius of the shoulder's sphere (m): the upper arm's radius there until the shoulder
    /// breadth is known ([`ArmShape::with_shoulder_breadth`]).
    pub shoulder_radius: f64,
    /// A flat hand in place of the round one ([`ArmShape::with_palm`]).
    pub palm: Option<Palm>,
}

impl ArmShape {
    /// The shape of an arm with these segment lengths (m), from the proportions above.
    pub fn of_lengths(upper: f64, fore: f64) -> Self {
        ArmShape {
            upper_radius: (UPPER_RADIUS_SHARE.0 * upper, UPPER_RADIUS_SHARE.1 * upper),
            fore_radius: (FORE_RADIUS_SHARE.0 * fore, FORE_RADIUS_SHARE.1 * fore),
            hand_radius: HAND_RADIUS_SHARE * fore,
            hand_share: HAND_SHARE,
            shoulder_radius: UPPER_RADIUS_SHARE.0 * upper,
            palm: None,
        }
    }

    /// The same shape with a flat palm for the hand, its width in the plane `plane_normal`
    /// ([`Palm::plane_normal`]), sized from the forearm's length `fore` (m).
    pub fn with_palm(self, fore: f64, plane_normal: Option<Vector3<f64>>) -> Self {
        ArmShape {
            palm: Some(Palm {
                half_width_share: PALM_HALF_WIDTH_SHARE,
                radius: PALM_RADIUS_SHARE * fore,
                plane_normal,
            }),
            ..self
        }
    }

    /// The same shape with the shoulder's sphere sized from the subject's shoulder `breadth`
    /// (m, joint centre to joint centre), where it is known.
    pub fn with_shoulder_breadth(self, breadth: Option<f64>) -> Self {
        ArmShape {
            shoulder_radius: breadth
                .map_or(self.shoulder_radius, |b| SHOULDER_RADIUS_PER_BREADTH * b),
            ..self
        }
    }

    /// The same shape with the radii the silhouette measured, where it did (each segment's
    /// radius at its two ends).
    pub fn with_widths(self, upper: Option<(f64, f64)>, fore: Option<(f64, f64)>) -> Self {
        ArmShape {
            upper_radius: upper.unwrap_or(self.upper_radius),
            fore_radius: fore.unwrap_or(self.fore_radius),
            hand_radius: fore.map_or(self.hand_radius, |f| f.1 * 4.0 / 3.0),
            ..self
        }
    }

    /// The three segments' capsules and the shoulder's sphere (a capsule whose ends coincide),
    /// last.
    pub fn capsules(&self) -> [Capsule; 4] {
        let [upper, fore, hand] = self.segments();
        [
            upper,
            fore,
            hand,
            Capsule {
                segment: ArmSegment::UpperArm,
                a: SHOULDER,
                b: SHOULDER,
                radius: (self.shoulder_radius, self.shoulder_radius),
            },
        ]
    }

    /// The three segments' capsules: upper arm, forearm, hand.
    pub fn segments(&self) -> [Capsule; 3] {
        [
            Capsule {
                segment: ArmSegment::UpperArm,
                a: SHOULDER,
                b: ELBOW,
                radius: self.upper_radius,
            },
            Capsule {
                segment: ArmSegment::Forearm,
                a: ELBOW,
                b: WRIST,
                radius: self.fore_radius,
            },
            Capsule {
                segment: ArmSegment::Hand,
                a: WRIST,
                b: HAND,
                radius: (self.hand_radius, self.hand_radius),
            },
        ]
    }

    /// The capsule whose surface is nearest `p`.
    pub fn nearest(&self, pose: &ArmPose, p: &Vector3<f64>) -> Nearest {
        let mut best: Option<Nearest> = None;
        for (i, c) in self.capsules().iter().enumerate() {
            let (a, b) = (pose.points[c.a], pose.points[c.b]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 {
                ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut axis_point = a + ab * t;
            let mut radius = c.radius_at(t);
            if let (Some(palm), true) = (&self.palm, c.segment == ArmSegment::Hand) {
                // The nearest point of the palm's rectangle: beside the axis point, within
                // the half width.
                if let Some(across) = palm.across(&ab) {
                    let half = palm.half_width_share * len2.sqrt();
                    axis_point += across * (p - axis_point).dot(&across).clamp(-half, half);
                }
                radius = palm.radius;
            }
            let distance = (p - axis_point).norm() - radius;
            if best.is_none_or(|n| distance < n.distance) {
                best = Some(Nearest {
                    capsule: i,
                    t,
                    axis_point,
                    distance,
                });
            }
        }
        best.expect("four primitives")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::dense::model::{ArmPose, NP};

    #[test]
    fn the_palm_plane_from_depth_holds_the_widest_spread_beyond_the_wrist() {
        // A forearm pointing at the camera; beyond its wrist a palm 9 cm wide along `w` (level,
        // upright, diagonal) and 10 cm long; before the wrist a strip spread 20 cm across the
        // other way, which would win if it counted.
        let (elbow, wrist) = (
            Vector3::new(-0.15, 0.1, 1.9),
            Vector3::new(-0.15, 0.1, 1.65),
        );
        let d = (wrist - elbow).normalize();
        for w in [
            Vector3::x(),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 1.0, 0.0).normalize(),
        ] {
            let mut points = Vec::new();
            for i in 0..10 {
                for j in 0..9 {
                    let along = 0.02 + 0.01 * i as f64;
                    let across = -0.045 + 0.01125 * j as f64;
                    points.push(wrist + d * along + w * across);
                }
            }
            let other = d.cross(&w);
            for i in 0..40 {
                points.push(wrist - d * 0.05 + other * (-0.1 + 0.005 * i as f64));
            }
            let palm: Vec<_> = points
                .iter()
                .filter(|p| (*p - wrist).dot(&d) > 0.0)
                .collect();
            let mean = palm.iter().fold(Vector3::zeros(), |s, p| s + *p) / palm.len() as f64;
            let expected = mean.cross(&w).normalize();
            let n = Palm::plane_from_depth(&points, &elbow, &wrist).unwrap();
            assert!(n.dot(&expected).abs() > 0.999, "{n:?} against {expected:?}");
        }
        // Too few points beyond the wrist: no orientation.
        let few: Vec<_> = (0..10)
            .map(|i| wrist + d * 0.03 + Vector3::x() * 0.01 * i as f64)
            .collect();
        assert_eq!(Palm::plane_from_depth(&few, &elbow, &wrist), None);
    }

    fn pose() -> ArmPose {
        // Shoulder at the origin's side, arm hanging down the camera's y, 2 m away.
        let s = Vector3::new(0.0, 0.0, 2.0);
        ArmPose {
            x: [0.0; NP],
            points: [
                s,
                s + Vector3::new(0.0, 0.3, 0.0),
                s + Vector3::new(0.0, 0.3, -0.25),
                s + Vector3::new(0.0, 0.3, -0.35),
            ],
            derivatives: None,
        }
    }

    /// The shoulder's sphere has 0.17 of the breadth as its radius and explains a point in
    /// front of the deltoid; without a breadth it coincides with the upper arm's end and
    /// changes nothing.
    #[test]
    fn the_shoulder_sphere_is_sized_from_the_breadth() {
        let prior = ArmShape::of_lengths(0.30, 0.25);
        assert_eq!(prior.shoulder_radius, prior.upper_radius.0);
        assert_eq!(prior.with_shoulder_breadth(None), prior);
        let shape = prior.with_shoulder_breadth(Some(0.36));
        assert!((shape.shoulder_radius - 0.0612).abs() < 1e-12);
        // 6 cm in front of the joint centre, 1 cm down the arm: on the sphere, well outside
        // the upper arm's 4.8 cm capsule.
        let p = pose().points[SHOULDER] + Vector3::new(0.0, 0.01, -0.06);
        let near = shape.nearest(&pose(), &p);
        assert_eq!(near.capsule, 3);
        assert!(near.distance.abs() < 0.002, "{}", near.distance);
        let before = prior.nearest(&pose(), &p);
        assert_eq!(before.capsule, 0);
        assert!(before.distance > 0.01);
        // The segments are the same with or without the sphere.
        assert_eq!(shape.segments(), prior.segments());
    }

    /// A palm is the hand's axis swept across by its half width and rounded by its half
    /// thickness: a point over its face is its height above the face less the thickness away
    /// (where the round hand measures from the axis), one beyond its edge is measured from the
    /// edge.
    #[test]
    fn a_palm_is_a_rounded_rectangle_across_its_axis() {
        let fore = 0.25;
        let round = ArmShape::of_lengths(0.30, fore);
        let flat = round.with_palm(fore, None);
        let palm = flat.palm.expect("a palm");
        assert!((palm.radius - PALM_RADIUS_SHARE * fore).abs() < 1e-12);
        let pose = pose();
        let (w, h) = (pose.points[WRIST], pose.points[HAND]);
        let mid = (w + h) / 2.0;
        // Level palm (no knuckles): its width lies along the camera's x for an axis along z.
        let half = PALM_HALF_WIDTH_SHARE * (h - w).norm();
        for (across, up) in [(0.02, 0.05), (-0.025, 0.04), (0.07, 0.05)] {
            let p = mid + Vector3::new(across, up, 0.0);
            let n = flat.nearest(&pose, &p);
            assert_eq!(flat.capsules()[n.capsule].segment, ArmSegment::Hand);
            let beyond = (f64::abs(across) - half).max(0.0);
            let want = f64::hypot(beyond, up) - palm.radius;
            assert!(
                (n.distance - want).abs() < 1e-12,
                "{across}: {} vs {want}",
                n.distance
            );
            let r = round.nearest(&pose, &p);
            let want_round = f64::hypot(across, up) - round.hand_radius;
            assert!((r.distance - want_round).abs() < 1e-12);
        }
        // Oriented by the knuckles: the width runs across the axis within the plane of the two
        // knuckles' viewing rays.
        let (index, pinky) = (
            (mid + Vector3::new(-0.04, 0.01, 0.0)).normalize(),
            (mid + Vector3::new(0.04, -0.01, 0.0)).normalize(),
        );
        let normal = Palm::knuckle_plane(&index, &pinky).expect("distinct rays");
        assert!(normal.dot(&index).abs() < 1e-12 && normal.dot(&pinky).abs() < 1e-12);
        let oriented = round.with_palm(fore, Some(normal)).palm.unwrap();
        let across = oriented.across(&(h - w)).unwrap();
        assert!(across.dot(&normal).abs() < 1e-12 && across.dot(&(h - w)).abs() < 1e-12);
        assert_eq!(Palm::knuckle_plane(&index, &index), None);
    }
}
