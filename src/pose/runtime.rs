//! ONNX Runtime set-up shared by the ONNX pose backends.
//!
//! `ort` is built with `load-dynamic`: the shared library is loaded at run time from
//! `ORT_DYLIB_PATH` (set by `.cargo/config.toml` / `scripts/bootstrap.sh`), else from the
//! system's `libonnxruntime.so`. ONNX Runtime allows one environment per process, so it is
//! created once here, on first use, and loading failures become a [`PoseError::Runtime`]
//! instead of `ort`'s panic.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;

use super::PoseError;

static ENVIRONMENT: OnceLock<Result<Environment, String>> = OnceLock::new();

fn dylib_path() -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(format!(
            "{}onnxruntime{}",
            std::env::consts::DLL_PREFIX,
            std::env::consts::DLL_SUFFIX
        )),
    }
}

/// The process-wide ONNX Runtime environment, created on first call.
pub fn environment() -> Result<&'static Environment, PoseError> {
    ENVIRONMENT
        .get_or_init(|| {
            let path = dylib_path();
            tracing::debug!(path = %path.display(), "loading ONNX Runtime");
            ort::init_from(&path)
                .map_err(|e| format!("{e}"))?
                .with_name("manipulens")
                .build()
                .map_err(|e| format!("{e}"))
        })
        .as_ref()
        .map_err(|e| PoseError::Runtime(e.clone()))
}

/// Opens an ONNX model with the project's CPU session options: graph optimisation level 3 and
/// `intra_threads` intra-op threads (the target machine has 2 cores).
pub fn open_session(path: &Path, intra_threads: usize) -> Result<Session, PoseError> {
    if !path.is_file() {
        return Err(PoseError::ModelNotFound {
            path: path.to_path_buf(),
        });
    }
    let env = environment()?;
    let load_err = |source: ort::Error| PoseError::ModelLoad {
        path: path.to_path_buf(),
        source,
    };
    Session::builder(env)
        .map_err(load_err)?
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .map_err(|e| load_err(e.into()))?
        .with_intra_threads(intra_threads.max(1))
        .map_err(|e| load_err(e.into()))?
        .commit_from_file(path)
        .map_err(load_err)
}
