//! Pairing colour and depth frames by timestamp.
//!
//! A colour frame and a depth frame are paired when each is the other's nearest neighbour in
//! time and they are within half a frame period (of the slower stream). The pairer keeps one
//! frame of look-ahead per stream, so it can decide without buffering the capture; a frame that
//! cannot pair is counted as unpaired and dropped — never reused for a second pair. Gaps in a
//! stream's frame numbers are counted as dropped frames. Input must be in time order per stream;
//! a frame whose timestamp does not increase is counted and discarded.

use std::collections::VecDeque;

use serde::Serialize;

/// Per-stream counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StreamCounts {
    /// Frames received.
    pub received: u64,
    /// Frames used in a pair.
    pub paired: u64,
    /// Frames that found no partner within the tolerance.
    pub unpaired: u64,
    /// Frames missing according to gaps in the frame numbers.
    pub dropped: u64,
    /// Frames discarded because their timestamp did not increase.
    pub out_of_order: u64,
    /// Frames that were in damaged data (see [`super::damage`]); not counted as received.
    #[serde(skip_serializing_if = "is_zero")]
    pub lost: u64,
}

/// Pairing statistics for a capture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PairingStats {
    /// Colour stream counters.
    pub color: StreamCounts,
    /// Depth stream counters.
    pub depth: StreamCounts,
    /// Pairing tolerance in ms (half the slower stream's frame period).
    pub tolerance_ms: f64,
    /// Live sources: pairs dropped at the source because the pipeline was behind.
    #[serde(skip_serializing_if = "is_zero")]
    pub backpressure_dropped: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// A frame waiting to be paired.
#[derive(Debug)]
pub struct Pending<T> {
    /// Timestamp in ms.
    pub t: f64,
    /// Frame number.
    pub frame_number: u64,
    /// Payload.
    pub item: T,
}

/// Most frames held per stream before the oldest is given up as unpaired (a stream that stops
/// must not make the other one accumulate).
pub(crate) const MAX_PENDING: usize = 16;

/// A frame in the pairer's queue: `lost` is the tag of a frame that was in damaged data (a
/// placeholder with no image, see [`Pairer::push_color_lost`]).
#[derive(Debug)]
struct Queued<T> {
    p: Pending<T>,
    lost: Option<u32>,
}

/// A decided pair with the tags of its frames that were lost (see [`Pairer::pop_tagged`]).
#[derive(Debug)]
pub struct TaggedPair<C, D> {
    /// The colour frame.
    pub color: Pending<C>,
    /// Its tag, when it was lost.
    pub color_lost: Option<u32>,
    /// The depth frame.
    pub depth: Pending<D>,
    /// Its tag, when it was lost.
    pub depth_lost: Option<u32>,
}

/// Incremental colour/depth pairer (see the module docs).
#[derive(Debug)]
pub struct Pairer<C, D> {
    color: VecDeque<Queued<C>>,
    depth: VecDeque<Queued<D>>,
    /// Lost frames in each queue (they do not count towards [`MAX_PENDING`]).
    lost_queued: [usize; 2],
    last_color: Option<(f64, u64)>,
    last_depth: Option<(f64, u64)>,
    finished: bool,
    stats: PairingStats,
}

/// Queues a frame (`lost`: a lost frame's tag); returns whether it was queued.
fn push_checked<T>(
    q: &mut VecDeque<Queued<T>>,
    last: &mut Option<(f64, u64)>,
    counts: &mut StreamCounts,
    p: Pending<T>,
    lost: Option<u32>,
) -> bool {
    if lost.is_some() {
        // A lost frame lies between the frames around the damage: out of order only when
        // the timestamps around it were.
        if last.is_some_and(|(t, _)| p.t <= t) {
            return false;
        }
        counts.lost += 1;
    } else {
        counts.received += 1;
        if let Some((t, n)) = *last {
            if p.t <= t {
                counts.out_of_order += 1;
                return false;
            }
            if p.frame_number > n + 1 {
                counts.dropped += p.frame_number - n - 1;
            }
        }
    }
    *last = Some((p.t, p.frame_number));
    q.push_back(Queued { p, lost });
    true
}

/// Takes the oldest frame of a queue, counting it unpaired unless it was lost.
fn drop_front<T>(q: &mut VecDeque<Queued<T>>, lost_queued: &mut usize, counts: &mut StreamCounts) {
    if let Some(f) = q.pop_front() {
        match f.lost {
            Some(_) => *lost_queued -= 1,
            None => counts.unpaired += 1,
        }
    }
}

impl<C, D> Pairer<C, D> {
    /// A pairer with the given tolerance (ms).
    pub fn new(tolerance_ms: f64) -> Self {
        Self {
            color: VecDeque::new(),
            depth: VecDeque::new(),
            lost_queued: [0, 0],
            last_color: None,
            last_depth: None,
            finished: false,
            stats: PairingStats {
                tolerance_ms,
                ..PairingStats::default()
            },
        }
    }

    /// Tolerance for two streams of the given nominal rates: half the longer period.
    pub fn tolerance_for_fps(color_fps: u32, depth_fps: u32) -> f64 {
        let period = |fps: u32| {
            if fps == 0 {
                1000.0 / 30.0
            } else {
                1000.0 / f64::from(fps)
            }
        };
        0.5 * period(color_fps).max(period(depth_fps))
    }

    /// Adds a colour frame.
    pub fn push_color(&mut self, p: Pending<C>) {
        push_checked(
            &mut self.color,
            &mut self.last_color,
            &mut self.stats.color,
            p,
            None,
        );
    }

    /// Adds a depth frame.
    pub fn push_depth(&mut self, p: Pending<D>) {
        push_checked(
            &mut self.depth,
            &mut self.last_depth,
            &mut self.stats.depth,
            p,
            None,
        );
    }

    /// Adds a colour frame that was in damaged data (its number and estimated time, an
    /// empty image), tagged `tag`: it pairs like any frame, so that the frame it belonged to
    /// keeps its place, and [`Pairer::pop_tagged`] says it was lost. Counted as lost, not as
    /// received, paired or unpaired.
    pub fn push_color_lost(&mut self, p: Pending<C>, tag: u32) {
        if push_checked(
            &mut self.color,
            &mut self.last_color,
            &mut self.stats.color,
            p,
            Some(tag),
        ) {
            self.lost_queued[0] += 1;
        }
    }

    /// Adds a depth frame that was in damaged data (see [`Pairer::push_color_lost`]).
    pub fn push_depth_lost(&mut self, p: Pending<D>, tag: u32) {
        if push_checked(
            &mut self.depth,
            &mut self.last_depth,
            &mut self.stats.depth,
            p,
            Some(tag),
        ) {
            self.lost_queued[1] += 1;
        }
    }

    /// Declares that no more frames will come; pending frames are then decided.
    pub fn finish(&mut self) {
        self.finished = true;
    }

    /// Lost frames waiting in the longer of the two queues.
    pub fn lost_queued(&self) -> usize {
        self.lost_queued[0].max(self.lost_queued[1])
    }

    /// Statistics so far.
    pub fn stats(&self) -> &PairingStats {
        &self.stats
    }

    /// The next decided pair, if any.
    pub fn pop(&mut self) -> Option<(Pending<C>, Pending<D>)> {
        self.pop_tagged().map(|p| (p.color, p.depth))
    }

    /// The next decided pair with the tags of its lost frames, if any.
    pub fn pop_tagged(&mut self) -> Option<TaggedPair<C, D>> {
        let tol = self.stats.tolerance_ms;
        let [lost_c, lost_d] = &mut self.lost_queued;
        loop {
            while self.color.len() - *lost_c > MAX_PENDING {
                drop_front(&mut self.color, lost_c, &mut self.stats.color);
            }
            while self.depth.len() - *lost_d > MAX_PENDING {
                drop_front(&mut self.depth, lost_d, &mut self.stats.depth);
            }
            let (Some(c), Some(d)) = (self.color.front(), self.depth.front()) else {
                if self.finished {
                    while !self.color.is_empty() {
                        drop_front(&mut self.color, lost_c, &mut self.stats.color);
                    }
                    while !self.depth.is_empty() {
                        drop_front(&mut self.depth, lost_d, &mut self.stats.depth);
                    }
                }
                return None;
            };
            let (ct, dt) = (c.p.t, d.p.t);
            if ct < dt - tol {
                drop_front(&mut self.color, lost_c, &mut self.stats.color);
                continue;
            }
            if dt < ct - tol {
                drop_front(&mut self.depth, lost_d, &mut self.stats.depth);
                continue;
            }
            let gap = (ct - dt).abs();
            // Would the next colour frame suit this depth frame better?
            match self.color.get(1) {
                Some(c2) if (c2.p.t - dt).abs() < gap => {
                    drop_front(&mut self.color, lost_c, &mut self.stats.color);
                    continue;
                }
                None if !self.finished => return None,
                _ => {}
            }
            match self.depth.get(1) {
                Some(d2) if (d2.p.t - ct).abs() < gap => {
                    drop_front(&mut self.depth, lost_d, &mut self.stats.depth);
                    continue;
                }
                None if !self.finished => return None,
                _ => {}
            }
            let (c, d) = (self.color.pop_front()?, self.depth.pop_front()?);
            match c.lost {
                Some(_) => *lost_c -= 1,
                None => self.stats.color.paired += 1,
            }
            match d.lost {
                Some(_) => *lost_d -= 1,
                None => self.stats.depth.paired += 1,
            }
            return Some(TaggedPair {
                color: c.p,
                color_lost: c.lost,
                depth: d.p,
                depth_lost: d.lost,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(t: f64, n: u64) -> Pending<u64> {
        Pending {
            t,
            frame_number: n,
            item: n,
        }
    }

    fn run(colors: &[(f64, u64)], depths: &[(f64, u64)]) -> (Vec<(u64, u64)>, PairingStats) {
        let mut pr = Pairer::new(Pairer::<u64, u64>::tolerance_for_fps(30, 30));
        let mut out = Vec::new();
        // Interleave by time as a recording would.
        let mut ev: Vec<(f64, bool, u64)> = colors.iter().map(|&(t, n)| (t, true, n)).collect();
        ev.extend(depths.iter().map(|&(t, n)| (t, false, n)));
        ev.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (t, is_c, n) in ev {
            if is_c {
                pr.push_color(p(t, n));
            } else {
                pr.push_depth(p(t, n));
            }
            while let Some((c, d)) = pr.pop() {
                out.push((c.item, d.item));
            }
        }
        pr.finish();
        while let Some((c, d)) = pr.pop() {
            out.push((c.item, d.item));
        }
        (out, *pr.stats())
    }

    #[test]
    fn pairs_synchronous_streams() {
        let c: Vec<_> = (0..10).map(|i| (i as f64 * 33.3, 57 + i)).collect();
        let d: Vec<_> = (0..10).map(|i| (i as f64 * 33.3 + 1.0, 101 + i)).collect();
        let (pairs, st) = run(&c, &d);
        assert_eq!(pairs.len(), 10);
        assert!(pairs
            .iter()
            .enumerate()
            .all(|(i, &(a, b))| a == 57 + i as u64 && b == 101 + i as u64));
        assert_eq!(
            (st.color.unpaired, st.depth.unpaired, st.color.dropped),
            (0, 0, 0)
        );
    }

    #[test]
    fn dropped_frame_is_counted_not_reused() {
        let c: Vec<_> = (0..10)
            .filter(|&i| i != 4)
            .map(|i| (i as f64 * 33.3, i))
            .collect();
        let d: Vec<_> = (0..10).map(|i| (i as f64 * 33.3 + 2.0, 100 + i)).collect();
        let (pairs, st) = run(&c, &d);
        assert_eq!(pairs.len(), 9);
        assert!(!pairs.iter().any(|&(_, dn)| dn == 104), "{pairs:?}");
        assert_eq!(st.color.dropped, 1);
        assert_eq!(st.depth.unpaired, 1);
        let mut seen = std::collections::HashSet::new();
        assert!(pairs.iter().all(|&(c, _)| seen.insert(c)), "colour reused");
    }

    #[test]
    fn far_apart_streams_do_not_pair() {
        let c: Vec<_> = (0..5).map(|i| (i as f64 * 33.3, i)).collect();
        // The depth stream starts after the colour stream ended.
        let d: Vec<_> = (0..5).map(|i| (i as f64 * 33.3 + 500.0, i)).collect();
        let (pairs, st) = run(&c, &d);
        assert!(pairs.is_empty(), "{pairs:?}");
        assert_eq!(st.color.unpaired, 5);
        assert_eq!(st.depth.unpaired, 5);
    }

    #[test]
    fn double_rate_depth_pairs_nearest() {
        let c: Vec<_> = (0..5).map(|i| (i as f64 * 33.3, i)).collect();
        let d: Vec<_> = (0..10).map(|i| (i as f64 * 16.65 + 1.0, i)).collect();
        let (pairs, st) = run(&c, &d);
        assert_eq!(pairs, vec![(0, 0), (1, 2), (2, 4), (3, 6), (4, 8)]);
        assert_eq!(st.depth.unpaired, 5);
    }
}
