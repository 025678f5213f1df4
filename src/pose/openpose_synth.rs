//! Synthetic OpenPose BODY_25 outputs rendered from known skeletons, for tests and benchmarks
//! of the decoder ([`super::openpose_decode`]) without a network.
//!
//! The maps follow the way OpenPose's training targets are built: each part heatmap is the
//! pixel-wise maximum of isotropic Gaussians (`exp(−d²/2σ²)`, sampled at pixel centres) around
//! that part of every person; each PAF is the unit vector A→B on the pixels within
//! `limb_width` of the limb's line (perpendicular distance) whose projection lies on the
//! segment extended by `limb_width` at both ends (so that the rounded end samples of the line
//! integral are covered), averaged over the persons that cover a pixel; the background channel
//! is `1 − max(parts)`.

use super::body25::BODY25_LEN;
use super::openpose_decode::{CHANNELS, MAP_INDEX, PAF_OFFSET, PAIRS};

/// A skeleton to render: the position of each BODY-25 part (net-input pixels), `None` if absent.
pub type Skeleton = [Option<[f32; 2]>; BODY25_LEN];

/// Rendering settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderParams {
    /// Gaussian standard deviation of the part heatmaps, pixels.
    pub sigma: f32,
    /// Half-width of the PAF band around each limb, pixels.
    pub limb_width: f32,
    /// Peak value of each heatmap Gaussian.
    pub peak: f32,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            sigma: 1.0,
            limb_width: 2.0,
            peak: 1.0,
        }
    }
}

/// Renders the `[78, height, width]` output for `people`.
pub fn render(people: &[Skeleton], width: usize, height: usize, p: &RenderParams) -> Vec<f32> {
    let plane = width * height;
    let mut maps = vec![0.0f32; CHANNELS * plane];
    // Heatmaps: only the ±4σ box around each part is touched (beyond it exp(−8) is < 4e-4;
    // the value there is 0, as far from any part).
    let reach = (4.0 * p.sigma).ceil() as i64;
    for person in people {
        for (part, pos) in person.iter().enumerate() {
            let Some([cx, cy]) = *pos else { continue };
            let map = &mut maps[part * plane..(part + 1) * plane];
            let (x0, y0) = (cx.round() as i64 - reach, cy.round() as i64 - reach);
            for y in y0.max(0)..(y0 + 2 * reach + 1).min(height as i64) {
                for x in x0.max(0)..(x0 + 2 * reach + 1).min(width as i64) {
                    let d2 = (x as f32 - cx).powi(2) + (y as f32 - cy).powi(2);
                    let v = p.peak * (-d2 / (2.0 * p.sigma * p.sigma)).exp();
                    let cell = &mut map[y as usize * width + x as usize];
                    *cell = cell.max(v);
                }
            }
        }
    }
    // Background.
    for i in 0..plane {
        let m = (0..BODY25_LEN)
            .map(|c| maps[c * plane + i])
            .fold(0.0, f32::max);
        maps[BODY25_LEN * plane + i] = 1.0 - m;
    }
    // PAFs: sum of unit vectors and a coverage count, then the average.
    let mut count = vec![0u16; plane];
    for (k, &(a, b)) in PAIRS.iter().enumerate() {
        count.iter_mut().for_each(|c| *c = 0);
        let (mx, my) = MAP_INDEX[k];
        let (cx, cy) = (PAF_OFFSET + mx, PAF_OFFSET + my);
        for person in people {
            let (Some(pa), Some(pb)) = (person[a], person[b]) else {
                continue;
            };
            let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
            let len = dx.hypot(dy);
            if len < 1e-6 {
                continue;
            }
            let (ux, uy) = (dx / len, dy / len);
            let w = p.limb_width;
            let xs = (pa[0].min(pb[0]) - w).floor().max(0.0) as usize;
            let xe = ((pa[0].max(pb[0]) + w).ceil() as usize).min(width - 1);
            let ys = (pa[1].min(pb[1]) - w).floor().max(0.0) as usize;
            let ye = ((pa[1].max(pb[1]) + w).ceil() as usize).min(height - 1);
            for y in ys..=ye {
                for x in xs..=xe {
                    let (rx, ry) = (x as f32 - pa[0], y as f32 - pa[1]);
                    let along = rx * ux + ry * uy;
                    let across = (rx * uy - ry * ux).abs();
                    if (-w..=len + w).contains(&along) && across <= w {
                        let i = y * width + x;
                        maps[cx * plane + i] += ux;
                        maps[cy * plane + i] += uy;
                        count[i] += 1;
                    }
                }
            }
        }
        for (i, &c) in count.iter().enumerate() {
            if c > 1 {
                maps[cx * plane + i] /= c as f32;
                maps[cy * plane + i] /= c as f32;
            }
        }
    }
    maps
}

/// A standing person facing the camera, neck at `neck`, `scale` ≈ pixels per 1/10 of the body
/// height (so the body is about `10 · scale` tall). The subject's right side is on the image
/// left. All 25 parts present.
pub fn standing_person(neck: [f32; 2], scale: f32) -> Skeleton {
    // Offsets from the neck in units of `scale` (x right, y down), BODY-25 order.
    const OFFSETS: [[f32; 2]; BODY25_LEN] = [
        [0.0, -1.3],   // Nose
        [0.0, 0.0],    // Neck
        [-1.2, 0.1],   // RShoulder
        [-1.6, 1.8],   // RElbow
        [-1.8, 3.4],   // RWrist
        [1.2, 0.1],    // LShoulder
        [1.6, 1.8],    // LElbow
        [1.8, 3.4],    // LWrist
        [0.0, 3.6],    // MidHip
        [-0.7, 3.6],   // RHip
        [-0.8, 5.9],   // RKnee
        [-0.9, 8.1],   // RAnkle
        [0.7, 3.6],    // LHip
        [0.8, 5.9],    // LKnee
        [0.9, 8.1],    // LAnkle
        [-0.35, -1.6], // REye
        [0.35, -1.6],  // LEye
        [-0.7, -1.4],  // REar
        [0.7, -1.4],   // LEar
        [1.4, 8.7],    // LBigToe
        [1.7, 8.55],   // LSmallToe
        [0.8, 8.6],    // LHeel
        [-1.4, 8.7],   // RBigToe
        [-1.7, 8.55],  // RSmallToe
        [-0.8, 8.6],   // RHeel
    ];
    let mut s = [None; BODY25_LEN];
    for (dst, o) in s.iter_mut().zip(OFFSETS) {
        *dst = Some([neck[0] + o[0] * scale, neck[1] + o[1] * scale]);
    }
    s
}
