//! From messages to frames, shared by the recording readers: colour and depth are paired by
//! timestamp, each pair gets the next frame index and the motion samples recorded up to its
//! colour timestamp, and when the input ends — cleanly or at damage — the pairs still held are
//! delivered before the damage is reported (so a truncated recording keeps every frame before
//! the cut), after which the stream is finished.
//!
//! Damage a reader reads past ([`FrameAssembly::damaged`]) costs the frames whose numbers fall
//! into it ([`LossTracker`]): they are paired as placeholders, so every frame keeps its index,
//! and come out marked [`LostFrame`].

use std::collections::VecDeque;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::damage::{DamageLocation, DamagedRange, LossTracker, LostFrame, Stream};
use super::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use super::pairing::{Pairer, PairingStats, Pending, MAX_PENDING};
use super::SourceError;

/// The frame-side state of a recording reader; its message side feeds it through
/// [`FrameAssembly::push_color`], [`FrameAssembly::push_depth`], [`FrameAssembly::accel`],
/// [`FrameAssembly::gyro`] and [`FrameAssembly::damaged`].
#[derive(Debug)]
pub(crate) struct FrameAssembly {
    /// Colour and depth images waiting for their partner.
    pairer: Pairer<RgbImage, DepthImage>,
    /// Accelerometer samples not yet handed out with a frame.
    pub accel: VecDeque<ImuSample>,
    /// Gyroscope samples not yet handed out with a frame.
    pub gyro: VecDeque<ImuSample>,
    calibration: Arc<Calibration>,
    next_index: u64,
    pending_error: Option<SourceError>,
    finished: bool,
    /// The frames that need pixels (all when `None`).
    decode: Option<Range<u64>>,
    /// The capture (for the damage warning).
    path: PathBuf,
    /// Which frames damage cost.
    losses: LossTracker,
    /// The damage read past, in the order met.
    damage: Vec<DamagedRange>,
    /// The depth scale of the last depth image (for the placeholders of lost ones).
    depth_scale: f32,
}

/// A reader of messages that a [`FrameAssembly`] turns into frames.
pub(crate) trait MessagePump {
    /// The reader's frame-side state.
    fn assembly(&mut self) -> &mut FrameAssembly;
    /// Reads one message into the assembly: `Ok(true)` while more may follow, `Ok(false)` at
    /// the end of the input, an error at damage that ends it.
    fn pump(&mut self) -> Result<bool, SourceError>;
    /// Called once when the input has ended, before the last pairs are delivered.
    fn at_end(&mut self) {}
}

impl FrameAssembly {
    /// An empty assembly for frames of the capture at `path` that share `calibration`;
    /// `fps` are the nominal colour and depth rates (0 = unknown), for the frames damage
    /// costs.
    pub fn new(
        pairer: Pairer<RgbImage, DepthImage>,
        calibration: Arc<Calibration>,
        path: &Path,
        fps: (u32, u32),
    ) -> Self {
        FrameAssembly {
            pairer,
            accel: VecDeque::new(),
            gyro: VecDeque::new(),
            calibration,
            next_index: 0,
            pending_error: None,
            finished: false,
            decode: None,
            path: path.to_path_buf(),
            losses: LossTracker::new(fps.0, fps.1),
            damage: Vec::new(),
            depth_scale: 0.001,
        }
    }

    /// See [`super::Source::decode_only`].
    pub fn decode_only(&mut self, range: Range<u64>) {
        self.decode = Some(range);
    }

    /// Whether the image being read needs its pixels decoded. Indices are handed out in
    /// order, one image of each stream per frame, so the image goes to frame `next_index` at
    /// the earliest and, behind the images of its stream already waiting in the pairer (at
    /// most [`MAX_PENDING`], plus one a reader may hold for its metadata, plus the frames lost
    /// to damage that wait), to `next_index + LOOKAHEAD` at the latest: it is decoded when
    /// that span meets the range.
    pub fn wants_pixels(&self) -> bool {
        const LOOKAHEAD: u64 = MAX_PENDING as u64 + 2;
        let lookahead = LOOKAHEAD + self.pairer.lost_queued() as u64;
        self.decode.as_ref().is_none_or(|r| {
            self.next_index < r.end && self.next_index.saturating_add(lookahead) >= r.start
        })
    }

    /// The calibration every frame carries.
    pub fn calibration(&self) -> &Arc<Calibration> {
        &self.calibration
    }

    /// Whether the input has ended (frames may still be waiting to be delivered).
    pub fn input_ended(&self) -> bool {
        self.finished
    }

    /// Pairing counters so far.
    pub fn stats(&self) -> PairingStats {
        *self.pairer.stats()
    }

    /// The damage read past so far, with the frames it cost.
    pub fn damage(&self) -> &[DamagedRange] {
        &self.damage
    }

    /// Whether damage was met since the last frame of `stream`, and how many frames of it a
    /// gap to a frame at `t` (ms) holds by the nominal rate: for readers whose frame numbers
    /// are their own count of frames (ROS 2 headers have none).
    pub fn lost_by_time(&self, stream: Stream, t: f64) -> u64 {
        self.losses.lost_by_time(stream, t)
    }

    /// The reader skipped damaged data at `location`: `what` says what was wrong, `counts`
    /// how many colour and depth frames it held when the container says so (a bag's index).
    /// The first damage is a warning; the frames it cost come out marked lost.
    pub fn damaged(
        &mut self,
        location: DamageLocation,
        what: impl Into<String>,
        counts: [Option<u64>; 2],
    ) {
        let what = what.into();
        if self.damage.is_empty() {
            tracing::warn!(
                "{}: damaged data at {location} ({what}): reading on past it; the frames it \
                 held are logged as lost",
                self.path.display()
            );
        } else {
            tracing::debug!(
                "{}: damaged data at {location}: {what}",
                self.path.display()
            );
        }
        self.losses.damaged(self.damage.len(), counts);
        self.damage.push(DamagedRange::new(location, what));
    }

    /// Whether damage was met since the last image of `stream`.
    pub fn pending(&self, stream: Stream) -> bool {
        self.losses.pending(stream)
    }

    /// An image of `stream` that the damage met last cost, whose frame number and time are
    /// known all the same (the SDK's `.db3` keeps them in a row of their own): a lost frame
    /// at exactly its place, after the ones the damage before it cost.
    pub fn push_lost(&mut self, stream: Stream, t: f64, frame_number: u64) {
        let Some(damage) = self.damage.len().checked_sub(1) else {
            return;
        };
        let mut lost = self.losses.frame(stream, t, frame_number);
        lost.push(super::damage::Placeholder {
            t,
            frame_number,
            damage,
        });
        let (w, h) = (self.calibration.color.width, self.calibration.color.height);
        for ph in lost {
            match stream {
                Stream::Color => self.push_lost_color(ph, w, h),
                Stream::Depth => self.push_lost_depth(ph, self.depth_scale),
            }
        }
    }

    /// Adds a colour image (after the ones damage before it cost).
    pub fn push_color(&mut self, p: Pending<RgbImage>) {
        let (w, h) = (self.calibration.color.width, self.calibration.color.height);
        for ph in self.losses.frame(Stream::Color, p.t, p.frame_number) {
            self.push_lost_color(ph, w, h);
        }
        self.pairer.push_color(p);
    }

    /// Adds a depth image (after the ones damage before it cost).
    pub fn push_depth(&mut self, p: Pending<DepthImage>) {
        let scale = p.item.scale;
        self.depth_scale = scale;
        for ph in self.losses.frame(Stream::Depth, p.t, p.frame_number) {
            self.push_lost_depth(ph, scale);
        }
        self.pairer.push_depth(p);
    }

    fn push_lost_color(&mut self, ph: super::damage::Placeholder, w: u32, h: u32) {
        self.damage[ph.damage]
            .color_frames_lost
            .add(ph.frame_number);
        self.pairer.push_color_lost(
            Pending {
                t: ph.t,
                frame_number: ph.frame_number,
                item: RgbImage::without_pixels(w, h),
            },
            ph.damage as u32,
        );
    }

    fn push_lost_depth(&mut self, ph: super::damage::Placeholder, scale: f32) {
        self.damage[ph.damage]
            .depth_frames_lost
            .add(ph.frame_number);
        let d = &self.calibration.depth;
        self.pairer.push_depth_lost(
            Pending {
                t: ph.t,
                frame_number: ph.frame_number,
                item: DepthImage::without_pixels(d.width, d.height, scale),
            },
            ph.damage as u32,
        );
    }

    /// The input ended: the frames that damage after the last frame of each stream cost.
    fn finish_losses(&mut self) {
        let (tc, td) = (
            self.losses.last_time(Stream::Color),
            self.losses.last_time(Stream::Depth),
        );
        let (w, h) = (self.calibration.color.width, self.calibration.color.height);
        for ph in self.losses.finish(Stream::Color, td) {
            self.push_lost_color(ph, w, h);
        }
        let scale = self.depth_scale;
        for ph in self.losses.finish(Stream::Depth, tc) {
            self.push_lost_depth(ph, scale);
        }
    }

    fn pop(&mut self) -> Option<RgbdFrame> {
        let p = self.pairer.pop_tagged()?;
        let lost = match (p.color_lost, p.depth_lost) {
            (None, None) => None,
            (c, d) => Some((c, d)),
        };
        let (mut c, mut d) = (p.color, p.depth);
        if lost.is_some() {
            // The image read beside a lost one goes with it.
            c.item = RgbImage::without_pixels(c.item.width, c.item.height);
            d.item = DepthImage::without_pixels(d.item.width, d.item.height, d.item.scale);
        }
        let mut frame = RgbdFrame::from_pair(
            self.next_index,
            c,
            d,
            &self.calibration,
            &mut self.accel,
            &mut self.gyro,
        );
        if let Some((c, d)) = lost {
            for tag in [c, d].into_iter().flatten() {
                self.damage[tag as usize].frames_lost.add(self.next_index);
            }
            let first = c.into_iter().chain(d).min().unwrap_or(0) as usize;
            frame.lost = Some(LostFrame {
                color: c.is_some(),
                depth: d.is_some(),
                location: self.damage[first].location,
            });
        }
        self.next_index += 1;
        Some(frame)
    }
}

/// The next frame of `reader`: a waiting pair, else messages pumped until one pairs. After the
/// input ends: the remaining pairs, then the damage (if any), then `Ok(None)`.
pub(crate) fn next_frame(reader: &mut impl MessagePump) -> Result<Option<RgbdFrame>, SourceError> {
    loop {
        let assembly = reader.assembly();
        if let Some(frame) = assembly.pop() {
            return Ok(Some(frame));
        }
        if assembly.finished {
            return assembly.pending_error.take().map_or(Ok(None), Err);
        }
        let damage = match reader.pump() {
            Ok(true) => continue,
            Ok(false) => None,
            Err(e) => Some(e),
        };
        reader.at_end();
        let assembly = reader.assembly();
        assembly.finish_losses();
        assembly.finished = true;
        assembly.pending_error = damage;
        assembly.pairer.finish();
    }
}
