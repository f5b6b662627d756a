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
//! [`remove_stale_service_configs`] removes such a static config when no live node of the
//! namespace holds a tag of that service (a creator writes its service tag before the static
//! config, so a live, slow creator is never touched); the service openers of
//! [`crate::service`] call it when an open hangs, [`cleanup_dead_nodes`] on every pass and the
//! supervisor after its last process stopped.
//!
//! [`cleanup_dead_nodes`] removes the unfinalised tags of every dead node before iceoryx2
//! cleans it (a tag is the first resource a port or service opening creates, so an unfinalised
//! one stands for nothing else) and removes a dead node without details itself: its monitor
//! files and its directory, which then holds no finalised tag. Only nodes whose monitor says
//! dead (the owner's lock is gone) are touched.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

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
        stale_services: remove_stale_service_configs(config, None),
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

/// True for a static storage (tag or service config) iceoryx2 has not finalised: it creates
/// them with exactly owner read/write (0600, whatever the umask or rcmot's group access) and
/// makes them read-only (0400) when complete.
fn is_unfinalised(meta: &std::fs::Metadata) -> bool {
    meta.file_type().is_file() && meta.permissions().mode() & 0o777 == 0o600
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
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            let finalised: Vec<String> = entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            if !finalised.is_empty() {
                return Err(format!(
                    "a dead iceoryx2 node without details still has tags {finalised:?}; left \
                     in place (remove the namespace's files under the iceoryx2 root directory \
                     once every process of it stopped)"
                ));
            }
            match std::fs::remove_dir(dir) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(format!("removing {}: {e}", dir.display())),
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        // Unreadable: its tags may stand for data segments; the monitor stays so that a later
        // pass sees the node again.
        Err(e) => return Err(format!("reading {}: {e}", dir.display())),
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

/// Removes the namespace's unfinalised service static configs
/// (`<root>/services/<prefix><hash>.service`, left by a process killed while it created the
/// service: see the module docs) that no live node of the namespace other than `except` (the
/// caller's own node id) holds a service tag of (`<root>/nodes/<id>/<prefix><hash>.service_tag`,
/// which a creator writes before the static config). Returns how many were removed; nothing
/// when the nodes cannot be listed.
pub fn remove_stale_service_configs(config: &Config, except: Option<u128>) -> u64 {
    let mut alive = Vec::new();
    let listed = Node::<ipc::Service>::list(config, |state| {
        match &state {
            NodeState::Alive(v) => alive.push(v.id().value()),
            // Not known to be dead: treated as alive (it may be creating the service).
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => alive.push(id.value()),
            NodeState::Dead(_) => {}
        }
        CallbackProgression::Continue
    });
    if listed.is_err() {
        return 0;
    }
    let dir = PathBuf::from(config.global.service_dir().to_string());
    let node_dir = PathBuf::from(config.global.node_dir().to_string());
    let prefix = config.global.prefix.to_string();
    let suffix = config
        .global
        .service
        .static_config_storage_suffix
        .to_string();
    let tag_suffix = config.global.node.service_tag_suffix.to_string();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let mut n = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        // Exactly `<prefix><hash><suffix>`: the prefix of namespace `a` (`rcmot_a_`) also
        // starts the files of namespace `a_b`, whose hashes are preceded by `b_`.
        let Some(hash) = name
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix(&suffix))
            .filter(|h| is_service_hash(h))
        else {
            continue;
        };
        if !e
            .path()
            .symlink_metadata()
            .is_ok_and(|m| is_unfinalised(&m))
        {
            continue;
        }
        let tag = format!("{prefix}{hash}{tag_suffix}");
        let held = alive
            .iter()
            .filter(|id| Some(**id) != except)
            .any(|id| node_dir.join(id.to_string()).join(&tag).exists());
        if held {
            continue; // a live node is creating it (or holds it): not ours to touch
        }
        if std::fs::remove_file(e.path()).is_ok() {
            tracing::warn!(
                file = %e.path().display(),
                "removed a service that hung in creation (its creator was killed while creating it)"
            );
            n += 1;
        }
    }
    n
}

/// A service hash as iceoryx2 0.10 names files with it: 40 lowercase hex digits (SHA-1).
fn is_service_hash(h: &str) -> bool {
    h.len() == 40
        && h.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}
