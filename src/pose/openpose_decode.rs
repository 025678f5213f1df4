//! OpenPose BODY_25 output decoder: heatmap peaks (NMS), PAF line integrals and multi-person
//! assembly, on the raw 78-channel tensor. Pure Rust, no network, so it is testable on
//! synthetic maps and benchmarkable on its own.
//!
//! # Input
//! The network output `[78, H, W]` (row-major, CHW) already resized to the *net-input*
//! resolution (OpenPose upsamples the stride-8 output with bicubic interpolation before NMS;
//! [`super::openpose`] does that). Channels (`shared/reference/openpose-body25.md`): 0–24 part
//! heatmaps in BODY-25 order, 25 background, 26–77 PAFs, pair `k`'s (x, y) maps at
//! `26 + MAP_INDEX[k]` — not in pair order ([`PAIRS`]).
//!
//! # Algorithm (after OpenPose's `nmsBase.cpp` and `bodyPartConnectorBase.cpp`)
//! 1. **Peaks.** For each part map, every pixel whose value exceeds
//!    [`DecodeParams::nms_threshold`] and is the maximum of its 3×3 neighbourhood (pixels
//!    outside the map count as −∞) is a peak; on a plateau only the first pixel in raster
//!    order counts (OpenPose's strict comparison would drop a part whose maximum falls between
//!    two pixels). Its sub-pixel position comes from
//!    [`PeakRefinement`]: OpenPose's score-weighted centroid of the positive values in the 7×7
//!    window (default), or a separable log-parabola fit through the 3×3 neighbourhood (exact
//!    for Gaussian peaks). The peak's score is the map value at the peak pixel. At most
//!    [`MAX_PEAKS`] peaks per part are kept (the highest).
//! 2. **Limb candidates.** For each pair (A → B) and each peak pair (a, b), the PAF is sampled
//!    at `n = max(5, min(25, round(√(5·max(|Δx|, |Δy|)))))` points evenly spaced from a to b
//!    (inclusive, rounded to the nearest pixel). Each sample's score is the dot product of the
//!    PAF vector with the unit vector a→b. If more than [`DecodeParams::inter_min_above_threshold`]
//!    of the `n` samples exceed [`DecodeParams::inter_threshold`], (a, b) is a candidate whose
//!    score is the mean of those samples.
//! 3. **Matching.** Candidates are taken by decreasing score, each peak of A and of B at most
//!    once (a greedy bipartite matching).
//! 4. **Assembly.** Pairs are processed in [`PAIRS`] order. A limb whose end peak already
//!    belongs to a person extends it; a limb linking two persons with disjoint parts merges
//!    them; a limb touching nobody starts a new person — except for the two redundant
//!    ear–shoulder pairs, which only ever add to existing persons. A person's raw score is the
//!    sum of its peak scores and limb scores.
//! 5. **Filtering.** Persons with fewer than [`DecodeParams::min_parts`] parts, or whose raw
//!    score per part is below [`DecodeParams::min_person_score`], are dropped (OpenPose's
//!    defaults: 3 and 0.4).
//!
//! Coordinates are net-input pixel indices (the centre of pixel column `i` at `x = i`).

use std::cmp::Ordering;

use thiserror::Error;

use super::body25::BODY25_LEN;

/// Number of channels of the BODY_25 output: 25 parts + background + 26 × 2 PAFs.
pub const CHANNELS: usize = 78;
/// First PAF channel (`numberBodyPartsAndBkg`).
pub const PAF_OFFSET: usize = 26;
/// Peaks kept per part (OpenPose's `POSE_MAX_PEOPLE` is 127).
pub const MAX_PEAKS: usize = 127;

/// The 26 limb pairs (A, B) of BODY_25, in OpenPose's `POSE_BODY_PART_PAIRS` order.
pub const PAIRS: [(usize, usize); 26] = [
    (1, 8),
    (1, 2),
    (1, 5),
    (2, 3),
    (3, 4),
    (5, 6),
    (6, 7),
    (8, 9),
    (9, 10),
    (10, 11),
    (8, 12),
    (12, 13),
    (13, 14),
    (1, 0),
    (0, 15),
    (15, 17),
    (0, 16),
    (16, 18),
    (2, 17),
    (5, 18),
    (14, 19),
    (19, 20),
    (14, 21),
    (11, 22),
    (22, 23),
    (11, 24),
];

/// PAF (x, y) channel offsets of each pair relative to [`PAF_OFFSET`] (`POSE_MAP_INDEX`).
pub const MAP_INDEX: [(usize, usize); 26] = [
    (0, 1),
    (14, 15),
    (22, 23),
    (16, 17),
    (18, 19),
    (24, 25),
    (26, 27),
    (6, 7),
    (2, 3),
    (4, 5),
    (8, 9),
    (10, 11),
    (12, 13),
    (30, 31),
    (32, 33),
    (36, 37),
    (34, 35),
    (38, 39),
    (20, 21),
    (28, 29),
    (40, 41),
    (42, 43),
    (44, 45),
    (46, 47),
    (48, 49),
    (50, 51),
];

/// Pixels screened together against the NMS threshold.
const SCREEN_BLOCK: usize = 32;

/// Pairs that close a loop (shoulder → ear): they may add an ear to a person but never start
/// one.
const REDUNDANT_PAIRS: [usize; 2] = [18, 19];

/// How a peak's sub-pixel position is estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PeakRefinement {
    /// OpenPose's: score-weighted centroid of the positive values in the 7×7 window around
    /// the peak pixel. Accurate for narrow peaks, biased towards the pixel centre for wide
    /// ones.
    #[default]
    OpenPose,
    /// Separable parabola through the logarithms of the 3×3 neighbourhood: exact for any
    /// Gaussian peak; falls back to the pixel centre where a neighbour is not positive.
    LogParabola,
    /// The peak pixel's centre.
    None,
}

/// Post-processing settings. [`Default`] gives OpenPose's defaults (`poseParameters.cpp`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeParams {
    /// Minimum heatmap value of a peak (0.05).
    pub nms_threshold: f32,
    /// Minimum PAF·direction of a line sample to count (0.05).
    pub inter_threshold: f32,
    /// Fraction of line samples that must count for a limb candidate (0.95).
    pub inter_min_above_threshold: f32,
    /// Minimum number of parts of a person (3).
    pub min_parts: usize,
    /// Minimum raw score per part of a person (0.4).
    pub min_person_score: f32,
    /// Sub-pixel peak estimation.
    pub refinement: PeakRefinement,
}

impl Default for DecodeParams {
    fn default() -> Self {
        DecodeParams {
            nms_threshold: 0.05,
            inter_threshold: 0.05,
            inter_min_above_threshold: 0.95,
            min_parts: 3,
            min_person_score: 0.4,
            refinement: PeakRefinement::OpenPose,
        }
    }
}

/// A heatmap peak: sub-pixel position (net-input pixels) and the map value at the peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Column coordinate.
    pub x: f32,
    /// Row coordinate.
    pub y: f32,
    /// Heatmap value at the peak pixel.
    pub score: f32,
}

/// One assembled person, in net-input pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedPerson {
    /// The peak of each BODY-25 part, if found.
    pub parts: [Option<Peak>; BODY25_LEN],
    /// OpenPose's raw person score: sum of the part peak scores and limb scores.
    pub raw_score: f32,
    /// Number of parts found.
    pub part_count: usize,
}

impl DecodedPerson {
    /// The mean of the person's peak and limb scores (`raw_score / (2·parts − 1)`), clamped to
    /// [0, 1]: a normalised detection score.
    pub fn score(&self) -> f32 {
        if self.part_count == 0 {
            return 0.0;
        }
        (self.raw_score / (2 * self.part_count - 1) as f32).clamp(0.0, 1.0)
    }
}

/// Malformed decoder input.
#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    /// The buffer does not hold `78 × height × width` values, or a side is zero.
    #[error("OpenPose output must be {CHANNELS}x{height}x{width} = {expected} values, got {len}")]
    Shape {
        /// Map height.
        height: usize,
        /// Map width.
        width: usize,
        /// `78 × height × width` (saturating).
        expected: usize,
        /// Values given.
        len: usize,
    },
}

/// Decodes a `[78, height, width]` BODY_25 output (at net-input resolution) into persons,
/// ordered by decreasing raw score.
pub fn decode(
    maps: &[f32],
    width: usize,
    height: usize,
    params: &DecodeParams,
) -> Result<Vec<DecodedPerson>, DecodeError> {
    let plane = width.saturating_mul(height);
    let expected = plane.saturating_mul(CHANNELS);
    if plane == 0 || maps.len() != expected {
        return Err(DecodeError::Shape {
            height,
            width,
            expected,
            len: maps.len(),
        });
    }
    let channel = |c: usize| &maps[c * plane..(c + 1) * plane];
    let peaks: Vec<Vec<Peak>> = (0..BODY25_LEN)
        .map(|part| {
            find_peaks(
                channel(part),
                width,
                height,
                params.nms_threshold,
                params.refinement,
            )
        })
        .collect();

    let mut people: Vec<Assembly> = Vec::new();
    for (k, &(a, b)) in PAIRS.iter().enumerate() {
        let (mx, my) = MAP_INDEX[k];
        let paf = Paf {
            x: channel(PAF_OFFSET + mx),
            y: channel(PAF_OFFSET + my),
            width,
            height,
        };
        let limbs = match_limbs(&peaks[a], &peaks[b], &paf, params);
        assemble(
            &mut people,
            (a, b),
            &limbs,
            &peaks,
            REDUNDANT_PAIRS.contains(&k),
        );
    }

    let mut out: Vec<DecodedPerson> = people
        .into_iter()
        .filter(|p| {
            p.count >= params.min_parts.max(1)
                && p.score / p.count as f32 >= params.min_person_score
        })
        .map(|p| {
            let mut parts = [None; BODY25_LEN];
            for (part, idx) in p.parts.iter().enumerate() {
                parts[part] = idx.map(|i| peaks[part][i]);
            }
            DecodedPerson {
                parts,
                raw_score: p.score,
                part_count: p.count,
            }
        })
        .collect();
    out.sort_by(|a, b| b.raw_score.total_cmp(&a.raw_score));
    tracing::trace!(people = out.len(), "OpenPose output decoded");
    Ok(out)
}

/// Peaks of one `width × height` map (step 1 of the module docs), at most [`MAX_PEAKS`],
/// highest first. Returns nothing if `map` is shorter than `width × height`.
pub fn find_peaks(
    map: &[f32],
    width: usize,
    height: usize,
    threshold: f32,
    refinement: PeakRefinement,
) -> Vec<Peak> {
    let mut peaks = Vec::new();
    if width == 0 || height == 0 || map.len() < width * height {
        return peaks;
    }
    let at = |x: usize, y: usize| map[y * width + x];
    for y in 0..height {
        let row = &map[y * width..(y + 1) * width];
        // Most of a map is below threshold: screen blocks of pixels with a branch-free test
        // the compiler vectorises, and look at single pixels only in blocks that pass.
        for (block, chunk) in row.chunks(SCREEN_BLOCK).enumerate() {
            if !chunk.iter().fold(false, |any, &v| any | (v > threshold)) {
                continue;
            }
            for (i, &v) in chunk.iter().enumerate() {
                // Rejects NaN too.
                if v.partial_cmp(&threshold) != Some(Ordering::Greater) {
                    continue;
                }
                let x = block * SCREEN_BLOCK + i;
                if !is_local_max(map, width, height, x, y, v) {
                    continue;
                }
                let (px, py) = match refinement {
                    PeakRefinement::OpenPose => weighted_centroid(&at, width, height, x, y),
                    PeakRefinement::LogParabola => log_parabola(&at, width, height, x, y),
                    PeakRefinement::None => (x as f32, y as f32),
                };
                peaks.push(Peak {
                    x: px,
                    y: py,
                    score: v,
                });
            }
        }
    }
    peaks.sort_by(|a, b| b.score.total_cmp(&a.score));
    peaks.truncate(MAX_PEAKS);
    peaks
}

/// Whether `v` at (x, y) is a local maximum of its 3×3 neighbourhood: strictly greater than
/// the neighbours before it in raster order and at least as large as those after it, so that
/// of a plateau exactly one pixel (the first) is a peak.
fn is_local_max(map: &[f32], width: usize, height: usize, x: usize, y: usize, v: f32) -> bool {
    // `v` beats `n` strictly (`strict`) or at least ties it; a NaN neighbour never loses.
    let beats = |n: f32, strict: bool| match v.partial_cmp(&n) {
        Some(Ordering::Greater) => true,
        Some(Ordering::Equal) => !strict,
        _ => false,
    };
    let x0 = x.saturating_sub(1);
    let x1 = (x + 1).min(width - 1);
    // Same row first (the cheapest rejection), then the row above (all before `v` in raster
    // order: strict), then the row below (all after: ties allowed).
    let row = &map[y * width..(y + 1) * width];
    if (x > 0 && !beats(row[x - 1], true)) || (x1 > x && !beats(row[x1], false)) {
        return false;
    }
    if y > 0
        && !map[(y - 1) * width + x0..=(y - 1) * width + x1]
            .iter()
            .all(|&n| beats(n, true))
    {
        return false;
    }
    y + 1 >= height
        || map[(y + 1) * width + x0..=(y + 1) * width + x1]
            .iter()
            .all(|&n| beats(n, false))
}

fn weighted_centroid(
    at: &impl Fn(usize, usize) -> f32,
    width: usize,
    height: usize,
    x: usize,
    y: usize,
) -> (f32, f32) {
    let (mut sx, mut sy, mut sw) = (0.0f64, 0.0f64, 0.0f64);
    for ny in y.saturating_sub(3)..=(y + 3).min(height - 1) {
        for nx in x.saturating_sub(3)..=(x + 3).min(width - 1) {
            let w = at(nx, ny);
            if w > 0.0 {
                let w = w as f64;
                sx += nx as f64 * w;
                sy += ny as f64 * w;
                sw += w;
            }
        }
    }
    // The peak itself is positive, so sw > 0.
    ((sx / sw) as f32, (sy / sw) as f32)
}

fn log_parabola(
    at: &impl Fn(usize, usize) -> f32,
    width: usize,
    height: usize,
    x: usize,
    y: usize,
) -> (f32, f32) {
    // Offset of the vertex of the parabola through (−1, l), (0, c), (1, r).
    let vertex = |l: f32, c: f32, r: f32| -> f32 {
        if l <= 0.0 || r <= 0.0 {
            return 0.0;
        }
        let (l, c, r) = (l.ln(), c.ln(), r.ln());
        let denom = l - 2.0 * c + r;
        if denom >= 0.0 {
            return 0.0;
        }
        (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
    };
    let c = at(x, y);
    let dx = if x > 0 && x + 1 < width {
        vertex(at(x - 1, y), c, at(x + 1, y))
    } else {
        0.0
    };
    let dy = if y > 0 && y + 1 < height {
        vertex(at(x, y - 1), c, at(x, y + 1))
    } else {
        0.0
    };
    (x as f32 + dx, y as f32 + dy)
}

/// The (x, y) PAF maps of one pair.
struct Paf<'a> {
    x: &'a [f32],
    y: &'a [f32],
    width: usize,
    height: usize,
}

/// A selected limb: indices into the A and B peak lists and its PAF score.
#[derive(Debug, Clone, Copy)]
struct Limb {
    a: usize,
    b: usize,
    score: f32,
}

/// Number of PAF samples along a limb of extent (`dx`, `dy`) pixels (OpenPose's rule).
pub fn line_samples(dx: f32, dy: f32) -> usize {
    let m = dx.abs().max(dy.abs());
    ((5.0 * m).sqrt().round() as usize).clamp(5, 25)
}

/// The PAF line integral from `a` to `b` (step 2): `Some(mean score)` if enough samples pass.
fn limb_score(a: &Peak, b: &Peak, paf: &Paf<'_>, params: &DecodeParams) -> Option<f32> {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let norm = dx.hypot(dy);
    if norm.partial_cmp(&1e-6) != Some(Ordering::Greater) {
        return None;
    }
    let (ux, uy) = (dx / norm, dy / norm);
    let n = line_samples(dx, dy);
    let (mut sum, mut count) = (0.0f32, 0usize);
    for i in 0..n {
        let t = i as f32 / (n - 1) as f32;
        let px = ((a.x + t * dx).round().max(0.0) as usize).min(paf.width - 1);
        let py = ((a.y + t * dy).round().max(0.0) as usize).min(paf.height - 1);
        let idx = py * paf.width + px;
        let s = paf.x[idx] * ux + paf.y[idx] * uy;
        if s > params.inter_threshold {
            sum += s;
            count += 1;
        }
    }
    (count > 0 && count as f32 / n as f32 > params.inter_min_above_threshold)
        .then(|| sum / count as f32)
}

/// Steps 2–3: candidate limbs between the peaks of A and B, greedily matched one-to-one.
fn match_limbs(a: &[Peak], b: &[Peak], paf: &Paf<'_>, params: &DecodeParams) -> Vec<Limb> {
    let mut candidates = Vec::new();
    for (ia, pa) in a.iter().enumerate() {
        for (ib, pb) in b.iter().enumerate() {
            if let Some(score) = limb_score(pa, pb, paf, params) {
                candidates.push(Limb {
                    a: ia,
                    b: ib,
                    score,
                });
            }
        }
    }
    candidates.sort_by(|x, y| y.score.total_cmp(&x.score));
    let mut used_a = vec![false; a.len()];
    let mut used_b = vec![false; b.len()];
    let mut limbs = Vec::new();
    for c in candidates {
        if !used_a[c.a] && !used_b[c.b] {
            used_a[c.a] = true;
            used_b[c.b] = true;
            limbs.push(c);
            if limbs.len() == a.len().min(b.len()) {
                break;
            }
        }
    }
    limbs
}

/// A person under assembly: peak index per part, raw score, part count.
#[derive(Debug, Clone)]
struct Assembly {
    parts: [Option<usize>; BODY25_LEN],
    score: f32,
    count: usize,
}

/// Step 4 for one pair.
fn assemble(
    people: &mut Vec<Assembly>,
    (a, b): (usize, usize),
    limbs: &[Limb],
    peaks: &[Vec<Peak>],
    redundant: bool,
) {
    for limb in limbs {
        let owners: Vec<usize> = people
            .iter()
            .enumerate()
            .filter(|(_, p)| p.parts[a] == Some(limb.a) || p.parts[b] == Some(limb.b))
            .map(|(i, _)| i)
            .take(2)
            .collect();
        match owners[..] {
            [i] => extend(&mut people[i], (a, b), limb, peaks),
            [i, j] => {
                let disjoint = people[i]
                    .parts
                    .iter()
                    .zip(&people[j].parts)
                    .all(|(x, y)| x.is_none() || y.is_none());
                if disjoint {
                    let other = people.remove(j);
                    let p = &mut people[i];
                    for (dst, src) in p.parts.iter_mut().zip(other.parts) {
                        if src.is_some() {
                            *dst = src;
                        }
                    }
                    p.score += other.score + limb.score;
                    p.count += other.count;
                } else {
                    extend(&mut people[i], (a, b), limb, peaks);
                }
            }
            _ if !redundant => {
                let mut parts = [None; BODY25_LEN];
                parts[a] = Some(limb.a);
                parts[b] = Some(limb.b);
                people.push(Assembly {
                    parts,
                    score: peaks[a][limb.a].score + peaks[b][limb.b].score + limb.score,
                    count: 2,
                });
            }
            _ => {}
        }
    }
}

/// Adds the missing end of `limb` to `p` (a part already held by another peak is kept).
fn extend(p: &mut Assembly, (a, b): (usize, usize), limb: &Limb, peaks: &[Vec<Peak>]) {
    for (part, idx) in [(a, limb.a), (b, limb.b)] {
        if p.parts[part].is_none() {
            p.parts[part] = Some(idx);
            p.count += 1;
            p.score += peaks[part][idx].score + limb.score;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_index_is_a_permutation_of_the_paf_channels() {
        let mut seen = [false; 52];
        for (x, y) in MAP_INDEX {
            assert_eq!(y, x + 1);
            assert!(!seen[x] && !seen[y]);
            seen[x] = true;
            seen[y] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn line_sample_count_follows_openpose_rule() {
        assert_eq!(line_samples(0.0, 1.0), 5); // √5 ≈ 2.2 → clamped to 5
        assert_eq!(line_samples(20.0, -3.0), 10); // √100
        assert_eq!(line_samples(-45.0, 10.0), 15); // √225
        assert_eq!(line_samples(500.0, 0.0), 25); // √2500 = 50 → 25
    }

    #[test]
    fn wrong_shape_is_an_error() {
        let err = decode(&[0.0; 10], 4, 4, &DecodeParams::default()).unwrap_err();
        assert!(matches!(err, DecodeError::Shape { len: 10, .. }));
        assert!(decode(&[], 0, 0, &DecodeParams::default()).is_err());
    }

    #[test]
    fn a_plateau_gives_one_peak_and_nan_none() {
        let mut map = vec![0.0f32; 25];
        map[12] = 0.5;
        map[13] = 0.5; // two-pixel plateau: the first in raster order is the peak
        let peaks = find_peaks(&map, 5, 5, 0.05, PeakRefinement::None);
        assert_eq!(
            peaks,
            vec![Peak {
                x: 2.0,
                y: 2.0,
                score: 0.5
            }]
        );
        map[6] = f32::NAN; // a NaN neighbour disqualifies
        assert!(find_peaks(&map, 5, 5, 0.05, PeakRefinement::None).is_empty());
        map[6] = 0.0;
        map[12] = f32::NAN; // a NaN is never a peak, and its neighbour is not a max next to it
        assert!(find_peaks(&map, 5, 5, 0.05, PeakRefinement::None).is_empty());
    }
}
