//! Sinks: where a session's results go.
//!
//! The pipeline pushes typed records to a [`SessionSink`] (a frame and what every stage found
//! in it, then the end of the session) and knows nothing of the format, like ripgrep's
//! searcher pushing matches to its `Sink`. [`McapSink`] is the session log: an MCAP file a
//! user opens as is in Foxglove or Lichtblick.
//!
//! * [`mcap_log`]: the MCAP writer — well-known `foxglove.*` protobuf schemas, JSON channels,
//!   crash-safe chunking on request.
//! * [`session`]: the session log's contents — images, calibration, overlays, the 3-D scene,
//!   the JSON records (schemas from [`crate::record::schema`]), metadata.
//! * [`foxglove_msgs`]: builders turning manipulens types into Foxglove messages.
//! * [`images`]: JPEG and millimetre-depth encodings of the frame's images.
//! * [`topics`]: the topic layout, shared with readers of the log (the report tool).
//! * [`layout`]: the Foxglove / Lichtblick layout that opens a session log, generated from
//!   the same topic and field names.

pub mod foxglove_msgs;
pub mod images;
pub mod keypoints_json;
pub mod layout;
pub mod mcap_log;
pub mod session;
pub mod topics;

use std::path::PathBuf;

use serde::Serialize;

pub use mcap_log::{McapSession, SinkError, SinkOptions};
pub use session::{ImageLogging, McapSink, McapSinkOptions};

use crate::arm::{ArmSubject, HandModel, LengthSource};
use crate::kinematics::Side;
use crate::record::{FrameRecord, StatusCounts, WorldUpSource};
use crate::source::RgbdFrame;

/// What is known of a session when it starts (the log's `manipulens` metadata).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionStart {
    /// The capture.
    pub input: PathBuf,
    /// The options of the run, serialised (JSON).
    pub options_json: String,
    /// The capture's calibration, serialised (JSON).
    pub calibration_json: String,
    /// The pose backend.
    pub pose_backend: String,
}

/// One arm's segment lengths at the end of a session and where they came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmLengths {
    /// The arm.
    pub side: Side,
    /// Upper arm (m), `None` when never calibrated.
    pub upper_arm_m: Option<f64>,
    /// Its source.
    pub upper_arm_source: LengthSource,
    /// Forearm (m), `None` when never calibrated.
    pub forearm_m: Option<f64>,
    /// Its source.
    pub forearm_source: LengthSource,
    /// Shoulder breadth (m, joint centre to joint centre, from the lifted shoulders' depth),
    /// `None` when never measured.
    pub shoulder_breadth_m: Option<f64>,
    /// The dense fit's hand model for the session (`round` or `flat`), `None` before it was
    /// chosen or with another estimator.
    pub hand_model: Option<HandModel>,
    /// What chose it: the flat and round fits' residual ratio `s_flat/s_round` over the
    /// deciding frames ([`crate::arm::dense::hand_model`]) ...
    pub hand_residual_ratio: Option<f64>,
    /// ... and the threshold below which the flat hand is chosen.
    pub hand_flat_threshold: Option<f64>,
}

impl ArmLengths {
    /// The lengths of `subject`'s `side` arm.
    pub fn of(side: Side, subject: &ArmSubject) -> Self {
        let [(upper_arm_m, upper_arm_source), (forearm_m, forearm_source)] =
            subject.session_lengths();
        ArmLengths {
            side,
            upper_arm_m,
            upper_arm_source,
            forearm_m,
            forearm_source,
            shoulder_breadth_m: subject.shoulder_breadth(),
            hand_model: subject.hand_model(),
            hand_residual_ratio: subject.hand_decision().map(|h| h.ratio),
            hand_flat_threshold: subject.hand_decision().map(|h| h.threshold),
        }
    }
}

/// How a session ended (the log's `manipulens.end` metadata).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionEnd {
    /// Per arm, the subject's segment lengths and their sources.
    pub arm_lengths: Vec<ArmLengths>,
    /// Frames the source yielded.
    pub frames_in: u64,
    /// Where world up came from.
    pub world_up_source: WorldUpSource,
    /// Frames per status.
    pub status_counts: StatusCounts,
    /// Stopped by the user.
    pub interrupted: bool,
    /// The input ended in this error (everything before it is in the log).
    pub input_error: Option<String>,
    /// SHA-256 of the input file, or why it is unavailable.
    pub input_sha256: String,
    /// The damage the reader read past, with the frames it cost (empty for an intact input).
    pub damage: Vec<crate::source::damage::DamagedRange>,
}

/// Receives a session's records in frame order.
pub trait SessionSink: Send {
    /// One frame and what the stages found in it.
    fn frame(&mut self, frame: &RgbdFrame, record: &FrameRecord) -> Result<(), SinkError>;
    /// Makes everything received so far durable (a killed process keeps it).
    fn flush(&mut self) -> Result<(), SinkError>;
    /// The end of the session; nothing is received after it.
    fn finish(&mut self, end: &SessionEnd) -> Result<(), SinkError>;
}
