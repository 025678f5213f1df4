//! Free-space term: where the camera saw something farther away than the model's surface, the
//! arm cannot be (the camera would have seen the arm instead).
//!
//! The model's front surface is sampled along each capsule (the axis point moved one radius
//! towards the camera) and projected into the depth. A sample whose pixel shows a surface more
//! than [`FreeSpace::margin_m`] behind it is in free space; its residual is how far (in the
//! image, converted to metres at the sample's depth) it would have to move to reach the arm's
//! silhouette: the distance map of the arm's pixels ([`DistanceMap`]). That pulls the model
//! sideways into the silhouette — pushing it back in depth, onto the torso or the wall, would
//! be the wrong repair. Pixels without depth say nothing (a hole is not free space).

use nalgebra::Vector3;

use super::{cauchy, project, Residuals, Term};
use crate::arm::dense::model::{add_scaled, ArmPose};
use crate::arm::dense::shape::ArmShape;
use crate::arm::DepthView;

/// Distance (pixels) from each pixel of a box around the arm to the nearest arm pixel
/// (chamfer 3-4, within 2 % of Euclidean), capped at the box's margin.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceMap {
    x0: i64,
    y0: i64,
    width: usize,
    height: usize,
    cap: f64,
    values: Vec<f32>,
}

/// One chamfer step from the neighbouring row `prev` into `row`: straight (`a`) and
/// diagonal (`b`) neighbours.
fn from_row(row: &mut [f32], prev: &[f32], a: f32, b: f32) {
    let n = row.len();
    for (r, p) in row.iter_mut().zip(prev) {
        *r = r.min(p + a);
    }
    for x in 1..n {
        row[x] = row[x].min(prev[x - 1] + b);
    }
    for x in 0..n.saturating_sub(1) {
        row[x] = row[x].min(prev[x + 1] + b);
    }
}

/// `row[x] = min(row[x], row[x − 1] + a)` from left to right, written as a running minimum of
/// `row[k] − a·k` (then `+ a·x`), so that only a `min` is on the loop's dependency chain instead
/// of an add and a `min`: about three times faster. The same values bit for bit: every distance
/// is a sum of chamfer steps (integers far below 2²⁴, exact in f32) or the initial `big`, which
/// absorbs any `± a·k` unchanged.
fn run_forward(row: &mut [f32], a: f32) {
    let mut m = f32::INFINITY;
    for (x, r) in row.iter_mut().enumerate() {
        let ax = x as f32 * a;
        let t = *r - ax;
        // Not `f32::min`: its NaN handling lengthens the chain, and no value here is NaN.
        m = if t < m { t } else { m };
        *r = m + ax;
    }
}

/// [`run_forward`] from right to left: `row[x] = min(row[x], row[x + 1] + a)`, as the running
/// minimum of `row[k] + a·k` (then `− a·x`).
fn run_backward(row: &mut [f32], a: f32) {
    let mut m = f32::INFINITY;
    for (x, r) in row.iter_mut().enumerate().rev() {
        let ax = x as f32 * a;
        let t = *r + ax;
        m = if t < m { t } else { m };
        *r = m - ax;
    }
}

impl DistanceMap {
    /// The map of `pixels` (column, row), over their bounding box grown by `margin` pixels.
    /// `None` when there are no pixels.
    pub fn new(pixels: &[(u32, u32)], margin: u32) -> Option<Self> {
        let (x0, x1, y0, y1) = pixels
            .iter()
            .fold((u32::MAX, 0, u32::MAX, 0), |(a, b, c, d), &(x, y)| {
                (a.min(x), b.max(x), c.min(y), d.max(y))
            });
        if pixels.is_empty() {
            return None;
        }
        let (x0, y0) = (x0 as i64 - margin as i64, y0 as i64 - margin as i64);
        let width = (x1 as i64 + margin as i64 - x0 + 1) as usize;
        let height = (y1 as i64 + margin as i64 - y0 + 1) as usize;
        let cap = margin as f64;
        let big = f32::MAX / 4.0;
        let mut v = vec![big; width * height];
        for &(x, y) in pixels {
            v[(y as i64 - y0) as usize * width + (x as i64 - x0) as usize] = 0.0;
        }
        // Two chamfer passes (weights 3 and 4, divided by 3 at the end). Each pass does a row
        // in two steps: the row before it (independent lanes, which vectorise), then the
        // running minimum along the row; `min` is exact, so this equals the one-step scan.
        let (a, b) = (3.0f32, 4.0f32);
        let mut prev = vec![big; width];
        for y in 0..height {
            let row = &mut v[y * width..(y + 1) * width];
            if y > 0 {
                from_row(row, &prev, a, b);
            }
            run_forward(row, a);
            prev.copy_from_slice(row);
        }
        for y in (0..height).rev() {
            let row = &mut v[y * width..(y + 1) * width];
            if y + 1 < height {
                from_row(row, &prev, a, b);
            }
            run_backward(row, a);
            prev.copy_from_slice(row);
        }
        for d in v.iter_mut() {
            *d = (*d / 3.0).min(cap as f32);
        }
        Some(DistanceMap {
            x0,
            y0,
            width,
            height,
            cap,
            values: v,
        })
    }

    fn at_pixel(&self, x: i64, y: i64) -> f64 {
        let (cx, cy) = (x - self.x0, y - self.y0);
        if cx < 0 || cy < 0 || cx >= self.width as i64 || cy >= self.height as i64 {
            return self.cap;
        }
        self.values[cy as usize * self.width + cx as usize] as f64
    }

    /// The distance at sub-pixel `(u, v)` (bilinear) and its gradient.
    pub fn at(&self, u: f64, v: f64) -> (f64, [f64; 2]) {
        let (fx, fy) = (u.floor(), v.floor());
        let (ax, ay) = (u - fx, v - fy);
        let (x, y) = (fx as i64, fy as i64);
        let (d00, d10, d01, d11) = (
            self.at_pixel(x, y),
            self.at_pixel(x + 1, y),
            self.at_pixel(x, y + 1),
            self.at_pixel(x + 1, y + 1),
        );
        let value = d00 * (1.0 - ax) * (1.0 - ay)
            + d10 * ax * (1.0 - ay)
            + d01 * (1.0 - ax) * ay
            + d11 * ax * ay;
        let gu = (d10 - d00) * (1.0 - ay) + (d11 - d01) * ay;
        let gv = (d01 - d00) * (1.0 - ax) + (d11 - d10) * ax;
        (value, [gu, gv])
    }
}

/// The free-space term of one arm.
#[derive(Debug, Clone)]
pub struct FreeSpace<'a> {
    /// The depth the camera saw.
    pub depth: &'a DepthView<'a>,
    /// Distance to the arm's silhouette.
    pub map: DistanceMap,
    /// Samples per capsule.
    pub samples: usize,
    /// A surface farther than the model by more than this (m) makes the sample free.
    pub margin_m: f64,
    /// One standard deviation (m).
    pub sigma_m: f64,
    /// Cauchy kernel scale (standard deviations).
    pub kernel: f64,
}

impl Term for FreeSpace<'_> {
    fn name(&self) -> &'static str {
        "free_space"
    }

    fn len(&self) -> usize {
        3 * self.samples
    }

    fn evaluate(&self, pose: &ArmPose, shape: &ArmShape, out: &mut Residuals) {
        let intr = &self.depth.intrinsics;
        let (fx, fy) = (intr.fx as f64, intr.fy as f64);
        // The segments only: the shoulder's sphere lies against the torso, where what is seen
        // past it is the torso's business.
        for c in shape.segments() {
            let (a, b) = (pose.points[c.a], pose.points[c.b]);
            for k in 0..self.samples {
                let t = (k as f64 + 0.5) / self.samples as f64;
                let axis = a + (b - a) * t;
                let n = axis.norm();
                let radius = c.radius_at(t);
                let front = axis - axis * (radius / n.max(1e-9));
                if front.z <= 1e-3 {
                    out.zero();
                    continue;
                }
                let [u, v] = project(intr, &front);
                let seen = self.depth.aligned.meters(
                    u.round() as i64,
                    v.round() as i64,
                    &self.depth.window,
                );
                let free = seen.is_some_and(|z| z > front.z + self.margin_m);
                if !free {
                    out.zero();
                    continue;
                }
                let (d, g) = self.map.at(u, v);
                let to_m = front.z / (fx * self.sigma_m);
                let (r, dr) = cauchy(d * to_m, self.kernel);
                out.push(r, || {
                    let z2 = front.z * front.z;
                    let grad = Vector3::new(
                        g[0] * fx / front.z,
                        g[1] * fy / front.z,
                        -(g[0] * fx * front.x + g[1] * fy * front.y) / z2,
                    ) * (dr * to_m)
                        // to_m grows with the sample's depth.
                        + Vector3::new(0.0, 0.0, dr * d / (fx * self.sigma_m));
                    // front = c·(1 − ρ/|c|): ∂front/∂c = (1 − ρ/n)·I + ρ·c·cᵀ/n³ (symmetric).
                    let grad =
                        grad * (1.0 - radius / n) + axis * (radius * axis.dot(&grad) / (n * n * n));
                    let mut row = pose.row(c.a, &(grad * (1.0 - t)));
                    add_scaled(&mut row, &pose.row(c.b, &grad), t);
                    row
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::noise::Rng;

    /// The textbook two-pass 3-4 chamfer transform, pixel by pixel (Borgefors 1986), as the
    /// independent reference: forward over the left, upper-left, upper and upper-right
    /// neighbours, backward over the mirrored ones, then ÷ 3 and capped.
    fn textbook(pixels: &[(u32, u32)], margin: u32) -> Vec<f32> {
        let x0 = pixels.iter().map(|p| p.0).min().unwrap() as i64 - margin as i64;
        let y0 = pixels.iter().map(|p| p.1).min().unwrap() as i64 - margin as i64;
        let w = pixels.iter().map(|p| p.0).max().unwrap() as i64 + margin as i64 - x0 + 1;
        let h = pixels.iter().map(|p| p.1).max().unwrap() as i64 + margin as i64 - y0 + 1;
        let big = f32::MAX / 4.0;
        let mut v = vec![big; (w * h) as usize];
        for &(x, y) in pixels {
            v[((y as i64 - y0) * w + x as i64 - x0) as usize] = 0.0;
        }
        let at = |v: &[f32], x: i64, y: i64| {
            if x < 0 || y < 0 || x >= w || y >= h {
                big
            } else {
                v[(y * w + x) as usize]
            }
        };
        let forward = [(-1, 0, 3.0), (-1, -1, 4.0), (0, -1, 3.0), (1, -1, 4.0)];
        for y in 0..h {
            for x in 0..w {
                let mut d = at(&v, x, y);
                for (dx, dy, c) in forward {
                    d = d.min(at(&v, x + dx, y + dy) + c);
                }
                v[(y * w + x) as usize] = d;
            }
        }
        for y in (0..h).rev() {
            for x in (0..w).rev() {
                let mut d = at(&v, x, y);
                for (dx, dy, c) in forward {
                    d = d.min(at(&v, x - dx, y - dy) + c);
                }
                v[(y * w + x) as usize] = d;
            }
        }
        v.iter().map(|d| (d / 3.0).min(margin as f32)).collect()
    }

    #[test]
    fn one_pixel_gives_the_closed_form_chamfer_distance() {
        // To a single pixel the 3-4 chamfer distance is (3·(max − min) + 4·min) / 3 of the
        // offsets (dx, dy), capped at the margin.
        let margin = 12;
        let map = DistanceMap::new(&[(50, 40)], margin).unwrap();
        for dy in -12i64..=12 {
            for dx in -12i64..=12 {
                let (hi, lo) = (dx.abs().max(dy.abs()), dx.abs().min(dy.abs()));
                let want = ((3 * (hi - lo) + 4 * lo) as f64 / 3.0).min(margin as f64);
                let got = map.at_pixel(50 + dx, 40 + dy);
                assert!((got - want).abs() < 1e-6, "({dx}, {dy}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn the_map_equals_the_textbook_transform_bit_for_bit() {
        let mut rng = Rng::new(3);
        for case in 0..40 {
            // Blobs, strokes and scattered pixels of varying extent.
            let n = 1 + (rng.uniform() * 400.0) as usize;
            let (w, h) = (
                1 + (rng.uniform() * 120.0) as u32,
                1 + (rng.uniform() * 90.0) as u32,
            );
            let pixels: Vec<(u32, u32)> = (0..n)
                .map(|_| {
                    (
                        100 + (rng.uniform() * w as f64) as u32,
                        100 + (rng.uniform() * h as f64) as u32,
                    )
                })
                .collect();
            let margin = 4 + case % 40;
            let map = DistanceMap::new(&pixels, margin).unwrap();
            let want = textbook(&pixels, margin);
            assert_eq!(map.values.len(), want.len(), "case {case}");
            for (i, (g, t)) in map.values.iter().zip(&want).enumerate() {
                assert_eq!(
                    g.to_bits(),
                    t.to_bits(),
                    "case {case}, cell {i}: {g} vs {t}"
                );
            }
        }
    }
}
