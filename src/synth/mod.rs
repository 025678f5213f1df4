//! Synthetic RealSense captures with ground truth (`manipulens synth`).
//!
//! A front-facing humanoid ([`body`]) performs a [`Protocol`] with its right arm (the left arm
//! rests); a colour camera and a depth camera with their own intrinsics and a D435-like
//! depth→colour extrinsic watch it ([`Rig`]); a ray caster ([`render`]) produces colour (rgb8)
//! and depth (z16) frames, optionally degraded like a RealSense ([`noise`]); an accelerometer
//! stream reports gravity in the depth camera's axes. [`render_capture`] writes everything to a
//! [`CaptureSink`] (a RealSense ROS1 bag or an image folder) and returns the [`GroundTruth`];
//! [`write_bag`] and [`write_folder`] do that and also write `<capture>.gt.json`.
//!
//! The subject stands upright, so its torso frame B and the gravity-aligned assessment frame A
//! have the same axes (those of the world W, see [`body`]); clock directions are therefore
//! the same vectors in A and B. The output is a pure function of the options and the seed.

pub mod body;
pub mod gt;
pub mod noise;
pub mod protocol;
pub mod render;
pub mod sink;

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Matrix3, Rotation3, Vector3};
use sha2::{Digest, Sha256};

pub use body::BodyDims;
pub use gt::GroundTruth;
pub use noise::Degradations;
pub use protocol::{IkModel, Motion, Phase, Protocol, StartConfig};
pub use render::{PlacedCamera, Scene};
pub use sink::{CaptureSink, FolderSink};

use crate::camera::{DistortionModel, Extrinsics, Intrinsics};
use crate::kinematics::Side;
use crate::source::realsense_writer::{self, RealSenseBagSpec};

/// Standard gravity (m/s²).
pub const GRAVITY: f64 = 9.80665;

/// Errors of the synthesiser.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A file could not be read or written.
    #[error("{path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The bag writer failed.
    #[error(transparent)]
    Bag(#[from] crate::source::rosbag1_writer::BagWriteError),
    /// The protocol is invalid or cannot be executed.
    #[error("protocol: {0}")]
    Protocol(String),
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Option(String),
}

/// Everything that shapes a capture besides the protocol.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SynthOptions {
    /// Colour and depth image width (pixels).
    pub width: u32,
    /// Colour and depth image height (pixels).
    pub height: u32,
    /// Frame rate of both video streams.
    pub fps: u32,
    /// Accelerometer rate (Hz); 0 = no motion stream.
    pub accel_fps: u32,
    /// Subject stature (m).
    pub subject_height: f64,
    /// Horizontal distance camera → subject (m).
    pub distance: f64,
    /// Height of the colour camera's optical centre above the floor (m).
    pub camera_height: f64,
    /// Camera pitch, positive looking down (degrees).
    pub tilt_deg: f64,
    /// Camera yaw about the vertical, positive turning to the camera's left (degrees).
    pub yaw_deg: f64,
    /// Camera roll about its optical axis (degrees).
    pub roll_deg: f64,
    /// Sensor degradations.
    pub degradations: Degradations,
    /// Seed of every random draw.
    pub seed: u64,
    /// Keep at most this many frames (from the start).
    pub max_frames: Option<usize>,
    /// Render oriented hands (palm, four fingers, thumb) and move the right forearm and wrist
    /// (q5…q7, [`protocol::wrist_motion`]); off: the hand is a capsule along the forearm, as in
    /// captures made before the option existed (their output is unchanged).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub wrist: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            width: 640,
            height: 480,
            fps: 30,
            accel_fps: 100,
            subject_height: 1.75,
            distance: 2.0,
            camera_height: 1.25,
            tilt_deg: 0.0,
            yaw_deg: 0.0,
            roll_deg: 0.0,
            degradations: Degradations::none(),
            seed: 1,
            max_frames: None,
            wrist: false,
        }
    }
}

impl SynthOptions {
    fn check(&self) -> Result<(), SynthError> {
        let bad = |w: &str| Err(SynthError::Option(w.to_string()));
        if !(16..=4096).contains(&self.width) || !(16..=4096).contains(&self.height) {
            return bad("width and height must be 16..=4096");
        }
        if !(1..=300).contains(&self.fps) || self.accel_fps > 1000 {
            return bad("fps must be 1..=300 and accel fps 0..=1000");
        }
        if !(self.subject_height > 0.5 && self.subject_height < 2.5) {
            return bad("subject height must be 0.5..2.5 m");
        }
        if !(self.distance > 0.3 && self.distance < 10.0) {
            return bad("distance must be 0.3..10 m");
        }
        if !(self.camera_height.is_finite()
            && self.tilt_deg.abs() < 80.0
            && self.yaw_deg.abs() < 80.0
            && self.roll_deg.abs() < 80.0)
        {
            return bad("camera angles must be within ±80°");
        }
        Ok(())
    }
}

/// The two cameras and their calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// The colour camera (frame C, the reference of the ground truth).
    pub color: PlacedCamera,
    /// The depth camera.
    pub depth: PlacedCamera,
    /// Depth → colour extrinsic as written and as the SDK reads it back (f32).
    pub depth_to_color: Extrinsics,
    /// The rotation of [`Rig::depth_to_color`] (row-major, before rounding).
    pub depth_to_color_rotation: Matrix3<f64>,
    /// The translation of [`Rig::depth_to_color`] (m, before rounding).
    pub depth_to_color_translation: [f64; 3],
    /// Metres per depth unit.
    pub depth_units: f32,
}

/// Rounds to the nearest 1/64 px, so the values are exact in f32 and print short.
fn q64(v: f64) -> f32 {
    ((v * 64.0).round() / 64.0) as f32
}

impl Rig {
    /// D435-like cameras at the options' resolution, placed per the options.
    pub fn new(o: &SynthOptions) -> Self {
        let (w, h) = (f64::from(o.width), f64::from(o.height));
        // D435 at 640×480: colour fx ≈ 615 (69° × 42° FOV), depth fx ≈ 383 (87° × 58°).
        let s = w / 640.0;
        let color_i = Intrinsics {
            width: o.width,
            height: o.height,
            fx: q64(615.3 * s),
            fy: q64(615.6 * s),
            ppx: q64(w / 2.0 + 2.3 * s - 0.5),
            ppy: q64(h / 2.0 + 0.8 * s - 0.5),
            model: DistortionModel::InverseBrownConrady,
            coeffs: [0.0; 5],
        };
        let depth_i = Intrinsics {
            width: o.width,
            height: o.height,
            fx: q64(383.2 * s),
            fy: q64(383.2 * s),
            ppx: q64(w / 2.0 - 1.1 * s - 0.5),
            ppy: q64(h / 2.0 - 2.5 * s - 0.5),
            model: DistortionModel::BrownConrady,
            coeffs: [0.0; 5],
        };
        // Depth (left imager) → colour: ~15 mm along x and a small misalignment, as on a D435.
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, -0.2));
        let r_dc = *Rotation3::from_axis_angle(&axis, 0.25f64.to_radians()).matrix();
        let t_dc = [0.0147, 0.0001, 0.0003];
        let spec_like = RealSenseBagSpec {
            color: color_i,
            depth: depth_i,
            depth_to_color_rotation: r_dc,
            depth_to_color_translation: t_dc,
            depth_units: 0.001,
            fps: o.fps,
            accel_fps: None,
            compression: Default::default(),
            device_name: String::new(),
            serial: String::new(),
        };
        let extr = spec_like.sdk_depth_to_color();
        // Colour camera pose: looking at −x_W from (distance, 0, height), then yaw, pitch, roll.
        let base = Matrix3::from_columns(&[
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ]);
        let r_wc = Rotation3::from_axis_angle(&Vector3::z_axis(), o.yaw_deg.to_radians())
            * Rotation3::from_matrix_unchecked(base)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -o.tilt_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), o.roll_deg.to_radians());
        let c_w = Vector3::new(o.distance, 0.0, o.camera_height);
        // The rendered depth camera uses the f32 extrinsic the SDK reports, so the written
        // calibration describes the rendered images exactly.
        let r = extr.rotation_row_major();
        let r_cd = Matrix3::from_fn(|i, j| f64::from(r[i][j]));
        let t_cd = Vector3::from(extr.translation.map(f64::from));
        let depth = PlacedCamera {
            intrinsics: depth_i,
            rotation: Rotation3::from_matrix_unchecked(r_wc.matrix() * r_cd),
            centre: c_w + r_wc * t_cd,
        };
        Rig {
            color: PlacedCamera {
                intrinsics: color_i,
                rotation: r_wc,
                centre: c_w,
            },
            depth,
            depth_to_color: extr,
            depth_to_color_rotation: r_dc,
            depth_to_color_translation: t_dc,
            depth_units: 0.001,
        }
    }

    /// World up in the colour camera frame.
    pub fn up_color(&self) -> Vector3<f64> {
        self.color.rotation.inverse() * Vector3::z()
    }

    /// World up in the depth camera frame.
    pub fn up_depth(&self) -> Vector3<f64> {
        self.depth.rotation.inverse() * Vector3::z()
    }

    /// The bag description of this rig.
    pub fn bag_spec(&self, o: &SynthOptions) -> RealSenseBagSpec {
        RealSenseBagSpec {
            color: self.color.intrinsics,
            depth: self.depth.intrinsics,
            depth_to_color_rotation: self.depth_to_color_rotation,
            depth_to_color_translation: self.depth_to_color_translation,
            depth_units: self.depth_units,
            fps: o.fps,
            accel_fps: (o.accel_fps > 0).then_some(o.accel_fps),
            compression: Default::default(),
            device_name: "Intel RealSense D435I (manipulens synth)".into(),
            serial: format!("{:012}", o.seed % 1_000_000_000_000),
        }
    }
}

/// The left arm's resting pose (rad): hanging, slightly out and forward, elbow a little bent.
pub const LEFT_ARM_REST: [f64; 4] = [
    8.0 * std::f64::consts::PI / 180.0,
    4.0 * std::f64::consts::PI / 180.0,
    0.0,
    12.0 * std::f64::consts::PI / 180.0,
];

/// The resting left arm's forearm and wrist (q5…q7) with `--wrist`: neutral.
pub const LEFT_WRIST_REST: [f64; 3] = [0.0; 3];

/// The subject for the given joint centres in its room (floor, back wall), lit.
pub fn scene_for(dims: &BodyDims, k: &body::Keypoints) -> Scene {
    scene_with_hands(dims, k, None)
}

/// The hand frames (H in W) of the right and left arm for their q1…q4 and q5…q7.
pub fn hand_rotations(
    q_right: &[f64; 4],
    w_right: &[f64; 3],
    q_left: &[f64; 4],
    w_left: &[f64; 3],
) -> [Rotation3<f64>; 2] {
    use crate::kinematics::wrist::hand_rotation;
    [
        hand_rotation(Side::Right, q_right, w_right),
        hand_rotation(Side::Left, q_left, w_left),
    ]
}

/// [`scene_for`] with oriented hands when `hands` (right, left hand frames in W) are given.
pub fn scene_with_hands(
    dims: &BodyDims,
    k: &body::Keypoints,
    hands: Option<&[Rotation3<f64>; 2]>,
) -> Scene {
    let mut primitives = body::primitives_with_hands(dims, k, hands);
    use render::{Material, Primitive};
    primitives.push(Primitive::plane(
        Vector3::z(),
        0.0,
        Material {
            albedo: [0.52, 0.48, 0.44],
        },
    ));
    primitives.push(Primitive::plane(
        Vector3::x(),
        -1.2,
        Material {
            albedo: [0.80, 0.78, 0.72],
        },
    ));
    Scene {
        primitives,
        light: Vector3::new(0.8, 0.35, 0.6).normalize(),
        ambient: 0.35,
        background: [0.3, 0.3, 0.3],
    }
}

/// One rendered frame pair.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePair {
    /// RGB8, row-major.
    pub color: Vec<u8>,
    /// Z16 raw units, row-major.
    pub depth: Vec<u16>,
}

/// Renders the pair for given arm angles; `frame_seed` drives the degradations.
pub fn render_pair(
    rig: &Rig,
    dims: &BodyDims,
    q_right: &[f64; 4],
    q_left: &[f64; 4],
    degradations: &Degradations,
    frame_seed: u64,
) -> FramePair {
    render_pair_with_wrist(rig, dims, q_right, q_left, None, degradations, frame_seed)
}

/// [`render_pair`] with oriented hands at the right and left wrist angles q5…q7 when given.
pub fn render_pair_with_wrist(
    rig: &Rig,
    dims: &BodyDims,
    q_right: &[f64; 4],
    q_left: &[f64; 4],
    wrists: Option<&[[f64; 3]; 2]>,
    degradations: &Degradations,
    frame_seed: u64,
) -> FramePair {
    let k = body::keypoints(dims, q_right, q_left);
    let hands = wrists.map(|w| hand_rotations(q_right, &w[0], q_left, &w[1]));
    let scene = scene_with_hands(dims, &k, hands.as_ref());
    let mut color = render::render_color(&scene, &rig.color);
    let mut z = render::render_depth_m(&scene, &rig.depth);
    if !degradations.is_none() {
        let w = rig.color.intrinsics.width as usize;
        noise::degrade_color(&mut color, w, degradations, frame_seed);
        noise::degrade_depth(
            &mut z,
            rig.depth.intrinsics.width as usize,
            f64::from(rig.depth.intrinsics.fx),
            degradations,
            frame_seed ^ 0x5555,
        );
    }
    FramePair {
        color,
        depth: render::quantize_depth(&z, rig.depth_units),
    }
}

/// Stamp of the first frame (ns): 2023-11-14T22:13:20Z, as in the SDK fixtures.
pub const T0_NS: u64 = 1_700_000_000_000_000_000;
/// First depth frame number (streams count independently, as on a real camera).
pub const DEPTH_FRAME0: u32 = 101;
/// First colour frame number.
pub const COLOR_FRAME0: u32 = 57;

/// Header stamp (ns) of video frame `i`.
pub fn frame_stamp_ns(i: usize, fps: u32) -> u64 {
    T0_NS + (i as u64 * 1_000_000_000 + u64::from(fps) / 2) / u64::from(fps)
}

/// Plans, renders and writes a capture; returns its ground truth.
pub fn render_capture(
    protocol: &Protocol,
    opts: &SynthOptions,
    sink: &mut dyn CaptureSink,
) -> Result<GroundTruth, SynthError> {
    opts.check()?;
    let dims = BodyDims::from_height(opts.subject_height);
    let rig = Rig::new(opts);
    let arm = dims.arm(Side::Right);
    let mut motion = protocol::plan(protocol, &arm, opts.fps)?;
    if let Some(n) = opts.max_frames {
        motion.frames.truncate(n);
        motion.segments.retain(|s| s.end_frame < n);
    }
    let mut gt = GroundTruth::new(protocol, opts, &rig, &dims, &motion);
    let started = Instant::now();
    let mut accel_seq = 0u32;
    let accel_period_ns = (opts.accel_fps > 0).then(|| 1_000_000_000 / u64::from(opts.accel_fps));
    let mut next_accel_ns = T0_NS;
    let up_d = rig.up_depth() * GRAVITY;
    let mut accel_rng = noise::Rng::derive(opts.seed, 77);
    let accel_sigma = if opts.degradations.is_none() {
        0.0
    } else {
        0.015
    };
    let n = motion.frames.len();
    for (i, f) in motion.frames.iter().enumerate() {
        let stamp = frame_stamp_ns(i, opts.fps);
        // Motion samples up to (and including) this frame's time.
        if let Some(p) = accel_period_ns {
            while next_accel_ns <= stamp {
                let xyz = [0, 1, 2].map(|k| (up_d[k] + accel_sigma * accel_rng.normal()) as f32);
                sink.write_accel(accel_seq, next_accel_ns, xyz)?;
                gt.accel_samples += 1;
                accel_seq += 1;
                next_accel_ns += p;
            }
        }
        let seed = noise::Rng::derive(opts.seed, i as u64 + 1).next_u64();
        let wrists = opts
            .wrist
            .then(|| [protocol::wrist_motion(f.t_s), LEFT_WRIST_REST]);
        let pair = render_pair_with_wrist(
            &rig,
            &dims,
            &f.q_right,
            &LEFT_ARM_REST,
            wrists.as_ref(),
            &opts.degradations,
            seed,
        );
        let depth_bytes: Vec<u8> = pair.depth.iter().flat_map(|v| v.to_le_bytes()).collect();
        let color_seq = COLOR_FRAME0 + i as u32;
        let depth_seq = DEPTH_FRAME0 + i as u32;
        sink.write_pair(color_seq, depth_seq, stamp, &pair.color, &pair.depth)?;
        let fr = &mut gt.frames[i];
        fr.color_sha256 = hex(&Sha256::digest(&pair.color));
        fr.depth_sha256 = hex(&Sha256::digest(&depth_bytes));
        if i.is_multiple_of(30) {
            tracing::debug!(frame = i, of = n, "rendered");
        }
    }
    let secs = started.elapsed().as_secs_f64();
    gt.render_seconds = secs;
    gt.frame_pairs_per_second = if secs > 0.0 { n as f64 / secs } else { 0.0 };
    Ok(gt)
}

/// Renders `protocol` into a RealSense bag at `path` and writes `<path>.gt.json`; returns the
/// ground truth. `compression` overrides the bag's default (LZ4) chunk compression.
pub fn write_bag(
    path: &std::path::Path,
    protocol: &Protocol,
    opts: &SynthOptions,
    compression: Option<crate::source::rosbag1_writer::Compression>,
) -> Result<GroundTruth, SynthError> {
    let rig = Rig::new(opts);
    let mut spec = rig.bag_spec(opts);
    if let Some(c) = compression {
        spec.compression = c;
    }
    let mut w = realsense_writer::RealSenseBagWriter::create(path, spec)?;
    let gt = render_capture(protocol, opts, &mut w)?;
    w.finish()?;
    gt.write_json(&GroundTruth::path_for(path))?;
    Ok(gt)
}

/// Renders `protocol` into an image folder at `dir` and writes `<dir>.gt.json`.
pub fn write_folder(
    dir: &std::path::Path,
    protocol: &Protocol,
    opts: &SynthOptions,
) -> Result<GroundTruth, SynthError> {
    let rig = Rig::new(opts);
    let mut w = FolderSink::create(dir, &rig)?;
    let gt = render_capture(protocol, opts, &mut w)?;
    w.finish()?;
    gt.write_json(&GroundTruth::path_for(dir))?;
    Ok(gt)
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// The stamp → SDK timestamp conversion (re-exported for callers of the ground truth).
pub use realsense_writer::sdk_timestamp_ms;
