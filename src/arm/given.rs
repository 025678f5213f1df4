//! The "given" estimator: the pose backend measured the keypoints in 3-D, so nothing is fitted.

use super::{ArmEstimate, ArmEstimator, ArmFailure, ArmInput};

/// Uses the backend's 3-D keypoints as they are.
#[derive(Debug, Clone, Copy, Default)]
pub struct GivenEstimator;

impl ArmEstimator for GivenEstimator {
    fn name(&self) -> &'static str {
        "given"
    }

    fn estimate(&mut self, input: &ArmInput) -> Result<ArmEstimate, ArmFailure> {
        Ok(ArmEstimate {
            joints: input.joints.all().map(|j| input.skeleton[j]),
            fit_residual: None,
            covariance: None,
            elbow_visible: None,
            cloud: None,
        })
    }
}
