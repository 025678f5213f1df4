//! Camera models that reproduce librealsense's arithmetic.
//!
//! Every later number (joint positions, arm Jacobians, manipulability radii) is built on the
//! back-projection of a keypoint pixel with its depth, so this module mirrors librealsense's
//! `rs2_project_point_to_pixel`, `rs2_deproject_pixel_to_point` and
//! `rs2_transform_point_to_point` operation for operation in `f32` (and `f64` where the C code
//! promotes to `double`), so that results agree with the SDK to the last bit on the same inputs
//! instead of "to within a tolerance".
//!
//! Conventions (the SDK's): camera frame x right, y down, z forward (optical frame), metres;
//! the centre of pixel column `i` is at `u = i` (so the top-left corner of pixel `i` is at
//! `i - 0.5`); rotations are stored column-major as in `rs2_extrinsics`.
//!
//! * [`intrinsics`]: [`Intrinsics`], [`DistortionModel`], [`Extrinsics`] and the SDK's pose
//!   algebra (quaternion → matrix, inverse, composition) used to derive stream-to-stream
//!   extrinsics from a recording's `tf` topics.
//! * [`projection`]: project / deproject / transform for every distortion model.
//! * [`stereo`]: the stereo depth noise model of D4xx cameras.
//! * [`align`]: depth → colour alignment of a whole frame (like `rs2::align` to colour, in the
//!   generic and in both x86 SDK flavours) and a per-pixel lookup that returns exactly what the
//!   aligned frame would hold at one colour pixel without aligning the whole frame.
//!
//! Trade-off: the SDK computes in single precision and so do we; a double-precision model would
//! be "more accurate" but would disagree with the numbers users get from their own SDK scripts.

pub mod align;
pub mod intrinsics;
pub mod projection;
pub mod stereo;

pub use align::{
    align_depth_to_color, AlignContext, AlignMethod, AlignOnDemand, Combine, PixelRect,
    SURFACE_GAP_M,
};
pub use intrinsics::{DistortionModel, Extrinsics, Intrinsics};
pub use projection::{
    deproject_pixel_to_point, project_pinhole, project_point_to_pixel, transform_point_to_point,
};

/// Errors of the camera module.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    /// An image buffer does not have `width * height` elements.
    #[error("image buffer has {actual} pixels, expected {width}x{height} = {expected}")]
    BufferSize {
        /// Width from the intrinsics.
        width: u32,
        /// Height from the intrinsics.
        height: u32,
        /// `width * height`.
        expected: usize,
        /// Length of the buffer.
        actual: usize,
    },
    /// A distortion model name that is not one of the SDK's.
    #[error("unknown distortion model {0:?}")]
    UnknownDistortion(String),
}
