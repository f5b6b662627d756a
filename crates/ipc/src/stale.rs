//! Clean-up of dead iceoryx2 nodes (crashed or killed processes of a namespace), with repairs
//! for the two states iceoryx2 0.10 cannot clean by itself.
//!
//! iceoryx2 writes every tag file of a node (port tags, service tags, the node details) with
//! owner read/write permission and makes it read-only once its content is complete; its
//! listing skips files that are not finalised. A process killed in the microseconds between
//! creating a tag and finalising it (a crash or SIGKILL while it opens its ports at start-up)
//! leaves a tag that iceoryx2's clean-up never sees:
//!
//! 1. **Unfinalised tag of a dead node.** iceoryx2 removes the node's finalised tags and its
//!    details, then fails to remove the node's directory (the hidden tag is still in it) and
//!    gives up, leaving the node monitor behind.
//! 2. **Dead node without details.** From then on (or when the process died before it wrote
//!    its details) iceoryx2 looks the node up with its *global default* config, not the
//!    namespace's, finds nothing there and reports the node as cleaned while its monitor and
//!    directory stay in the root directory for good.
//!
//! 3. **Unfinalised service.** A process killed while it *created* a service leaves the
//!    service's static config unfinalised; every later opener waits iceoryx2's creation timeout
//!    (1 s) and fails with `HangsInCreation`, for good: the service can never be opened again
//!    in that namespace (a restarted process fails at start, again and again).
//!
//! [`remove_stale_service_configs`] removes such a static config once it is older than the
//! creation timeout (creation itself takes microseconds); the service openers of
//! [`crate::service`] call it when an open hangs, [`cleanup_dead_nodes`] with a longer bound and
//! the supervisor after its last process stopped.
//!
//! [`cleanup_dead_nodes`] removes the unfinalised tags of every dead node before iceoryx2
//! cleans it (a tag is the first resource a port or service opening creates, so an unfinalised
//! one stands for nothing else) and removes a dead node without details itself: its monitor
//! files and its directory, which then holds no finalised tag. Only nodes whose monitor says
//! dead (the owner's lock is gone) are touched.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// What one [`cleanup_dead_nodes`] pass did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes whose removal failed (another process is cleaning them, permissions, or a
    /// node without details that still has finalised tags); a later pass retries them.
    pub failed: u64,
    /// Unfinalised tag files removed (killed while creating a port or opening a service).
    pub unfinalised_tags: u64,
    /// Dead nodes without details removed by rcmot instead of iceoryx2.
    pub orphans: u64,
    /// Unfinalised service static configs removed ([`remove_stale_service_configs`]).
    pub stale_services: u64,
}

/// Unfinalised service static configs are left alone by [`cleanup_dead_nodes`] until they are
/// this old (a live process may be creating the service at this moment: creation takes
/// microseconds, but the process may be descheduled on a loaded board).
pub const STALE_SERVICE_AGE: Duration = Duration::from_secs(10);

/// Removes the resources of every dead node of `config`'s namespace (see the module docs for
/// what is repaired beyond iceoryx2's own clean-up).
pub fn cleanup_dead_nodes(config: &Config) -> CleanupReport {
    let mut dead = Vec::new();
    let listed = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::debug!("listing the namespace's nodes for a dead-node clean-up: {e:?}");
    }
    let node_dir = PathBuf::from(config.global.node_dir().to_string());
    let prefix = config.global.prefix.to_string();
    let mut report = CleanupReport {
        stale_services: remove_stale_service_configs(config, STALE_SERVICE_AGE),
        ..CleanupReport::default()
    };
    for view in dead {
        let id = view.id().value().to_string();
        let dir = node_dir.join(&id);
        report.unfinalised_tags += remove_unfinalised(&dir, &prefix);
        if view.details().is_none() {
            match remove_orphan(&node_dir, &dir, &prefix, &id) {
                Ok(()) => {
                    report.cleaned += 1;
                    report.orphans += 1;
                }
                Err(reason) => {
                    report.failed += 1;
                    tracing::warn!(node = %id, dir = %dir.display(), "{reason}");
                }
            }
            continue;
        }
        match view.try_remove_stale_resources() {
            Ok(()) => report.cleaned += 1,
            Err(e) => {
                report.failed += 1;
                tracing::debug!(node = %id, "removing a dead node's resources: {e:?}");
            }
        }
    }
    if report.unfinalised_tags + report.orphans + report.stale_services > 0 {
        tracing::info!(
            unfinalised_tags = report.unfinalised_tags,
            orphans = report.orphans,
            stale_services = report.stale_services,
            "repaired dead iceoryx2 nodes that iceoryx2 cannot clean (killed while starting)"
        );
    }
    report
}

/// True for a tag file iceoryx2 has not finalised (its owner-write bit is still set: iceoryx2
/// creates static storages read/write and makes them read-only when complete).
fn is_unfinalised(meta: &std::fs::Metadata) -> bool {
    meta.file_type().is_file() && meta.permissions().mode() & 0o200 != 0
}

/// Removes the unfinalised files of the namespace in a dead node's directory; returns how many.
fn remove_unfinalised(dir: &Path, prefix: &str) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in entries.flatten() {
        let ours = e.file_name().to_string_lossy().starts_with(prefix);
        if ours
            && e.path()
                .symlink_metadata()
                .is_ok_and(|m| is_unfinalised(&m))
            && std::fs::remove_file(e.path()).is_ok()
        {
            n += 1;
        }
    }
    n
}

/// Removes a dead node that has no readable details: its directory (which must hold no
/// finalised tag any more: a finalised tag may still stand for a port's data segment or a
/// service registration, which only iceoryx2 can remove) and its monitor files
/// `<prefix><id>.<monitor suffix>[_owner_lock|_context]`.
fn remove_orphan(node_dir: &Path, dir: &Path, prefix: &str, id: &str) -> Result<(), String> {
    if let Ok(entries) = std::fs::read_dir(dir) {
        let finalised: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        if !finalised.is_empty() {
            return Err(format!(
                "a dead iceoryx2 node without details still has tags {finalised:?}; left in \
                 place (remove the namespace's files under the iceoryx2 root directory once \
                 every process of it stopped)"
            ));
        }
        std::fs::remove_dir(dir).map_err(|e| format!("removing {}: {e}", dir.display()))?;
    }
    let monitor = format!("{prefix}{id}.");
    let entries =
        std::fs::read_dir(node_dir).map_err(|e| format!("reading {}: {e}", node_dir.display()))?;
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&monitor) {
            match std::fs::remove_file(e.path()) {
                Ok(()) => {}
                Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
                Err(err) => return Err(format!("removing {}: {err}", e.path().display())),
            }
        }
    }
    Ok(())
}

/// Removes the namespace's service static configs (`<root>/services/<prefix><hash>.service`)
/// that are unfinalised and were last written at least `min_age` ago: left by a process killed
/// while it created the service (see the module docs). Returns how many were removed.
///
/// A live creator slower than `min_age` would lose its half-made service and fail its own
/// `open_or_create`, which rcmot's openers retry.
pub fn remove_stale_service_configs(config: &Config, min_age: Duration) -> u64 {
    let dir = PathBuf::from(config.global.service_dir().to_string());
    let prefix = config.global.prefix.to_string();
    let suffix = config
        .global
        .service
        .static_config_storage_suffix
        .to_string();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let mut n = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with(&prefix) || !name.ends_with(&suffix) {
            continue;
        }
        let Ok(meta) = e.path().symlink_metadata() else {
            continue;
        };
        let age = meta
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .unwrap_or_default();
        if is_unfinalised(&meta) && age >= min_age && std::fs::remove_file(e.path()).is_ok() {
            tracing::warn!(
                file = %e.path().display(),
                age_ms = age.as_millis() as u64,
                "removed a service that hung in creation (its creator was killed while creating it)"
            );
            n += 1;
        }
    }
    n
}
