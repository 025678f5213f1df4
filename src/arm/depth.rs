//! Depth at a keypoint: the robust depth seen around a colour pixel, and a keypoint lifted to
//! the 3-D point behind it.
//!
//! Two effects dominate the error of naive per-pixel lifting and are handled here:
//!
//! 1. **Holes, edges and thin limbs.** The depth at a keypoint is taken from a small window
//!    around it, clustered by depth gaps, so that background seen past a thin limb is not
//!    averaged in: the cluster holding the keypoint's own pixel wins, else the front-most
//!    populated cluster. A keypoint without valid depth is *missing*, never a point at the
//!    camera centre.
//! 2. **Surface vs joint centre.** The camera sees skin or clothing a few centimetres in front
//!    of the joint centre, so each measured point is pushed back along its viewing ray by a
//!    typical half-thickness of that joint ([`surface_offset_m`]). Self-occlusion (the hand in
//!    front of the elbow) is the arm estimators' business ([`super::rays`]).

use nalgebra::Vector3;
use serde::Serialize;

use super::keypoint::{DepthSource, Keypoint3d};
use crate::camera::{AlignOnDemand, PixelRect};
use crate::pose::Joint;

/// The raw depth pixels of an [`AlignedDepth`]: an image at hand (the camera aligned it), or
/// aligned where it is read.
#[derive(Debug, Clone, Copy)]
pub enum DepthPixels<'a> {
    /// Row-major raw depth, 0 = invalid.
    Ready(&'a [u16]),
    /// Aligned a tile at a time as pixels are read.
    OnDemand(&'a AlignOnDemand<'a>),
}

impl<'a> From<&'a [u16]> for DepthPixels<'a> {
    fn from(data: &'a [u16]) -> Self {
        DepthPixels::Ready(data)
    }
}

impl<'a> From<&'a Vec<u16>> for DepthPixels<'a> {
    fn from(data: &'a Vec<u16>) -> Self {
        DepthPixels::Ready(data)
    }
}

/// A depth image aligned to the colour image (same size), raw units and their scale.
#[derive(Debug, Clone, Copy)]
pub struct AlignedDepth<'a> {
    /// Width (= colour width).
    pub width: u32,
    /// Height (= colour height).
    pub height: u32,
    /// The raw depth, 0 = invalid.
    pub data: DepthPixels<'a>,
    /// Metres per unit (float32 as the SDK computes depth: `raw * scale` in f32).
    pub scale: f32,
    /// The pixels `data` holds (it was aligned only there); lookups outside find no depth.
    pub valid: PixelRect,
}

impl AlignedDepth<'_> {
    /// The depth (m, the SDK's f32 `raw * scale`) at pixel `(x, y)`, if it holds a valid one
    /// within `window`'s depth range.
    pub fn meters(&self, x: i64, y: i64, window: &DepthWindow) -> Option<f64> {
        let (w, h) = (self.width as i64, self.height as i64);
        if x < 0 || y < 0 || x >= w || y >= h || !self.valid.contains(x, y) {
            return None;
        }
        let raw = match self.data {
            DepthPixels::Ready(d) => *d.get((y * w + x) as usize)?,
            DepthPixels::OnDemand(a) => a.raw(x as u32, y as u32),
        };
        let m = (raw as f32 * self.scale) as f64;
        (raw != 0 && m >= window.min_depth_m && m <= window.max_depth_m).then_some(m)
    }
}

/// Parameters of the depth lookup: the window around a pixel and how it is split into surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DepthWindow {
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

impl Default for DepthWindow {
    fn default() -> Self {
        DepthWindow {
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
pub const fn surface_offset_m(joint: Joint) -> f64 {
    use Joint::*;
    match joint {
        Neck => 0.05,
        RShoulder | LShoulder => 0.045,
        RElbow | LElbow => 0.035,
        RWrist | LWrist => 0.025,
        MidHip | RHip | LHip => 0.08,
        RKnee | LKnee => 0.045,
        RAnkle | LAnkle => 0.035,
        _ => 0.0,
    }
}

/// The valid depths (m) in the (2r+1)² window around pixel `(cu, cv)`, sorted; `None` when
/// there are none.
pub fn window_samples(
    depth: &AlignedDepth,
    cu: i64,
    cv: i64,
    r: i64,
    opts: &DepthWindow,
) -> Option<Vec<f64>> {
    let mut samples: Vec<f64> = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
    for y in cv - r..=cv + r {
        for x in cu - r..=cu + r {
            if let Some(m) = depth.meters(x, y, opts) {
                samples.push(m);
            }
        }
    }
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(f64::total_cmp);
    Some(samples)
}

/// The robust depth (m) seen at colour pixel `(u, v)`: `(depth, valid samples)`, or `None`.
pub fn depth_at(depth: &AlignedDepth, u: f64, v: f64, opts: &DepthWindow) -> Option<(f64, u16)> {
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    // Pixel centres at integers (librealsense convention).
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let (w, h) = (depth.width as i64, depth.height as i64);
    if cu < 0 || cv < 0 || cu >= w || cv >= h {
        return None;
    }
    let at = |x: i64, y: i64| depth.meters(x, y, opts);
    let samples = window_samples(depth, cu, cv, opts.window_radius as i64, opts)?;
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
    joint: Joint,
    pixel: Option<[f64; 2]>,
    depth: &AlignedDepth,
    deproject: &dyn Fn([f64; 2], f64) -> [f64; 3],
    opts: &DepthWindow,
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
    let p = p * ((n + surface_offset_m(joint)) / n);
    Keypoint3d {
        position: Some([p.x, p.y, p.z]),
        source: DepthSource::Measured,
        samples,
    }
}
