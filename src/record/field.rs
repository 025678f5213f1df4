//! Field names of the log's JSON messages: the one place they are spelled.
//!
//! The writer ([`super::ArmRecord::emit`]) and every reader (`report`, its CSV, `experiment`,
//! the examples) call these, so renaming a field is a change here (and a layout version bump,
//! [`crate::sink::topics::LAYOUT_VERSION`]).

/// Frame index (both messages).
pub const FRAME: &str = "frame";
/// Arm side (`right`/`left`).
pub const SIDE: &str = "side";
/// Status name ([`super::Status::name`]).
pub const STATUS: &str = "status";
/// Why not assessed.
pub const REASON: &str = "reason";
/// Colour frame number of a frame lost to damage (`/frame/status`, lost frames only).
pub const COLOR_FRAME_NUMBER: &str = "color_frame_number";
/// Depth frame number of a frame lost to damage (`/frame/status`, lost frames only).
pub const DEPTH_FRAME_NUMBER: &str = "depth_frame_number";
/// q1 undefined flag.
pub const Q1_UNDEFINED: &str = "q1_undefined";
/// q3 undefined flag.
pub const Q3_UNDEFINED: &str = "q3_undefined";
/// Why the 7-DoF arm's q5…q7 are held in this frame (`missing_landmark`, `degenerate`,
/// `thumb_mismatch`, `singular`); absent when none is.
pub const WRIST_HOLD: &str = "wrist_hold";
/// Hand length in the 7-DoF Jacobian (m), wrist joint centre → hand centre.
pub const HAND_M: &str = "hand_m";
/// Where the hand length came from (`height`, `measured`, `default`).
pub const HAND_SOURCE: &str = "hand_source";
/// The hand landmarks of the 7-DoF arm, field prefixes of [`joint_camera_m`].
pub const HAND_LANDMARKS: [&str; 3] = ["index", "pinky", "thumb"];

/// Joint angle `i` (5…7 of the 7-DoF arm) undefined flag: `q5_undefined`.
pub fn q_undefined(i: usize) -> String {
    format!("q{i}_undefined")
}

/// Arm model of the Jacobian (`reduced`/`full`/`arm7`).
pub const MODEL: &str = "model";
/// Upper-arm length in the Jacobian (m).
pub const UPPER_ARM_M: &str = "upper_arm_m";
/// Forearm length in the Jacobian (m).
pub const FOREARM_M: &str = "forearm_m";
/// The dense fit's root mean square normalised residual (1: the depth departs from the model as
/// far as the energy's standard deviations allow).
pub const FIT_RESIDUAL: &str = "fit_residual";
/// Numerical rank.
pub const RANK: &str = "rank";
/// Rank below 3.
pub const SINGULAR: &str = "singular";
/// Yoshikawa's measure.
pub const YOSHIKAWA: &str = "yoshikawa";
/// `r_min / r_max`.
pub const INVERSE_CONDITION_NUMBER: &str = "inverse_condition_number";
/// `r_max / r_min`.
pub const CONDITION_NUMBER: &str = "condition_number";
/// Core matrix in A.
pub const CORE_A: &str = "core_a";
/// Principal axes in A.
pub const AXES_A: &str = "axes_a";
/// Jacobian in B.
pub const JACOBIAN_B: &str = "jacobian_b";

/// Principal radius `i` (1…3) of the mobility ellipsoid: `radius_mobility_1`.
pub fn radius_mobility(i: usize) -> String {
    format!("radius_mobility_{i}")
}
/// `sqrt(det Λ)` of the mobility ellipsoid.
pub const DETERMINANT_ROOT_MOBILITY: &str = "determinant_root_mobility";
/// Mobility-ellipsoid radius along a direction: `r_mobility_h3`.
pub fn r_mobility(label: &str) -> String {
    format!("r_mobility_{label}")
}
/// Mobility pseudo-ellipsoid radius: `l_mobility_h3`.
pub fn l_mobility(label: &str) -> String {
    format!("l_mobility_{label}")
}
/// `d / r` with the mobility weighting (√kg·m/s): `delta_r_mobility_h3`.
pub fn delta_r_mobility(label: &str) -> String {
    format!("delta_r_mobility_{label}")
}
/// `d / l` with the mobility weighting: `delta_l_mobility_h3`.
pub fn delta_l_mobility(label: &str) -> String {
    format!("delta_l_mobility_{label}")
}

/// Joint angle `i` (1…7) in radians: `q2_rad`.
pub fn q_rad(i: usize) -> String {
    format!("q{i}_rad")
}
/// Joint angle `i` (1…7) in degrees: `q2_deg`.
pub fn q_deg(i: usize) -> String {
    format!("q{i}_deg")
}
/// Principal radius `i` (1…3): `radius_1`.
pub fn radius(i: usize) -> String {
    format!("radius_{i}")
}
/// A joint's camera-frame position (m): `elbow_camera_m`.
pub fn joint_camera_m(joint: &str) -> String {
    format!("{joint}_camera_m")
}
/// How a joint's depth was obtained: `elbow_depth`.
pub fn joint_depth(joint: &str) -> String {
    format!("{joint}_depth")
}
/// Ellipsoid radius along a direction: `r_h3`.
pub fn r(label: &str) -> String {
    format!("r_{label}")
}
/// Pseudo-ellipsoid radius along a direction: `l_h3`.
pub fn l(label: &str) -> String {
    format!("l_{label}")
}
/// First-order standard deviation of r from the arm fit's covariance: `sigma_r_h3`.
pub fn sigma_r(label: &str) -> String {
    format!("sigma_r_{label}")
}
/// First-order standard deviation of l from the arm fit's covariance: `sigma_l_h3`.
pub fn sigma_l(label: &str) -> String {
    format!("sigma_l_{label}")
}
/// δr is infinite (r = 0): `delta_r_h3_infinite`.
pub fn delta_r_infinite(label: &str) -> String {
    format!("delta_r_{label}_infinite")
}
/// δr in radians: `delta_r_h3_rad`.
pub fn delta_r_rad(label: &str) -> String {
    format!("delta_r_{label}_rad")
}
/// δr in degrees: `delta_r_h3_deg`.
pub fn delta_r_deg(label: &str) -> String {
    format!("delta_r_{label}_deg")
}
/// δl in radians: `delta_l_h3_rad`.
pub fn delta_l_rad(label: &str) -> String {
    format!("delta_l_{label}_rad")
}
/// δl in degrees: `delta_l_h3_deg`.
pub fn delta_l_deg(label: &str) -> String {
    format!("delta_l_{label}_deg")
}
/// The direction label of an `r_<label>` field name, if it is one.
pub fn r_label(name: &str) -> Option<&str> {
    name.strip_prefix("r_")
}
