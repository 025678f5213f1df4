//! Subject calibration of the arm's shape: the radii of the upper arm and the forearm from the
//! width of their silhouettes, over the session.
//!
//! Lengths are the subject model's ([`crate::arm::subject`]); the radii start from the
//! proportions of [`super::shape`] and are replaced by what the depth shows once enough frames
//! agree. A frame's measurement uses the points the fit assigned to a segment, away from its
//! ends (the shoulder's and the elbow's spheres), and their offset from the fitted axis *across*
//! the viewing ray — which does not depend on how deep the fit put the axis, unlike the depth of
//! the surface. Pixels sample a cylinder's silhouette uniformly across its width, so the
//! offsets are uniform in `[0, r]` and their 90th percentile is `0.9·r`. The taper (the ratio
//! of the two ends' radii) stays the proportions'; the silhouette scales it: each offset is
//! divided by the proportional radius at its place along the segment.

use nalgebra::Vector3;

use super::model::ArmPose;
use super::shape::ArmShape;

/// Frames with a measurement before the session's radius replaces the proportional one.
pub const MIN_FRAMES: usize = 10;
/// Measurements kept per segment (the session's first ones: the median settles long before).
const MAX_SAMPLES: usize = 301;
/// Points a frame needs on a segment to measure its width.
const MIN_POINTS: usize = 15;
/// A segment seen nearly end-on (its axis within 30° of the viewing ray) shows no width.
const MIN_SINE: f64 = 0.5;
/// Measured widths outside this range of the proportional one are discarded (a sleeve, the
/// torso next to the arm).
const PLAUSIBLE: (f64, f64) = (0.6, 1.8);

/// A segment's radii at its two ends (m).
pub type EndRadii = (f64, f64);

/// The session's silhouette-width measurements of one arm.
#[derive(Debug, Clone, Default)]
pub struct WidthCalibration {
    upper: Vec<f64>,
    fore: Vec<f64>,
}

/// How much wider than `prior` capsule `k` is in this frame's points (1 = as the proportions).
fn segment_scale(
    pose: &ArmPose,
    shape: &ArmShape,
    points: &[Vector3<f64>],
    k: usize,
    prior: &ArmShape,
) -> Option<f64> {
    let c = shape.capsules()[k];
    let expected = prior.capsules()[k];
    let (a, b) = (pose.points[c.a], pose.points[c.b]);
    let axis = (b - a).try_normalize(1e-9)?;
    let mut offsets: Vec<f64> = Vec::new();
    for p in points {
        let near = shape.nearest(pose, p);
        if near.capsule != k || !(0.2..=0.8).contains(&near.t) {
            continue;
        }
        let off = p - near.axis_point;
        let r = expected.radius_at(near.t);
        if off.norm() > 2.0 * r {
            continue;
        }
        let ray = near.axis_point.normalize();
        let across = axis.cross(&ray);
        if across.norm() < MIN_SINE {
            continue;
        }
        offsets.push(off.dot(&across.normalize()).abs() / r);
    }
    if offsets.len() < MIN_POINTS {
        return None;
    }
    offsets.sort_by(f64::total_cmp);
    let s = offsets[(offsets.len() * 9) / 10] / 0.9;
    (PLAUSIBLE.0..=PLAUSIBLE.1).contains(&s).then_some(s)
}

fn median(v: &[f64]) -> Option<f64> {
    if v.len() < MIN_FRAMES {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    Some(s[s.len() / 2])
}

impl WidthCalibration {
    /// Adds this frame's measurements from the fitted `pose` of `shape` and its arm `points`;
    /// `prior` is the proportional shape the radii are checked against.
    pub fn observe(
        &mut self,
        pose: &ArmPose,
        shape: &ArmShape,
        prior: &ArmShape,
        points: &[Vector3<f64>],
    ) {
        for (k, list) in [(0, &mut self.upper), (1, &mut self.fore)] {
            if list.len() < MAX_SAMPLES {
                if let Some(s) = segment_scale(pose, shape, points, k, prior) {
                    list.push(s);
                }
            }
        }
    }

    /// The session's upper-arm and forearm radii at their two ends (m), once measured on
    /// enough frames; `prior` is the proportional shape the measurements scale.
    pub fn radii(&self, prior: &ArmShape) -> (Option<EndRadii>, Option<EndRadii>) {
        let scaled = |s: f64, r: (f64, f64)| (s * r.0, s * r.1);
        (
            median(&self.upper).map(|s| scaled(s, prior.upper_radius)),
            median(&self.fore).map(|s| scaled(s, prior.fore_radius)),
        )
    }
}
