//! Damage a reader read past: where it was, what was wrong, and which frames it cost.
//!
//! A reader that meets a record, chunk or row it cannot decode skips it, resynchronises at the
//! next valid one and reports a [`DamagedRange`]. Which frames the damaged part held follows
//! from the frame numbers: the frames of a stream whose numbers fall between the last frame
//! read before the damage and the first one read after it ([`LossTracker`]). They are handed
//! on as frames marked lost ([`LostFrame`]), so that every frame of the recording keeps its
//! index and each lost one is logged as such.

use std::fmt;

use serde::Serialize;

/// Where a damaged part of a capture lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "unit", rename_all = "snake_case")]
pub enum DamageLocation {
    /// Bytes `[start, end)` of the file: from the first byte that could not be read to where
    /// reading resumed.
    Bytes {
        /// First damaged byte (the start of the record that failed).
        start: u64,
        /// Where reading resumed (the next valid record, or the end of the file).
        end: u64,
    },
    /// Rows of a rosbag2 database's `messages` table, by `id`, inclusive: the rows SQLite's
    /// recovery did not find, or a row that did not decode. `first > last` for damage that
    /// cost no row (of an index, say, which the recovery rebuilt).
    Rows {
        /// First row id that could not be read.
        first: i64,
        /// Last row id that could not be read.
        last: i64,
    },
}

impl fmt::Display for DamageLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DamageLocation::Bytes { start, end } => write!(f, "bytes {start}..{end}"),
            DamageLocation::Rows { first, last } if first > last => {
                f.write_str("pages of the database that held no row")
            }
            DamageLocation::Rows { first, last } if first == last => write!(f, "row id {first}"),
            DamageLocation::Rows {
                first,
                last: i64::MAX,
            } => write!(f, "row ids from {first}"),
            DamageLocation::Rows { first, last } => write!(f, "row ids {first}..={last}"),
        }
    }
}

/// Inclusive ranges of numbers (`[first, last]`), kept sorted and merged.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct NumberRanges(Vec<[u64; 2]>);

impl NumberRanges {
    /// Adds one number.
    pub fn add(&mut self, n: u64) {
        let r = &mut self.0;
        let at = r.partition_point(|s| s[1] < n);
        if at < r.len() && r[at][0] <= n {
            return; // already there
        }
        let joins_prev = at > 0 && r[at - 1][1] + 1 == n;
        let joins_next = at < r.len() && n + 1 == r[at][0];
        match (joins_prev, joins_next) {
            (true, true) => {
                r[at - 1][1] = r[at][1];
                r.remove(at);
            }
            (true, false) => r[at - 1][1] = n,
            (false, true) => r[at][0] = n,
            (false, false) => r.insert(at, [n, n]),
        }
    }

    /// How many numbers.
    pub fn count(&self) -> u64 {
        self.0.iter().map(|s| s[1] - s[0] + 1).sum()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The ranges, `[first, last]`, ascending.
    pub fn ranges(&self) -> &[[u64; 2]] {
        &self.0
    }

    /// Whether `n` is one of them.
    pub fn contains(&self, n: u64) -> bool {
        let at = self.0.partition_point(|s| s[1] < n);
        at < self.0.len() && self.0[at][0] <= n
    }
}

impl fmt::Display for NumberRanges {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, [a, b]) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            if a == b {
                write!(f, "{a}")?;
            } else {
                write!(f, "{a}-{b}")?;
            }
        }
        Ok(())
    }
}

/// A damaged part of a capture that a reader skipped, and the frames it cost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DamagedRange {
    /// Where it lies.
    #[serde(flatten)]
    pub location: DamageLocation,
    /// What was wrong.
    pub what: String,
    /// Colour frame numbers it held.
    pub color_frames_lost: NumberRanges,
    /// Depth frame numbers it held.
    pub depth_frames_lost: NumberRanges,
    /// Indices of the output frames lost with it (a frame is lost when its colour or its
    /// depth image was).
    pub frames_lost: NumberRanges,
}

impl DamagedRange {
    /// A damaged part whose frames are not known yet.
    pub fn new(location: DamageLocation, what: impl Into<String>) -> Self {
        DamagedRange {
            location,
            what: what.into(),
            color_frames_lost: NumberRanges::default(),
            depth_frames_lost: NumberRanges::default(),
            frames_lost: NumberRanges::default(),
        }
    }
}

impl fmt::Display for DamagedRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.location, self.what)?;
        let lost = [
            ("frames", &self.frames_lost),
            ("colour frame numbers", &self.color_frames_lost),
            ("depth frame numbers", &self.depth_frames_lost),
        ];
        if lost.iter().all(|(_, r)| r.is_empty()) {
            return f.write_str("; no frame lost");
        }
        for (name, r) in lost {
            if !r.is_empty() {
                write!(f, "; lost {name} {r}")?;
            }
        }
        Ok(())
    }
}

/// Why a frame handed on by a reader has no images: it was in damaged data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LostFrame {
    /// The colour image was in the damaged part (otherwise it was read, but not its depth).
    pub color: bool,
    /// The depth image was in the damaged part.
    pub depth: bool,
    /// The damaged part (the first one, when the frame's images were in two).
    pub location: DamageLocation,
}

/// An image stream whose frame numbers are followed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The colour stream.
    Color,
    /// The depth stream.
    Depth,
}

/// A frame the damage cost: its estimated timestamp (ms), its frame number and the index of
/// the damaged part in the reader's list.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placeholder {
    /// Timestamp (ms), interpolated between the frames around the gap.
    pub t: f64,
    /// Frame number.
    pub frame_number: u64,
    /// Index of the [`DamagedRange`] in the reader's list.
    pub damage: usize,
}

/// Most frames one gap may cost: beyond it the frame numbers are not believed (they are
/// implausible anyway, a damaged number being far likelier than so long a gap).
pub const MAX_LOST_PER_GAP: u64 = 100_000;

#[derive(Debug, Clone, Default)]
struct Track {
    /// `(timestamp ms, frame number)` of the last frame.
    last: Option<(f64, u64)>,
    /// Damage met since the last frame: its index, and how many frames of this stream it
    /// held when the container says so.
    pending: Option<(usize, Option<u64>)>,
    /// Nominal frame period (ms); 0 when unknown.
    period_ms: f64,
}

/// Follows the frame numbers of the colour and depth streams around damage and names the
/// frames that fell into it (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct LossTracker {
    tracks: [Track; 2],
}

/// The `lost` frames after the frame `(t0, n0)`, `step` ms apart (at most
/// [`MAX_LOST_PER_GAP`]), charged to damage number `damage`.
fn following((t0, n0): (f64, u64), step: f64, lost: u64, damage: usize) -> Vec<Placeholder> {
    (1..=lost.min(MAX_LOST_PER_GAP))
        .map(|k| Placeholder {
            t: t0 + k as f64 * step,
            frame_number: n0 + k,
            damage,
        })
        .collect()
}

fn period(fps: u32) -> f64 {
    if fps == 0 {
        0.0
    } else {
        1000.0 / f64::from(fps)
    }
}

impl LossTracker {
    /// A tracker for streams of the given nominal rates (0 = unknown).
    pub fn new(color_fps: u32, depth_fps: u32) -> Self {
        let track = |fps| Track {
            period_ms: period(fps),
            ..Track::default()
        };
        LossTracker {
            tracks: [track(color_fps), track(depth_fps)],
        }
    }

    /// Damage number `damage` was met; `counts` are the colour and depth frames it held, when
    /// the container knows (a bag's index). A damage met while another is still pending joins
    /// it (the gap is one).
    pub fn damaged(&mut self, damage: usize, counts: [Option<u64>; 2]) {
        for (t, c) in self.tracks.iter_mut().zip(counts) {
            t.pending = match t.pending {
                None => Some((damage, c)),
                Some((d, old)) => Some((
                    d,
                    match (old, c) {
                        (Some(a), Some(b)) => Some(a + b),
                        (a, b) => a.or(b),
                    },
                )),
            };
        }
    }

    /// Whether damage was met since the last frame of `stream`.
    pub fn pending(&self, stream: Stream) -> bool {
        self.tracks[stream as usize].pending.is_some()
    }

    /// How many frames of `stream` a gap from its last frame to a frame at `t` (ms) holds by
    /// the nominal period, when damage is pending for it (0 otherwise): for streams without
    /// frame numbers of their own, whose readers count frames.
    pub fn lost_by_time(&self, stream: Stream, t: f64) -> u64 {
        let tr = &self.tracks[stream as usize];
        match (tr.pending, tr.last) {
            (Some(_), Some((t0, _))) if tr.period_ms > 0.0 && t > t0 => {
                let n = ((t - t0) / tr.period_ms).round() - 1.0;
                (n.max(0.0) as u64).min(MAX_LOST_PER_GAP)
            }
            (Some((_, Some(count))), None) => count.min(MAX_LOST_PER_GAP),
            _ => 0,
        }
    }

    /// A frame of `stream` at `t` (ms) with `frame_number` was read: the frames the damage
    /// before it cost, in order (none without damage).
    pub fn frame(&mut self, stream: Stream, t: f64, frame_number: u64) -> Vec<Placeholder> {
        let tr = &mut self.tracks[stream as usize];
        let pending = tr.pending.take();
        let last = tr.last.replace((t, frame_number));
        let Some((damage, count)) = pending else {
            return Vec::new();
        };
        match last {
            Some((t0, n0)) => {
                if frame_number <= n0 || t <= t0 {
                    return Vec::new(); // numbers or times out of order: nothing to tell
                }
                let mut lost = frame_number - n0 - 1;
                if tr.period_ms > 0.0 {
                    // A damaged number is likelier than a gap much longer than the time says.
                    let by_time = ((t - t0) / tr.period_ms).round().max(0.0) as u64;
                    lost = lost.min(by_time + 1);
                }
                let step = (t - t0) / (frame_number - n0) as f64;
                following((t0, n0), step, lost, damage)
            }
            None => {
                // Damage before the stream's first frame: only the container can tell.
                let lost = count.unwrap_or(0).min(frame_number).min(MAX_LOST_PER_GAP);
                let step = if tr.period_ms > 0.0 {
                    tr.period_ms
                } else {
                    1000.0 / 30.0
                };
                (1..=lost)
                    .rev()
                    .map(|k| Placeholder {
                        t: t - k as f64 * step,
                        frame_number: frame_number - k,
                        damage,
                    })
                    .collect()
            }
        }
    }

    /// The input ended: the frames of `stream` that damage after its last frame cost — as
    /// many as the container says, else as many as fit before `until` (ms, the last frame of
    /// the other stream).
    pub fn finish(&mut self, stream: Stream, until: Option<f64>) -> Vec<Placeholder> {
        let tr = &mut self.tracks[stream as usize];
        let (Some((damage, count)), Some((t0, n0))) = (tr.pending.take(), tr.last) else {
            return Vec::new();
        };
        let step = tr.period_ms;
        if step <= 0.0 {
            return Vec::new();
        }
        let lost = match (count, until) {
            (Some(c), _) => c,
            (None, Some(u)) if u > t0 => ((u - t0) / step).round().max(0.0) as u64,
            _ => 0,
        };
        following((t0, n0), step, lost, damage)
    }

    /// Timestamp (ms) of the last frame of `stream`.
    pub fn last_time(&self, stream: Stream) -> Option<f64> {
        self.tracks[stream as usize].last.map(|(t, _)| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_ranges_merge() {
        let mut r = NumberRanges::default();
        for n in [5, 7, 6, 1, 9, 2, 6] {
            r.add(n);
        }
        assert_eq!(r.ranges(), &[[1, 2], [5, 7], [9, 9]]);
        assert_eq!(r.count(), 6);
        assert_eq!(r.to_string(), "1-2, 5-7, 9");
        assert!(r.contains(6) && !r.contains(8));
    }

    #[test]
    fn a_gap_after_damage_is_lost_and_interpolated() {
        let mut t = LossTracker::new(30, 30);
        assert!(t.frame(Stream::Color, 0.0, 10).is_empty());
        assert!(t.frame(Stream::Color, 33.0, 11).is_empty());
        // A gap without damage is a drop, not a loss.
        assert!(t.frame(Stream::Color, 99.0, 13).is_empty());
        t.damaged(4, [None, None]);
        let lost = t.frame(Stream::Color, 231.0, 17);
        let numbers: Vec<u64> = lost.iter().map(|p| p.frame_number).collect();
        assert_eq!(numbers, vec![14, 15, 16]);
        assert!(lost.iter().all(|p| p.damage == 4));
        assert_eq!(lost[0].t, 132.0);
        // The depth stream had damage pending too, but no gap.
        assert!(t.frame(Stream::Depth, 0.0, 3).is_empty()); // first frame: nothing known
        assert!(!t.pending(Stream::Depth));
    }

    #[test]
    fn an_implausible_number_is_bounded_by_the_time() {
        let mut t = LossTracker::new(30, 30);
        t.frame(Stream::Depth, 0.0, 100);
        t.damaged(0, [None, None]);
        let lost = t.frame(Stream::Depth, 66.0, 100 + (1 << 30));
        assert!(lost.len() <= 3, "{}", lost.len());
    }

    #[test]
    fn damage_before_the_first_frame_uses_the_containers_count() {
        let mut t = LossTracker::new(30, 30);
        t.damaged(0, [Some(2), Some(1)]);
        let c = t.frame(Stream::Color, 100.0, 7);
        assert_eq!(
            c.iter().map(|p| p.frame_number).collect::<Vec<_>>(),
            vec![5, 6]
        );
        assert!(c[0].t < c[1].t && c[1].t < 100.0);
        let d = t.frame(Stream::Depth, 100.0, 3);
        assert_eq!(d.len(), 1);
    }

    #[test]
    fn damage_at_the_end_costs_what_the_count_or_the_other_stream_says() {
        let mut t = LossTracker::new(30, 30);
        t.frame(Stream::Color, 0.0, 1);
        t.frame(Stream::Depth, 0.0, 1);
        t.frame(Stream::Depth, 1000.0 / 30.0, 2);
        t.damaged(0, [None, Some(1)]);
        let c = t.finish(Stream::Color, t.last_time(Stream::Depth));
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].frame_number, 2);
        assert_eq!(t.finish(Stream::Depth, Some(0.0)).len(), 1);
    }

    #[test]
    fn lost_by_time_counts_missing_periods() {
        let mut t = LossTracker::new(30, 0);
        t.frame(Stream::Color, 0.0, 0);
        assert_eq!(t.lost_by_time(Stream::Color, 100.0), 0);
        t.damaged(0, [None, None]);
        assert_eq!(t.lost_by_time(Stream::Color, 100.0), 2);
        assert_eq!(t.lost_by_time(Stream::Depth, 100.0), 0);
    }
}
