//! The synthetic subject: anthropometric dimensions, the 25 BODY-25 joint centres for a pair of
//! arm configurations, and the shaded primitives (spheres, capsules, ellipsoids) that dress
//! them.
//!
//! World frame W: z up, floor at z = 0, the subject's MidHip above the origin, facing +x (so
//! the torso frame B of docs/CONVENTIONS.md has the axes of W: x forward, y left, z up). The arms use
//! [`ArmModel::forward`] in B, so the rendered joint centres give back the true angles through
//! [`crate::kinematics::ArmAngles::from_keypoints`].
//!
//! Proportions are fractions of the stature after Drillis & Contini (as tabulated by Winter,
//! "Biomechanics and Motor Control of Human Movement"). The face (eyes, nose, mouth, ears, hair
//! at the back) and the clothing contrast (short-sleeved shirt, bare forearms and hands,
//! trousers, shoes) let a pose model tell front from back and find the arm segments.

use crate::arm::ArmJoints;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use crate::kinematics::{ArmModel, Side};
use crate::pose::body25::BODY25_LEN;

use super::render::{Material, Primitive};

/// Body dimensions in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BodyDims {
    /// Stature.
    pub height: f64,
    /// Shoulder to elbow (the arm model's `L_u`).
    pub upper_arm: f64,
    /// Elbow to wrist (`L_f`).
    pub forearm: f64,
    /// Half the distance between the shoulder joint centres.
    pub shoulder_half_width: f64,
    /// Half the distance between the hip joint centres.
    pub hip_half_width: f64,
    /// Height of the shoulder joint centres (and of Neck) above the floor.
    pub shoulder_height: f64,
    /// Height of MidHip above the floor.
    pub midhip_height: f64,
}

impl BodyDims {
    /// Dimensions of a subject of the given stature.
    pub fn from_height(h: f64) -> Self {
        BodyDims {
            height: h,
            upper_arm: 0.186 * h,
            forearm: 0.146 * h,
            shoulder_half_width: 0.105 * h,
            hip_half_width: 0.055 * h,
            shoulder_height: 0.818 * h,
            midhip_height: 0.53 * h,
        }
    }

    /// The arm model (segment lengths) of one side.
    pub fn arm(&self, side: Side) -> ArmModel {
        ArmModel {
            side,
            upper: self.upper_arm,
            fore: self.forearm,
            hand: self.hand(),
        }
    }

    /// Wrist joint centre → hand centre (third metacarpale): de Leva's mean male hand scaled by
    /// the stature.
    pub fn hand(&self) -> f64 {
        crate::kinematics::arm::DEFAULT_HAND_M * self.height / 1.741
    }

    /// The assessed shoulder joint centre in W.
    pub fn shoulder(&self, side: Side) -> Vector3<f64> {
        let y = match side {
            Side::Right => -self.shoulder_half_width,
            Side::Left => self.shoulder_half_width,
        };
        Vector3::new(0.0, y, self.shoulder_height)
    }
}

/// The 25 BODY-25 joint centres in W, in OpenPose order.
pub type Keypoints = [Vector3<f64>; BODY25_LEN];

/// Joint centres for the given right and left arm angles (docs/CONVENTIONS.md, radians).
pub fn keypoints(dims: &BodyDims, q_right: &[f64; 4], q_left: &[f64; 4]) -> Keypoints {
    let h = dims.height;
    let mut k = [Vector3::zeros(); BODY25_LEN];
    let rs = dims.shoulder(Side::Right);
    let ls = dims.shoulder(Side::Left);
    let (re, rw) = dims.arm(Side::Right).forward(q_right);
    let (le, lw) = dims.arm(Side::Left).forward(q_left);
    let head = head_centre(dims);
    let hy = dims.hip_half_width;
    let mh = dims.midhip_height;
    let knee_z = 0.285 * h;
    let ankle_z = 0.039 * h;
    let foot_y = hy + 0.01 * h;
    k[0] = head + Vector3::new(0.062 * h, 0.0, -0.008 * h); // Nose tip
    k[1] = (rs + ls) / 2.0; // Neck
    k[2] = rs;
    k[3] = rs + re;
    k[4] = rs + rw;
    k[5] = ls;
    k[6] = ls + le;
    k[7] = ls + lw;
    k[8] = Vector3::new(0.0, 0.0, mh);
    k[9] = Vector3::new(0.0, -hy, mh);
    k[10] = Vector3::new(0.0, -hy, knee_z);
    k[11] = Vector3::new(0.0, -foot_y, ankle_z);
    k[12] = Vector3::new(0.0, hy, mh);
    k[13] = Vector3::new(0.0, hy, knee_z);
    k[14] = Vector3::new(0.0, foot_y, ankle_z);
    k[15] = eye(dims, Side::Right);
    k[16] = eye(dims, Side::Left);
    k[17] = head + Vector3::new(-0.004 * h, -0.046 * h, 0.0);
    k[18] = head + Vector3::new(-0.004 * h, 0.046 * h, 0.0);
    for (side, big, small, heel) in [(1.0, 19, 20, 21), (-1.0, 22, 23, 24)] {
        let y = side * foot_y;
        k[big] = Vector3::new(0.11 * h, y - side * 0.012 * h, 0.012 * h);
        k[small] = Vector3::new(0.095 * h, y + side * 0.022 * h, 0.012 * h);
        k[heel] = Vector3::new(-0.03 * h, y, 0.012 * h);
    }
    k
}

fn head_centre(dims: &BodyDims) -> Vector3<f64> {
    Vector3::new(0.008 * dims.height, 0.0, 0.934 * dims.height)
}

fn eye(dims: &BodyDims, side: Side) -> Vector3<f64> {
    let h = dims.height;
    let y = match side {
        Side::Right => -0.019 * h,
        Side::Left => 0.019 * h,
    };
    head_centre(dims) + Vector3::new(0.05 * h, y, 0.012 * h)
}

/// Colours (linear-ish sRGB albedo, 0..1).
mod palette {
    pub const SKIN: [f32; 3] = [0.87, 0.66, 0.54];
    pub const LIPS: [f32; 3] = [0.62, 0.25, 0.25];
    pub const EYE: [f32; 3] = [0.08, 0.07, 0.07];
    pub const BROW: [f32; 3] = [0.22, 0.15, 0.10];
    pub const HAIR: [f32; 3] = [0.20, 0.13, 0.08];
    pub const SHIRT: [f32; 3] = [0.14, 0.34, 0.68];
    pub const TROUSERS: [f32; 3] = [0.17, 0.17, 0.20];
    pub const SHOES: [f32; 3] = [0.09, 0.08, 0.08];
    pub const SKIN_SHADE: [f32; 3] = [0.80, 0.58, 0.47];
}

fn mat(c: [f32; 3]) -> Material {
    Material { albedo: c }
}

/// The hand landmarks of an oriented hand (W): what a pose model is to find.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPoints {
    /// Index finger knuckle (MCP).
    pub index: Vector3<f64>,
    /// Pinky knuckle (MCP).
    pub pinky: Vector3<f64>,
    /// Thumb MCP.
    pub thumb: Vector3<f64>,
    /// Hand centre (third metacarpale): the knuckles' midpoint, [`BodyDims::hand`] from the
    /// wrist along −z_H.
    pub centre: Vector3<f64>,
}

/// Half the distance between the index and pinky knuckles, as a share of the stature.
const KNUCKLE_HALF_WIDTH: f64 = 0.0175;

/// The thumb's MCP in the hand frame H of the `side` hand (stature `h`): on the radial side
/// (+x_H), towards the palm (palm normal `+y_H` right, `−y_H` left), part-way to the knuckles.
fn thumb_mcp_h(dims: &BodyDims, side: Side) -> Vector3<f64> {
    let h = dims.height;
    let palm = -side.mirror();
    Vector3::new(0.021 * h, palm * 0.006 * h, -0.45 * dims.hand())
}

/// The landmarks of the `side` hand with its wrist at `wrist` (W) and hand frame `rot` (H in W).
pub fn hand_points(
    dims: &BodyDims,
    side: Side,
    wrist: &Vector3<f64>,
    rot: &Rotation3<f64>,
) -> HandPoints {
    let w = KNUCKLE_HALF_WIDTH * dims.height;
    let l = dims.hand();
    let at = |v: Vector3<f64>| wrist + rot * v;
    HandPoints {
        index: at(Vector3::new(w, 0.0, -l)),
        pinky: at(Vector3::new(-w, 0.0, -l)),
        thumb: at(thumb_mcp_h(dims, side)),
        centre: at(Vector3::new(0.0, 0.0, -l)),
    }
}

/// An oriented hand: a flattened palm, four slightly curled fingers and the thumb.
fn hand_primitives(
    dims: &BodyDims,
    side: Side,
    wrist: &Vector3<f64>,
    rot: &Rotation3<f64>,
    material: Material,
    p: &mut Vec<Primitive>,
) {
    let h = dims.height;
    let l = dims.hand();
    let palm = -side.mirror();
    let at = |v: Vector3<f64>| wrist + rot * v;
    p.push(Primitive::ellipsoid(
        at(Vector3::new(0.0, 0.0, -0.55 * l)),
        *rot.matrix(),
        Vector3::new(0.023 * h, 0.0085 * h, 0.62 * l),
        material,
    ));
    let w = KNUCKLE_HALF_WIDTH * h;
    for (i, x) in [w, w / 3.0, -w / 3.0, -w].into_iter().enumerate() {
        let len = [0.044, 0.048, 0.045, 0.036][i] * h;
        let base = Vector3::new(x, 0.0, -l);
        let mid = base + Vector3::new(0.0, palm * 0.15 * len, -0.55 * len);
        let tip = base + Vector3::new(0.0, palm * 0.45 * len, -0.9 * len);
        let r = [0.0052, 0.0054, 0.005, 0.0044][i] * h;
        p.push(Primitive::capsule(at(base), at(mid), r, material));
        p.push(Primitive::capsule(at(mid), at(tip), r * 0.9, material));
    }
    let cmc = Vector3::new(0.012 * h, palm * 0.004 * h, -0.12 * l);
    let mcp = thumb_mcp_h(dims, side);
    let tip = mcp + Vector3::new(0.008 * h, palm * 0.012 * h, -0.028 * h);
    p.push(Primitive::capsule(at(cmc), at(mcp), 0.0068 * h, material));
    p.push(Primitive::capsule(at(mcp), at(tip), 0.0058 * h, material));
}

/// The primitives of the subject for the given joint centres (W).
pub fn primitives(dims: &BodyDims, k: &Keypoints) -> Vec<Primitive> {
    primitives_with_hands(dims, k, None)
}

/// The primitives of the subject; with `hands` (the right and left hand frames in W) the hands
/// are oriented hands with fingers, else capsules along the forearms.
pub fn primitives_with_hands(
    dims: &BodyDims,
    k: &Keypoints,
    hands: Option<&[Rotation3<f64>; 2]>,
) -> Vec<Primitive> {
    use palette::*;
    let h = dims.height;
    let mut p = Vec::with_capacity(48);
    let head = head_centre(dims);
    let ident = Matrix3::identity();
    // Head, hair (behind and above, so the face stays bare), face details.
    let head_r = Vector3::new(0.057 * h, 0.0457 * h, 0.066 * h);
    p.push(Primitive::ellipsoid(head, ident, head_r, mat(SKIN)));
    p.push(Primitive::ellipsoid(
        head + Vector3::new(-0.012 * h, 0.0, 0.012 * h),
        ident,
        head_r.component_mul(&Vector3::new(1.0, 1.06, 1.0)),
        mat(HAIR),
    ));
    for side in [Side::Right, Side::Left] {
        let e = eye(dims, side);
        p.push(Primitive::sphere(e, 0.0062 * h, mat([0.92, 0.92, 0.9])));
        p.push(Primitive::sphere(
            e + Vector3::new(0.0035 * h, 0.0, 0.0),
            0.0036 * h,
            mat(EYE),
        ));
        let sy = if side == Side::Right { -1.0 } else { 1.0 };
        p.push(Primitive::capsule(
            e + Vector3::new(0.003 * h, -0.007 * h * sy, 0.0095 * h),
            e + Vector3::new(0.003 * h, 0.007 * h * sy, 0.0105 * h),
            0.0022 * h,
            mat(BROW),
        ));
        let ear = if side == Side::Right { k[17] } else { k[18] };
        p.push(Primitive::ellipsoid(
            ear,
            ident,
            Vector3::new(0.008 * h, 0.006 * h, 0.016 * h),
            mat(SKIN_SHADE),
        ));
    }
    p.push(Primitive::capsule(
        head + Vector3::new(0.05 * h, 0.0, 0.004 * h),
        k[0] - Vector3::new(0.004 * h, 0.0, 0.0),
        0.0075 * h,
        mat(SKIN_SHADE),
    ));
    p.push(Primitive::ellipsoid(
        head + Vector3::new(0.05 * h, 0.0, -0.027 * h),
        ident,
        Vector3::new(0.006 * h, 0.013 * h, 0.0042 * h),
        mat(LIPS),
    ));
    // Neck and torso.
    p.push(Primitive::capsule(
        k[1] - Vector3::new(0.0, 0.0, 0.02 * h),
        head - Vector3::new(0.005 * h, 0.0, 0.03 * h),
        0.03 * h,
        mat(SKIN),
    ));
    let s_z = dims.shoulder_height;
    let m_z = dims.midhip_height;
    p.push(Primitive::ellipsoid(
        Vector3::new(0.0, 0.0, s_z - 0.085 * h),
        ident,
        Vector3::new(0.062 * h, 0.108 * h, 0.11 * h),
        mat(SHIRT),
    ));
    p.push(Primitive::ellipsoid(
        Vector3::new(0.0, 0.0, (s_z + m_z) / 2.0 - 0.04 * h),
        ident,
        Vector3::new(0.056 * h, 0.088 * h, 0.11 * h),
        mat(SHIRT),
    ));
    p.push(Primitive::ellipsoid(
        Vector3::new(0.0, 0.0, m_z + 0.005 * h),
        ident,
        Vector3::new(0.06 * h, 0.098 * h, 0.065 * h),
        mat(TROUSERS),
    ));
    // Arms: shirt sleeve to above the elbow, bare forearm, hand along the forearm.
    for side in [Side::Right, Side::Left] {
        let j = ArmJoints::of(side);
        let (sh, el, wr) = (
            k[j.shoulder.index()],
            k[j.elbow.index()],
            k[j.wrist.index()],
        );
        p.push(Primitive::sphere(sh, 0.034 * h, mat(SHIRT)));
        let sleeve_end = sh + (el - sh) * 0.62;
        p.push(Primitive::capsule(sh, sleeve_end, 0.03 * h, mat(SHIRT)));
        p.push(Primitive::capsule(sleeve_end, el, 0.024 * h, mat(SKIN)));
        p.push(Primitive::capsule(el, wr, 0.019 * h, mat(SKIN)));
        if let Some(rots) = hands {
            let rot = &rots[if side == Side::Right { 0 } else { 1 }];
            hand_primitives(dims, side, &wr, rot, mat(SKIN), &mut p);
            continue;
        }
        let dir = (wr - el).normalize();
        p.push(Primitive::capsule(
            wr + dir * 0.012 * h,
            wr + dir * 0.07 * h,
            0.02 * h,
            mat(SKIN),
        ));
    }
    // Legs and feet.
    for (hip, knee, ankle, toe, heel) in [(9, 10, 11, 22, 24), (12, 13, 14, 19, 21)] {
        p.push(Primitive::capsule(
            k[hip],
            k[knee],
            0.045 * h,
            mat(TROUSERS),
        ));
        p.push(Primitive::capsule(
            k[knee],
            k[ankle],
            0.033 * h,
            mat(TROUSERS),
        ));
        p.push(Primitive::capsule(k[heel], k[toe], 0.028 * h, mat(SHOES)));
    }
    p
}
