//! Where the SDK's frames meet the pipeline: a bounded queue of paired frames.
//!
//! Why a queue of its own: a camera does not wait. Frames arrive on the SDK's threads at the
//! camera's rate; when the pipeline is slower, an unbounded queue would grow without end and
//! the results would fall ever further behind. So at most [`Intake::capacity`] pairs wait; a
//! new pair that finds the queue full pushes out the oldest one, which is counted and logged
//! with its frame numbers (runs of drops as one line). A playback, which can wait, blocks
//! instead ([`Policy::Block`]): nothing is lost. Colour and depth arrive as the SDK's syncer
//! matched them; a frame it delivered alone is paired with the other stream's lone frame when
//! they are within the pairing tolerance (the SDK's syncer delivers a stream's first frame
//! alone), else counted as unpaired. Motion samples wait for the next pair, as in the file
//! readers: a pair takes those up to its colour timestamp.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tracing::warn;

use crate::source::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use crate::source::pairing::{PairingStats, StreamCounts};

/// What to do with a pair when the queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// A camera: the oldest waiting pair is dropped (counted, logged).
    DropOldest,
    /// A playback or a lock-step test device: the producer waits.
    Block,
}

/// One image or motion sample from the SDK, converted.
#[derive(Debug)]
pub struct Incoming {
    /// SDK timestamp (ms).
    pub t: f64,
    /// Frame number of its stream.
    pub number: u64,
    /// When it reached the host.
    pub arrived: Instant,
    /// The data.
    pub payload: Payload,
}

/// The data of an [`Incoming`] frame.
#[derive(Debug)]
pub enum Payload {
    /// A colour image, RGB8.
    Color(RgbImage),
    /// A depth image.
    Depth(DepthImage),
    /// An accelerometer sample (m/s²).
    Accel([f32; 3]),
    /// A gyroscope sample (rad/s).
    Gyro([f32; 3]),
}

/// Counters of a live session.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LiveCounts {
    /// Pairs formed from the SDK's frames.
    pub pairs: u64,
    /// Pairs handed to the pipeline.
    pub delivered: u64,
    /// Pairs dropped because the pipeline was behind.
    pub dropped: u64,
    /// Colour frame numbers of the first dropped pairs (at most [`MAX_LISTED_DROPS`]).
    pub dropped_color_numbers: Vec<u64>,
    /// Most pairs that were ever waiting at once.
    pub max_waiting: usize,
}

/// Dropped frame numbers kept for the summary (the count goes on).
pub const MAX_LISTED_DROPS: usize = 10_000;

type Pair = (Incoming, Incoming);

#[derive(Debug, Default)]
struct State {
    queue: VecDeque<RgbdFrame>,
    lone_color: Option<Incoming>,
    lone_depth: Option<Incoming>,
    accel: VecDeque<ImuSample>,
    gyro: VecDeque<ImuSample>,
    counts: LiveCounts,
    color: StreamCounts,
    depth: StreamCounts,
    last_numbers: (Option<u64>, Option<u64>),
    last_received: (Option<u64>, Option<u64>),
    drop_run: Option<(u64, u64, u64)>,
    finished: bool,
    error: Option<String>,
    next_index: u64,
}

/// The bounded queue between the SDK's threads and the source (see the module docs).
#[derive(Debug)]
pub struct Intake {
    state: Mutex<State>,
    changed: Condvar,
    capacity: usize,
    policy: Policy,
    tolerance_ms: f64,
    calibration: Arc<Calibration>,
    /// While the producer may block: set when the consumer is gone.
    closed: std::sync::atomic::AtomicBool,
}

impl Intake {
    /// An intake of at most `capacity` waiting pairs (at least 1).
    pub fn new(
        capacity: usize,
        policy: Policy,
        tolerance_ms: f64,
        calibration: Arc<Calibration>,
    ) -> Self {
        Intake {
            state: Mutex::new(State::default()),
            changed: Condvar::new(),
            capacity: capacity.max(1),
            policy,
            tolerance_ms,
            calibration,
            closed: Default::default(),
        }
    }

    /// Most pairs waiting at once.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic on an SDK thread (caught there) must not end the session.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The frames of one SDK callback (a frameset, or a lone frame).
    pub fn push(&self, frames: Vec<Incoming>) {
        let mut color = None;
        let mut depth = None;
        let mut st = self.lock();
        for f in frames {
            match f.payload {
                Payload::Accel(xyz) => st.accel.push_back(imu(&f, xyz)),
                Payload::Gyro(xyz) => st.gyro.push_back(imu(&f, xyz)),
                Payload::Color(_) => color = Some(f),
                Payload::Depth(_) => depth = Some(f),
            }
        }
        // The SDK's pipeline repeats the other stream's latest frame in a frameset: a frame
        // seen before is not new.
        let color = color.filter(|c| st.last_received.0 != Some(c.number));
        let depth = depth.filter(|d| st.last_received.1 != Some(d.number));
        if let Some(c) = &color {
            st.last_received.0 = Some(c.number);
        }
        if let Some(d) = &depth {
            st.last_received.1 = Some(d.number);
        }
        let pair = match (color, depth) {
            (Some(c), Some(d)) if (c.t - d.t).abs() <= self.tolerance_ms => {
                st.color.received += 1;
                st.depth.received += 1;
                Some((c, d))
            }
            (Some(c), Some(d)) => {
                // Not a match: each waits alone, the older first.
                let (first, second, first_is_color) = if c.t <= d.t {
                    (c, d, true)
                } else {
                    (d, c, false)
                };
                let p = self.lone(&mut st, first, first_is_color);
                p.or_else(|| self.lone(&mut st, second, !first_is_color))
            }
            (Some(c), None) => self.lone(&mut st, c, true),
            (None, Some(d)) => self.lone(&mut st, d, false),
            (None, None) => None,
        };
        if let Some(pair) = pair {
            st = self.enqueue(st, pair);
        }
        drop(st);
        self.changed.notify_all();
    }

    /// A frame the syncer delivered alone: paired with the other stream's lone frame when
    /// close enough in time.
    fn lone(&self, st: &mut State, f: Incoming, is_color: bool) -> Option<Pair> {
        if is_color {
            st.color.received += 1;
        } else {
            st.depth.received += 1;
        }
        let other = if is_color {
            st.lone_depth.take()
        } else {
            st.lone_color.take()
        };
        match other {
            Some(o) if (o.t - f.t).abs() <= self.tolerance_ms => {
                Some(if is_color { (f, o) } else { (o, f) })
            }
            o => {
                if let Some(o) = o {
                    // Too far apart: the older one will find no partner.
                    if is_color {
                        st.depth.unpaired += 1;
                        drop(o);
                    } else {
                        st.color.unpaired += 1;
                        drop(o);
                    }
                }
                let slot = if is_color {
                    &mut st.lone_color
                } else {
                    &mut st.lone_depth
                };
                if slot.replace(f).is_some() {
                    if is_color {
                        st.color.unpaired += 1;
                    } else {
                        st.depth.unpaired += 1;
                    }
                }
                None
            }
        }
    }

    fn enqueue<'a>(&'a self, mut st: MutexGuard<'a, State>, (c, d): Pair) -> MutexGuard<'a, State> {
        let s = &mut *st;
        s.counts.pairs += 1;
        s.color.paired += 1;
        s.depth.paired += 1;
        for (last, n, counts) in [
            (s.last_numbers.0, c.number, &mut s.color),
            (s.last_numbers.1, d.number, &mut s.depth),
        ] {
            if let Some(l) = last {
                counts.dropped += n.saturating_sub(l + 1);
            }
        }
        st.last_numbers = (Some(c.number), Some(d.number));
        if self.policy == Policy::Block {
            while st.queue.len() >= self.capacity
                && !self.closed.load(std::sync::atomic::Ordering::SeqCst)
            {
                st = self
                    .changed
                    .wait_timeout(st, Duration::from_millis(100))
                    .unwrap_or_else(|p| p.into_inner())
                    .0;
            }
        }
        while st.queue.len() >= self.capacity {
            let Some(old) = st.queue.pop_front() else {
                break;
            };
            st.counts.dropped += 1;
            if st.counts.dropped_color_numbers.len() < MAX_LISTED_DROPS {
                st.counts.dropped_color_numbers.push(old.color_frame_number);
            }
            let n = old.color_frame_number;
            st.drop_run = Some(match st.drop_run {
                Some((first, _, k)) => (first, n, k + 1),
                None => (n, n, 1),
            });
        }
        if st.queue.is_empty() {
            // The pipeline caught up: the run of drops before it is over.
            log_drops(&mut st);
        }
        // A pair is a colour and a depth frame by construction (`push`, `lone`).
        let (Payload::Color(color), Payload::Depth(depth)) = (c.payload, d.payload) else {
            return st;
        };
        let drain = |q: &mut VecDeque<ImuSample>, t: f64| -> Vec<ImuSample> {
            let n = q.iter().take_while(|s| s.timestamp_ms <= t).count();
            q.drain(..n).collect()
        };
        let accel = drain(&mut st.accel, c.t);
        let gyro = drain(&mut st.gyro, c.t);
        let frame = RgbdFrame {
            index: 0,
            pixels: !(color.data.is_empty() || depth.data.is_empty()),
            color,
            depth,
            calibration: Arc::clone(&self.calibration),
            color_timestamp_ms: c.t,
            depth_timestamp_ms: d.t,
            color_frame_number: c.number,
            depth_frame_number: d.number,
            accel,
            gyro,
            arrived: Some(c.arrived.max(d.arrived)),
            lost: None,
        };
        st.queue.push_back(frame);
        st.counts.max_waiting = st.counts.max_waiting.max(st.queue.len());
        st
    }

    /// No more frames will come (end of a playback or of the test device's file).
    pub fn finish(&self) {
        let mut st = self.lock();
        st.finished = true;
        let c = st.lone_color.take().is_some();
        let d = st.lone_depth.take().is_some();
        st.color.unpaired += u64::from(c);
        st.depth.unpaired += u64::from(d);
        drop(st);
        self.changed.notify_all();
    }

    /// The stream failed: the consumer gets `what` after the frames before it.
    pub fn fail(&self, what: String) {
        let mut st = self.lock();
        st.error.get_or_insert(what);
        drop(st);
        self.changed.notify_all();
    }

    /// The consumer is gone: a blocked producer goes on (and drops).
    pub fn close(&self) {
        self.closed.store(true, std::sync::atomic::Ordering::SeqCst);
        self.changed.notify_all();
    }

    /// The next pair, waiting at most `timeout` (see [`Next`]).
    pub fn pop(&self, timeout: Duration) -> Next {
        let deadline = Instant::now() + timeout;
        let mut st = self.lock();
        loop {
            if let Some(mut f) = st.queue.pop_front() {
                f.index = st.next_index;
                st.next_index += 1;
                st.counts.delivered += 1;
                if st.queue.is_empty() {
                    log_drops(&mut st);
                }
                drop(st);
                self.changed.notify_all();
                return Next::Frame(Box::new(f));
            }
            if let Some(e) = st.error.take() {
                st.finished = true;
                return Next::Failed(e);
            }
            if st.finished {
                log_drops(&mut st);
                return Next::End;
            }
            let now = Instant::now();
            if now >= deadline {
                return Next::Timeout;
            }
            st = self
                .changed
                .wait_timeout(st, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// Pairs handed to the consumer so far.
    pub fn delivered(&self) -> u64 {
        self.lock().counts.delivered
    }

    /// Pairs delivered or dropped so far.
    pub fn accounted(&self) -> u64 {
        let st = self.lock();
        st.counts.delivered + st.counts.dropped
    }

    /// The live counters so far.
    pub fn counts(&self) -> LiveCounts {
        self.lock().counts.clone()
    }

    /// Pairing counters in the file readers' terms (drops = gaps in the frame numbers).
    pub fn stats(&self) -> PairingStats {
        let st = self.lock();
        PairingStats {
            color: st.color,
            depth: st.depth,
            tolerance_ms: self.tolerance_ms,
            backpressure_dropped: st.counts.dropped,
        }
    }
}

/// What [`Intake::pop`] found.
#[derive(Debug)]
pub enum Next {
    /// A pair.
    Frame(Box<RgbdFrame>),
    /// No more frames.
    End,
    /// The stream failed.
    Failed(String),
    /// Nothing within the timeout.
    Timeout,
}

fn imu(f: &Incoming, xyz: [f32; 3]) -> ImuSample {
    ImuSample {
        timestamp_ms: f.t,
        frame_number: f.number,
        xyz,
    }
}

fn log_drops(st: &mut State) {
    if let Some((first, last, n)) = st.drop_run.take() {
        warn!(
            first_color_frame = first,
            last_color_frame = last,
            dropped = n,
            dropped_total = st.counts.dropped,
            "live: the pipeline fell behind the camera; pairs dropped at the source"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Extrinsics, Intrinsics};

    fn calib() -> Arc<Calibration> {
        let k = Intrinsics::pinhole(2, 1, 1.0);
        Arc::new(Calibration {
            color: k,
            depth: k,
            depth_to_color: Extrinsics::identity(),
            depth_aligned_to_color: false,
        })
    }

    fn incoming(t: f64, number: u64, payload: Payload) -> Incoming {
        Incoming {
            t,
            number,
            arrived: Instant::now(),
            payload,
        }
    }

    fn color(t: f64, n: u64) -> Incoming {
        let data = vec![n as u8; 6];
        incoming(
            t,
            n,
            Payload::Color(RgbImage {
                width: 2,
                height: 1,
                data,
            }),
        )
    }

    fn depth(t: f64, n: u64) -> Incoming {
        let data = vec![n as u16; 2];
        let image = DepthImage {
            width: 2,
            height: 1,
            data,
            scale: 0.001,
        };
        incoming(t, n, Payload::Depth(image))
    }

    fn frame(next: Next) -> RgbdFrame {
        match next {
            Next::Frame(f) => *f,
            other => panic!("expected a frame, got {other:?}"),
        }
    }

    #[test]
    fn a_full_queue_drops_the_oldest_pair_and_counts_it() {
        let intake = Intake::new(2, Policy::DropOldest, 16.0, calib());
        for k in 0..5u64 {
            let t = 33.0 * k as f64;
            intake.push(vec![color(t, 10 + k), depth(t + 1.0, 100 + k)]);
        }
        let counts = intake.counts();
        assert_eq!(counts.pairs, 5);
        assert_eq!(counts.dropped, 3);
        assert_eq!(counts.dropped_color_numbers, vec![10, 11, 12]);
        assert_eq!(counts.max_waiting, 2);
        intake.finish();
        let a = frame(intake.pop(Duration::ZERO));
        let b = frame(intake.pop(Duration::ZERO));
        assert_eq!(
            (a.index, a.color_frame_number, a.depth_frame_number),
            (0, 13, 103)
        );
        assert_eq!((b.index, b.color_frame_number), (1, 14));
        assert!(matches!(intake.pop(Duration::ZERO), Next::End));
        // Every pair is either delivered or dropped.
        let c = intake.counts();
        assert_eq!(c.delivered + c.dropped, c.pairs);
        assert_eq!(intake.stats().backpressure_dropped, 3);
    }

    #[test]
    fn lone_frames_pair_within_the_tolerance_and_motion_waits_for_its_pair() {
        let intake = Intake::new(4, Policy::DropOldest, 16.0, calib());
        let accel = |t: f64, n: u64| incoming(t, n, Payload::Accel([0.0, -9.8, 0.0]));
        intake.push(vec![accel(-5.0, 1)]);
        intake.push(vec![accel(2.0, 2)]);
        intake.push(vec![depth(0.0, 7)]);
        intake.push(vec![color(1.0, 3)]);
        // A lone colour frame with no depth near it is unpaired.
        intake.push(vec![color(100.0, 4)]);
        intake.push(vec![depth(140.0, 8)]);
        intake.finish();
        let f = frame(intake.pop(Duration::ZERO));
        assert_eq!((f.color_frame_number, f.depth_frame_number), (3, 7));
        assert_eq!(
            f.accel.len(),
            1,
            "only the sample up to the colour timestamp"
        );
        assert!(matches!(intake.pop(Duration::ZERO), Next::End));
        let s = intake.stats();
        assert_eq!((s.color.paired, s.color.unpaired), (1, 1));
        assert_eq!((s.depth.paired, s.depth.unpaired), (1, 1));
    }

    #[test]
    fn repeated_frames_of_a_frameset_are_not_paired_twice() {
        // The SDK's pipeline playback: each frameset repeats the other stream's latest frame.
        let intake = Intake::new(8, Policy::DropOldest, 16.0, calib());
        for (c, d) in [(57, 102), (58, 102), (58, 103), (59, 103), (59, 104)] {
            let tc = 33.0 * (c as f64 - 58.0);
            let td = 33.0 * (d as f64 - 102.0);
            intake.push(vec![color(tc, c), depth(td, d)]);
        }
        intake.finish();
        let mut pairs = Vec::new();
        while let Next::Frame(f) = intake.pop(Duration::ZERO) {
            pairs.push((f.color_frame_number, f.depth_frame_number));
        }
        assert_eq!(pairs, vec![(58, 102), (59, 103)]);
        let s = intake.stats();
        assert_eq!((s.color.received, s.color.unpaired), (3, 1));
        assert_eq!((s.depth.received, s.depth.unpaired), (3, 1));
    }

    #[test]
    fn a_blocking_intake_loses_nothing() {
        let intake = Arc::new(Intake::new(1, Policy::Block, 16.0, calib()));
        let producer = {
            let intake = Arc::clone(&intake);
            std::thread::spawn(move || {
                for k in 0..20u64 {
                    let t = 33.0 * k as f64;
                    intake.push(vec![color(t, k), depth(t, k)]);
                }
                intake.finish();
            })
        };
        let mut numbers = Vec::new();
        loop {
            match intake.pop(Duration::from_secs(5)) {
                Next::Frame(f) => numbers.push(f.color_frame_number),
                Next::End => break,
                other => panic!("{other:?}"),
            }
        }
        producer.join().expect("producer");
        assert_eq!(numbers, (0..20).collect::<Vec<_>>());
        assert_eq!(intake.counts().dropped, 0);
    }
}
