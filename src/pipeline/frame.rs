//! One frame through the stages after the pose model: world up, depth in the colour camera,
//! the arm stage and the assessment of each arm, merged into the frame's record.

use super::summary::ArmTally;
use super::{AssessConfig, PipelineError};
use crate::arm::{
    lift_hand, AlignedDepth, ArmFailure, ArmStage, DepthPixels, DepthView, DepthWindow,
    FrameSubject, HandLift, Skeleton3d,
};
use crate::assess::uncertainty::direction_sigmas;
use crate::assess::ArmAssessor;
use crate::camera::{AlignContext, AlignMethod, AlignOnDemand, CameraError, Combine, PixelRect};
use crate::kinematics::{ArmModelKind, Side};
use crate::pose::{Body25, Detection, Hands};
use crate::record::{
    ArmGeometry, ArmNumbers, ArmOutcome, ArmRecord, FrameRecord, FrameStatusRecord, JointRecord,
    Status, StatusCounts,
};
use crate::sink::session::DepthImage;
use crate::sink::ImageLogging;
use crate::source::{Calibration, RgbdFrame};
use crate::world_up::WorldUpEstimator;

/// How far around the subject's keypoints (as a share of their box's larger side) the arm
/// stage may read depth.
const SUBJECT_MARGIN: f64 = 0.3;

/// Why a frame is lost: where the damage was and which of its images were in it.
fn lost_reason(frame: &RgbdFrame) -> String {
    let Some(lost) = &frame.lost else {
        return String::new();
    };
    let (c, d) = (frame.color_frame_number, frame.depth_frame_number);
    let which = match (lost.color, lost.depth) {
        (true, true) => format!("colour frame {c} and depth frame {d} were"),
        (true, false) => format!("colour frame {c} was (depth frame {d} is unpaired)"),
        _ => format!("depth frame {d} was (colour frame {c} is unpaired)"),
    };
    format!("{which} in damaged data of the capture ({})", lost.location)
}

/// The stages' state across the frames of a session, and what they add up to.
pub struct FrameStages<'c> {
    config: &'c AssessConfig,
    calibration: &'c Calibration,
    /// Built on the first frame, which carries the depth scale.
    align: Option<AlignContext>,
    window: DepthWindow,
    /// World up.
    pub world_up: WorldUpEstimator,
    /// The arm stage.
    pub arms: ArmStage,
    assessors: Vec<ArmAssessor>,
    /// Per arm, what its frames add up to.
    pub tallies: Vec<ArmTally>,
    /// Frames per status.
    pub counts: StatusCounts,
}

impl<'c> FrameStages<'c> {
    /// The stages of a session with `config` on a capture with `calibration`.
    pub fn new(config: &'c AssessConfig, calibration: &'c Calibration) -> Self {
        let n = config.assess.directions.len();
        FrameStages {
            config,
            calibration,
            align: None,
            window: DepthWindow::default(),
            world_up: WorldUpEstimator::new(config.world_up, calibration.depth_to_color),
            arms: ArmStage::new(&config.arms, config.subject, config.arm_fit),
            assessors: config
                .arms
                .iter()
                .map(|&s| ArmAssessor::new(s, config.lengths).with_height(config.subject.height_m))
                .collect(),
            tallies: config.arms.iter().map(|&s| ArmTally::new(s, n)).collect(),
            counts: StatusCounts::default(),
        }
    }

    /// The record of one frame.
    pub fn process(
        &mut self,
        frame: &RgbdFrame,
        detection: Detection,
    ) -> Result<FrameRecord, PipelineError> {
        let accel = frame.accel.iter().map(|s| (s.timestamp_ms, s.xyz));
        let up = self.world_up.next_frame(accel)?;
        if self.align.is_none() && !self.calibration.depth_aligned_to_color {
            let c = self.calibration;
            self.align = Some(AlignContext::new(
                c.depth,
                c.color,
                c.depth_to_color,
                frame.depth.scale,
                AlignMethod::default(),
            ));
        }
        let mut record = FrameRecord {
            time_ns: (frame.color_timestamp_ms.max(0.0) * 1e6).round() as u64,
            status: FrameStatusRecord {
                frame: frame.index,
                status: Status::Assessed,
                reason: String::new(),
            },
            aligned_depth: None,
            body: None,
            hands: Hands::default(),
            skeleton: None,
            arms: Vec::new(),
        };
        match detection {
            Detection::Skipped => self.set_status(&mut record, Status::Skipped, "outside --frames"),
            Detection::Lost => self.set_status(&mut record, Status::Lost, &lost_reason(frame)),
            Detection::NoPerson => {
                self.align_whole(frame, &mut record);
                let reason = "the pose model found nobody";
                for &side in &self.config.arms {
                    let r = ArmRecord::failed(frame.index, side, Status::NoPerson, reason);
                    record.arms.push(ArmOutcome {
                        record: r,
                        geometry: None,
                        cloud: None,
                    });
                }
                self.set_status(&mut record, Status::NoPerson, reason);
            }
            Detection::Subject {
                body,
                given_3d,
                hands,
            } => {
                self.align_whole(frame, &mut record);
                self.subject(frame, *body, given_3d, &hands, &up, &mut record);
                record.hands = hands;
            }
        }
        self.counts.add(record.status.status);
        Ok(record)
    }

    /// Adds a frame's assessed arms to the session's tallies, as they are logged (after any
    /// smoothing).
    pub fn account(&mut self, record: &FrameRecord) {
        for (tally, arm) in self.tallies.iter_mut().zip(&record.arms) {
            if let (Status::Assessed, Some(n)) = (arm.record.status, &arm.record.numbers) {
                tally.assessed(&n.directions);
            }
        }
    }

    fn set_status(&self, record: &mut FrameRecord, status: Status, reason: &str) {
        record.status.status = status;
        record.status.reason = reason.into();
    }

    /// The whole frame's depth in colour, when an aligned depth image is logged.
    fn align_whole(&self, frame: &RgbdFrame, record: &mut FrameRecord) {
        let logged = self.config.images != ImageLogging::None
            && self.config.depth_image == DepthImage::Aligned;
        if let (Some(ctx), true) = (&self.align, logged) {
            match ctx.align(&frame.depth.data) {
                Ok(d) => record.aligned_depth = Some(d),
                Err(e) => self.set_status(record, Status::NoDepth, &format!("depth: {e}")),
            }
        }
    }

    /// The subject's frame: skeleton, then each arm in turn (an arm's estimate may move joints
    /// the next arm's torso frame uses, so the order is the session's arm order).
    fn subject(
        &mut self,
        frame: &RgbdFrame,
        body: Body25,
        given_3d: Option<Vec<Option<[f64; 3]>>>,
        hands: &Hands,
        up: &nalgebra::Vector3<f64>,
        record: &mut FrameRecord,
    ) {
        if record.status.status != Status::Assessed {
            return; // the depth could not be aligned
        }
        let (data, valid) = match self.depth_in_color(frame, &body) {
            Ok(d) => d,
            Err(e) => {
                self.set_status(record, Status::NoDepth, &format!("depth: {e}"));
                return;
            }
        };
        let depth = DepthView {
            aligned: AlignedDepth {
                width: frame.color.width,
                height: frame.color.height,
                data: data.pixels(),
                scale: frame.depth.scale,
                valid,
            },
            intrinsics: frame.calibration.color,
            window: self.window,
        };
        let (mut skeleton, torso) = match &given_3d {
            Some(g) => (Skeleton3d::given(g), None),
            None => depth.lift_with_torso(&body),
        };
        self.arms.observe(&skeleton);
        let mut first_failure: Option<(Side, ArmFailure)> = None;
        let mut assessed_any = false;
        let view = SubjectView {
            index: frame.index,
            subject: FrameSubject {
                body: &body,
                hands,
                depth: &depth,
                torso: torso.as_ref(),
                up,
            },
        };
        for k in 0..self.config.arms.len() {
            let side = self.config.arms[k];
            let outcome = self.arm(k, &view, &mut skeleton);
            match &outcome.geometry {
                Some(_) => assessed_any = true,
                None if first_failure.is_none() => {
                    let r = &outcome.record;
                    first_failure = Some((side, ArmFailure::new(r.status, r.reason.clone())));
                }
                None => {}
            }
            record.arms.push(outcome);
        }
        if let Some((side, f)) = first_failure {
            let status = if assessed_any {
                Status::Partial
            } else {
                f.status
            };
            self.set_status(
                record,
                status,
                &format!("{} arm: {}", side.as_str(), f.reason),
            );
        }
        drop(data);
        record.body = Some(body);
        record.skeleton = Some(skeleton);
    }

    /// Depth in colour for the arm stage: as recorded when aligned, else aligned around the
    /// subject on demand (only the tiles the stage reads), averaging the depth pixels on the
    /// nearest surface where several cover a colour pixel ([`Combine::SurfaceMean`]): the SDK's
    /// nearest of them, which the logged aligned image keeps, lies in front of the surface. So
    /// the stage never reads the logged image, and its numbers do not depend on what is
    /// logged.
    fn depth_in_color<'f>(
        &self,
        frame: &'f RgbdFrame,
        body: &Body25,
    ) -> Result<(ColorDepth<'f>, PixelRect), CameraError> {
        let (w, h) = (frame.color.width, frame.color.height);
        let whole = PixelRect::whole(w, h);
        let Some(ctx) = &self.align else {
            return Ok((ColorDepth::Ready(&frame.depth.data), whole));
        };
        // The arm's pixels reach past its keypoints (the hand beyond the wrist, the arm's
        // width): the keypoints' box, grown by a share of its size.
        let region = body
            .pixel_bounds(0)
            .and_then(|b| {
                let size = (b.x1 - b.x0).max(b.y1 - b.y0) as f64;
                let m = (self.window.window_radius + 2).max((SUBJECT_MARGIN * size).ceil() as i32);
                PixelRect {
                    x0: b.x0 - m,
                    y0: b.y0 - m,
                    x1: b.x1 + m,
                    y1: b.y1 + m,
                }
                .clipped(w, h)
            })
            .unwrap_or(whole);
        Ok((
            ColorDepth::OnDemand(Box::new(AlignOnDemand::combining(
                ctx,
                &frame.depth.data,
                region,
                Combine::SurfaceMean,
            )?)),
            region,
        ))
    }

    /// Arm `k` of the frame's subject `view`: placed by the arm stage, then assessed; its
    /// joints are written into `skeleton`, which the next arm's torso frame reads.
    fn arm(&mut self, k: usize, view: &SubjectView, skeleton: &mut Skeleton3d) -> ArmOutcome {
        let SubjectView { index, subject } = *view;
        let FrameSubject {
            hands, depth, up, ..
        } = subject;
        let side = self.config.arms[k];
        let failed = |f: ArmFailure| ArmOutcome {
            record: ArmRecord::failed(index, side, f.status, f.reason),
            geometry: None,
            cloud: None,
        };
        let staged = match self.arms.estimate(k, &subject, skeleton) {
            Ok(s) => s,
            Err(f) => return failed(f),
        };
        self.tallies[k].placed(staged.estimate.joints[1].source);
        let lengths = (staged.upper_arm.m, staged.forearm.m);
        // The 7-DoF arm's hand landmarks, lifted next to the placed wrist.
        let hand = match (self.config.assess.model, hands.side(side)) {
            (ArmModelKind::Arm7, Some(h)) => {
                let wrist = skeleton[crate::arm::ArmJoints::of(side).wrist].vector();
                wrist.map(|w| lift_hand(h, &w, depth, &HandLift::default()))
            }
            _ => None,
        };
        let assessed =
            self.assessors[k].assess(skeleton, hand.as_ref(), up, lengths, &self.config.assess);
        let a = match assessed {
            Ok(a) => a,
            Err(f) => return failed(f),
        };
        let joints = crate::arm::ArmJoints::of(side).all().map(|j| JointRecord {
            camera_m: skeleton[j].position,
            depth: skeleton[j].source,
        });
        let sigmas = staged
            .estimate
            .covariance
            .and_then(|c| direction_sigmas(&a, side, &self.config.assess, &c));
        let mut numbers = ArmNumbers::new(
            &a.assessment,
            &a.angles,
            self.config.assess.model,
            a.lengths_m,
            joints,
            sigmas.as_deref(),
        );
        numbers.wrist = match (a.angles.wrist, a.hand) {
            (Some(w), Some(h)) => Some(crate::record::WristRecord {
                q_rad: w.q,
                undefined: w.undefined,
                hold: w.hold,
                hand_m: h.length_m,
                hand_source: h.source,
                landmarks_c: h.landmarks_c,
            }),
            _ => None,
        };
        numbers.q_covariance = staged.estimate.covariance;
        numbers.fit_residual = staged.estimate.fit_residual;
        ArmOutcome {
            record: ArmRecord {
                frame: index,
                side,
                status: Status::Assessed,
                reason: String::new(),
                numbers: Some(numbers),
            },
            geometry: Some(ArmGeometry {
                shoulder_c: a.shoulder_c,
                wrist_c: a.wrist_c,
                torso_rotation: a.torso_rotation,
                assessment_rotation: a.assessment_rotation,
            }),
            cloud: staged.estimate.cloud,
        }
    }
}

/// What every arm of one frame's subject is placed and assessed from (the skeleton aside,
/// which each arm updates in turn).
#[derive(Clone, Copy)]
struct SubjectView<'a> {
    /// The frame's index.
    index: u64,
    /// What the arm stage places the arms from.
    subject: FrameSubject<'a>,
}

/// The frame's depth in colour as the arm stage reads it.
enum ColorDepth<'f> {
    /// Already in colour (recorded aligned).
    Ready(&'f [u16]),
    /// Aligned where it is read.
    OnDemand(Box<AlignOnDemand<'f>>),
}

impl ColorDepth<'_> {
    fn pixels(&self) -> DepthPixels<'_> {
        match self {
            ColorDepth::Ready(d) => DepthPixels::Ready(d),
            ColorDepth::OnDemand(a) => DepthPixels::OnDemand(a),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::camera::{Extrinsics, Intrinsics};
    use crate::pose::Joint;
    use crate::source::{DepthImage as DepthPixels, RgbImage};
    use crate::world_up::WorldUp;

    const W: u32 = 160;
    const H: u32 = 120;

    fn intrinsics() -> Intrinsics {
        Intrinsics::pinhole(W, H, 150.0)
    }

    fn calibration() -> Calibration {
        Calibration {
            color: intrinsics(),
            depth: intrinsics(),
            depth_to_color: Extrinsics::identity(),
            depth_aligned_to_color: true,
        }
    }

    fn config(arms: Vec<Side>) -> AssessConfig {
        AssessConfig {
            arms,
            world_up: WorldUp::CameraUpright,
            crash_safe: true,
            ..AssessConfig::new("in.bag".into(), "out.mcap".into(), "test")
        }
    }

    /// A wall 2 m away, seen by an aligned camera.
    fn frame(calibration: &Arc<Calibration>) -> RgbdFrame {
        RgbdFrame {
            index: 7,
            color: RgbImage {
                width: W,
                height: H,
                data: vec![0; (W * H * 3) as usize],
            },
            depth: DepthPixels {
                width: W,
                height: H,
                data: vec![2000; (W * H) as usize],
                scale: 0.001,
            },
            calibration: calibration.clone(),
            color_timestamp_ms: 1000.0,
            depth_timestamp_ms: 1000.0,
            color_frame_number: 7,
            depth_frame_number: 7,
            accel: Vec::new(),
            gyro: Vec::new(),
            pixels: true,
            arrived: None,
            lost: None,
        }
    }

    /// A frontal subject without its right elbow.
    fn body_without_right_elbow() -> Body25 {
        Body25::from_pixels(
            &[
                (Joint::Neck, 80.0, 30.0),
                (Joint::RShoulder, 65.0, 32.0),
                (Joint::LShoulder, 95.0, 32.0),
                (Joint::RWrist, 60.0, 80.0),
                (Joint::LElbow, 100.0, 55.0),
                (Joint::LWrist, 102.0, 80.0),
                (Joint::MidHip, 80.0, 90.0),
            ],
            0.9,
        )
    }

    /// That subject as the pose stage hands it over.
    fn subject_without_right_elbow() -> Detection {
        Detection::Subject {
            body: Box::new(body_without_right_elbow()),
            given_3d: None,
            hands: Hands::default(),
        }
    }

    /// The frame's reason names the arm and the joint as the log spells them.
    #[test]
    fn a_missing_joint_is_named_in_the_frame_reason() {
        let calib = Arc::new(calibration());
        let config = config(vec![Side::Right]);
        let mut stages = FrameStages::new(&config, &calib);
        let detection = subject_without_right_elbow();
        let record = stages.process(&frame(&calib), detection).unwrap();
        assert_eq!(record.status.status, Status::MissingKeypoint);
        assert_eq!(record.status.reason, "right arm: RElbow not detected");
        assert_eq!(record.arms.len(), 1);
        assert_eq!(record.arms[0].record.reason, "RElbow not detected");
        assert!(record.arms[0].geometry.is_none());
        assert!(
            record.skeleton.is_some(),
            "the lifted skeleton is still logged"
        );
        assert_eq!(stages.counts.get(Status::MissingKeypoint), 1);
    }

    /// Outside `--frames` nothing is looked at; no person gives every arm a record.
    #[test]
    fn skipped_and_empty_frames_are_accounted_for() {
        let calib = Arc::new(calibration());
        let config = config(vec![Side::Right, Side::Left]);
        let mut stages = FrameStages::new(&config, &calib);
        let skipped = stages.process(&frame(&calib), Detection::Skipped).unwrap();
        assert_eq!(skipped.status.status, Status::Skipped);
        assert!(skipped.arms.is_empty() && skipped.body.is_none());
        let nobody = stages.process(&frame(&calib), Detection::NoPerson).unwrap();
        assert_eq!(nobody.status.status, Status::NoPerson);
        let sides: Vec<_> = nobody.arms.iter().map(|a| a.record.side).collect();
        assert_eq!(sides, [Side::Right, Side::Left]);
        assert!(nobody
            .arms
            .iter()
            .all(|a| a.record.status == Status::NoPerson && a.record.numbers.is_none()));
        assert_eq!(stages.counts.total(), 2);
    }

    /// The stage measures on the mean of the depth samples covering a colour pixel, not on the
    /// SDK's nearest of them: a noisy wall, seen by a depth camera with half the colour
    /// camera's focal length (each depth pixel covers two colour pixels across, so most colour
    /// pixels are covered by several), is lifted where the noise-free wall is. With the SDK's
    /// nearest sample (`Combine::Nearest`) the lifted points come out 12 mm nearer.
    #[test]
    fn the_stage_lifts_noisy_depth_without_the_nearest_samples_bias() {
        let mut calib = calibration();
        calib.depth = Intrinsics::pinhole(W / 2, H / 2, 75.0);
        calib.depth_aligned_to_color = false;
        let calib = Arc::new(calib);
        let lifted = |noise_mm: f64| {
            let mut f = frame(&calib);
            let mut rng = crate::synth::noise::Rng::new(17);
            f.depth.width = W / 2;
            f.depth.height = H / 2;
            f.depth.data = (0..W * H / 4)
                .map(|_| (2000.0 + noise_mm * rng.normal()).round() as u16)
                .collect();
            let config = config(vec![Side::Right]);
            let mut stages = FrameStages::new(&config, &calib);
            let detection = subject_without_right_elbow();
            let record = stages.process(&f, detection).unwrap();
            let skeleton = record.skeleton.expect("lifted");
            [
                Joint::Neck,
                Joint::RShoulder,
                Joint::LShoulder,
                Joint::RWrist,
                Joint::LElbow,
                Joint::LWrist,
                Joint::MidHip,
            ]
            .map(|j| skeleton[j].vector().expect("depth everywhere").z)
        };
        let (clean, noisy) = (lifted(0.0), lifted(17.0));
        let shift = noisy.iter().zip(&clean).map(|(n, c)| n - c).sum::<f64>() / clean.len() as f64;
        assert!(shift.abs() < 0.003, "noisy depth lifted {shift} m off");
    }

    /// A depth image whose size does not match its calibration is a frame status, not the
    /// end of the run.
    #[test]
    fn a_depth_image_of_the_wrong_size_is_a_frame_status() {
        let mut calib = calibration();
        calib.depth_aligned_to_color = false;
        let calib = Arc::new(calib);
        let config = config(vec![Side::Right]);
        let mut stages = FrameStages::new(&config, &calib);
        let mut f = frame(&calib);
        f.depth.data.truncate(100);
        let detection = subject_without_right_elbow();
        let record = stages.process(&f, detection).unwrap();
        assert_eq!(record.status.status, Status::NoDepth);
        let reason = &record.status.reason;
        assert!(
            reason.starts_with("depth: image buffer has 100 pixels"),
            "{reason}"
        );
    }
}
