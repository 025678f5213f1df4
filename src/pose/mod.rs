//! Pose estimation: RGB frames in, BODY-25 keypoints of the subject out.
//!
//! - [`body25`]: the output types ([`Body25`], [`Keypoint`], [`Person`]) in OpenPose BODY-25
//!   order (`docs/CONVENTIONS.md`); a missing keypoint has confidence 0.
//! - [`PoseModel`]: the backend trait — one RGB8 frame in, persons out. Backends may keep
//!   state across frames (tracking); [`PoseModel::reset`] forgets it.
//! - [`select`]: which person is the subject, and keeping their identity across frames.
//! - [`blazepose`]: the default backend, MediaPipe BlazePose GHUM full (bundled ONNX model,
//!   `models/blazepose_landmark_full.onnx`), a single-subject tracker.
//! - [`openpose`]: OpenPose BODY_25 (the user's own ONNX conversion of the licensed Caffe
//!   weights, `models/openpose_to_onnx.sh`), multi-person; its output decoder is
//!   [`openpose_decode`] (pure, tested on maps rendered by [`openpose_synth`]).
//! - [`openpose_json`]: OpenPose `--write_json` files — replayed as a source of persons per
//!   frame (with OpenPose's 3D keypoints when present), and written for any backend.
//! - [`run_on_images`]: a backend on still images → keypoints JSON + overlay PNG per image.
//! - [`roi`]: rotated square crops and their affine maps (ONNX Runtime set-up is shared, in
//!   [`crate::runtime`]).

mod batch;
pub mod blazepose;
pub mod body25;
pub mod capture;
mod error;
mod image;
pub mod one_euro;
pub mod openpose;
pub mod openpose_decode;
pub mod openpose_json;
pub mod openpose_synth;
pub mod roi;
pub mod select;
pub mod stage;

pub use batch::{collect_images, draw_skeletons, run_on_images, ImageResult};
pub use blazepose::{BlazePose, BlazePoseConfig};
pub use body25::{Body25, HandKeypoints, Hands, Joint, Keypoint, Person, BODY25_LEN, BODY25_NAMES};
pub use error::PoseError;
pub use image::RgbImage;
pub use one_euro::{KeypointSmoother, OneEuroParams};
pub use openpose::{OpenPose, OpenPoseConfig};
pub use openpose_json::OpenPoseJsonSource;
pub use select::{SelectionPolicy, SubjectSelector};
pub use stage::{Detection, PoseStage};

/// A pose backend: one RGB8 frame in, the persons found in it out (pixel coordinates of that
/// frame, BODY-25 order). Backends may track across frames, so frames of one capture must be
/// given in order; call [`PoseModel::reset`] between captures.
pub trait PoseModel {
    /// Short name of the backend, for logs and outputs.
    fn name(&self) -> &str;

    /// Estimates the persons in `frame`. An empty vector means nobody was found.
    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError>;

    /// Forgets all state carried between frames (tracks, identities).
    fn reset(&mut self) {}

    /// 3D keypoints (metres, colour camera frame; `None` = missing) of person `person` of the
    /// last [`PoseModel::estimate`], for backends that measure them (e.g. OpenPose's 3D module
    /// output). The pipeline then skips lifting from depth.
    fn keypoints_3d(&self, _person: usize) -> Option<Vec<Option<[f64; 3]>>> {
        None
    }
}
