//! ONNX Runtime for rcmot: finding and explicitly loading the library (`ort` with
//! `load-dynamic`), execution-provider selection, one session per model, and the YOLO decoding,
//! NMS and letterboxing shared by the radar and camera detectors.
//!
//! The library comes from the PyPI `onnxruntime` wheel (`tools/setup-python.sh`); rcmot never
//! downloads anything. [`find_onnxruntime`] looks, in order, at an explicit config path, the
//! `ORT_DYLIB_PATH` environment variable, and
//! `<dir>/.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.*` for every
//! ancestor `<dir>` of the executable and of the working directory. [`init_runtime`] loads it
//! (a missing, unloadable or too-old library is an [`InitError`], never a panic).
//!
//! ```no_run
//! use rcmot_onnx::{find_onnxruntime, init_runtime, ExecutionProvider, ModelOptions, YoloModel, YoloOptions};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let rt = init_runtime(&find_onnxruntime(None)?)?;
//! let opts = YoloOptions { model: ModelOptions::with_provider(ExecutionProvider::Cpu, false), ..Default::default() };
//! let mut yolo = YoloModel::load(&rt, "fixtures/models/yolov8_const.onnx".as_ref(), opts)?;
//! let img = vec![0u8; 64 * 48 * 3];
//! yolo.set_input_rgb8(&img, 64, 48)?;
//! for d in yolo.infer()? {
//!     println!("class {} score {:.2} box {:?}", d.class_index, d.score, d.bbox);
//! }
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod model;
pub mod pixels;
pub mod yolo;

pub use model::{FeatureModel, Model, ModelError, ModelOptions, TensorInfo, scatter_rows};
pub use pixels::{FrameView, FrameViewError, Letterboxer, Resize};
pub use yolo::{
    Detection, Letterbox, NamesError, YoloDecodeError, YoloLayout, YoloMetadata, YoloModel,
    YoloOptions, decode, nms, parse_names,
};

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Execution provider of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProvider {
    /// ONNX Runtime's CPU provider (always available).
    #[default]
    Cpu,
    /// NVIDIA CUDA (needs an ONNX Runtime build with it, e.g. `onnxruntime-gpu`).
    Cuda,
    /// NVIDIA TensorRT (needs an ONNX Runtime build with it).
    Tensorrt,
}

impl ExecutionProvider {
    /// ONNX Runtime's name of the provider.
    pub fn ort_name(self) -> &'static str {
        match self {
            Self::Cpu => "CPUExecutionProvider",
            Self::Cuda => "CUDAExecutionProvider",
            Self::Tensorrt => "TensorrtExecutionProvider",
        }
    }
}

impl std::str::FromStr for ExecutionProvider {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            "tensorrt" | "trt" => Ok(Self::Tensorrt),
            other => Err(format!(
                "unknown execution provider `{other}` (expected cpu, cuda or tensorrt)"
            )),
        }
    }
}

/// Errors of [`find_onnxruntime`].
#[derive(Debug, thiserror::Error)]
pub enum FindError {
    /// A path given explicitly (config or `ORT_DYLIB_PATH`) does not exist.
    #[error("ONNX Runtime library {path} (from {origin}) does not exist")]
    Missing {
        /// The path.
        path: PathBuf,
        /// `config` or `ORT_DYLIB_PATH`.
        origin: &'static str,
    },
    /// Nothing found in the searched places.
    #[error(
        "no ONNX Runtime library found: set `onnxruntime` in the config or ORT_DYLIB_PATH, or run \
         tools/setup-python.sh to install the PyPI wheel into .venv (searched: {searched})"
    )]
    NotFound {
        /// Directories searched, `:`-separated.
        searched: String,
    },
}

/// Errors of [`init_runtime`].
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    /// The file does not exist.
    #[error("ONNX Runtime library {0} does not exist")]
    Missing(PathBuf),
    /// `dlopen` failed or the file is not an ONNX Runtime library.
    #[error("cannot load ONNX Runtime library {path}: {reason}")]
    Load {
        /// The path.
        path: PathBuf,
        /// The loader's message.
        reason: String,
    },
    /// The library is older than the API level rcmot is built for.
    #[error("ONNX Runtime library {path} is too old: {reason}")]
    TooOld {
        /// The path.
        path: PathBuf,
        /// The loader's message (names both versions).
        reason: String,
    },
    /// A different library was already loaded in this process (ONNX Runtime is process-global).
    #[error("ONNX Runtime is already loaded from {loaded}; cannot also load {requested}")]
    AlreadyLoaded {
        /// The loaded library.
        loaded: PathBuf,
        /// The requested one.
        requested: PathBuf,
    },
    /// Creating the environment failed.
    #[error("creating the ONNX Runtime environment: {0}")]
    Environment(String),
    /// Locating the library failed.
    #[error(transparent)]
    Find(#[from] FindError),
}

/// A loaded ONNX Runtime: the process-global environment every session is created in.
#[derive(Debug, Clone)]
pub struct Runtime {
    env: ort::environment::Environment,
    path: PathBuf,
}

impl Runtime {
    /// The library file.
    pub fn library_path(&self) -> &Path {
        &self.path
    }

    /// The `ort` environment.
    pub fn environment(&self) -> &ort::environment::Environment {
        &self.env
    }

    /// ONNX Runtime's version string (e.g. `1.31.1`).
    pub fn version(&self) -> String {
        ort::info()
            .split(',')
            .find_map(|p| p.trim().strip_prefix("git-branch=rel-"))
            .map(str::to_string)
            .unwrap_or_else(|| "unknown".into())
    }

    /// Execution providers compiled into the loaded library (ONNX Runtime names).
    pub fn available_providers(&self) -> Vec<String> {
        let mut out = Vec::new();
        let api = ort::api();
        let mut list: *mut *mut std::ffi::c_char = std::ptr::null_mut();
        let mut n: i32 = 0;
        // SAFETY: the API table comes from the loaded library (initialised in `init_runtime`);
        // GetAvailableProviders writes an array of `n` NUL-terminated strings it owns.
        let status = unsafe { (api.GetAvailableProviders)(&mut list, &mut n) };
        if !status.0.is_null() {
            // SAFETY: a non-null status was allocated by ONNX Runtime and is released once.
            unsafe { (api.ReleaseStatus)(status.0) };
            return out;
        }
        if list.is_null() {
            return out;
        }
        for i in 0..n.max(0) as usize {
            // SAFETY: `i < n`, so the pointer is one of the `n` valid C strings of the array.
            let s = unsafe { std::ffi::CStr::from_ptr(*list.add(i)) };
            out.push(s.to_string_lossy().into_owned());
        }
        // SAFETY: releases the array returned above exactly once.
        let status = unsafe { (api.ReleaseAvailableProviders)(list, n) };
        if !status.0.is_null() {
            // SAFETY: as above.
            unsafe { (api.ReleaseStatus)(status.0) };
        }
        out
    }

    /// True when `ep` is compiled into the loaded library.
    pub fn provider_available(&self, ep: ExecutionProvider) -> bool {
        ep == ExecutionProvider::Cpu
            || self
                .available_providers()
                .iter()
                .any(|p| p == ep.ort_name())
    }
}

static RUNTIME: OnceLock<Mutex<Option<Runtime>>> = OnceLock::new();

/// Locates the ONNX Runtime shared library (see the module docs for the order).
pub fn find_onnxruntime(config_path: Option<&Path>) -> Result<PathBuf, FindError> {
    if let Some(p) = config_path {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        return Err(FindError::Missing {
            path: p.to_path_buf(),
            origin: "config",
        });
    }
    if let Some(v) = std::env::var_os("ORT_DYLIB_PATH").filter(|v| !v.is_empty()) {
        let p = PathBuf::from(v);
        if p.is_file() {
            return Ok(p);
        }
        return Err(FindError::Missing {
            path: p,
            origin: "ORT_DYLIB_PATH",
        });
    }
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    if let Ok(cwd) = std::env::current_dir() {
        roots.extend(cwd.ancestors().map(Path::to_path_buf));
    }
    let mut searched = Vec::new();
    for root in &roots {
        if searched.contains(root) {
            continue;
        }
        searched.push(root.clone());
        if let Some(p) = find_in_venv(&root.join(".venv")) {
            return Ok(p);
        }
    }
    Err(FindError::NotFound {
        searched: searched
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(":"),
    })
}

/// `venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.*`, newest version first.
fn find_in_venv(venv: &Path) -> Option<PathBuf> {
    let lib = std::fs::read_dir(venv.join("lib")).ok()?;
    let mut best: Option<(Vec<u32>, PathBuf)> = None;
    for py in lib.flatten() {
        if !py.file_name().to_string_lossy().starts_with("python3") {
            continue;
        }
        let capi = py.path().join("site-packages/onnxruntime/capi");
        let Ok(files) = std::fs::read_dir(&capi) else {
            continue;
        };
        for f in files.flatten() {
            let name = f.file_name().to_string_lossy().into_owned();
            let Some(ver) = name.strip_prefix("libonnxruntime.so.") else {
                continue;
            };
            let v: Vec<u32> = ver.split('.').filter_map(|x| x.parse().ok()).collect();
            if v.first() != Some(&1) {
                continue;
            }
            if best.as_ref().is_none_or(|(bv, _)| v > *bv) {
                best = Some((v, f.path()));
            }
        }
    }
    best.map(|(_, p)| p)
}

/// Loads ONNX Runtime from `path` and creates the process-global environment. Calling it again
/// with the same library returns the same runtime; another library is an error.
pub fn init_runtime(path: &Path) -> Result<Runtime, InitError> {
    if !path.is_file() {
        return Err(InitError::Missing(path.to_path_buf()));
    }
    let canon = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let cell = RUNTIME.get_or_init(|| Mutex::new(None));
    let mut guard = cell.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(rt) = guard.as_ref() {
        if rt.path == canon {
            return Ok(rt.clone());
        }
        return Err(InitError::AlreadyLoaded {
            loaded: rt.path.clone(),
            requested: canon,
        });
    }
    let builder = ort::init_from(&canon).map_err(|e| {
        let reason = e.to_string();
        if reason.contains("not compatible") {
            InitError::TooOld {
                path: canon.clone(),
                reason,
            }
        } else {
            InitError::Load {
                path: canon.clone(),
                reason,
            }
        }
    })?;
    let env = builder
        .with_name("rcmot")
        .build()
        .map_err(|e| InitError::Environment(e.to_string()))?;
    let rt = Runtime {
        env,
        path: canon.clone(),
    };
    tracing::info!(path = %canon.display(), version = %rt.version(), "ONNX Runtime loaded");
    *guard = Some(rt.clone());
    Ok(rt)
}

/// [`find_onnxruntime`] then [`init_runtime`].
pub fn init_default(config_path: Option<&Path>) -> Result<Runtime, InitError> {
    let p = find_onnxruntime(config_path)?;
    init_runtime(&p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn provider_names_parse() {
        assert_eq!(
            "CPU".parse::<ExecutionProvider>(),
            Ok(ExecutionProvider::Cpu)
        );
        assert_eq!(
            "tensorrt".parse::<ExecutionProvider>(),
            Ok(ExecutionProvider::Tensorrt)
        );
        assert!("npu".parse::<ExecutionProvider>().is_err());
    }

    #[test]
    fn missing_library_is_an_error() {
        let e = init_runtime(Path::new("/nonexistent/libonnxruntime.so.1.31.1")).unwrap_err();
        assert!(matches!(e, InitError::Missing(_)), "{e}");
        let e = find_onnxruntime(Some(Path::new("/nonexistent/lib.so"))).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/lib.so"), "{e}");
    }

    #[test]
    fn venv_search_picks_newest() {
        let d = tempfile::tempdir().unwrap();
        let capi = d
            .path()
            .join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        std::fs::write(capi.join("libonnxruntime.so.1.20.0"), b"x").unwrap();
        std::fs::write(capi.join("libonnxruntime.so.1.31.1"), b"x").unwrap();
        std::fs::write(capi.join("libonnxruntime_providers_shared.so"), b"x").unwrap();
        let p = find_in_venv(&d.path().join(".venv")).unwrap();
        assert!(p.ends_with("libonnxruntime.so.1.31.1"), "{}", p.display());
    }
}
