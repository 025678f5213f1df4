//! From a frame's 3-D skeleton to one arm's assessment: torso frame B, assessment frame A,
//! joint angles (docs/CONVENTIONS.md), then [`super::assess_arm`].

use nalgebra::{Rotation3, Vector3};
use serde::Serialize;

use super::{assess_arm, ArmAssessment, AssessOptions};
use crate::arm::{ArmFailure, Skeleton3d};
use crate::kinematics::{ArmAngles, ArmModel, AssessmentFrame, Side, TorsoFrame};
use crate::record::Status;

/// Which segment lengths the Jacobian uses (`--lengths`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Lengths {
    /// This frame's measured |E − S| and |W − E|.
    Frame,
    /// The subject model's lengths for the session.
    Session,
}

/// One arm assessed in one frame, with the frames it was computed in.
#[derive(Debug, Clone, PartialEq)]
pub struct AssessedArm {
    /// Shoulder (colour camera frame, m): the origin of B and A.
    pub shoulder_c: Vector3<f64>,
    /// Wrist (colour camera frame, m).
    pub wrist_c: Vector3<f64>,
    /// B in the colour camera frame.
    pub torso_rotation: Rotation3<f64>,
    /// A in the colour camera frame.
    pub assessment_rotation: Rotation3<f64>,
    /// The joint angles.
    pub angles: ArmAngles,
    /// Upper-arm and forearm lengths of the Jacobian (m).
    pub lengths_m: (f64, f64),
    /// The assessment.
    pub assessment: ArmAssessment,
}

/// Assesses one arm frame after frame; keeps the previous angles, which decide the undefined
/// ones (q1 with the arm along the torso's x axis, q3 with a straight elbow).
#[derive(Debug, Clone)]
pub struct ArmAssessor {
    side: Side,
    lengths: Lengths,
    previous: Option<ArmAngles>,
}

fn degenerate(e: impl std::fmt::Display) -> ArmFailure {
    ArmFailure::new(Status::Degenerate, e.to_string())
}

impl ArmAssessor {
    /// An assessor of the `side` arm using `lengths` in the Jacobian.
    pub fn new(side: Side, lengths: Lengths) -> Self {
        ArmAssessor {
            side,
            lengths,
            previous: None,
        }
    }

    /// Assesses the arm in `skeleton`, with `up` in the camera frame and the subject's
    /// `session_lengths_m` (upper arm, forearm).
    pub fn assess(
        &mut self,
        skeleton: &Skeleton3d,
        up: &Vector3<f64>,
        session_lengths_m: (f64, f64),
        options: &AssessOptions,
    ) -> Result<AssessedArm, ArmFailure> {
        let points = skeleton.body_points();
        let torso = TorsoFrame::new(&points, self.side, up).map_err(degenerate)?;
        let frame_a = AssessmentFrame::new(&points, up).map_err(degenerate)?;
        let (ps, pe, pw) = match points.arm(self.side) {
            [Some(a), Some(b), Some(c)] => (a, b, c),
            _ => {
                return Err(ArmFailure::new(
                    Status::NoDepth,
                    "arm keypoint without depth",
                ))
            }
        };
        let (sb, eb, wb) = (
            torso.to_torso(&ps),
            torso.to_torso(&pe),
            torso.to_torso(&pw),
        );
        let angles = ArmAngles::from_keypoints(&sb, &eb, &wb, self.side, self.previous.as_ref())
            .map_err(degenerate)?;
        self.previous = Some(angles);
        let lengths_m = match self.lengths {
            Lengths::Frame => ((eb - sb).norm(), (wb - eb).norm()),
            Lengths::Session => session_lengths_m,
        };
        let model = ArmModel {
            side: self.side,
            upper: lengths_m.0,
            fore: lengths_m.1,
        };
        let assessment =
            assess_arm(&torso, &frame_a, &angles, &model, options).map_err(degenerate)?;
        Ok(AssessedArm {
            shoulder_c: ps,
            wrist_c: pw,
            torso_rotation: torso.rotation,
            assessment_rotation: frame_a.rotation,
            angles,
            lengths_m,
            assessment,
        })
    }
}
