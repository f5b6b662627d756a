//! Helpers of the fleet tests: free loopback ports, config files for the router, bridges and
//! fleet, processes whose stderr goes to a file the test can read, and rig pipelines.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::bin;

/// Newest modification time of the `.rs` files under `dir` (recursively).
fn newest_source(dir: &Path) -> Option<(std::time::SystemTime, PathBuf)> {
    let mut newest: Option<(std::time::SystemTime, PathBuf)> = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let p = e.path();
        let found = if p.is_dir() {
            newest_source(&p)
        } else if p.extension().is_some_and(|x| x == "rs") {
            e.metadata().ok()?.modified().ok().map(|t| (t, p))
        } else {
            None
        };
        if let Some(f) = found
            && newest.as_ref().is_none_or(|n| f.0 > n.0)
        {
            newest = Some(f);
        }
    }
    newest
}

/// `bin(binary)`, refusing a zenoh binary older than its own sources: `cargo test` does not
/// rebuild another package's binaries, so a test run after an edit would otherwise measure the
/// previous build (it happened: docs/fleet.md, "Known limits").
pub fn fresh_bin(binary: &str) -> PathBuf {
    let p = bin(binary);
    let dirs: &[&str] = match binary {
        "rcmot-bridge" => &["processes/bridge/src", "crates/net/src"],
        "rcmot-fleet" => &["processes/fleet/src", "crates/net/src"],
        _ => &[],
    };
    let built = std::fs::metadata(&p).and_then(|m| m.modified()).ok();
    for d in dirs {
        let root = crate::common::repo_root().join(d);
        if let (Some(built), Some((src, file))) = (built, newest_source(&root)) {
            assert!(
                built >= src,
                "{} is older than {}: rebuild it with `cargo build --release --workspace --bins \
                 --features rcmot-camera-ingest/gstreamer,rcmot-workspace/zenoh`",
                p.display(),
                file.display()
            );
        }
    }
    p
}

/// A TCP port on 127.0.0.1 that was free a moment ago (bound, read, released).
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
    l.local_addr().expect("local addr").port()
}

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write config");
    p
}

/// A child process with stderr in a file; SIGKILLed and reaped on drop.
#[derive(Debug)]
pub struct Logged {
    pub name: String,
    pub log: PathBuf,
    child: Option<Child>,
}

impl Logged {
    /// Starts `bin(binary)` with `args`; stderr → `dir/<name>.log` (appended, so a restart keeps
    /// the earlier lines).
    pub fn spawn(dir: &Path, name: &str, binary: &str, args: &[&str]) -> Logged {
        let log = dir.join(format!("{name}.log"));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .expect("log file");
        let child = Command::new(fresh_bin(binary))
            .args(args)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "info,zenoh=warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {binary}: {e}"));
        Logged {
            name: name.to_owned(),
            log,
            child: Some(child),
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().map_or(0, |c| c.id() as i32)
    }

    /// The log so far, ANSI colours stripped.
    pub fn log_text(&self) -> String {
        let raw = std::fs::read_to_string(&self.log).unwrap_or_default();
        strip_ansi(&raw)
    }

    /// Exited already?
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGINT, then wait up to `limit` for the exit; SIGKILL and panic on timeout.
    pub fn stop(&mut self, limit: Duration) -> std::process::ExitStatus {
        if let Some(c) = &self.child {
            // SAFETY: kill(2) on a child we own and have not reaped.
            unsafe {
                libc::kill(c.id() as i32, libc::SIGINT);
            }
        }
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = self.exited() {
                self.child = None;
                return s;
            }
            if Instant::now() > deadline {
                self.kill();
                panic!(
                    "{} did not stop within {limit:?}; log:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Logged {
    fn drop(&mut self) {
        self.kill();
    }
}

pub fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars().peekable();
    while let Some(c) = it.next() {
        if c == '\u{1b}' {
            for d in it.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// `[zenoh]` of a plain-TCP client of the router on `port`.
pub fn client_zenoh(port: u16) -> String {
    format!(
        "[zenoh]\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\nconnect_timeout_ms = 10000\nreconnect_max_ms = 300\n"
    )
}

/// A router config on `port`.
pub fn router_config(dir: &Path, name: &str, port: u16) -> PathBuf {
    write(
        dir,
        name,
        &format!(
            "[bridge]\ndirection = \"router\"\n[zenoh]\nmode = \"router\"\nlisten = [\"tcp/127.0.0.1:{port}\"]\n"
        ),
    )
}

/// An export bridge config for `rig`.
pub fn export_config(dir: &Path, site: &str, rig: &str, port: u16, extra: &str) -> PathBuf {
    write(
        dir,
        &format!("export-{rig}.toml"),
        &format!(
            "[bridge]\ndirection = \"export\"\nsite = \"{site}\"\nrig = \"{rig}\"\nchannels = [\"tracks/fusion\", \"health\"]\nhealth_period_ms = 500\n{extra}\n{}",
            client_zenoh(port)
        ),
    )
}

/// An import bridge config for `rig`.
pub fn import_config(dir: &Path, site: &str, rig: &str, port: u16) -> PathBuf {
    write(
        dir,
        &format!("import-{rig}.toml"),
        &format!(
            "[bridge]\ndirection = \"import\"\nsite = \"{site}\"\nrig = \"{rig}\"\nchannels = [\"tracks/fusion\"]\n{}",
            client_zenoh(port)
        ),
    )
}

/// A fleet config: rigs as `(name, x, y, yaw)`.
pub fn fleet_config(dir: &Path, site: &str, port: u16, rigs: &[(&str, f64, f64, f64)]) -> PathBuf {
    let mut t = format!(
        "status_file = \"{}\"\n[fleet]\nsite = \"{site}\"\n",
        dir.join("fleet-status.json").display()
    );
    for (n, x, y, yaw) in rigs {
        t.push_str(&format!(
            "[[rigs]]\nname = \"{n}\"\nx_m = {x}\ny_m = {y}\nyaw_deg = {yaw}\n"
        ));
    }
    t.push_str(&client_zenoh(port));
    write(dir, "fleet.toml", &t)
}

/// Reads the fleet's status file (None until it exists and parses).
pub fn fleet_status(dir: &Path) -> Option<serde_json::Value> {
    let t = std::fs::read_to_string(dir.join("fleet-status.json")).ok()?;
    serde_json::from_str(&t).ok()
}

/// The rigs' radar detector config: the shipped `configs/radar_detect_tdm.toml`, or
/// `FLEET_DETECT_CFG=<detector TOML>` (e.g. `[tdm] refine = false`, to measure against).
pub fn detect_args() -> Vec<String> {
    let p = std::env::var("FLEET_DETECT_CFG").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/configs/radar_detect_tdm.toml").to_string()
    });
    vec!["--config".to_string(), p]
}

/// The rigs' tracker config: built-in defaults, or `FLEET_TRACK_CFG=<TrackConfig TOML>` (to
/// measure a tracker change against).
pub fn track_args() -> Vec<String> {
    std::env::var("FLEET_TRACK_CFG")
        .map(|p| vec!["--config".to_string(), p])
        .unwrap_or_default()
}

/// The processes of one rig's pipeline on a recording (configs/recording.toml's set), started
/// directly with a shared scenario epoch so that every rig's frame k is at the same instant.
pub fn rig_pipeline(dir: &Path, rig: &str, ns: &str, rec: &Path, epoch_ns: u64) -> Vec<Logged> {
    let epoch = epoch_ns.to_string();
    let adc = rec.join("adc.bin").display().to_string();
    let cfg = rec.join("radar.cfg").display().to_string();
    let csv = rec.join("camera.csv").display().to_string();
    let state = dir.join(format!("calib-{rig}.json")).display().to_string();
    let det_args = detect_args();
    let track_args = track_args();
    let spec: Vec<(&str, Vec<&str>)> = vec![
        (
            "rcmot-track",
            track_args.iter().map(String::as_str).collect(),
        ),
        ("rcmot-calibrate", vec!["--state-file", &state]),
        // The site's cars drive faster than the default profile's v_max: the detector's TDM
        // refinement (docs/detection.md) de-aliases them and puts them at their azimuth.
        (
            "rcmot-radar-detect",
            det_args.iter().map(String::as_str).collect(),
        ),
        ("rcmot-radar-fft", vec!["--cfg", &cfg]),
        (
            "rcmot-camera-detect",
            vec![
                "--source",
                "csv",
                "--csv",
                &csv,
                "--pace",
                "realtime",
                "--sim-epoch-ns",
                &epoch,
            ],
        ),
        (
            "rcmot-radar-ingest",
            vec![
                "--source",
                "file",
                "--adc",
                &adc,
                "--cfg",
                &cfg,
                "--pace",
                "realtime",
                "--sim-epoch-ns",
                &epoch,
            ],
        ),
    ];
    spec.into_iter()
        .map(|(binary, mut args)| {
            args.extend(["--namespace", ns]);
            let name = format!("{rig}-{}", binary.trim_start_matches("rcmot-"));
            Logged::spawn(dir, &name, binary, &args)
        })
        .collect()
}
