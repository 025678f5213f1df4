//! RealSense-like degradations, all drawn from a seeded PRNG so a capture is a pure function
//! of its seed.
//!
//! * depth noise: Gaussian with the stereo model `σ(z) = z² · s / (f · B)` (subpixel disparity
//!   error `s`, depth focal length `f` in pixels, baseline `B`), so it grows with z² (drawn as
//!   an Irwin–Hall approximation of the normal, see [`Rng::normal_fast`]);
//! * invalid depth at silhouettes: pixels at a depth discontinuity drop out with probability
//!   `edge_dropout`, and the far surface just left of a near object is lost over the occlusion
//!   band the stereo baseline implies (`f·B·(1/z_near − 1/z_far)` pixels), as on D4xx cameras
//!   whose reference imager is the left one;
//! * holes: a few random elliptical blobs of invalid depth per frame;
//! * colour: a [1 2 1]/4 blur in x and y, then additive noise per channel.
//!
//! Rows draw from their own generator (seeded from the frame seed and the row), so results do
//! not depend on evaluation order.

use serde::Serialize;

use crate::camera::stereo;

/// SplitMix64: tiny, fast, and good enough for image noise.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// A generator for a sub-stream (`key`) of `seed`.
    pub fn derive(seed: u64, key: u64) -> Self {
        let mut r = Rng::new(seed.wrapping_add(key.wrapping_mul(0xD1B5_4A32_D192_ED03)));
        r.next_u64();
        r
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Approximately standard normal: the Irwin–Hall sum of four 16-bit uniforms, scaled
    /// (bounded at ±3.46σ; an order of magnitude cheaper than Box–Muller, for pixel noise).
    pub fn normal_fast(&mut self) -> f64 {
        let b = self.next_u64();
        let sum = (b & 0xffff) + ((b >> 16) & 0xffff) + ((b >> 32) & 0xffff) + (b >> 48);
        (sum as f64 / 65536.0 - 2.0) * 3f64.sqrt()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Strength of the degradations (all zero = a perfect sensor).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Degradations {
    /// Subpixel disparity error `s` of the depth noise model (pixels); 0 = no depth noise.
    pub disparity_subpixel: f64,
    /// Stereo baseline (m) of the noise and occlusion models.
    pub baseline_m: f64,
    /// Probability that a pixel on a depth discontinuity is invalid.
    pub edge_dropout: f64,
    /// Invalidate the occlusion band left of near objects.
    pub occlusion_shadow: bool,
    /// Mean number of holes per depth frame.
    pub holes_per_frame: f64,
    /// Standard deviation of the colour noise (8-bit levels).
    pub color_noise: f64,
    /// Apply the [1 2 1] colour blur.
    pub color_blur: bool,
}

impl Degradations {
    /// A perfect sensor.
    pub fn none() -> Self {
        Degradations {
            disparity_subpixel: 0.0,
            baseline_m: 0.05,
            edge_dropout: 0.0,
            occlusion_shadow: false,
            holes_per_frame: 0.0,
            color_noise: 0.0,
            color_blur: false,
        }
    }
    /// Values typical of a D435 indoors.
    pub fn realsense() -> Self {
        Degradations {
            disparity_subpixel: stereo::D4XX_SUBPIXEL_PX,
            baseline_m: stereo::D4XX_BASELINE_M,
            edge_dropout: 0.5,
            occlusion_shadow: true,
            holes_per_frame: 3.0,
            color_noise: 2.0,
            color_blur: true,
        }
    }
    /// True when nothing is degraded.
    pub fn is_none(&self) -> bool {
        self.disparity_subpixel == 0.0
            && self.edge_dropout == 0.0
            && !self.occlusion_shadow
            && self.holes_per_frame == 0.0
            && self.color_noise == 0.0
            && !self.color_blur
    }
}

/// Runs `f(row_index, row)` over the rows of `data` on a few threads (bands of rows).
pub(crate) fn par_rows<T: Send>(
    data: &mut [T],
    row_len: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    let rows = data.len() / row_len.max(1);
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .clamp(1, 8);
    let per = rows.div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (b, band) in data.chunks_mut(per * row_len).enumerate() {
            let f = &f;
            s.spawn(move || {
                for (k, row) in band.chunks_mut(row_len).enumerate() {
                    f(b * per + k, row);
                }
            });
        }
    });
}

/// Degrades a depth image in metres in place (0 = invalid). `fx` is the depth focal length.
pub fn degrade_depth(z: &mut [f32], width: usize, fx: f64, d: &Degradations, seed: u64) {
    let height = z.len() / width;
    let clean = z.to_vec();
    let clean = &clean;
    let fb = fx * d.baseline_m;
    par_rows(z, width, |y, out| {
        let mut rng = Rng::derive(seed, y as u64 + 1);
        let row = &clean[y * width..(y + 1) * width];
        if d.disparity_subpixel > 0.0 {
            for v in out.iter_mut() {
                if *v > 0.0 {
                    let zz = f64::from(*v);
                    let sigma = stereo::depth_sigma_m(zz, fx, d.disparity_subpixel, d.baseline_m);
                    *v = (zz + sigma * rng.normal_fast()).max(0.0) as f32;
                }
            }
        }
        if d.edge_dropout > 0.0 {
            let up = (y > 0).then(|| &clean[(y - 1) * width..y * width]);
            let down = (y + 1 < height).then(|| &clean[(y + 1) * width..(y + 2) * width]);
            for x in 0..width {
                let c = row[x];
                let disc = |o: f32| (o - c).abs() > 0.04 * c.max(o) || (o == 0.0) != (c == 0.0);
                let edge = (x > 0 && disc(row[x - 1]))
                    || (x + 1 < width && disc(row[x + 1]))
                    || up.is_some_and(|r| disc(r[x]))
                    || down.is_some_and(|r| disc(r[x]));
                if edge && rng.uniform() < d.edge_dropout {
                    out[x] = 0.0;
                }
            }
        }
        if d.occlusion_shadow {
            for x in 1..width {
                let (far, near) = (row[x - 1], row[x]);
                if near > 0.0 && far > near * 1.04 {
                    let band = fb * (1.0 / f64::from(near) - 1.0 / f64::from(far));
                    let n = band.round() as usize;
                    for o in out[x.saturating_sub(n)..x].iter_mut() {
                        *o = 0.0;
                    }
                }
            }
        }
    });
    if d.holes_per_frame > 0.0 {
        let mut rng = Rng::derive(seed, 0);
        // Poisson count by inversion.
        let (mut k, mut p, l) = (0usize, rng.uniform(), (-d.holes_per_frame).exp());
        while p > l && k < 64 {
            k += 1;
            p *= rng.uniform();
        }
        for _ in 0..k {
            let cx = rng.uniform() * width as f64;
            let cy = rng.uniform() * height as f64;
            let rx = 2.0 + 5.0 * rng.uniform();
            let ry = 2.0 + 5.0 * rng.uniform();
            let (x0, x1) = (
                (cx - rx).max(0.0) as usize,
                ((cx + rx) as usize).min(width - 1),
            );
            let (y0, y1) = (
                (cy - ry).max(0.0) as usize,
                ((cy + ry) as usize).min(height - 1),
            );
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    let (dx, dy) = ((xx as f64 - cx) / rx, (yy as f64 - cy) / ry);
                    if dx * dx + dy * dy <= 1.0 {
                        z[yy * width + xx] = 0.0;
                    }
                }
            }
        }
    }
}

/// Degrades an RGB8 image in place.
pub fn degrade_color(rgb: &mut [u8], width: usize, d: &Degradations, seed: u64) {
    let height = rgb.len() / (3 * width);
    let stride = 3 * width;
    // Triangular noise (sum of two uniforms, σ = a/√6): cheap and bounded.
    let a = d.color_noise * 6f64.sqrt();
    let noise = |y: usize, line: &mut [u8]| {
        if d.color_noise <= 0.0 {
            return;
        }
        let mut rng = Rng::derive(seed, 1_000_000 + y as u64);
        for v in line.iter_mut() {
            let bits = rng.next_u64();
            let u1 = (bits & 0xffff_ffff) as f64 / 4_294_967_296.0;
            let u2 = (bits >> 32) as f64 / 4_294_967_296.0;
            let n = (u1 + u2 - 1.0) * a;
            *v = (f64::from(*v) + n + 0.5).clamp(0.0, 255.0) as u8;
        }
    };
    if d.color_blur && width >= 3 && height >= 3 {
        let mut tmp = vec![0u16; rgb.len()];
        {
            let src: &[u8] = rgb;
            par_rows(&mut tmp, stride, |y, out| {
                let line = &src[y * stride..(y + 1) * stride];
                for x in 0..width {
                    let xl = x.saturating_sub(1);
                    let xr = (x + 1).min(width - 1);
                    for c in 0..3 {
                        out[3 * x + c] = u16::from(line[3 * xl + c])
                            + 2 * u16::from(line[3 * x + c])
                            + u16::from(line[3 * xr + c]);
                    }
                }
            });
        }
        let tmp = &tmp;
        par_rows(rgb, stride, |y, out| {
            let yu = y.saturating_sub(1);
            let yd = (y + 1).min(height - 1);
            let (ru, rc, rd) = (
                &tmp[yu * stride..(yu + 1) * stride],
                &tmp[y * stride..(y + 1) * stride],
                &tmp[yd * stride..(yd + 1) * stride],
            );
            for i in 0..stride {
                out[i] = ((ru[i] + 2 * rc[i] + rd[i] + 8) / 16) as u8;
            }
            noise(y, out);
        });
    } else {
        par_rows(rgb, stride, noise);
    }
}
