//! Helpers for the supervisor and demo tests: locate the built binaries, write pipelines, run
//! `rcmot` with a bounded wait, check /dev/shm.
//!
//! The binaries are built by `cargo build [--release] --workspace --bins` (tools/test.sh does
//! it); they live next to the test executable's parent directory (`target/<profile>/`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `target/<profile>/`, the directory of the test executable's parent.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Path of a built binary; panics with the build command when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo build{} --workspace --bins` first (tools/test.sh does)",
        p.display(),
        if cfg!(debug_assertions) {
            ""
        } else {
            " --release"
        }
    );
    p
}

/// A namespace unique to this test process and `tag`.
pub fn namespace(tag: &str) -> String {
    format!("t{}-{tag}", std::process::id())
}

/// Files of `ns` in /dev/shm.
pub fn shm_left(ns: &str) -> Vec<String> {
    let prefix = format!("rcmot_{ns}_");
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Output of a finished `rcmot` run.
#[derive(Debug)]
pub struct Finished {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

/// `rcmot <args>` with stdout/stderr captured, killed after `limit` (the test then fails).
pub fn rcmot(args: &[&str], limit: Duration) -> Finished {
    let child = Command::new(bin("rcmot"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rcmot");
    wait_bounded(child, limit)
}

/// Waits for `child` at most `limit`; kills it and panics when it takes longer.
pub fn wait_bounded(mut child: Child, limit: Duration) -> Finished {
    let deadline = Instant::now() + limit;
    // Drain the pipes on threads so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take();
    let mut err = child.stderr.take();
    let t_out = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(o) = out.as_mut() {
            let _ = std::io::Read::read_to_string(o, &mut s);
        }
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(e) = err.as_mut() {
            let _ = std::io::Read::read_to_string(e, &mut s);
        }
        s
    });
    let status = loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let stderr = t_err.join().unwrap_or_default();
            panic!("rcmot did not finish within {limit:?}; stderr:\n{stderr}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Finished {
        status,
        stdout: t_out.join().unwrap_or_default(),
        stderr: t_err.join().unwrap_or_default(),
    }
}

/// Writes `text` as `name` into `dir` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write pipeline");
    p
}

/// Reads `run.json` of a run directory.
pub fn summary(run_dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(run_dir.join("run.json"))
        .unwrap_or_else(|e| panic!("{}/run.json: {e}", run_dir.display()));
    serde_json::from_str(&text).expect("run.json parses")
}

/// The process entry `name` of a run summary.
pub fn process<'a>(summary: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    summary["processes"]
        .as_array()
        .and_then(|a| a.iter().find(|p| p["name"] == name))
        .unwrap_or_else(|| panic!("no process {name} in {summary:#}"))
}

/// Rows of a tracks CSV as (frame, id, x, y).
pub fn tracks_csv(path: &Path) -> Vec<(u64, u64, String, f32, f32)> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.first()?.parse().ok()?,
                f.get(2)?.parse().ok()?,
                (*f.get(3)?).to_owned(),
                f.get(4)?.parse().ok()?,
                f.get(5)?.parse().ok()?,
            ))
        })
        .collect()
}
