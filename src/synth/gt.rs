//! The ground truth written next to a synthetic capture (`<capture>.gt.json`).
//!
//! Modelled on the mannequin fixtures' format: camera parameters (both intrinsics, the
//! depth→colour extrinsic exactly as the SDK reads it, the colour camera's pose in the world),
//! gravity, per frame the true joint angles, the 25 BODY-25 joint centres in the colour frame
//! and their colour-pixel projections (librealsense convention, pixel centre `i` at `u = i`),
//! the sha256 of the raw pixel buffers as written, and per stroke the true ‖Δq‖ over
//! (q1, q2, q4) and over all joints with the true r, l, δr, δl at the stroke's start for the
//! reduced and the full model (computed by [`crate::assess::assess_arm`] on the true keypoints).
//! With `--wrist` each frame also has the right forearm's and wrist's q5…q7 and the hand's
//! landmarks (index and pinky knuckles, thumb MCP, hand centre) in 3-D and in pixels; without
//! it those keys are absent and the file is what it always was.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::body::{self, BodyDims};
use super::protocol::{IkModel, Motion, Phase, Protocol};
use super::{frame_stamp_ns, sdk_timestamp_ms, Rig, SynthError, SynthOptions, COLOR_FRAME0};
use super::{DEPTH_FRAME0, GRAVITY, LEFT_ARM_REST};
use crate::assess::{assess_arm, AssessOptions, Direction};
use crate::camera::Intrinsics;
use crate::kinematics::{ArmAngles, ArmModelKind, AssessmentFrame, BodyPoints, Side, TorsoFrame};
use crate::pose::body25::BODY25_NAMES;

/// Format tag of the file.
pub const FORMAT: &str = "manipulens synth ground truth v1";

/// Depth→colour extrinsic in both layouts.
#[derive(Debug, Clone, Serialize)]
pub struct ExtrinsicsGt {
    /// Row-major rotation.
    pub rotation_row_major: [[f32; 3]; 3],
    /// Column-major rotation (rs2 layout).
    pub rotation_col_major: [f32; 9],
    /// Translation (m).
    pub translation: [f32; 3],
}

/// Camera parameters.
#[derive(Debug, Clone, Serialize)]
pub struct CameraGt {
    /// Colour intrinsics.
    pub color_intrinsics: Intrinsics,
    /// Depth intrinsics.
    pub depth_intrinsics: Intrinsics,
    /// `p_color = R p_depth + t`, as the SDK reports it from the written file.
    pub depth_to_color: ExtrinsicsGt,
    /// Metres per depth unit.
    pub depth_units: f32,
    /// Colour camera → world rotation, row-major (`p_W = R_WC p_C + c_W`).
    pub r_wc: [[f64; 3]; 3],
    /// Colour camera centre in the world (m; z up, floor z = 0).
    pub c_w: [f64; 3],
    /// Camera pitch (down positive), yaw, roll (degrees).
    pub tilt_deg: f64,
    /// Yaw (degrees).
    pub yaw_deg: f64,
    /// Roll (degrees).
    pub roll_deg: f64,
}

/// Gravity.
#[derive(Debug, Clone, Serialize)]
pub struct GravityGt {
    /// World up in the colour frame.
    pub up_color: [f64; 3],
    /// World up in the depth frame.
    pub up_depth: [f64; 3],
    /// Noise-free accelerometer reading (m/s², depth axes): `9.80665 · up_depth`.
    pub accel_expected_mps2: [f64; 3],
    /// Accelerometer rate (Hz; 0 = none recorded).
    pub accel_fps: u32,
}

/// One frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameGt {
    /// Frame index (0-based, pairs in order).
    pub index: usize,
    /// Colour (= depth) timestamp as the SDK reports it (ms).
    pub timestamp_ms: f64,
    /// Colour frame number.
    pub color_frame_number: u32,
    /// Depth frame number.
    pub depth_frame_number: u32,
    /// Phase of the protocol.
    pub phase: Phase,
    /// Configuration (paper protocol).
    pub config: Option<u8>,
    /// Clock hour (paper protocol).
    pub hour: Option<f64>,
    /// Stroke path parameter.
    pub s: f64,
    /// Right arm q1..q4 (rad).
    pub q_right_rad: [f64; 4],
    /// Left arm q1..q4 (rad).
    pub q_left_rad: [f64; 4],
    /// IK wrist error (m).
    pub wrist_error_m: f64,
    /// BODY-25 joint centres in the colour frame (m), by name (as the mannequin fixtures).
    pub keypoints_3d_color_m: BTreeMap<&'static str, [f64; 3]>,
    /// Their colour-image projections (px), by name.
    pub keypoints_2d_color_px: BTreeMap<&'static str, [f64; 2]>,
    /// Right forearm rotation and wrist q5, q6, q7 (rad), with `--wrist`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_right_wrist_rad: Option<[f64; 3]>,
    /// The right hand's landmarks in the colour frame (m): `index`, `pinky` (knuckles),
    /// `thumb` (MCP) and `centre` (third metacarpale, the 7-DoF arm's end point), with `--wrist`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_right_3d_color_m: Option<BTreeMap<&'static str, [f64; 3]>>,
    /// Their colour-image projections (px), with `--wrist`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_right_2d_color_px: Option<BTreeMap<&'static str, [f64; 2]>>,
    /// sha256 of the RGB8 buffer (row-major H×W×3).
    pub color_sha256: String,
    /// sha256 of the Z16 buffer (little-endian H×W).
    pub depth_sha256: String,
}

/// Whole hours as integers (as the mannequin fixtures and the `h3` direction labels have them).
fn hour_ser<S: serde::Serializer>(h: &f64, s: S) -> Result<S::Ok, S::Error> {
    if h.fract() == 0.0 && h.abs() < 1e6 {
        s.serialize_i64(*h as i64)
    } else {
        s.serialize_f64(*h)
    }
}

/// Reference metrics at a stroke's start.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceGt {
    /// Ellipsoid radius along the stroke (m/rad).
    pub r: f64,
    /// Pseudo-ellipsoid radius (m/rad).
    pub l: f64,
    /// d / r (rad), `None` when r = 0.
    pub delta_r_rad: Option<f64>,
    /// d / l (rad).
    pub delta_l_rad: Option<f64>,
    /// Principal radii, descending.
    pub radii: [f64; 3],
    /// r_max / r_min.
    pub condition_number: Option<f64>,
}

/// One stroke.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentGt {
    /// Configuration.
    pub config: u8,
    /// Clock hour of the stroke pair.
    #[serde(serialize_with = "hour_ser")]
    pub hour: f64,
    /// `out` or `back`.
    pub phase: Phase,
    /// Clock hour the hand actually moves towards: `hour` out, the opposite hour back (1..=12).
    #[serde(serialize_with = "hour_ser")]
    pub direction_hour: f64,
    /// Last frame before the motion.
    pub start_frame: usize,
    /// First frame at the end.
    pub end_frame: usize,
    /// Hand direction in B (= A for the upright subject).
    pub nu_b: [f64; 3],
    /// The same direction in the colour frame.
    pub nu_color: [f64; 3],
    /// q at the start (rad).
    pub q_start_rad: [f64; 4],
    /// q at the end (rad).
    pub q_end_rad: [f64; 4],
    /// ‖Δq‖ over q1, q2, q4 (rad).
    pub dq_norm_reduced_rad: f64,
    /// ‖Δq‖ over q1..q4 (rad).
    pub dq_norm_all_rad: f64,
    /// ‖Δq‖ over q1, q2, q4 (degrees).
    pub dq_norm_reduced_deg: f64,
    /// ‖Δq‖ over q1..q4 (degrees).
    pub dq_norm_all_deg: f64,
    /// Metrics of the reduced model (q1, q2, q4; q3 = 0 as the model defines) at the start.
    pub reference_reduced: Option<ReferenceGt>,
    /// Metrics of the full model at the start.
    pub reference_full: Option<ReferenceGt>,
    /// Hand displacement d (m).
    pub displacement_m: f64,
}

/// The protocol as recorded in the ground truth.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ProtocolGt {
    /// The paper's clock-face strokes.
    Paper {
        /// Configurations in order, with their start angles (degrees).
        configs: Vec<(u8, [f64; 4])>,
        /// IK model.
        ik: IkModel,
        /// Clock hours.
        hours: Vec<f64>,
        /// Hand displacement (m).
        displacement_m: f64,
        /// Stroke duration (s).
        move_s: f64,
        /// Hold duration (s).
        hold_s: f64,
        /// Stroke profile.
        profile: &'static str,
        /// How the return stroke is made.
        return_stroke: &'static str,
    },
    /// Joint angles from CSV, linearly interpolated.
    Csv {
        /// Number of CSV rows.
        rows: usize,
        /// Time span of the rows (s).
        duration_s: f64,
    },
}

impl From<&Protocol> for ProtocolGt {
    fn from(p: &Protocol) -> Self {
        match p {
            Protocol::Paper {
                configs,
                ik,
                hours,
                displacement,
                move_s,
                hold_s,
            } => ProtocolGt::Paper {
                configs: configs
                    .iter()
                    .map(|c| (c.number(), c.q().map(f64::to_degrees)))
                    .collect(),
                ik: *ik,
                hours: hours.clone(),
                displacement_m: *displacement,
                move_s: *move_s,
                hold_s: *hold_s,
                profile: "minimum jerk 10t^3 - 15t^4 + 6t^5",
                return_stroke: "exact time reversal of the outgoing stroke",
            },
            Protocol::Joints(rows) => ProtocolGt::Csv {
                rows: rows.len(),
                duration_s: rows[rows.len() - 1].0 - rows[0].0,
            },
        }
    }
}

/// Everything true about a synthetic capture.
#[derive(Debug, Clone, Serialize)]
pub struct GroundTruth {
    /// [`FORMAT`].
    pub format: &'static str,
    /// Frame and axis conventions.
    pub conventions: BTreeMap<&'static str, &'static str>,
    /// Options the capture was made with.
    pub options: SynthOptions,
    /// The protocol.
    pub protocol: ProtocolGt,
    /// Subject dimensions.
    pub subject: BodyDims,
    /// Camera parameters.
    pub camera: CameraGt,
    /// Gravity.
    pub gravity: GravityGt,
    /// BODY-25 names, the order of the per-frame keypoint arrays.
    pub keypoint_names: Vec<&'static str>,
    /// Number of frames.
    pub n_frames: usize,
    /// Accelerometer samples written.
    pub accel_samples: usize,
    /// Frames.
    pub frames: Vec<FrameGt>,
    /// Strokes.
    pub segments: Vec<SegmentGt>,
    /// Wall-clock rendering + writing time (s).
    pub render_seconds: f64,
    /// Frame pairs per second achieved.
    pub frame_pairs_per_second: f64,
}

/// The true keypoints of one frame in the colour frame.
pub fn keypoints_color(
    rig: &Rig,
    dims: &BodyDims,
    q_right: &[f64; 4],
    q_left: &[f64; 4],
) -> Vec<Vector3<f64>> {
    body::keypoints(dims, q_right, q_left)
        .iter()
        .map(|p| rig.color.to_camera(p))
        .collect()
}

fn body_points(k: &[Vector3<f64>]) -> BodyPoints {
    BodyPoints {
        neck: Some(k[1]),
        mid_hip: Some(k[8]),
        r_shoulder: Some(k[2]),
        r_elbow: Some(k[3]),
        r_wrist: Some(k[4]),
        l_shoulder: Some(k[5]),
        l_elbow: Some(k[6]),
        l_wrist: Some(k[7]),
    }
}

/// True angles recovered from colour-frame keypoints with the assessment's own code path.
pub fn angles_from_keypoints(
    k: &[Vector3<f64>],
    up_c: &Vector3<f64>,
    side: Side,
) -> Option<ArmAngles> {
    let pts = body_points(k);
    let torso = TorsoFrame::new(&pts, side, up_c).ok()?;
    let [s, e, w] = pts.arm(side);
    ArmAngles::from_keypoints(
        &torso.to_torso(&s?),
        &torso.to_torso(&e?),
        &torso.to_torso(&w?),
        side,
        None,
    )
    .ok()
}

fn reference(
    k: &[Vector3<f64>],
    up_c: &Vector3<f64>,
    q: &[f64; 4],
    dims: &BodyDims,
    nu_b: &Vector3<f64>,
    model: ArmModelKind,
    d: f64,
) -> Option<ReferenceGt> {
    let pts = body_points(k);
    let torso = TorsoFrame::new(&pts, Side::Right, up_c).ok()?;
    let frame_a = AssessmentFrame::new(&pts, up_c).ok()?;
    // ν given in B; A has the same axes for the upright subject, but go through C to be exact.
    let nu_a = frame_a.rotation.inverse() * (torso.rotation * nu_b);
    let opts = AssessOptions {
        model,
        directions: vec![Direction::vector(0, [nu_a.x, nu_a.y, nu_a.z]).ok()?],
        displacement: d,
        mobility: None,
    };
    let angles = ArmAngles {
        q: *q,
        q1_undefined: false,
        q3_undefined: false,
        wrist: None,
    };
    let a = assess_arm(&torso, &frame_a, &angles, &dims.arm(Side::Right), &opts).ok()?;
    let dr = &a.directions[0];
    Some(ReferenceGt {
        r: dr.r,
        l: dr.l,
        delta_r_rad: dr.delta_r,
        delta_l_rad: dr.delta_l,
        radii: a.radii,
        condition_number: a.condition_number,
    })
}

fn arr3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl GroundTruth {
    /// The ground truth of a planned capture (pixel hashes and timing are filled in while
    /// rendering).
    pub fn new(
        protocol: &Protocol,
        opts: &SynthOptions,
        rig: &Rig,
        dims: &BodyDims,
        motion: &Motion,
    ) -> Self {
        let up_c = rig.up_color();
        let up_d = rig.up_depth();
        let e = &rig.depth_to_color;
        let frames = motion
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let k = keypoints_color(rig, dims, &f.q_right, &LEFT_ARM_REST);
                let wrist = opts.wrist.then(|| super::protocol::wrist_motion(f.t_s));
                let hand = wrist.map(|w| {
                    let kw = body::keypoints(dims, &f.q_right, &LEFT_ARM_REST);
                    let rot = crate::kinematics::wrist::hand_rotation(Side::Right, &f.q_right, &w);
                    let hp = body::hand_points(dims, Side::Right, &kw[4], &rot);
                    [
                        ("index", hp.index),
                        ("pinky", hp.pinky),
                        ("thumb", hp.thumb),
                        ("centre", hp.centre),
                    ]
                    .map(|(n, p)| (n, rig.color.to_camera(&p)))
                });
                FrameGt {
                    q_right_wrist_rad: wrist,
                    hand_right_3d_color_m: hand
                        .map(|h| h.iter().map(|(n, p)| (*n, arr3(p))).collect()),
                    hand_right_2d_color_px: hand
                        .map(|h| h.iter().map(|(n, p)| (*n, rig.color.project(p))).collect()),
                    index: i,
                    timestamp_ms: sdk_timestamp_ms(frame_stamp_ns(i, opts.fps)),
                    color_frame_number: COLOR_FRAME0 + i as u32,
                    depth_frame_number: DEPTH_FRAME0 + i as u32,
                    phase: f.phase,
                    config: f.config,
                    hour: f.hour,
                    s: f.s,
                    q_right_rad: f.q_right,
                    q_left_rad: LEFT_ARM_REST,
                    wrist_error_m: f.wrist_error_m,
                    keypoints_2d_color_px: BODY25_NAMES
                        .iter()
                        .zip(&k)
                        .map(|(n, p)| (*n, rig.color.project(p)))
                        .collect(),
                    keypoints_3d_color_m: BODY25_NAMES
                        .iter()
                        .zip(&k)
                        .map(|(n, p)| (*n, arr3(p)))
                        .collect(),
                    color_sha256: String::new(),
                    depth_sha256: String::new(),
                }
            })
            .collect();
        let d = match protocol {
            Protocol::Paper { displacement, .. } => *displacement,
            Protocol::Joints(_) => crate::assess::DEFAULT_DISPLACEMENT_M,
        };
        let segments = motion
            .segments
            .iter()
            .map(|s| {
                let q0 = motion.frames[s.start_frame].q_right;
                let q1 = motion.frames[s.end_frame].q_right;
                let dq: Vec<f64> = (0..4).map(|i| q1[i] - q0[i]).collect();
                let dq_red = (dq[0].powi(2) + dq[1].powi(2) + dq[3].powi(2)).sqrt();
                let dq_all = dq.iter().map(|v| v * v).sum::<f64>().sqrt();
                let k = keypoints_color(rig, dims, &q0, &LEFT_ARM_REST);
                let nu_b = Vector3::from(s.nu_b);
                let nu_c = rig.color.rotation.inverse() * nu_b;
                SegmentGt {
                    config: s.config,
                    hour: s.hour,
                    phase: s.phase,
                    start_frame: s.start_frame,
                    end_frame: s.end_frame,
                    nu_b: s.nu_b,
                    nu_color: arr3(&nu_c),
                    q_start_rad: q0,
                    q_end_rad: q1,
                    dq_norm_reduced_rad: dq_red,
                    dq_norm_all_rad: dq_all,
                    dq_norm_reduced_deg: dq_red.to_degrees(),
                    dq_norm_all_deg: dq_all.to_degrees(),
                    direction_hour: match s.phase {
                        Phase::Back => (s.hour + 5.0).rem_euclid(12.0) + 1.0,
                        _ => s.hour,
                    },
                    reference_reduced: reference(
                        &k,
                        &up_c,
                        &q0,
                        dims,
                        &nu_b,
                        ArmModelKind::Reduced,
                        d,
                    ),
                    reference_full: reference(&k, &up_c, &q0, dims, &nu_b, ArmModelKind::Full, d),
                    displacement_m: d,
                }
            })
            .collect();
        let r_wc = rig.color.rotation.matrix();
        GroundTruth {
            format: FORMAT,
            conventions: [
                ("camera_frame", "colour camera optical frame: x right, y down, z forward (m)"),
                // These strings are part of every written ground truth: kept as they are.
                ("pixels", "librealsense: u = fx*x/z + ppx, v = fy*y/z + ppy; pixel centre i at u = i; no distortion"),
                ("world", "z up, floor z = 0, subject MidHip above the origin facing +x"),
                ("torso_frame_B", "x forward, y left, z up (CONVENTIONS.md); equals A for this upright subject"),
                ("joint_angles", "CONVENTIONS.md q1 abduction, q2 flexion, q3 humeral rotation, q4 elbow flexion (rad)"),
                ("keypoints_3d", "joint centres inside the body, not surface points"),
                ("segment_frames", "start_frame = last frame before the stroke; end_frame = first frame at its end"),
                ("accel", "accel = 9.80665 * up_depth (+ N(0, 0.015^2) with noise), depth-camera axes"),
            ]
            .into_iter()
            .collect(),
            options: opts.clone(),
            protocol: ProtocolGt::from(protocol),
            subject: *dims,
            camera: CameraGt {
                color_intrinsics: rig.color.intrinsics,
                depth_intrinsics: rig.depth.intrinsics,
                depth_to_color: ExtrinsicsGt {
                    rotation_row_major: e.rotation_row_major(),
                    rotation_col_major: e.rotation,
                    translation: e.translation,
                },
                depth_units: rig.depth_units,
                r_wc: [0, 1, 2].map(|i| [0, 1, 2].map(|j| r_wc[(i, j)])),
                c_w: arr3(&rig.color.centre),
                tilt_deg: opts.tilt_deg,
                yaw_deg: opts.yaw_deg,
                roll_deg: opts.roll_deg,
            },
            gravity: GravityGt {
                up_color: arr3(&up_c),
                up_depth: arr3(&up_d),
                accel_expected_mps2: arr3(&(up_d * GRAVITY)),
                accel_fps: opts.accel_fps,
            },
            keypoint_names: BODY25_NAMES.to_vec(),
            n_frames: motion.frames.len(),
            accel_samples: 0,
            frames,
            segments,
            render_seconds: 0.0,
            frame_pairs_per_second: 0.0,
        }
    }

    /// Writes the JSON file.
    pub fn write_json(&self, path: &Path) -> Result<(), SynthError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| SynthError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
        std::fs::write(path, text).map_err(|source| SynthError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The ground-truth path next to a capture: `<capture>.gt.json`.
    pub fn path_for(capture: &Path) -> std::path::PathBuf {
        let mut s = capture.as_os_str().to_os_string();
        s.push(".gt.json");
        s.into()
    }
}
