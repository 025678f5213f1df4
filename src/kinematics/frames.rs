//! Torso frame B and assessment frame A (docs/CONVENTIONS.md, "Frames").

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{KinematicsError, Side};

/// Below this length (m) two keypoints are taken to coincide.
const MIN_SEGMENT: f64 = 1e-6;
/// Below this norm a vector made orthogonal to another is degenerate (nearly parallel).
const MIN_ORTHOGONAL: f64 = 1e-6;

/// The 3-D keypoints the kinematics needs, in the camera frame C (metres); `None` = missing.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BodyPoints {
    /// BODY-25 #1.
    pub neck: Option<Vector3<f64>>,
    /// BODY-25 #8.
    pub mid_hip: Option<Vector3<f64>>,
    /// BODY-25 #2.
    pub r_shoulder: Option<Vector3<f64>>,
    /// BODY-25 #3.
    pub r_elbow: Option<Vector3<f64>>,
    /// BODY-25 #4.
    pub r_wrist: Option<Vector3<f64>>,
    /// BODY-25 #5.
    pub l_shoulder: Option<Vector3<f64>>,
    /// BODY-25 #6.
    pub l_elbow: Option<Vector3<f64>>,
    /// BODY-25 #7.
    pub l_wrist: Option<Vector3<f64>>,
}

impl BodyPoints {
    /// Shoulder, elbow and wrist of one arm.
    pub fn arm(&self, side: Side) -> [Option<Vector3<f64>>; 3] {
        match side {
            Side::Right => [self.r_shoulder, self.r_elbow, self.r_wrist],
            Side::Left => [self.l_shoulder, self.l_elbow, self.l_wrist],
        }
    }
}

fn need(p: Option<Vector3<f64>>, name: &'static str) -> Result<Vector3<f64>, KinematicsError> {
    let p = p.ok_or(KinematicsError::MissingKeypoint(name))?;
    if p.iter().all(|v| v.is_finite()) {
        Ok(p)
    } else {
        Err(KinematicsError::NonFinite(name))
    }
}

/// `a` made orthogonal to unit `n` and normalised.
fn orthonormal_to(
    a: Vector3<f64>,
    n: &Vector3<f64>,
    what: &'static str,
) -> Result<Vector3<f64>, KinematicsError> {
    let o = a - n * n.dot(&a);
    let norm = o.norm();
    if norm < MIN_ORTHOGONAL * a.norm().max(MIN_SEGMENT) {
        return Err(KinematicsError::Degenerate(what));
    }
    Ok(o / norm)
}

fn unit(v: Vector3<f64>, what: &'static str) -> Result<Vector3<f64>, KinematicsError> {
    if !v.iter().all(|x| x.is_finite()) {
        return Err(KinematicsError::NonFinite(what));
    }
    let n = v.norm();
    if n < MIN_SEGMENT {
        return Err(KinematicsError::Degenerate(what));
    }
    Ok(v / n)
}

/// The torso frame B of one arm: x forward (out of the chest), y to the subject's left, z up
/// along the spine, origin at the assessed shoulder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorsoFrame {
    /// Columns are x_B, y_B, z_B expressed in C, so `p_C = rotation · p_B + origin`.
    pub rotation: Rotation3<f64>,
    /// The assessed shoulder in C.
    pub origin: Vector3<f64>,
    /// True when z_B came from the world up because MidHip was missing.
    pub z_from_world_up: bool,
}

/// B's z axis in C: `normalize(Neck − MidHip)`, or the world up when MidHip is missing (then
/// `true`).
pub fn spine_axis(
    points: &BodyPoints,
    world_up_c: &Vector3<f64>,
) -> Result<(Vector3<f64>, bool), KinematicsError> {
    let neck = need(points.neck, "Neck")?;
    match points.mid_hip {
        Some(mid_hip) => Ok((unit(neck - mid_hip, "Neck − MidHip")?, false)),
        None => Ok((unit(*world_up_c, "world up")?, true)),
    }
}

impl TorsoFrame {
    /// Builds B from the keypoints: `z_B = normalize(Neck − MidHip)` (the world up when MidHip
    /// is missing), `y_B = LShoulder − RShoulder` made orthogonal to `z_B`, `x_B = y_B × z_B`.
    pub fn new(
        points: &BodyPoints,
        side: Side,
        world_up_c: &Vector3<f64>,
    ) -> Result<Self, KinematicsError> {
        let r_sh = need(points.r_shoulder, "RShoulder")?;
        let l_sh = need(points.l_shoulder, "LShoulder")?;
        let (z, from_up) = spine_axis(points, world_up_c)?;
        let y = orthonormal_to(l_sh - r_sh, &z, "shoulder line parallel to the spine")?;
        let x = y.cross(&z);
        let origin = match side {
            Side::Right => r_sh,
            Side::Left => l_sh,
        };
        Ok(TorsoFrame {
            rotation: Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
            origin,
            z_from_world_up: from_up,
        })
    }

    /// A point of C expressed in B.
    pub fn to_torso(&self, p_c: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * (p_c - self.origin)
    }

    /// A free vector of C expressed in B.
    pub fn vector_to_torso(&self, v_c: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse() * v_c
    }
}

/// The gravity-aligned assessment frame A: z up, y the horizontal part of the shoulder line
/// (to the subject's left), x = y × z (the subject's horizontal forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssessmentFrame {
    /// Columns are x_A, y_A, z_A expressed in C.
    pub rotation: Rotation3<f64>,
}

impl AssessmentFrame {
    /// Builds A from the world up (in C) and the shoulders.
    pub fn new(points: &BodyPoints, world_up_c: &Vector3<f64>) -> Result<Self, KinematicsError> {
        let r_sh = need(points.r_shoulder, "RShoulder")?;
        let l_sh = need(points.l_shoulder, "LShoulder")?;
        let z = unit(*world_up_c, "world up")?;
        let y = orthonormal_to(l_sh - r_sh, &z, "shoulder line is vertical")?;
        let x = y.cross(&z);
        Ok(AssessmentFrame {
            rotation: Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
        })
    }

    /// The clock direction of hour `h` in A: `cos(30°h)·x_A − sin(30°h)·y_A` (3 → the
    /// subject's right, 6 → towards the body, 9 → left, 12 → forward).
    pub fn clock_direction(hour: f64) -> Vector3<f64> {
        let a = (30.0 * hour).to_radians();
        Vector3::new(a.cos(), -a.sin(), 0.0)
    }

    /// A direction given in A, expressed in C.
    pub fn to_camera(&self, v_a: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v_a
    }
}
