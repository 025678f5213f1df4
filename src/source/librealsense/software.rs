//! The test stand-in for a camera: an `rs2_software_device` fed with a recording's frames.
//!
//! Why: the live path (SDK callbacks, the SDK's syncer, the bounded intake, the drops) needs
//! a camera to run; the software device is librealsense's own way to have one without
//! hardware. Its sensors (depth Z16, colour RGB8, accelerometer and gyro when recorded) carry
//! the recording's calibration, extrinsics and depth units; a feeder thread injects each pair
//! (motion samples first) at the recorded rate, or in lock step with the pipeline. Colour and
//! depth go through the SDK's sync block (the device's matcher), and its framesets reach the
//! same callback a camera's pipeline uses; motion samples reach it directly.

use std::ffi::{c_int, c_void};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tracing::{debug, warn};

use super::ffi::{self, consts::*, Api, Handle, Profile};
use super::intake::{Intake, Policy};
use super::{cstring, on_frames, LiveSource, Owned, RealSenseError, Runner, Sendable, LIVE_QUEUE};
use crate::source::frame::{Calibration, RgbdFrame};
use crate::source::{self as source_mod, SourceError};

/// The software device, its sensors and the feeder thread.
pub(super) struct Feeder {
    sensors: Vec<(Owned, bool)>,
    block: Owned,
    _device: Owned,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    stopped: bool,
}

impl Feeder {
    pub(super) fn stop(&mut self, api: &Api) {
        if self.stopped {
            return;
        }
        self.stopped = true;
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        for (s, started) in &self.sensors {
            if *started {
                for (name, f) in [("rs2_stop", api.rs2_stop), ("rs2_close", api.rs2_close)] {
                    if let Err(e) = api.check(|e| unsafe { f(s.get(), e) }) {
                        debug!("{name}: {e}");
                    }
                }
            }
        }
        let _ = &self.block;
    }
}

/// The callback of the software sensors: each frame into the sync block.
///
/// # Safety
/// `user` is the sync block, alive until the sensors are stopped.
unsafe extern "C" fn on_sensor_frame(frame: Handle, user: *mut c_void) {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let Ok(api) = ffi::api() else {
            return;
        };
        // The block takes the frame's ownership, also on failure.
        if let Err(e) = api.check(|e| (api.rs2_process_frame)(user, frame, e)) {
            warn!("software device: {e}");
        }
    }));
}

fn to_rs2_intrinsics(k: &crate::camera::Intrinsics) -> ffi::Rs2Intrinsics {
    use crate::camera::DistortionModel as D;
    ffi::Rs2Intrinsics {
        width: k.width as c_int,
        height: k.height as c_int,
        ppx: k.ppx,
        ppy: k.ppy,
        fx: k.fx,
        fy: k.fy,
        // rs2_distortion's order (checked by name in the loader's distortion_name).
        model: match k.model {
            D::None => 0,
            D::ModifiedBrownConrady => 1,
            D::InverseBrownConrady => 2,
            D::FTheta => 3,
            D::BrownConrady => 4,
            D::KannalaBrandt4 => 5,
        },
        coeffs: k.coeffs,
    }
}

/// A copy of `bytes` the SDK frees with `free` when it is done with the frame.
fn sdk_copy(bytes: &[u8]) -> *mut c_void {
    // SAFETY: malloc of at least one byte; the copy stays inside it.
    unsafe {
        let p = libc::malloc(bytes.len().max(1));
        if !p.is_null() {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), p as *mut u8, bytes.len());
        }
        p
    }
}

unsafe extern "C" fn sdk_free(p: *mut c_void) {
    libc::free(p)
}

/// Opens the software device for the recording at `file`.
pub(super) fn open(
    api: &'static Api,
    file: &Path,
    lockstep: bool,
    shown: &Path,
) -> Result<LiveSource, SourceError> {
    let wrap = |e: RealSenseError| SourceError::RealSense {
        path: shown.to_path_buf(),
        source: e,
    };
    let mut reader = source_mod::open(file)?;
    let first = reader.next_frame()?;
    let calib: Arc<Calibration> = reader.calibration().clone();
    let imu = first
        .as_ref()
        .is_some_and(|f| !f.accel.is_empty() || !f.gyro.is_empty());
    // The recorded rate, from the reader's pairing tolerance (half a frame period).
    let tol = reader.stats().tolerance_ms;
    let fps = if tol > 0.0 {
        (500.0 / tol).round() as c_int
    } else {
        30
    };
    let device = Owned::new(
        api.check(|e| unsafe { (api.rs2_create_software_device)(e) })
            .map_err(wrap)?,
        api.rs2_delete_device,
        "rs2_create_software_device",
    )
    .map_err(wrap)?;
    let dev = device.get();
    let add_sensor = |name: &str| -> Result<Owned, RealSenseError> {
        let n = cstring(name)?;
        // Sensors belong to the device; `rs2_delete_sensor` releases only the handle.
        Owned::new(
            api.check(|e| unsafe { (api.rs2_software_device_add_sensor)(dev, n.as_ptr(), e) })?,
            api.rs2_delete_sensor,
            "rs2_software_device_add_sensor",
        )
    };
    let build = || -> Result<_, RealSenseError> {
        for (info, value) in [
            (INFO_NAME, "Software Device (manipulens test camera)"),
            (INFO_SERIAL, "software"),
        ] {
            let v = cstring(value)?;
            api.check(|e| unsafe {
                (api.rs2_software_device_register_info)(dev, info, v.as_ptr(), e)
            })?;
        }
        let depth_sensor = add_sensor("Stereo Module")?;
        let color_sensor = add_sensor("RGB Camera")?;
        let video = |sensor: &Owned, stream, uid, k: &crate::camera::Intrinsics, bpp, format| {
            api.check(|e| unsafe {
                (api.rs2_software_sensor_add_video_stream_ex)(
                    sensor.get(),
                    ffi::Rs2VideoStream {
                        stream,
                        index: 0,
                        uid,
                        width: k.width as c_int,
                        height: k.height as c_int,
                        fps,
                        bpp,
                        format,
                        intrinsics: to_rs2_intrinsics(k),
                    },
                    1,
                    e,
                )
            })
        };
        let depth_profile = video(&depth_sensor, STREAM_DEPTH, 1, &calib.depth, 2, FORMAT_Z16)?;
        let color_profile = video(&color_sensor, STREAM_COLOR, 2, &calib.color, 3, FORMAT_RGB8)?;
        let scale = first.as_ref().map_or(0.001, |f| f.depth.scale);
        api.check(|e| unsafe {
            (api.rs2_software_sensor_add_read_only_option)(
                depth_sensor.get(),
                OPTION_DEPTH_UNITS,
                scale,
                e,
            )
        })?;
        let x = calib.depth_to_color;
        api.check(|e| unsafe {
            (api.rs2_register_extrinsics)(
                depth_profile,
                color_profile,
                ffi::Rs2Extrinsics {
                    rotation: x.rotation,
                    translation: x.translation,
                },
                e,
            )
        })?;
        let mut sensors = vec![
            (depth_sensor, vec![depth_profile]),
            (color_sensor, vec![color_profile]),
        ];
        let mut motion = None;
        if imu {
            let m = add_sensor("Motion Module")?;
            let add = |stream, uid| {
                api.check(|e| unsafe {
                    (api.rs2_software_sensor_add_motion_stream_ex)(
                        m.get(),
                        ffi::Rs2MotionStream {
                            stream,
                            index: 0,
                            uid,
                            fps: 200,
                            format: FORMAT_MOTION_XYZ32F,
                            intrinsics: ffi::Rs2MotionIntrinsics::default(),
                        },
                        1,
                        e,
                    )
                })
            };
            let accel = add(STREAM_ACCEL, 3)?;
            let gyro = add(STREAM_GYRO, 4)?;
            motion = Some((accel, gyro));
            sensors.push((m, vec![accel, gyro]));
        }
        api.check(|e| unsafe {
            (api.rs2_software_device_create_matcher)(dev, MATCHER_DEFAULT, e)
        })?;
        let block = Owned::new(
            api.check(|e| unsafe { (api.rs2_create_sync_processing_block)(e) })?,
            api.rs2_delete_processing_block,
            "rs2_create_sync_processing_block",
        )?;
        Ok((sensors, depth_profile, color_profile, motion, block))
    };
    let (sensors, depth_profile, color_profile, motion, block) = build().map_err(wrap)?;
    // The calibration as the SDK reports it for the streams just made.
    let (sdk_calib, tol) =
        super::calibration_of(api, depth_profile, color_profile).map_err(wrap)?;
    let calibration = Arc::new(sdk_calib);
    let policy = if lockstep {
        Policy::Block
    } else {
        Policy::DropOldest
    };
    let intake = Arc::new(Intake::new(
        LIVE_QUEUE,
        policy,
        tol,
        Arc::clone(&calibration),
    ));
    let mut feeder = Feeder {
        sensors: Vec::new(),
        block,
        _device: device,
        stop: Arc::new(AtomicBool::new(false)),
        thread: None,
        stopped: false,
    };
    let start = || -> Result<(), RealSenseError> {
        api.check(|e| unsafe {
            (api.rs2_start_processing_fptr)(
                feeder.block.get(),
                on_frames,
                Arc::as_ptr(&intake) as *mut c_void,
                e,
            )
        })?;
        Ok(())
    };
    start().map_err(wrap)?;
    for (k, (sensor, profiles)) in sensors.into_iter().enumerate() {
        // Colour and depth go through the SDK's syncer; motion samples straight to the
        // intake (in the syncer they would wait for the next sample, holding the last pair).
        let (callback, user): (ffi::FrameCallback, *mut c_void) = if k < 2 {
            (on_sensor_frame, feeder.block.get())
        } else {
            (on_frames, Arc::as_ptr(&intake) as *mut c_void)
        };
        let opened = api
            .check(|e| unsafe {
                (api.rs2_open_multiple)(sensor.get(), profiles.as_ptr(), profiles.len() as c_int, e)
            })
            .and_then(|()| {
                api.check(|e| unsafe { (api.rs2_start)(sensor.get(), callback, user, e) })
            });
        let ok = opened.is_ok();
        feeder.sensors.push((sensor, ok));
        if let Err(e) = opened {
            feeder.stop(api);
            return Err(wrap(e));
        }
    }
    let streams = Sendable((
        feeder
            .sensors
            .iter()
            .map(|(s, _)| s.get())
            .collect::<Vec<Handle>>(),
        depth_profile,
        color_profile,
        motion,
    ));
    let stop = Arc::clone(&feeder.stop);
    let feed_intake = Arc::clone(&intake);
    let thread = std::thread::Builder::new()
        .name("software-device".into())
        .spawn(move || {
            let streams = streams;
            let (sensors, depth_profile, color_profile, motion) = streams.0;
            let mut feed = Feed {
                api,
                sensors,
                depth_profile,
                color_profile,
                motion,
                intake: &feed_intake,
                stop: &stop,
                lockstep,
                injected: 0,
                clock: None,
            };
            let mut next = first;
            while let Some(frame) = next {
                if stop.load(Ordering::SeqCst) || !feed.inject(&frame) {
                    break;
                }
                next = match reader.next_frame() {
                    Ok(f) => f,
                    Err(e) => {
                        feed_intake.fail(crate::error_chain(&e));
                        None
                    }
                };
            }
            // The last pair may still be on its way through the SDK's threads.
            feed.wait_delivered(feed.injected, Duration::from_millis(500));
            feed_intake.finish();
        })
        .map_err(|e| {
            wrap(RealSenseError::Stream(format!(
                "cannot start the feeder: {e}"
            )))
        })?;
    feeder.thread = Some(thread);
    Ok(LiveSource {
        runner: Runner::Software(feeder),
        intake,
        calibration,
        path: shown.to_path_buf(),
        format: "librealsense software device",
        ended: false,
        duration_ns: None,
    })
}

/// The feeder thread's state.
struct Feed<'a> {
    api: &'a Api,
    sensors: Vec<Handle>,
    depth_profile: Profile,
    color_profile: Profile,
    motion: Option<(Profile, Profile)>,
    intake: &'a Intake,
    stop: &'a AtomicBool,
    lockstep: bool,
    injected: u64,
    /// Wall time and SDK time of the first pair, for the recorded rate.
    clock: Option<(Instant, f64)>,
}

impl Feed<'_> {
    /// Injects one pair (its motion samples first); false when the device failed.
    fn inject(&mut self, f: &RgbdFrame) -> bool {
        if self.lockstep {
            // The pair before this one may still be inside the SDK's syncer: allow one.
            if !self.wait_delivered(self.injected.saturating_sub(1), Duration::from_secs(60)) {
                return false;
            }
        } else {
            let (wall0, t0) = *self
                .clock
                .get_or_insert((Instant::now(), f.color_timestamp_ms));
            let due = wall0 + Duration::from_secs_f64(((f.color_timestamp_ms - t0) / 1e3).max(0.0));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let r = self.inject_pair(f);
        if let Err(e) = &r {
            self.intake.fail(e.to_string());
        }
        self.injected += 1;
        r.is_ok()
    }

    fn inject_pair(&self, f: &RgbdFrame) -> Result<(), RealSenseError> {
        let api = self.api;
        if let (Some((accel, gyro)), Some(&motion_sensor)) = (self.motion, self.sensors.get(2)) {
            let mut samples: Vec<_> = f
                .accel
                .iter()
                .map(|s| (s, accel))
                .chain(f.gyro.iter().map(|s| (s, gyro)))
                .collect();
            samples.sort_by(|a, b| a.0.timestamp_ms.total_cmp(&b.0.timestamp_ms));
            for (s, profile) in samples {
                let bytes: Vec<u8> = s.xyz.iter().flat_map(|v| v.to_le_bytes()).collect();
                let frame = ffi::Rs2SoftwareMotionFrame {
                    data: sdk_copy(&bytes),
                    deleter: Some(sdk_free),
                    timestamp: s.timestamp_ms,
                    domain: DOMAIN_HARDWARE_CLOCK,
                    frame_number: s.frame_number as c_int,
                    profile,
                };
                api.check(|e| unsafe {
                    (api.rs2_software_sensor_on_motion_frame)(motion_sensor, frame, e)
                })?;
            }
        }
        let depth = f.depth.to_le_bytes();
        let frames = [
            (
                self.sensors[0],
                &depth[..],
                f.depth.width * 2,
                2,
                f.depth_timestamp_ms,
                f.depth_frame_number,
                self.depth_profile,
                f.depth.scale,
            ),
            (
                self.sensors[1],
                &f.color.data[..],
                f.color.width * 3,
                3,
                f.color_timestamp_ms,
                f.color_frame_number,
                self.color_profile,
                0.0,
            ),
        ];
        for (sensor, bytes, stride, bpp, t, number, profile, units) in frames {
            let frame = ffi::Rs2SoftwareVideoFrame {
                pixels: sdk_copy(bytes),
                deleter: Some(sdk_free),
                stride: stride as c_int,
                bpp,
                timestamp: t,
                domain: DOMAIN_HARDWARE_CLOCK,
                frame_number: number as c_int,
                profile,
                depth_units: units,
            };
            api.check(|e| unsafe { (api.rs2_software_sensor_on_video_frame)(sensor, frame, e) })?;
        }
        Ok(())
    }

    /// Waits until the intake handed `n` pairs to the pipeline; false when stopped or timed
    /// out.
    fn wait_delivered(&self, n: u64, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while self.intake.accounted() < n {
            if self.stop.load(Ordering::SeqCst) || Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        true
    }
}
