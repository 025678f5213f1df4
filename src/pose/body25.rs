//! OpenPose BODY-25 keypoints, the pose module's output type.
//!
//! The order and names follow `docs/CONVENTIONS.md` (OpenPose BODY-25). Coordinates are colour-image
//! pixels in librealsense's convention: the centre of pixel column `i` lies at `u = i`. "Right"
//! and "left" are the subject's own sides. A keypoint a model does not provide, or one it could
//! not place, has confidence 0 and is *missing* — it is never reported as a point at (0, 0).

use serde::{Deserialize, Serialize};

use crate::camera::PixelRect;

/// Number of keypoints in the BODY-25 layout.
pub const BODY25_LEN: usize = 25;

/// BODY-25 keypoint names, indexed by keypoint number.
pub const BODY25_NAMES: [&str; BODY25_LEN] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

/// A BODY-25 keypoint index, named as in `docs/CONVENTIONS.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(usize)]
pub enum Joint {
    /// BODY-25 keypoint 0, `Nose`.
    Nose = 0,
    /// BODY-25 keypoint 1, `Neck`.
    Neck = 1,
    /// BODY-25 keypoint 2, `RShoulder`.
    RShoulder = 2,
    /// BODY-25 keypoint 3, `RElbow`.
    RElbow = 3,
    /// BODY-25 keypoint 4, `RWrist`.
    RWrist = 4,
    /// BODY-25 keypoint 5, `LShoulder`.
    LShoulder = 5,
    /// BODY-25 keypoint 6, `LElbow`.
    LElbow = 6,
    /// BODY-25 keypoint 7, `LWrist`.
    LWrist = 7,
    /// BODY-25 keypoint 8, `MidHip`.
    MidHip = 8,
    /// BODY-25 keypoint 9, `RHip`.
    RHip = 9,
    /// BODY-25 keypoint 10, `RKnee`.
    RKnee = 10,
    /// BODY-25 keypoint 11, `RAnkle`.
    RAnkle = 11,
    /// BODY-25 keypoint 12, `LHip`.
    LHip = 12,
    /// BODY-25 keypoint 13, `LKnee`.
    LKnee = 13,
    /// BODY-25 keypoint 14, `LAnkle`.
    LAnkle = 14,
    /// BODY-25 keypoint 15, `REye`.
    REye = 15,
    /// BODY-25 keypoint 16, `LEye`.
    LEye = 16,
    /// BODY-25 keypoint 17, `REar`.
    REar = 17,
    /// BODY-25 keypoint 18, `LEar`.
    LEar = 18,
    /// BODY-25 keypoint 19, `LBigToe`.
    LBigToe = 19,
    /// BODY-25 keypoint 20, `LSmallToe`.
    LSmallToe = 20,
    /// BODY-25 keypoint 21, `LHeel`.
    LHeel = 21,
    /// BODY-25 keypoint 22, `RBigToe`.
    RBigToe = 22,
    /// BODY-25 keypoint 23, `RSmallToe`.
    RSmallToe = 23,
    /// BODY-25 keypoint 24, `RHeel`.
    RHeel = 24,
}

impl Joint {
    /// All joints in BODY-25 order.
    pub const ALL: [Joint; BODY25_LEN] = [
        Joint::Nose,
        Joint::Neck,
        Joint::RShoulder,
        Joint::RElbow,
        Joint::RWrist,
        Joint::LShoulder,
        Joint::LElbow,
        Joint::LWrist,
        Joint::MidHip,
        Joint::RHip,
        Joint::RKnee,
        Joint::RAnkle,
        Joint::LHip,
        Joint::LKnee,
        Joint::LAnkle,
        Joint::REye,
        Joint::LEye,
        Joint::REar,
        Joint::LEar,
        Joint::LBigToe,
        Joint::LSmallToe,
        Joint::LHeel,
        Joint::RBigToe,
        Joint::RSmallToe,
        Joint::RHeel,
    ];

    /// The BODY-25 index (0..25).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name used in `docs/CONVENTIONS.md`, e.g. `"RShoulder"`.
    pub fn name(self) -> &'static str {
        BODY25_NAMES[self.index()]
    }

    /// Looks a joint up by its `docs/CONVENTIONS.md` name.
    pub fn from_name(name: &str) -> Option<Joint> {
        BODY25_NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| Joint::ALL[i])
    }
}

/// One 2D keypoint: colour-image pixel coordinates and a confidence in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Keypoint {
    /// Column coordinate, pixels (centre of column `i` at `x = i`).
    pub x: f32,
    /// Row coordinate, pixels (centre of row `j` at `y = j`).
    pub y: f32,
    /// Confidence in [0, 1]; 0 means missing (then `x`, `y` carry no meaning).
    pub confidence: f32,
}

impl Keypoint {
    /// The missing keypoint: confidence 0.
    pub const MISSING: Keypoint = Keypoint {
        x: f32::NAN,
        y: f32::NAN,
        confidence: 0.0,
    };

    /// A present keypoint. A non-finite position or confidence gives [`Keypoint::MISSING`].
    pub fn new(x: f32, y: f32, confidence: f32) -> Keypoint {
        if x.is_finite() && y.is_finite() && confidence.is_finite() && confidence > 0.0 {
            Keypoint {
                x,
                y,
                confidence: confidence.min(1.0),
            }
        } else {
            Keypoint::MISSING
        }
    }

    /// Whether the keypoint is present (confidence > 0 and a finite position).
    pub fn is_present(&self) -> bool {
        self.confidence > 0.0 && self.x.is_finite() && self.y.is_finite()
    }

    /// The position, if present.
    pub fn position(&self) -> Option<[f32; 2]> {
        self.is_present().then_some([self.x, self.y])
    }
}

/// The 25 BODY-25 keypoints of one person in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Body25 {
    /// Keypoints in BODY-25 order.
    pub keypoints: [Keypoint; BODY25_LEN],
}

impl Default for Body25 {
    fn default() -> Self {
        Body25 {
            keypoints: [Keypoint::MISSING; BODY25_LEN],
        }
    }
}

impl Body25 {
    /// A body with the given joints at their pixels, each with `confidence`, and the others
    /// missing.
    pub fn from_pixels(joints: &[(Joint, f32, f32)], confidence: f32) -> Self {
        let mut body = Body25::default();
        for &(j, x, y) in joints {
            body.set(j, Keypoint::new(x, y, confidence));
        }
        body
    }

    /// The keypoint of `joint`.
    pub fn get(&self, joint: Joint) -> &Keypoint {
        &self.keypoints[joint.index()]
    }

    /// Sets the keypoint of `joint`.
    pub fn set(&mut self, joint: Joint, keypoint: Keypoint) {
        self.keypoints[joint.index()] = keypoint;
    }

    /// Position of `joint` if present.
    pub fn position(&self, joint: Joint) -> Option<[f32; 2]> {
        self.get(joint).position()
    }

    /// Midpoint of the two shoulders and the shoulder distance in pixels, if both are present.
    pub fn shoulders(&self) -> Option<([f32; 2], f32)> {
        let r = self.position(Joint::RShoulder)?;
        let l = self.position(Joint::LShoulder)?;
        let mid = [(r[0] + l[0]) * 0.5, (r[1] + l[1]) * 0.5];
        Some((mid, (r[0] - l[0]).hypot(r[1] - l[1])))
    }

    /// The pixels its present keypoints span, grown by `margin` on every side; `None` when
    /// no keypoint is present.
    pub fn pixel_bounds(&self, margin: i32) -> Option<PixelRect> {
        let present = || self.keypoints.iter().filter(|k| k.is_present());
        let xs = present().map(|k| k.x);
        let x0 = xs.clone().fold(f32::INFINITY, f32::min);
        let x1 = xs.fold(f32::NEG_INFINITY, f32::max);
        let ys = present().map(|k| k.y);
        let y0 = ys.clone().fold(f32::INFINITY, f32::min);
        let y1 = ys.fold(f32::NEG_INFINITY, f32::max);
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
            return None;
        }
        Some(PixelRect {
            x0: x0.floor() as i32 - margin,
            y0: y0.floor() as i32 - margin,
            x1: x1.ceil() as i32 + margin,
            y1: y1.ceil() as i32 + margin,
        })
    }
}

impl std::ops::Index<Joint> for Body25 {
    type Output = Keypoint;
    fn index(&self, joint: Joint) -> &Keypoint {
        self.get(joint)
    }
}

/// The landmarks of one hand a pose model marks besides the wrist (BlazePose's index, pinky and
/// thumb; OpenPose hand keypoints 5, 17 and 2), pixels as [`Keypoint`]; a landmark the model
/// did not place is missing (confidence 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandKeypoints {
    /// Index finger knuckle (MCP).
    pub index: Keypoint,
    /// Pinky knuckle (MCP).
    pub pinky: Keypoint,
    /// Thumb (MCP).
    pub thumb: Keypoint,
}

impl Default for HandKeypoints {
    fn default() -> Self {
        HandKeypoints {
            index: Keypoint::MISSING,
            pinky: Keypoint::MISSING,
            thumb: Keypoint::MISSING,
        }
    }
}

impl HandKeypoints {
    /// Whether no landmark is present.
    pub fn is_empty(&self) -> bool {
        ![self.index, self.pinky, self.thumb]
            .iter()
            .any(Keypoint::is_present)
    }
}

/// Both hands' landmarks; a side is `None` when the model gives no hand landmarks (OpenPose
/// BODY-25, OpenPose JSON without hand arrays).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Hands {
    /// The subject's right hand.
    pub right: Option<HandKeypoints>,
    /// The subject's left hand.
    pub left: Option<HandKeypoints>,
}

impl Hands {
    /// The hand of `side`.
    pub fn side(&self, side: crate::kinematics::Side) -> Option<&HandKeypoints> {
        match side {
            crate::kinematics::Side::Right => self.right.as_ref(),
            crate::kinematics::Side::Left => self.left.as_ref(),
        }
    }
}

/// One detected person: keypoints, a detection score and an identity kept across frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// Identity, stable across frames while the same person is tracked.
    pub track_id: u64,
    /// Model's confidence that this is a person, in [0, 1].
    pub score: f32,
    /// The keypoints.
    pub body: Body25,
    /// Hand landmarks, where the model gives them.
    #[serde(default)]
    pub hands: Hands,
}
