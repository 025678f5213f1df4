//! Kinematics of the arm model of docs/CONVENTIONS.md (after Lenarčič & Umek 1994, as in the paper).
//!
//! * [`frames`]: the torso frame B and the gravity-aligned assessment frame A built from 3-D
//!   keypoints in the camera frame C;
//! * [`arm`]: joint angles q1…q4 from shoulder/elbow/wrist, forward kinematics and the analytic
//!   Jacobians of the reduced (q1, q2, q4; 3×3) and full (q1…q4; 3×4) models;
//! * [`chain`]: any serial chain as data (TOML joint lists, DH tables, a URDF subset) with
//!   generic forward kinematics, geometric Jacobians and the joint-space inertia `M(q)`; the arm
//!   above and a 7-DoF arm ship as descriptions;
//! * [`wrist`]: forearm rotation and wrist angles q5…q7 of the 7-DoF arm from the hand
//!   landmarks (wrist, index and pinky knuckles, thumb), held and flagged where undefined;
//! * [`anthropometry`]: segment masses and inertias of the arm (de Leva 1996) for `M(q)`.
//!
//! Everything is in metres and radians; vectors are expressed in the frame their name says.

pub mod anthropometry;
pub mod arm;
pub mod chain;
pub mod frames;
pub mod wrist;

pub use arm::{ArmAngles, ArmModel, ArmModelKind, Side};
pub use frames::{spine_axis, AssessmentFrame, BodyPoints, TorsoFrame};
pub use wrist::{HandLandmarks, WristAngles, WristHold};

use thiserror::Error;

/// Why a frame or an arm state could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// A keypoint the computation needs is missing.
    #[error("missing keypoint: {0}")]
    MissingKeypoint(&'static str),
    /// Two keypoints coincide, or are parallel to the up direction, so no frame exists.
    #[error("degenerate geometry: {0}")]
    Degenerate(&'static str),
    /// A keypoint or direction holds NaN or ±∞.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
}
