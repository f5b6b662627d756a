//! Supervisor: launches the process set from a pipeline TOML, restarts, cleans up, collects latency.
//!
//! - [`config`]: the pipeline TOML (`[run]`, `[[process]]`, `[services.*]`).
//! - [`child`]: one child process (own process group, pinning, reaping, restart policy).
//! - [`locate`]: finding `rcmot-*` executables (next to the running exe, then `PATH`).
//! - [`runtime`]: the supervised run, a [`runtime::Supervisor`] in phases launch / tick / shutdown / report.
//! - [`notify`]: systemd readiness and watchdog (`NOTIFY_SOCKET`).
//!
//! ```
//! let dirs = rcmot_supervisor::locate::default_search_dirs();
//! assert!(!dirs.is_empty());
//! ```

pub mod child;
pub mod config;
pub mod locate;
pub mod notify;
pub mod report;
pub mod runtime;
