//! The arm stage: 2-D keypoints + depth → the 3-D shoulder, elbow and wrist of each arm.
//!
//! Every keypoint is first lifted from the depth around its pixel ([`depth`]); the neck and the
//! mid-hip, whose line tilts the torso frame, are then read from the torso's fitted surface
//! ([`torso`]). That is enough for the torso, but not for an arm whose forearm points at the
//! camera: then the elbow's and
//! the wrist's pixels show the hand in front of them. An [`ArmEstimator`] places the arm's
//! joints from what the camera saw, and says how it placed each one ([`DepthSource`]):
//!
//! * [`dense::DenseEstimator`] (`--arm-fit dense`, the default): an articulated three-capsule
//!   arm fitted to the arm's own depth pixels, the 2-D keypoints only guiding it.
//! * [`rays::RaysEstimator`] (`--arm-fit rays`, the first method): each joint stays on the viewing
//!   ray of its 2-D keypoint; a three-capsule arm model fits the ranges along those rays to the
//!   depth probed along the 2-D arm, with the subject's segment lengths and the previous frame
//!   as priors.
//! * [`given::GivenEstimator`]: the pose backend measured the keypoints in 3-D (e.g. OpenPose
//!   JSON with `pose_keypoints_3d`); they are used as they are.
//!
//! The hand landmarks of the 7-DoF arm (index, pinky, thumb) are deprojected next to the
//! placed wrist by [`hand`].
//!
//! What the session learns about the person (segment lengths) is the [`subject`] model; the
//! previous-frame state of a method lives in its estimator, one per arm. [`stage::ArmStage`]
//! runs the lifting, the input checks, the subject model and the estimator for a frame.

pub mod dense;
pub mod depth;
pub mod given;
pub mod hand;
pub mod keypoint;
pub mod rays;
pub mod segment;
pub mod stage;
pub mod subject;
pub mod torso;

pub use dense::hand_model::{HandDecision, HandModel};
pub use depth::{
    depth_at, lift_keypoint, surface_offset_m, AlignedDepth, DepthPixels, DepthWindow,
};
pub use hand::{lift_hand, Hand3d, HandLift};
pub use keypoint::{ArmJoints, DepthSource, Keypoint3d, Skeleton3d};
pub use stage::{ArmFit, ArmStage, DepthView, FrameSubject};
pub use subject::{ArmSubject, Length, LengthSource, SubjectPriors};

use nalgebra::Vector3;

use crate::kinematics::Side;
use crate::pose::Body25;
use crate::record::Status;

/// What an estimator gets for one arm in one frame.
#[derive(Debug, Clone, Copy)]
pub struct ArmInput<'a> {
    /// Which arm.
    pub side: Side,
    /// Its BODY-25 joints.
    pub joints: ArmJoints,
    /// The subject's 2-D keypoints (colour pixels).
    pub body: &'a Body25,
    /// The 3-D keypoints lifted so far (or given by the backend).
    pub skeleton: &'a Skeleton3d,
    /// Depth in the colour camera, with the camera model.
    pub depth: &'a DepthView<'a>,
    /// The torso's fitted surface in this frame ([`DepthView::lift_with_torso`]; `None` where
    /// its core showed too little depth).
    pub torso: Option<&'a torso::TorsoSurface>,
    /// The subject's upper-arm length now.
    pub upper_arm: Length,
    /// The subject's forearm length now.
    pub forearm: Length,
    /// The subject's shoulder breadth (m, joint centre to joint centre), once measured.
    pub shoulder_breadth: Option<f64>,
    /// World up in the colour camera frame (the torso frame's z when the mid-hip is missing).
    pub up: Vector3<f64>,
    /// The arm's hand landmarks (index, pinky, thumb), when the pose model marks them: they
    /// orient a flat hand in the dense fit.
    pub hand: Option<&'a crate::pose::HandKeypoints>,
}

/// The depth points a fit used, each with the arm segment it was assigned to (for the log:
/// what the fit saw).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArmCloud {
    /// Colour camera frame (m).
    pub points: Vec<[f32; 3]>,
    /// The segment of each point.
    pub segments: Vec<segment::ArmSegment>,
}

/// What an estimator found: the arm's joints with their provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmEstimate {
    /// Shoulder, elbow and wrist (colour camera frame).
    pub joints: [Keypoint3d; 3],
    /// How far the data departed from the fitted model, when the dense fit ran: the root mean
    /// square of its normalised residuals (`s`, the square root of its variance factor). 1: as
    /// far as the energy's standard deviations allow; 0.3: a third as far.
    pub fit_residual: Option<f64>,
    /// Covariance of q1…q4 (rad²) from the fit's normal matrix, when the fit constrained them.
    pub covariance: Option<[[f64; 4]; 4]>,
    /// Whether the camera sees the elbow, when the estimator judged it (the fitted arm does
    /// not hide it behind the forearm or hand).
    pub elbow_visible: Option<bool>,
    /// The points the fit used, when a dense fit ran.
    pub cloud: Option<std::sync::Arc<ArmCloud>>,
}

/// Why an arm could not be estimated: a per-frame status and its reason, never a run error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArmFailure {
    /// The arm's status.
    pub status: Status,
    /// Why, in words for the log.
    pub reason: String,
}

impl ArmFailure {
    /// A failure with `status` and `reason`.
    pub fn new(status: Status, reason: impl Into<String>) -> Self {
        ArmFailure {
            status,
            reason: reason.into(),
        }
    }
}

/// A method that places one arm's joints. One instance per arm: its previous-frame state is
/// that arm's.
pub trait ArmEstimator: Send {
    /// The method's name (`--arm-fit`).
    fn name(&self) -> &'static str;
    /// Places the arm's shoulder, elbow and wrist in this frame.
    fn estimate(&mut self, input: &ArmInput) -> Result<ArmEstimate, ArmFailure>;

    /// Whether the subject model learns the segment lengths from the lifted keypoints before
    /// this estimator runs (else from the estimate's joints where it saw the elbow).
    fn learns_from_lifted(&self) -> bool {
        true
    }

    /// The session's hand model and what chose it, once the estimator has chosen one (the
    /// dense fit's round or flat hand, [`HandDecision`]); `None` for estimators without one.
    fn hand_decision(&self) -> Option<HandDecision> {
        None
    }
}
