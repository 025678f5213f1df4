//! The arm's own depth pixels: what a dense fit of the arm to the depth works on.
//!
//! The pose model's 2-D skeleton says roughly where the arm is in the image, but not where its
//! pixels end: the elbow of a forearm pointing at the camera is a guess off by 13–24 px. So
//! the arm is grown from the skeleton, not cut out along it:
//!
//! 1. **Candidates**: depth pixels within a band around the 2-D shoulder → elbow → wrist →
//!    hand polyline, as wide as an arm at the shoulder's distance plus the elbow's
//!    uncertainty ([`SegmentOptions::band_m`]), and up to [`SegmentOptions::grow`] times as
//!    far for pixels the arm's surface reaches continuously (step 4): a misplaced elbow must
//!    not cut the arm off.
//! 2. **Not the torso**: inside the torso's 2-D quadrilateral (shoulders and hips), a pixel
//!    belongs to the arm only where it is clearly nearer than the torso's own surface (its
//!    median depth in the quadrilateral's core, less [`SegmentOptions::torso_margin_m`]): an
//!    arm in front of the chest stays, the chest does not.
//! 3. **Within reach**: no farther than [`SegmentOptions::behind_shoulder_m`] behind the
//!    shoulder's surface and no nearer than [`SegmentOptions::reach_m`] in front of it.
//! 4. **Not the background, not a stray surface**: the candidates split into pieces at depth
//!    discontinuities (4-neighbours differing by more than
//!    [`SegmentOptions::continuity_m`]); only pieces reaching the skeleton's core (the
//!    polyline itself) are kept, so a wall or table seen past the arm falls away.
//!
//! Each point is labelled with the segment of the polyline it is nearest to in the image
//! (upper arm, forearm, hand); a fit re-labels them in 3-D.

use super::depth::depth_at;
use super::{ArmFailure, ArmJoints, DepthView};
use crate::kinematics::Side;
use crate::pose::{Body25, Joint};
use crate::record::Status;

/// Which part of the arm a point was assigned to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ArmSegment {
    /// Shoulder to elbow.
    UpperArm,
    /// Elbow to wrist.
    Forearm,
    /// Beyond the wrist.
    Hand,
}

/// The arm's points in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArmPoints {
    /// Colour camera frame (m), on the visible surface.
    pub points: Vec<[f64; 3]>,
    /// The segment of each point.
    pub segments: Vec<ArmSegment>,
    /// The colour pixel `(column, row)` of each point.
    pub pixels: Vec<(u32, u32)>,
}

/// How the arm is grown from the skeleton.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// Half-width of the candidate band (m at the shoulder's distance): an arm's radius plus
    /// the 2-D elbow's typical error.
    pub band_m: f64,
    /// How far beyond the band (as a multiple of it) a continuous surface is still followed
    /// (1 = not at all: on real bodies the torso's side continues the arm's surface).
    pub grow: f64,
    /// The hand's extent beyond the wrist, as a share of the 2-D forearm.
    pub hand_share: f64,
    /// Neighbouring pixels further apart in depth than this (m) are different surfaces.
    pub continuity_m: f64,
    /// Inside the torso, an arm pixel is at least this much (m) nearer than the torso.
    pub torso_margin_m: f64,
    /// The torso's depth is the median over its quadrilateral shrunk towards the centre by
    /// this share (its edges are where the arms hang).
    pub torso_shrink: f64,
    /// The arm reaches at most this far (m) behind the shoulder's visible surface.
    pub behind_shoulder_m: f64,
    /// ... and at most this far in front of it (a whole arm's length).
    pub reach_m: f64,
    /// Every `stride`-th pixel in both directions (1 = all).
    pub stride: u32,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions {
            // Measured on the developer mannequin (`examples/eval_segment.rs`, bundled model,
            // 60 frames): 7 cm and no growth keep 87–90 % of the points within 7 cm of the
            // true arm; 9 cm 85 %, 12 cm 77–79 %, and growing to twice the band 68 %.
            band_m: 0.07,
            grow: 1.0,
            hand_share: 0.6,
            continuity_m: 0.03,
            torso_margin_m: 0.03,
            torso_shrink: 0.15,
            behind_shoulder_m: 0.25,
            reach_m: 0.9,
            stride: 1,
        }
    }
}

fn px(body: &Body25, j: Joint) -> Option<[f64; 2]> {
    body[j].position().map(|p| [p[0] as f64, p[1] as f64])
}

/// Distance from `p` to segment `a`–`b` in the image.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    // Not `hypot`: its overflow-safe libm call was 3 % of a run's CPU, for pixel offsets.
    let (ex, ey) = (p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
    (ex * ex + ey * ey).sqrt()
}

/// Whether `p` is inside the convex quadrilateral `q` (any winding).
fn inside(q: &[[f64; 2]; 4], p: [f64; 2]) -> bool {
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        let c = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if c != 0.0 {
            if sign != 0.0 && c.signum() != sign {
                return false;
            }
            sign = c.signum();
        }
    }
    true
}

/// The torso's shrunk 2-D quadrilateral (shoulders, hips) and its median depth, when the
/// hips and enough depth inside are visible.
fn torso(depth: &DepthView, body: &Body25, opts: &SegmentOptions) -> Option<(Quad, f64)> {
    let (full, core) = torso_core(depth, body, opts.torso_shrink, 2)?;
    let mut zs: Vec<f64> = core.iter().map(|c| c[2]).collect();
    if zs.len() < 8 {
        return None;
    }
    zs.sort_by(f64::total_cmp);
    Some((full, zs[zs.len() / 2]))
}

/// A quadrilateral in the image (pixels).
pub type Quad = [[f64; 2]; 4];

/// The torso's 2-D quadrilateral (shoulders, hips) and its core's depth pixels `[column, row,
/// depth m]`: the quadrilateral shrunk towards its centre by `shrink` (its edges are where the
/// arms hang), every `stride`-th pixel in both directions.
pub fn torso_core(
    depth: &DepthView,
    body: &Body25,
    shrink: f64,
    stride: usize,
) -> Option<(Quad, Vec<[f64; 3]>)> {
    let full = [
        px(body, Joint::RShoulder)?,
        px(body, Joint::LShoulder)?,
        px(body, Joint::LHip)?,
        px(body, Joint::RHip)?,
    ];
    let mut q = full;
    let c = q
        .iter()
        .fold([0.0, 0.0], |s, p| [s[0] + p[0] / 4.0, s[1] + p[1] / 4.0]);
    for p in q.iter_mut() {
        *p = [p[0] + (c[0] - p[0]) * shrink, p[1] + (c[1] - p[1]) * shrink];
    }
    let (x0, x1) = q
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    let (y0, y1) = q
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[1]), b.max(p[1])));
    let mut core = Vec::new();
    for y in (y0.ceil() as i64..=y1.floor() as i64).step_by(stride.max(1)) {
        for x in (x0.ceil() as i64..=x1.floor() as i64).step_by(stride.max(1)) {
            if inside(&q, [x as f64, y as f64]) {
                if let Some(z) = depth.aligned.meters(x, y, &depth.window) {
                    core.push([x as f64, y as f64, z]);
                }
            }
        }
    }
    Some((full, core))
}

/// The depth pixels of the `side` arm.
pub fn arm_points(
    depth: &DepthView,
    body: &Body25,
    side: Side,
    opts: &SegmentOptions,
) -> Result<ArmPoints, ArmFailure> {
    let j = ArmJoints::of(side);
    let need = |joint: Joint| {
        px(body, joint).ok_or_else(|| {
            ArmFailure::new(
                Status::MissingKeypoint,
                format!("{} not detected", joint.name()),
            )
        })
    };
    let (s, e, w) = (need(j.shoulder)?, need(j.elbow)?, need(j.wrist)?);
    let hand = [
        w[0] + (w[0] - e[0]) * opts.hand_share,
        w[1] + (w[1] - e[1]) * opts.hand_share,
    ];
    let (zs, _) = depth_at(&depth.aligned, s[0], s[1], &depth.window).ok_or_else(|| {
        ArmFailure::new(
            Status::NoDepth,
            format!("no valid depth at {}", j.shoulder.name()),
        )
    })?;
    let band = depth.intrinsics.fx as f64 * opts.band_m / zs;
    let bones = [
        (s, e, ArmSegment::UpperArm),
        (e, w, ArmSegment::Forearm),
        (w, hand, ArmSegment::Hand),
    ];
    let torso = torso(depth, body, opts);
    // The candidates' bounding box, clipped to the image.
    let xs = [s[0], e[0], w[0], hand[0]];
    let ys = [s[1], e[1], w[1], hand[1]];
    let outer = band * opts.grow.max(1.0);
    let lo = |v: &[f64; 4]| {
        (v.iter().copied().fold(f64::MAX, f64::min) - outer)
            .floor()
            .max(0.0) as u32
    };
    let hi = |v: &[f64; 4], n: u32| {
        ((v.iter().copied().fold(f64::MIN, f64::max) + outer)
            .ceil()
            .max(0.0) as u32)
            .min(n.saturating_sub(1))
    };
    let (x0, x1) = (lo(&xs), hi(&xs, depth.aligned.width));
    let (y0, y1) = (lo(&ys), hi(&ys, depth.aligned.height));
    if x0 > x1 || y0 > y1 {
        return Ok(ArmPoints::default());
    }
    let st = opts.stride.max(1);
    let (gw, gh) = ((x1 - x0) / st + 1, (y1 - y0) / st + 1);
    // Per grid cell: depth, nearest bone, and whether it lies on the skeleton's core.
    let mut cells: Vec<Option<(f64, ArmSegment, bool)>> = vec![None; (gw * gh) as usize];
    for gy in 0..gh {
        let y = y0 + gy * st;
        // Only the cells of the row that can lie within `outer` of a bone (the test below
        // would skip the others).
        let Some((lo, hi)) = row_reach(&bones, y as f64, outer) else {
            continue;
        };
        let gx_lo = ((lo - x0 as f64) / st as f64).ceil().max(0.0) as u32;
        let gx_hi = ((hi - x0 as f64) / st as f64).floor().min((gw - 1) as f64);
        if gx_hi < 0.0 {
            continue;
        }
        for gx in gx_lo..=gx_hi as u32 {
            let x = x0 + gx * st;
            let p = [x as f64, y as f64];
            let (dist, seg) = bones
                .iter()
                .map(|&(a, b, seg)| (to_segment(p, a, b), seg))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .expect("three bones");
            if dist > outer {
                continue;
            }
            let Some(z) = depth.aligned.meters(x as i64, y as i64, &depth.window) else {
                continue;
            };
            if z > zs + opts.behind_shoulder_m || z < zs - opts.reach_m {
                continue;
            }
            if let Some((q, tz)) = &torso {
                if inside(q, p) && z > tz - opts.torso_margin_m {
                    continue;
                }
            }
            cells[(gy * gw + gx) as usize] = Some((z, seg, dist <= band / 3.0));
        }
    }
    let keep = pieces_on_the_core(&cells, gw, gh, opts.continuity_m * st as f64);
    let mut out = ArmPoints::default();
    for (i, c) in cells.iter().enumerate() {
        if let (Some((z, seg, _)), true) = (c, keep[i]) {
            let (x, y) = (x0 + (i as u32 % gw) * st, y0 + (i as u32 / gw) * st);
            out.points.push(depth.deproject([x as f64, y as f64], *z));
            out.segments.push(*seg);
            out.pixels.push((x, y));
        }
    }
    Ok(out)
}

/// The columns `[lo, hi]` of image row `y` that can lie within `reach` of any of the bones
/// (`None`: none can): conservative, so that [`to_segment`]'s test decides every cell it could
/// keep. The point of a bone nearest a pixel within `reach` is within `reach` of the row in y
/// and of the pixel in x; the bone's points that near the row are a parameter interval, whose
/// x extent is that of its end points. One pixel of slack covers rounding.
fn row_reach(
    bones: &[([f64; 2], [f64; 2], ArmSegment); 3],
    y: f64,
    reach: f64,
) -> Option<(f64, f64)> {
    let r = reach + 1.0;
    let mut out: Option<(f64, f64)> = None;
    for &(a, b, _) in bones {
        let dy = b[1] - a[1];
        let (t0, t1) = if dy.abs() < 1e-12 {
            if (a[1] - y).abs() > r {
                continue;
            }
            (0.0, 1.0)
        } else {
            let (u, v) = ((y - r - a[1]) / dy, (y + r - a[1]) / dy);
            (u.min(v).max(0.0), u.max(v).min(1.0))
        };
        if t0 > t1 {
            continue;
        }
        let (xa, xb) = (a[0] + t0 * (b[0] - a[0]), a[0] + t1 * (b[0] - a[0]));
        let (lo, hi) = (xa.min(xb) - r, xa.max(xb) + r);
        out = Some(out.map_or((lo, hi), |(l, h)| (l.min(lo), h.max(hi))));
    }
    out
}

/// The cells of the depth-continuous pieces that reach the core (flood fill, 4-neighbours).
fn pieces_on_the_core(
    cells: &[Option<(f64, ArmSegment, bool)>],
    w: u32,
    h: u32,
    continuity_m: f64,
) -> Vec<bool> {
    let mut piece = vec![usize::MAX; cells.len()];
    let mut on_core: Vec<bool> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..cells.len() {
        if cells[start].is_none() || piece[start] != usize::MAX {
            continue;
        }
        let id = on_core.len();
        on_core.push(false);
        piece[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (z, _, core) = cells[i].expect("filled");
            on_core[id] |= core;
            let (x, y) = (i as u32 % w, i as u32 / w);
            let mut visit = |n: usize| {
                if let Some((zn, _, _)) = cells[n] {
                    if piece[n] == usize::MAX && (zn - z).abs() <= continuity_m {
                        piece[n] = id;
                        stack.push(n);
                    }
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w as usize);
            }
            if y + 1 < h {
                visit(i + w as usize);
            }
        }
    }
    piece
        .iter()
        .map(|&p| p != usize::MAX && on_core[p])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::pose::Keypoint;

    #[test]
    fn row_reach_holds_every_pixel_within_reach_of_a_bone() {
        let mut rng = crate::synth::noise::Rng::new(5);
        let mut pt = || [rng.uniform() * 200.0, rng.uniform() * 200.0];
        let mut rows_seen = 0;
        for case in 0..300 {
            let (s, e, w) = (pt(), pt(), pt());
            // Some bones horizontal or of zero length.
            let h = match case % 3 {
                0 => [w[0] + 30.0, w[1]],
                1 => w,
                _ => pt(),
            };
            let bones = [
                (s, e, ArmSegment::UpperArm),
                (e, w, ArmSegment::Forearm),
                (w, h, ArmSegment::Hand),
            ];
            let reach = 3.0 + (case % 25) as f64;
            for y in -30..230 {
                let y = y as f64;
                let near: Vec<f64> = (-30..230)
                    .map(|x| x as f64)
                    .filter(|&x| {
                        bones
                            .iter()
                            .any(|&(a, b, _)| to_segment([x, y], a, b) <= reach)
                    })
                    .collect();
                let ys = [s[1], e[1], w[1], h[1]];
                let xs = [s[0], e[0], w[0], h[0]];
                let far = ys.iter().all(|&b| (b - y).abs() > reach + 1.0);
                let span = xs.iter().copied().fold(f64::MIN, f64::max)
                    - xs.iter().copied().fold(f64::MAX, f64::min);
                match row_reach(&bones, y, reach) {
                    Some((lo, hi)) => {
                        // Not the whole row: never wider than the bones plus the reach.
                        assert!(!far || ys.iter().any(|&b| b < y) && ys.iter().any(|&b| b > y));
                        assert!(hi - lo <= span + 2.0 * (reach + 1.0) + 1e-9, "case {case}");
                        for x in &near {
                            assert!(
                                lo <= *x && *x <= hi,
                                "case {case}, row {y}: {x} outside [{lo}, {hi}]"
                            );
                        }
                        rows_seen += !near.is_empty() as usize;
                    }
                    None => assert!(near.is_empty(), "case {case}, row {y}: {near:?} missed"),
                }
            }
        }
        assert!(rows_seen > 10_000, "{rows_seen}");
    }

    const W: u32 = 200;
    const H: u32 = 160;

    fn intrinsics() -> Intrinsics {
        Intrinsics::pinhole(W, H, 180.0)
    }

    /// What each pixel of the rendered scene is.
    #[derive(Clone, Copy, PartialEq, Debug)]
    enum Truth {
        Background,
        Torso,
        Arm,
        Table,
    }

    /// A wall at 3 m; a torso (2.0 m) between x 80–120, rows 40–120; the right upper arm
    /// hanging beside it (x 64–76, rows 40–82, 2.02 m); the forearm and hand pointing at the
    /// camera in front of the chest (a disc around (84, 88), 1.75–1.85 m); a table edge at
    /// 2.6 m in the lower left.
    fn scene() -> (Vec<u16>, Vec<Truth>) {
        let mut d = vec![3000u16; (W * H) as usize];
        let mut t = vec![Truth::Background; (W * H) as usize];
        for y in 0..H {
            for x in 0..W {
                let i = (y * W + x) as usize;
                let (fx, fy) = (x as f64, y as f64);
                if x < 60 && y > 130 {
                    d[i] = 2600;
                    t[i] = Truth::Table;
                }
                if (80..=120).contains(&x) && (40..=120).contains(&y) {
                    d[i] = 2000;
                    t[i] = Truth::Torso;
                }
                if (64..=76).contains(&x) && (40..=82).contains(&y) {
                    d[i] = 2020;
                    t[i] = Truth::Arm;
                }
                let r = (fx - 84.0).hypot(fy - 88.0);
                if r <= 9.0 {
                    d[i] = (1750.0 + r * 10.0) as u16;
                    t[i] = Truth::Arm;
                }
            }
        }
        (d, t)
    }

    fn body() -> Body25 {
        Body25::from_pixels(
            &[
                (Joint::Neck, 100.0, 36.0),
                (Joint::RShoulder, 72.0, 42.0),
                (Joint::LShoulder, 128.0, 42.0),
                // The hidden elbow, guessed 8 px off towards the shoulder.
                (Joint::RElbow, 72.0, 72.0),
                (Joint::RWrist, 82.0, 88.0),
                (Joint::RHip, 88.0, 120.0),
                (Joint::LHip, 112.0, 120.0),
            ],
            0.9,
        )
    }

    fn view(data: &[u16]) -> DepthView<'_> {
        DepthView::whole(W, H, data, intrinsics())
    }

    /// Only arm pixels, most of them; growing along the surface recovers the upper arm below
    /// a misplaced elbow.
    #[test]
    fn the_arm_without_torso_or_background() {
        let (d, truth) = scene();
        let arm_total = truth.iter().filter(|t| **t == Truth::Arm).count();
        let found = |opts: &SegmentOptions| {
            let pts = arm_points(&view(&d), &body(), Side::Right, opts).unwrap();
            let arm = pts
                .pixels
                .iter()
                .filter(|&&(x, y)| truth[(y * W + x) as usize] == Truth::Arm)
                .count();
            assert_eq!(arm, pts.pixels.len(), "only arm pixels with {opts:?}");
            arm
        };
        // The default band misses the strip's outer columns and the part below the misplaced
        // elbow: about 73 % of the arm.
        let plain = found(&SegmentOptions::default());
        assert!(plain * 10 >= arm_total * 7, "{plain} of {arm_total}");
        let grown = SegmentOptions {
            band_m: 0.09,
            grow: 2.0,
            ..SegmentOptions::default()
        };
        let more = found(&grown);
        assert!(
            more > plain && more * 10 >= arm_total * 9,
            "{more} of {arm_total}"
        );
        let pts = arm_points(&view(&d), &body(), Side::Right, &grown).unwrap();
        let kinds: Vec<Truth> = pts
            .pixels
            .iter()
            .map(|&(x, y)| truth[(y * W + x) as usize])
            .collect();
        let arm_total = truth.iter().filter(|t| **t == Truth::Arm).count();
        let found = kinds.iter().filter(|k| **k == Truth::Arm).count();
        assert_eq!(found, kinds.len(), "only arm pixels: {:?}", {
            let mut other: Vec<_> = kinds.iter().filter(|k| **k != Truth::Arm).collect();
            other.dedup();
            other
        });
        assert!(
            found * 10 >= arm_total * 9,
            "{found} of {arm_total} arm pixels"
        );
        // Deprojected with the camera model: a pixel's point lies on its ray at its depth.
        let (x, y) = pts.pixels[0];
        let p = pts.points[0];
        let z = d[(y * W + x) as usize] as f64 / 1000.0;
        assert!((p[2] - z).abs() < 1e-6);
        assert!((p[0] - (x as f64 - 100.0) / 180.0 * z).abs() < 1e-6);
        // The hanging part is the upper arm, the disc in front is forearm or hand.
        for (&(x, y), seg) in pts.pixels.iter().zip(&pts.segments) {
            if y < 60 {
                assert_eq!(*seg, ArmSegment::UpperArm, "({x}, {y})");
            }
            if (x as f64 - 84.0).hypot(y as f64 - 88.0) <= 4.0 {
                assert_ne!(*seg, ArmSegment::UpperArm, "({x}, {y})");
            }
        }
    }

    #[test]
    fn nothing_to_find_is_an_empty_set_or_a_status() {
        let zeros = vec![0u16; (W * H) as usize];
        let e = arm_points(
            &view(&zeros),
            &body(),
            Side::Right,
            &SegmentOptions::default(),
        );
        assert_eq!(
            e.unwrap_err().status,
            Status::NoDepth,
            "no depth at the shoulder"
        );
        let mut b = body();
        b.set(Joint::RWrist, Keypoint::MISSING);
        let (d, _) = scene();
        let e = arm_points(&view(&d), &b, Side::Right, &SegmentOptions::default());
        assert_eq!(e.unwrap_err().reason, "RWrist not detected");
        // A subject partly out of the image: the part inside is found, nothing panics.
        let mut out = body();
        out.set(Joint::RWrist, Keypoint::new(-40.0, 200.0, 0.9));
        let pts = arm_points(&view(&d), &out, Side::Right, &SegmentOptions::default()).unwrap();
        assert!(pts.pixels.iter().all(|&(x, y)| x < W && y < H));
    }

    #[test]
    fn a_stride_subsamples_the_same_arm() {
        let (d, truth) = scene();
        let opts = SegmentOptions {
            stride: 2,
            ..SegmentOptions::default()
        };
        let pts = arm_points(&view(&d), &body(), Side::Right, &opts).unwrap();
        assert!(!pts.pixels.is_empty());
        let (x0, y0) = pts.pixels[0];
        let even = |a: u32, b: u32| (a as i64 - b as i64) % 2 == 0;
        assert!(pts.pixels.iter().all(|&(x, y)| even(x, x0)
            && even(y, y0)
            && truth[(y * W + x) as usize] == Truth::Arm));
        let all = arm_points(&view(&d), &body(), Side::Right, &SegmentOptions::default()).unwrap();
        let ratio = all.pixels.len() as f64 / pts.pixels.len() as f64;
        assert!((3.0..5.0).contains(&ratio), "{ratio}");
    }
}
