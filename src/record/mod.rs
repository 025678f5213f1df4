//! The typed records of a session log: one definition of every JSON message `assess` writes.
//!
//! The writer serialises these types and nothing else, and every reader of a log (`report`,
//! its CSV, `experiment`, the examples) takes field names from [`field`], so a field is named
//! in exactly one place. The JSON schema of each channel is derived from the type
//! ([`schema`]), never guessed from a message: a session whose first frame has no person
//! still registers the full arm-assessment schema.
//!
//! The log's JSON objects have their keys in lexicographic order (the records go through
//! `serde_json::Value`, whose map is ordered), which is what layout version 2 always wrote.

pub mod field;
pub mod frame;
pub mod schema;

pub use frame::{ArmGeometry, ArmOutcome, FrameRecord};

use serde::Serialize;
use serde_json::{json, Value};

use crate::arm::DepthSource;
use crate::assess::uncertainty::RadiusSigmas;
use crate::assess::ArmAssessment;
use crate::assess::{MobilityAssessment, MobilityDirection};
use crate::kinematics::{ArmAngles, ArmModelKind, Side, WristHold};

/// Outcome of one frame (`/frame/status`), or of one arm in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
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
    /// The frame was in damaged data of the capture, which the reader read past: its
    /// images are gone (its frame numbers say which they were).
    Lost,
}

impl Status {
    /// Every status, in the order of the enum.
    pub const ALL: [Status; 8] = [
        Status::Assessed,
        Status::Partial,
        Status::Skipped,
        Status::NoPerson,
        Status::MissingKeypoint,
        Status::NoDepth,
        Status::Degenerate,
        Status::Lost,
    ];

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
            Status::Lost => "lost",
        }
    }
}

impl Serialize for Status {
    /// As [`Status::name`]: the one spelling of each status.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where the world's up direction came from (the summary and `manipulens.end` metadata).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldUpSource {
    /// The camera is taken as upright: up = −y of the colour camera.
    CameraUpright,
    /// The mean specific force of the recorded accelerometer.
    Accelerometer,
    /// Given by the user.
    Given,
}

impl WorldUpSource {
    /// Snake-case name as in the log.
    pub fn name(self) -> &'static str {
        match self {
            WorldUpSource::CameraUpright => "camera_upright",
            WorldUpSource::Accelerometer => "accelerometer",
            WorldUpSource::Given => "given",
        }
    }
}

impl Serialize for WorldUpSource {
    /// As [`WorldUpSource::name`].
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// One `/frame/status` message (JSON `manipulens.FrameStatus`).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameStatusRecord {
    /// Frame index in the capture.
    pub frame: u64,
    /// The frame's outcome.
    pub status: Status,
    /// Why the frame was not (fully) assessed; empty when it was.
    pub reason: String,
}

/// The frame numbers of a lost frame: the colour and depth images it would have paired.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LostNumbers {
    /// Colour frame number.
    pub color_frame_number: u64,
    /// Depth frame number.
    pub depth_frame_number: u64,
}

/// One `/arm/<side>/assessment` message (JSON `manipulens.ArmAssessment`): the arm's status
/// and, when it was assessed, its numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmRecord {
    /// Frame index in the capture.
    pub frame: u64,
    /// The arm.
    pub side: Side,
    /// The arm's outcome in this frame.
    pub status: Status,
    /// Why the arm was not assessed; empty when it was.
    pub reason: String,
    /// The numbers, present when `status` is `assessed`.
    pub numbers: Option<ArmNumbers>,
}

impl ArmRecord {
    /// The record of an arm that was not assessed.
    pub fn failed(frame: u64, side: Side, status: Status, reason: impl Into<String>) -> Self {
        ArmRecord {
            frame,
            side,
            status,
            reason: reason.into(),
            numbers: None,
        }
    }
}

/// A joint's camera-frame position and how it was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointRecord {
    /// Colour camera frame (m); `None` when the joint has no position.
    pub camera_m: Option<[f64; 3]>,
    /// How its depth was obtained.
    pub depth: DepthSource,
}

/// The numbers of an assessed arm: angles, lengths, joints, the ellipsoid and every direction.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmNumbers {
    /// Joint angles q1…q4 (rad); q3 is 0 for the reduced model.
    pub q_rad: [f64; 4],
    /// q1 was undefined and holds the previous frame's value.
    pub q1_undefined: bool,
    /// q3 was undefined (elbow straight) and holds the previous frame's value.
    pub q3_undefined: bool,
    /// The arm model of the Jacobian.
    pub model: ArmModelKind,
    /// Upper-arm length in the Jacobian (m).
    pub upper_arm_m: f64,
    /// Forearm length in the Jacobian (m).
    pub forearm_m: f64,
    /// Shoulder, elbow and wrist.
    pub joints: [JointRecord; 3],
    /// Principal radii, descending (m/rad).
    pub radii: [f64; 3],
    /// Numerical rank of the core matrix.
    pub rank: usize,
    /// Yoshikawa's measure `sqrt(det Λ)`.
    pub yoshikawa: f64,
    /// `r_min / r_max`.
    pub inverse_condition_number: f64,
    /// `r_max / r_min`, absent when singular.
    pub condition_number: Option<f64>,
    /// Core matrix in A, row-major 3×3.
    pub core_a: [f64; 9],
    /// Principal axes in A, row i = axis of radius i, flattened.
    pub axes_a: [f64; 9],
    /// Jacobian in B, row-major (3×3 reduced, 3×4 full).
    pub jacobian_b: Vec<f64>,
    /// Per direction, in the order of the session's directions.
    pub directions: Vec<DirectionRecord>,
    /// Covariance of q1…q4 (rad²) from the arm fit, when it gave one: what the smoother
    /// weighs the frame by, and what the smoothed σ of r and l keep the correlations of (not
    /// logged; the σ of r and l are).
    pub q_covariance: Option<[[f64; 4]; 4]>,
    /// The dense fit's root mean square normalised residual ([`crate::arm::ArmEstimate`]),
    /// logged as `fit_residual`: how well the arm model explained this frame's depth.
    pub fit_residual: Option<f64>,
    /// The mobility ellipsoid (`Υ = M⁻¹`), in sessions that ask for it.
    pub mobility: Option<MobilityAssessment>,
    /// The 7-DoF arm's forearm and wrist (`--model arm7` only).
    pub wrist: Option<WristRecord>,
}

/// Where the 7-DoF arm's hand length came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HandSource {
    /// `--subject-height` × de Leva's hand proportion.
    Height,
    /// The session median of |knuckle midpoint − wrist|.
    Measured,
    /// De Leva's mean male hand (0.0862 m), until five measurements were made.
    Default,
}

/// The 7-DoF arm's q5…q7 with their flags, the hand length and the 3-D hand landmarks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristRecord {
    /// q5 (pronation +), q6 (flexion +), q7 (radial deviation +), rad.
    pub q_rad: [f64; 3],
    /// Which of q5…q7 hold the previous frame's value.
    pub undefined: [bool; 3],
    /// Why they are held, if they are.
    pub hold: Option<WristHold>,
    /// Hand length in the Jacobian (m).
    pub hand_m: f64,
    /// Where it came from.
    pub hand_source: HandSource,
    /// Index, pinky, thumb in the colour camera frame (m), where lifted.
    pub landmarks_c: [Option<[f64; 3]>; 3],
}

/// `r`, `l`, `δr`, `δl` along one direction, logged as `r_<label>`, `l_<label>`, … .
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionRecord {
    /// The direction's label (`h3`, `v0`, …): part of each field name, not a field.
    pub label: String,
    /// Ellipsoid radius (m/rad).
    pub r: f64,
    /// Pseudo-ellipsoid radius (m/rad).
    pub l: f64,
    /// `d / r` (rad), `None` when `r = 0`.
    pub delta_r_rad: Option<f64>,
    /// `d / l` (rad), `None` when `l = 0`.
    pub delta_l_rad: Option<f64>,
    /// σ of r (m/rad) from the arm fit's covariance of q, when the fit gave one.
    pub sigma_r: Option<f64>,
    /// σ of l (m/rad), likewise.
    pub sigma_l: Option<f64>,
}

/// The joints of [`ArmNumbers::joints`], in order, by their field prefix.
pub const ARM_JOINTS: [&str; 3] = ["shoulder", "elbow", "wrist"];

impl ArmNumbers {
    /// The numbers of one assessment.
    pub fn new(
        a: &ArmAssessment,
        angles: &ArmAngles,
        model: ArmModelKind,
        lengths_m: (f64, f64),
        joints: [JointRecord; 3],
        sigmas: Option<&[RadiusSigmas]>,
    ) -> Self {
        ArmNumbers {
            q_rad: a.q,
            q1_undefined: angles.q1_undefined,
            q3_undefined: angles.q3_undefined,
            model,
            upper_arm_m: lengths_m.0,
            forearm_m: lengths_m.1,
            joints,
            radii: a.radii,
            rank: a.rank,
            yoshikawa: a.yoshikawa,
            inverse_condition_number: a.inverse_condition_number,
            condition_number: a.condition_number,
            core_a: a.core_a,
            axes_a: {
                let mut flat = [0.0; 9];
                for (i, axis) in a.axes_a.iter().enumerate() {
                    flat[3 * i..3 * i + 3].copy_from_slice(axis);
                }
                flat
            },
            jacobian_b: a.jacobian_b.clone(),
            directions: a
                .directions
                .iter()
                .enumerate()
                .map(|(i, d)| {
                    let s = sigmas.and_then(|s| s.get(i));
                    DirectionRecord {
                        label: d.label.clone(),
                        r: d.r,
                        l: d.l,
                        delta_r_rad: d.delta_r,
                        delta_l_rad: d.delta_l,
                        sigma_r: s.and_then(|s| s.sigma_r),
                        sigma_l: s.map(|s| s.sigma_l),
                    }
                })
                .collect(),
            q_covariance: None,
            fit_residual: None,
            mobility: a.mobility.clone(),
            wrist: None,
        }
    }
}

impl ArmNumbers {
    /// A record with the session's direction labels and placeholder values: what
    /// [`schema::arm_assessment`] walks to name every field a session can write.
    /// `mobility` and `wrist` add the fields of `--weighting mobility` and `--model arm7`.
    pub fn template(labels: &[String], mobility: bool, wrist: bool) -> Self {
        let unknown = JointRecord {
            camera_m: None,
            depth: DepthSource::Missing,
        };
        ArmNumbers {
            q_rad: [0.0; 4],
            q1_undefined: false,
            q3_undefined: false,
            model: ArmModelKind::Reduced,
            upper_arm_m: 0.0,
            forearm_m: 0.0,
            joints: [unknown; 3],
            radii: [0.0; 3],
            rank: 0,
            yoshikawa: 0.0,
            inverse_condition_number: 0.0,
            condition_number: None,
            core_a: [0.0; 9],
            axes_a: [0.0; 9],
            jacobian_b: Vec::new(),
            directions: labels
                .iter()
                .map(|label| DirectionRecord {
                    label: label.clone(),
                    r: 0.0,
                    l: 0.0,
                    delta_r_rad: None,
                    delta_l_rad: None,
                    sigma_r: None,
                    sigma_l: None,
                })
                .collect(),
            q_covariance: None,
            fit_residual: None,
            mobility: mobility.then(|| MobilityAssessment {
                radii: [0.0; 3],
                determinant_root: 0.0,
                directions: labels
                    .iter()
                    .map(|label| MobilityDirection {
                        label: label.clone(),
                        r: 0.0,
                        l: 0.0,
                        delta_r: None,
                        delta_l: None,
                    })
                    .collect(),
            }),
            wrist: wrist.then_some(WristRecord {
                q_rad: [0.0; 3],
                undefined: [false; 3],
                hold: Some(WristHold::Singular),
                hand_m: 0.0,
                hand_source: HandSource::Default,
                landmarks_c: [Some([0.0; 3]); 3],
            }),
        }
    }

    /// Every field, named by [`field`], with its JSON type and value (`None` = left out of
    /// this message). The single description both the message and its schema come from.
    pub fn emit(&self, out: &mut dyn FieldSink) {
        use schema::Kind;
        for (i, q) in self.q_rad.iter().enumerate() {
            out.put(&field::q_rad(i + 1), Kind::Number, Some(json!(q)));
            out.put(
                &field::q_deg(i + 1),
                Kind::Number,
                Some(json!(q.to_degrees())),
            );
        }
        out.put(
            field::Q1_UNDEFINED,
            Kind::Boolean,
            Some(json!(self.q1_undefined)),
        );
        out.put(
            field::Q3_UNDEFINED,
            Kind::Boolean,
            Some(json!(self.q3_undefined)),
        );
        // The 7-DoF arm's fields exist only in its sessions (their schema names them).
        if let Some(w) = &self.wrist {
            for i in 0..3 {
                let q = w.q_rad[i];
                out.put(&field::q_rad(i + 5), Kind::Number, Some(json!(q)));
                out.put(
                    &field::q_deg(i + 5),
                    Kind::Number,
                    Some(json!(q.to_degrees())),
                );
                out.put(
                    &field::q_undefined(i + 5),
                    Kind::Boolean,
                    Some(json!(w.undefined[i])),
                );
            }
            out.put(
                field::WRIST_HOLD,
                Kind::String,
                w.hold.map(|h| json!(h.name())),
            );
            out.put(field::HAND_M, Kind::Number, Some(json!(w.hand_m)));
            out.put(field::HAND_SOURCE, Kind::String, Some(json!(w.hand_source)));
            for (i, name) in field::HAND_LANDMARKS.iter().enumerate() {
                out.put(
                    &field::joint_camera_m(name),
                    Kind::NumberArray,
                    w.landmarks_c[i].map(|p| json!(p)),
                );
            }
        }
        out.put(field::MODEL, Kind::String, Some(json!(self.model)));
        out.put(
            field::UPPER_ARM_M,
            Kind::Number,
            Some(json!(self.upper_arm_m)),
        );
        out.put(field::FOREARM_M, Kind::Number, Some(json!(self.forearm_m)));
        out.put(
            field::FIT_RESIDUAL,
            Kind::Number,
            self.fit_residual.map(|v| json!(v)),
        );
        for (name, j) in ARM_JOINTS.iter().zip(&self.joints) {
            out.put(
                &field::joint_camera_m(name),
                Kind::NumberArray,
                j.camera_m.map(|p| json!(p)),
            );
            out.put(
                &field::joint_depth(name),
                Kind::String,
                Some(json!(j.depth)),
            );
        }
        for (i, r) in self.radii.iter().enumerate() {
            out.put(&field::radius(i + 1), Kind::Number, Some(json!(r)));
        }
        out.put(field::RANK, Kind::Integer, Some(json!(self.rank)));
        out.put(field::SINGULAR, Kind::Boolean, Some(json!(self.rank < 3)));
        out.put(field::YOSHIKAWA, Kind::Number, Some(json!(self.yoshikawa)));
        out.put(
            field::INVERSE_CONDITION_NUMBER,
            Kind::Number,
            Some(json!(self.inverse_condition_number)),
        );
        out.put(
            field::CONDITION_NUMBER,
            Kind::Number,
            self.condition_number.map(|c| json!(c)),
        );
        out.put(field::CORE_A, Kind::NumberArray, Some(json!(self.core_a)));
        out.put(field::AXES_A, Kind::NumberArray, Some(json!(self.axes_a)));
        out.put(
            field::JACOBIAN_B,
            Kind::NumberArray,
            Some(json!(self.jacobian_b)),
        );
        for d in &self.directions {
            let l = &d.label;
            out.put(&field::r(l), Kind::Number, Some(json!(d.r)));
            out.put(&field::l(l), Kind::Number, Some(json!(d.l)));
            out.put(
                &field::delta_r_infinite(l),
                Kind::Boolean,
                Some(json!(d.delta_r_rad.is_none())),
            );
            let rad_deg = |v: Option<f64>| (v.map(|v| json!(v)), v.map(|v| json!(v.to_degrees())));
            let (rad, deg) = rad_deg(d.delta_r_rad);
            out.put(&field::delta_r_rad(l), Kind::Number, rad);
            out.put(&field::delta_r_deg(l), Kind::Number, deg);
            let (rad, deg) = rad_deg(d.delta_l_rad);
            out.put(&field::delta_l_rad(l), Kind::Number, rad);
            out.put(&field::delta_l_deg(l), Kind::Number, deg);
            out.put(
                &field::sigma_r(l),
                Kind::Number,
                d.sigma_r.map(|v| json!(v)),
            );
            out.put(
                &field::sigma_l(l),
                Kind::Number,
                d.sigma_l.map(|v| json!(v)),
            );
        }
        if let Some(m) = &self.mobility {
            for (i, r) in m.radii.iter().enumerate() {
                out.put(&field::radius_mobility(i + 1), Kind::Number, Some(json!(r)));
            }
            out.put(
                field::DETERMINANT_ROOT_MOBILITY,
                Kind::Number,
                Some(json!(m.determinant_root)),
            );
            for d in &m.directions {
                let l = &d.label;
                out.put(&field::r_mobility(l), Kind::Number, Some(json!(d.r)));
                out.put(&field::l_mobility(l), Kind::Number, Some(json!(d.l)));
                out.put(
                    &field::delta_r_mobility(l),
                    Kind::Number,
                    d.delta_r.map(|v| json!(v)),
                );
                out.put(
                    &field::delta_l_mobility(l),
                    Kind::Number,
                    d.delta_l.map(|v| json!(v)),
                );
            }
        }
    }
}

impl ArmRecord {
    /// Every field of the message (see [`ArmNumbers::emit`]).
    pub fn emit(&self, out: &mut dyn FieldSink) {
        use schema::Kind;
        out.put(field::FRAME, Kind::Integer, Some(json!(self.frame)));
        out.put(field::SIDE, Kind::String, Some(json!(self.side)));
        out.put(field::STATUS, Kind::String, Some(json!(self.status)));
        out.put(field::REASON, Kind::String, Some(json!(self.reason)));
        if let Some(n) = &self.numbers {
            n.emit(out);
        }
    }

    /// The message as JSON.
    pub fn to_json(&self) -> Value {
        let mut m = JsonFields::default();
        self.emit(&mut m);
        Value::Object(m.0)
    }
}

impl FrameStatusRecord {
    /// Every field of the message.
    pub fn emit(&self, out: &mut dyn FieldSink) {
        self.emit_with(None, out);
    }

    /// Every field of the message of a frame lost to damage, `lost` being its frame numbers
    /// (only lost frames carry them; the frame's own record does not hold them).
    pub fn emit_with(&self, lost: Option<LostNumbers>, out: &mut dyn FieldSink) {
        use schema::Kind;
        out.put(field::FRAME, Kind::Integer, Some(json!(self.frame)));
        out.put(field::STATUS, Kind::String, Some(json!(self.status)));
        out.put(field::REASON, Kind::String, Some(json!(self.reason)));
        // Only lost frames carry their frame numbers (their schema names them).
        out.put(
            field::COLOR_FRAME_NUMBER,
            Kind::Integer,
            lost.map(|l| json!(l.color_frame_number)),
        );
        out.put(
            field::DEPTH_FRAME_NUMBER,
            Kind::Integer,
            lost.map(|l| json!(l.depth_frame_number)),
        );
    }

    /// The message as JSON.
    pub fn to_json(&self) -> Value {
        self.to_json_with(None)
    }

    /// The message as JSON, with a lost frame's frame numbers.
    pub fn to_json_with(&self, lost: Option<LostNumbers>) -> Value {
        let mut m = JsonFields::default();
        self.emit_with(lost, &mut m);
        Value::Object(m.0)
    }
}

/// Receives a record's fields: the JSON message ([`JsonFields`]) or its schema
/// ([`schema::SchemaFields`]).
pub trait FieldSink {
    /// One field: its name, JSON type and value (`None` = absent from this message).
    fn put(&mut self, name: &str, kind: schema::Kind, value: Option<Value>);
}

/// Collects the present fields into a JSON object (keys ordered).
#[derive(Debug, Default)]
pub struct JsonFields(pub serde_json::Map<String, Value>);

impl FieldSink for JsonFields {
    fn put(&mut self, name: &str, _kind: schema::Kind, value: Option<Value>) {
        if let Some(v) = value {
            self.0.insert(name.to_string(), v);
        }
    }
}

/// How many frames ended with each status; serialised as `{name: count}` in name order,
/// statuses that never occurred left out (as the summary and `manipulens.end` write it).
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct StatusCounts([u64; Status::ALL.len()]);

impl StatusCounts {
    /// Counts one frame.
    pub fn add(&mut self, status: Status) {
        self.0[status as usize] += 1;
    }

    /// Frames with `status`.
    pub fn get(&self, status: Status) -> u64 {
        self.0[status as usize]
    }

    /// All frames counted.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// `(status, count)` of the statuses that occurred, in name order.
    pub fn iter(&self) -> impl Iterator<Item = (Status, u64)> + '_ {
        let mut by_name = Status::ALL;
        by_name.sort_by_key(|s| s.name());
        by_name
            .into_iter()
            .map(|s| (s, self.get(s)))
            .filter(|(_, n)| *n > 0)
    }
}

impl std::fmt::Debug for StatusCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_map()
            .entries(self.iter().map(|(k, v)| (k.name(), v)))
            .finish()
    }
}

impl Serialize for StatusCounts {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.iter().map(|(k, v)| (k.name(), v)))
    }
}
