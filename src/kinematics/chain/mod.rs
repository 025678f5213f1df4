//! Serial kinematic chains as data: forward kinematics, the geometric Jacobian of an end point,
//! and the joint-space inertia `M(q)`, for any chain of revolute joints.
//!
//! The paper's core matrix `Λ = J Υ Jᵀ` holds for any chain and weighting, so the arm model is
//! a description read from a file rather than code: the built-in Lenarčič arm of
//! docs/CONVENTIONS.md (left and right, 4 and 7 joints) and a Franka Panda are shipped as
//! descriptions ([`builtin`]), and a user's own chain is read from a TOML joint list, a DH table
//! ([`description`]) or a URDF subset ([`urdf`]).
//!
//! The model is URDF's: each joint has a fixed `origin` (from the previous joint's moving frame,
//! or the base) and then turns about its `axis` (a unit vector in its own frame) by `q`; the end
//! point is a fixed transform after the last joint. Fixed joints are folded into the next origin
//! when a description is read. Bodies (mass, centre of mass, inertia) ride on a joint's moving
//! frame; they are what [`mass_matrix`] needs.
//!
//! The hot path (one assessment per arm and frame) allocates nothing: [`ChainState`] keeps the
//! joint frames in fixed-capacity arrays ([`MAX_JOINTS`]) and the fixed-size Jacobians
//! ([`ChainState::position_jacobian`]) are `SMatrix<f64, 3, N>` where the caller knows `N`.

use nalgebra::{DMatrix, Isometry3, Matrix3, SMatrix, Translation3, Unit, UnitQuaternion, Vector3};
use thiserror::Error;

pub mod builtin;
pub mod description;
pub mod mass_matrix;
pub mod urdf;

/// Most joints a chain may have (the fixed-capacity storage of [`ChainState`]).
pub const MAX_JOINTS: usize = 16;

/// Why a chain could not be read or evaluated.
#[derive(Debug, Error)]
pub enum ChainError {
    /// The description file could not be parsed.
    #[error("{file}: {message}")]
    Parse {
        /// The file (or `"<built-in name>"`).
        file: String,
        /// What is wrong, in the file's own terms.
        message: String,
    },
    /// The description is well-formed but does not describe a usable chain.
    #[error("invalid chain {chain:?}: {message}")]
    Invalid {
        /// The chain's name.
        chain: String,
        /// What is wrong.
        message: String,
    },
    /// A joint vector of the wrong length.
    #[error("chain {chain:?} has {want} joints, got {got} joint values")]
    Dof {
        /// The chain's name.
        chain: String,
        /// Joints of the chain.
        want: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value is NaN or ±∞.
    #[error("joint value {index} is not finite ({value})")]
    NonFinite {
        /// Which joint.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The chain carries no inertial data, so `M(q)` is undefined.
    #[error("chain {0:?} has no bodies with mass: the mobility tensor needs inertial data")]
    NoInertia(String),
    /// `M(q)` is not positive definite (a joint moves no mass).
    #[error("the joint-space inertia of chain {chain:?} is singular: joint {joint:?} moves no mass or inertia")]
    SingularInertia {
        /// The chain's name.
        chain: String,
        /// The first joint whose pivot in the Cholesky factor vanished.
        joint: String,
    },
    /// Reading a file failed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// A rigid body riding on a joint's moving frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// What it is (`"upper_arm"`, a URDF link name…).
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the joint's moving frame (m).
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, in the joint's moving frame (kg m²).
    pub inertia: Matrix3<f64>,
}

/// One revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Its name (`"q1"`, `"panda_joint1"`…).
    pub name: String,
    /// Fixed transform from the previous joint's moving frame (or the base) to this joint's
    /// frame, applied before the rotation.
    pub origin: Isometry3<f64>,
    /// The rotation axis in this joint's frame; positive `q` turns right-handed about it.
    pub axis: Unit<Vector3<f64>>,
    /// Lower and upper limits (rad), where the description gives them.
    pub limits: Option<(f64, f64)>,
    /// Bodies moved by this joint (and every joint before it), in its moving frame.
    pub bodies: Vec<Body>,
}

/// A serial chain of revolute joints with one end point.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Name (from the description).
    pub name: String,
    /// The joints, base to end.
    pub joints: Vec<Joint>,
    /// Name of the end point (`"wrist"`, `"flange"`…).
    pub end_name: String,
    /// The end point's frame in the last joint's moving frame.
    pub end: Isometry3<f64>,
}

/// World (base-frame) geometry of a chain at one configuration: per joint its pivot, axis and
/// moving frame, and the end frame. Fixed capacity, no allocation.
#[derive(Debug, Clone, Copy)]
pub struct ChainState {
    n: usize,
    /// Pivot (joint frame origin) of each joint in the base frame.
    pivots: [Vector3<f64>; MAX_JOINTS],
    /// Unit axis of each joint in the base frame.
    axes: [Vector3<f64>; MAX_JOINTS],
    /// Each joint's moving frame in the base frame.
    frames: [Isometry3<f64>; MAX_JOINTS],
    /// The end frame in the base frame.
    end: Isometry3<f64>,
}

impl Chain {
    /// Builds a chain, checking it: 1…[`MAX_JOINTS`] joints, finite transforms, unit axes,
    /// ordered limits, non-negative masses and symmetric positive semi-definite inertias.
    pub fn new(
        name: impl Into<String>,
        joints: Vec<Joint>,
        end_name: impl Into<String>,
        end: Isometry3<f64>,
    ) -> Result<Self, ChainError> {
        let chain = Chain {
            name: name.into(),
            joints,
            end_name: end_name.into(),
            end,
        };
        chain.validate()?;
        Ok(chain)
    }

    fn invalid(&self, message: String) -> ChainError {
        ChainError::Invalid {
            chain: self.name.clone(),
            message,
        }
    }

    fn validate(&self) -> Result<(), ChainError> {
        if self.joints.is_empty() {
            return Err(self.invalid("no revolute joint".into()));
        }
        if self.joints.len() > MAX_JOINTS {
            return Err(self.invalid(format!(
                "{} joints; at most {MAX_JOINTS} are supported",
                self.joints.len()
            )));
        }
        let finite_iso = |t: &Isometry3<f64>| {
            t.translation.vector.iter().all(|v| v.is_finite())
                && t.rotation.coords.iter().all(|v| v.is_finite())
        };
        if !finite_iso(&self.end) {
            return Err(self.invalid("the end transform is not finite".into()));
        }
        for j in &self.joints {
            if !finite_iso(&j.origin) {
                return Err(self.invalid(format!("joint {:?}: origin is not finite", j.name)));
            }
            if !j.axis.iter().all(|v| v.is_finite()) || (j.axis.norm() - 1.0).abs() > 1e-9 {
                return Err(self.invalid(format!("joint {:?}: axis is not a unit vector", j.name)));
            }
            if let Some((lo, hi)) = j.limits {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(self.invalid(format!(
                        "joint {:?}: limits [{lo}, {hi}] are not an ordered finite range",
                        j.name
                    )));
                }
            }
            for b in &j.bodies {
                let ok = b.mass.is_finite()
                    && b.mass >= 0.0
                    && b.com.iter().all(|v| v.is_finite())
                    && b.inertia.iter().all(|v| v.is_finite())
                    && (b.inertia - b.inertia.transpose()).amax() <= 1e-12 * b.inertia.amax()
                    && b.inertia.symmetric_eigenvalues().min() >= -1e-12 * b.inertia.amax();
                if !ok {
                    return Err(self.invalid(format!(
                        "joint {:?}: body {:?} needs a finite mass ≥ 0 and a symmetric positive \
                         semi-definite inertia",
                        j.name, b.name
                    )));
                }
            }
        }
        Ok(())
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Joint names, base to end.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// Whether any body carries mass (the mobility tensor needs it).
    pub fn has_inertia(&self) -> bool {
        self.joints
            .iter()
            .flat_map(|j| &j.bodies)
            .any(|b| b.mass > 0.0)
    }

    /// The base-frame geometry at `q` (one value per joint, radians).
    pub fn state(&self, q: &[f64]) -> Result<ChainState, ChainError> {
        if q.len() != self.joints.len() {
            return Err(ChainError::Dof {
                chain: self.name.clone(),
                want: self.joints.len(),
                got: q.len(),
            });
        }
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ChainError::NonFinite { index, value });
        }
        let mut state = ChainState {
            n: q.len(),
            pivots: [Vector3::zeros(); MAX_JOINTS],
            axes: [Vector3::zeros(); MAX_JOINTS],
            frames: [Isometry3::identity(); MAX_JOINTS],
            end: Isometry3::identity(),
        };
        let mut parent = Isometry3::identity();
        for (i, (joint, &qi)) in self.joints.iter().zip(q).enumerate() {
            let at = parent * joint.origin;
            state.pivots[i] = at.translation.vector;
            state.axes[i] = at.rotation * joint.axis.into_inner();
            let turn = UnitQuaternion::from_axis_angle(&joint.axis, qi);
            parent = at * Isometry3::from_parts(Translation3::identity(), turn);
            state.frames[i] = parent;
        }
        state.end = parent * self.end;
        Ok(state)
    }

    /// The end frame in the base frame at `q`.
    pub fn forward(&self, q: &[f64]) -> Result<Isometry3<f64>, ChainError> {
        Ok(self.state(q)?.end)
    }

    /// Position rows of the geometric Jacobian of the end point at `q` (3 × dof).
    pub fn position_jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, ChainError> {
        Ok(self.state(q)?.position_jacobian_dyn())
    }

    /// The full geometric Jacobian (6 × dof): linear velocity of the end point on top, angular
    /// velocity below, both in the base frame.
    pub fn twist_jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, ChainError> {
        let s = self.state(q)?;
        let mut j = DMatrix::zeros(6, s.n);
        for i in 0..s.n {
            let lin = s.axes[i].cross(&(s.end.translation.vector - s.pivots[i]));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&s.axes[i]);
        }
        Ok(j)
    }

    /// Mirror image of this chain through the base frame's x–z plane (y → −y): the left arm
    /// from the right. Rotation axes are pseudo-vectors, so they flip in x and z; positions flip
    /// in y; the same joint values then give mirror-image postures.
    pub fn mirrored_y(&self, name: impl Into<String>) -> Result<Chain, ChainError> {
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let iso = |t: &Isometry3<f64>| {
            let r = s * t.rotation.to_rotation_matrix().into_inner() * s;
            Isometry3::from_parts(
                Translation3::from(s * t.translation.vector),
                UnitQuaternion::from_matrix(&r),
            )
        };
        let joints = self
            .joints
            .iter()
            .map(|j| Joint {
                name: j.name.clone(),
                origin: iso(&j.origin),
                axis: Unit::new_normalize(-(s * j.axis.into_inner())),
                limits: j.limits,
                bodies: j
                    .bodies
                    .iter()
                    .map(|b| Body {
                        name: b.name.clone(),
                        mass: b.mass,
                        com: s * b.com,
                        inertia: s * b.inertia * s,
                    })
                    .collect(),
            })
            .collect();
        Chain::new(name, joints, self.end_name.clone(), iso(&self.end))
    }
}

impl ChainState {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// The end frame in the base frame.
    pub fn end(&self) -> &Isometry3<f64> {
        &self.end
    }

    /// The end point in the base frame.
    pub fn end_position(&self) -> Vector3<f64> {
        self.end.translation.vector
    }

    /// Joint `i`'s pivot in the base frame.
    pub fn pivot(&self, i: usize) -> Vector3<f64> {
        self.pivots[i]
    }

    /// Joint `i`'s unit axis in the base frame.
    pub fn axis(&self, i: usize) -> Vector3<f64> {
        self.axes[i]
    }

    /// Joint `i`'s moving frame in the base frame.
    pub fn frame(&self, i: usize) -> &Isometry3<f64> {
        &self.frames[i]
    }

    /// Column `i` of the position Jacobian: `aᵢ × (p_end − pᵢ)`.
    fn position_column(&self, i: usize) -> Vector3<f64> {
        self.axes[i].cross(&(self.end.translation.vector - self.pivots[i]))
    }

    /// Position rows of the geometric Jacobian, fixed size (no allocation). `None` when the
    /// chain does not have exactly `N` joints.
    pub fn position_jacobian<const N: usize>(&self) -> Option<SMatrix<f64, 3, N>> {
        (N == self.n).then(|| {
            let mut j = SMatrix::<f64, 3, N>::zeros();
            for i in 0..N {
                j.set_column(i, &self.position_column(i));
            }
            j
        })
    }

    /// Position rows of the geometric Jacobian, any size.
    pub fn position_jacobian_dyn(&self) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(3, self.n);
        for i in 0..self.n {
            j.fixed_view_mut::<3, 1>(0, i)
                .copy_from(&self.position_column(i));
        }
        j
    }
}

#[cfg(test)]
mod tests;
