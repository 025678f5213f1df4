//! Simulation studies from the paper, built on [`crate::manipulability`].
//!
//! * [`planar`]: the 2-DoF planar arm study (paper Fig. "threeArms" / "maxDeviation"): how far
//!   `r` and `l` move when the configuration estimate is off by a few degrees.
//! * [`chain`]: r, l, δr, δl of any kinematic chain (a robot arm, the human arm models) at given
//!   configurations.

pub mod chain;
pub mod heatmap;
pub mod planar;
