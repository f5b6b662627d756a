//! Local security of a run (issue 14, Deliver 6): what rcmot creates in /dev/shm, in its
//! iceoryx2 root directory and in the run directory is private to the user; another local user
//! (`nobody`, via `setpriv`) can neither read the run's shared memory, nor publish into it, nor
//! stop it from starting by creating its predictable files first. Needs root and `setpriv`;
//! skipped with a printed reason otherwise.

mod supervisor_support;

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use supervisor_support as s;

const NOBODY: u32 = 65534;
const LIMIT: Duration = Duration::from_secs(60);

fn setpriv() -> Option<PathBuf> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: needs root to switch to an unprivileged user");
        return None;
    }
    let found = ["/usr/bin/setpriv", "/bin/setpriv"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    if found.is_none() {
        eprintln!("skipped: setpriv (util-linux) is not installed");
    }
    found
}

/// `cmd` as uid/gid 65534 with no supplementary groups; (success, stdout + stderr).
fn as_nobody(setpriv: &Path, cmd: &[&str], env: &[(&str, &str)]) -> (bool, String) {
    let mut c = Command::new(setpriv);
    c.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .args(cmd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let r = s::wait_bounded(c.spawn().expect("setpriv"), LIMIT);
    (r.status.success(), format!("{}{}", r.stdout, r.stderr))
}

/// Name of the namespace's node-counter file in /dev/shm, found by creating (and removing) a
/// node of the namespace in this process.
fn node_counter_name(ns: &str) -> String {
    let before: Vec<String> = s::shm_left(ns);
    assert!(before.is_empty(), "{before:?}");
    let node = rcmot_ipc::IpcNode::new("probe", ns).expect("probe node");
    let name = s::shm_left(ns)
        .into_iter()
        .find(|n| n.ends_with(".global_mgmt"))
        .expect("node counter file");
    drop(node);
    // SAFETY: only this test uses the fresh namespace and its only node is closed.
    unsafe { rcmot_ipc::remove_namespace_segment(ns) }.expect("remove counter");
    name
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p)
        .map(|m| m.mode() & 0o777)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn another_user_can_neither_read_nor_publish_nor_block_the_run() {
    let Some(setpriv) = setpriv() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("sec");
    let out = dir.path().join("run");
    // The hostile user creates the node counter of the namespace first (an empty file: every
    // node creation of the run would fail on it).
    let counter = format!("/dev/shm/{}", node_counter_name(&ns));
    let (ok, log) = as_nobody(&setpriv, &["/bin/sh", "-c", &format!(": > {counter}")], &[]);
    assert!(ok, "nobody could not create {counter}: {log}");
    assert_eq!(std::fs::metadata(&counter).unwrap().uid(), NOBODY);

    let p = s::write(
        dir.path(),
        "p.toml",
        &format!(
            "[run]\nnamespace = \"{ns}\"\noutput_dir = \"{}\"\nsim_start_delay_ms = 100\n\
             status_period_ms = 300\nshutdown_grace_ms = 2000\n\
             [[process]]\nname = \"producer\"\nbinary = \"rcmot-misbehave\"\n\
             args = [\"--name\", \"producer\", \"--tracks-hz\", \"30\"]\n",
            out.display()
        ),
    );
    let root_dir = rcmot_ipc::ipc_root_dir();
    let misbehave = s::bin("rcmot-misbehave");
    let mut checked = Vec::new();
    let r = s::run_with(&p, &[], |_| {
        s::wait_rows(&out.join("tracks_fusion.csv"), 10, LIMIT);
        // Every file of the run in /dev/shm is 0600 and owned by the run's user.
        for name in s::shm_left(&ns) {
            let path = PathBuf::from("/dev/shm").join(&name);
            let Ok(meta) = std::fs::symlink_metadata(&path) else {
                continue;
            };
            assert_eq!(meta.uid(), 0, "{name}");
            assert_eq!(
                meta.mode() & 0o777,
                0o600,
                "{name} is {:o}",
                meta.mode() & 0o777
            );
            // Nobody can read any of them.
            let (ok, log) = as_nobody(&setpriv, &["/bin/cat", path.to_str().unwrap()], &[]);
            assert!(!ok, "nobody read {name}: {log}");
            checked.push(name);
        }
        // The iceoryx2 root directory is private.
        assert_eq!(mode(&root_dir), 0o700, "{}", root_dir.display());
        assert_eq!(std::fs::metadata(&root_dir).unwrap().uid(), 0);
        let (ok, log) = as_nobody(&setpriv, &["/bin/ls", root_dir.to_str().unwrap()], &[]);
        assert!(!ok, "nobody listed {}: {log}", root_dir.display());
        // Nobody cannot publish into the run: with the run's root directory it is refused, with
        // its own it lives in a separate world (its ids 7001/7002 never reach the run).
        let intruder = [
            misbehave.to_str().unwrap(),
            "--name",
            "intruder",
            "--tracks-hz",
            "30",
            "--ids-from-generation",
            "--mode",
            "exit",
            "--exit-code",
            "0",
            "--after-ms",
            "1500",
        ];
        let env = [
            ("RCMOT_NAMESPACE", ns.as_str()),
            ("RCMOT_START_GENERATION", "7"),
            ("RCMOT_IPC_ROOT", root_dir.to_str().unwrap()),
        ];
        let (ok, log) = as_nobody(&setpriv, &intruder, &env);
        assert!(!ok, "nobody joined the run's root directory: {log}");
        assert!(log.contains("belongs to uid 0"), "{log}");
        let (_, _) = as_nobody(&setpriv, &intruder, &env[..2]);
        std::thread::sleep(Duration::from_millis(500));
    });
    assert!(
        r.status.success(),
        "the pre-created counter did not block: {}",
        r.stderr
    );
    assert!(!checked.is_empty());
    assert!(
        checked.iter().any(|n| n.ends_with(".global_mgmt")),
        "{checked:?}"
    );
    let ids: std::collections::BTreeSet<u64> = s::tracks_csv(&out.join("tracks_fusion.csv"))
        .iter()
        .map(|r| r.1)
        .collect();
    assert_eq!(
        ids.into_iter().collect::<Vec<_>>(),
        vec![1, 2],
        "no intruder tracks"
    );
    // The run directory and its files are private.
    assert_eq!(mode(&out), 0o700);
    assert_eq!(mode(&out.join("logs")), 0o700);
    for f in [
        "tracks_fusion.csv",
        "latency.txt",
        "run.json",
        "logs/producer.log",
    ] {
        assert_eq!(mode(&out.join(f)), 0o600, "{f}");
    }
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    let nobody_root = std::env::temp_dir().join(format!("rcmot-{NOBODY}"));
    let _ = std::fs::remove_dir_all(nobody_root.join("nodes"));
    for name in s::shm_left(&ns) {
        let _ = std::fs::remove_file(PathBuf::from("/dev/shm").join(name));
    }
}

#[test]
fn an_iceoryx2_root_directory_created_by_another_user_is_refused_with_a_clear_error() {
    let Some(setpriv) = setpriv() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("sec-root");
    let out = dir.path().join("run");
    let squat = std::env::temp_dir().join(format!("rcmot-squat-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&squat);
    let (ok, log) = as_nobody(
        &setpriv,
        &["/bin/mkdir", "-m", "0777", squat.to_str().unwrap()],
        &[],
    );
    assert!(ok, "{log}");
    let p = s::write(
        dir.path(),
        "p.toml",
        &format!(
            "[run]\nduration_s = 1\nnamespace = \"{ns}\"\noutput_dir = \"{}\"\n\
             sim_start_delay_ms = 100\n[[process]]\nname = \"a\"\nbinary = \"rcmot-misbehave\"\n",
            out.display()
        ),
    );
    let r = s::wait_bounded(
        Command::new(s::bin("rcmot"))
            .args(["run", p.to_str().unwrap(), "--status", "off"])
            .env("RCMOT_IPC_ROOT", &squat)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        LIMIT,
    );
    let _ = std::fs::remove_dir_all(&squat);
    assert!(!r.status.success(), "a foreign root directory was accepted");
    assert!(
        r.stderr.contains(squat.to_str().unwrap()) && r.stderr.contains("belongs to uid 65534"),
        "{}",
        r.stderr
    );
    assert!(!out.join("logs/a.log").exists(), "nothing started");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}
