//! The MCAP topic layout of a session log. Readers (e.g. `report`) rely on these names; change
//! them only together with a layout version bump ([`LAYOUT_VERSION`]).

/// Version of this layout, written into the session metadata.
pub const LAYOUT_VERSION: &str = "8";

/// Colour image (`foxglove.CompressedImage` jpeg or `foxglove.RawImage` rgb8).
pub const COLOR_IMAGE: &str = "/camera/color/image";
/// Colour camera calibration (`foxglove.CameraCalibration`), matched to the image by prefix.
pub const COLOR_CALIBRATION: &str = "/camera/color/calibration";
/// Depth, millimetres (`foxglove.RawImage` 16UC1): as recorded in [`DEPTH_FRAME`] (default),
/// or aligned to colour in [`CAMERA_FRAME`] (`--depth-image aligned`, or a capture recorded
/// aligned).
pub const DEPTH_IMAGE: &str = "/camera/depth/image";
/// Depth camera calibration (`foxglove.CameraCalibration`), when depth is in [`DEPTH_FRAME`].
pub const DEPTH_CALIBRATION: &str = "/camera/depth/calibration";
/// 2-D keypoints and skeleton on the colour image (`foxglove.ImageAnnotations`).
pub const KEYPOINTS_2D: &str = "/camera/color/keypoints";
/// 3-D skeleton in the colour camera frame (`foxglove.SceneUpdate`).
pub const SKELETON_3D: &str = "/body/skeleton";
/// Frame transforms (`foxglove.FrameTransforms`).
pub const TRANSFORMS: &str = "/tf";
/// Per-frame status (JSON `manipulens.FrameStatus`).
pub const FRAME_STATUS: &str = "/frame/status";
/// Text log (`foxglove.Log`).
pub const LOG: &str = "/log";

/// Frame id of the colour camera's optical frame (root of the transform tree).
pub const CAMERA_FRAME: &str = "camera_color";
/// Frame id of the depth camera's optical frame (child of [`CAMERA_FRAME`], from the
/// capture's depth → colour extrinsic).
pub const DEPTH_FRAME: &str = "camera_depth";

/// Per-arm topics: `/arm/<side>/assessment` (JSON `manipulens.ArmAssessment`, which carries
/// the joint angles too), `/arm/<side>/ellipsoid`
/// (`foxglove.SceneUpdate`) and `/arm/<side>/points` (`foxglove.PointCloud`: the depth points
/// the dense fit used, coloured by segment).
pub fn arm_topic(side: &str, leaf: &str) -> String {
    format!("/arm/{side}/{leaf}")
}

/// Frame id of an arm's assessment frame A (origin at that shoulder).
pub fn assessment_frame(side: &str) -> String {
    format!("assessment_{side}")
}

/// Frame id of an arm's torso frame B (origin at that shoulder).
pub fn torso_frame(side: &str) -> String {
    format!("torso_{side}")
}
