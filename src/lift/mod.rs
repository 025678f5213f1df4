//! Lift: 2-D keypoints + depth aligned to colour → 3-D keypoints in the colour camera frame.
//!
//! Two effects dominate the error of naive per-pixel lifting and are handled here:
//!
//! 1. **Holes, edges and thin limbs.** The depth at a keypoint is taken from a small window
//!    around it, clustered by depth gaps, so that background seen past a thin limb is not
//!    averaged in: the cluster holding the keypoint's own pixel wins, else the front-most
//!    populated cluster. A keypoint without valid depth is *missing*, never a point at the
//!    camera centre.
//! 2. **Surface vs joint centre, and self-occlusion.** The camera sees skin or clothing a few
//!    centimetres in front of the joint centre, so each measured point is pushed back along its
//!    viewing ray by a typical half-thickness of that joint. When a limb points at the camera,
//!    the elbow's and the wrist's pixels show the hand in front of them: the elbow and wrist
//!    are then placed on their viewing rays by [`arm_fit`] — a three-capsule arm model whose
//!    surface must match the depth along the whole 2-D arm, with the session's segment lengths
//!    and the previous frame as priors — and marked *constrained* where that differs from their
//!    own depth by more than 4 cm.
//!
//! Each keypoint records how its 3-D position was obtained ([`DepthSource`]) so a reviewer can
//! see it in the log.

use nalgebra::Vector3;

use crate::camera::PixelRect;
use serde::Serialize;

pub mod arm_fit;

pub use arm_fit::{fit_arm, ArmFit, ArmObservation, ArmPriors, ArmShape, Probe};

/// How a 3-D keypoint was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthSource {
    /// Depth measured around the keypoint's pixel.
    Measured,
    /// Placed on its viewing ray from segment-length constraints (occluded or inconsistent).
    Constrained,
    /// Given directly in 3-D (e.g. ground-truth or OpenPose 3-D keypoints).
    Given,
    /// No usable depth: the keypoint is missing.
    Missing,
}

/// A lifted keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Keypoint3d {
    /// Position in the colour camera frame (m); `None` when missing.
    pub position: Option<[f64; 3]>,
    /// How it was obtained.
    pub source: DepthSource,
    /// Valid depth samples in the window (0 when not measured).
    pub samples: u16,
}

impl Keypoint3d {
    /// A missing keypoint.
    pub const MISSING: Keypoint3d = Keypoint3d {
        position: None,
        source: DepthSource::Missing,
        samples: 0,
    };

    /// The position as a vector.
    pub fn vector(&self) -> Option<Vector3<f64>> {
        self.position.map(Vector3::from)
    }
}

/// A depth image aligned to the colour image (same size), raw units and their scale.
#[derive(Debug, Clone, Copy)]
pub struct AlignedDepth<'a> {
    /// Width (= colour width).
    pub width: u32,
    /// Height (= colour height).
    pub height: u32,
    /// Row-major raw depth, 0 = invalid.
    pub data: &'a [u16],
    /// Metres per unit (float32 as the SDK computes depth: `raw * scale` in f32).
    pub scale: f32,
    /// The pixels `data` holds (it was aligned only there); lookups outside find no depth.
    pub valid: PixelRect,
}

/// Parameters of the depth lookup.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LiftOptions {
    /// Window half-size in pixels (window is (2r+1)²).
    pub window_radius: i32,
    /// A jump larger than this (m) between sorted window depths separates two surfaces.
    pub cluster_gap_m: f64,
    /// Minimum share of the window's valid samples for the front-most cluster to be used when
    /// the keypoint's own pixel has no depth.
    pub min_cluster_share: f64,
    /// Valid depth range (m).
    pub min_depth_m: f64,
    /// Valid depth range (m).
    pub max_depth_m: f64,
}

impl Default for LiftOptions {
    fn default() -> Self {
        LiftOptions {
            window_radius: 3,
            cluster_gap_m: 0.04,
            min_cluster_share: 0.2,
            min_depth_m: 0.2,
            max_depth_m: 10.0,
        }
    }
}

/// Typical distance (m) from the visible surface to the joint centre, along the viewing ray,
/// for BODY-25 keypoints (0 for face points, which are on the surface).
pub fn surface_offset_m(body25_index: usize) -> f64 {
    match body25_index {
        1 => 0.05,          // neck
        2 | 5 => 0.045,     // shoulders
        3 | 6 => 0.035,     // elbows
        4 | 7 => 0.025,     // wrists
        8 | 9 | 12 => 0.08, // hips
        10 | 13 => 0.045,   // knees
        11 | 14 => 0.035,   // ankles
        _ => 0.0,
    }
}

/// The robust depth (m) seen at colour pixel `(u, v)`: `(depth, valid samples)`, or `None`.
pub fn depth_at(depth: &AlignedDepth, u: f64, v: f64, opts: &LiftOptions) -> Option<(f64, u16)> {
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    // Pixel centres at integers (librealsense convention).
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let (w, h) = (depth.width as i64, depth.height as i64);
    if cu < 0 || cv < 0 || cu >= w || cv >= h {
        return None;
    }
    let at = |x: i64, y: i64| -> Option<f64> {
        if x < 0 || y < 0 || x >= w || y >= h || !depth.valid.contains(x, y) {
            return None;
        }
        let raw = *depth.data.get((y * w + x) as usize)?;
        let m = (raw as f32 * depth.scale) as f64;
        (raw != 0 && m >= opts.min_depth_m && m <= opts.max_depth_m).then_some(m)
    };
    let r = opts.window_radius as i64;
    let mut samples: Vec<f64> = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
    for y in cv - r..=cv + r {
        for x in cu - r..=cu + r {
            if let Some(m) = at(x, y) {
                samples.push(m);
            }
        }
    }
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(f64::total_cmp);
    // Split into surfaces at gaps.
    let mut clusters: Vec<&[f64]> = Vec::new();
    let mut start = 0;
    for i in 1..=samples.len() {
        if i == samples.len() || samples[i] - samples[i - 1] > opts.cluster_gap_m {
            clusters.push(&samples[start..i]);
            start = i;
        }
    }
    let centre = at(cu, cv);
    let chosen = match centre {
        Some(c) => clusters
            .iter()
            .find(|cl| cl[0] <= c && c <= cl[cl.len() - 1])
            .copied(),
        None => {
            let min = ((samples.len() as f64) * opts.min_cluster_share).ceil() as usize;
            clusters.iter().find(|cl| cl.len() >= min.max(1)).copied()
        }
    }?;
    Some((chosen[chosen.len() / 2], chosen.len() as u16))
}

/// Lifts one keypoint: robust depth, deprojection through `deproject(pixel, depth) → point`
/// (the colour camera's model), then the surface-to-centre offset along the viewing ray.
pub fn lift_keypoint(
    index: usize,
    pixel: Option<[f64; 2]>,
    depth: &AlignedDepth,
    deproject: &dyn Fn([f64; 2], f64) -> [f64; 3],
    opts: &LiftOptions,
) -> Keypoint3d {
    let Some(px) = pixel else {
        return Keypoint3d::MISSING;
    };
    let Some((d, samples)) = depth_at(depth, px[0], px[1], opts) else {
        return Keypoint3d::MISSING;
    };
    let p = Vector3::from(deproject(px, d));
    let n = p.norm();
    if !(n.is_finite() && n > 0.0) {
        return Keypoint3d::MISSING;
    }
    let p = p * ((n + surface_offset_m(index)) / n);
    Keypoint3d {
        position: Some([p.x, p.y, p.z]),
        source: DepthSource::Measured,
        samples,
    }
}

/// Ranges `t` along the unit `ray` (from the camera centre) at which a point lies at
/// `radius` from `centre`: the two intersections of the ray with that sphere, or, when the ray
/// misses it, the single point of closest approach (the best the length allows).
pub fn ray_sphere(ray: &Vector3<f64>, centre: &Vector3<f64>, radius: f64) -> Vec<f64> {
    let Some(d) = ray.try_normalize(1e-12) else {
        return Vec::new();
    };
    let b = d.dot(centre);
    let disc = b * b - centre.norm_squared() + radius * radius;
    let mut out = if disc > 0.0 {
        vec![b - disc.sqrt(), b + disc.sqrt()]
    } else {
        vec![b]
    };
    out.retain(|t| t.is_finite() && *t > 0.05);
    out
}

/// Places a joint on its viewing ray at `length` from its parent joint, treating the measured
/// range as what it physically is: a *lower bound* (the joint centre cannot be in front of the
/// surface the camera sees along its ray; an occluder — the hand in front of the elbow — only
/// makes the measurement nearer).
///
/// Returns the chosen range and whether it replaces the measurement:
/// * candidates nearer than the visible surface (`measured − offset − 2 cm`) are dropped;
/// * the candidate nearest the measurement (else nearest `prefer`) is chosen;
/// * the measurement is kept when it is not more than `occlusion_m` in front of that candidate.
pub fn resolve_on_ray(
    ray: &Vector3<f64>,
    parent: &Vector3<f64>,
    length: f64,
    measured: Option<f64>,
    offset: f64,
    prefer: Option<f64>,
    occlusion_m: f64,
) -> Option<(f64, bool)> {
    let mut cands = ray_sphere(ray, parent, length);
    if let Some(m) = measured {
        let visible = m - offset;
        let behind: Vec<f64> = cands
            .iter()
            .copied()
            .filter(|t| *t >= visible - 0.02)
            .collect();
        if !behind.is_empty() {
            cands = behind;
        }
    }
    let target = measured.or(prefer)?;
    let t = cands
        .into_iter()
        .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))?;
    match measured {
        Some(m) if m >= t - occlusion_m => Some((m, false)),
        _ => Some((t, true)),
    }
}

/// Running per-session estimate of one segment length (median of accepted samples).
///
/// Asked every frame, so it keeps the samples in two heaps (the lower half and the upper
/// half) instead of sorting them all each time: O(log n) per sample, O(1) per query, which
/// keeps hour-long sessions as fast at the end as at the start. Samples are positive finite
/// lengths, whose IEEE-754 bit patterns order like the values, so the heaps hold `u64` bits.
#[derive(Debug, Clone, Default)]
pub struct SegmentLength {
    /// Largest of the lower half on top.
    lower: std::collections::BinaryHeap<u64>,
    /// Smallest of the upper half on top; holds `n - n/2` of the `n` samples.
    upper: std::collections::BinaryHeap<std::cmp::Reverse<u64>>,
}

impl SegmentLength {
    /// Most samples kept: a bound on memory (at 30 fps, 55 minutes of side-on views).
    const MAX_SAMPLES: usize = 100_000;

    /// Adds a measured length if it is anthropometrically plausible (`[lo, hi]` m, `lo > 0`).
    pub fn add(&mut self, length: f64, lo: f64, hi: f64) {
        if !(length.is_finite() && length > 0.0 && (lo..=hi).contains(&length))
            || self.count() >= Self::MAX_SAMPLES
        {
            return;
        }
        let bits = length.to_bits();
        match self.upper.peek() {
            Some(&std::cmp::Reverse(min_upper)) if bits < min_upper => self.lower.push(bits),
            _ => self.upper.push(std::cmp::Reverse(bits)),
        }
        // Rebalance so that the upper half holds `n - n/2` samples.
        let n = self.count();
        while self.upper.len() > n - n / 2 {
            let std::cmp::Reverse(b) = self.upper.pop().expect("non-empty");
            self.lower.push(b);
        }
        while self.upper.len() < n - n / 2 {
            let b = self.lower.pop().expect("non-empty");
            self.upper.push(std::cmp::Reverse(b));
        }
    }

    /// The median so far (the upper one, `sorted[n / 2]`, for an even count), if at least
    /// `min_samples` were accepted.
    pub fn median(&self, min_samples: usize) -> Option<f64> {
        if self.count() < min_samples.max(1) {
            return None;
        }
        self.upper.peek().map(|r| f64::from_bits(r.0))
    }

    /// Number of accepted samples.
    pub fn count(&self) -> usize {
        self.lower.len() + self.upper.len()
    }
}

#[cfg(test)]
mod tests {
    use super::SegmentLength;

    /// The running median equals `sorted[n / 2]` of the accepted samples after every sample,
    /// with repeats and rejected values mixed in.
    #[test]
    fn running_median_equals_the_sorted_middle() {
        let mut seg = SegmentLength::default();
        let mut accepted: Vec<f64> = Vec::new();
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        for i in 0..2000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // 0.10 … 0.50 m in 1 mm steps: repeats, and values outside [0.18, 0.45].
            let v = 0.10 + (x % 401) as f64 * 1e-3;
            let v = if i % 97 == 0 { f64::NAN } else { v };
            seg.add(v, 0.18, 0.45);
            if v.is_finite() && (0.18..=0.45).contains(&v) {
                accepted.push(v);
            }
            assert_eq!(seg.count(), accepted.len());
            let mut sorted = accepted.clone();
            sorted.sort_by(f64::total_cmp);
            assert_eq!(
                seg.median(1),
                sorted.get(sorted.len() / 2).copied(),
                "after {i}"
            );
        }
        assert!(accepted.len() > 1000);
        assert_eq!(seg.median(accepted.len() + 1), None);
    }
}
