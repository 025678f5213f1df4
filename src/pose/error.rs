//! Errors of the pose module.

use std::path::PathBuf;

/// Everything that can go wrong in a pose backend. No backend panics on bad input or a bad
/// model file; it returns one of these.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    /// The model file does not exist (or cannot be read).
    #[error("pose model not found at {path}")]
    ModelNotFound {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The ONNX Runtime shared library could not be loaded or initialised.
    #[error("ONNX Runtime unavailable: {0}")]
    Runtime(String),
    /// ONNX Runtime refused the model file (not an ONNX model, corrupt, unsupported ops).
    #[error("cannot load pose model {path}: {message}")]
    ModelLoad {
        /// The model file.
        path: PathBuf,
        /// ONNX Runtime's error.
        message: String,
    },
    /// The model loaded but its inputs/outputs are not the ones this backend needs.
    #[error("pose model {path} has the wrong interface: {detail}")]
    ModelInterface {
        /// The model file.
        path: PathBuf,
        /// What was expected and found.
        detail: String,
    },
    /// The frame's size does not match its pixel buffer.
    #[error("invalid RGB8 image: {width}x{height} with {len} bytes")]
    InvalidImage {
        /// Claimed width.
        width: u32,
        /// Claimed height.
        height: u32,
        /// Length of the pixel buffer.
        len: usize,
    },
    /// Inference failed at run time.
    #[error("pose inference failed")]
    Inference(#[from] ort::Error),
    /// An OpenCV operation (crop, resize, drawing, image I/O) failed.
    #[error("OpenCV")]
    Crop(#[from] opencv::Error),
    /// The network output could not be decoded.
    #[error(transparent)]
    Decode(#[from] super::openpose_decode::DecodeError),
    /// A keypoints JSON file (or folder of them) is malformed.
    #[error("{path}: {message}")]
    Json {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A replayed source has no more frames.
    #[error("all {frames} frames of the keypoints source have been used")]
    SourceExhausted {
        /// Number of frames it had.
        frames: usize,
    },
    /// An input image could not be read.
    #[error("cannot read image {0}")]
    ImageRead(PathBuf),
}

impl From<crate::runtime::RuntimeError> for PoseError {
    fn from(e: crate::runtime::RuntimeError) -> Self {
        use crate::runtime::RuntimeError as R;
        match e {
            R::ModelMissing(path) => PoseError::ModelNotFound { path },
            R::ModelInvalid { path, message } => PoseError::ModelLoad { path, message },
            other @ (R::OnnxRuntimeMissing(_) | R::OnnxRuntimeInit { .. }) => {
                PoseError::Runtime(other.to_string())
            }
        }
    }
}
