//! Finding the executables a pipeline names.
//!
//! A bare name (`rcmot-radar-fft`) is looked up in the directory of the running executable first
//! (so `target/release/rcmot run` finds `target/release/rcmot-*`), then in each `PATH` entry. A
//! name containing `/` is a path, used as is.
//!
//! ```
//! use rcmot_supervisor::locate::find_binary;
//! let sh = find_binary("sh", &[]).unwrap();
//! assert!(sh.is_absolute());
//! assert!(find_binary("rcmot-no-such-binary", &[]).is_err());
//! ```

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Error of [`find_binary`].
#[derive(Debug, thiserror::Error)]
pub enum LocateError {
    /// Not found in any search directory.
    #[error(
        "binary {name:?} not found (searched {searched}); build the process binaries with \
         `cargo build --release --workspace --bins` (or pass --bin-dir)"
    )]
    NotFound {
        /// The name asked for.
        name: String,
        /// The directories searched, `:`-separated.
        searched: String,
    },
    /// A path that does not exist or is not executable.
    #[error("binary {path} is missing or not executable")]
    NotExecutable {
        /// The path.
        path: PathBuf,
    },
}

/// The running executable's directory (if known), then every `PATH` entry.
pub fn default_search_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        dirs.push(dir.to_path_buf());
    }
    if let Some(path) = std::env::var_os("PATH") {
        dirs.extend(std::env::split_paths(&path));
    }
    dirs
}

/// Resolves `name`: `extra_dirs` first, then [`default_search_dirs`].
pub fn find_binary(name: &str, extra_dirs: &[PathBuf]) -> Result<PathBuf, LocateError> {
    if name.contains('/') {
        let p = PathBuf::from(name);
        return if is_executable(&p) {
            Ok(std::path::absolute(&p).unwrap_or(p))
        } else {
            Err(LocateError::NotExecutable { path: p })
        };
    }
    let dirs: Vec<PathBuf> = extra_dirs
        .iter()
        .cloned()
        .chain(default_search_dirs())
        .collect();
    for d in &dirs {
        let p = d.join(name);
        if is_executable(&p) {
            return Ok(p);
        }
    }
    Err(LocateError::NotFound {
        name: name.to_string(),
        searched: dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(":"),
    })
}

fn is_executable(p: &Path) -> bool {
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}
