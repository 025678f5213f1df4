//! 3-D keypoints and where their positions came from: the skeleton the arm stage builds and
//! the kinematics reads, indexed by [`Joint`].

use std::ops::{Index, IndexMut};

use nalgebra::Vector3;
use serde::Serialize;

use crate::kinematics::{BodyPoints, Side};
use crate::pose::{Joint, BODY25_LEN};

/// How a 3-D keypoint was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthSource {
    /// Depth measured around the keypoint's pixel.
    Measured,
    /// Placed on its viewing ray from segment-length constraints (occluded or inconsistent).
    Constrained,
    /// Placed by the dense fit of the arm model to the arm's depth pixels.
    Fitted,
    /// Given directly in 3-D (e.g. ground-truth or OpenPose 3-D keypoints).
    Given,
    /// No usable depth: the keypoint is missing.
    Missing,
}

/// A lifted keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Keypoint3d {
    /// Position in the colour camera frame (m); `None` when missing.
    pub position: Option<[f64; 3]>,
    /// How it was obtained.
    pub source: DepthSource,
    /// Valid depth samples in the window (0 when not measured).
    pub samples: u16,
}

impl Keypoint3d {
    /// A missing keypoint.
    pub const MISSING: Keypoint3d = Keypoint3d {
        position: None,
        source: DepthSource::Missing,
        samples: 0,
    };

    /// The position as a vector.
    pub fn vector(&self) -> Option<Vector3<f64>> {
        self.position.map(Vector3::from)
    }
}

/// The 3-D BODY-25 skeleton of one frame (colour camera frame), indexed by [`Joint`].
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton3d(pub [Keypoint3d; BODY25_LEN]);

impl Skeleton3d {
    /// Builds each keypoint from its joint.
    pub fn from_fn(mut f: impl FnMut(Joint) -> Keypoint3d) -> Self {
        Skeleton3d(Joint::ALL.map(&mut f))
    }

    /// Positions as vectors, in BODY-25 order (`None` = missing).
    pub fn vectors(&self) -> Vec<Option<Vector3<f64>>> {
        self.0.iter().map(Keypoint3d::vector).collect()
    }

    /// The points the torso and assessment frames and the joint angles are built from.
    pub fn body_points(&self) -> BodyPoints {
        let p = |j: Joint| self[j].vector();
        BodyPoints {
            neck: p(Joint::Neck),
            mid_hip: p(Joint::MidHip),
            r_shoulder: p(Joint::RShoulder),
            r_elbow: p(Joint::RElbow),
            r_wrist: p(Joint::RWrist),
            l_shoulder: p(Joint::LShoulder),
            l_elbow: p(Joint::LElbow),
            l_wrist: p(Joint::LWrist),
        }
    }
}

impl Index<Joint> for Skeleton3d {
    type Output = Keypoint3d;
    fn index(&self, j: Joint) -> &Keypoint3d {
        &self.0[j.index()]
    }
}

impl IndexMut<Joint> for Skeleton3d {
    fn index_mut(&mut self, j: Joint) -> &mut Keypoint3d {
        &mut self.0[j.index()]
    }
}

/// The BODY-25 joints of one arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArmJoints {
    /// Shoulder.
    pub shoulder: Joint,
    /// Elbow.
    pub elbow: Joint,
    /// Wrist.
    pub wrist: Joint,
}

impl ArmJoints {
    /// The joints of the subject's `side` arm.
    pub fn of(side: Side) -> Self {
        match side {
            Side::Right => ArmJoints {
                shoulder: Joint::RShoulder,
                elbow: Joint::RElbow,
                wrist: Joint::RWrist,
            },
            Side::Left => ArmJoints {
                shoulder: Joint::LShoulder,
                elbow: Joint::LElbow,
                wrist: Joint::LWrist,
            },
        }
    }

    /// Shoulder, elbow, wrist.
    pub fn all(self) -> [Joint; 3] {
        [self.shoulder, self.elbow, self.wrist]
    }
}
