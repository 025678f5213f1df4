//! Live RealSense cameras, and SDK playback, through librealsense itself.
//!
//! Why: the file readers cover recordings; a camera needs the SDK. The SDK is loaded at run
//! time ([`ffi`]), so the crate builds and its file readers work without it, and a missing
//! SDK is an error that names what to install. Every way in delivers the same [`RgbdFrame`]s
//! as the file readers, with intrinsics, extrinsics and depth scale from the SDK:
//! * [`LiveSpec::Device`]: a connected camera through an `rs2_pipeline` (colour RGB8 + depth
//!   Z16 at the requested size and rate, accelerometer and gyro when the camera has them),
//!   optionally recorded by the SDK's own recorder (`rs2_config_enable_record_to_file`);
//! * [`LiveSpec::Playback`]: a recording played back by the SDK (`--via-sdk`), not in real
//!   time, so no frame is lost;
//! * [`LiveSpec::Software`]: for tests, an `rs2_software_device` fed with a recording's frames
//!   at their recorded rate (or in lock step with the pipeline), standing in for a camera.
//!
//! Frames reach the source through the SDK's callbacks and a bounded [`intake::Intake`]:
//! a camera's frames that the pipeline cannot keep up with are dropped there, counted and
//! logged, never queued without bound.

pub mod ffi;
pub mod intake;
mod software;

use std::ffi::{c_int, c_void, CString};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use tracing::{debug, info};

use self::ffi::{consts::*, Api, Handle, Profile};
use self::intake::{Incoming, Intake, Next, Payload, Policy};
use super::frame::{Calibration, DepthImage};
use super::pairing::{Pairer, PairingStats};
use super::pixels::{to_depth, to_rgb, ColorEncoding};
use super::{Source, SourceError};
use crate::camera::{DistortionModel, Extrinsics, Intrinsics};

/// Failures of the SDK, or of its absence.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RealSenseError {
    /// The SDK library (or the Python runtime it needs) is not installed.
    #[error("librealsense is not available: {what}; {hint}", hint = ffi::INSTALL_HINT)]
    Missing {
        /// What is missing.
        what: String,
    },
    /// The library is there but is not the SDK expected.
    #[error("cannot load librealsense: {what}")]
    Load {
        /// Why.
        what: String,
    },
    /// A call into the SDK failed.
    #[error("librealsense: {function}({args}): {message}")]
    Sdk {
        /// The SDK function.
        function: String,
        /// Its arguments as the SDK prints them.
        args: String,
        /// The SDK's message.
        message: String,
    },
    /// No camera (or not the one asked for).
    #[error("no RealSense camera {what} (connect one, check `manipulens devices`, or assess a recording instead)")]
    NoDevice {
        /// Which.
        what: String,
    },
    /// The SDK delivered something this crate cannot use.
    #[error("librealsense: {0}")]
    Stream(String),
}

/// What `assess --live` / `--via-sdk` opens.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum LiveSpec {
    /// A connected camera.
    Device {
        /// Its serial number; `None` = the first camera.
        serial: Option<String>,
        /// Colour and depth size and rate.
        width: u32,
        /// Rows.
        height: u32,
        /// Frames per second.
        fps: u32,
        /// Also record the session with the SDK's recorder into this `.bag`.
        record: Option<PathBuf>,
    },
    /// A recording played back by the SDK.
    Playback(PathBuf),
    /// For tests: a software device fed with a recording's frames.
    Software {
        /// The recording (read with this crate's readers).
        path: PathBuf,
        /// Each pair waits until the pipeline took the previous one (no drops), instead of
        /// the recorded rate.
        lockstep: bool,
    },
}

/// The `--live` value that selects the test-only software device: `software:PATH`.
pub const SOFTWARE_PREFIX: &str = "software:";
/// With `software:PATH`, set to `1` to feed in lock step instead of at the recorded rate.
pub const LOCKSTEP_ENV: &str = "MANIPULENS_SOFTWARE_LOCKSTEP";

impl LiveSpec {
    /// The path shown for this source (and in the log's metadata).
    pub fn display_path(&self) -> PathBuf {
        match self {
            LiveSpec::Device { serial, .. } => PathBuf::from(format!(
                "realsense:{}",
                serial.as_deref().unwrap_or("first")
            )),
            LiveSpec::Playback(p) => p.clone(),
            LiveSpec::Software { path, .. } => {
                PathBuf::from(format!("{SOFTWARE_PREFIX}{}", path.display()))
            }
        }
    }

    /// Opens the source.
    pub fn open(&self) -> Result<LiveSource, SourceError> {
        let path = self.display_path();
        let wrap = |e: RealSenseError| SourceError::RealSense {
            path: path.clone(),
            source: e,
        };
        let api = ffi::api().map_err(wrap)?;
        match self {
            LiveSpec::Device {
                serial,
                width,
                height,
                fps,
                record,
            } => open_device(
                api,
                serial.as_deref(),
                (*width, *height, *fps),
                record.as_deref(),
            )
            .map_err(wrap),
            LiveSpec::Playback(file) => open_playback(api, file).map_err(wrap),
            LiveSpec::Software {
                path: file,
                lockstep,
            } => software::open(api, file, *lockstep, &path),
        }
    }
}

/// An SDK object released by its `rs2_delete_*` function.
pub(crate) struct Owned {
    handle: Handle,
    delete: unsafe extern "C" fn(Handle),
}

impl Owned {
    /// Takes ownership of `handle` (null is refused as an SDK failure).
    fn new(
        handle: Handle,
        delete: unsafe extern "C" fn(Handle),
        what: &str,
    ) -> Result<Owned, RealSenseError> {
        if handle.is_null() {
            return Err(RealSenseError::Stream(format!(
                "{what}: the SDK returned nothing"
            )));
        }
        Ok(Owned { handle, delete })
    }

    fn get(&self) -> Handle {
        self.handle
    }
}

impl Drop for Owned {
    fn drop(&mut self) {
        // SAFETY: the handle came from the SDK with this deleter and is released once.
        unsafe { (self.delete)(self.handle) }
    }
}

// SAFETY: SDK objects may be used and released from any thread.
unsafe impl Send for Owned {}

impl std::fmt::Debug for Owned {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Owned({:p})", self.handle)
    }
}

fn cstring(s: &str) -> Result<CString, RealSenseError> {
    CString::new(s).map_err(|_| RealSenseError::Stream(format!("{s:?} contains a NUL byte")))
}

fn path_cstring(p: &Path) -> Result<CString, RealSenseError> {
    cstring(&p.to_string_lossy())
}

/// A connected camera, as `manipulens devices` lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviceInfo {
    /// Product name.
    pub name: String,
    /// Serial number.
    pub serial: String,
    /// Firmware version.
    pub firmware: String,
    /// USB type ("3.2" …); empty when the device does not tell.
    pub usb_type: String,
    /// Product line ("D400" …).
    pub product_line: String,
    /// Whether it has an IMU (accelerometer and gyro).
    pub imu: bool,
}

/// The connected cameras.
pub fn list_devices() -> Result<Vec<DeviceInfo>, RealSenseError> {
    let api = ffi::api()?;
    let ctx = context(api)?;
    let list = Owned::new(
        api.check(|e| unsafe { (api.rs2_query_devices)(ctx.get(), e) })?,
        api.rs2_delete_device_list,
        "rs2_query_devices",
    )?;
    let n = api.check(|e| unsafe { (api.rs2_get_device_count)(list.get(), e) })?;
    (0..n)
        .map(|i| {
            let dev = Owned::new(
                api.check(|e| unsafe { (api.rs2_create_device)(list.get(), i, e) })?,
                api.rs2_delete_device,
                "rs2_create_device",
            )?;
            Ok(DeviceInfo {
                name: device_info(api, &dev, INFO_NAME)?,
                serial: device_info(api, &dev, INFO_SERIAL)?,
                firmware: device_info(api, &dev, INFO_FIRMWARE)?,
                usb_type: device_info(api, &dev, INFO_USB_TYPE)?,
                product_line: device_info(api, &dev, INFO_PRODUCT_LINE)?,
                imu: has_motion_sensor(api, &dev)?,
            })
        })
        .collect()
}

fn context(api: &Api) -> Result<Owned, RealSenseError> {
    Owned::new(
        api.check(|e| unsafe { (api.rs2_create_context)(ffi::API_VERSION, e) })?,
        api.rs2_delete_context,
        "rs2_create_context",
    )
}

/// A camera-info string; empty when the device does not support it.
fn device_info(api: &Api, dev: &Owned, info: c_int) -> Result<String, RealSenseError> {
    let supported = api.check(|e| unsafe { (api.rs2_supports_device_info)(dev.get(), info, e) })?;
    if supported == 0 {
        return Ok(String::new());
    }
    let p = api.check(|e| unsafe { (api.rs2_get_device_info)(dev.get(), info, e) })?;
    // SAFETY: the string belongs to the device, alive here.
    Ok(unsafe { ffi::string(p) })
}

fn has_motion_sensor(api: &Api, dev: &Owned) -> Result<bool, RealSenseError> {
    let list = Owned::new(
        api.check(|e| unsafe { (api.rs2_query_sensors)(dev.get(), e) })?,
        api.rs2_delete_sensor_list,
        "rs2_query_sensors",
    )?;
    let n = api.check(|e| unsafe { (api.rs2_get_sensors_count)(list.get(), e) })?;
    for i in 0..n {
        let s = Owned::new(
            api.check(|e| unsafe { (api.rs2_create_sensor)(list.get(), i, e) })?,
            api.rs2_delete_sensor,
            "rs2_create_sensor",
        )?;
        let m = api.check(|e| unsafe {
            (api.rs2_is_sensor_extendable_to)(s.get(), EXT_MOTION_SENSOR, e)
        })?;
        if m != 0 {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Frames waiting for the pipeline, at most (a camera's newest frames replace older ones).
const LIVE_QUEUE: usize = 2;
/// How long without a frame before a camera counts as stalled.
const STALL: Duration = Duration::from_secs(5);

/// The SDK's pipeline and what it needs to stay alive.
struct PipelineRun {
    pipe: Owned,
    _profile: Owned,
    _config: Owned,
    /// The playback device (`--via-sdk`), to tell the end of the file.
    playback: Option<Owned>,
    _ctx: Owned,
    stopped: bool,
    /// The thread pulling a playback's framesets, and its stop flag.
    puller: Option<(
        std::thread::JoinHandle<()>,
        Arc<std::sync::atomic::AtomicBool>,
    )>,
}

/// Raw SDK handles handed to a thread of ours.
pub(crate) struct Sendable<T>(pub(crate) T);
// SAFETY: SDK objects may be used from any thread; each such thread is joined before the
// objects are released.
unsafe impl<T> Send for Sendable<T> {}

/// The playback thread: framesets from the pipeline into the intake until the file ends.
fn pull(
    api: &Api,
    pipe: Handle,
    dev: Handle,
    intake: &Intake,
    stop: &std::sync::atomic::AtomicBool,
) {
    // The status reads "stopped" for a moment before the playback starts.
    let started = Instant::now();
    let mut playing = false;
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        let mut frame: Handle = std::ptr::null_mut();
        let got = api
            .check(|e| unsafe { (api.rs2_pipeline_try_wait_for_frames)(pipe, &mut frame, 100, e) });
        match got {
            Ok(0) => {
                let status =
                    api.check(|e| unsafe { (api.rs2_playback_device_get_current_status)(dev, e) });
                let stopped = status.map_or(true, |s| s == PLAYBACK_STOPPED);
                if stopped && (playing || started.elapsed() > STALL) {
                    break;
                }
                playing |= !stopped;
            }
            Ok(_) if !frame.is_null() => {
                playing = true;
                let r = convert(api, frame, Instant::now());
                // SAFETY: the frameset is ours to release.
                unsafe { (api.rs2_release_frame)(frame) };
                match r {
                    Ok(frames) => intake.push(frames),
                    Err(e) => {
                        intake.fail(e.to_string());
                        return;
                    }
                }
            }
            Ok(_) => {}
            Err(e) => {
                intake.fail(e.to_string());
                return;
            }
        }
    }
    intake.finish();
}

impl PipelineRun {
    fn stop(&mut self, api: &Api) {
        if let Some((thread, stop)) = self.puller.take() {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
            let _ = thread.join();
        }
        if !self.stopped {
            self.stopped = true;
            if let Err(e) = api.check(|e| unsafe { (api.rs2_pipeline_stop)(self.pipe.get(), e) }) {
                debug!("stopping the pipeline: {e}");
            }
        }
    }
}

/// How the frames are produced.
enum Runner {
    Pipeline(PipelineRun),
    Software(software::Feeder),
}

/// A [`Source`] fed by librealsense (see the module docs).
pub struct LiveSource {
    runner: Runner,
    intake: Arc<Intake>,
    calibration: Arc<Calibration>,
    path: PathBuf,
    format: &'static str,
    ended: bool,
    duration_ns: Option<u64>,
}

impl std::fmt::Debug for LiveSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSource")
            .field("path", &self.path)
            .field("format", &self.format)
            .finish_non_exhaustive()
    }
}

impl LiveSource {
    /// The live counters (pairs formed, delivered, dropped).
    pub fn counts(&self) -> intake::LiveCounts {
        self.intake.counts()
    }

    /// Pairs the pipeline may wait behind, at most.
    pub fn queue_capacity(&self) -> usize {
        self.intake.capacity()
    }

    fn stop(&mut self) {
        self.intake.close();
        if let Ok(api) = ffi::api() {
            match &mut self.runner {
                Runner::Pipeline(p) => p.stop(api),
                Runner::Software(s) => s.stop(api),
            }
        }
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        // Callbacks end before the intake they write into can go.
        self.stop();
    }
}

impl Source for LiveSource {
    fn next_frame(&mut self) -> Result<Option<super::RgbdFrame>, SourceError> {
        if self.ended {
            return Ok(None);
        }
        let mut waited = Duration::ZERO;
        let step = Duration::from_millis(100);
        loop {
            match self.intake.pop(step) {
                Next::Frame(f) => return Ok(Some(*f)),
                Next::End => {
                    self.ended = true;
                    return Ok(None);
                }
                Next::Failed(what) => {
                    self.ended = true;
                    return Err(SourceError::RealSense {
                        path: self.path.clone(),
                        source: RealSenseError::Stream(what),
                    });
                }
                Next::Timeout => {
                    waited += step;
                    let camera = matches!(&self.runner, Runner::Pipeline(p) if p.puller.is_none());
                    if waited >= STALL && camera {
                        self.ended = true;
                        return Err(SourceError::RealSense {
                            path: self.path.clone(),
                            source: RealSenseError::Stream(format!(
                                "no frames for {} s",
                                STALL.as_secs()
                            )),
                        });
                    }
                }
            }
        }
    }

    fn calibration(&self) -> &Arc<Calibration> {
        &self.calibration
    }

    fn stats(&self) -> PairingStats {
        self.intake.stats()
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn format_name(&self) -> &'static str {
        self.format
    }

    fn progress(&self) -> Option<f64> {
        let d = self.duration_ns.filter(|d| *d > 0)?;
        let Runner::Pipeline(PipelineRun {
            playback: Some(dev),
            ..
        }) = &self.runner
        else {
            return None;
        };
        let api = ffi::api().ok()?;
        let pos = api
            .check(|e| unsafe { (api.rs2_playback_get_position)(dev.get(), e) })
            .ok()?;
        Some((pos as f64 / d as f64).clamp(0.0, 1.0))
    }
}

/// The callback the SDK calls with each frameset (or lone frame): converted, then queued.
///
/// # Safety
/// `user` is the `Arc<Intake>` pointer given at start, alive until the stream is stopped.
unsafe extern "C" fn on_frames(frame: Handle, user: *mut c_void) {
    // Nothing may unwind into the SDK.
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let intake = &*(user as *const Intake);
        let Ok(api) = ffi::api() else {
            return;
        };
        let arrived = Instant::now();
        match convert(api, frame, arrived) {
            Ok(frames) => intake.push(frames),
            Err(e) => intake.fail(e.to_string()),
        }
        (api.rs2_release_frame)(frame);
    }));
}

/// The frames of a frameset (or one lone frame), converted.
fn convert(api: &Api, frame: Handle, arrived: Instant) -> Result<Vec<Incoming>, RealSenseError> {
    let composite =
        api.check(|e| unsafe { (api.rs2_is_frame_extendable_to)(frame, EXT_COMPOSITE_FRAME, e) })?;
    if composite == 0 {
        return Ok(convert_one(api, frame, arrived)?.into_iter().collect());
    }
    let n = api.check(|e| unsafe { (api.rs2_embedded_frames_count)(frame, e) })?;
    let mut out = Vec::with_capacity(n.max(0) as usize);
    for i in 0..n {
        let f = api.check(|e| unsafe { (api.rs2_extract_frame)(frame, i, e) })?;
        if f.is_null() {
            continue;
        }
        let r = convert_one(api, f, arrived);
        // SAFETY: extract_frame added a reference, released here.
        unsafe { (api.rs2_release_frame)(f) };
        out.extend(r?);
    }
    Ok(out)
}

/// A profile's stream type, format, fps.
fn profile_data(api: &Api, p: Profile) -> Result<(c_int, c_int, c_int), RealSenseError> {
    let (mut stream, mut format, mut index, mut uid, mut fps) = (0, 0, 0, 0, 0);
    api.check(|e| unsafe {
        (api.rs2_get_stream_profile_data)(
            p,
            &mut stream,
            &mut format,
            &mut index,
            &mut uid,
            &mut fps,
            e,
        )
    })?;
    Ok((stream, format, fps))
}

/// One frame converted: colour to RGB8, depth raw with its units, motion as xyz.
fn convert_one(api: &Api, f: Handle, arrived: Instant) -> Result<Option<Incoming>, RealSenseError> {
    let profile = api.check(|e| unsafe { (api.rs2_get_frame_stream_profile)(f, e) })?;
    let (stream, format, _) = profile_data(api, profile)?;
    let t = api.check(|e| unsafe { (api.rs2_get_frame_timestamp)(f, e) })?;
    let number = api.check(|e| unsafe { (api.rs2_get_frame_number)(f, e) })?;
    let data = api.check(|e| unsafe { (api.rs2_get_frame_data)(f, e) })?;
    // A software device's frames report no data size: it follows from the stream.
    let reported = api.check(|e| unsafe { (api.rs2_get_frame_data_size)(f, e) })?;
    let payload = match stream {
        STREAM_COLOR | STREAM_DEPTH => {
            let w = api.check(|e| unsafe { (api.rs2_get_frame_width)(f, e) })?;
            let h = api.check(|e| unsafe { (api.rs2_get_frame_height)(f, e) })?;
            let stride = api.check(|e| unsafe { (api.rs2_get_frame_stride_in_bytes)(f, e) })?;
            let (w, h, stride) = (w.max(0) as u32, h.max(0) as u32, stride.max(0) as u32);
            let size = if reported > 0 {
                reported as usize
            } else {
                stride as usize * h as usize
            };
            let Some(bytes) = frame_bytes(data, size) else {
                debug!(stream, number, "a frame without data");
                return Ok(None);
            };
            let name = api.format_name(format);
            if stream == STREAM_COLOR {
                let enc = ColorEncoding::parse(&name).ok_or_else(|| {
                    RealSenseError::Stream(format!("colour format {name} is not supported"))
                })?;
                Payload::Color(to_rgb(enc, bytes, w, h, stride).map_err(RealSenseError::Stream)?)
            } else {
                if format != FORMAT_Z16 {
                    return Err(RealSenseError::Stream(format!(
                        "depth format {name} (expected Z16)"
                    )));
                }
                let scale = api.check(|e| unsafe { (api.rs2_depth_frame_get_units)(f, e) })?;
                Payload::Depth(DepthImage {
                    width: w,
                    height: h,
                    data: to_depth(bytes, w, h, stride, false).map_err(RealSenseError::Stream)?,
                    scale,
                })
            }
        }
        STREAM_ACCEL | STREAM_GYRO if format == FORMAT_MOTION_XYZ32F => {
            let size = if reported > 0 { reported as usize } else { 12 };
            let Some(bytes) = frame_bytes(data, size).filter(|b| b.len() >= 12) else {
                debug!(stream, number, "a motion frame without data");
                return Ok(None);
            };
            let v =
                |k: usize| f32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
            let xyz = [v(0), v(4), v(8)];
            if stream == STREAM_ACCEL {
                Payload::Accel(xyz)
            } else {
                Payload::Gyro(xyz)
            }
        }
        _ => return Ok(None),
    };
    Ok(Some(Incoming {
        t,
        number,
        arrived,
        payload,
    }))
}

/// The bytes of a frame's buffer, `None` when there are none.
fn frame_bytes<'f>(data: *const c_void, size: usize) -> Option<&'f [u8]> {
    if data.is_null() || size == 0 {
        return None;
    }
    // SAFETY: the SDK's frame buffer of `size` bytes, alive while its frame is held (the
    // caller holds it for as long as it uses the slice).
    Some(unsafe { std::slice::from_raw_parts(data as *const u8, size) })
}

/// Intrinsics of a video profile in this crate's type.
fn intrinsics(api: &Api, p: Profile) -> Result<Intrinsics, RealSenseError> {
    let mut k = ffi::Rs2Intrinsics::default();
    api.check(|e| unsafe { (api.rs2_get_video_stream_intrinsics)(p, &mut k, e) })?;
    let name = api.distortion_name(k.model);
    Ok(Intrinsics {
        width: k.width.max(0) as u32,
        height: k.height.max(0) as u32,
        fx: k.fx,
        fy: k.fy,
        ppx: k.ppx,
        ppy: k.ppy,
        model: DistortionModel::parse(&name)
            .map_err(|_| RealSenseError::Stream(format!("distortion model {name:?}")))?,
        coeffs: k.coeffs,
    })
}

/// The calibration of the depth and colour profiles, and the pairing tolerance of their rates.
fn calibration_of(
    api: &Api,
    depth: Profile,
    color: Profile,
) -> Result<(Calibration, f64), RealSenseError> {
    let mut x = ffi::Rs2Extrinsics::default();
    api.check(|e| unsafe { (api.rs2_get_extrinsics)(depth, color, &mut x, e) })?;
    let (_, _, dfps) = profile_data(api, depth)?;
    let (_, _, cfps) = profile_data(api, color)?;
    let calib = Calibration {
        color: intrinsics(api, color)?,
        depth: intrinsics(api, depth)?,
        depth_to_color: Extrinsics {
            rotation: x.rotation,
            translation: x.translation,
        },
        depth_aligned_to_color: false,
    };
    let tol = Pairer::<(), ()>::tolerance_for_fps(cfps.max(0) as u32, dfps.max(0) as u32);
    Ok((calib, tol))
}

/// The stream profiles of a pipeline profile.
fn stream_list(api: &Api, profile: &Owned) -> Result<Owned, RealSenseError> {
    Owned::new(
        api.check(|e| unsafe { (api.rs2_pipeline_profile_get_streams)(profile.get(), e) })?,
        api.rs2_delete_stream_profiles_list,
        "rs2_pipeline_profile_get_streams",
    )
}

/// The depth and the colour profile of a profile list (valid while the list is).
fn depth_and_color(api: &Api, list: &Owned) -> Result<(Profile, Profile), RealSenseError> {
    let n = api.check(|e| unsafe { (api.rs2_get_stream_profiles_count)(list.get(), e) })?;
    let (mut depth, mut color) = (None, None);
    let mut found = Vec::new();
    for i in 0..n {
        let p = api.check(|e| unsafe { (api.rs2_get_stream_profile)(list.get(), i, e) })?;
        let (stream, format, _) = profile_data(api, p)?;
        found.push(format!("stream {stream} {}", api.format_name(format)));
        match stream {
            STREAM_DEPTH => depth = depth.or(Some(p)),
            STREAM_COLOR => color = color.or(Some(p)),
            _ => {}
        }
    }
    match (depth, color) {
        (Some(d), Some(c)) => Ok((d, c)),
        _ => Err(RealSenseError::Stream(format!(
            "colour and depth are needed; the streams are {}",
            found.join(", ")
        ))),
    }
}

/// Starts `config` on a pipeline with frames into a new intake. The configuration is resolved
/// first, so that the intake knows the calibration before the first frame arrives.
fn start_pipeline(
    api: &'static Api,
    ctx: Owned,
    config: Owned,
    policy: Policy,
    playback: bool,
    path: PathBuf,
    format: &'static str,
) -> Result<LiveSource, RealSenseError> {
    let pipe = Owned::new(
        api.check(|e| unsafe { (api.rs2_create_pipeline)(ctx.get(), e) })?,
        api.rs2_delete_pipeline,
        "rs2_create_pipeline",
    )?;
    let resolved = Owned::new(
        api.check(|e| unsafe { (api.rs2_config_resolve)(config.get(), pipe.get(), e) })?,
        api.rs2_delete_pipeline_profile,
        "rs2_config_resolve",
    )?;
    let (calibration, tol) = {
        let list = stream_list(api, &resolved)?;
        let (depth, color) = depth_and_color(api, &list)?;
        calibration_of(api, depth, color)?
    };
    if playback {
        // Not in real time from the first frame on: the pipeline reuses the resolved device.
        let dev = Owned::new(
            api.check(|e| unsafe { (api.rs2_pipeline_profile_get_device)(resolved.get(), e) })?,
            api.rs2_delete_device,
            "rs2_pipeline_profile_get_device",
        )?;
        api.check(|e| unsafe { (api.rs2_playback_device_set_real_time)(dev.get(), 0, e) })?;
    }
    let calibration = Arc::new(calibration);
    let intake = Arc::new(Intake::new(
        LIVE_QUEUE,
        policy,
        tol,
        Arc::clone(&calibration),
    ));
    // A camera calls back with each frameset, straight into the intake (where drops are
    // counted); a playback is pulled by a thread of ours, since the SDK's non-real-time
    // playback stalls behind a callback.
    let started = if playback {
        api.check(|e| unsafe { (api.rs2_pipeline_start_with_config)(pipe.get(), config.get(), e) })
    } else {
        api.check(|e| unsafe {
            (api.rs2_pipeline_start_with_config_and_callback)(
                pipe.get(),
                config.get(),
                on_frames,
                Arc::as_ptr(&intake) as *mut c_void,
                e,
            )
        })
    };
    let profile = Owned::new(
        started?,
        api.rs2_delete_pipeline_profile,
        "rs2_pipeline_start_with_config",
    )?;
    drop(resolved);
    let mut run = PipelineRun {
        pipe,
        _profile: profile,
        _config: config,
        playback: None,
        _ctx: ctx,
        stopped: false,
        puller: None,
    };
    let mut duration_ns = None;
    if playback {
        let dev = match api
            .check(|e| unsafe { (api.rs2_pipeline_profile_get_device)(run._profile.get(), e) })
            .and_then(|d| Owned::new(d, api.rs2_delete_device, "rs2_pipeline_profile_get_device"))
            .and_then(|d| {
                api.check(|e| unsafe { (api.rs2_playback_device_set_real_time)(d.get(), 0, e) })
                    .map(|()| d)
            }) {
            Ok(d) => d,
            Err(e) => {
                run.stop(api);
                return Err(e);
            }
        };
        duration_ns = api
            .check(|e| unsafe { (api.rs2_playback_get_duration)(dev.get(), e) })
            .ok();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let handles = Sendable((run.pipe.get(), dev.get()));
        let (pull_intake, pull_stop) = (Arc::clone(&intake), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("sdk-playback".into())
            .spawn(move || {
                let handles = handles;
                pull(api, handles.0 .0, handles.0 .1, &pull_intake, &pull_stop)
            });
        run.playback = Some(dev);
        match thread {
            Ok(t) => run.puller = Some((t, stop)),
            Err(e) => {
                run.stop(api);
                return Err(RealSenseError::Stream(format!(
                    "cannot start the playback thread: {e}"
                )));
            }
        }
    }
    Ok(LiveSource {
        runner: Runner::Pipeline(run),
        intake,
        calibration,
        path,
        format,
        ended: false,
        duration_ns,
    })
}

fn open_playback(api: &'static Api, file: &Path) -> Result<LiveSource, RealSenseError> {
    if !file.is_file() {
        return Err(RealSenseError::Stream(format!(
            "{}: no such file",
            file.display()
        )));
    }
    let ctx = context(api)?;
    let config = new_config(api)?;
    let name = path_cstring(file)?;
    api.check(|e| unsafe {
        (api.rs2_config_enable_device_from_file_repeat_option)(config.get(), name.as_ptr(), 0, e)
    })?;
    info!(file = %file.display(), "playing back through librealsense");
    start_pipeline(
        api,
        ctx,
        config,
        Policy::Block,
        true,
        file.to_path_buf(),
        "librealsense playback",
    )
}

fn new_config(api: &Api) -> Result<Owned, RealSenseError> {
    Owned::new(
        api.check(|e| unsafe { (api.rs2_create_config)(e) })?,
        api.rs2_delete_config,
        "rs2_create_config",
    )
}

fn open_device(
    api: &'static Api,
    serial: Option<&str>,
    (width, height, fps): (u32, u32, u32),
    record: Option<&Path>,
) -> Result<LiveSource, RealSenseError> {
    let ctx = context(api)?;
    let devices = list_devices()?;
    let dev = match serial {
        Some(s) => devices.iter().find(|d| d.serial == s),
        None => devices.first(),
    }
    .ok_or_else(|| RealSenseError::NoDevice {
        what: match serial {
            Some(s) => format!(
                "with serial {s} (connected: {})",
                if devices.is_empty() {
                    "none".to_string()
                } else {
                    devices
                        .iter()
                        .map(|d| d.serial.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ),
            None => "is connected".into(),
        },
    })?;
    let config = new_config(api)?;
    let s = cstring(&dev.serial)?;
    api.check(|e| unsafe { (api.rs2_config_enable_device)(config.get(), s.as_ptr(), e) })?;
    let (w, h, r) = (width as c_int, height as c_int, fps as c_int);
    for (stream, format) in [(STREAM_DEPTH, FORMAT_Z16), (STREAM_COLOR, FORMAT_RGB8)] {
        api.check(|e| unsafe {
            (api.rs2_config_enable_stream)(config.get(), stream, -1, w, h, format, r, e)
        })?;
    }
    if dev.imu {
        for stream in [STREAM_ACCEL, STREAM_GYRO] {
            api.check(|e| unsafe {
                (api.rs2_config_enable_stream)(
                    config.get(),
                    stream,
                    -1,
                    0,
                    0,
                    FORMAT_MOTION_XYZ32F,
                    0,
                    e,
                )
            })?;
        }
    }
    if let Some(file) = record {
        let f = path_cstring(file)?;
        api.check(|e| unsafe {
            (api.rs2_config_enable_record_to_file)(config.get(), f.as_ptr(), e)
        })?;
        info!(file = %file.display(), "recording with the SDK's recorder");
    }
    info!(name = %dev.name, serial = %dev.serial, firmware = %dev.firmware, usb = %dev.usb_type,
        width, height, fps, imu = dev.imu, "streaming from the camera");
    start_pipeline(
        api,
        ctx,
        config,
        Policy::DropOldest,
        false,
        PathBuf::from(format!("realsense:{}", dev.serial)),
        "librealsense camera",
    )
}
