//! Per-arm, per-frame assessment: the ellipsoid of the arm's Jacobian, and along every
//! requested direction the ellipsoid radius `r`, the pseudo-ellipsoid radius `l` and the
//! joint-motion estimates `δr = d/r`, `δl = d/l` (paper section "Experiment").
//!
//! Directions are specified in the gravity-aligned assessment frame A (clock hours or custom
//! vectors) and rotated into the torso frame B, where the Jacobian lives. The ellipsoid is
//! reported in A for display.

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::Serialize;
use thiserror::Error;

use crate::kinematics::anthropometry::Subject;
use crate::kinematics::{ArmAngles, ArmModel, ArmModelKind, AssessmentFrame, TorsoFrame};
use crate::manipulability::{Ellipsoid, ManipulabilityError, Tolerance};

pub mod arm7;
pub mod mobility;
pub mod skeleton;
pub mod smooth;
pub mod uncertainty;

pub use mobility::{MobilityAssessment, MobilityDirection};

pub use skeleton::{ArmAssessor, AssessedArm, AssessedHand, HandLength, Lengths};

/// The paper's hand displacement: 10 cm in 1 s.
pub const DEFAULT_DISPLACEMENT_M: f64 = 0.1;

/// The paper's protocol: clock hours 3 to 9.
pub const DEFAULT_HOURS: [f64; 7] = [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];

/// `d / radius`: the joint motion (rad for the velocity ellipsoid) a hand displacement `d`
/// needs along a direction of that radius (paper: δr = d/r, δl = d/l); `None` when the radius
/// is 0 (the estimate is infinite).
pub fn joint_motion(d: f64, radius: f64) -> Option<f64> {
    (radius > 0.0).then(|| d / radius)
}

/// Failures of the assessment math.
#[derive(Debug, Error)]
pub enum AssessError {
    /// A custom direction is zero or non-finite.
    #[error("invalid direction {0:?}: must be finite and non-zero")]
    InvalidDirection([f64; 3]),
    /// The displacement must be positive and finite.
    #[error("invalid hand displacement {0} m")]
    InvalidDisplacement(f64),
    /// The manipulability math rejected its input.
    #[error(transparent)]
    Math(#[from] ManipulabilityError),
    /// The arm's inertia (mobility weighting) could not be formed.
    #[error("mobility tensor: {0}")]
    Inertia(String),
    /// The 7-DoF arm's chain could not be bound or evaluated.
    #[error(transparent)]
    Chain(#[from] crate::kinematics::chain::ChainError),
}

/// One assessment direction in the assessment frame A.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Direction {
    /// Short label: `"h3"` for hour 3, `"v0"`… for custom vectors.
    pub label: String,
    /// The clock hour, for clock directions.
    pub hour: Option<f64>,
    /// Unit vector in A.
    pub vector_a: [f64; 3],
}

impl Direction {
    /// The clock direction of hour `h` (docs/CONVENTIONS.md).
    pub fn hour(h: f64) -> Self {
        let v = AssessmentFrame::clock_direction(h);
        let label = if h.fract() == 0.0 {
            format!("h{}", h as i64)
        } else {
            format!("h{h}")
        };
        Direction {
            label,
            hour: Some(h),
            vector_a: [v.x, v.y, v.z],
        }
    }

    /// A custom direction given in A (normalised here).
    pub fn vector(index: usize, v: [f64; 3]) -> Result<Self, AssessError> {
        let n = Vector3::from(v).norm();
        if !(n.is_finite() && n > 0.0) {
            return Err(AssessError::InvalidDirection(v));
        }
        Ok(Direction {
            label: format!("v{index}"),
            hour: None,
            vector_a: [v[0] / n, v[1] / n, v[2] / n],
        })
    }

    /// The paper's seven clock directions.
    pub fn paper_set() -> Vec<Self> {
        DEFAULT_HOURS.iter().map(|&h| Self::hour(h)).collect()
    }
}

/// What is assessed and how.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AssessOptions {
    /// Reduced (q1, q2, q4), full (q1…q4) or 7-DoF (q1…q7) model.
    pub model: ArmModelKind,
    /// The directions, in A.
    pub directions: Vec<Direction>,
    /// Hand displacement `d` for δ (m).
    pub displacement: f64,
    /// Also the mobility ellipsoid (`Υ = M⁻¹(q)`) for this subject's segments; `None`: the
    /// velocity ellipsoid only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mobility: Option<Subject>,
}

impl Default for AssessOptions {
    fn default() -> Self {
        AssessOptions {
            model: ArmModelKind::Reduced,
            directions: Direction::paper_set(),
            displacement: DEFAULT_DISPLACEMENT_M,
            mobility: None,
        }
    }
}

/// `r`, `l`, `δr`, `δl` along one direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DirectionResult {
    /// Label of the [`Direction`].
    pub label: String,
    /// Ellipsoid radius (m per rad).
    pub r: f64,
    /// Pseudo-ellipsoid radius (m per rad).
    pub l: f64,
    /// `d / r` in radians; `None` when `r = 0` (the estimate is infinite).
    pub delta_r: Option<f64>,
    /// `d / l` in radians; `None` when `l = 0`.
    pub delta_l: Option<f64>,
}

/// The assessment of one arm in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmAssessment {
    /// Joint angles used (rad); q3 is 0 for the reduced model.
    pub q: [f64; 4],
    /// Jacobian in B, row-major (3×3 reduced, 3×4 full or 3×7 arm7).
    pub jacobian_b: Vec<f64>,
    /// Core matrix `Λ` in A, row-major 3×3.
    pub core_a: [f64; 9],
    /// Principal radii, descending (m/rad).
    pub radii: [f64; 3],
    /// Principal axes in A: `axes_a[i]` belongs to `radii[i]`; right-handed.
    pub axes_a: [[f64; 3]; 3],
    /// Numerical rank of `Λ`.
    pub rank: usize,
    /// Yoshikawa's `w = sqrt(det Λ)`.
    pub yoshikawa: f64,
    /// `r_max / r_min`, `None` when singular.
    pub condition_number: Option<f64>,
    /// `r_min / r_max` ∈ [0, 1].
    pub inverse_condition_number: f64,
    /// One entry per requested direction, in order.
    pub directions: Vec<DirectionResult>,
    /// The mobility ellipsoid, when the options ask for it.
    pub mobility: Option<MobilityAssessment>,
}

/// Assesses one arm: Jacobian in B → ellipsoid → r, l, δ along every direction.
pub fn assess_arm(
    torso: &TorsoFrame,
    frame_a: &AssessmentFrame,
    angles: &ArmAngles,
    arm: &ArmModel,
    options: &AssessOptions,
) -> Result<ArmAssessment, AssessError> {
    let d = options.displacement;
    if !(d.is_finite() && d > 0.0) {
        return Err(AssessError::InvalidDisplacement(d));
    }
    let [q1, q2, q3, q4] = angles.q;
    let (q, jacobian_b, ellipsoid) = match options.model {
        ArmModelKind::Reduced => {
            let j = arm.jacobian_reduced(q1, q2, q4);
            let e = Ellipsoid::from_jacobian3(&j)?;
            ([q1, q2, 0.0, q4], j.transpose().as_slice().to_vec(), e)
        }
        ArmModelKind::Full => {
            let j = arm.jacobian_full(&angles.q);
            let e = Ellipsoid::from_static_jacobian(&j, Tolerance::default())?;
            ([q1, q2, q3, q4], j.transpose().as_slice().to_vec(), e)
        }
        ArmModelKind::Arm7 => {
            let j = arm7::jacobian(arm, angles)?;
            let e = Ellipsoid::from_static_jacobian(&j, Tolerance::default())?;
            ([q1, q2, q3, q4], j.transpose().as_slice().to_vec(), e)
        }
    };
    // B → A: v_A = R_Aᵀ R_B v_B.
    let b_to_a = frame_a.rotation.inverse() * torso.rotation;
    let mut directions = Vec::with_capacity(options.directions.len());
    let mut directions_b = Vec::with_capacity(options.directions.len());
    for dir in &options.directions {
        let nu_b = b_to_a.inverse() * Vector3::from(dir.vector_a);
        if options.mobility.is_some() {
            directions_b.push((dir.label.clone(), nu_b));
        }
        let rl = ellipsoid.radii_along(nu_b.as_slice())?;
        directions.push(DirectionResult {
            label: dir.label.clone(),
            r: rl.r,
            l: rl.l,
            delta_r: joint_motion(d, rl.r),
            delta_l: joint_motion(d, rl.l),
        });
    }
    let mut axes_a = [[0.0; 3]; 3];
    for (i, axis) in axes_a.iter_mut().enumerate() {
        let v = b_to_a * Vector3::from_column_slice(ellipsoid.axis(i));
        *axis = [v.x, v.y, v.z];
    }
    // Keep the axis triple right-handed so it is a rotation (for display as a quaternion).
    let det = Matrix3::from_columns(&[axes_a[0].into(), axes_a[1].into(), axes_a[2].into()])
        .determinant();
    if det < 0.0 {
        axes_a[2] = axes_a[2].map(|v| -v);
    }
    let core_b = ellipsoid.core_matrix();
    let rot = DMatrix::from_column_slice(3, 3, b_to_a.matrix().as_slice());
    let core_a = &rot * core_b * rot.transpose();
    let mut core = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            core[3 * r + c] = core_a[(r, c)];
        }
    }
    let radii = ellipsoid.radii();
    let mobility = match &options.mobility {
        Some(subject) => Some(mobility::assess_mobility(
            arm,
            options.model,
            &q,
            angles,
            subject,
            &directions_b,
            d,
        )?),
        None => None,
    };
    Ok(ArmAssessment {
        q,
        jacobian_b,
        core_a: core,
        radii: [radii[0], radii[1], radii[2]],
        axes_a,
        rank: ellipsoid.rank(),
        yoshikawa: ellipsoid.yoshikawa()?,
        condition_number: ellipsoid.condition_number(),
        inverse_condition_number: ellipsoid.inverse_condition_number(),
        directions,
        mobility,
    })
}
