//! Run-time services shared by the stages: the ONNX Runtime environment (loaded dynamically
//! from `ORT_DYLIB_PATH`) and model sessions.
//!
//! `ort` is built with `load-dynamic`: the library is found at run time, so the binary works
//! with the ONNX Runtime that `scripts/bootstrap.sh` installs. `ort` itself panics when the
//! library is missing; [`environment`] checks first and turns that into a clear error.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use thiserror::Error;

/// Where `scripts/bootstrap.sh` puts the library, used when `ORT_DYLIB_PATH` is unset.
const BOOTSTRAP_ORT_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/.cache/onnxruntime/libonnxruntime.so"
);

/// Failures to set up the inference runtime or to load a model.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// The ONNX Runtime shared library is not where it should be.
    #[error(
        "ONNX Runtime library not found at {0}: run scripts/bootstrap.sh or set ORT_DYLIB_PATH"
    )]
    OnnxRuntimeMissing(PathBuf),
    /// The library exists but could not be loaded or initialised.
    #[error("ONNX Runtime at {path} could not be initialised: {message}")]
    OnnxRuntimeInit {
        /// Library path.
        path: PathBuf,
        /// What ONNX Runtime said.
        message: String,
    },
    /// A model file is missing.
    #[error("model file {0} not found")]
    ModelMissing(PathBuf),
    /// ONNX Runtime rejected a model file.
    #[error("model {path} could not be loaded: {message}")]
    ModelInvalid {
        /// Model path.
        path: PathBuf,
        /// What ONNX Runtime said.
        message: String,
    },
}

/// The ONNX Runtime library path in effect: `ORT_DYLIB_PATH`, else the bootstrap location.
pub fn onnxruntime_path() -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(BOOTSTRAP_ORT_PATH),
    }
}

/// The process-wide ONNX Runtime environment, created on first use.
pub fn environment() -> Result<&'static Environment, RuntimeError> {
    static ENV: OnceLock<Result<Environment, String>> = OnceLock::new();
    let path = onnxruntime_path();
    if ENV.get().is_none() && !path.is_file() {
        return Err(RuntimeError::OnnxRuntimeMissing(path));
    }
    let result = ENV.get_or_init(|| {
        ort::init_from(&path)
            .map_err(|e| e.to_string())?
            .with_name("manipulens")
            .build()
            .map_err(|e| e.to_string())
    });
    result
        .as_ref()
        .map_err(|message| RuntimeError::OnnxRuntimeInit {
            path,
            message: message.clone(),
        })
}

/// How an inference session uses the CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Threads {
    /// ONNX Runtime intra-op threads (the calling thread is one of them).
    pub intra: usize,
    /// Whether idle intra-op workers spin-wait for the next parallel section. Spinning cuts
    /// latency when inference has the machine to itself, and steals the cores from the other
    /// stages when it does not.
    pub spin: bool,
}

impl Threads {
    /// Most cores this process may use (at least 1).
    fn cores() -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }

    /// Inference alone (a pose run on images, a benchmark): every core up to 4 (more gain
    /// little on a 256×256 model), spinning.
    pub fn standalone() -> Threads {
        Threads {
            intra: Self::cores().clamp(1, 4),
            spin: true,
        }
    }

    /// Inference as one stage of `assess`: an intra-op thread per core (up to 4), whose
    /// workers sleep between parallel sections, so a core the reader, lifting or writer thread
    /// needs is theirs and an idle one serves inference. The pose stage is the pipeline's
    /// slowest (11–14 ms of one core per 640×480 frame here, against 8–10 ms for the three
    /// other stages together): on 2 cores two sleeping workers measured 8–12 % more frames/s
    /// than one (alternating runs on a quiet and on a busy host) for 1.2–2.2 ms more CPU per
    /// frame, with identical outputs.
    pub fn pipelined() -> Threads {
        Self::pipelined_on(Self::cores())
    }

    /// [`Threads::pipelined`] for a run limited to `cores` cores (`assess --threads`).
    pub fn pipelined_on(cores: usize) -> Threads {
        Threads {
            intra: cores.clamp(1, 4),
            spin: false,
        }
    }

    /// The cores this process may use: `requested` when given (at least 1), else all.
    pub fn cores_or_all(requested: Option<usize>) -> usize {
        requested.map_or_else(Self::cores, |n| n.max(1))
    }
}

/// Opens an ONNX model for CPU inference with the given threads and full graph
/// optimisation (level 3, which includes the layout transformations).
pub fn load_session(model: &Path, threads: Threads) -> Result<Session, RuntimeError> {
    if !model.is_file() {
        return Err(RuntimeError::ModelMissing(model.to_path_buf()));
    }
    let env = environment()?;
    let invalid = |message: String| RuntimeError::ModelInvalid {
        path: model.to_path_buf(),
        message,
    };
    let builder = Session::builder(env).map_err(|e| invalid(e.to_string()))?;
    // With the `cuda` feature the CUDA execution provider is asked for first; ONNX Runtime
    // falls back to the CPU (with its own warning) when the library or the GPU lacks it.
    #[cfg(feature = "cuda")]
    let builder = builder
        .with_execution_providers([ort::ep::CUDA::default().build()])
        .map_err(|e| invalid(e.to_string()))?;
    builder
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .map_err(|e| invalid(e.to_string()))?
        .with_intra_threads(threads.intra.max(1))
        .map_err(|e| invalid(e.to_string()))?
        .with_intra_op_spinning(threads.spin)
        .map_err(|e| invalid(e.to_string()))?
        .commit_from_file(model)
        .map_err(|e| invalid(e.to_string()))
}
