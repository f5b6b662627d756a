//! Shared helpers for integration tests that start the real rcmot process binaries.
//!
//! The process binaries belong to other packages, so `env!("CARGO_BIN_EXE_...")` does not see
//! them: build them first with `cargo build --workspace --bins` (same profile as the tests;
//! `tools/test.sh` / `.ci/run` do it), then [`bin`] finds `target/<profile>/rcmot-*` next to the
//! test executable. Every test gets its own iceoryx2 namespace ([`namespace`]) — service names
//! `rcmot/<ns>/…` and file prefix `rcmot_<ns>_` — so tests run in parallel and a leftover file
//! is attributable; [`Proc`] kills its child on drop; [`wait_until`] is the only way to wait
//! (bounded, never a bare sleep-and-hope); [`assert_no_leftovers`] checks /dev/shm and the
//! iceoryx2 root dir after shutdown; [`CleanupOnDrop`] removes the namespace's files even when
//! the test panics before that check.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `target/<profile>/`: the parent of the test executable's `deps/` directory.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Path of the built binary `name`; panics with the build command when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo build{} --workspace --bins` first",
        p.display(),
        if cfg!(debug_assertions) {
            ""
        } else {
            " --release"
        }
    );
    p
}

/// A namespace unique to this test process and `tag` (valid for `rcmot_ipc::validate_namespace`).
pub fn namespace(tag: &str) -> String {
    format!("t{}-{tag}", std::process::id())
}

/// Repository root (where `configs/` lives).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A child process that is killed (SIGKILL) and reaped when dropped.
#[derive(Debug)]
pub struct Proc {
    pub name: String,
    child: Option<Child>,
}

impl Proc {
    /// Starts `bin(name)` with `args`, `--namespace ns`; stdout is discarded, stderr inherited
    /// (visible with `--nocapture`).
    pub fn spawn(name: &str, ns: &str, args: &[&str]) -> Proc {
        let child = Command::new(bin(name))
            .args(args)
            .args(["--namespace", ns])
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        Proc {
            name: name.to_owned(),
            child: Some(child),
        }
    }

    /// OS pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, |c| c.id())
    }

    /// Exit status if it has exited.
    pub fn try_exit(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Sends `sig` (e.g. `libc::SIGINT`).
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) with a pid we spawned and still own (not yet reaped).
        unsafe {
            libc::kill(self.pid() as i32, sig);
        }
    }

    /// Sends SIGINT and waits up to `limit` for a clean exit; panics on timeout or failure.
    pub fn interrupt_and_wait(&mut self, limit: Duration) -> ExitStatus {
        self.signal(libc::SIGINT);
        self.wait(limit)
    }

    /// Waits up to `limit` for the child to exit; kills it and panics on timeout.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = self.try_exit() {
                self.child = None;
                return s;
            }
            if Instant::now() >= deadline {
                if let Some(mut c) = self.child.take() {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                panic!("{} did not exit within {limit:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Polls `cond` every 5 ms until it returns `Some`, at most `limit`; panics with `what`.
pub fn wait_until<T>(limit: Duration, what: &str, mut cond: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = cond() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {limit:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Removes the namespace's persistent iceoryx2 node-counter segment (after every process of it
/// exited) and asserts that nothing with the namespace's prefix is left in /dev/shm or the
/// iceoryx2 root directory.
pub fn assert_no_leftovers(ns: &str) {
    // SAFETY: the caller guarantees that every process of `ns` has exited.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(ns) };
    let left = rcmot_ipc::namespace_leftovers(ns);
    assert!(left.is_empty(), "left behind by namespace {ns}: {left:?}");
}

/// Removes every file of a test's namespace when dropped during a panic, so that a failing test
/// leaves nothing in /dev/shm or the iceoryx2 root directory (the global node-counter segment
/// `rcmot_<ns>_…global_mgmt` survives the last node on purpose, and killed children leave their
/// node and service files). Without a panic it removes only that segment; the test's own
/// [`assert_no_leftovers`] checks the rest.
///
/// Create it right after the namespace, before any node or [`Proc`] of it: locals drop in
/// reverse order, so every process is killed and reaped and every node closed before it runs.
/// ```ignore
/// let ns = namespace("pipefft");
/// let _cleanup = CleanupOnDrop::new(&ns);
/// ```
#[derive(Debug)]
pub struct CleanupOnDrop {
    ns: String,
}

impl CleanupOnDrop {
    pub fn new(ns: &str) -> Self {
        CleanupOnDrop { ns: ns.to_owned() }
    }
}

impl Drop for CleanupOnDrop {
    fn drop(&mut self) {
        // SAFETY: declared before every node and child process of the namespace (see above),
        // so all of them are closed or killed and reaped by now.
        let _ = unsafe { rcmot_ipc::remove_namespace_segment(&self.ns) };
        if !std::thread::panicking() {
            return;
        }
        let left = rcmot_ipc::namespace_leftovers(&self.ns);
        for p in &left {
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(p)
            } else {
                std::fs::remove_file(p)
            };
        }
        if !left.is_empty() {
            eprintln!(
                "test panicked: removed {} file(s) of namespace {}",
                left.len(),
                self.ns
            );
        }
    }
}
