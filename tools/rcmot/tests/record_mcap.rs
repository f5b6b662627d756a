//! MCAP recordings end to end (issue 18): the supervisor's `[record]` records a simulated run
//! through `rcmot-recorder`; `rcmot play` republishes it byte for byte; an independent reader
//! (Python `mcap`) agrees on channels, schemas, counts and times; `rcmot export-mcap` +
//! `rcmot replay <file.mcap>` equals `rcmot replay <dir>`; truncated, corrupt and
//! other-version files are refused naming file, offset and versions. Every test has its own
//! namespace and directory; every wait is bounded.

use rcmot_ipc::{IpcNode, ValueSubscriber};
use rcmot_mcap::channels::value_bytes;
use rcmot_mcap::{RcmotChannel, Recording};
use shm_types::{ServiceSizing, Tracks};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Small helpers (this test lives in the `rcmot` package so it builds on what `rcmot` already
/// needs; the root package's `tests/supervisor_support` does the same for the demo tests).
mod s {
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, ExitStatus, Stdio};
    use std::time::{Duration, Instant};

    /// `target/<profile>/`.
    pub fn bin(name: &str) -> PathBuf {
        let exe = std::env::current_exe().expect("current_exe");
        let p = exe
            .parent()
            .and_then(Path::parent)
            .expect("profile dir")
            .join(name);
        assert!(
            p.exists(),
            "{} is not built: cargo build --release --workspace --bins",
            p.display()
        );
        p
    }

    /// The repository root.
    pub fn repo() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    /// A namespace unique to this test process and `tag`.
    pub fn namespace(tag: &str) -> String {
        format!("t{}-{tag}", std::process::id())
    }

    #[derive(Debug)]
    pub struct Finished {
        pub status: ExitStatus,
        pub stdout: String,
        pub stderr: String,
    }

    /// Waits for `child` at most `limit` (then kills it: the test fails on its status).
    pub fn wait_bounded(mut child: Child, limit: Duration) -> Finished {
        let t0 = Instant::now();
        while child.try_wait().expect("try_wait").is_none() {
            if t0.elapsed() > limit {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = child.wait_with_output().expect("output");
        Finished {
            status: out.status,
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// `rcmot <args>`, bounded.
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

    /// `run.json` of a run directory.
    pub fn summary(run: &Path) -> serde_json::Value {
        let text = std::fs::read_to_string(run.join("run.json")).expect("run.json");
        serde_json::from_str(&text).expect("run.json parses")
    }

    /// The process `name` of a run summary.
    pub fn process<'a>(sum: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
        sum["processes"]
            .as_array()
            .and_then(|a| a.iter().find(|p| p["name"] == name))
            .unwrap_or_else(|| panic!("no process {name} in run.json"))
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

    /// Removes the namespace's iceoryx2 node counter (`rcmot_<ns>_…global_mgmt`, kept by
    /// iceoryx2 after the last node closes) when dropped. Declare it before every node and
    /// child of the namespace, so that they are closed and reaped first.
    pub struct Cleanup(pub String);

    impl Drop for Cleanup {
        fn drop(&mut self) {
            // SAFETY: declared before the namespace's nodes and processes (see above).
            let _ = unsafe { rcmot_ipc::remove_namespace_segment(&self.0) };
        }
    }

    /// `configs/sim-boxes.toml` (the demo pipeline with the box-simulator camera) for namespace
    /// `ns`, output `dir/run`, `seconds`, plus `extra` TOML.
    pub fn demo_pipeline(dir: &Path, ns: &str, seconds: f64, extra: &str) -> PathBuf {
        let text =
            std::fs::read_to_string(repo().join("configs/sim-boxes.toml")).expect("sim-boxes.toml");
        let mut t: toml_edit_free::Table = toml_edit_free::parse(&text);
        t.set("run", "namespace", &format!("{ns:?}"));
        t.set(
            "run",
            "output_dir",
            &format!("{:?}", dir.join("run").display().to_string()),
        );
        t.set(
            "run",
            "radar_cfg",
            &format!(
                "{:?}",
                repo()
                    .join("configs/radar/awr1843_rad256.cfg")
                    .display()
                    .to_string()
            ),
        );
        t.set("run", "duration_s", &format!("{seconds}"));
        let p = dir.join("pipeline.toml");
        std::fs::write(&p, format!("{}\n{extra}\n", t.text)).expect("write pipeline");
        p
    }

    /// Line-level edits of `key = value` in a `[section]` of a TOML text (the demo file's
    /// `[run]` keys are unique lines).
    pub mod toml_edit_free {
        pub struct Table {
            pub text: String,
        }
        pub fn parse(text: &str) -> Table {
            Table {
                text: text.to_string(),
            }
        }
        impl Table {
            pub fn set(&mut self, section: &str, key: &str, value: &str) {
                let mut out = Vec::new();
                let mut current = String::new();
                let mut done = false;
                for line in self.text.lines() {
                    let l = line.trim_start();
                    if l.starts_with('[') {
                        current = l.trim_matches(|c| c == '[' || c == ']').to_string();
                    }
                    let is_key = l.split('=').next().map(str::trim) == Some(key);
                    if current == section && is_key && !done {
                        out.push(format!("{key} = {value}"));
                        done = true;
                    } else {
                        out.push(line.to_string());
                    }
                }
                assert!(done, "[{section}] {key} not in the demo pipeline");
                self.text = out.join("\n");
            }
        }
    }
}

/// A simulated supervised run of `seconds` with `[record]` on; returns the run directory.
fn recorded_run(dir: &Path, ns: &str, seconds: f64, record: &str) -> PathBuf {
    let p = s::demo_pipeline(dir, ns, seconds, &format!("[record]\n{record}"));
    let r = s::rcmot(
        &["run", &p.display().to_string(), "--status", "plain"],
        Duration::from_secs(seconds as u64 + 90),
    );
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    dir.join("run")
}

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("RCMOT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| s::repo().join(".venv/bin/python"));
    p.exists().then_some(p)
}

#[test]
fn supervised_run_is_recorded_played_back_exactly_and_read_back_by_python() {
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("rec");
    let run = recorded_run(
        dir.path(),
        &ns,
        6.0,
        "enabled = true\nchannels = [\"adc\", \"radar_detections\", \"camera_detections\", \
         \"calibration\", \"tracks/fusion\", \"tracks/radar\", \"telemetry\", \"ra_power\"]\n",
    );
    let path = run.join("recording.mcap");
    let rec = Recording::open(&path).unwrap_or_else(|e| panic!("{e}"));

    // The recorder ran as a process of the run and reported its drops.
    let sum = s::summary(&run);
    let p = s::process(&sum, "recorder");
    assert_eq!(p["state"], "stopped", "{p:#}");
    // Every sample it received is in the file or counted as dropped (drops are possible on a
    // loaded machine; they are reported, never silent).
    let md = &rec.metadata()["rcmot.recorder"];
    for ch in [RcmotChannel::TracksFusion, RcmotChannel::Adc] {
        let line = &md[ch.service()];
        let field = |k: &str| -> u64 {
            line.split_whitespace()
                .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{k} in {line:?}"))
        };
        assert_eq!(
            field("received"),
            field("written") + field("dropped"),
            "{line}"
        );
        assert_eq!(
            field("written"),
            rec.messages_of(ch).count() as u64,
            "{line}"
        );
    }
    assert_eq!(
        p["accounting"]["dropped_overflow"].as_u64().unwrap_or(0),
        md.values()
            .filter_map(|v| v
                .split_whitespace()
                .find_map(|kv| kv.strip_prefix("dropped=")))
            .map(|v| v.parse::<u64>().unwrap())
            .sum::<u64>(),
        "{p:#}"
    );

    // Channels, schemas, counts.
    for ch in [
        RcmotChannel::Adc,
        RcmotChannel::RadarDetections,
        RcmotChannel::CameraDetections,
        RcmotChannel::TracksFusion,
        RcmotChannel::Telemetry,
        RcmotChannel::RaPower,
    ] {
        let n = rec.messages_of(ch).count();
        assert!(n > 10, "{}: {n} messages", ch.service());
    }
    let radar = rec.messages_of(RcmotChannel::RadarDetections).count();
    let fused = rec.messages_of(RcmotChannel::TracksFusion).count();
    assert!(
        fused + 5 >= radar && fused > 30,
        "{fused} fused lists for {radar} radar frames"
    );
    let topics: Vec<&str> = rec.channels().values().map(|c| c.topic.as_str()).collect();
    for t in [
        "/foxglove/tracks/fusion",
        "/foxglove/radar/ra_heatmap",
        "/foxglove/radar/detections",
    ] {
        assert!(topics.contains(&t), "{topics:?}");
    }

    // Independent read-back.
    if let Some(py) = python() {
        let out = Command::new(py)
            .arg(s::repo().join("tests/record_mcap_readback.py"))
            .arg(&path)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        if String::from_utf8_lossy(&out.stderr).contains("No module named 'mcap'") {
            eprintln!("skipping the Python read-back: no `mcap` package (tools/setup-python.sh)");
        } else {
            assert!(
                out.status.success(),
                "{text}\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            for c in rec.channels().values() {
                let t = &v[&c.topic];
                assert_eq!(t["count"].as_u64(), Some(c.messages), "{}: {t}", c.topic);
                assert_eq!(t["schema"], c.schema.as_str(), "{}", c.topic);
                assert_eq!(t["publish_le_log"], true, "{}: {t}", c.topic);
            }
            assert_eq!(v["/rcmot/tracks/fusion"]["schema"], "rcmot.Tracks.v1");
            assert_eq!(v["/rcmot/adc"]["schema"], "rcmot.AdcHeader.v1");
            assert_eq!(v["/rcmot/tracks/fusion"]["message_encoding"], "rcmot.raw");
            assert_eq!(
                v["/foxglove/tracks/fusion"]["schema"],
                "foxglove.SceneUpdate"
            );
        }
    } else {
        eprintln!("skipping the Python read-back: no .venv (tools/setup-python.sh)");
    }

    // Playback: the fused track lists arrive byte for byte, in order.
    let ns2 = s::namespace("play");
    let cleanup = s::Cleanup(ns2.clone());
    let node = IpcNode::new("play-check", &ns2).unwrap();
    let sub: ValueSubscriber<Tracks> = ValueSubscriber::open(
        &node,
        shm_types::service_names::TRACKS_FUSION,
        &ServiceSizing::TRACKS,
    )
    .unwrap();
    let child = Command::new(s::bin("rcmot"))
        .args([
            "play",
            &path.display().to_string(),
            "--namespace",
            &ns2,
            "--speed",
            "2",
        ])
        .args(["--channels", "tracks/fusion"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let expected: Vec<Vec<u8>> = rec
        .messages_of(RcmotChannel::TracksFusion)
        .map(|m| rec.data(m).to_vec())
        .collect();
    let mut got: Vec<Vec<u8>> = Vec::new();
    let t0 = Instant::now();
    while got.len() < expected.len() && t0.elapsed() < Duration::from_secs(60) {
        match sub.receive().unwrap() {
            Some(t) => got.push(value_bytes(&*t).to_vec()),
            None => std::thread::sleep(Duration::from_micros(500)),
        }
    }
    let done = s::wait_bounded(child, Duration::from_secs(60));
    assert!(done.status.success(), "{}", done.stderr);
    assert_eq!(got.len(), expected.len(), "{}", done.stdout);
    assert!(
        got == expected,
        "played-back track lists differ from the recorded ones"
    );
    drop(sub);
    drop(node);
    drop(cleanup);
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    assert!(s::shm_left(&ns2).is_empty(), "{:?}", s::shm_left(&ns2));
}

#[test]
fn exported_simulator_recording_replays_like_its_directory() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let r = s::rcmot(
        &[
            "sim",
            "--scenario",
            "campus-street",
            "--seconds",
            "4",
            "--seed",
            "3",
            "--quiet",
            "--out",
        ]
        .iter()
        .map(|a| a.to_string())
        .chain([rec.display().to_string()])
        .collect::<Vec<_>>()
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>(),
        Duration::from_secs(300),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let mcap = dir.path().join("rec.mcap");
    let r = s::rcmot(
        &[
            "export-mcap",
            &rec.display().to_string(),
            &mcap.display().to_string(),
        ],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    for (input, out) in [(&rec, &a), (&mcap, &b)] {
        let r = s::rcmot(
            &[
                "replay",
                &input.display().to_string(),
                "--out",
                &out.display().to_string(),
                "--quiet",
            ],
            Duration::from_secs(300),
        );
        assert!(r.status.success(), "{}", r.stderr);
    }
    for f in [
        "tracks_fusion.csv",
        "tracks_radar.csv",
        "tracks_camera.csv",
        "detections_radar.csv",
    ] {
        let x = std::fs::read(a.join(f)).unwrap();
        let y = std::fs::read(b.join(f)).unwrap();
        // Camera-only tracks need a calibration, which 4 s do not give: header only.
        assert!(
            x.len() > 100 || f == "tracks_camera.csv",
            "{f}: {} bytes",
            x.len()
        );
        assert!(
            x == y,
            "{f} differs between the directory and its MCAP export"
        );
    }
    // The import restored the files replay and eval need.
    for f in ["adc.bin", "camera.csv", "radar.cfg", "gt.csv"] {
        assert_eq!(
            std::fs::read(b.join("recording").join(f)).unwrap(),
            std::fs::read(rec.join(f)).unwrap(),
            "{f}"
        );
    }

    // Bad input, through the CLI: truncated, corrupt, other schema version.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let r = s::rcmot(
        &[
            "play",
            &cut.display().to_string(),
            "--namespace",
            &s::namespace("bad"),
        ],
        Duration::from_secs(60),
    );
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("cut.mcap") && r.stderr.contains("truncated at byte"),
        "{}",
        r.stderr
    );

    let mut other = bytes.clone();
    let name = b"rcmot.AdcHeader.v1";
    let mut i = 0;
    while i + name.len() <= other.len() {
        if &other[i..i + name.len()] == name {
            other[i + name.len() - 1] = b'7';
        }
        i += 1;
    }
    let old = dir.path().join("old.mcap");
    std::fs::write(&old, &other).unwrap();
    let r = s::rcmot(
        &[
            "replay",
            &old.display().to_string(),
            "--out",
            &dir.path().join("c").display().to_string(),
            "--quiet",
        ],
        Duration::from_secs(60),
    );
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("old.mcap")
            && r.stderr.contains("rcmot.AdcHeader.v7")
            && r.stderr.contains("rcmot.AdcHeader.v1"),
        "{}",
        r.stderr
    );

    let mut bad = bytes;
    bad[9..17].copy_from_slice(&u64::MAX.to_le_bytes());
    let corrupt = dir.path().join("corrupt.mcap");
    std::fs::write(&corrupt, &bad).unwrap();
    let r = s::rcmot(
        &[
            "play",
            &corrupt.display().to_string(),
            "--namespace",
            &s::namespace("bad2"),
        ],
        Duration::from_secs(60),
    );
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("corrupt.mcap") && r.stderr.contains("at byte 8"),
        "{}",
        r.stderr
    );
}

/// `configs/<name>` with `(from, to)` line edits, each of which must apply.
fn shipped_pipeline(dir: &Path, name: &str, edits: &[(&str, String)]) -> PathBuf {
    let mut text = std::fs::read_to_string(s::repo().join("configs").join(name)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no {from:?}");
        text = text.replace(from, to);
    }
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run_pipeline(p: &Path, ns: &str) {
    let r = s::rcmot(
        &["run", &p.display().to_string(), "--status", "off"],
        Duration::from_secs(300),
    );
    assert!(
        r.status.success(),
        "{}: {}\n{}",
        p.display(),
        r.stdout,
        r.stderr
    );
    assert!(s::shm_left(ns).is_empty(), "{:?}", s::shm_left(ns));
}

fn eval_json(gt: &Path, tracks: &Path) -> serde_json::Value {
    let r = s::rcmot(
        &[
            "eval",
            "--gt",
            &gt.display().to_string(),
            "--tracks",
            &tracks.display().to_string(),
            "--json",
        ],
        Duration::from_secs(60),
    );
    assert!(r.status.success(), "{}", r.stderr);
    serde_json::from_str(&r.stdout).unwrap()
}

/// Issue 18's round trip: a supervised lockstep run on a simulated recording is recorded, the
/// recording is played back in lockstep through the same calibrate + track processes
/// (`configs/play-lockstep.toml`), and the fused tracks equal the recorded run's byte for
/// byte; `rcmot eval` on the MCAP file (ground truth and tracks from it) counts what it counts
/// on the CSV files.
#[test]
fn lockstep_run_recorded_and_played_back_gives_the_same_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let r = s::rcmot(
        &[
            "sim",
            "--scenario",
            "campus-street",
            "--seconds",
            "10",
            "--seed",
            "1",
            "--quiet",
            "--out",
            &rec.display().to_string(),
        ],
        Duration::from_secs(300),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let radar_cfg = s::repo().join("configs/radar/awr1843_rad256.cfg");

    let (ns1, out1) = (s::namespace("ls-rec"), dir.path().join("run1"));
    let p = shipped_pipeline(
        dir.path(),
        "lockstep.toml",
        &[
            (
                "output_dir = \"runs/lockstep-{timestamp}\"",
                format!("output_dir = {:?}", out1.display().to_string()),
            ),
            ("namespace = \"lockstep\"", format!("namespace = {ns1:?}")),
            (
                "recording = \"../rec/campus\"",
                format!("recording = {:?}", rec.display().to_string()),
            ),
            (
                "radar_cfg = \"radar/awr1843_rad256.cfg\"",
                format!("radar_cfg = {:?}", radar_cfg.display().to_string()),
            ),
        ],
    );
    let mut text = std::fs::read_to_string(&p).unwrap();
    // A lockstep run goes as fast as its stages: a writer queue deep enough for its bursts.
    text += "\n[record]\nenabled = true\nchannels = [\"radar_detections\", \"camera_detections\", \
             \"calibration\", \"tracks/fusion\"]\ncamera_intrinsics = [545, 545, 315, 250]\n\
             queue_frames = 512\n";
    std::fs::write(&p, text).unwrap();
    run_pipeline(&p, &ns1);
    let mcap = out1.join("recording.mcap");
    let recorded = Recording::open(&mcap).unwrap_or_else(|e| panic!("{e}"));
    // Every detection and track list of the run is in the file (a missing detection list
    // would replay differently, a missing track list evaluate differently).
    let md = &recorded.metadata()["rcmot.recorder"];
    for ch in ["radar_detections", "camera_detections", "tracks/fusion"] {
        let line = &md[ch];
        assert!(
            line.contains("dropped=0 missed=0"),
            "the recorder lost {ch} lists: {line}"
        );
    }
    assert!(recorded.attachment("meta.json").is_some() && recorded.attachment("gt.csv").is_some());
    // The calibration implies a camera pose. After 10 s (62 pairs) its position is rough (the
    // plane homography's depth is ill-conditioned for a near-level camera); its optical axis
    // must look forward (+y) and down, as the simulated camera (pitch −5°) does.
    let tf = recorded
        .channels()
        .values()
        .find(|c| c.topic == "/foxglove/tf")
        .expect("a camera pose channel");
    let last = recorded
        .messages()
        .iter()
        .rfind(|m| m.channel == tf.id)
        .expect("a camera pose");
    let v: serde_json::Value = serde_json::from_slice(recorded.data(last)).unwrap();
    let q = |k: &str| v["rotation"][k].as_f64().unwrap();
    let (x, y, z, w) = (q("x"), q("y"), q("z"), q("w"));
    // Third column of the rotation: the camera's z (optical) axis in the radar frame.
    let axis = [
        2.0 * (x * z + w * y),
        2.0 * (y * z - w * x),
        1.0 - 2.0 * (x * x + y * y),
    ];
    assert!(
        axis[1] > 0.95 && axis[2] < 0.0,
        "optical axis {axis:?}: {v}"
    );
    for k in ["x", "y", "z"] {
        assert!(v["translation"][k].as_f64().unwrap().is_finite(), "{v}");
    }

    let (ns2, out2) = (s::namespace("ls-play"), dir.path().join("run2"));
    let p = shipped_pipeline(
        dir.path(),
        "play-lockstep.toml",
        &[
            (
                "output_dir = \"runs/play-{timestamp}\"",
                format!("output_dir = {:?}", out2.display().to_string()),
            ),
            ("namespace = \"play\"", format!("namespace = {ns2:?}")),
            (
                "recording = \"../runs/lockstep/recording.mcap\"",
                format!("recording = {:?}", mcap.display().to_string()),
            ),
        ],
    );
    run_pipeline(&p, &ns2);

    let live = std::fs::read_to_string(out1.join("tracks_fusion.csv")).unwrap();
    let played = std::fs::read_to_string(out2.join("tracks_fusion.csv")).unwrap();
    assert!(live.lines().count() > 50, "{} rows", live.lines().count());
    let first_diff = live.lines().zip(played.lines()).position(|(a, b)| a != b);
    // Fused lists the supervisor's log received in each run (fewer in one: its queue lost
    // lists, a logging loss, not a tracking difference).
    let lists = |run: &Path| s::summary(run)["tracks_frames"].clone();
    // The processes' warnings of both runs (a lockstep wait that timed out, a late frame).
    let warnings = |run: &Path| -> String {
        std::fs::read_dir(run.join("logs"))
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .flat_map(|e| {
                        let name = e.file_name().to_string_lossy().into_owned();
                        std::fs::read_to_string(e.path())
                            .unwrap_or_default()
                            .lines()
                            .filter(|l| l.contains("WARN") || l.contains("ERROR"))
                            .map(|l| format!("{name}: {l}"))
                            .collect::<Vec<_>>()
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            })
            .unwrap_or_default()
    };
    assert!(
        live == played,
        "recorded run {} rows, playback {} rows; first difference at row {first_diff:?}; \
         fused lists logged {} / {}\nwarnings of the recorded run:\n{}\nwarnings of the playback:\n{}",
        live.lines().count(),
        played.lines().count(),
        lists(&out1),
        lists(&out2),
        warnings(&out1),
        warnings(&out2),
    );

    // eval straight from the MCAP file equals eval of the CSV files.
    let csv = eval_json(&rec.join("gt.csv"), &out1.join("tracks_fusion.csv"));
    let from_mcap = eval_json(&mcap, &mcap);
    for k in ["gt", "matches", "fp", "fn", "idsw"] {
        assert_eq!(
            csv["total"][k], from_mcap["total"][k],
            "{k}: {csv} vs {from_mcap}"
        );
    }
    assert!(csv["total"]["matches"].as_u64().unwrap() > 100, "{csv}");
}
