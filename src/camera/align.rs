//! Depth → colour alignment (what `rs2::align(RS2_STREAM_COLOR)` produces) and a per-pixel
//! lookup of the same result.
//!
//! Every non-zero depth pixel is mapped to a rectangle ("footprint") of colour pixels by
//! projecting its top-left (`x − 0.5, y − 0.5`) and bottom-right (`x + 0.5, y + 0.5`) corners
//! into the colour image; every colour pixel in the rectangle receives the depth value, keeping
//! the minimum (nearest surface) where footprints overlap. Pixels no footprint reaches stay 0.
//!
//! The SDK has three implementations that give slightly different images (about 2.4 % of
//! pixels differ between them), so [`AlignMethod`] selects which one to reproduce:
//!
//! * [`AlignMethod::Generic`]: the portable `align.cpp` path. Full distortion models on both
//!   sides; corners rounded with `(int)(u + 0.5)`; a footprint that leaves the colour image is
//!   dropped whole.
//! * [`AlignMethod::SdkX86Rounding`] (SDK ≤ 2.57, the x86 wheels' SSE path) and
//!   [`AlignMethod::SdkX86Truncating`] (SDK ≥ 2.58.1): depth is deprojected as pinhole (inverse
//!   Brown-Conrady depth distortion is applied forward, as the SDK's precomputed maps do),
//!   colour distortion is ignored unless it is modified Brown-Conrady, the transform sums in the
//!   SSE order `r0·x + (r3·y + (r6·z + t0))`, the bottom-right corner is only projected when the
//!   depth camera has fewer pixels per degree than the colour camera (otherwise the footprint is
//!   one pixel), footprints are clipped at the border rather than dropped, and `u + 0.5` is
//!   converted to an integer by round-half-even (≤ 2.57) or truncation (≥ 2.58).
//!
//! The SSE modified-Brown-Conrady distortion uses the x-tangential term for y as well; we
//! reproduce that quirk in the SDK modes because the goal is "what the SDK gives", and keep the
//! correct formula in [`AlignMethod::Generic`].
//!
//! **Measuring on the aligned depth.** Keeping the nearest of the overlapping footprints is
//! what the SDK does, and what the logged aligned image reproduces. It is not what a fit should
//! measure on: where 2–4 depth pixels cover a colour pixel (the depth camera's wider field of
//! view spreads each over about two colour pixels across), the minimum of their values lies in
//! front of the surface — on a slope by part of a pixel's depth step, under stereo noise by
//! about half a standard deviation (a D4xx's 1.7 cm at 2 m). [`Combine::SurfaceMean`] keeps
//! the SDK's choice of surface (the nearest) but averages the samples on it, those within
//! [`SURFACE_GAP_M`] of the nearest; farther samples are the background behind an edge and lose
//! as they do in the SDK. [`AlignOnDemand`] aligns either way.
//!
//! [`AlignContext::depth_at_color_pixel`] answers "which depth does the aligned frame hold at
//! colour pixel (u, v)" by evaluating only the depth pixels near the epipolar segment of (u, v)
//! for the given depth range (a few hundred instead of the whole frame); it calls the same
//! footprint function as the whole-frame alignment, so both agree exactly.

use super::intrinsics::{DistortionModel, Extrinsics, Intrinsics};
use super::projection::{
    deproject_pixel_to_point, project_point_to_pixel, transform_point_to_point,
};
use super::CameraError;

/// Which SDK implementation of depth → colour alignment to reproduce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum AlignMethod {
    /// The portable reference implementation (`align.cpp`), exact camera models.
    Generic,
    /// The x86 SSE path of SDK ≤ 2.57 (round-half-even of `u + 0.5`).
    SdkX86Rounding,
    /// The x86 SSE path of SDK ≥ 2.58.1 (truncation of `u + 0.5`); the default, since it is
    /// what current pyrealsense2 wheels compute.
    #[default]
    SdkX86Truncating,
}

/// Precomputed state for aligning depth frames of one stream pair.
#[derive(Debug, Clone)]
pub struct AlignContext {
    depth: Intrinsics,
    color: Intrinsics,
    depth_to_color: Extrinsics,
    color_to_depth: Extrinsics,
    depth_scale: f32,
    method: AlignMethod,
    /// SSE paths: whether the bottom-right corner is projected (else footprint = 1 pixel).
    two_corners: bool,
}

/// Inclusive rectangle of colour pixels covered by one depth pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Footprint {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

/// Inclusive rectangle of pixels, `x0..=x1` × `y0..=y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub x0: i32,
    /// First row.
    pub y0: i32,
    /// Last column (inclusive).
    pub x1: i32,
    /// Last row (inclusive).
    pub y1: i32,
}

impl PixelRect {
    /// No pixel at all.
    pub const EMPTY: PixelRect = PixelRect {
        x0: 0,
        y0: 0,
        x1: -1,
        y1: -1,
    };

    /// Every pixel of a `width` × `height` image.
    pub fn whole(width: u32, height: u32) -> PixelRect {
        PixelRect {
            x0: 0,
            y0: 0,
            x1: width as i32 - 1,
            y1: height as i32 - 1,
        }
    }

    /// The part inside a `width` × `height` image, or `None` if they do not overlap.
    pub fn clipped(self, width: u32, height: u32) -> Option<PixelRect> {
        let r = PixelRect {
            x0: self.x0.max(0),
            y0: self.y0.max(0),
            x1: self.x1.min(width as i32 - 1),
            y1: self.y1.min(height as i32 - 1),
        };
        (r.x0 <= r.x1 && r.y0 <= r.y1).then_some(r)
    }

    /// Whether pixel `(x, y)` is inside.
    pub fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.x0 as i64 && x <= self.x1 as i64 && y >= self.y0 as i64 && y <= self.y1 as i64
    }
}

/// `f32 → i32` as `cvtps_epi32`/`cvttps_epi32` do: NaN and out-of-range give `i32::MIN`.
///
/// The range test on `v` equals the one on its rounded value (f32 values near ±2³¹ are
/// integers), and `as` truncates towards zero in one instruction, where `f32::trunc` is a libm
/// call on baseline x86-64 (1 % of a whole run's CPU, once per depth pixel corner).
#[inline(always)]
///
/// Written without branches and with an unchecked conversion of an in-range value, so that a
/// row of them vectorises (`as` saturates, which LLVM only does one lane at a time).
fn sse_to_int(v: f32, truncate: bool) -> i32 {
    let ok = v.is_finite() && v >= i32::MIN as f32 && v < i32::MAX as f32;
    let w = if ok { v } else { 0.0 };
    let w = if truncate { w } else { w.round_ties_even() };
    // SAFETY: `w` is finite and inside i32's range (checked above; rounding an f32 in that
    // range stays in it, since f32 values that large are already integers).
    let i = unsafe { w.to_int_unchecked::<i32>() };
    if ok {
        i
    } else {
        i32::MIN
    }
}

impl AlignContext {
    /// Prepares alignment of depth (raw units × `depth_scale` metres) into the colour camera.
    pub fn new(
        depth: Intrinsics,
        color: Intrinsics,
        depth_to_color: Extrinsics,
        depth_scale: f32,
        method: AlignMethod,
    ) -> Self {
        let two_corners = match method {
            AlignMethod::Generic => true,
            _ => {
                let fd = depth.fov_deg();
                let fc = color.fov_deg();
                let ppa_d = [depth.width as f32 / fd[0], depth.height as f32 / fd[1]];
                let ppa_c = [color.width as f32 / fc[0], color.height as f32 / fc[1]];
                let special = (depth.width, depth.height, color.width, color.height)
                    == (640, 240, 320, 180)
                    || (depth.width, depth.height, color.width, color.height)
                        == (640, 480, 640, 360);
                ppa_d[0] < ppa_c[0] || ppa_d[1] < ppa_c[1] || special
            }
        };
        Self {
            depth,
            color,
            color_to_depth: depth_to_color.inverse(),
            depth_to_color,
            depth_scale,
            method,
            two_corners,
        }
    }

    /// The method this context reproduces.
    pub fn method(&self) -> AlignMethod {
        self.method
    }

    /// Intrinsics of the aligned image (the colour camera's).
    pub fn aligned_intrinsics(&self) -> Intrinsics {
        self.color
    }

    /// Generic path: footprint of depth pixel (x, y), or `None` if it leaves the image.
    fn footprint_generic(&self, x: i32, y: i32, depth_m: f32) -> Option<Footprint> {
        let corner = |off: f32| {
            let p =
                deproject_pixel_to_point(&self.depth, [x as f32 + off, y as f32 + off], depth_m);
            let q = transform_point_to_point(&self.depth_to_color, p);
            let px = project_point_to_pixel(&self.color, q);
            // C's (int) cast truncates toward zero; NaN/overflow are undefined there: treat as
            // outside the image.
            let conv = |v: f32| {
                let w = v + 0.5;
                if w.is_finite() && w > i32::MIN as f32 && w < i32::MAX as f32 {
                    Some(w as i32)
                } else {
                    None
                }
            };
            Some((conv(px[0])?, conv(px[1])?))
        };
        let (x0, y0) = corner(-0.5)?;
        let (x1, y1) = corner(0.5)?;
        if x0 < 0 || y0 < 0 || x1 >= self.color.width as i32 || y1 >= self.color.height as i32 {
            return None;
        }
        Some(Footprint { x0, y0, x1, y1 })
    }

    /// SSE paths: one corner of depth pixel (x, y) mapped to a colour pixel index pair.
    fn sse_corner(&self, x: i32, y: i32, off: f32, raw: u16) -> (i32, i32) {
        sse_corner_at(
            self,
            x as f32 + off,
            y as f32 + off,
            raw,
            self.depth.model == DistortionModel::InverseBrownConrady,
            self.color.model == DistortionModel::ModifiedBrownConrady,
            self.method == AlignMethod::SdkX86Truncating,
        )
    }

    /// Footprint of depth pixel (x, y) with raw value `raw` (non-zero), clipped to the colour
    /// image for the SSE paths; `None` if it covers no colour pixel.
    fn footprint(&self, x: i32, y: i32, raw: u16) -> Option<Footprint> {
        if raw == 0 {
            return None;
        }
        let fp = match self.method {
            AlignMethod::Generic => {
                return self.footprint_generic(x, y, self.depth_scale * raw as f32);
            }
            _ => {
                let (x0, y0) = self.sse_corner(x, y, -0.5, raw);
                let (x1, y1) = if self.two_corners {
                    self.sse_corner(x, y, 0.5, raw)
                } else {
                    (x0, y0)
                };
                self.sse_footprint((x0, y0), (x1, y1))
            }
        };
        (fp.x0 <= fp.x1 && fp.y0 <= fp.y1).then_some(fp)
    }

    /// SSE paths: the footprint between two corners, clipped at the image's border (the SDK
    /// clips where the portable path drops).
    fn sse_footprint(&self, (x0, y0): (i32, i32), (x1, y1): (i32, i32)) -> Footprint {
        Footprint {
            x0: x0.max(0),
            y0: y0.max(0),
            x1: x1.min(self.color.width as i32 - 1),
            y1: y1.min(self.color.height as i32 - 1),
        }
    }

    fn check_depth(&self, depth: &[u16]) -> Result<(), CameraError> {
        if depth.len() != self.depth.pixel_count() {
            return Err(CameraError::BufferSize {
                width: self.depth.width,
                height: self.depth.height,
                expected: self.depth.pixel_count(),
                actual: depth.len(),
            });
        }
        Ok(())
    }

    /// Aligns a whole depth frame (raw units, row-major) to the colour camera; the result has
    /// the colour image's size and holds raw depth units (0 = no depth).
    pub fn align(&self, depth: &[u16]) -> Result<Vec<u16>, CameraError> {
        self.check_depth(depth)?;
        let mut out = vec![0u16; self.color.pixel_count()];
        let all = PixelRect::whole(self.color.width, self.color.height);
        let depth_all = PixelRect::whole(self.depth.width, self.depth.height);
        let cw = self.color.width as usize;
        self.align_into(depth, &mut Nearest { out: &mut out, cw }, depth_all, all);
        Ok(out)
    }

    /// Like [`AlignContext::align`], but exact only inside `region` (colour pixels): the result
    /// equals the whole-frame alignment there and is 0 elsewhere. Only the depth pixels that
    /// can reach `region` are mapped, which for a region around a person is a fraction of the
    /// frame. The candidates are found from the frame's own depth range: at a fixed depth a
    /// colour pixel maps to one depth pixel, and between the nearest and farthest depth it
    /// moves along its epipolar segment, so the bounding box of the region's corners mapped at
    /// both ends (plus the footprint size and two pixels of slack) holds every depth pixel whose
    /// footprint can touch the region. Overlaps keep the minimum, so which pixels are visited
    /// does not change the values inside the region.
    pub fn align_region(&self, depth: &[u16], region: PixelRect) -> Result<Vec<u16>, CameraError> {
        self.check_depth(depth)?;
        let mut out = vec![0u16; self.color.pixel_count()];
        let Some(region) = region.clipped(self.color.width, self.color.height) else {
            return Ok(out);
        };
        if let Some(range) = self.depth_range_m(depth) {
            let cw = self.color.width as usize;
            self.align_region_into(depth, &mut Nearest { out: &mut out, cw }, region, range);
        }
        Ok(out)
    }

    /// The nearest and farthest non-zero depth of a frame (m), `None` when it has none.
    fn depth_range_m(&self, depth: &[u16]) -> Option<(f32, f32)> {
        let (mut lo, mut hi) = (u16::MAX, 0u16);
        for &raw in depth {
            if raw != 0 {
                lo = lo.min(raw);
                hi = hi.max(raw);
            }
        }
        (hi != 0).then_some((lo as f32 * self.depth_scale, hi as f32 * self.depth_scale))
    }

    /// Aligns exactly inside `region` (clipped to the colour image), given the frame's depth
    /// range, into `out`: only the depth pixels that can reach the region are mapped.
    fn align_region_into(
        &self,
        depth: &[u16],
        out: &mut impl Splat,
        region: PixelRect,
        range: (f32, f32),
    ) {
        match self.depth_candidates(region, range.0, range.1) {
            Some(c) => self.align_into(depth, out, c, region),
            None => {
                // Mapping the corners failed (extreme geometry): visit every depth pixel.
                let all = PixelRect::whole(self.depth.width, self.depth.height);
                self.align_into(depth, out, all, region);
            }
        }
    }

    /// The SSE paths project without colour distortion; searches must use the same model.
    fn search_color_model(&self) -> Intrinsics {
        let mut color = self.color;
        if self.method != AlignMethod::Generic
            && color.model != DistortionModel::ModifiedBrownConrady
        {
            color.model = DistortionModel::None;
        }
        color
    }

    /// Colour pixel `(u, v)` seen at depth `z` (m) → depth image coordinates.
    fn color_to_depth_pixel(&self, color: &Intrinsics, u: f32, v: f32, z: f32) -> [f32; 2] {
        let p = deproject_pixel_to_point(color, [u, v], z);
        let q = transform_point_to_point(&self.color_to_depth, p);
        project_point_to_pixel(&self.depth, q)
    }

    /// Depth pixels per colour pixel plus slack for rounding and distortion.
    fn search_margin(&self) -> f32 {
        let ratio = (self.depth.fx / self.color.fx)
            .max(self.depth.fy / self.color.fy)
            .max(1.0);
        2.0 + 2.0 * ratio
    }

    /// Depth pixels whose footprint may touch colour `region` for depths in `[min_m, max_m]`.
    fn depth_candidates(&self, region: PixelRect, min_m: f32, max_m: f32) -> Option<PixelRect> {
        let color = self.search_color_model();
        let (z0, z1) = (min_m.max(1e-3), max_m.max(min_m.max(1e-3)));
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for (u, v) in [
            (region.x0, region.y0),
            (region.x1, region.y0),
            (region.x0, region.y1),
            (region.x1, region.y1),
        ] {
            for z in [z0, z1] {
                let p = self.color_to_depth_pixel(&color, u as f32, v as f32, z);
                if !(p[0].is_finite() && p[1].is_finite()) {
                    return None;
                }
                x0 = x0.min(p[0]);
                y0 = y0.min(p[1]);
                x1 = x1.max(p[0]);
                y1 = y1.max(p[1]);
            }
        }
        let m = self.search_margin();
        PixelRect {
            x0: (x0 - m).floor().max(-1.0) as i32,
            y0: (y0 - m).floor().max(-1.0) as i32,
            x1: (x1 + m).ceil().min(self.depth.width as f32) as i32,
            y1: (y1 + m).ceil().min(self.depth.height as f32) as i32,
        }
        .clipped(self.depth.width, self.depth.height)
        .or(Some(PixelRect::EMPTY))
    }

    /// Maps the depth pixels in `from` and writes their footprints, clipped to `to`, into `out`,
    /// which combines overlapping footprints ([`Splat`]).
    fn align_into(&self, depth: &[u16], out: &mut impl Splat, from: PixelRect, to: PixelRect) {
        if self.method == AlignMethod::Generic {
            self.align_into_generic(depth, out, from, to);
        } else {
            self.align_into_sse(depth, out, from, to);
        }
    }

    fn align_into_generic(
        &self,
        depth: &[u16],
        out: &mut impl Splat,
        from: PixelRect,
        to: PixelRect,
    ) {
        let dw = self.depth.width as usize;
        for y in from.y0..=from.y1 {
            let row = &depth[y as usize * dw..(y as usize + 1) * dw];
            for x in from.x0..=from.x1 {
                let raw = row[x as usize];
                if let Some(fp) = self.footprint(x, y, raw) {
                    out.splat(fp, to, raw);
                }
            }
        }
    }

    /// The SSE paths, a row at a time: the corners of a whole row are computed first by
    /// [`sse_row`] (branch-free, so the compiler vectorises it; with AVX2 when the CPU has it),
    /// then the footprints are written. Same operations in the same order as
    /// [`AlignContext::sse_corner`] (Rust never fuses or reorders float operations), so the
    /// image is bit-identical to the per-pixel path that `depth_at_color_pixel` uses.
    fn align_into_sse(&self, depth: &[u16], out: &mut impl Splat, from: PixelRect, to: PixelRect) {
        let dw = self.depth.width as usize;
        let n = (from.x1 - from.x0 + 1).max(0) as usize;
        let mut c0 = RowCorners::new(n);
        let mut c1 = RowCorners::new(if self.two_corners { n } else { 0 });
        for y in from.y0..=from.y1 {
            let row = &depth[y as usize * dw + from.x0 as usize..][..n];
            sse_row(self, row, from.x0, y, -0.5, &mut c0);
            let c1 = if self.two_corners {
                sse_row(self, row, from.x0, y, 0.5, &mut c1);
                &c1
            } else {
                &c0
            };
            for (i, &raw) in row.iter().enumerate() {
                if raw == 0 {
                    continue;
                }
                let fp = self.sse_footprint((c0.u[i], c0.v[i]), (c1.u[i], c1.v[i]));
                out.splat(fp, to, raw);
            }
        }
    }

    /// The raw depth that [`AlignContext::align`] would put at colour pixel `(u, v)`
    /// (integers, pixel centres), considering depth values between `min_m` and `max_m` metres.
    /// Returns `Ok(None)` where the aligned frame would hold 0 (or `(u, v)` is outside).
    ///
    /// Only depth pixels within a band around the epipolar segment of `(u, v)` are evaluated;
    /// the band is wide enough (footprint size plus two pixels) that no covering pixel is missed
    /// for depths inside `[min_m, max_m]`.
    pub fn depth_at_color_pixel(
        &self,
        depth: &[u16],
        u: i32,
        v: i32,
        min_m: f32,
        max_m: f32,
    ) -> Result<Option<u16>, CameraError> {
        self.check_depth(depth)?;
        if u < 0 || v < 0 || u >= self.color.width as i32 || v >= self.color.height as i32 {
            return Ok(None);
        }
        let color = self.search_color_model();
        let end = |z: f32| self.color_to_depth_pixel(&color, u as f32, v as f32, z);
        let a = end(min_m.max(1e-3));
        let b = end(max_m.max(min_m.max(1e-3)));
        if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
            return Ok(None);
        }
        let margin = self.search_margin();
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        let dw = self.depth.width as i32;
        let dh = self.depth.height as i32;
        let xmin = ((a[0].min(b[0]) - margin).floor() as i32).max(0);
        let xmax = ((a[0].max(b[0]) + margin).ceil() as i32).min(dw - 1);
        let ymin = ((a[1].min(b[1]) - margin).floor() as i32).max(0);
        let ymax = ((a[1].max(b[1]) + margin).ceil() as i32).min(dh - 1);
        let mut best: Option<u16> = None;
        for y in ymin..=ymax {
            for x in xmin..=xmax {
                // Distance from (x, y) to the segment a-b.
                let (px, py) = (x as f32 - a[0], y as f32 - a[1]);
                let s = if len2 > 0.0 {
                    ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - s * dx, py - s * dy);
                if ex * ex + ey * ey > margin * margin {
                    continue;
                }
                let raw = depth[(y * dw + x) as usize];
                let Some(fp) = self.footprint(x, y, raw) else {
                    continue;
                };
                if fp.x0 <= u && u <= fp.x1 && fp.y0 <= v && v <= fp.y1 {
                    best = Some(best.map_or(raw, |b| b.min(raw)));
                }
            }
        }
        Ok(best)
    }
}

/// Side of the square tiles [`AlignOnDemand`] aligns at a time (colour pixels).
const TILE: u32 = 32;

/// One frame's depth in colour, aligned where it is read: a tile of [`TILE`]² colour pixels
/// is aligned (exactly, as [`AlignContext::align_region`] does) the first time a pixel of it
/// is asked for. The arm stage reads around the arms, the torso and the keypoints, a fraction
/// of the subject's box, so most of the frame is never mapped; the values read are those of
/// the whole-frame alignment (with the same [`Combine`]) whatever the reader asks for: each
/// colour pixel's covering depth pixels, and the order they are combined in, do not depend on
/// the tile.
#[derive(Debug)]
pub struct AlignOnDemand<'a> {
    ctx: AlignContext,
    depth: &'a [u16],
    /// The frame's non-zero depth range (m); `None`: no depth at all.
    range_m: Option<(f32, f32)>,
    /// Pixels outside it read as 0, as outside an aligned region.
    region: PixelRect,
    tiles_x: u32,
    combine: Combine,
    out: std::cell::RefCell<Vec<u16>>,
    done: std::cell::RefCell<Vec<bool>>,
}

impl<'a> AlignOnDemand<'a> {
    /// Prepares on-demand alignment of `depth` inside `region` (colour pixels), keeping the
    /// nearest of overlapping footprints as the SDK does.
    pub fn new(
        ctx: &AlignContext,
        depth: &'a [u16],
        region: PixelRect,
    ) -> Result<Self, CameraError> {
        Self::combining(ctx, depth, region, Combine::Nearest)
    }

    /// Prepares on-demand alignment of `depth` inside `region`, combining overlapping
    /// footprints by `combine`.
    pub fn combining(
        ctx: &AlignContext,
        depth: &'a [u16],
        region: PixelRect,
        combine: Combine,
    ) -> Result<Self, CameraError> {
        ctx.check_depth(depth)?;
        let (w, h) = (ctx.color.width, ctx.color.height);
        let tiles_x = w.div_ceil(TILE);
        let tiles = tiles_x as usize * h.div_ceil(TILE) as usize;
        Ok(Self {
            ctx: ctx.clone(),
            depth,
            range_m: ctx.depth_range_m(depth),
            region: region.clipped(w, h).unwrap_or(PixelRect::EMPTY),
            tiles_x,
            combine,
            out: std::cell::RefCell::new(vec![0; ctx.color.pixel_count()]),
            done: std::cell::RefCell::new(vec![false; tiles]),
        })
    }

    /// The aligned raw depth at colour pixel `(x, y)` (0: none, or outside the region).
    pub fn raw(&self, x: u32, y: u32) -> u16 {
        if !self.region.contains(x as i64, y as i64) {
            return 0;
        }
        let tile = (y / TILE * self.tiles_x + x / TILE) as usize;
        if !self.done.borrow()[tile] {
            self.fill(x / TILE, y / TILE);
            self.done.borrow_mut()[tile] = true;
        }
        self.out.borrow()[(y * self.ctx.color.width + x) as usize]
    }

    fn fill(&self, tx: u32, ty: u32) {
        let Some(range) = self.range_m else {
            return;
        };
        let tile = PixelRect {
            x0: (tx * TILE) as i32,
            y0: (ty * TILE) as i32,
            x1: ((tx + 1) * TILE) as i32 - 1,
            y1: ((ty + 1) * TILE) as i32 - 1,
        };
        let r = PixelRect {
            x0: tile.x0.max(self.region.x0),
            y0: tile.y0.max(self.region.y0),
            x1: tile.x1.min(self.region.x1),
            y1: tile.y1.min(self.region.y1),
        };
        if r.x0 <= r.x1 && r.y0 <= r.y1 {
            let mut out = self.out.borrow_mut();
            let cw = self.ctx.color.width as usize;
            match self.combine {
                Combine::Nearest => {
                    let mut sink = Nearest { out: &mut out, cw };
                    self.ctx.align_region_into(self.depth, &mut sink, r, range);
                }
                Combine::SurfaceMean => {
                    let gap = (SURFACE_GAP_M / self.ctx.depth_scale).round() as u16;
                    let mut sink = SurfaceMean::new(r, gap);
                    self.ctx.align_region_into(self.depth, &mut sink, r, range);
                    sink.write(&mut out, cw);
                }
            }
        }
    }

    /// How many tiles have been aligned so far (for benchmarks and tests).
    pub fn tiles_aligned(&self) -> usize {
        self.done.borrow().iter().filter(|&&d| d).count()
    }
}

/// How the depth pixels whose footprints overlap on a colour pixel combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Combine {
    /// The nearest (smallest non-zero) value: the SDK's image, bit for bit.
    #[default]
    Nearest,
    /// The mean of the values on the nearest surface (within [`SURFACE_GAP_M`] of the nearest):
    /// unbiased where the SDK's minimum is pulled towards the camera.
    SurfaceMean,
}

/// Overlapping footprints whose depths differ by no more than this (m) are samples of one
/// surface ([`Combine::SurfaceMean`]): about 3.5 standard deviations of a D4xx's stereo noise at
/// 2 m (two samples of one surface differ by more in 1 of 2 000 pairs), and less than the gap
/// between an arm held out in front and the body behind it.
pub const SURFACE_GAP_M: f32 = 0.06;

/// Where the footprints of mapped depth pixels go.
trait Splat {
    /// Writes depth `raw` into the colour pixels of `fp` inside `to`.
    fn splat(&mut self, fp: Footprint, to: PixelRect, raw: u16);
}

/// A colour-sized image keeping the nearest value ([`Combine::Nearest`]).
struct Nearest<'a> {
    out: &'a mut [u16],
    cw: usize,
}

impl Splat for Nearest<'_> {
    #[inline]
    fn splat(&mut self, fp: Footprint, to: PixelRect, raw: u16) {
        write_footprint(self.out, self.cw, fp, to, raw);
    }
}

/// The samples on the nearest surface of each colour pixel of `rect` ([`Combine::SurfaceMean`]).
struct SurfaceMean {
    rect: PixelRect,
    /// Row length of `rect`.
    w: usize,
    cells: Vec<Surface>,
    /// The surface gap (raw units).
    gap: u16,
}

/// One colour pixel's nearest value, and the sum and count of the values within the gap of it
/// (count 0: no sample yet).
#[derive(Debug, Clone, Copy, Default)]
struct Surface {
    near: u16,
    count: u16,
    sum: u32,
}

impl SurfaceMean {
    fn new(rect: PixelRect, gap: u16) -> Self {
        let w = (rect.x1 - rect.x0 + 1).max(0) as usize;
        let h = (rect.y1 - rect.y0 + 1).max(0) as usize;
        SurfaceMean {
            rect,
            w,
            cells: vec![Surface::default(); w * h],
            gap,
        }
    }

    /// Writes the rounded means into `out` (colour-sized, `cw` wide) over `rect`.
    fn write(&self, out: &mut [u16], cw: usize) {
        if self.w == 0 {
            return;
        }
        for (r, row) in self.cells.chunks_exact(self.w).enumerate() {
            let start = (self.rect.y0 as usize + r) * cw + self.rect.x0 as usize;
            for (o, c) in out[start..start + self.w].iter_mut().zip(row) {
                let n = c.count.max(1) as u32;
                *o = ((c.sum + n / 2) / n) as u16;
            }
        }
    }
}

impl Splat for SurfaceMean {
    #[inline]
    fn splat(&mut self, fp: Footprint, to: PixelRect, raw: u16) {
        let r = self.rect;
        let (xa, xb) = (fp.x0.max(to.x0).max(r.x0), fp.x1.min(to.x1).min(r.x1));
        let (ya, yb) = (fp.y0.max(to.y0).max(r.y0), fp.y1.min(to.y1).min(r.y1));
        if xa > xb {
            return;
        }
        let (gap, v) = (self.gap as u32, raw as u32);
        for y in ya..=yb {
            let start = (y - r.y0) as usize * self.w;
            let row = &mut self.cells[start + (xa - r.x0) as usize..=start + (xb - r.x0) as usize];
            for c in row {
                let near = c.near as u32;
                if c.count == 0 || v + gap < near {
                    // The first sample here, or one clearly in front of the surface so far.
                    *c = Surface {
                        near: raw,
                        count: 1,
                        sum: v,
                    };
                } else if v <= near + gap {
                    c.near = c.near.min(raw);
                    c.count += 1;
                    c.sum += v;
                }
            }
        }
    }
}

/// Writes `raw` into the colour pixels of `fp` inside `to`, keeping the nearest (smallest
/// non-zero) value.
#[inline]
fn write_footprint(out: &mut [u16], cw: usize, fp: Footprint, to: PixelRect, raw: u16) {
    let (xa, xb) = (fp.x0.max(to.x0), fp.x1.min(to.x1));
    if xa > xb {
        return;
    }
    // 0 (no depth yet) wraps to the largest value, so keeping the nearest is one `min`.
    let near = raw - 1;
    for cy in fp.y0.max(to.y0)..=fp.y1.min(to.y1) {
        let start = cy as usize * cw;
        for o in &mut out[start + xa as usize..=start + xb as usize] {
            *o = o.wrapping_sub(1).min(near) + 1;
        }
    }
}

/// One corner of every depth pixel of a row, as colour pixel indices.
struct RowCorners {
    u: Vec<i32>,
    v: Vec<i32>,
}

impl RowCorners {
    fn new(n: usize) -> Self {
        Self {
            u: vec![0; n],
            v: vec![0; n],
        }
    }
}

/// [`AlignContext::sse_corner`] for the pixels `x0, x0 + 1, …` of row `y` (the raw values in
/// `row`; zero depth gives a corner that is never used). Dispatches to an AVX2 build of the
/// same code when the CPU has it.
fn sse_row(ctx: &AlignContext, row: &[u16], x0: i32, y: i32, off: f32, out: &mut RowCorners) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { sse_row_avx2(ctx, row, x0, y, off, out) };
            return;
        }
    }
    sse_row_generic(ctx, row, x0, y, off, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sse_row_avx2(
    ctx: &AlignContext,
    row: &[u16],
    x0: i32,
    y: i32,
    off: f32,
    out: &mut RowCorners,
) {
    sse_row_generic(ctx, row, x0, y, off, out);
}

#[inline(always)]
fn sse_row_generic(
    ctx: &AlignContext,
    row: &[u16],
    x0: i32,
    y: i32,
    off: f32,
    out: &mut RowCorners,
) {
    let depth_distorted = ctx.depth.model == DistortionModel::InverseBrownConrady;
    let color_distorted = ctx.color.model == DistortionModel::ModifiedBrownConrady;
    let truncate = ctx.method == AlignMethod::SdkX86Truncating;
    // Monomorphised per camera model so that the loop body has no branches.
    match (depth_distorted, color_distorted, truncate) {
        (false, false, false) => sse_row_kernel::<false, false, false>(ctx, row, x0, y, off, out),
        (false, false, true) => sse_row_kernel::<false, false, true>(ctx, row, x0, y, off, out),
        (false, true, false) => sse_row_kernel::<false, true, false>(ctx, row, x0, y, off, out),
        (false, true, true) => sse_row_kernel::<false, true, true>(ctx, row, x0, y, off, out),
        (true, false, false) => sse_row_kernel::<true, false, false>(ctx, row, x0, y, off, out),
        (true, false, true) => sse_row_kernel::<true, false, true>(ctx, row, x0, y, off, out),
        (true, true, false) => sse_row_kernel::<true, true, false>(ctx, row, x0, y, off, out),
        (true, true, true) => sse_row_kernel::<true, true, true>(ctx, row, x0, y, off, out),
    }
}

#[inline(always)]
fn sse_row_kernel<const DEPTH_DIST: bool, const COLOR_DIST: bool, const TRUNCATE: bool>(
    ctx: &AlignContext,
    row: &[u16],
    x0: i32,
    y: i32,
    off: f32,
    out: &mut RowCorners,
) {
    let n = row.len();
    let (us, vs) = (&mut out.u[..n], &mut out.v[..n]);
    for i in 0..n {
        let (u, v) = sse_corner_at(
            ctx,
            (x0 + i as i32) as f32 + off,
            y as f32 + off,
            row[i],
            DEPTH_DIST,
            COLOR_DIST,
            TRUNCATE,
        );
        us[i] = u;
        vs[i] = v;
    }
}

/// The SSE paths' corner at depth image coordinates `(px, py)` (a pixel ± 0.5) with raw depth
/// `raw`, as colour pixel indices: the SDK's arithmetic in its order. One body for the
/// per-pixel path and the row kernel (where the flags are constants, so it has no branches).
#[inline(always)]
fn sse_corner_at(
    ctx: &AlignContext,
    px: f32,
    py: f32,
    raw: u16,
    depth_distorted: bool,
    color_distorted: bool,
    truncate: bool,
) -> (i32, i32) {
    let d = &ctx.depth;
    let mut mx = (px - d.ppx) / d.fx;
    let mut my = (py - d.ppy) / d.fy;
    if depth_distorted {
        let c = &d.coeffs;
        let r2 = mx * mx + my * my;
        let f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2;
        let ux = mx * f + 2.0 * c[2] * mx * my + c[3] * (r2 + 2.0 * mx * mx);
        let uy = my * f + 2.0 * c[3] * mx * my + c[2] * (r2 + 2.0 * my * my);
        mx = ux;
        my = uy;
    }
    let depth = raw as f32 * ctx.depth_scale;
    let (x, y) = (depth * mx, depth * my);
    let r = &ctx.depth_to_color.rotation;
    let t = &ctx.depth_to_color.translation;
    let ox = r[0] * x + (r[3] * y + (r[6] * depth + t[0]));
    let oy = r[1] * x + (r[4] * y + (r[7] * depth + t[1]));
    let oz = r[2] * x + (r[5] * y + (r[8] * depth + t[2]));
    let mut u = ox / oz;
    let mut v = oy / oz;
    let k = &ctx.color;
    if color_distorted {
        let c = &k.coeffs;
        let r2 = u * u + v * v;
        let r3 = c[1] * (r2 * r2) + c[4] * (r2 * (r2 * r2));
        let f = 1.0 + (c[0] * r2 + r3);
        let xf = u * f;
        let yf = v * f;
        let r4 = c[3] * (r2 + 2.0 * (xf * xf));
        let dx = xf + (2.0 * (c[2] * (xf * yf)) + r4);
        // The SDK's SSE code adds the x-tangential term r4 to y as well.
        let dy = yf + (2.0 * (c[3] * (xf * yf)) + r4);
        u = dx;
        v = dy;
    }
    let pu = u * k.fx + k.ppx;
    let pv = v * k.fy + k.ppy;
    (
        sse_to_int(pu + 0.5, truncate),
        sse_to_int(pv + 0.5, truncate),
    )
}

/// Aligns one depth frame to the colour camera (convenience wrapper around [`AlignContext`]).
pub fn align_depth_to_color(
    depth: &[u16],
    depth_intrinsics: &Intrinsics,
    depth_scale: f32,
    depth_to_color: &Extrinsics,
    color_intrinsics: &Intrinsics,
    method: AlignMethod,
) -> Result<Vec<u16>, CameraError> {
    AlignContext::new(
        *depth_intrinsics,
        *color_intrinsics,
        *depth_to_color,
        depth_scale,
        method,
    )
    .align(depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A D435's depth → colour extrinsic: a 15 mm baseline and a small rotation.
    fn d435_depth_to_color() -> Extrinsics {
        Extrinsics {
            rotation: [
                0.9999908,
                -0.00042400218,
                -0.0042583356,
                0.00042762858,
                0.9999995,
                0.0008507242,
                0.004257973,
                -0.00085253734,
                0.9999906,
            ],
            translation: [0.0147, 0.00012, 0.00031],
        }
    }

    /// A seeded xorshift64 generator (deterministic test scenes).
    fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        }
    }

    fn cam(w: u32, h: u32, f: f32) -> Intrinsics {
        Intrinsics {
            width: w,
            height: h,
            fx: f,
            fy: f,
            ppx: (w as f32 - 1.0) / 2.0,
            ppy: (h as f32 - 1.0) / 2.0,
            model: DistortionModel::None,
            coeffs: [0.0; 5],
        }
    }

    #[test]
    fn footprint_of_one_pixel_closed_form() {
        // Colour has twice the focal length: corner u = 2 (x ± 0.5 − 3.5) + 7.25.
        // Top-left of x = 4: u + 0.5 = 7.75, bottom-right: 9.75 (same for y with 2.5 / 5.25:
        // 5.75 and 7.75). Truncation gives 7..=9 × 5..=7, round-half-even 8..=10 × 6..=8.
        let mut d = cam(8, 6, 10.0);
        d.ppx = 3.5;
        d.ppy = 2.5;
        let mut c = cam(16, 12, 20.0);
        c.ppx = 7.25;
        c.ppy = 5.25;
        let mut depth = vec![0u16; 48];
        depth[3 * 8 + 4] = 1234;
        for (m, xs, ys) in [
            (AlignMethod::Generic, 7..=9, 5..=7),
            (AlignMethod::SdkX86Truncating, 7..=9, 5..=7),
            (AlignMethod::SdkX86Rounding, 8..=10, 6..=8),
        ] {
            let ctx = AlignContext::new(d, c, Extrinsics::identity(), 0.001, m);
            let out = ctx.align(&depth).expect("sizes match");
            for y in 0..12 {
                for x in 0..16 {
                    let inside = xs.contains(&x) && ys.contains(&y);
                    let expect = if inside { 1234 } else { 0 };
                    assert_eq!(out[(y * 16 + x) as usize], expect, "{m:?} ({x},{y})");
                    let got = ctx.depth_at_color_pixel(&depth, x, y, 0.1, 10.0);
                    assert_eq!(got, Ok(inside.then_some(1234)), "{m:?} lookup ({x},{y})");
                }
            }
        }
    }

    #[test]
    fn pure_baseline_shifts_by_disparity() {
        // Colour camera 0.1 m to the left of depth: p_c = p_d + (0.1, 0, 0);
        // at 1 m with f = 100 px the image shifts by 10 px.
        let k = cam(64, 8, 100.0);
        let mut depth = vec![0u16; 64 * 8];
        depth[4 * 64 + 20] = 1000;
        let e = Extrinsics {
            translation: [0.1, 0.0, 0.0],
            ..Extrinsics::identity()
        };
        for m in [AlignMethod::Generic, AlignMethod::SdkX86Truncating] {
            let ctx = AlignContext::new(k, k, e, 0.001, m);
            let out = ctx.align(&depth).expect("sizes match");
            let hits: Vec<usize> = (0..out.len()).filter(|&i| out[i] != 0).collect();
            assert!(hits.contains(&(4 * 64 + 30)), "{m:?}: {hits:?}");
            for &h in &hits {
                assert!((h % 64).abs_diff(30) <= 1 && (h / 64).abs_diff(4) <= 1);
                assert_eq!(
                    ctx.depth_at_color_pixel(&depth, (h % 64) as i32, (h / 64) as i32, 0.2, 10.0),
                    Ok(Some(1000))
                );
            }
            assert_eq!(ctx.depth_at_color_pixel(&depth, 5, 4, 0.2, 10.0), Ok(None));
        }
    }

    /// The row-at-a-time SSE path (vectorised, AVX2 where the CPU has it) gives the same image
    /// as mapping each pixel on its own with `footprint` (the per-pixel path that
    /// `depth_at_color_pixel` uses), for every camera model combination and both SDK roundings;
    /// and the AVX2 build of the row kernel equals the portable one corner for corner.
    #[test]
    fn row_kernel_equals_per_pixel_corners() {
        let mut depth_k = cam(96, 64, 70.0);
        depth_k.ppx = 47.3;
        depth_k.ppy = 31.7;
        let mut color_k = cam(120, 80, 101.0);
        color_k.ppx = 59.1;
        color_k.ppy = 40.6;
        let e = d435_depth_to_color();
        let mut next = xorshift(0x9e37_79b9_u64);
        let depth: Vec<u16> = (0..96 * 64)
            .map(|_| match next() % 8 {
                0 => 0,
                1 => 1 + (next() % 200) as u16, // very near: large footprints
                _ => 300 + (next() % 5000) as u16,
            })
            .collect();
        for dm in [DistortionModel::None, DistortionModel::InverseBrownConrady] {
            for cm in [DistortionModel::None, DistortionModel::ModifiedBrownConrady] {
                let (mut d, mut c) = (depth_k, color_k);
                (d.model, d.coeffs) = (dm, [0.08, -0.2, 0.002, -0.001, 0.05]);
                (c.model, c.coeffs) = (cm, [0.12, -0.25, 0.001, -0.0007, 0.1]);
                for m in [AlignMethod::SdkX86Rounding, AlignMethod::SdkX86Truncating] {
                    let ctx = AlignContext::new(d, c, e, 0.001, m);
                    let fast = ctx.align(&depth).unwrap();
                    let mut slow = vec![0u16; 120 * 80];
                    let all = PixelRect::whole(120, 80);
                    for y in 0..64 {
                        for x in 0..96 {
                            let raw = depth[(y * 96 + x) as usize];
                            if let Some(fp) = ctx.footprint(x, y, raw) {
                                write_footprint(&mut slow, 120, fp, all, raw);
                            }
                        }
                    }
                    assert_eq!(fast, slow, "{dm:?} {cm:?} {m:?}");
                    assert!(fast.iter().filter(|&&v| v != 0).count() > 2000);
                    for y in [0, 17, 63] {
                        let row = &depth[y * 96..(y + 1) * 96];
                        let (mut a, mut b) = (RowCorners::new(96), RowCorners::new(96));
                        sse_row(&ctx, row, 0, y as i32, 0.5, &mut a);
                        sse_row_generic(&ctx, row, 0, y as i32, 0.5, &mut b);
                        assert_eq!((&a.u, &a.v), (&b.u, &b.v));
                        for x in 0..96 {
                            let (u, v) = ctx.sse_corner(x, y as i32, 0.5, row[x as usize]);
                            assert_eq!((b.u[x as usize], b.v[x as usize]), (u, v));
                        }
                    }
                }
            }
        }
    }

    /// Alignment on demand gives, pixel for pixel and whatever the order of the reads, the
    /// whole-frame alignment inside its region and 0 outside it, and aligns only the tiles
    /// that were read.
    #[test]
    fn on_demand_alignment_equals_the_whole_frame() {
        let mut d = cam(160, 120, 120.0);
        d.model = DistortionModel::InverseBrownConrady;
        d.coeffs = [0.08, -0.2, 0.002, -0.001, 0.05];
        let mut c = cam(200, 150, 180.0);
        c.ppx = 101.3;
        let e = Extrinsics {
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            translation: [0.015, 0.0, 0.0003],
        };
        let mut next = xorshift(0x1234_5678_u64);
        let depth: Vec<u16> = (0..160 * 120)
            .map(|i| match next() % 9 {
                0 => 0,
                1 => 250 + (next() % 300) as u16,
                _ => 1500 + ((i % 160) * 7) as u16 + (next() % 40) as u16,
            })
            .collect();
        let region = PixelRect {
            x0: 20,
            y0: 10,
            x1: 170,
            y1: 140,
        };
        for m in [
            AlignMethod::Generic,
            AlignMethod::SdkX86Rounding,
            AlignMethod::SdkX86Truncating,
        ] {
            let ctx = AlignContext::new(d, c, e, 0.001, m);
            let whole = ctx.align(&depth).unwrap();
            let lazy = AlignOnDemand::new(&ctx, &depth, region).unwrap();
            // One pixel in the top-left tile first: one tile.
            assert_eq!(lazy.raw(25, 12), whole[12 * 200 + 25]);
            assert_eq!(lazy.tiles_aligned(), 1);
            let mut order: Vec<u32> = (0..200 * 150).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, (next() % (i as u64 + 1)) as usize);
            }
            for &i in &order {
                let (x, y) = (i % 200, i / 200);
                let want = if region.contains(x as i64, y as i64) {
                    whole[i as usize]
                } else {
                    0
                };
                assert_eq!(lazy.raw(x, y), want, "{m:?} at ({x},{y})");
            }
            assert!(lazy.tiles_aligned() <= 7 * 5);
        }
    }

    /// D435-like pair at 424×240 (depth) and 424×240 (colour, Inverse Brown-Conrady with
    /// non-zero coefficients), a 15 mm baseline and a small rotation, with a depth frame of
    /// random surfaces from 0.3 to 4 m and holes: the region alignment equals the whole-frame
    /// alignment inside every region and is 0 outside it.
    /// A depth camera with a wider field of view than the colour camera (each depth pixel
    /// covers about 1.6 colour pixels across, so footprints overlap), both 2 m from a wall.
    fn wide_depth_context(m: AlignMethod) -> AlignContext {
        AlignContext::new(
            cam(160, 120, 100.0),
            cam(200, 150, 200.0),
            d435_depth_to_color(),
            0.001,
            m,
        )
    }

    /// The mean (raw units) of the colour pixels of `region` that `read` gives depth.
    fn mean_in(region: PixelRect, read: impl Fn(u32, u32) -> u16) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for y in region.y0..=region.y1 {
            for x in region.x0..=region.x1 {
                let v = read(x as u32, y as u32);
                if v != 0 {
                    sum += v as f64;
                    n += 1;
                }
            }
        }
        sum / n as f64
    }

    #[test]
    fn surface_mean_is_unbiased_under_noise_where_the_nearest_is_not() {
        // A wall at 2 m with 17 mm of independent pixel noise (a D4xx at 2 m).
        let mut rng = crate::synth::noise::Rng::new(0x5eed);
        let depth: Vec<u16> = (0..160 * 120)
            .map(|_| (2000.0 + 17.0 * rng.normal()).round() as u16)
            .collect();
        let region = PixelRect {
            x0: 40,
            y0: 30,
            x1: 160,
            y1: 120,
        };
        for m in [AlignMethod::Generic, AlignMethod::SdkX86Truncating] {
            let ctx = wide_depth_context(m);
            let sdk = ctx.align(&depth).unwrap();
            let nearest = mean_in(region, |x, y| sdk[(y * 200 + x) as usize]);
            let lazy =
                AlignOnDemand::combining(&ctx, &depth, region, Combine::SurfaceMean).unwrap();
            let mean = mean_in(region, |x, y| lazy.raw(x, y));
            // The SDK's minimum of overlapping samples lies several millimetres in front.
            assert!(nearest < 2000.0 - 4.0, "{m:?}: nearest {nearest}");
            assert!((mean - 2000.0).abs() < 1.0, "{m:?}: surface mean {mean}");
            // The values do not depend on the region or on the order the tiles are read in.
            let whole = PixelRect::whole(200, 150);
            let other =
                AlignOnDemand::combining(&ctx, &depth, whole, Combine::SurfaceMean).unwrap();
            for y in (region.y0..=region.y1).rev() {
                for x in (region.x0..=region.x1).rev() {
                    let (x, y) = (x as u32, y as u32);
                    assert_eq!(other.raw(x, y), lazy.raw(x, y), "{m:?} at ({x},{y})");
                }
            }
        }
    }

    #[test]
    fn surface_mean_equals_the_sdk_image_where_the_covering_samples_agree() {
        // Noise-free planes with holes: an arm at 1.2 m before a body at 1.25 m (inside the
        // surface gap: where their footprints meet, the two are averaged) and a wall at 2.5 m
        // (outside it: the nearer surface wins, as in the SDK).
        let depth: Vec<u16> = (0..160 * 120)
            .map(|i| match (i % 160, i / 160) {
                (x, _) if x % 17 == 3 => 0,
                (x, y) if (50..90).contains(&x) && (40..80).contains(&y) => 1200,
                (x, y) if (30..110).contains(&x) && (20..100).contains(&y) => 1250,
                _ => 2500,
            })
            .collect();
        let region = PixelRect::whole(200, 150);
        for m in [
            AlignMethod::Generic,
            AlignMethod::SdkX86Rounding,
            AlignMethod::SdkX86Truncating,
        ] {
            let ctx = wide_depth_context(m);
            let sdk = ctx.align(&depth).unwrap();
            let lazy =
                AlignOnDemand::combining(&ctx, &depth, region, Combine::SurfaceMean).unwrap();
            let mut mixed = 0;
            for y in 0..150u32 {
                for x in 0..200u32 {
                    let (want, got) = (sdk[(y * 200 + x) as usize], lazy.raw(x, y));
                    match want {
                        // The arm and the body meeting: a mean of the two.
                        1200 if got != 1200 => {
                            assert!((1200..=1250).contains(&got), "{m:?} ({x},{y}): {got}");
                            // Next to the body's pixels in the SDK image.
                            let body_near = (-2i64..=2).any(|dy| {
                                (-2i64..=2).any(|dx| {
                                    let (u, v) = (x as i64 + dx, y as i64 + dy);
                                    region.contains(u, v) && sdk[(v * 200 + u) as usize] == 1250
                                })
                            });
                            assert!(body_near, "{m:?} ({x},{y}): mixed inside the arm");
                            mixed += 1;
                        }
                        _ => assert_eq!(got, want, "{m:?} at ({x},{y})"),
                    }
                }
            }
            assert!(
                mixed > 0,
                "{m:?}: the arm's border is a mean of both surfaces"
            );
        }
    }

    #[test]
    fn region_alignment_equals_whole_frame_inside_the_region() {
        let depth_k = Intrinsics {
            width: 424,
            height: 240,
            fx: 193.25,
            fy: 193.0,
            ppx: 212.625,
            ppy: 118.875,
            model: DistortionModel::BrownConrady,
            coeffs: [0.0; 5],
        };
        let mut color_k = depth_k;
        color_k.fx = 308.125;
        color_k.fy = 308.125;
        color_k.ppx = 211.75;
        color_k.ppy = 121.4375;
        let e = d435_depth_to_color();
        let mut next = xorshift(0x2545_f491_u64);
        let mut depth = vec![0u16; 424 * 240];
        for (i, d) in depth.iter_mut().enumerate() {
            let (x, y) = ((i % 424) as f32, (i / 424) as f32);
            // Smooth background, a near blob and random holes.
            let mut z = 2500.0 + 1500.0 * (x / 60.0).sin() * (y / 40.0).cos();
            if (x - 200.0).hypot(y - 120.0) < 50.0 {
                z = 300.0 + (next() % 400) as f32;
            }
            *d = if next().is_multiple_of(10) {
                0
            } else {
                z as u16
            };
        }
        let regions = [
            PixelRect {
                x0: 150,
                y0: 60,
                x1: 260,
                y1: 200,
            },
            PixelRect {
                x0: 0,
                y0: 0,
                x1: 30,
                y1: 20,
            },
            PixelRect {
                x0: 400,
                y0: 200,
                x1: 500,
                y1: 300,
            },
            PixelRect {
                x0: 210,
                y0: 118,
                x1: 210,
                y1: 118,
            },
        ];
        for model in [
            DistortionModel::InverseBrownConrady,
            DistortionModel::ModifiedBrownConrady,
        ] {
            let mut c = color_k;
            c.model = model;
            c.coeffs = [0.12, -0.25, 0.001, -0.0007, 0.1];
            for m in [
                AlignMethod::Generic,
                AlignMethod::SdkX86Rounding,
                AlignMethod::SdkX86Truncating,
            ] {
                let ctx = AlignContext::new(depth_k, c, e, 0.001, m);
                let full = ctx.align(&depth).unwrap();
                for r in regions {
                    let part = ctx.align_region(&depth, r).unwrap();
                    let mut inside = 0;
                    for (i, (&a, &b)) in full.iter().zip(&part).enumerate() {
                        let (x, y) = ((i % 424) as i64, (i / 424) as i64);
                        if r.contains(x, y) {
                            assert_eq!(a, b, "{model:?} {m:?} {r:?} at ({x},{y})");
                            inside += (a != 0) as usize;
                        } else {
                            assert_eq!(b, 0, "{model:?} {m:?} {r:?} outside at ({x},{y})");
                        }
                    }
                    if r.x1 - r.x0 > 10 {
                        assert!(inside > 100, "{model:?} {m:?} {r:?}: only {inside} valid");
                    }
                }
            }
        }
    }

    #[test]
    fn wrong_buffer_size_is_an_error() {
        let k = cam(4, 4, 10.0);
        let r = align_depth_to_color(
            &[0; 3],
            &k,
            0.001,
            &Extrinsics::identity(),
            &k,
            AlignMethod::Generic,
        );
        assert!(matches!(
            r,
            Err(CameraError::BufferSize {
                expected: 16,
                actual: 3,
                ..
            })
        ));
    }

    #[test]
    fn sse_int_conversion_matches_intrinsics() {
        assert_eq!(sse_to_int(2.5, false), 2);
        assert_eq!(sse_to_int(3.5, false), 4);
        assert_eq!(sse_to_int(2.7, true), 2);
        assert_eq!(sse_to_int(-0.7, true), 0);
        assert_eq!(sse_to_int(f32::NAN, true), i32::MIN);
        assert_eq!(sse_to_int(3e9, false), i32::MIN);
        // Against the definition (round or truncate first, then the range test) around zero,
        // the pixel range and both ends of i32, on every f32 bit pattern in those windows.
        let by_definition = |v: f32, truncate: bool| {
            let r = if truncate {
                v.trunc()
            } else {
                v.round_ties_even()
            };
            if r.is_finite() && r >= i32::MIN as f32 && r < i32::MAX as f32 {
                r as i32
            } else {
                i32::MIN
            }
        };
        let windows = [
            0.0f32,
            1.0,
            0.5,
            639.5,
            2147483648.0,
            -2147483648.0,
            f32::MAX,
        ];
        for centre in windows {
            for sign in [1.0f32, -1.0] {
                let bits = (centre * sign).to_bits();
                for k in 0..20_000u32 {
                    for b in [bits.wrapping_add(k), bits.wrapping_sub(k)] {
                        let v = f32::from_bits(b);
                        for truncate in [true, false] {
                            assert_eq!(
                                sse_to_int(v, truncate),
                                by_definition(v, truncate),
                                "{v:e} truncate={truncate}"
                            );
                        }
                    }
                }
            }
        }
        assert_eq!(sse_to_int(f32::INFINITY, true), i32::MIN);
        assert_eq!(sse_to_int(f32::NEG_INFINITY, false), i32::MIN);
    }
}
