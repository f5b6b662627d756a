//! Dead-node clean-up of states iceoryx2 0.10 cannot clean by itself (`rcmot_ipc::stale`): a
//! real child process opens a node with a publisher and is SIGKILLed; the tag file a kill
//! during a port's creation leaves (not yet finalised, so iceoryx2's listing skips it) is
//! added to its node directory, and the clean-up must leave nothing of the namespace behind.
//!
//! The child is this test binary again, running the ignored test `child_holds_a_node`.

use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::process::Child;
use std::time::Duration;

use common::{Cleanup, leftovers, spawn_child, wait_for_line};
use rcmot_ipc::{IpcNode, ValuePublisher, iceoryx_config};
use shm_types::{Calibration, ServiceSizing, service_names as names};

mod common;

const CHILD_ENV: &str = "RCMOT_STALE_TEST_CHILD_NS";

/// iceoryx2 lets one thread of a process clean dead nodes at a time (another one's attempt
/// fails at once), so the tests of this file run one after the other.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn node_dir(ns: &str) -> PathBuf {
    PathBuf::from(
        iceoryx_config(ns)
            .expect("config")
            .global
            .node_dir()
            .to_string(),
    )
}

fn unique_ns(tag: &str) -> String {
    format!("ipct-{tag}-{}", std::process::id())
}

/// Kills the child when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Not a test of its own: the child process of the tests below (runs only with [`CHILD_ENV`]).
#[test]
#[ignore = "the child process of the stale-node tests"]
fn child_holds_a_node() {
    let Ok(ns) = std::env::var(CHILD_ENV) else {
        return;
    };
    let node = IpcNode::new("stale_child", &ns).expect("child node");
    let _publisher: ValuePublisher<Calibration> =
        ValuePublisher::open(&node, names::CALIBRATION, &ServiceSizing::CALIBRATION)
            .expect("child publisher");
    println!("READY");
    // Bounded: the parent SIGKILLs it long before.
    std::thread::sleep(Duration::from_secs(60));
}

/// Starts the child in `ns`, waits (at most 20 s) until its node and publisher exist, SIGKILLs
/// it and returns the dead node's id (its directory name under the node directory).
fn dead_child(ns: &str) -> String {
    let (child, rx) = spawn_child("child_holds_a_node", CHILD_ENV, ns);
    let child = Killed(child);
    wait_for_line(&rx, "READY", None, Duration::from_secs(20))
        .unwrap_or_else(|e| panic!("the child did not open its node within 20 s: {e}"));
    drop(child); // SIGKILL and reap: no clean-up of its own
    let config = iceoryx_config(ns).expect("config");
    let node_dir = PathBuf::from(config.global.node_dir().to_string());
    let prefix = rcmot_ipc::file_prefix(ns);
    let ids: Vec<String> = std::fs::read_dir(&node_dir)
        .expect("node dir")
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let rest = name.strip_prefix(&prefix)?;
            let id = rest.strip_suffix(".node_monitor")?;
            Some(id.to_owned())
        })
        .collect();
    assert_eq!(ids.len(), 1, "one dead node expected, monitors: {ids:?}");
    ids[0].clone()
}

/// Adds the tag file a process killed while creating a port leaves: `<prefix><port id>.port_tag`
/// with iceoryx2's initial permission (owner read/write), in the dead node's directory.
fn add_unfinalised_port_tag(ns: &str, node_id: &str) -> PathBuf {
    let config = iceoryx_config(ns).expect("config");
    let dir = PathBuf::from(config.global.node_dir().to_string()).join(node_id);
    assert!(dir.is_dir(), "the dead node's directory {dir:?} exists");
    let tag = dir.join(format!(
        "{}{}.port_tag",
        rcmot_ipc::file_prefix(ns),
        123_456_789_012_345_678_901_234_567_u128
    ));
    std::fs::write(&tag, []).expect("writing the tag");
    std::fs::set_permissions(&tag, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    tag
}

#[test]
fn a_node_killed_while_creating_a_port_is_cleaned() {
    let _serial = serial();
    let ns = unique_ns("stale-tag");
    let _cleanup = Cleanup(ns.clone());
    let id = dead_child(&ns);
    let tag = add_unfinalised_port_tag(&ns, &id);
    {
        let cleaner = IpcNode::new("cleaner", &ns).expect("cleaner node");
        let r = rcmot_ipc::cleanup_dead_nodes(cleaner.node().config());
        assert_eq!(
            (r.cleaned, r.failed, r.unfinalised_tags),
            (1, 0, 1),
            "{r:?}"
        );
        assert!(!tag.exists());
        assert!(
            !node_dir(&ns).join(&id).exists(),
            "the dead node's directory is gone"
        );
    }
    let left = leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_dead_node_iceoryx2_half_cleaned_is_removed() {
    let _serial = serial();
    let ns = unique_ns("stale-orphan");
    let _cleanup = Cleanup(ns.clone());
    let id = dead_child(&ns);
    add_unfinalised_port_tag(&ns, &id);
    {
        let cleaner = IpcNode::new("cleaner", &ns).expect("cleaner node");
        // iceoryx2's own clean-up removes the node's details and then stops at the directory
        // that still holds the hidden tag (it may even count that as a success): the node's
        // monitor stays, without details.
        let _ = cleaner.node().try_cleanup_dead_nodes();
        let config = iceoryx_config(&ns).expect("config");
        let node_dir = PathBuf::from(config.global.node_dir().to_string());
        let prefix = rcmot_ipc::file_prefix(&ns);
        assert!(
            node_dir.join(format!("{prefix}{id}.node_monitor")).exists(),
            "iceoryx2 left the dead node's monitor"
        );
        assert!(
            !node_dir
                .join(&id)
                .join(format!("{prefix}node.details"))
                .exists(),
            "iceoryx2 removed the dead node's details"
        );
        // ... and every later attempt finds nothing to do and removes nothing.
        let _ = cleaner.node().try_cleanup_dead_nodes();
        assert!(node_dir.join(format!("{prefix}{id}.node_monitor")).exists());

        let r = rcmot_ipc::cleanup_dead_nodes(cleaner.node().config());
        assert_eq!((r.cleaned, r.failed, r.orphans), (1, 0, 1), "{r:?}");
        assert!(
            !node_dir.join(&id).exists(),
            "the dead node's directory is gone"
        );
        // Nothing of a dead node is left: a second pass finds none.
        assert_eq!(
            rcmot_ipc::cleanup_dead_nodes(cleaner.node().config()),
            rcmot_ipc::CleanupReport::default()
        );
    }
    let left = leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// The namespace's service static configs (`<root>/services/<prefix>…service`) and contents.
fn service_configs(ns: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let config = iceoryx_config(ns).expect("config");
    let dir = PathBuf::from(config.global.service_dir().to_string());
    let prefix = rcmot_ipc::file_prefix(ns);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.starts_with(&prefix) && name.ends_with(".service")
        })
        .map(|e| {
            (
                e.path(),
                std::fs::read(e.path()).expect("reading a service config"),
            )
        })
        .collect()
}

#[test]
fn a_service_whose_creator_was_killed_is_opened_again() {
    let _serial = serial();
    let ns = unique_ns("stale-service");
    let _cleanup = Cleanup(ns.clone());
    // The services a publisher opens, then closed: their static configs are gone.
    let configs = {
        let node = IpcNode::new("first", &ns).expect("node");
        let _p: ValuePublisher<Calibration> =
            ValuePublisher::open(&node, names::CALIBRATION, &ServiceSizing::CALIBRATION)
                .expect("publisher");
        service_configs(&ns)
    };
    assert!(!configs.is_empty());
    assert!(service_configs(&ns).is_empty());
    // What a creator killed before finalising them leaves: the complete content, still owner
    // read/write (iceoryx2 makes a finished static config read-only).
    for (path, content) in &configs {
        std::fs::write(path, content).expect("writing");
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    {
        let node = IpcNode::new("second", &ns).expect("node");
        let started = std::time::Instant::now();
        let p = ValuePublisher::<Calibration>::open(
            &node,
            names::CALIBRATION,
            &ServiceSizing::CALIBRATION,
        );
        assert!(
            p.is_ok(),
            "opening after a killed creator: {:?}",
            p.err().map(|e| e.to_string())
        );
        eprintln!(
            "opened {} hung service(s) in {:?}",
            configs.len(),
            started.elapsed()
        );
        // The new static configs are finalised ones.
        for (path, _) in service_configs(&ns) {
            let mode = std::fs::metadata(&path).expect("meta").permissions().mode();
            assert_eq!(mode & 0o200, 0, "{path:?} is finalised");
        }
    }
    let left = leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// Writes an unfinalised (0600) file.
fn write_unfinalised(path: &std::path::Path) {
    std::fs::write(path, b"half").expect("writing");
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
}

#[test]
fn live_creators_and_other_namespaces_are_left_alone() {
    let _serial = serial();
    let ns = unique_ns("stale-live");
    // A namespace whose file prefix starts with `ns`'s (`rcmot_<ns>_` + `b_…`).
    let other = format!("{ns}_b");
    let _cleanup = Cleanup(ns.clone());
    let _cleanup_other = Cleanup(other.clone());
    let config = iceoryx_config(&ns).expect("config");
    let services = PathBuf::from(config.global.service_dir().to_string());
    let prefix = rcmot_ipc::file_prefix(&ns);
    let hash = "0123456789abcdef0123456789abcdef01234567";
    {
        let holder = IpcNode::new("holder", &ns).expect("node");
        std::fs::create_dir_all(&services).expect("services dir");
        // A service `holder` is creating right now: its tag exists, the config is unfinished.
        let half = services.join(format!("{prefix}{hash}.service"));
        write_unfinalised(&half);
        let tag = node_dir(&ns)
            .join(holder.node().id().value().to_string())
            .join(format!("{prefix}{hash}.service_tag"));
        std::fs::write(&tag, b"").expect("tag");
        // Another namespace's unfinished config, and one of a name that is not a hash.
        let foreign = services.join(format!("{}{hash}.service", rcmot_ipc::file_prefix(&other)));
        write_unfinalised(&foreign);
        let odd = services.join(format!("{prefix}not-a-hash.service"));
        write_unfinalised(&odd);

        assert_eq!(rcmot_ipc::remove_stale_service_configs(&config, None), 0);
        assert!(half.exists() && foreign.exists() && odd.exists());
        // The caller's own tag does not protect a config (it is the one waiting on it).
        assert_eq!(
            rcmot_ipc::remove_stale_service_configs(&config, Some(holder.node().id().value())),
            1
        );
        assert!(!half.exists() && foreign.exists() && odd.exists());
        // Once no live node holds a tag, an unfinished config is stale.
        write_unfinalised(&half);
        std::fs::remove_file(&tag).expect("tag");
        assert_eq!(rcmot_ipc::remove_stale_service_configs(&config, None), 1);
        assert!(!half.exists() && foreign.exists() && odd.exists());
        std::fs::remove_file(&foreign).expect("foreign");
        std::fs::remove_file(&odd).expect("odd");
    }
    let left = leftovers(&ns);
    assert!(left.is_empty(), "left behind: {left:?}");
}
