//! manipulens: robust manipulability assessment of human arms from RGB-D captures.
//!
//! The modules follow the data: [`source`] (recordings → RGB-D frames) → [`pose`] (2-D
//! BODY-25 keypoints, and hand landmarks where the model has them) → [`arm`] (the arm's joints
//! and hand landmarks in 3-D) → [`kinematics`] (frames and joint angles, q5…q7 of the 7-DoF
//! arm) → [`assess`] (r, l, δr, δl per direction) → [`sink`] (the MCAP log), wired by
//! [`pipeline`]. [`record`] defines every logged record once; [`manipulability`] is the pure
//! math of the paper (Shahriari et al., IROS 2024): ellipsoid radius r, pseudo-ellipsoid
//! radius l, their sensitivities and surface meshes. The frames, angles and directions follow
//! `docs/CONVENTIONS.md`. [`batch`] runs many captures (resumable, side by side, sharded over
//! machines). The library prints nothing; the `manipulens` binary is its CLI.

#![deny(missing_docs)]

pub mod arm;
pub mod assess;
pub mod batch;
pub mod camera;
pub mod experiment;
pub mod kinematics;
pub mod manipulability;
pub mod pipeline;
pub mod pose;
pub mod progress;
pub mod record;
pub mod report;
pub mod runtime;
pub mod simulate;
pub mod sink;
pub mod source;
pub mod stats;
pub mod synth;
pub mod world_up;

/// An error and its causes in one line, `"message: cause: cause"`: each error type prints its
/// own message only, so this is how an error is shown or recorded (the log's `input_error`).
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}
