//! The `assess` pipeline: wires source → pose → arm (3-D) → assessment → sink, and nothing
//! else: the stages' work lives with the stages ([`crate::pose::stage`], [`crate::arm`],
//! [`crate::assess`], [`crate::sink`]).
//!
//! Threads: a reader thread decodes frames ahead of the pose model (bounded channel), the
//! caller's thread runs the pose model, a lift thread runs the arm stage and the assessment
//! behind it ([`frame::FrameStages`]), and a writer thread hands each frame to the sink
//! (bounded channel); a hash thread computes the input's SHA-256 meanwhile. Every frame that
//! the source yields gets exactly one `/frame/status` record, so frames in = frames
//! accounted for. A source error ends the run after everything before it was written; Ctrl-C
//! (see [`StopFlag`]) finishes the file.

pub mod frame;
pub mod summary;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Instant;

use serde::Serialize;
use thiserror::Error;
use tracing::warn;

use crate::arm::{ArmFit, SubjectPriors};
use crate::assess::smooth::{SessionSmoother, SmootherOptions};
use crate::assess::AssessOptions;
use crate::kinematics::Side;
use crate::pose::{Detection, OneEuroParams, PoseModel, PoseStage};
use crate::record::FrameRecord;
use crate::sink::keypoints_json::{KeypointJsonSink, Sinks};
use crate::sink::{
    ArmLengths, McapSink, McapSinkOptions, SessionEnd, SessionSink, SessionStart, SinkError,
};
use crate::source::damage::DamagedRange;
use crate::source::librealsense::LiveSpec;
use crate::source::{self, PairingStats, RgbdFrame, SourceError};
use crate::world_up::NoAccelerometer;

// The types of [`AssessConfig`]'s fields, where its users look for them.
pub use crate::assess::Lengths;
pub use crate::sink::session::{DepthImage, ImageLogging};
pub use crate::world_up::WorldUp;
pub use frame::FrameStages;
pub use summary::{ArmSummary, DirectionSummary, SessionSummary};

/// Failures that end a run (per-frame problems are recorded as statuses instead).
#[derive(Debug, Error)]
pub enum PipelineError {
    /// The capture could not be opened.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The log could not be written.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// The pose model failed on a frame.
    #[error("pose model failed")]
    Pose(#[from] crate::pose::PoseError),
    /// `--world-up accelerometer` on a capture without one.
    #[error(transparent)]
    NoAccelerometer(#[from] NoAccelerometer),
    /// A configuration value is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A pipeline thread could not be started.
    #[error("cannot start the {name} thread")]
    ThreadStart {
        /// The thread.
        name: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A pipeline thread panicked (a bug: please report it).
    #[error("the {0} thread panicked")]
    ThreadPanic(&'static str),
    /// The options or calibration could not be serialised for the log's metadata.
    #[error("cannot serialise the session metadata")]
    Metadata(#[source] serde_json::Error),
}

/// Everything `assess` needs, validated (see the CLI for the user-facing options).
#[derive(Debug, Clone, Serialize)]
pub struct AssessConfig {
    /// The capture.
    pub input: PathBuf,
    /// The MCAP log to write.
    pub output: PathBuf,
    /// Arms to assess, in this order.
    pub arms: Vec<Side>,
    /// Model, directions, displacement.
    pub assess: AssessOptions,
    /// Frames `[start, end)` by index; others are recorded as skipped.
    pub frames: Option<(u64, u64)>,
    /// World-up source.
    pub world_up: WorldUp,
    /// Image logging.
    pub images: ImageLogging,
    /// Which depth image is logged (ignored for a capture whose depth is already aligned).
    pub depth_image: DepthImage,
    /// Segment lengths for the Jacobian.
    pub lengths: Lengths,
    /// Crash-safe log (never seeks; a chunk closed every 30 frames).
    pub crash_safe: bool,
    /// Name of the pose backend (for the metadata).
    pub pose_backend: String,
    /// One Euro smoothing of the subject's 2-D keypoints; `None` = raw detections (the paper).
    pub smoothing: Option<OneEuroParams>,
    /// What the user told about the subject (segment lengths, height).
    #[serde(skip_serializing_if = "SubjectPriors::is_empty")]
    pub subject: SubjectPriors,
    /// How the arms are placed in 3-D.
    pub arm_fit: ArmFit,
    /// Frame-by-frame results (a live source needs them); otherwise the joint angles are
    /// smoothed over the recording in two passes ([`crate::assess::smooth`]).
    pub causal: bool,
    /// Also the subject's keypoints as OpenPose JSON files in this folder
    /// ([`crate::sink::keypoints_json`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub write_json: Option<PathBuf>,
    /// Read from librealsense instead of the file readers (a camera, an SDK playback of
    /// `input`, or the test device); the run is then causal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveSpec>,
}

impl AssessConfig {
    /// An offline run of the right arm of `input` into `output` with `assess`'s defaults: the
    /// directions and model of [`AssessOptions::default`], the world up found automatically,
    /// no images logged, session lengths, the dense fit with two passes, no crash-safe chunking.
    /// Callers set what differs with struct-update syntax.
    pub fn new(input: PathBuf, output: PathBuf, pose_backend: impl Into<String>) -> Self {
        AssessConfig {
            input,
            output,
            arms: vec![Side::Right],
            assess: AssessOptions::default(),
            frames: None,
            world_up: WorldUp::Auto,
            images: ImageLogging::None,
            depth_image: DepthImage::Raw,
            lengths: Lengths::Session,
            crash_safe: false,
            pose_backend: pose_backend.into(),
            smoothing: None,
            subject: SubjectPriors::default(),
            arm_fit: ArmFit::default(),
            causal: false,
            write_json: None,
            live: None,
        }
    }
}

/// Set from a signal handler to stop reading and finish the log.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// Requests a stop.
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// True once a stop was requested.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// How far a run is, after each frame the pose model has seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunProgress {
    /// Frames read so far.
    pub frames: u64,
    /// Seconds since the start.
    pub elapsed_s: f64,
    /// Share of the input read (NaN when the format cannot tell).
    pub share: f64,
    /// Live sources: from the frame's arrival to the end of its pose inference (ms).
    pub latency_ms: Option<f64>,
}

/// Frames between two flushes of the log (a killed run loses at most these).
const FLUSH_EVERY: u64 = 30;

fn spawn<T: Send + 'static>(
    name: &'static str,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<JoinHandle<T>, PipelineError> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(|source| PipelineError::ThreadStart { name, source })
}

fn join<T>(name: &'static str, h: JoinHandle<T>) -> Result<T, PipelineError> {
    h.join().map_err(|_| PipelineError::ThreadPanic(name))
}

/// Runs the whole assessment. `pose` is the backend; `stop` ends the run early but cleanly;
/// `progress` hears after every frame.
pub fn run_assess(
    config: &AssessConfig,
    pose: &mut dyn PoseModel,
    stop: &StopFlag,
    progress: &mut dyn FnMut(RunProgress),
) -> Result<SessionSummary, PipelineError> {
    if config.arms.is_empty() {
        return Err(PipelineError::Config("no arm to assess".into()));
    }
    config
        .subject
        .validate()
        .map_err(|e| PipelineError::Config(e.to_string()))?;
    let started = Instant::now();
    let mut src: Box<dyn source::Source> = match &config.live {
        Some(spec) => Box::new(spec.open()?),
        None => source::open(&config.input)?,
    };
    let calib = src.calibration().clone();
    if let Some((start, end)) = config.frames {
        // Frames outside the range are only accounted for: read, not decoded.
        src.decode_only(start..end);
    }
    // The input's SHA-256 for the log: hashed by the reader as it reads where the source can,
    // else by a thread of its own in a second pass over the file.
    let camera = matches!(config.live, Some(LiveSpec::Device { .. }));
    let hasher = if camera || src.hash_input() {
        None
    } else {
        let hash_input = config.input.clone();
        Some(spawn("hash", move || file_sha256(&hash_input))?)
    };
    // A live source keeps only its newest frames: the reader hands each on as the pose model
    // takes it instead of reading ahead, so frames wait (and are dropped) at the source.
    let read_ahead = if config.live.is_some() { 0 } else { 4 };
    let (frames, share, reader) = start_reader(src, stop.clone(), read_ahead)?;
    let sink = open_sink(config, &calib)?;
    let (out_tx, out_rx) = mpsc::sync_channel::<(RgbdFrame, FrameRecord)>(8);
    let writer = spawn("writer", move || write_all(sink, out_rx))?;
    let mut pose = PoseStage::new(pose, config.frames, config.smoothing);
    let (det_tx, det_rx) = mpsc::sync_channel::<(RgbdFrame, Detection)>(2);
    let feed = Feed {
        frames,
        share,
        started,
        stop,
    };
    let (stages, fed) = std::thread::scope(|scope| {
        let calib = &calib;
        // The arm stage and the assessment run behind the pose model, so inference never
        // waits for them.
        let lift = std::thread::Builder::new()
            .name("lift".into())
            .spawn_scoped(scope, move || lift_all(config, calib, det_rx, out_tx))
            .map_err(|source| PipelineError::ThreadStart {
                name: "lift",
                source,
            })?;
        let fed = feed.run(&mut pose, det_tx, progress);
        let stages = lift
            .join()
            .map_err(|_| PipelineError::ThreadPanic("lift"))??;
        Ok::<_, PipelineError>((stages, fed?))
    })?;
    drop(feed);
    let (stats, read_hash, damage) = join("reader", reader)?;
    let mut sink = join("writer", writer)??;
    let input_sha256 = match (read_hash, hasher) {
        (Some(Ok(h)), _) => h,
        (Some(Err(e)), _) => format!("unavailable: {e}"),
        (None, Some(thread)) => hash_or_why(thread),
        (None, None) if camera => "unavailable: a live camera".into(),
        (None, None) => "unavailable: the source stopped hashing".into(),
    };
    let end = session_end(config, &stages, fed, stop, input_sha256, damage);
    sink.finish(&end)?;
    summarize(config, stages, end, stats, started)
}

/// How the session ended, from what the stages and the pose loop saw.
fn session_end(
    config: &AssessConfig,
    stages: &FrameStages,
    fed: Fed,
    stop: &StopFlag,
    input_sha256: String,
    damage: Vec<DamagedRange>,
) -> SessionEnd {
    SessionEnd {
        arm_lengths: (0..config.arms.len())
            .map(|k| ArmLengths::of(config.arms[k], stages.arms.subject(k)))
            .collect(),
        frames_in: fed.frames_in,
        world_up_source: stages.world_up.source(),
        status_counts: stages.counts,
        interrupted: stop.is_set(),
        input_error: fed.input_error,
        input_sha256,
        damage,
    }
}

/// The log for `config`, with the session's start metadata written.
fn open_sink(
    config: &AssessConfig,
    calib: &source::Calibration,
) -> Result<Sinks<McapSink>, PipelineError> {
    let start = SessionStart {
        input: config.input.clone(),
        options_json: serde_json::to_string(config).map_err(PipelineError::Metadata)?,
        calibration_json: serde_json::to_string(calib).map_err(PipelineError::Metadata)?,
        pose_backend: config.pose_backend.clone(),
    };
    let options = McapSinkOptions {
        images: config.images,
        crash_safe: config.crash_safe,
        directions: config.assess.directions.clone(),
        mobility: config.assess.mobility.is_some(),
        wrist: config.assess.model == crate::kinematics::ArmModelKind::Arm7,
    };
    let log = McapSink::create(&config.output, options, calib, &start)?;
    let json = match &config.write_json {
        Some(dir) => Some(KeypointJsonSink::create(dir, &config.input)?),
        None => None,
    };
    Ok(Sinks::new(log, json))
}

/// The end-of-run summary from what the stages added up.
fn summarize(
    config: &AssessConfig,
    stages: FrameStages,
    end: SessionEnd,
    stats: PairingStats,
    started: Instant,
) -> Result<SessionSummary, PipelineError> {
    let seconds = started.elapsed().as_secs_f64();
    let FrameStages { arms, tallies, .. } = stages;
    let arms = tallies
        .into_iter()
        .enumerate()
        .map(|(k, t)| t.summary(arms.subject(k), &config.assess.directions))
        .collect();
    Ok(SessionSummary {
        frames_in: end.frames_in,
        status_counts: end.status_counts,
        arms,
        world_up_source: end.world_up_source,
        seconds,
        fps: end.frames_in as f64 / seconds.max(1e-9),
        input_error: end.input_error,
        interrupted: end.interrupted,
        source_stats: serde_json::to_value(stats).map_err(PipelineError::Metadata)?,
        damage: end.damage,
    })
}

/// The frames from the reader, and what the progress line needs.
struct Feed<'s> {
    frames: FrameReceiver,
    share: Arc<AtomicU64>,
    started: Instant,
    stop: &'s StopFlag,
}

/// What the pose loop saw.
struct Fed {
    frames_in: u64,
    input_error: Option<String>,
}

impl Feed<'_> {
    /// Runs the pose stage on every frame, in order, and hands the detections to the lift
    /// thread, until the input ends, fails, or a stop is requested.
    fn run(
        &self,
        pose: &mut PoseStage,
        detections: mpsc::SyncSender<(RgbdFrame, Detection)>,
        progress: &mut dyn FnMut(RunProgress),
    ) -> Result<Fed, PipelineError> {
        let mut fed = Fed {
            frames_in: 0,
            input_error: None,
        };
        for item in self.frames.iter() {
            let frame = match item {
                Ok(f) => f,
                Err(e) => {
                    let e = crate::error_chain(&e);
                    warn!("input ended with an error: {e}");
                    fed.input_error = Some(e);
                    break;
                }
            };
            fed.frames_in += 1;
            let detection = pose.detect(&frame)?;
            let latency_ms = frame.arrived.map(|t| t.elapsed().as_secs_f64() * 1e3);
            if detections.send((frame, detection)).is_err() {
                break;
            }
            progress(RunProgress {
                frames: fed.frames_in,
                elapsed_s: self.started.elapsed().as_secs_f64(),
                share: f64::from_bits(self.share.load(Ordering::Relaxed)),
                latency_ms,
            });
            if self.stop.is_set() {
                break;
            }
        }
        Ok(fed)
    }
}

type FrameReceiver = mpsc::Receiver<Result<RgbdFrame, SourceError>>;

/// The reader thread: frames ahead of the pose model, and the share of the input read (f64
/// bits; NaN when the format cannot tell) for the ETA.
/// What the reader thread leaves: the pairing counters, where the source hashed its input as
/// it read the input's SHA-256, and the damage the source read past.
type ReaderEnd = (
    PairingStats,
    Option<std::io::Result<String>>,
    Vec<DamagedRange>,
);

fn start_reader(
    mut src: Box<dyn source::Source>,
    stop: StopFlag,
    read_ahead: usize,
) -> Result<(FrameReceiver, Arc<AtomicU64>, JoinHandle<ReaderEnd>), PipelineError> {
    let (tx, rx) = mpsc::sync_channel(read_ahead);
    let share = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
    let reader_share = share.clone();
    let handle = spawn("reader", move || {
        while !stop.is_set() {
            let next = src.next_frame();
            let s = src.progress().unwrap_or(f64::NAN);
            reader_share.store(s.to_bits(), Ordering::Relaxed);
            let item = match next {
                Ok(Some(f)) => Ok(f),
                Ok(None) => break,
                Err(e) => Err(e),
            };
            let last = item.is_err();
            if tx.send(item).is_err() || last {
                break;
            }
        }
        // Hashing reads the rest of the file: only once the stages have every frame.
        drop(tx);
        let stats = src.stats();
        let damage = src.damage();
        (stats, src.input_sha256(), damage)
    })?;
    Ok((rx, share, handle))
}

/// The writer thread: every frame to the sink, flushed every [`FLUSH_EVERY`] frames.
fn write_all<S: SessionSink>(
    mut sink: S,
    frames: mpsc::Receiver<(RgbdFrame, FrameRecord)>,
) -> Result<S, SinkError> {
    for (n, (frame, record)) in frames.into_iter().enumerate() {
        sink.frame(&frame, &record)?;
        if (n as u64 + 1).is_multiple_of(FLUSH_EVERY) {
            sink.flush()?;
        }
    }
    Ok(sink)
}

/// The lift thread: every detected frame through [`FrameStages`], in order, to the writer.
fn lift_all<'c>(
    config: &'c AssessConfig,
    calib: &'c source::Calibration,
    frames: mpsc::Receiver<(RgbdFrame, Detection)>,
    out: mpsc::SyncSender<(RgbdFrame, FrameRecord)>,
) -> Result<FrameStages<'c>, PipelineError> {
    let mut stages = FrameStages::new(config, calib);
    // Two passes unless --causal: each frame leaves once the smoother has seen its successors.
    let mut smoother = (!config.causal).then(|| {
        SessionSmoother::new(
            &config.arms,
            config.assess.clone(),
            SmootherOptions::default(),
        )
    });
    let send = |stages: &mut FrameStages, frame: RgbdFrame, record: FrameRecord| {
        stages.account(&record);
        out.send((frame, record)).is_ok()
    };
    let mut failure = None;
    for (frame, detection) in frames {
        let record = match stages.process(&frame, detection) {
            Ok(r) => r,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let ready = match smoother.as_mut() {
            Some(s) => s.push(frame, record),
            None => Some((frame, record)),
        };
        if let Some((frame, record)) = ready {
            if !send(&mut stages, frame, record) {
                return Ok(stages);
            }
        }
    }
    // What was processed is logged, whatever ended the input.
    for (frame, record) in smoother.as_mut().map(|s| s.finish()).unwrap_or_default() {
        if !send(&mut stages, frame, record) {
            break;
        }
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(stages),
    }
}

/// The hash thread's SHA-256, or why there is none (the log says so instead of failing).
fn hash_or_why(hasher: JoinHandle<std::io::Result<String>>) -> String {
    match hasher.join() {
        Ok(Ok(h)) => h,
        Ok(Err(e)) => format!("unavailable: {e}"),
        Err(_) => "unavailable: hash thread panicked".into(),
    }
}

/// The input's SHA-256 in a pass of its own: of the file, or of an image folder's manifest
/// ([`crate::source::digest`]), so a batch can match a folder capture's log too.
fn file_sha256(path: &std::path::Path) -> std::io::Result<String> {
    crate::source::digest::input_sha256(path)
}
