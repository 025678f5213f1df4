//! The pose stage of the pipeline: for each frame, the model, the choice of the subject among
//! the people found, and the optional One Euro smoothing of its 2-D keypoints.

use super::{
    Body25, Hands, KeypointSmoother, OneEuroParams, PoseError, PoseModel, RgbImage,
    SelectionPolicy, SubjectSelector,
};
use crate::source::RgbdFrame;

/// What the pose stage found in one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Detection {
    /// Outside `--frames`: not looked at.
    Skipped,
    /// The frame was lost to damage of the capture: there is nothing to look at.
    Lost,
    /// The model found nobody (or nobody selectable).
    NoPerson,
    /// The subject's (possibly smoothed) 2-D keypoints, and its 3-D keypoints when the backend
    /// measured them (then nothing is lifted from depth).
    Subject {
        /// 2-D keypoints.
        body: Box<Body25>,
        /// The backend's 3-D keypoints, BODY-25 order.
        given_3d: Option<Vec<Option<[f64; 3]>>>,
        /// The subject's hand landmarks, where the model gives them (never smoothed).
        hands: Hands,
    },
}

/// Model, subject selection and smoothing across the frames of a session.
pub struct PoseStage<'m> {
    model: &'m mut dyn PoseModel,
    frames: Option<(u64, u64)>,
    selector: SubjectSelector,
    smoother: Option<KeypointSmoother>,
}

impl<'m> PoseStage<'m> {
    /// A stage running `model` on the frames with index in `frames` (`[start, end)`; all
    /// when `None`), smoothing with `smoothing` when given.
    pub fn new(
        model: &'m mut dyn PoseModel,
        frames: Option<(u64, u64)>,
        smoothing: Option<OneEuroParams>,
    ) -> Self {
        PoseStage {
            model,
            frames,
            selector: SubjectSelector::new(SelectionPolicy::default()),
            smoother: smoothing.map(KeypointSmoother::new),
        }
    }

    /// The subject in `frame`.
    pub fn detect(&mut self, frame: &RgbdFrame) -> Result<Detection, PoseError> {
        if frame.lost.is_some() {
            return Ok(Detection::Lost);
        }
        if let Some((a, b)) = self.frames {
            if frame.index < a || frame.index >= b {
                return Ok(Detection::Skipped);
            }
        }
        let (w, h) = (frame.color.width, frame.color.height);
        let image = RgbImage::new(w, h, &frame.color.data)?;
        let persons = self.model.estimate(image)?;
        let hands: Vec<Hands> = persons.iter().map(|p| p.hands).collect();
        let bodies: Vec<Body25> = persons.into_iter().map(|p| p.body).collect();
        let Some((subject, _id)) = self.selector.select(&bodies, w, h) else {
            if let Some(s) = self.smoother.as_mut() {
                s.reset();
            }
            return Ok(Detection::NoPerson);
        };
        let given_3d = self.model.keypoints_3d(subject);
        let body = match self.smoother.as_mut() {
            Some(s) => s.smooth(frame.color_timestamp_ms / 1000.0, &bodies[subject]),
            None => bodies[subject].clone(),
        };
        Ok(Detection::Subject {
            body: Box::new(body),
            given_3d,
            hands: hands[subject],
        })
    }
}
