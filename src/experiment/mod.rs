//! The paper's clock-face experiment on captures with ground truth: δr and δl against the true
//! joint motion ‖Δq‖, with the bundled pose model and with the ground-truth keypoints plus
//! injected noise (the paper's sensitivity claim, swept).

use std::path::PathBuf;

pub mod noisy;
pub mod plot;
pub mod run;
pub mod sweep;
pub mod truth;

pub use noisy::{KeypointNoise, NoisyTruthPose};
pub use run::{run_capture, KeypointChoice, RunResult, SegmentResult};
pub use sweep::{run_experiment, CaptureResult, ExperimentPlan, ExperimentResult, SweepPoint};
pub use truth::{TrueSegment, Truth};

/// Renders the paper's protocol from each start configuration into its own capture in `dir`
/// (`c1.bag`, `c2.bag`, each with `<bag>.gt.json`), so the results come per configuration.
pub fn synthesize(
    dir: &std::path::Path,
    configs: &[crate::synth::StartConfig],
    ik: crate::synth::IkModel,
    opts: &crate::synth::SynthOptions,
) -> Result<Vec<(PathBuf, PathBuf)>, ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|e| ExperimentError::Log {
        path: dir.to_path_buf(),
        what: e.to_string(),
    })?;
    let mut out = Vec::new();
    for &c in configs {
        let bag = dir.join(format!("c{}.bag", c.number()));
        let protocol = crate::synth::Protocol::paper(vec![c], ik);
        crate::synth::write_bag(&bag, &protocol, opts, None).map_err(ExperimentError::Synth)?;
        let gt = crate::synth::GroundTruth::path_for(&bag);
        out.push((bag, gt));
    }
    Ok(out)
}

/// The ground truth next to a capture: `<capture>.gt.json` (as `synth` writes it), else the
/// capture's name with its extension replaced (as the mannequin fixtures have it).
pub fn ground_truth_path(capture: &std::path::Path) -> PathBuf {
    let appended = crate::synth::GroundTruth::path_for(capture);
    if appended.exists() {
        appended
    } else {
        capture.with_extension("gt.json")
    }
}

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
    /// Rendering a synthetic capture failed.
    #[error(transparent)]
    Synth(#[from] crate::synth::SynthError),
}
