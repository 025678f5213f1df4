//! From a frame's 3-D skeleton to one arm's assessment: torso frame B, assessment frame A,
//! joint angles (docs/CONVENTIONS.md), then [`super::assess_arm`]. For the 7-DoF arm also the
//! forearm and wrist angles from the hand landmarks ([`crate::kinematics::wrist`]) and the hand
//! length: from `--subject-height` (de Leva's proportion), else the session median of the
//! measured |knuckle midpoint − wrist| (0.05–0.15 m, after five frames), else de Leva's mean.

use nalgebra::{Rotation3, Vector3};
use serde::Serialize;

use super::{assess_arm, ArmAssessment, AssessOptions};
use crate::arm::{ArmFailure, Hand3d, Skeleton3d};
use crate::kinematics::anthropometry::{Segment, Sex, Subject};
use crate::kinematics::arm::DEFAULT_HAND_M;
use crate::kinematics::{
    ArmAngles, ArmModel, ArmModelKind, AssessmentFrame, HandLandmarks, Side, TorsoFrame,
    WristAngles,
};
use crate::record::{HandSource, Status};

/// Measured hand lengths outside this range (m) are not learned.
const HAND_RANGE_M: (f64, f64) = (0.05, 0.15);
/// Measurements before the session median replaces the default.
const MIN_HAND_SAMPLES: usize = 5;
/// At most this many measurements are kept (the first ones of the session).
const MAX_HAND_SAMPLES: usize = 4096;

/// The 7-DoF arm's hand length over a session.
#[derive(Debug, Clone)]
pub struct HandLength {
    from_height: Option<f64>,
    samples: Vec<f64>,
}

impl HandLength {
    /// The hand length of a subject of stature `height_m`, when given.
    pub fn new(height_m: Option<f64>) -> Self {
        let from_height = height_m.map(|h| match Subject::new(None, Some(h), Sex::Male) {
            Ok(s) => s.segment_length(Segment::Hand),
            Err(_) => DEFAULT_HAND_M * h / 1.741,
        });
        HandLength {
            from_height,
            samples: Vec::new(),
        }
    }

    /// Learns one measured |knuckle midpoint − wrist| (m).
    pub fn observe(&mut self, m: f64) {
        if m.is_finite()
            && (HAND_RANGE_M.0..=HAND_RANGE_M.1).contains(&m)
            && self.samples.len() < MAX_HAND_SAMPLES
        {
            self.samples.push(m);
        }
    }

    /// The length now and its source (a session median of an even count is the upper of the
    /// two middle values, as for the other segments).
    pub fn current(&self) -> (f64, HandSource) {
        if let Some(h) = self.from_height {
            return (h, HandSource::Height);
        }
        if self.samples.len() >= MIN_HAND_SAMPLES {
            let mut s = self.samples.clone();
            s.sort_by(f64::total_cmp);
            return (s[s.len() / 2], HandSource::Measured);
        }
        (DEFAULT_HAND_M, HandSource::Default)
    }
}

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
    /// The 7-DoF arm's hand: length, its source and the landmarks (colour camera frame).
    pub hand: Option<AssessedHand>,
}

/// The hand of a 7-DoF assessment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssessedHand {
    /// Hand length in the Jacobian (m).
    pub length_m: f64,
    /// Where it came from.
    pub source: HandSource,
    /// Index, pinky, thumb (colour camera frame, m), where lifted.
    pub landmarks_c: [Option<[f64; 3]>; 3],
}

/// Assesses one arm frame after frame; keeps the previous angles, which decide the undefined
/// ones (q1 with the arm along the torso's x axis, q3 with a straight elbow).
#[derive(Debug, Clone)]
pub struct ArmAssessor {
    side: Side,
    lengths: Lengths,
    previous: Option<ArmAngles>,
    hand_length: HandLength,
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
            hand_length: HandLength::new(None),
        }
    }

    /// The subject's stature, for the 7-DoF arm's hand length.
    pub fn with_height(mut self, height_m: Option<f64>) -> Self {
        self.hand_length = HandLength::new(height_m);
        self
    }

    /// Assesses the arm in `skeleton`, with `up` in the camera frame and the subject's
    /// `session_lengths_m` (upper arm, forearm); `hand` holds the 3-D hand landmarks the
    /// 7-DoF arm needs (none: its wrist angles are held and flagged).
    pub fn assess(
        &mut self,
        skeleton: &Skeleton3d,
        hand: Option<&Hand3d>,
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
        let mut angles =
            ArmAngles::from_keypoints(&sb, &eb, &wb, self.side, self.previous.as_ref())
                .map_err(degenerate)?;
        let mut assessed_hand = None;
        if options.model == ArmModelKind::Arm7 {
            let to_b = |p: Option<Vector3<f64>>| p.map(|p| torso.to_torso(&p));
            let h = hand.copied().unwrap_or_default();
            let landmarks = HandLandmarks {
                index: to_b(h.index),
                pinky: to_b(h.pinky),
                thumb: to_b(h.thumb),
            };
            let previous = self.previous.as_ref().and_then(|p| p.wrist.as_ref());
            let w = WristAngles::from_landmarks(self.side, &angles.q, &wb, &landmarks, previous);
            if let (Some(i), Some(p), None) = (landmarks.index, landmarks.pinky, w.hold) {
                self.hand_length.observe(((i + p) * 0.5 - wb).norm());
            }
            angles.wrist = Some(w);
            let (length_m, source) = self.hand_length.current();
            let c = |p: Option<Vector3<f64>>| p.map(|p| [p.x, p.y, p.z]);
            assessed_hand = Some(AssessedHand {
                length_m,
                source,
                landmarks_c: [c(h.index), c(h.pinky), c(h.thumb)],
            });
        }
        self.previous = Some(angles);
        let lengths_m = match self.lengths {
            Lengths::Frame => ((eb - sb).norm(), (wb - eb).norm()),
            Lengths::Session => session_lengths_m,
        };
        let model = ArmModel {
            side: self.side,
            upper: lengths_m.0,
            fore: lengths_m.1,
            hand: assessed_hand.map_or(DEFAULT_HAND_M, |h| h.length_m),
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
            hand: assessed_hand,
        })
    }
}
