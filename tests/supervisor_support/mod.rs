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

/// A scratch directory for one run: (the directory, a namespace unique to `tag`, `dir/run` for
/// the run's output).
pub fn scratch(tag: &str) -> (tempfile::TempDir, String, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    (dir, namespace(tag), out)
}

/// A pipeline of `processes` (`[[process]]` tables) with namespace `ns`, output `out` and
/// `status_period_ms = 500`: each `[run]` key of `defaults` unless `extra_run` sets it, then
/// `extra_run`.
pub fn pipeline(
    ns: &str,
    out: &Path,
    defaults: &[(&str, &str)],
    extra_run: &str,
    processes: &str,
) -> String {
    let mut run = String::new();
    for (key, value) in defaults {
        if !extra_run.contains(key) {
            run.push_str(&format!("{key} = {value}\n"));
        }
    }
    format!(
        "[run]\n{run}namespace = \"{ns}\"\noutput_dir = \"{}\"\nstatus_period_ms = 500\n{extra_run}\n{processes}",
        out.display()
    )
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

/// The repository root (the root package's manifest directory).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Writes a variant of `configs/sim-boxes.toml` (the demo pipeline with the box-simulator
/// camera: no pixels, no ONNX Runtime) into `dir`: namespace `ns`, output `dir/run`, absolute
/// radar profile path, `duration_s`, then `edit` on the TOML tree.
pub fn demo_pipeline(
    dir: &Path,
    ns: &str,
    duration_s: f64,
    edit: impl FnOnce(&mut toml::Table),
) -> PathBuf {
    pipeline_variant("configs/sim-boxes.toml", dir, ns, duration_s, edit)
}

/// Writes a variant of `configs/demo.toml` (the default demo: camera frames rendered by
/// `camera_ingest`, detected on pixels with the shipped model; needs ONNX Runtime) into `dir`,
/// as [`demo_pipeline`] does; `{config_dir}` paths (the model) point into the repository.
pub fn pixel_demo_pipeline(
    dir: &Path,
    ns: &str,
    duration_s: f64,
    edit: impl FnOnce(&mut toml::Table),
) -> PathBuf {
    pipeline_variant("configs/demo.toml", dir, ns, duration_s, edit)
}

fn pipeline_variant(
    file: &str,
    dir: &Path,
    ns: &str,
    duration_s: f64,
    edit: impl FnOnce(&mut toml::Table),
) -> PathBuf {
    let configs = repo().join("configs").display().to_string();
    let text = std::fs::read_to_string(repo().join(file))
        .unwrap_or_else(|e| panic!("{file}: {e}"))
        .replace("{config_dir}", &configs);
    let mut t: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{file}: {e}"));
    {
        let run = t
            .get_mut("run")
            .and_then(toml::Value::as_table_mut)
            .expect("[run]");
        run.insert("namespace".into(), ns.into());
        run.insert(
            "output_dir".into(),
            dir.join("run").display().to_string().into(),
        );
        run.insert(
            "radar_cfg".into(),
            repo()
                .join("configs/radar/awr1843_rad256.cfg")
                .display()
                .to_string()
                .into(),
        );
        run.insert("duration_s".into(), duration_s.into());
    }
    edit(&mut t);
    write(
        dir,
        "pipeline.toml",
        &toml::to_string(&t).expect("serialise"),
    )
}

/// The `[[process]]` table called `name` of a pipeline tree.
pub fn process_table<'a>(t: &'a mut toml::Table, name: &str) -> &'a mut toml::Table {
    t.get_mut("process")
        .and_then(toml::Value::as_array_mut)
        .and_then(|a| {
            a.iter_mut()
                .filter_map(toml::Value::as_table_mut)
                .find(|p| p.get("name").and_then(toml::Value::as_str) == Some(name))
        })
        .unwrap_or_else(|| panic!("no process {name}"))
}

/// Pids of running processes whose command line contains `binary` and `--namespace ns`.
pub fn pids_of(binary: &str, ns: &str) -> Vec<i32> {
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    rd.filter_map(Result::ok)
        .filter_map(|e| e.file_name().to_string_lossy().parse::<i32>().ok())
        .filter(|pid| {
            let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
                return false;
            };
            let args: Vec<String> = cmd
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            args.first().is_some_and(|a| a.ends_with(binary))
                && args.windows(2).any(|w| w[0] == "--namespace" && w[1] == ns)
        })
        .collect()
}

/// Sends `sig` to `pid`.
pub fn kill(pid: i32, sig: i32) {
    // SAFETY: plain syscall; the pid is a process of this test run.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// Runs `rcmot run <pipeline> --duration-s 0`, calls `during(rcmot_pid)` once tracks flow, then
/// SIGINTs it and waits (bounded). `during` runs the fault injection.
pub fn run_with(pipeline: &Path, extra: &[&str], during: impl FnOnce(u32)) -> Finished {
    let mut args = vec![
        "run".to_owned(),
        pipeline.display().to_string(),
        "--duration-s".into(),
        "0".into(),
        "--status".into(),
        "plain".into(),
    ];
    args.extend(extra.iter().map(|s| (*s).to_owned()));
    let child = Command::new(bin("rcmot"))
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rcmot");
    let pid = child.id();
    during(pid);
    kill(pid as i32, libc::SIGINT);
    wait_bounded(child, Duration::from_secs(60))
}

/// Waits until `path` holds at least `rows` data rows (bounded by `limit`); returns the count.
pub fn wait_rows(path: &Path, rows: usize, limit: Duration) -> usize {
    let t0 = Instant::now();
    loop {
        let n = std::fs::read_to_string(path)
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0);
        if n >= rows || t0.elapsed() > limit {
            return n;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
