//! The arm stage of one frame: lift the skeleton, check what each arm needs, let the subject
//! model learn, and run the arm's estimator.

use nalgebra::Vector3;

use super::dense::DenseEstimator;
use super::depth::{lift_keypoint, AlignedDepth, DepthWindow};
use super::given::GivenEstimator;
use super::rays::RaysEstimator;
use super::subject::SubjectPriors;
use super::torso::TorsoSurface;
use super::{
    ArmEstimate, ArmEstimator, ArmFailure, ArmInput, ArmJoints, ArmSubject, DepthSource,
    Keypoint3d, Length, Skeleton3d,
};
use crate::camera::{deproject_pixel_to_point, Intrinsics};
use crate::kinematics::Side;
use crate::pose::{Body25, Hands, Joint};
use crate::record::Status;

/// What the arm stage sees of one frame's subject (its 3-D skeleton aside, which each arm
/// updates in turn).
#[derive(Debug, Clone, Copy)]
pub struct FrameSubject<'a> {
    /// The 2-D keypoints.
    pub body: &'a Body25,
    /// The hands' landmarks (they orient a flat hand, and the 7-DoF arm's wrist).
    pub hands: &'a Hands,
    /// The depth in colour.
    pub depth: &'a DepthView<'a>,
    /// The torso's fitted surface ([`DepthView::lift_with_torso`]), where it could be fitted.
    pub torso: Option<&'a TorsoSurface>,
    /// World up in the colour camera frame.
    pub up: &'a Vector3<f64>,
}

/// Depth aligned to the colour image, with the colour camera's model and the lookup window.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    /// The aligned depth (possibly only around the subject).
    pub aligned: AlignedDepth<'a>,
    /// The colour camera.
    pub intrinsics: Intrinsics,
    /// How depth is read around a pixel.
    pub window: DepthWindow,
}

impl<'a> DepthView<'a> {
    /// A `width × height` depth image in mm, valid everywhere, with the default window: the
    /// test scenes' view.
    #[cfg(test)]
    pub(crate) fn whole(width: u32, height: u32, data: &'a [u16], intrinsics: Intrinsics) -> Self {
        DepthView {
            aligned: AlignedDepth {
                width,
                height,
                data: data.into(),
                scale: 0.001,
                valid: crate::camera::PixelRect::whole(width, height),
            },
            intrinsics,
            window: DepthWindow::default(),
        }
    }
}

impl DepthView<'_> {
    /// The unit viewing ray through colour pixel `px` (librealsense's deprojection).
    pub fn ray(&self, px: [f64; 2]) -> Vector3<f64> {
        let r = deproject_pixel_to_point(&self.intrinsics, [px[0] as f32, px[1] as f32], 1.0);
        Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64).normalize()
    }

    /// The point at depth `d` (m) behind colour pixel `px`.
    pub fn deproject(&self, px: [f64; 2], d: f64) -> [f64; 3] {
        let p = deproject_pixel_to_point(&self.intrinsics, [px[0] as f32, px[1] as f32], d as f32);
        [p[0] as f64, p[1] as f64, p[2] as f64]
    }

    /// Every keypoint of `body` lifted from the depth around its pixel; the neck and the
    /// mid-hip then put on the torso's line behind its fitted surface, where the torso's core
    /// shows enough depth ([`TorsoSurface::place_torso_line`]).
    pub fn lift(&self, body: &Body25) -> Skeleton3d {
        self.lift_with_torso(body).0
    }

    /// [`DepthView::lift`], with the torso's fitted surface it used (`None` where the torso's
    /// core showed too little depth): the dense fit takes the torso's flank from it, so the
    /// surface is fitted once per frame ([`ArmInput::torso`]).
    pub fn lift_with_torso(&self, body: &Body25) -> (Skeleton3d, Option<TorsoSurface>) {
        let deproject = |px: [f64; 2], d: f64| self.deproject(px, d);
        let mut skeleton = Skeleton3d::from_fn(|j| {
            let kp = &body[j];
            let px = kp.is_present().then_some([kp.x as f64, kp.y as f64]);
            lift_keypoint(j, px, &self.aligned, &deproject, &self.window)
        });
        let torso = TorsoSurface::fit(self, body);
        if let Some(t) = &torso {
            t.place_torso_line(&mut skeleton, self, body);
        }
        (skeleton, torso)
    }
}

impl Skeleton3d {
    /// The backend's own 3-D keypoints (BODY-25 order; missing where absent).
    pub fn given(points: &[Option<[f64; 3]>]) -> Self {
        Skeleton3d::from_fn(|j| match points.get(j.index()).copied().flatten() {
            Some(p) => Keypoint3d {
                position: Some(p),
                source: DepthSource::Given,
                samples: 0,
            },
            None => Keypoint3d::MISSING,
        })
    }
}

/// Which estimator places the arms (`--arm-fit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmFit {
    /// The arm model fitted to the arm's depth pixels ([`DenseEstimator`]).
    #[default]
    Dense,
    /// Each joint on its keypoint's viewing ray ([`RaysEstimator`]).
    Rays,
}

impl ArmFit {
    /// `"dense"` or `"rays"`.
    pub fn name(self) -> &'static str {
        match self {
            ArmFit::Dense => "dense",
            ArmFit::Rays => "rays",
        }
    }
}

/// One arm of the stage: its subject model and its estimators.
struct ArmSlot {
    side: Side,
    subject: ArmSubject,
    fitted: Box<dyn ArmEstimator>,
    given: GivenEstimator,
}

/// An arm placed in this frame, with the subject's lengths at the time.
#[derive(Debug, Clone, PartialEq)]
pub struct StagedArm {
    /// The estimator's result (already written into the skeleton).
    pub estimate: ArmEstimate,
    /// The subject's upper-arm length.
    pub upper_arm: Length,
    /// The subject's forearm length.
    pub forearm: Length,
}

/// The arm stage of a session: one subject model and one estimator set per assessed arm.
pub struct ArmStage {
    arms: Vec<ArmSlot>,
}

/// Keypoints the torso frame needs besides the arm's own.
const TORSO: [Joint; 3] = [Joint::Neck, Joint::RShoulder, Joint::LShoulder];

impl ArmStage {
    /// A stage for the arms `sides`, in that order, of a subject the user told `priors` about,
    /// placed by `fit`.
    pub fn new(sides: &[Side], priors: SubjectPriors, fit: ArmFit) -> Self {
        ArmStage {
            arms: sides
                .iter()
                .map(|&side| ArmSlot {
                    side,
                    subject: ArmSubject::new(priors),
                    fitted: match fit {
                        ArmFit::Dense => Box::new(DenseEstimator::default()),
                        ArmFit::Rays => Box::new(RaysEstimator::default()),
                    },
                    given: GivenEstimator,
                })
                .collect(),
        }
    }

    /// The arms, in order.
    pub fn sides(&self) -> impl Iterator<Item = Side> + '_ {
        self.arms.iter().map(|a| a.side)
    }

    /// What the session learned about arm `k`.
    pub fn subject(&self, k: usize) -> &ArmSubject {
        &self.arms[k].subject
    }

    /// Learns from this frame's lifted `skeleton`, before any arm is placed in it: each arm's
    /// subject model takes the other arm's forearm where its shoulder, elbow and wrist were
    /// measured in depth (see [`ArmSubject::observe_other_arm`]), and the shoulder breadth
    /// where both shoulders were.
    pub fn observe(&mut self, skeleton: &Skeleton3d) {
        let measured = |j| match skeleton[j].source {
            DepthSource::Measured => skeleton[j].vector(),
            _ => None,
        };
        let shoulders = [Joint::RShoulder, Joint::LShoulder].map(measured);
        for slot in &mut self.arms {
            let other = ArmJoints::of(slot.side.other());
            if let [Some(s), Some(e), Some(w)] = other.all().map(measured) {
                slot.subject.observe_other_arm(&s, &e, &w);
            }
            if let [Some(r), Some(l)] = shoulders {
                slot.subject.observe_shoulders(&r, &l);
            }
        }
    }

    /// Places arm `k` of the frame's `subject` and writes its joints into `skeleton`.
    pub fn estimate(
        &mut self,
        k: usize,
        subject: &FrameSubject,
        skeleton: &mut Skeleton3d,
    ) -> Result<StagedArm, ArmFailure> {
        let FrameSubject {
            body,
            hands,
            depth,
            torso,
            up,
        } = *subject;
        let slot = &mut self.arms[k];
        let joints = ArmJoints::of(slot.side);
        check_inputs(body, skeleton, joints)?;
        let given = skeleton[joints.elbow].source == DepthSource::Given;
        // Keypoints measured in 3-D by the pose backend are used as they are.
        let estimator: &mut dyn ArmEstimator = if given {
            &mut slot.given
        } else {
            slot.fitted.as_mut()
        };
        let lifted = |j| skeleton[j].vector();
        if estimator.learns_from_lifted() {
            if let [Some(s), Some(e), Some(w)] = joints.all().map(lifted) {
                slot.subject.observe(&s, &e, &w);
            }
        }
        let input = ArmInput {
            side: slot.side,
            joints,
            body,
            skeleton,
            depth,
            torso,
            upper_arm: slot.subject.upper_arm(),
            forearm: slot.subject.forearm(),
            shoulder_breadth: slot.subject.shoulder_breadth(),
            up: *up,
            hand: hands.side(slot.side),
        };
        let estimate = estimator.estimate(&input)?;
        if let Some(hand) = estimator.hand_decision() {
            slot.subject.set_hand_decision(hand);
        }
        // The fit's own joints, where it saw the elbow with the whole arm across the view.
        if !estimator.learns_from_lifted() && estimate.elbow_visible == Some(true) {
            if let [Some(s), Some(e), Some(w)] = estimate.joints.map(|k| k.vector()) {
                slot.subject.observe_spread(&s, &e, &w);
            }
        }
        let (upper_arm, forearm) = (input.upper_arm, input.forearm);
        for (j, k3) in joints.all().into_iter().zip(estimate.joints) {
            skeleton[j] = k3;
        }
        Ok(StagedArm {
            estimate,
            upper_arm,
            forearm,
        })
    }
}

/// The arm's and the torso's keypoints must be detected, and the torso, the shoulder and the
/// wrist must have depth (the elbow is the estimator's to place).
fn check_inputs(body: &Body25, skeleton: &Skeleton3d, arm: ArmJoints) -> Result<(), ArmFailure> {
    for j in TORSO.into_iter().chain([arm.elbow, arm.wrist]) {
        if !body[j].is_present() {
            return Err(ArmFailure::new(
                Status::MissingKeypoint,
                format!("{} not detected", j.name()),
            ));
        }
    }
    for j in TORSO.into_iter().chain([arm.shoulder, arm.wrist]) {
        if skeleton[j].source == DepthSource::Missing {
            return Err(ArmFailure::new(
                Status::NoDepth,
                format!("no valid depth at {}", j.name()),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::LengthSource;

    fn at(x: f64, y: f64, z: f64, source: DepthSource) -> Keypoint3d {
        Keypoint3d {
            position: Some([x, y, z]),
            source,
            samples: 9,
        }
    }

    /// A dense stage for both arms, and a skeleton with nothing lifted yet.
    fn both_arms() -> (ArmStage, Skeleton3d) {
        let stage = ArmStage::new(
            &[Side::Right, Side::Left],
            SubjectPriors::default(),
            ArmFit::Dense,
        );
        (stage, Skeleton3d::from_fn(|_| Keypoint3d::MISSING))
    }

    /// Each assessed arm learns the other arm's forearm from the lifted skeleton, and only
    /// where its shoulder, elbow and wrist were measured in depth.
    #[test]
    fn each_arm_learns_the_other_arms_measured_forearm() {
        let (mut stage, mut skeleton) = both_arms();
        skeleton[Joint::LShoulder] = at(0.2, 0.0, 2.0, DepthSource::Measured);
        skeleton[Joint::RShoulder] = at(-0.2, 0.0, 2.0, DepthSource::Measured);
        skeleton[Joint::LElbow] = at(0.2, 0.3, 2.0, DepthSource::Measured);
        skeleton[Joint::LWrist] = at(0.22, 0.55, 2.02, DepthSource::Measured);
        // The right arm's wrist was only constrained: the left arm learns nothing from it.
        skeleton[Joint::RElbow] = at(-0.2, 0.3, 2.0, DepthSource::Measured);
        skeleton[Joint::RWrist] = at(-0.22, 0.55, 2.02, DepthSource::Constrained);
        for _ in 0..crate::arm::subject::MIN_CALIBRATION_SAMPLES {
            stage.observe(&skeleton);
        }
        let right = stage.subject(0).forearm();
        assert_eq!(right.source, LengthSource::OtherArm);
        assert!(
            (right.m - (0.02f64.powi(2) + 0.25f64.powi(2) + 0.02f64.powi(2)).sqrt()).abs() < 1e-12
        );
        assert_eq!(stage.subject(1).forearm().source, LengthSource::Default);
    }

    /// Both arms learn the shoulder breadth where both shoulders were measured in depth, and
    /// not from a shoulder whose depth was only constrained.
    #[test]
    fn both_arms_learn_the_shoulder_breadth_from_measured_shoulders() {
        let (mut stage, mut skeleton) = both_arms();
        skeleton[Joint::RShoulder] = at(-0.18, 0.0, 2.0, DepthSource::Measured);
        skeleton[Joint::LShoulder] = at(0.18, 0.0, 2.0, DepthSource::Constrained);
        for _ in 0..crate::arm::subject::MIN_CALIBRATION_SAMPLES {
            stage.observe(&skeleton);
        }
        assert_eq!(stage.subject(0).shoulder_breadth(), None);
        skeleton[Joint::LShoulder] = at(0.18, 0.0, 2.0, DepthSource::Measured);
        for _ in 0..crate::arm::subject::MIN_CALIBRATION_SAMPLES {
            stage.observe(&skeleton);
        }
        for k in 0..2 {
            let b = stage.subject(k).shoulder_breadth().unwrap();
            assert!((b - 0.36).abs() < 1e-12, "{b}");
        }
    }
}
