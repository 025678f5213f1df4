//! The end-of-run summary: status counts, and per arm the frames assessed, the subject's
//! lengths and the medians of r, l, δr and δl per direction (in bounded memory).

use serde::Serialize;

use crate::arm::{ArmSubject, DepthSource, HandModel, LengthSource};
use crate::assess::Direction;
use crate::kinematics::Side;
use crate::record::{DirectionRecord, StatusCounts, WorldUpSource};
use crate::stats::SessionMedian;

/// Per-direction statistics of a session.
#[derive(Debug, Clone, Serialize)]
pub struct DirectionSummary {
    /// Direction label.
    pub label: String,
    /// Median r (m/rad), to [`SessionMedian::RELATIVE_ERROR`] (as every median here).
    pub r_median: f64,
    /// Median l (m/rad).
    pub l_median: f64,
    /// Median δr (deg) over frames where r > 0.
    pub delta_r_median_deg: Option<f64>,
    /// Median δl (deg).
    pub delta_l_median_deg: Option<f64>,
    /// Frames where r = 0 (δr infinite).
    pub r_zero_frames: u64,
}

/// Per-arm statistics of a session.
#[derive(Debug, Clone, Serialize)]
pub struct ArmSummary {
    /// The arm.
    pub side: Side,
    /// Frames assessed for this arm.
    pub assessed: u64,
    /// The session's upper-arm length (m): measured, from the height, or the median of the
    /// side-on views.
    pub upper_arm_m: Option<f64>,
    /// Where it came from.
    pub upper_arm_source: LengthSource,
    /// The session's forearm length (m), likewise.
    pub forearm_m: Option<f64>,
    /// Where it came from.
    pub forearm_source: LengthSource,
    /// The session's shoulder breadth (m, joint centre to joint centre, from the lifted
    /// shoulders' depth), which sizes the dense fit's shoulder; `None` when never measured.
    pub shoulder_breadth_m: Option<f64>,
    /// The dense fit's hand model for the session (`round` or `flat`), once chosen.
    pub hand_model: Option<HandModel>,
    /// What chose it: `s_flat/s_round` over the deciding frames ...
    pub hand_residual_ratio: Option<f64>,
    /// ... against this threshold (flat below it).
    pub hand_flat_threshold: Option<f64>,
    /// Elbows placed by constraints instead of measured depth.
    pub elbow_constrained: u64,
    /// Per direction.
    pub directions: Vec<DirectionSummary>,
}

/// The end-of-run summary.
#[derive(Debug, Clone, Serialize)]
pub struct SessionSummary {
    /// Frames the source yielded.
    pub frames_in: u64,
    /// Status counts (sum = frames_in).
    pub status_counts: StatusCounts,
    /// Per-arm statistics.
    pub arms: Vec<ArmSummary>,
    /// Which world-up source was used.
    pub world_up_source: WorldUpSource,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Frames per second overall.
    pub fps: f64,
    /// Set when the input ended in an error (everything before it is in the log).
    pub input_error: Option<String>,
    /// Set when the run was interrupted.
    pub interrupted: bool,
    /// Unpaired / dropped frames reported by the source.
    pub source_stats: serde_json::Value,
    /// The damage the reader read past, with the frames each part cost (absent for an intact
    /// capture).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub damage: Vec<crate::source::damage::DamagedRange>,
}

/// Per-direction values of the session, for the medians.
#[derive(Debug, Clone, Default)]
struct DirectionSamples {
    r: SessionMedian,
    l: SessionMedian,
    delta_r: SessionMedian,
    delta_l: SessionMedian,
    r_zero: u64,
}

/// What one arm's frames add up to.
#[derive(Debug, Clone)]
pub struct ArmTally {
    side: Side,
    assessed: u64,
    elbow_constrained: u64,
    per_direction: Vec<DirectionSamples>,
}

impl ArmTally {
    /// An empty tally for `side` over `directions` directions.
    pub fn new(side: Side, directions: usize) -> Self {
        ArmTally {
            side,
            assessed: 0,
            elbow_constrained: 0,
            per_direction: vec![DirectionSamples::default(); directions],
        }
    }

    /// An arm placed by the arm stage, with its elbow's provenance.
    pub fn placed(&mut self, elbow: DepthSource) {
        if elbow == DepthSource::Constrained {
            self.elbow_constrained += 1;
        }
    }

    /// An assessed frame, by its logged directions.
    pub fn assessed(&mut self, directions: &[DirectionRecord]) {
        self.assessed += 1;
        for (acc, d) in self.per_direction.iter_mut().zip(directions) {
            acc.r.add(d.r);
            acc.l.add(d.l);
            match d.delta_r_rad {
                Some(v) => acc.delta_r.add(v),
                None => acc.r_zero += 1,
            }
            if let Some(v) = d.delta_l_rad {
                acc.delta_l.add(v);
            }
        }
    }

    /// The arm's summary, with what the subject model learned.
    pub fn summary(self, subject: &ArmSubject, directions: &[Direction]) -> ArmSummary {
        let [(upper_arm_m, upper_arm_source), (forearm_m, forearm_source)] =
            subject.session_lengths();
        ArmSummary {
            side: self.side,
            assessed: self.assessed,
            upper_arm_m,
            upper_arm_source,
            forearm_m,
            forearm_source,
            shoulder_breadth_m: subject.shoulder_breadth(),
            hand_model: subject.hand_model(),
            hand_residual_ratio: subject.hand_decision().map(|h| h.ratio),
            hand_flat_threshold: subject.hand_decision().map(|h| h.threshold),
            elbow_constrained: self.elbow_constrained,
            directions: directions
                .iter()
                .zip(self.per_direction)
                .map(|(d, v)| DirectionSummary {
                    label: d.label.clone(),
                    r_median: v.r.median().unwrap_or(0.0),
                    l_median: v.l.median().unwrap_or(0.0),
                    delta_r_median_deg: v.delta_r.median().map(f64::to_degrees),
                    delta_l_median_deg: v.delta_l.median().map(f64::to_degrees),
                    r_zero_frames: v.r_zero,
                })
                .collect(),
        }
    }
}
