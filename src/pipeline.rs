//! The `assess` pipeline: wires source → pose → lift → kinematics → assessment → MCAP sink.
//!
//! Threads: a reader thread decodes frames ahead of the pose model (bounded channel), the
//! caller's thread runs pose, lifting and the math, a writer thread encodes images and writes
//! the log behind it (bounded channel). Every frame that the source yields gets exactly one
//! `/frame/status` record, so frames in = frames accounted for. A source error ends the run
//! after everything before it was written; Ctrl-C (see [`StopFlag`]) finishes the file.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;
use thiserror::Error;
use tracing::{info, warn};

use crate::assess::{assess_arm, ArmAssessment, AssessOptions};
use crate::camera::{deproject_pixel_to_point, AlignContext, AlignMethod, Intrinsics, PixelRect};
use crate::kinematics::{ArmAngles, ArmModel, AssessmentFrame, BodyPoints, Side, TorsoFrame};
use crate::lift::{self, AlignedDepth, DepthSource, Keypoint3d, LiftOptions, SegmentLength};
use crate::manipulability::{Ellipsoid, Tolerance};
use crate::pose::{
    Body25, KeypointSmoother, OneEuroParams, PoseModel, RgbImage, SelectionPolicy, SubjectSelector,
    BODY25_LEN, BODY25_NAMES,
};
use crate::progress::Progress;
use crate::sink::foxglove_msgs as fm;
use crate::sink::{topics, McapSession, SinkError, SinkOptions};
use crate::source::{self, RgbdFrame, SourceError};
use crate::stats::SessionMedian;

/// Anthropometric bounds (m) for accepting a measured segment length into the session median.
const UPPER_ARM_RANGE: (f64, f64) = (0.18, 0.45);
const FOREARM_RANGE: (f64, f64) = (0.15, 0.40);
/// Default lengths (m) until the session has calibrated its own (no side-on view yet).
pub const DEFAULT_UPPER_ARM: f64 = 0.30;
/// Default forearm length (m), likewise.
pub const DEFAULT_FOREARM: f64 = 0.26;
/// A measured joint more than this (m) in front of its length-constrained placement is taken
/// to be occluded (the camera saw something in front of it).
const OCCLUSION_M: f64 = 0.04;
/// Latitude bands of the logged pseudo-ellipsoid mesh (264 vertices, 528 triangles): smooth
/// enough on screen at about 14 kB a frame and arm.
const PSEUDO_MESH_BANDS: usize = 12;
/// Depth probes per arm segment for the model-based elbow/wrist fit.
const PROBES_PER_SEGMENT: usize = 4;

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
    #[error("pose model failed: {0}")]
    Pose(#[from] crate::pose::PoseError),
    /// A configuration value is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// Where the world's up direction comes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldUp {
    /// Accelerometer when the capture has one, else the camera is assumed upright.
    Auto,
    /// The camera is upright: up = −y of the colour camera.
    CameraUpright,
    /// The recorded accelerometer, averaged over the capture's first second.
    Accelerometer,
    /// Given in the colour camera frame.
    Vector([f64; 3]),
}

/// How images go into the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ImageLogging {
    /// Colour as JPEG, depth as 16UC1 mm.
    Jpeg,
    /// Colour as raw rgb8, depth as 16UC1 mm.
    Raw,
    /// No images.
    None,
}

/// Which depth image goes into the log (when images are logged).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DepthImage {
    /// As recorded, in the depth camera's own frame (`camera_depth`, with its calibration and
    /// transform). The lifting then aligns depth to colour only around the subject.
    Raw,
    /// Aligned to the colour camera like `rs2::align`, the whole frame every frame (slower).
    Aligned,
}

/// Which segment lengths the Jacobian uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Lengths {
    /// This frame's measured |E − S| and |W − E|.
    Frame,
    /// The running per-session medians.
    Session,
}

/// Everything `assess` needs.
#[derive(Debug, Clone, Serialize)]
pub struct AssessConfig {
    /// The capture.
    pub input: PathBuf,
    /// The MCAP log to write.
    pub output: PathBuf,
    /// Arms to assess.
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
    /// Crash-safe log (never seeks; chunks closed every second of frames).
    pub crash_safe: bool,
    /// Name of the pose backend (for the metadata).
    pub pose_backend: String,
    /// One Euro smoothing of the subject's 2-D keypoints; `None` = raw detections (the paper).
    pub smoothing: Option<OneEuroParams>,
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

/// Outcome of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Every requested arm was assessed.
    Assessed,
    /// Some arms were assessed, others not (see the per-arm records).
    Partial,
    /// Outside the requested frame range.
    Skipped,
    /// The pose model found nobody.
    NoPerson,
    /// A keypoint needed for the torso or an arm was not detected.
    MissingKeypoint,
    /// A keypoint had no usable depth.
    NoDepth,
    /// Keypoints coincide or are collinear, so no frame or angle exists.
    Degenerate,
}

impl Status {
    /// Snake-case name as in the log.
    pub fn name(self) -> &'static str {
        match self {
            Status::Assessed => "assessed",
            Status::Partial => "partial",
            Status::Skipped => "skipped",
            Status::NoPerson => "no_person",
            Status::MissingKeypoint => "missing_keypoint",
            Status::NoDepth => "no_depth",
            Status::Degenerate => "degenerate",
        }
    }
}

/// Per-direction statistics of a session.
#[derive(Debug, Clone, Serialize)]
pub struct DirectionSummary {
    /// Direction label.
    pub label: String,
    /// Median r (m/rad), to [`SessionMedian::RELATIVE_ERROR`] (as every median here).
    pub r_median: f64,
    /// Median l (m/rad).
    pub l_median: f64,
    /// Median δr (deg) over frames where r > 0.
    pub delta_r_median_deg: Option<f64>,
    /// Median δl (deg).
    pub delta_l_median_deg: Option<f64>,
    /// Frames where r = 0 (δr infinite).
    pub r_zero_frames: u64,
}

/// Per-arm statistics of a session.
#[derive(Debug, Clone, Serialize)]
pub struct ArmSummary {
    /// The arm.
    pub side: Side,
    /// Frames assessed for this arm.
    pub assessed: u64,
    /// Session median lengths (m).
    pub upper_arm_m: Option<f64>,
    /// Session median lengths (m).
    pub forearm_m: Option<f64>,
    /// Elbows placed by constraints instead of measured depth.
    pub elbow_constrained: u64,
    /// Per direction.
    pub directions: Vec<DirectionSummary>,
}

/// The end-of-run summary.
#[derive(Debug, Clone, Serialize)]
pub struct SessionSummary {
    /// Frames the source yielded.
    pub frames_in: u64,
    /// Status counts (sum = frames_in).
    pub status_counts: BTreeMap<String, u64>,
    /// Per-arm statistics.
    pub arms: Vec<ArmSummary>,
    /// Which world-up source was used.
    pub world_up_source: String,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Frames per second overall.
    pub fps: f64,
    /// Set when the input ended in an error (everything before it is in the log).
    pub input_error: Option<String>,
    /// Set when the run was interrupted.
    pub interrupted: bool,
    /// Unpaired / dropped frames reported by the source.
    pub source_stats: serde_json::Value,
}

/// Per-arm record of one frame (flat, plottable in Foxglove).
#[derive(Debug, Clone, Serialize)]
struct ArmRecord {
    frame: u64,
    side: Side,
    status: &'static str,
    reason: String,
    #[serde(flatten)]
    numbers: BTreeMap<String, serde_json::Value>,
}

/// What the writer thread gets per frame.
struct FrameOutput {
    ns: u64,
    index: u64,
    color: Option<(u32, u32, Vec<u8>)>,
    depth: Option<DepthOut>,
    intrinsics: Intrinsics,
    keypoints2d: Option<Vec<[f64; 3]>>,
    keypoints3d: Option<Vec<Option<Vector3<f64>>>>,
    transforms: Vec<(String, Vector3<f64>, Rotation3<f64>)>,
    arms: Vec<ArmRecord>,
    scenes: Vec<(String, foxglove::messages::SceneUpdate)>,
    status: Status,
    reason: String,
    log: Vec<(fm::LogLevel, String)>,
}

/// A depth image for the log, millimetres, in `frame_id`.
struct DepthOut {
    frame_id: &'static str,
    intrinsics: Intrinsics,
    /// 16UC1 pixels as little-endian bytes, ready for the message (no copy in the writer).
    mm_le: bytes::Bytes,
}

/// Raw depth units → millimetres as little-endian 16UC1 bytes, in one pass (the pixels as
/// they are when the scale is 1 mm, as on RealSense D400).
fn depth_to_mm_le(raw: &[u16], scale: f32) -> bytes::Bytes {
    let scale_mm = scale as f64 * 1000.0;
    let mut out = vec![0u8; raw.len() * 2];
    if (scale_mm - 1.0).abs() * 65535.0 < 0.5 {
        for (o, &v) in out.chunks_exact_mut(2).zip(raw) {
            o.copy_from_slice(&v.to_le_bytes());
        }
    } else {
        for (o, &v) in out.chunks_exact_mut(2).zip(raw) {
            let mm = (v as f64 * scale_mm).round().clamp(0.0, 65535.0) as u16;
            o.copy_from_slice(&mm.to_le_bytes());
        }
    }
    out.into()
}

/// Per-arm session state.
struct ArmState {
    side: Side,
    upper: SegmentLength,
    fore: SegmentLength,
    previous: Option<ArmAngles>,
    /// Distance of last frame's elbow from the camera (m), for temporal continuity.
    previous_elbow_range: Option<f64>,
    /// Last frame's fitted elbow and wrist ranges (m), for temporal continuity.
    previous_ranges: Option<(f64, f64)>,
    assessed: u64,
    elbow_constrained: u64,
    per_direction: Vec<DirectionSamples>,
}

/// Per-direction values of the session, for the summary's medians (in bounded memory).
#[derive(Debug, Clone, Default)]
struct DirectionSamples {
    r: SessionMedian,
    l: SessionMedian,
    delta_r: SessionMedian,
    delta_l: SessionMedian,
    r_zero: u64,
}

fn body_points(k3: &[Keypoint3d]) -> BodyPoints {
    let p = |i: usize| k3.get(i).and_then(|k| k.vector());
    BodyPoints {
        neck: p(1),
        mid_hip: p(8),
        r_shoulder: p(2),
        r_elbow: p(3),
        r_wrist: p(4),
        l_shoulder: p(5),
        l_elbow: p(6),
        l_wrist: p(7),
    }
}

/// Up in the colour frame from the accelerometer: the mean specific force of the first second
/// (pointing up at rest), rotated from the depth/IMU axes into the colour camera.
fn accel_up(
    samples: &[(f64, [f32; 3])],
    depth_to_color: &crate::camera::Extrinsics,
) -> Option<Vector3<f64>> {
    let t0 = samples.first()?.0;
    let mut sum = Vector3::zeros();
    let mut n = 0;
    for (t, a) in samples.iter().filter(|(t, _)| *t - t0 <= 1000.0) {
        let _ = t;
        sum += Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
        n += 1;
    }
    if n == 0 || sum.norm() < 1e-6 {
        return None;
    }
    let r = depth_to_color.rotation.map(|v| v as f64);
    // Column-major rotation, as librealsense stores it.
    let rot = Matrix3::from_column_slice(&r);
    Some((rot * (sum / n as f64)).normalize())
}

/// Runs the whole assessment. `pose` is the backend; `stop` ends the run early but cleanly.
pub fn run_assess(
    config: &AssessConfig,
    pose: &mut dyn PoseModel,
    stop: &StopFlag,
) -> Result<SessionSummary, PipelineError> {
    if config.arms.is_empty() {
        return Err(PipelineError::Config("no arm to assess".into()));
    }
    let started = Instant::now();
    let mut src = source::open(&config.input)?;
    let calib = src.calibration().clone();
    if let Some((start, end)) = config.frames {
        // Frames outside the range are only accounted for: read, not decoded.
        src.decode_only(start..end);
    }

    // Reader thread ahead of the pose model; it publishes how much of the input it has read
    // (f64 bits; NaN when the format cannot tell) for the ETA.
    let (frame_tx, frame_rx) = mpsc::sync_channel::<Result<RgbdFrame, SourceError>>(4);
    let reader_stop = stop.clone();
    let read_share = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
    let reader_share = read_share.clone();
    let reader = std::thread::Builder::new()
        .name("reader".into())
        .spawn(move || {
            loop {
                if reader_stop.is_set() {
                    break;
                }
                let next = src.next_frame();
                let share = src.progress().unwrap_or(f64::NAN);
                reader_share.store(share.to_bits(), Ordering::Relaxed);
                match next {
                    Ok(Some(f)) => {
                        if frame_tx.send(Ok(f)).is_err() {
                            break;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        let _ = frame_tx.send(Err(e));
                        break;
                    }
                }
            }
            src.stats()
        })
        .map_err(|e| PipelineError::Config(format!("cannot start the reader thread: {e}")))?;

    // Writer thread behind.
    let mut session = McapSession::create(
        &config.output,
        SinkOptions {
            crash_safe: config.crash_safe,
            compress: true,
        },
    )?;
    let mut meta = BTreeMap::new();
    meta.insert("tool".into(), "manipulens".into());
    meta.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
    meta.insert("layout_version".into(), topics::LAYOUT_VERSION.into());
    meta.insert("input".into(), config.input.display().to_string());
    meta.insert(
        "options".into(),
        serde_json::to_string(config).unwrap_or_default(),
    );
    meta.insert(
        "calibration".into(),
        serde_json::to_string(&*calib).unwrap_or_default(),
    );
    meta.insert("pose_backend".into(), config.pose_backend.clone());
    session.write_metadata("manipulens", meta)?;
    let (out_tx, out_rx) = mpsc::sync_channel::<FrameOutput>(8);
    let images = config.images;
    let flush_every = 30;
    let writer = std::thread::Builder::new()
        .name("writer".into())
        .spawn(move || -> Result<McapSession, SinkError> {
            let mut n = 0u64;
            for out in out_rx {
                write_frame(&mut session, &out, images)?;
                n += 1;
                if n.is_multiple_of(flush_every) {
                    session.flush()?;
                }
            }
            Ok(session)
        })
        .map_err(|e| PipelineError::Config(format!("cannot start the writer thread: {e}")))?;

    // The input's SHA-256 for the metadata, computed while the frames are processed.
    let hash_input = config.input.clone();
    let hasher = std::thread::Builder::new()
        .name("hash".into())
        .spawn(move || file_sha256(&hash_input))
        .map_err(|e| PipelineError::Config(format!("cannot start the hash thread: {e}")))?;

    let mut selector = SubjectSelector::new(SelectionPolicy::default());
    let mut smoother = config.smoothing.map(KeypointSmoother::new);
    let mut frames_in = 0u64;
    let mut input_error = None;
    let mut last_progress = Instant::now();
    let is_tty = std::io::IsTerminal::is_terminal(&std::io::stderr());

    // Lifting and assessment run on their own thread, behind the pose model, so inference
    // never waits for them.
    let (det_tx, det_rx) = mpsc::sync_channel::<(RgbdFrame, Detection)>(2);
    let lifted = std::thread::scope(|scope| -> Result<Lifted, PipelineError> {
        let calib = &calib;
        let lift = std::thread::Builder::new()
            .name("lift".into())
            .spawn_scoped(scope, move || lift_stage(config, calib, det_rx, out_tx))
            .map_err(|e| PipelineError::Config(format!("cannot start the lift thread: {e}")))?;
        let mut pose_error = None;
        for item in frame_rx.iter() {
            let frame = match item {
                Ok(f) => f,
                Err(e) => {
                    warn!("input ended with an error: {e}");
                    input_error = Some(e.to_string());
                    break;
                }
            };
            frames_in += 1;
            let detection = match detect(&frame, config, pose, &mut selector, smoother.as_mut()) {
                Ok(d) => d,
                Err(e) => {
                    pose_error = Some(e);
                    break;
                }
            };
            if det_tx.send((frame, detection)).is_err() {
                break;
            }
            if last_progress.elapsed().as_secs_f64() > if is_tty { 0.5 } else { 10.0 } {
                let elapsed = started.elapsed().as_secs_f64();
                let fps = frames_in as f64 / elapsed;
                let share = f64::from_bits(read_share.load(Ordering::Relaxed));
                let progress = Progress::new(share, elapsed);
                if is_tty {
                    eprint!("\r{}", progress.bar(frames_in, fps));
                } else {
                    info!(
                        frames = frames_in,
                        fps = format!("{fps:.1}"),
                        done = progress.percent(),
                        eta = progress.eta(),
                        "progress"
                    );
                }
                last_progress = Instant::now();
            }
            if stop.is_set() {
                break;
            }
        }
        drop(det_tx);
        let lifted = lift
            .join()
            .map_err(|_| PipelineError::Config("lift thread panicked".into()))??;
        match pose_error {
            Some(e) => Err(e),
            None => Ok(lifted),
        }
    })?;
    let Lifted {
        arms,
        counts,
        world_up,
    } = lifted;
    if is_tty {
        eprintln!();
    }
    drop(frame_rx);
    let stats = reader
        .join()
        .map_err(|_| PipelineError::Config("reader thread panicked".into()))?;
    let mut session = writer
        .join()
        .map_err(|_| PipelineError::Config("writer thread panicked".into()))??;
    let world_up_source = world_up.map_or("camera_upright", |w| w.1).to_string();
    let mut end = BTreeMap::new();
    end.insert("frames_in".into(), frames_in.to_string());
    end.insert("world_up_source".into(), world_up_source.clone());
    end.insert(
        "status_counts".into(),
        serde_json::to_string(&counts).unwrap_or_default(),
    );
    end.insert("interrupted".into(), stop.is_set().to_string());
    if let Some(e) = &input_error {
        end.insert("input_error".into(), e.clone());
    }
    let sha = match hasher.join() {
        Ok(Ok(h)) => h,
        Ok(Err(e)) => format!("unavailable: {e}"),
        Err(_) => "unavailable: hash thread panicked".into(),
    };
    end.insert("input_sha256".into(), sha);
    session.write_metadata("manipulens.end", end)?;
    session.finish()?;

    let seconds = started.elapsed().as_secs_f64();
    let arms = arms
        .into_iter()
        .map(|a| ArmSummary {
            side: a.side,
            assessed: a.assessed,
            upper_arm_m: a.upper.median(1),
            forearm_m: a.fore.median(1),
            elbow_constrained: a.elbow_constrained,
            directions: config
                .assess
                .directions
                .iter()
                .zip(a.per_direction)
                .map(|(d, v)| DirectionSummary {
                    label: d.label.clone(),
                    r_median: v.r.median().unwrap_or(0.0),
                    l_median: v.l.median().unwrap_or(0.0),
                    delta_r_median_deg: v.delta_r.median().map(f64::to_degrees),
                    delta_l_median_deg: v.delta_l.median().map(f64::to_degrees),
                    r_zero_frames: v.r_zero,
                })
                .collect(),
        })
        .collect();
    Ok(SessionSummary {
        frames_in,
        status_counts: counts,
        arms,
        world_up_source,
        seconds,
        fps: frames_in as f64 / seconds.max(1e-9),
        input_error,
        interrupted: stop.is_set(),
        source_stats: serde_json::to_value(stats).unwrap_or_default(),
    })
}

/// What the lift stage hands back at the end of a run.
struct Lifted {
    arms: Vec<ArmState>,
    counts: BTreeMap<String, u64>,
    world_up: Option<(Vector3<f64>, &'static str)>,
}

/// The lift stage: world up, depth alignment, lifting and assessment of every detected frame,
/// in order; each frame's output goes to the writer.
fn lift_stage(
    config: &AssessConfig,
    calib: &crate::source::Calibration,
    frames: mpsc::Receiver<(RgbdFrame, Detection)>,
    out_tx: mpsc::SyncSender<FrameOutput>,
) -> Result<Lifted, PipelineError> {
    let lift_opts = LiftOptions::default();
    // Built on the first frame, which carries the depth scale.
    let mut align: Option<AlignContext> = None;
    let mut arms: Vec<ArmState> = config
        .arms
        .iter()
        .map(|&side| ArmState {
            side,
            upper: SegmentLength::default(),
            fore: SegmentLength::default(),
            previous: None,
            previous_elbow_range: None,
            previous_ranges: None,
            assessed: 0,
            elbow_constrained: 0,
            per_direction: vec![DirectionSamples::default(); config.assess.directions.len()],
        })
        .collect();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut frames_in = 0u64;
    let mut accel: Vec<(f64, [f32; 3])> = Vec::new();
    let mut world_up: Option<(Vector3<f64>, &'static str)> = match config.world_up {
        WorldUp::CameraUpright => Some((Vector3::new(0.0, -1.0, 0.0), "camera_upright")),
        WorldUp::Vector(v) => Some((Vector3::from(v).normalize(), "given")),
        _ => None,
    };
    for (frame, detection) in frames {
        frames_in += 1;
        if world_up.is_none() {
            // Only the first second is used: once up is known, samples are not kept.
            accel.extend(frame.accel.iter().map(|s| (s.timestamp_ms, s.xyz)));
            let have_accel = !accel.is_empty();
            let span = accel.last().map_or(0.0, |l| l.0 - accel[0].0);
            match (config.world_up, have_accel) {
                (WorldUp::Accelerometer | WorldUp::Auto, true)
                    if span >= 1000.0 || frames_in >= 30 =>
                {
                    world_up = Some(match accel_up(&accel, &calib.depth_to_color) {
                        Some(u) => (u, "accelerometer"),
                        None => {
                            warn!("the accelerometer reads zero: the camera is taken as upright");
                            (Vector3::new(0.0, -1.0, 0.0), "camera_upright")
                        }
                    });
                }
                (WorldUp::Auto, false) if frames_in > 1 || frame.accel.is_empty() => {
                    world_up = Some((Vector3::new(0.0, -1.0, 0.0), "camera_upright"));
                }
                _ => {}
            }
            if world_up.is_none()
                && config.world_up == WorldUp::Accelerometer
                && frames_in > 1
                && !have_accel
            {
                return Err(PipelineError::Config(
                    "--world-up accelerometer: the capture has no accelerometer stream".into(),
                ));
            }
        }
        let (up, _) = world_up.unwrap_or((Vector3::new(0.0, -1.0, 0.0), "camera_upright"));
        if align.is_none() && !calib.depth_aligned_to_color {
            align = Some(AlignContext::new(
                calib.depth,
                calib.color,
                calib.depth_to_color,
                frame.depth.scale,
                AlignMethod::default(),
            ));
        }
        let out = process_frame(
            &frame,
            detection,
            config,
            align.as_ref(),
            &lift_opts,
            &mut arms,
            &up,
        )?;
        *counts.entry(out.status.name().to_string()).or_default() += 1;
        if out_tx.send(out).is_err() {
            break;
        }
    }
    Ok(Lifted {
        arms,
        counts,
        world_up,
    })
}

fn file_sha256(path: &std::path::Path) -> std::io::Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Colour pixels the lifting may read for this subject: the bounding box of its keypoints
/// (every depth lookup is a window around a keypoint or a point between two of them), grown
/// by `margin`.
fn subject_region(body: &Body25, margin: i32) -> Option<PixelRect> {
    let present = || body.keypoints.iter().filter(|k| k.is_present());
    let xs = present().map(|k| k.x);
    let x0 = xs.clone().fold(f32::INFINITY, f32::min);
    let x1 = xs.fold(f32::NEG_INFINITY, f32::max);
    let ys = present().map(|k| k.y);
    let y0 = ys.clone().fold(f32::INFINITY, f32::min);
    let y1 = ys.fold(f32::NEG_INFINITY, f32::max);
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        return None;
    }
    Some(PixelRect {
        x0: x0.floor() as i32 - margin,
        y0: y0.floor() as i32 - margin,
        x1: x1.ceil() as i32 + margin,
        y1: y1.ceil() as i32 + margin,
    })
}

/// What the pose stage found in one frame.
enum Detection {
    /// Outside `--frames`: not looked at.
    Skipped,
    /// The model found nobody (or nobody selectable).
    NoPerson,
    /// The subject's (possibly smoothed) 2-D keypoints, and its 3-D keypoints when the backend
    /// measured them (then no lifting).
    Subject {
        body: Box<Body25>,
        given_3d: Option<Vec<Option<[f64; 3]>>>,
    },
}

/// The pose stage of one frame: model, subject selection, smoothing.
fn detect(
    frame: &RgbdFrame,
    config: &AssessConfig,
    pose: &mut dyn PoseModel,
    selector: &mut SubjectSelector,
    smoother: Option<&mut KeypointSmoother>,
) -> Result<Detection, PipelineError> {
    if let Some((a, b)) = config.frames {
        if frame.index < a || frame.index >= b {
            return Ok(Detection::Skipped);
        }
    }
    let (w, h) = (frame.color.width, frame.color.height);
    let image = RgbImage::new(w, h, &frame.color.data)?;
    let persons = pose.estimate(image)?;
    let bodies: Vec<Body25> = persons.into_iter().map(|p| p.body).collect();
    let Some((subject, _id)) = selector.select(&bodies, w, h) else {
        if let Some(s) = smoother {
            s.reset();
        }
        return Ok(Detection::NoPerson);
    };
    let given_3d = pose.keypoints_3d(subject).map(|g| {
        (0..BODY25_LEN)
            .map(|i| g.get(i).copied().flatten())
            .collect()
    });
    let body = match smoother {
        Some(s) => s.smooth(frame.color_timestamp_ms / 1000.0, &bodies[subject]),
        None => bodies[subject].clone(),
    };
    let body = Box::new(body);
    Ok(Detection::Subject { body, given_3d })
}

/// The lifting and assessment of one frame, after [`detect`].
#[allow(clippy::too_many_arguments)]
fn process_frame(
    frame: &RgbdFrame,
    detection: Detection,
    config: &AssessConfig,
    align: Option<&AlignContext>,
    lift_opts: &LiftOptions,
    arms: &mut [ArmState],
    up: &Vector3<f64>,
) -> Result<FrameOutput, PipelineError> {
    let ns = (frame.color_timestamp_ms.max(0.0) * 1e6).round() as u64;
    let cal = &frame.calibration;
    let (w, h) = (frame.color.width, frame.color.height);
    let mut out = FrameOutput {
        ns,
        index: frame.index,
        // A frame outside `--frames` is accounted for, not logged: no images.
        color: (config.images != ImageLogging::None && !matches!(detection, Detection::Skipped))
            .then(|| (w, h, frame.color.data.clone())),
        depth: None,
        intrinsics: cal.color,
        keypoints2d: None,
        keypoints3d: None,
        transforms: Vec::new(),
        arms: Vec::new(),
        scenes: Vec::new(),
        status: Status::Assessed,
        reason: String::new(),
        log: Vec::new(),
    };
    if matches!(detection, Detection::Skipped) {
        out.status = Status::Skipped;
        out.reason = "outside --frames".into();
        return Ok(out);
    }
    // Depth in the colour camera for the whole frame when it is recorded aligned or an
    // aligned image is logged; otherwise aligned below, only around the subject.
    let mut aligned: Option<Cow<[u16]>> = match align {
        // Recorded aligned: used as it is.
        None => Some(Cow::Borrowed(&frame.depth.data)),
        Some(ctx)
            if config.images != ImageLogging::None && config.depth_image == DepthImage::Aligned =>
        {
            Some(Cow::Owned(
                ctx.align(&frame.depth.data)
                    .map_err(|e| PipelineError::Config(e.to_string()))?,
            ))
        }
        Some(_) => None,
    };
    if config.images != ImageLogging::None {
        out.depth = Some(match &aligned {
            Some(a) => DepthOut {
                frame_id: topics::CAMERA_FRAME,
                intrinsics: cal.color,
                mm_le: depth_to_mm_le(a, frame.depth.scale),
            },
            None => {
                let e = &cal.depth_to_color;
                let r = Matrix3::from_column_slice(&e.rotation.map(|v| v as f64));
                out.transforms.push((
                    topics::DEPTH_FRAME.to_string(),
                    Vector3::from(e.translation.map(|v| v as f64)),
                    Rotation3::from_matrix_unchecked(r),
                ));
                DepthOut {
                    frame_id: topics::DEPTH_FRAME,
                    intrinsics: cal.depth,
                    mm_le: depth_to_mm_le(&frame.depth.data, frame.depth.scale),
                }
            }
        });
    }

    let (body, given_3d) = match detection {
        Detection::Subject { body, given_3d } => (body, given_3d),
        Detection::Skipped | Detection::NoPerson => {
            out.status = Status::NoPerson;
            out.reason = "the pose model found nobody".into();
            for arm in arms.iter() {
                out.arms.push(ArmRecord {
                    frame: frame.index,
                    side: arm.side,
                    status: Status::NoPerson.name(),
                    reason: out.reason.clone(),
                    numbers: BTreeMap::new(),
                });
            }
            return Ok(out);
        }
    };
    let body = &body;
    out.keypoints2d = Some(
        body.keypoints
            .iter()
            .map(|k| {
                [
                    k.x as f64,
                    k.y as f64,
                    if k.is_present() {
                        k.confidence as f64
                    } else {
                        0.0
                    },
                ]
            })
            .collect(),
    );

    let whole = PixelRect::whole(w, h);
    let valid = match (&aligned, align) {
        (None, Some(ctx)) => {
            let region = subject_region(body, lift_opts.window_radius + 2).unwrap_or(whole);
            aligned = Some(Cow::Owned(
                ctx.align_region(&frame.depth.data, region)
                    .map_err(|e| PipelineError::Config(e.to_string()))?,
            ));
            region
        }
        _ => whole,
    };
    let depth = AlignedDepth {
        width: w,
        height: h,
        data: aligned.as_deref().unwrap_or_default(),
        scale: frame.depth.scale,
        valid,
    };
    let intr = cal.color;
    let deproject = move |px: [f64; 2], d: f64| {
        let p = deproject_pixel_to_point(&intr, [px[0] as f32, px[1] as f32], d as f32);
        [p[0] as f64, p[1] as f64, p[2] as f64]
    };
    let mut k3: Vec<Keypoint3d> = match given_3d {
        // Measured in 3D by the backend: no lifting.
        Some(given) => given
            .into_iter()
            .map(|g| match g {
                Some(p) => Keypoint3d {
                    position: Some(p),
                    source: DepthSource::Given,
                    samples: 0,
                },
                None => Keypoint3d::MISSING,
            })
            .collect(),
        None => (0..BODY25_LEN)
            .map(|i| {
                let kp = &body.keypoints[i];
                let px = kp.is_present().then_some([kp.x as f64, kp.y as f64]);
                lift::lift_keypoint(i, px, &depth, &deproject, lift_opts)
            })
            .collect(),
    };

    // Torso and assessment frames need both shoulders and the neck.
    let mut frame_status = Status::Assessed;
    let mut frame_reason = String::new();
    let mut assessed_any = false;
    for arm in arms.iter_mut() {
        let record = assess_one_arm(
            frame.index,
            body,
            &mut k3,
            arm,
            config,
            &intr,
            up,
            &depth,
            lift_opts,
            &mut out,
        );
        match record {
            Ok(()) => assessed_any = true,
            Err((status, reason)) => {
                if frame_status == Status::Assessed {
                    frame_status = status;
                    frame_reason = format!("{:?} arm: {reason}", arm.side).to_lowercase();
                }
                out.arms.push(ArmRecord {
                    frame: frame.index,
                    side: arm.side,
                    status: status.name(),
                    reason,
                    numbers: BTreeMap::new(),
                });
            }
        }
    }
    if frame_status != Status::Assessed && assessed_any {
        frame_status = Status::Partial;
    }
    out.status = frame_status;
    out.reason = frame_reason;
    out.keypoints3d = Some(k3.iter().map(|k| k.vector()).collect());
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn assess_one_arm(
    frame_index: u64,
    body: &Body25,
    k3: &mut [Keypoint3d],
    arm: &mut ArmState,
    config: &AssessConfig,
    intr: &Intrinsics,
    up: &Vector3<f64>,
    depth: &AlignedDepth,
    lift_opts: &LiftOptions,
    out: &mut FrameOutput,
) -> Result<(), (Status, String)> {
    let (s_i, e_i, w_i) = match arm.side {
        Side::Right => (2, 3, 4),
        Side::Left => (5, 6, 7),
    };
    for i in [1usize, 2, 5, e_i, w_i] {
        if !body.keypoints[i].is_present() {
            return Err((
                Status::MissingKeypoint,
                format!("{} not detected", BODY25_NAMES[i]),
            ));
        }
    }
    for i in [1usize, 2, 5, s_i, w_i] {
        if k3[i].source == DepthSource::Missing {
            return Err((
                Status::NoDepth,
                format!("no valid depth at {}", BODY25_NAMES[i]),
            ));
        }
    }
    let s = k3[s_i]
        .vector()
        .ok_or((Status::NoDepth, "shoulder".into()))?;
    let wr = k3[w_i].vector().ok_or((Status::NoDepth, "wrist".into()))?;
    let measured_e = k3[e_i].vector();
    // Session lengths: learn only from segments seen roughly side-on (depth change at most half
    // the in-image extent), where an occluding hand or the depth noise cannot bias them.
    let side_on = |a: &Vector3<f64>, b: &Vector3<f64>| {
        let d = b - a;
        d.z.abs() <= 0.5 * d.x.hypot(d.y)
    };
    if let Some(e) = measured_e {
        if side_on(&s, &e) {
            arm.upper
                .add((e - s).norm(), UPPER_ARM_RANGE.0, UPPER_ARM_RANGE.1);
        }
        if side_on(&e, &wr) {
            arm.fore
                .add((wr - e).norm(), FOREARM_RANGE.0, FOREARM_RANGE.1);
        }
    }
    let upper = arm.upper.median(5).unwrap_or(DEFAULT_UPPER_ARM);
    let fore = arm.fore.median(5).unwrap_or(DEFAULT_FOREARM);
    // Keypoints measured in 3D by the pose backend are used as they are.
    let given = k3[e_i].source == DepthSource::Given;
    let ray_of = |px: [f64; 2]| {
        let r = deproject_pixel_to_point(intr, [px[0] as f32, px[1] as f32], 1.0);
        Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64).normalize()
    };
    let pixel = |i: usize| [body.keypoints[i].x as f64, body.keypoints[i].y as f64];
    let fitted = if given {
        None
    } else {
        // Probes along the 2-D arm: shoulder → elbow → wrist.
        let (ps, pe, pw) = (pixel(s_i), pixel(e_i), pixel(w_i));
        let mut probes = Vec::with_capacity(2 * PROBES_PER_SEGMENT + 1);
        for (a, b, first) in [(ps, pe, 1), (pe, pw, 0)] {
            for k in first..=PROBES_PER_SEGMENT {
                let f = k as f64 / PROBES_PER_SEGMENT as f64;
                let px = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
                let ray = ray_of(px);
                let range = lift::depth_at(depth, px[0], px[1], lift_opts).map(|(z, _)| z / ray.z);
                probes.push(lift::Probe { ray, range });
            }
        }
        let sigma = |a: &SegmentLength| if a.median(5).is_some() { 0.01 } else { 0.03 };
        let priors = lift::ArmPriors {
            upper: (upper, sigma(&arm.upper)),
            fore: (fore, sigma(&arm.fore)),
            previous: arm.previous_ranges.map(|p| (p, 0.05)),
            depth_sigma: 0.015,
        };
        // The last probe sits on the wrist's pixel.
        let wrist_surface = probes.last().and_then(|p| p.range);
        let obs = lift::ArmObservation {
            shoulder: s,
            elbow_ray: ray_of(pe),
            wrist_ray: ray_of(pw),
            probes,
            shoulder_surface: Some(s.norm() - lift::surface_offset_m(s_i)),
            wrist_surface,
        };
        lift::fit_arm(&obs, &priors, &lift::ArmShape::default()).map(|f| (obs, f))
    };
    if let Some((obs, fit)) = &fitted {
        // A fitted joint is `measured` when it sits where its own depth put it, else
        // `constrained` (hidden behind the hand, forearm or raised upper arm).
        for (i, p) in [
            (s_i, fit.shoulder),
            (e_i, obs.elbow_ray * fit.elbow_range),
            (w_i, obs.wrist_ray * fit.wrist_range),
        ] {
            let agrees = k3[i]
                .vector()
                .is_some_and(|m| (m.norm() - p.norm()).abs() <= OCCLUSION_M);
            if !agrees && i == e_i {
                arm.elbow_constrained += 1;
            }
            k3[i] = Keypoint3d {
                position: Some([p.x, p.y, p.z]),
                source: if agrees {
                    DepthSource::Measured
                } else {
                    DepthSource::Constrained
                },
                samples: k3[i].samples,
            };
        }
        arm.previous_ranges = Some((fit.elbow_range, fit.wrist_range));
    } else if !given {
        // Elbow, then wrist, each on its viewing ray at segment length from its parent; measured
        // depths are lower bounds (see `lift::resolve_on_ray`).
        let (ray_e, ray_w) = (ray_of(pixel(e_i)), ray_of(pixel(w_i)));
        let prefer_e = arm.previous_elbow_range.or(Some(s.norm()));
        let elbow = lift::resolve_on_ray(
            &ray_e,
            &s,
            upper,
            measured_e.map(|e| e.norm()),
            lift::surface_offset_m(e_i),
            prefer_e,
            OCCLUSION_M,
        );
        let Some((te, e_constrained)) = elbow else {
            return Err((
                Status::NoDepth,
                format!("no valid depth at {}", BODY25_NAMES[e_i]),
            ));
        };
        let e = ray_e * te;
        if e_constrained {
            k3[e_i] = Keypoint3d {
                position: Some([e.x, e.y, e.z]),
                source: DepthSource::Constrained,
                samples: k3[e_i].samples,
            };
            arm.elbow_constrained += 1;
        }
        if let Some((tw, true)) = lift::resolve_on_ray(
            &ray_w,
            &e,
            fore,
            Some(wr.norm()),
            lift::surface_offset_m(w_i),
            None,
            OCCLUSION_M,
        ) {
            let w = ray_w * tw;
            k3[w_i] = Keypoint3d {
                position: Some([w.x, w.y, w.z]),
                source: DepthSource::Constrained,
                samples: k3[w_i].samples,
            };
        }
    }
    arm.previous_elbow_range = k3[e_i].vector().map(|e| e.norm());
    let points = body_points(k3);
    let torso =
        TorsoFrame::new(&points, arm.side, up).map_err(|e| (Status::Degenerate, e.to_string()))?;
    let frame_a =
        AssessmentFrame::new(&points, up).map_err(|e| (Status::Degenerate, e.to_string()))?;
    let [ps, pe, pw] = points.arm(arm.side);
    let (ps, pe, pw) = match (ps, pe, pw) {
        (Some(a), Some(b), Some(c)) => (a, b, c),
        _ => return Err((Status::NoDepth, "arm keypoint without depth".into())),
    };
    let (sb, eb, wb) = (
        torso.to_torso(&ps),
        torso.to_torso(&pe),
        torso.to_torso(&pw),
    );
    let angles = ArmAngles::from_keypoints(&sb, &eb, &wb, arm.side, arm.previous.as_ref())
        .map_err(|e| (Status::Degenerate, e.to_string()))?;
    arm.previous = Some(angles);
    let (lu, lf) = match config.lengths {
        Lengths::Frame => ((eb - sb).norm(), (wb - eb).norm()),
        Lengths::Session => (upper, fore),
    };
    let model = ArmModel {
        side: arm.side,
        upper: lu,
        fore: lf,
    };
    let a: ArmAssessment = assess_arm(&torso, &frame_a, &angles, &model, &config.assess)
        .map_err(|e| (Status::Degenerate, e.to_string()))?;
    arm.assessed += 1;
    for (k, d) in a.directions.iter().enumerate() {
        let acc = &mut arm.per_direction[k];
        acc.r.add(d.r);
        acc.l.add(d.l);
        match d.delta_r {
            Some(v) => acc.delta_r.add(v),
            None => acc.r_zero += 1,
        }
        if let Some(v) = d.delta_l {
            acc.delta_l.add(v);
        }
    }
    let side = side_name(arm.side);
    out.transforms
        .push((topics::torso_frame(side), ps, torso.rotation));
    out.transforms
        .push((topics::assessment_frame(side), ps, frame_a.rotation));
    // Ellipsoid view in A, centred on the wrist.
    let wrist_a = frame_a.rotation.inverse() * (pw - ps);
    let axes_cols = nalgebra::DMatrix::from_fn(3, 3, |r, c| a.axes_a[c][r]);
    if let Ok(ell_a) = Ellipsoid::from_principal(&axes_cols, &a.radii, Tolerance::default()) {
        if let Ok(mesh) = ell_a.pseudo_mesh(PSEUDO_MESH_BANDS, [wrist_a.x, wrist_a.y, wrist_a.z]) {
            let view = fm::EllipsoidView {
                id: side,
                frame_id: &topics::assessment_frame(side),
                wrist: wrist_a,
                radii: a.radii,
                axes: a.axes_a,
                pseudo_mesh: &mesh,
                directions: config
                    .assess
                    .directions
                    .iter()
                    .zip(&a.directions)
                    .map(|(d, r)| (d.vector_a, r.r, r.l))
                    .collect(),
            };
            out.scenes.push((
                topics::arm_topic(side, "ellipsoid"),
                fm::ellipsoid_scene(out.ns, &view),
            ));
        }
    }
    out.arms.push(ArmRecord {
        frame: frame_index,
        side: arm.side,
        status: Status::Assessed.name(),
        reason: String::new(),
        numbers: arm_numbers(&a, &angles, lu, lf, k3, (s_i, e_i, w_i), config),
    });
    Ok(())
}

fn side_name(side: Side) -> &'static str {
    match side {
        Side::Right => "right",
        Side::Left => "left",
    }
}

fn arm_numbers(
    a: &ArmAssessment,
    angles: &ArmAngles,
    lu: f64,
    lf: f64,
    k3: &[Keypoint3d],
    idx: (usize, usize, usize),
    config: &AssessConfig,
) -> BTreeMap<String, serde_json::Value> {
    use serde_json::json;
    let mut m = BTreeMap::new();
    for (i, q) in a.q.iter().enumerate() {
        m.insert(format!("q{}_rad", i + 1), json!(q));
        m.insert(format!("q{}_deg", i + 1), json!(q.to_degrees()));
    }
    m.insert("q1_undefined".into(), json!(angles.q1_undefined));
    m.insert("q3_undefined".into(), json!(angles.q3_undefined));
    m.insert("model".into(), json!(config.assess.model));
    m.insert("upper_arm_m".into(), json!(lu));
    m.insert("forearm_m".into(), json!(lf));
    for (name, i) in [("shoulder", idx.0), ("elbow", idx.1), ("wrist", idx.2)] {
        if let Some(p) = k3[i].position {
            m.insert(format!("{name}_camera_m"), json!(p));
        }
    }
    m.insert("shoulder_depth".into(), json!(k3[idx.0].source));
    m.insert("elbow_depth".into(), json!(k3[idx.1].source));
    m.insert("wrist_depth".into(), json!(k3[idx.2].source));
    for (i, r) in a.radii.iter().enumerate() {
        m.insert(format!("radius_{}", i + 1), json!(r));
    }
    m.insert("rank".into(), json!(a.rank));
    m.insert("singular".into(), json!(a.rank < 3));
    m.insert("yoshikawa".into(), json!(a.yoshikawa));
    m.insert(
        "inverse_condition_number".into(),
        json!(a.inverse_condition_number),
    );
    if let Some(c) = a.condition_number {
        m.insert("condition_number".into(), json!(c));
    }
    m.insert("core_a".into(), json!(a.core_a));
    m.insert(
        "axes_a".into(),
        json!(a.axes_a.iter().flatten().collect::<Vec<_>>()),
    );
    m.insert("jacobian_b".into(), json!(a.jacobian_b));
    for d in &a.directions {
        let l = &d.label;
        m.insert(format!("r_{l}"), json!(d.r));
        m.insert(format!("l_{l}"), json!(d.l));
        m.insert(format!("delta_r_{l}_infinite"), json!(d.delta_r.is_none()));
        if let Some(v) = d.delta_r {
            m.insert(format!("delta_r_{l}_rad"), json!(v));
            m.insert(format!("delta_r_{l}_deg"), json!(v.to_degrees()));
        }
        if let Some(v) = d.delta_l {
            m.insert(format!("delta_l_{l}_rad"), json!(v));
            m.insert(format!("delta_l_{l}_deg"), json!(v.to_degrees()));
        }
    }
    m
}

/// A permissive JSON schema derived from an example message (types of its fields).
fn schema_of(title: &str, v: &serde_json::Value) -> serde_json::Value {
    fn ty(v: &serde_json::Value) -> serde_json::Value {
        use serde_json::{json, Value};
        match v {
            Value::Bool(_) => json!({"type": "boolean"}),
            Value::Number(_) => json!({"type": "number"}),
            Value::String(_) => json!({"type": "string"}),
            Value::Array(a) => {
                json!({"type": "array", "items": a.first().map(ty).unwrap_or(json!({}))})
            }
            Value::Object(o) => {
                json!({"type": "object", "properties": o.iter().map(|(k, v)| (k.clone(), ty(v))).collect::<serde_json::Map<_, _>>()})
            }
            Value::Null => json!({}),
        }
    }
    let mut s = ty(v);
    s["title"] = serde_json::Value::String(title.into());
    s
}

fn write_frame(
    session: &mut McapSession,
    out: &FrameOutput,
    images: ImageLogging,
) -> Result<(), SinkError> {
    let ns = out.ns;
    let cam = topics::CAMERA_FRAME;
    if let Some((w, h, rgb)) = &out.color {
        match images {
            ImageLogging::Jpeg => {
                let jpeg = encode_jpeg(*w, *h, rgb).map_err(|e| SinkError::Encode {
                    topic: topics::COLOR_IMAGE.into(),
                    message: e,
                })?;
                session.write_foxglove(topics::COLOR_IMAGE, ns, &fm::jpeg_image(ns, cam, jpeg))?;
            }
            ImageLogging::Raw => session.write_foxglove(
                topics::COLOR_IMAGE,
                ns,
                &fm::rgb8_image(ns, cam, *w, *h, rgb.clone()),
            )?,
            ImageLogging::None => {}
        }
    }
    let i = &out.intrinsics;
    let d = i.coeffs.iter().map(|&c| c as f64).collect();
    // Foxglove knows plumb_bob (Brown-Conrady k1 k2 p1 p2 k3) and rational_polynomial; the
    // RealSense colour models are Brown-Conrady variants with the same coefficient order.
    let model = "plumb_bob";
    session.write_foxglove(
        topics::COLOR_CALIBRATION,
        ns,
        &fm::calibration(
            ns,
            cam,
            i.width,
            i.height,
            i.fx as f64,
            i.fy as f64,
            i.ppx as f64,
            i.ppy as f64,
            model,
            d,
        ),
    )?;
    if let Some(d) = &out.depth {
        let k = &d.intrinsics;
        if d.frame_id != cam {
            session.write_foxglove(
                topics::DEPTH_CALIBRATION,
                ns,
                &fm::calibration(
                    ns,
                    d.frame_id,
                    k.width,
                    k.height,
                    k.fx as f64,
                    k.fy as f64,
                    k.ppx as f64,
                    k.ppy as f64,
                    model,
                    k.coeffs.iter().map(|&c| c as f64).collect(),
                ),
            )?;
        }
        session.write_foxglove(
            topics::DEPTH_IMAGE,
            ns,
            &fm::depth_mm_image(ns, d.frame_id, k.width, k.height, d.mm_le.clone()),
        )?;
    }
    if let Some(k) = &out.keypoints2d {
        session.write_foxglove(topics::KEYPOINTS_2D, ns, &fm::keypoint_annotations(ns, k))?;
    }
    if let Some(k) = &out.keypoints3d {
        session.write_foxglove(topics::SKELETON_3D, ns, &fm::skeleton_scene(ns, cam, k))?;
    }
    if !out.transforms.is_empty() {
        let items: Vec<_> = out
            .transforms
            .iter()
            .map(|(child, t, r)| (cam, child.as_str(), *t, *r))
            .collect();
        session.write_foxglove(topics::TRANSFORMS, ns, &fm::frame_transforms(ns, &items))?;
    }
    for (topic, scene) in &out.scenes {
        session.write_foxglove(topic, ns, scene)?;
    }
    for arm in &out.arms {
        let topic = topics::arm_topic(side_name(arm.side), "assessment");
        let v = serde_json::to_value(arm).map_err(|e| SinkError::Encode {
            topic: topic.clone(),
            message: e.to_string(),
        })?;
        session.write_json(
            &topic,
            "manipulens.ArmAssessment",
            &schema_of("manipulens.ArmAssessment", &v),
            ns,
            &v,
        )?;
    }
    let status =
        serde_json::json!({"frame": out.index, "status": out.status.name(), "reason": out.reason});
    session.write_json(
        topics::FRAME_STATUS,
        "manipulens.FrameStatus",
        &schema_of("manipulens.FrameStatus", &status),
        ns,
        &status,
    )?;
    for (level, msg) in &out.log {
        session.write_foxglove(topics::LOG, ns, &fm::log_line(ns, *level, msg))?;
    }
    if out.status != Status::Assessed && out.status != Status::Skipped {
        let level = if out.status == Status::Partial {
            fm::LogLevel::Info
        } else {
            fm::LogLevel::Warning
        };
        session.write_foxglove(
            topics::LOG,
            ns,
            &fm::log_line(
                ns,
                level,
                &format!("frame {}: {} {}", out.index, out.status.name(), out.reason),
            ),
        )?;
    }
    Ok(())
}

fn encode_jpeg(w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let mat = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(h as i32, w as i32, rgb)
        .map_err(|e| e.to_string())?;
    let mut bgr = Mat::default();
    opencv::imgproc::cvt_color(&mat, &mut bgr, opencv::imgproc::COLOR_RGB2BGR, 0)
        .map_err(|e| e.to_string())?;
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 85]);
    opencv::imgcodecs::imencode(".jpg", &bgr, &mut buf, &params).map_err(|e| e.to_string())?;
    Ok(buf.to_vec())
}

#[cfg(test)]
mod tests {
    use super::depth_to_mm_le;

    fn values(le: &[u8]) -> Vec<u16> {
        le.chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect()
    }

    #[test]
    fn depth_is_logged_in_millimetres() {
        let raw = [0u16, 1, 1234, 65535];
        // D400: 1 mm units, the pixels as they are.
        assert_eq!(values(&depth_to_mm_le(&raw, 0.001)), raw);
        // D405: 0.1 mm units (0.0001 as f32, a hair under), rounded to the nearest millimetre.
        assert_eq!(
            values(&depth_to_mm_le(&[0, 4, 6, 12344, 12346], 0.0001)),
            [0, 0, 1, 1234, 1235]
        );
        // 1 cm units: beyond 65.535 m saturates.
        assert_eq!(values(&depth_to_mm_le(&[7, 7000], 0.01)), [70, 65535]);
    }
}
