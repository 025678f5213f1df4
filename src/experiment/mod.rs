//! The paper's clock-face experiment on captures with ground truth: δr and δl against the true
//! joint motion ‖Δq‖, with the bundled pose model and with the ground-truth keypoints plus
//! injected noise (the paper's sensitivity claim, swept).

use std::path::PathBuf;

pub mod noisy;
pub mod run;
pub mod sweep;
pub mod truth;

pub use noisy::{KeypointNoise, NoisyTruthPose};
pub use run::{run_capture, KeypointChoice, RunResult, SegmentResult};
pub use sweep::{run_experiment, CaptureResult, ExperimentPlan, ExperimentResult, SweepPoint};
pub use truth::{TrueSegment, Truth};

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The ground-truth file is unreadable or incomplete.
    #[error("{path}: ground truth: {what}")]
    Truth {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The session log of a run cannot be read back.
    #[error("{path}: session log: {what}")]
    Log {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The bundled pose model could not be loaded.
    #[error(transparent)]
    Pose(#[from] crate::pose::PoseError),
    /// The assessment failed.
    #[error(transparent)]
    Assess(#[from] crate::pipeline::PipelineError),
}
