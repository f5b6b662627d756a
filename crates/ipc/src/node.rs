//! The iceoryx2 node of a process: namespace, per-namespace iceoryx2 config, shutdown latch.

use std::cell::Cell;
use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};
use std::time::Duration;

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
    /// The iceoryx2 root directory is not private to this user (another user created it, it
    /// is a symbolic link, or it is open to others) or could not be created.
    #[error(
        "iceoryx2 root directory {path}: {reason}; rcmot keeps its service and node files in a \
         directory private to the user (set {IPC_ROOT_ENV} to another directory or remove this one)"
    )]
    UnsafeRoot {
        /// The directory.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A file of the namespace in /dev/shm belongs to another user (who may have created it to
    /// block or spy on the run) and cannot be removed.
    #[error(
        "{path} belongs to uid {owner}, not to this user (uid {me}): another user created a file \
         of namespace {namespace:?}; choose another namespace or have root remove the file"
    )]
    ForeignFile {
        /// The file.
        path: std::path::PathBuf,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        me: u32,
        /// Namespace.
        namespace: String,
    },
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

/// Environment variable naming the iceoryx2 root directory (default [`ipc_root_dir`]).
pub const IPC_ROOT_ENV: &str = "RCMOT_IPC_ROOT";
/// Environment variable (`1`) that opens a run's files to the user's group (0660 / 0770 instead
/// of 0600 / 0700); the supervisor sets it from `[run] group_access`.
pub const GROUP_ACCESS_ENV: &str = "RCMOT_GROUP_ACCESS";

/// 0 = not set (read [`GROUP_ACCESS_ENV`]), 1 = private, 2 = group.
static GROUP_ACCESS: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Sets this process's choice of [`group_access`] (the supervisor, from `[run] group_access`),
/// overriding [`GROUP_ACCESS_ENV`].
pub fn set_group_access(on: bool) {
    GROUP_ACCESS.store(if on { 2 } else { 1 }, std::sync::atomic::Ordering::Relaxed);
}

/// True when the run's files are open to the user's group: [`set_group_access`], else
/// [`GROUP_ACCESS_ENV`] = `1`.
pub fn group_access() -> bool {
    match GROUP_ACCESS.load(std::sync::atomic::Ordering::Relaxed) {
        1 => false,
        2 => true,
        _ => {
            std::env::var(GROUP_ACCESS_ENV).is_ok_and(|v| matches!(v.trim(), "1" | "true" | "yes"))
        }
    }
}

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() }
}

/// The iceoryx2 root directory of this user (where iceoryx2 keeps node and service files):
/// `$RCMOT_IPC_ROOT` when set, else `<temp dir>/rcmot-<euid>` (`/tmp/rcmot-0` for root),
/// never iceoryx2's shared default `/tmp/iceoryx2`, which any local user can create first.
pub fn ipc_root_dir() -> std::path::PathBuf {
    match std::env::var_os(IPC_ROOT_ENV).filter(|v| !v.is_empty()) {
        Some(dir) => std::path::PathBuf::from(dir),
        None => std::env::temp_dir().join(format!("rcmot-{}", euid())),
    }
}

/// Creates [`ipc_root_dir`] with mode 0700 (0770 with [`group_access`]), or checks the one
/// that exists: a real directory (no symbolic link) owned by this user and closed to others
/// (write access for others or, without group access, for the group is refused). Called by
/// [`IpcNode::new`] before iceoryx2 writes anything into it.
pub fn ensure_private_root() -> Result<std::path::PathBuf, NodeError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let path = ipc_root_dir();
    let unsafe_root = |reason: String| NodeError::UnsafeRoot {
        path: path.clone(),
        reason,
    };
    let mode = if group_access() { 0o770 } else { 0o700 };
    match std::fs::DirBuilder::new().mode(mode).create(&path) {
        Ok(()) => {
            // The umask may have taken bits away; make the mode exact.
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode))
                .map_err(|e| unsafe_root(format!("cannot set mode {mode:o}: {e}")))?;
            return Ok(path);
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(unsafe_root(format!("cannot create it: {e}"))),
    }
    let meta =
        std::fs::symlink_metadata(&path).map_err(|e| unsafe_root(format!("cannot stat: {e}")))?;
    if !meta.file_type().is_dir() {
        return Err(unsafe_root(
            "is not a directory (or is a symbolic link)".into(),
        ));
    }
    if meta.uid() != euid() {
        return Err(unsafe_root(format!(
            "belongs to uid {}, not to this user (uid {})",
            meta.uid(),
            euid()
        )));
    }
    let open = meta.mode() & 0o777 & !mode;
    if open != 0 {
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).map_err(|e| {
            unsafe_root(format!(
                "mode {:o} is open to others and cannot be changed: {e}",
                meta.mode() & 0o777
            ))
        })?;
    }
    Ok(path)
}

/// Files of `namespace` in /dev/shm owned by another user: removed when this process may
/// (root), otherwise an error naming the first one. A local user who creates a file with a
/// predictable name of the namespace first (the node counter `…node.<version>.global_mgmt`, a
/// service's `….dynamic`) would otherwise stop the run from starting. Returns what it removed.
pub fn evict_foreign_files(namespace: &str) -> Result<Vec<std::path::PathBuf>, NodeError> {
    use std::os::unix::fs::MetadataExt;
    let prefix = file_prefix(namespace);
    let me = euid();
    let mut removed = Vec::new();
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return Ok(removed);
    };
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
            continue;
        };
        if meta.uid() == me {
            continue;
        }
        let foreign = || NodeError::ForeignFile {
            path: e.path(),
            owner: meta.uid(),
            me,
            namespace: namespace.to_owned(),
        };
        if me != 0 {
            return Err(foreign());
        }
        std::fs::remove_file(e.path()).map_err(|_| foreign())?;
        tracing::warn!(
            "removed {} of namespace {namespace:?}, created by another user (uid {})",
            e.path().display(),
            meta.uid()
        );
        removed.push(e.path());
    }
    Ok(removed)
}

/// iceoryx2 creates the namespace's node counter (`/dev/shm/<prefix>…node.<version>.global_mgmt`)
/// readable and writable by everyone (0666, `enable_global_access`, set with `fchmod`, so the
/// umask does not help): this narrows it to 0600 (0660 with [`group_access`]) right after the
/// first node of the namespace created it.
fn restrict_node_counter(namespace: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = file_prefix(namespace);
    let mode = if group_access() { 0o660 } else { 0o600 };
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with(&prefix) && name.ends_with(".global_mgmt")) {
            continue;
        }
        if let Ok(meta) = std::fs::symlink_metadata(e.path())
            && meta.uid() == euid()
            && meta.mode() & 0o777 != mode
            && let Err(err) =
                std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(mode))
        {
            tracing::warn!("cannot restrict {} to {mode:o}: {err}", e.path().display());
        }
    }
}

/// The iceoryx2 [`Config`] every rcmot process of `namespace` uses: iceoryx2's built-in defaults
/// (no `iceoryx2.toml` is read, so every process of a run agrees whatever its working directory)
/// with `global.prefix` set to [`file_prefix`] and the root directory set to the user's private
/// [`ipc_root_dir`]. A consumer outside rcmot opens its node with this config too.
pub fn iceoryx_config(namespace: &str) -> Result<Config, NodeError> {
    validate_namespace(namespace)?;
    let mut config = Config::default();
    let prefix = file_prefix(namespace);
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|_| NodeError::InvalidNamespace(namespace.to_owned()))?;
    let root = ipc_root_dir();
    let mut root_text = root.display().to_string();
    if !root_text.ends_with('/') {
        root_text.push('/');
    }
    let root_path = Path::new(root_text.as_bytes()).map_err(|e| NodeError::UnsafeRoot {
        path: root.clone(),
        reason: format!("not usable as an iceoryx2 path: {e:?}"),
    })?;
    config.global.set_root_path(&root_path);
    Ok(config)
}

/// Files of `namespace` still present under `/dev/shm` and the iceoryx2 root directory
/// ([`ipc_root_dir`]): empty after a clean shutdown of every process of the namespace and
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

/// SIGINT or SIGTERM received by this process since the first [`IpcNode`] (0: none).
static TERMINATION_SIGNAL: AtomicI32 = AtomicI32::new(0);
/// The handlers of SIGINT and SIGTERM installed before [`latch_signal`] (iceoryx2's).
static PREVIOUS_HANDLERS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];
static LATCH: std::sync::Once = std::sync::Once::new();

/// Signal handler: latches the signal for [`IpcNode::shutdown_requested`], then calls the
/// handler it replaced (iceoryx2's, which records the signal for its own waits).
extern "C" fn latch_signal(signal: libc::c_int) {
    TERMINATION_SIGNAL.store(signal, Ordering::Relaxed);
    let slot = usize::from(signal == libc::SIGTERM);
    let prev = PREVIOUS_HANDLERS[slot].load(Ordering::Relaxed);
    if prev != libc::SIG_DFL && prev != libc::SIG_IGN && prev != 0 {
        // SAFETY: `prev` is a plain (not SA_SIGINFO) handler installed before us
        // (`install_signal_latch` only stores those); calling it is what the kernel would do.
        let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(prev) };
        f(signal);
    }
}

/// Installs [`latch_signal`] for SIGINT and SIGTERM once per process, after iceoryx2 installed
/// its own handler (which it does once, on first use).
///
/// iceoryx2 keeps only the *last* signal in one global that several of its calls reset before
/// they run (`SignalHandler::call_and_fetch`, around every interruptible system call): a SIGINT
/// that arrives while a process opens its services (a timed wait on a service that hangs in
/// creation, a file lock) was lost, and the process ran on until it was killed
/// (`tools/kill-at-start.sh` found 2 in ~150 start-ups under load). The latch never forgets.
fn install_signal_latch() {
    LATCH.call_once(|| {
        for (slot, signal) in [libc::SIGINT, libc::SIGTERM].into_iter().enumerate() {
            // SAFETY: plain sigaction calls with zeroed, then filled, structs.
            unsafe {
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(signal, std::ptr::null(), &mut old) != 0 {
                    tracing::warn!(signal, "reading the termination-signal handler failed");
                    continue;
                }
                let prev = old.sa_sigaction;
                if prev == libc::SIG_DFL
                    || prev == libc::SIG_IGN
                    || old.sa_flags & libc::SA_SIGINFO != 0
                {
                    // Not iceoryx2's plain handler: left as it is (an ignored SIGINT stays
                    // ignored; iceoryx2's own reading still works).
                    tracing::warn!(signal, "no plain termination-signal handler to chain to");
                    continue;
                }
                // Stored before the latch is installed, so a signal right now still reaches it.
                PREVIOUS_HANDLERS[slot].store(prev, Ordering::Relaxed);
                let mut new = old;
                new.sa_sigaction = latch_signal as *const () as libc::sighandler_t;
                if libc::sigaction(signal, &new, std::ptr::null_mut()) != 0 {
                    tracing::warn!(signal, "installing the termination-signal latch failed");
                }
            }
        }
    });
}

/// One process's iceoryx2 node plus the rcmot conventions around it.
///
/// Termination: iceoryx2 installs its own SIGINT/SIGTERM handler on first use; rcmot chains a
/// latch in front of it ([`install_signal_latch`]: iceoryx2 alone can lose a signal that arrives
/// during start-up). [`IpcNode::shutdown_requested`] reads the latch and `Node::wait(0)`.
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
        ensure_private_root()?;
        evict_foreign_files(namespace)?;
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
        restrict_node_counter(namespace);
        let me = Self {
            node,
            namespace: namespace.to_owned(),
            name: name.to_owned(),
            shutdown: Cell::new(false),
            sizing,
        };
        // Installs iceoryx2's signal handler now, before the first frame (it is lazy), and
        // the latch in front of it.
        let _ = me.shutdown_requested();
        install_signal_latch();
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
        let latched = TERMINATION_SIGNAL.load(Ordering::Relaxed);
        if latched != 0 {
            tracing::info!(node = %self.name, signal = latched, "termination requested");
            self.shutdown.set(true);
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

    /// Removes the resources of dead nodes of this namespace (crashed processes), including
    /// those iceoryx2 cannot clean by itself ([`crate::stale`]). Returns (cleaned up, failed).
    pub fn cleanup_dead_nodes(&self) -> (u64, u64) {
        let r = crate::stale::cleanup_dead_nodes(self.node.config());
        (r.cleaned, r.failed)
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
