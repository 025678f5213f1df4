//! OpenPose BODY-25 keypoints, the pose module's output type.
//!
//! The order and names follow `CONVENTIONS.md` (OpenPose BODY-25). Coordinates are colour-image
//! pixels in librealsense's convention: the centre of pixel column `i` lies at `u = i`. "Right"
//! and "left" are the subject's own sides. A keypoint a model does not provide, or one it could
//! not place, has confidence 0 and is *missing* — it is never reported as a point at (0, 0).

use serde::{Deserialize, Serialize};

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

/// A BODY-25 keypoint index, named as in `CONVENTIONS.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(usize)]
#[allow(missing_docs)] // the names are the documentation
pub enum Joint {
    Nose = 0,
    Neck = 1,
    RShoulder = 2,
    RElbow = 3,
    RWrist = 4,
    LShoulder = 5,
    LElbow = 6,
    LWrist = 7,
    MidHip = 8,
    RHip = 9,
    RKnee = 10,
    RAnkle = 11,
    LHip = 12,
    LKnee = 13,
    LAnkle = 14,
    REye = 15,
    LEye = 16,
    REar = 17,
    LEar = 18,
    LBigToe = 19,
    LSmallToe = 20,
    LHeel = 21,
    RBigToe = 22,
    RSmallToe = 23,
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

    /// The name used in `CONVENTIONS.md`, e.g. `"RShoulder"`.
    pub fn name(self) -> &'static str {
        BODY25_NAMES[self.index()]
    }

    /// Looks a joint up by its `CONVENTIONS.md` name.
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
}
