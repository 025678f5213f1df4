//! Sinks: where the pipeline's results go.
//!
//! * [`mcap_log`]: the session log — an MCAP file a user opens as is in Foxglove or Lichtblick
//!   (well-known `foxglove.*` protobuf schemas for images, overlays, 3-D scene and transforms;
//!   JSON-schema channels with flat numeric fields for plots), crash-safe on request.
//! * [`foxglove_msgs`]: builders turning manipulens types into Foxglove messages.
//! * [`topics`]: the topic layout, shared with readers of the log (the report tool).

pub mod foxglove_msgs;
pub mod mcap_log;
pub mod topics;

pub use mcap_log::{McapSession, SinkError, SinkOptions};
