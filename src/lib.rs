//! manipulens: robust manipulability assessment of human arms from RGB-D captures.
//!
//! The modules follow the data: sources → pose → lift (3D) → kinematics → assessment → sinks.
//! `manipulability` is the pure math of the paper (Shahriari et al., IROS 2024): ellipsoid
//! radius r, pseudo-ellipsoid radius l, their sensitivities and surface meshes.

pub mod assess;
pub mod camera;
pub mod experiment;
pub mod kinematics;
pub mod lift;
pub mod manipulability;
pub mod pipeline;
pub mod pose;
pub mod progress;
pub mod report;
pub mod runtime;
pub mod simulate;
pub mod sink;
pub mod source;
pub mod stats;
pub mod synth;
