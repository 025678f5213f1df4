//! Joint angles, forward kinematics and Jacobians of the arm model (docs/CONVENTIONS.md, "Arm
//! model").
//!
//! Right arm, in chain order: `R1 = Rx(−q1)` (abduction), `R2 = Ry(−q2)` (flexion),
//! `R3 = Rz(+q3)` (humeral rotation), `R4 = Ry(−q4)` (elbow); the left arm mirrors q1 and q3.
//! `elbow = R1R2R3·(0,0,−L_u)`, `wrist = elbow + R1R2R3R4·(0,0,−L_f)`, in the torso frame B with
//! the origin at the shoulder.
//!
//! The Jacobian is analytic: joint i turns about its world axis `aᵢ` with sign `sᵢ`, so
//! `∂w/∂qᵢ = sᵢ · aᵢ × (w − pᵢ)` with the pivot `pᵢ` = shoulder (i ≤ 3) or elbow (i = 4).

use nalgebra::{Matrix3, Matrix3x4, Rotation3, Vector3};
use serde::Serialize;

use super::KinematicsError;

/// Below this sine an angle's partner is undefined (q3 with a straight elbow, q1 with the arm
/// along ±x_B): about 0.06°.
const SINGULAR_SINE: f64 = 1e-3;

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The subject's right arm.
    Right,
    /// The subject's left arm.
    Left,
}

impl Side {
    /// `"right"` or `"left"`, as in topic names and the log.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    /// The other arm.
    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }

    /// `m` of docs/CONVENTIONS.md: −1 for the right arm, +1 for the left.
    pub fn mirror(self) -> f64 {
        match self {
            Side::Right => -1.0,
            Side::Left => 1.0,
        }
    }
}

/// Which joints the assessment uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmModelKind {
    /// The paper's model: q1, q2, q4 with q3 held at 0 (3×3 Jacobian).
    Reduced,
    /// All four joints (3×4 Jacobian).
    Full,
    /// The 7-DoF arm (q1…q7, docs/CONVENTIONS.md "7-DoF arm"): the 3×7 position Jacobian of
    /// the hand centre.
    Arm7,
}

/// Joint angles (radians) with the flags of docs/CONVENTIONS.md.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmAngles {
    /// q1 abduction, q2 flexion, q3 humeral rotation, q4 elbow flexion.
    pub q: [f64; 4],
    /// q1 was undefined (|u_x| ≈ 1) and holds the previous frame's value (or 0).
    pub q1_undefined: bool,
    /// q3 was undefined (elbow straight) and holds the previous frame's value (or 0).
    pub q3_undefined: bool,
    /// Forearm rotation and wrist angles q5…q7, for the 7-DoF arm.
    pub wrist: Option<super::wrist::WristAngles>,
}

/// Segment lengths of one arm (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmModel {
    /// Which arm.
    pub side: Side,
    /// Upper arm, shoulder to elbow.
    pub upper: f64,
    /// Forearm, elbow to wrist.
    pub fore: f64,
    /// Hand, wrist joint centre to the hand centre (third metacarpale); the 7-DoF arm only.
    pub hand: f64,
}

/// De Leva's (1996) mean male hand length, wrist joint centre → third metacarpale (m): the
/// shipped 7-DoF description's default.
pub const DEFAULT_HAND_M: f64 = 0.0862;

/// Rotation about the current frame's x axis (also used by [`super::wrist`]).
pub(crate) fn rx(a: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), a)
}
/// About y.
pub(crate) fn ry(a: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), a)
}
/// About z.
pub(super) fn rz(a: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), a)
}

impl ArmAngles {
    /// Joint angles from shoulder, elbow and wrist expressed in B. `previous` supplies q1/q3
    /// where they are undefined.
    pub fn from_keypoints(
        shoulder: &Vector3<f64>,
        elbow: &Vector3<f64>,
        wrist: &Vector3<f64>,
        side: Side,
        previous: Option<&ArmAngles>,
    ) -> Result<Self, KinematicsError> {
        let upper = elbow - shoulder;
        let fore = wrist - elbow;
        if !(upper.iter().chain(fore.iter()).all(|v| v.is_finite())) {
            return Err(KinematicsError::NonFinite("arm keypoints"));
        }
        let (nu, nf) = (upper.norm(), fore.norm());
        if nu < 1e-6 {
            return Err(KinematicsError::Degenerate("shoulder and elbow coincide"));
        }
        if nf < 1e-6 {
            return Err(KinematicsError::Degenerate("elbow and wrist coincide"));
        }
        let (u, f) = (upper / nu, fore / nf);
        let m = side.mirror();
        let q2 = u.x.clamp(-1.0, 1.0).asin();
        let q1_undefined = (1.0 - u.x * u.x).max(0.0).sqrt() < SINGULAR_SINE;
        let q1 = if q1_undefined {
            previous.map_or(0.0, |p| p.q[0])
        } else {
            (m * u.y).atan2(-u.z)
        };
        let q4 = u.dot(&f).clamp(-1.0, 1.0).acos();
        let q3_undefined = q4.sin() < SINGULAR_SINE;
        let q3 = if q3_undefined {
            previous.map_or(0.0, |p| p.q[2])
        } else {
            let r12 = rx(m * q1) * ry(-q2);
            let fp = r12.inverse() * f;
            (-m * fp.y).atan2(fp.x)
        };
        Ok(ArmAngles {
            q: [q1, q2, q3, q4],
            q1_undefined,
            q3_undefined,
            wrist: None,
        })
    }
}

impl ArmModel {
    /// The chain's cumulative rotations R1, R1R2, R1R2R3, R1R2R3R4.
    pub(crate) fn chain(&self, q: &[f64; 4]) -> [Rotation3<f64>; 4] {
        let m = self.side.mirror();
        let r1 = rx(m * q[0]);
        let r12 = r1 * ry(-q[1]);
        let r123 = r12 * rz(-m * q[2]);
        let r1234 = r123 * ry(-q[3]);
        [r1, r12, r123, r1234]
    }

    /// Elbow and wrist in B (shoulder at the origin).
    pub fn forward(&self, q: &[f64; 4]) -> (Vector3<f64>, Vector3<f64>) {
        let [_, _, r123, r1234] = self.chain(q);
        let down = Vector3::new(0.0, 0.0, -1.0);
        let elbow = r123 * down * self.upper;
        let wrist = elbow + r1234 * down * self.fore;
        (elbow, wrist)
    }

    /// `∂wrist/∂(q1, q2, q3, q4)` in B.
    pub fn jacobian_full(&self, q: &[f64; 4]) -> Matrix3x4<f64> {
        let m = self.side.mirror();
        let [r1, r12, r123, _] = self.chain(q);
        let (elbow, wrist) = self.forward(q);
        let axes = [
            (Vector3::x(), m, Vector3::zeros()),
            (r1 * Vector3::y(), -1.0, Vector3::zeros()),
            (r12 * Vector3::z(), -m, Vector3::zeros()),
            (r123 * Vector3::y(), -1.0, elbow),
        ];
        let mut j = Matrix3x4::zeros();
        for (i, (axis, sign, pivot)) in axes.iter().enumerate() {
            j.set_column(i, &(axis.cross(&(wrist - pivot)) * *sign));
        }
        j
    }

    /// The paper's reduced Jacobian `J_h = ∂wrist/∂(q1, q2, q4)` at q3 = 0.
    pub fn jacobian_reduced(&self, q1: f64, q2: f64, q4: f64) -> Matrix3<f64> {
        let full = self.jacobian_full(&[q1, q2, 0.0, q4]);
        Matrix3::from_columns(&[
            full.column(0).into_owned(),
            full.column(1).into_owned(),
            full.column(3).into_owned(),
        ])
    }
}
