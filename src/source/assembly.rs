//! From messages to frames, shared by the recording readers: colour and depth are paired by
//! timestamp, each pair gets the next frame index and the motion samples recorded up to its
//! colour timestamp, and when the input ends — cleanly or at damage — the pairs still held are
//! delivered before the damage is reported (so a truncated recording keeps every frame before
//! the cut), after which the stream is finished.

use std::collections::VecDeque;
use std::ops::Range;
use std::sync::Arc;

use super::frame::{Calibration, DepthImage, ImuSample, RgbImage, RgbdFrame};
use super::pairing::{Pairer, PairingStats, MAX_PENDING};
use super::SourceError;

/// The frame-side state of a recording reader; its message side feeds it through
/// [`FrameAssembly::pairer`], [`FrameAssembly::accel`] and [`FrameAssembly::gyro`].
#[derive(Debug)]
pub(crate) struct FrameAssembly {
    /// Colour and depth images waiting for their partner.
    pub pairer: Pairer<RgbImage, DepthImage>,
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
    /// An empty assembly for frames that share `calibration`.
    pub fn new(pairer: Pairer<RgbImage, DepthImage>, calibration: Arc<Calibration>) -> Self {
        FrameAssembly {
            pairer,
            accel: VecDeque::new(),
            gyro: VecDeque::new(),
            calibration,
            next_index: 0,
            pending_error: None,
            finished: false,
            decode: None,
        }
    }

    /// See [`super::Source::decode_only`].
    pub fn decode_only(&mut self, range: Range<u64>) {
        self.decode = Some(range);
    }

    /// Whether the image being read needs its pixels decoded. Indices are handed out in
    /// order, one image of each stream per frame, so the image goes to frame `next_index` at
    /// the earliest and, behind the images of its stream already waiting in the pairer (at
    /// most [`MAX_PENDING`], plus one a reader may hold for its metadata), to
    /// `next_index + LOOKAHEAD` at the latest: it is decoded when that span meets the range.
    pub fn wants_pixels(&self) -> bool {
        const LOOKAHEAD: u64 = MAX_PENDING as u64 + 2;
        self.decode.as_ref().is_none_or(|r| {
            self.next_index < r.end && self.next_index.saturating_add(LOOKAHEAD) >= r.start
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

    fn pop(&mut self) -> Option<RgbdFrame> {
        let (c, d) = self.pairer.pop()?;
        let frame = RgbdFrame::from_pair(
            self.next_index,
            c,
            d,
            &self.calibration,
            &mut self.accel,
            &mut self.gyro,
        );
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
        assembly.finished = true;
        assembly.pending_error = damage;
        assembly.pairer.finish();
    }
}
