//! What the pipeline hands a sink for one frame, beside the frame itself: the typed results of
//! every stage, no message format.

use nalgebra::{Rotation3, Vector3};

use super::{ArmRecord, FrameStatusRecord, Status};
use crate::arm::Skeleton3d;
use crate::pose::{Body25, Hands};

/// An arm's pose in the camera, for the 3-D scene (present when the arm was assessed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    /// Shoulder (colour camera frame, m): origin of the torso frame B and of A.
    pub shoulder_c: Vector3<f64>,
    /// Wrist (colour camera frame, m): where the ellipsoids are drawn.
    pub wrist_c: Vector3<f64>,
    /// B in the camera frame.
    pub torso_rotation: Rotation3<f64>,
    /// A in the camera frame.
    pub assessment_rotation: Rotation3<f64>,
}

/// One arm's outcome in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmOutcome {
    /// The logged record.
    pub record: ArmRecord,
    /// Its geometry, when assessed.
    pub geometry: Option<ArmGeometry>,
    /// The depth points the arm fit used, by segment (dense fit only).
    pub cloud: Option<std::sync::Arc<crate::arm::ArmCloud>>,
}

/// Every stage's result for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Log time (ns): the frame's colour capture time.
    pub time_ns: u64,
    /// The frame's status.
    pub status: FrameStatusRecord,
    /// The depth of the whole frame aligned to colour, when it was computed (`--depth-image
    /// aligned`); a capture recorded aligned has its own depth in colour already.
    pub aligned_depth: Option<Vec<u16>>,
    /// The subject's 2-D keypoints, when a subject was found.
    pub body: Option<Body25>,
    /// The subject's hand landmarks, where the pose model gave them.
    pub hands: Hands,
    /// The subject's 3-D skeleton after the arm stage, when a subject was found.
    pub skeleton: Option<Skeleton3d>,
    /// One outcome per assessed arm, in the session's arm order (none for skipped frames).
    pub arms: Vec<ArmOutcome>,
}

impl FrameRecord {
    /// A frame whose images are not logged (outside `--frames`).
    pub fn is_skipped(&self) -> bool {
        self.status.status == Status::Skipped
    }

    /// A frame lost to damage of the capture (it has no images).
    pub fn is_lost(&self) -> bool {
        self.status.status == Status::Lost
    }
}
