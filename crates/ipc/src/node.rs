//! The iceoryx2 node of a process: namespace, per-namespace iceoryx2 config, shutdown latch.

use std::cell::Cell;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
use shm_types::{ServiceSizing, service_names};

use crate::sizing::{SizingEnvError, SizingOverrides};

/// Errors of [`IpcNode::new`].
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The namespace contains characters that are not allowed in file names.
    #[error(
        "invalid namespace {0:?}: use 1..=48 characters of [A-Za-z0-9_.-] (it becomes part of the /dev/shm file prefix)"
    )]
    InvalidNamespace(String),
    /// The process name is not a valid iceoryx2 node name.
    #[error("invalid node name {name:?}: {reason}")]
    InvalidName {
        /// The rejected name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// `RCMOT_SERVICE_SIZING` is malformed.
    #[error(transparent)]
    Sizing(#[from] SizingEnvError),
    /// iceoryx2 could not create the node.
    #[error("creating iceoryx2 node {name:?} in namespace {namespace:?}: {reason}")]
    Create {
        /// Node name.
        name: String,
        /// Namespace.
        namespace: String,
        /// iceoryx2's reason.
        reason: String,
    },
}

/// Checks that `namespace` is usable as part of a file-name prefix.
pub fn validate_namespace(namespace: &str) -> Result<(), NodeError> {
    let ok = !namespace.is_empty()
        && namespace.len() <= 48
        && namespace
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.');
    if ok {
        Ok(())
    } else {
        Err(NodeError::InvalidNamespace(namespace.to_owned()))
    }
}

/// The iceoryx2 file prefix of a namespace: `rcmot_<namespace>_`. Every shared-memory file,
/// socket and node directory entry of the run starts with it, so a test or the supervisor can
/// check that nothing of one namespace is left behind (`ls /dev/shm/rcmot_<ns>_*`).
pub fn file_prefix(namespace: &str) -> String {
    format!("rcmot_{namespace}_")
}

/// The iceoryx2 [`Config`] every rcmot process of `namespace` uses: iceoryx2's built-in defaults
/// (no `iceoryx2.toml` is read, so every process of a run agrees whatever its working directory)
/// with `global.prefix` set to [`file_prefix`]. A consumer outside rcmot opens its node with
/// this config too.
pub fn iceoryx_config(namespace: &str) -> Result<Config, NodeError> {
    validate_namespace(namespace)?;
    let mut config = Config::default();
    let prefix = file_prefix(namespace);
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|_| NodeError::InvalidNamespace(namespace.to_owned()))?;
    Ok(config)
}

/// Files of `namespace` still present under `/dev/shm` and the iceoryx2 root directory
/// (`/tmp/iceoryx2`): empty after a clean shutdown of every process of the namespace and
/// [`remove_namespace_segment`].
pub fn namespace_leftovers(namespace: &str) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, prefix: &str, out: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p.clone());
            }
            if p.is_dir() {
                walk(&p, prefix, out);
            }
        }
    }
    let prefix = file_prefix(namespace);
    let mut out = Vec::new();
    walk(std::path::Path::new("/dev/shm"), &prefix, &mut out);
    if let Ok(config) = iceoryx_config(namespace) {
        let root = config.global.root_path().to_string();
        walk(std::path::Path::new(&root), &prefix, &mut out);
    }
    out
}

/// Removes the namespace's persistent iceoryx2 node-counter segment
/// (`/dev/shm/rcmot_<ns>_…node….global_mgmt`, 16 bytes), which iceoryx2 keeps on purpose after
/// the last node closes. Returns whether it existed.
///
/// # Safety
/// No process may be using `namespace` (all nodes closed, children reaped), as required by
/// iceoryx2's `testing::remove_global_mgmt_segment`.
pub unsafe fn remove_namespace_segment(namespace: &str) -> Result<bool, NodeError> {
    let config = iceoryx_config(namespace)?;
    // SAFETY: forwarded from this function's contract.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }.map_err(|e| {
        NodeError::Create {
            name: "global_mgmt".to_owned(),
            namespace: namespace.to_owned(),
            reason: format!("removing the node counter segment: {e:?}"),
        }
    })
}

/// One process's iceoryx2 node plus the rcmot conventions around it.
///
/// Termination: iceoryx2 installs its own SIGINT/SIGTERM handler (and re-installs it lazily, e.g.
/// when shared memory is created), so rcmot does not install one of its own; the signal is
/// fetched with `Node::wait(0)` in [`IpcNode::shutdown_requested`] and latched, because iceoryx2
/// consumes it on read.
#[derive(Debug)]
pub struct IpcNode {
    node: Node<ipc::Service>,
    namespace: String,
    name: String,
    shutdown: Cell<bool>,
    sizing: SizingOverrides,
}

impl IpcNode {
    /// Creates the node `name` in `namespace` (see [`iceoryx_config`]) with the run's service
    /// sizing overrides from `RCMOT_SERVICE_SIZING` (see [`crate::sizing`]; malformed → error).
    pub fn new(name: &str, namespace: &str) -> Result<Self, NodeError> {
        Self::with_sizing(name, namespace, SizingOverrides::from_env()?)
    }

    /// Like [`IpcNode::new`] with explicit sizing overrides instead of the environment's (the
    /// supervisor, which computes them from the pipeline file; tests).
    pub fn with_sizing(
        name: &str,
        namespace: &str,
        sizing: SizingOverrides,
    ) -> Result<Self, NodeError> {
        if !sizing.is_empty() {
            tracing::info!(node = %name, overrides = %sizing.to_env(), "service sizing overrides");
        }
        let config = iceoryx_config(namespace)?;
        let node_name = NodeName::new(name).map_err(|e| NodeError::InvalidName {
            name: name.to_owned(),
            reason: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| NodeError::Create {
                name: name.to_owned(),
                namespace: namespace.to_owned(),
                reason: e.to_string(),
            })?;
        let me = Self {
            node,
            namespace: namespace.to_owned(),
            name: name.to_owned(),
            shutdown: Cell::new(false),
            sizing,
        };
        // Installs iceoryx2's signal handler now, before the first frame (it is lazy).
        let _ = me.shutdown_requested();
        Ok(me)
    }

    /// The underlying iceoryx2 node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// The namespace of this run.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The node (process) name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The sizing this node opens `service` with: `base` (the caller's) with the run's
    /// overrides applied.
    pub fn sizing(&self, service: &str, base: &ServiceSizing) -> ServiceSizing {
        self.sizing.apply(service, *base)
    }

    /// The run's sizing overrides.
    pub fn sizing_overrides(&self) -> &SizingOverrides {
        &self.sizing
    }

    /// Full service name `rcmot/<namespace>/<name>`.
    pub fn full_name(&self, service: &str) -> String {
        service_names::full(&self.namespace, service)
    }

    /// True once SIGINT/SIGTERM arrived or [`IpcNode::request_shutdown`] was called. Cheap
    /// (one `nanosleep(0)`); call it once per loop iteration.
    pub fn shutdown_requested(&self) -> bool {
        if self.shutdown.get() {
            return true;
        }
        match self.node.wait(Duration::ZERO) {
            Ok(()) => false,
            Err(NodeWaitFailure::Interrupt | NodeWaitFailure::TerminationRequest) => {
                tracing::info!(node = %self.name, "termination requested");
                self.shutdown.set(true);
                true
            }
        }
    }

    /// Makes [`IpcNode::shutdown_requested`] return true from now on (e.g. `--max-frames` reached).
    pub fn request_shutdown(&self) {
        self.shutdown.set(true);
    }

    /// Removes the resources of dead nodes of this namespace (crashed processes). Returns
    /// (cleaned up, failed).
    pub fn cleanup_dead_nodes(&self) -> (u64, u64) {
        let state = self.node.try_cleanup_dead_nodes();
        (state.cleanups, state.failed_cleanups)
    }

    /// Sleeps up to `timeout` in steps, returning early (true) on a termination request.
    pub fn sleep_interruptible(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            if self.shutdown_requested() {
                return true;
            }
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            std::thread::sleep((deadline - now).min(Duration::from_millis(20)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_are_validated() {
        assert!(validate_namespace("t-1.a_b").is_ok());
        assert!(validate_namespace("").is_err());
        assert!(validate_namespace("a/b").is_err());
        assert!(validate_namespace(&"x".repeat(49)).is_err());
        assert_eq!(file_prefix("ns"), "rcmot_ns_");
        let cfg = iceoryx_config("ns1").expect("config");
        assert_eq!(cfg.global.prefix.as_bytes(), b"rcmot_ns1_");
    }
}
