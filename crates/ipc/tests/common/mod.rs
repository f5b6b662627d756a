//! Helpers of the tests that run a real child process: this test binary again, running one of
//! its own ignored tests, and the removal of a namespace's files after it.

#![allow(dead_code)] // each test file uses a part

use std::io::BufRead;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// Starts this test binary running only its ignored test `test`, with `env` set to `ns`;
/// returns the child and its stdout lines.
pub fn spawn_child(test: &str, env: &str, ns: &str) -> (Child, Receiver<String>) {
    let mut child = Command::new(std::env::current_exe().expect("current_exe"))
        .args(["--exact", test, "--ignored", "--nocapture"])
        .env(env, ns)
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawning the child");
    let stdout = child.stdout.take().expect("child stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    (child, rx)
}

/// Waits at most `limit` for a line containing `what`; a line containing `fail` first, the
/// end of the output or the time limit is an error.
pub fn wait_for_line(
    rx: &Receiver<String>,
    what: &str,
    fail: Option<&str>,
    limit: Duration,
) -> Result<(), String> {
    let deadline = Instant::now() + limit;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) if l.contains(what) => return Ok(()),
            Ok(l) if fail.is_some_and(|f| l.contains(f)) => return Err(l),
            Ok(_) => {}
            Err(e) => return Err(format!("no {what} within {limit:?}: {e}")),
        }
    }
}

/// The namespace's files left after its node-counter segment is removed.
///
/// Only once every process and node of `ns` is gone.
pub fn leftovers(ns: &str) -> Vec<PathBuf> {
    // SAFETY: the caller's contract: nothing uses the namespace any more.
    let _ = unsafe { rcmot_ipc::remove_namespace_segment(ns) };
    rcmot_ipc::namespace_leftovers(ns)
}

/// Removes every file of the namespace (files before their directories).
pub fn remove_all(ns: &str) {
    let mut left = leftovers(ns);
    left.sort_by_key(|p| std::cmp::Reverse(p.components().count()));
    for p in left {
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
    }
}

/// Removes the namespace's files when dropped (declared before the child and the nodes, so it
/// drops after them): a failing test leaves nothing behind either.
pub struct Cleanup(pub String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        remove_all(&self.0);
    }
}
