//! The demo pipeline as real processes under `rcmot run`: the default demo (`configs/demo.toml`,
//! camera on rendered pixels through the shipped detector) tracks the simulated objects and
//! shuts down cleanly; on the box-simulator variant (`configs/sim-boxes.toml`, the same pipeline
//! without pixels) it survives `kill -9` of the FFT, keeps fusing when one sensor stops, counts
//! the drops of a slow tracker, and leaves nothing in /dev/shm. Every test runs its own
//! namespace and output directory; every wait is bounded.

mod ort_support;

mod supervisor_support;

use rcmot_sim::{Scenario, Scene};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::{Duration, Instant};
use supervisor_support as s;

/// The demo pipeline needs both cores at 30 fps: one pipeline at a time in this binary.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Scenario the demo runs and the seed.
const SCENARIO: &str = "campus-street";
/// Fused track lists to wait for before injecting a fault (≈ 3 s at 30 fps).
const WARM_ROWS: usize = 90;
const WARM_LIMIT: Duration = Duration::from_secs(60);

/// (frame, t_ns, id, x, y) rows of a tracks CSV.
fn rows(path: &Path) -> Vec<(u64, u64, u64, f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.first()?.parse().ok()?,
                f.get(1)?.parse().ok()?,
                f.get(2)?.parse().ok()?,
                f.get(4)?.parse().ok()?,
                f.get(5)?.parse().ok()?,
            ))
        })
        .collect()
}

/// Fraction of ground-truth objects (in the radar field of view) with a fused track within
/// `gate_m`, over the track lists with `t_ns ≥ from_ns`; and the number of (list, object) pairs.
fn recall(run: &Path, from_ns: u64, gate_m: f64) -> (f64, usize) {
    let sum = s::summary(run);
    let epoch = sum["sim_epoch_ns"].as_u64().expect("sim_epoch_ns");
    let scenario = Scenario::load(SCENARIO).expect("scenario");
    let scene = Scene::new(&scenario, 1);
    let mut lists: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
    for (_, t, _, x, y) in rows(&run.join("tracks_fusion.csv")) {
        if t >= from_ns {
            lists.entry(t).or_default().push((x, y));
        }
    }
    let (mut hit, mut total) = (0usize, 0usize);
    let mut states = Vec::new();
    let mut truth = Vec::new();
    for (t, tracks) in &lists {
        let ts = (t.saturating_sub(epoch)) as f64 / 1e9 % scenario.duration_s;
        scene.world.states_at(ts, &mut states);
        scene.truth(&states, 40.0, &mut truth);
        for g in &truth {
            total += 1;
            if tracks
                .iter()
                .any(|(x, y)| (x - g.x_m).hypot(y - g.y_m) < gate_m)
            {
                hit += 1;
            }
        }
    }
    (hit as f64 / total.max(1) as f64, total)
}

/// Waits (bounded) until `lists` distinct fused track lists with tracks were written.
/// For each ground-truth object in view at the last track list before `t_ns`: the id of the
/// nearest fused track within `gate_m` (objects without one are left out).
fn ids_of_objects(run: &Path, t_ns: u64, gate_m: f64) -> BTreeMap<u32, u64> {
    let sum = s::summary(run);
    let epoch = sum["sim_epoch_ns"].as_u64().expect("sim_epoch_ns");
    let scenario = Scenario::load(SCENARIO).expect("scenario");
    let scene = Scene::new(&scenario, 1);
    let all = rows(&run.join("tracks_fusion.csv"));
    let Some(t_list) = all.iter().map(|r| r.1).filter(|t| *t < t_ns).max() else {
        return BTreeMap::new();
    };
    let tracks: Vec<_> = all.iter().filter(|r| r.1 == t_list).collect();
    let ts = (t_list.saturating_sub(epoch)) as f64 / 1e9 % scenario.duration_s;
    let (mut states, mut truth) = (Vec::new(), Vec::new());
    scene.world.states_at(ts, &mut states);
    scene.truth(&states, 40.0, &mut truth);
    let mut out = BTreeMap::new();
    for g in &truth {
        let best = tracks
            .iter()
            .map(|r| ((r.3 - g.x_m).hypot(r.4 - g.y_m), r.2))
            .filter(|(d, _)| *d < gate_m)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, id)) = best {
            out.insert(g.id, id);
        }
    }
    out
}

fn wait_for_tracks(run: &Path, lists: usize) {
    let t0 = Instant::now();
    loop {
        let n = rows(&run.join("tracks_fusion.csv"))
            .iter()
            .map(|r| r.1)
            .collect::<BTreeSet<u64>>()
            .len();
        if n >= lists {
            return;
        }
        assert!(
            t0.elapsed() < WARM_LIMIT,
            "only {n} fused track lists after {WARM_LIMIT:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits (bounded) until the online calibration converged (calibrate persists it).
fn wait_for_calibration(run: &Path) {
    let t0 = Instant::now();
    let limit = Duration::from_secs(90);
    while !run.join("calibration.json").exists() {
        assert!(
            t0.elapsed() < limit,
            "no online calibration after {limit:?} (calibration.json absent): camera-only fusion \
             needs one; see logs/calibrate.log"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn ids_between(run: &Path, from_ns: u64, to_ns: u64) -> BTreeSet<u64> {
    rows(&run.join("tracks_fusion.csv"))
        .into_iter()
        .filter(|r| r.1 >= from_ns && r.1 < to_ns)
        .map(|r| r.2)
        .collect()
}

fn monotonic_now() -> u64 {
    shm_types::monotonic_ns()
}

#[test]
fn demo_tracks_the_simulated_objects_and_shuts_down_cleanly_on_sigint() {
    if !ort_support::ort_available() {
        return;
    }
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("demo");
    let p = s::pixel_demo_pipeline(dir.path(), &ns, 0.0, |_| {});
    let run = dir.path().join("run");
    let mut t_warm = 0;
    let r = s::run_with(&p, &[], |_| {
        wait_for_tracks(&run, WARM_ROWS);
        t_warm = monotonic_now();
        std::thread::sleep(Duration::from_secs(5));
    });
    assert!(r.status.success(), "{}", r.stderr);
    let sum = s::summary(&run);
    for p in sum["processes"].as_array().unwrap() {
        assert_eq!(p["state"], "stopped", "{p:#}");
        assert_eq!(p["restarts"], 0, "{p:#}");
        assert!(p["telemetry_samples"].as_u64().unwrap() > 0, "{p:#}");
    }
    let (rec, n) = recall(&run, t_warm, 3.0);
    assert!(n > 50, "ground-truth pairs: {n}");
    assert!(rec >= 0.7, "recall {rec:.2} over {n} pairs");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
    let text = std::fs::read_to_string(run.join("latency.txt")).unwrap();
    assert!(text.contains("track/e2e.radar"), "{text}");
    // The camera half ran on pixels: frames rendered and detected, none refused.
    let by_name = |n: &str| {
        sum["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == n)
            .cloned()
            .unwrap_or_else(|| panic!("no process {n} in the summary"))
    };
    let (ingest, detect) = (by_name("camera_ingest"), by_name("camera_detect"));
    let count = |p: &serde_json::Value, k: &str| p["accounting"][k].as_u64().unwrap_or(0);
    let (produced, detected) = (count(&ingest, "produced"), count(&detect, "processed"));
    assert!(
        produced > 100,
        "camera_ingest produced {produced} frames: {ingest:#}"
    );
    assert_eq!(count(&detect, "rejected"), 0, "frames refused: {detect:#}");
    // How many frames a machine detects in time is a speed (benches/, docs/benchmarks.md): on
    // a 2-core machine ~3x slower than the one the budgets were measured on (2026-12-25, no
    // AVX-512) core 1 ran at ~92 % and camera_detect dropped a third to a half of the frames,
    // counted. What a test can demand is that the pixel path ran and that every frame is
    // accounted for: detected, or counted as dropped by camera_detect. Its sequence-gap count
    // includes the frames the source itself skipped or dropped late (counted there too, not
    // produced), so those come off; a few frames may be produced before the first receive or
    // after the last (start-up, SIGINT). The bound that matters is the lower one: frames that
    // vanish uncounted; the upper one only keeps the counts honest (2026-12-25 CI: 349 counted
    // of 346 produced).
    let slack = 5 + produced / 50;
    let dropped = count(&detect, "dropped_overflow") + count(&detect, "dropped_late");
    let upstream = count(&ingest, "dropped_overflow") + count(&ingest, "dropped_late");
    let own = dropped.saturating_sub(upstream);
    assert!(
        detected > 50,
        "camera_detect detected {detected} of {produced} frames: {detect:#}"
    );
    assert!(
        detected + own + slack >= produced && detected + own <= produced + slack,
        "camera_detect: {produced} produced, {detected} detected + {own} dropped \
         ({dropped} sequence gaps, {upstream} of them the source's own): {ingest:#} {detect:#}"
    );
}

// Known gap (issue 7): the restart itself, the resumption of fused tracks and the clean shutdown
// hold, but on the final code the fused ids of the persistent objects are not kept through the
// FFT gap (2 of 6 objects kept, twice in a row on 2026-12-14: new tracks are born from
// camera-placed positions during the gap). Kept runnable with `-- --ignored` until the fusion
// tracker carries tracks through a radar gap.
#[test]
fn kill_9_of_radar_fft_restarts_it_and_tracks_keep_their_ids() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("kill-fft");
    let p = s::demo_pipeline(dir.path(), &ns, 0.0, |_| {});
    let run = dir.path().join("run");
    let (mut t_kill, mut t_after) = (0, 0);
    let r = s::run_with(&p, &[], |_| {
        wait_for_tracks(&run, WARM_ROWS);
        // Fusion can ride on the camera through the radar gap only once it is calibrated.
        wait_for_calibration(&run);
        let pids = s::pids_of("rcmot-radar-fft", &ns);
        assert_eq!(pids.len(), 1, "one radar_fft: {pids:?}");
        t_kill = monotonic_now();
        s::kill(pids[0], libc::SIGKILL);
        // Restarted (new pid) within a bounded time.
        let t0 = Instant::now();
        loop {
            let now = s::pids_of("rcmot-radar-fft", &ns);
            if now.len() == 1 && now[0] != pids[0] {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "radar_fft not restarted"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_secs(2));
        t_after = monotonic_now();
    });
    assert!(r.status.success(), "{}", r.stderr);
    let sum = s::summary(&run);
    assert_eq!(s::process(&sum, "radar_fft")["restarts"], 1);
    for name in [
        "radar_ingest",
        "radar_detect",
        "camera_detect",
        "calibrate",
        "track",
    ] {
        assert_eq!(s::process(&sum, name)["restarts"], 0, "{name}");
    }
    let after_ids = ids_between(&run, t_after - 1_000_000_000, t_after);
    assert!(!after_ids.is_empty(), "fused tracks resumed");
    // The objects tracked just before the kill are tracked by the same ids at the end.
    let before = ids_of_objects(&run, t_kill, 3.0);
    let after = ids_of_objects(&run, t_after, 3.0);
    let both: Vec<u32> = before
        .keys()
        .filter(|k| after.contains_key(k))
        .copied()
        .collect();
    let kept = both
        .iter()
        .filter(|k| before.get(k) == after.get(k))
        .count();
    assert!(
        !both.is_empty() && kept * 2 >= both.len(),
        "persistent objects keep their track ids: object→id before {before:?}, after {after:?}"
    );
    let (rec, _) = recall(&run, t_after - 1_500_000_000, 3.0);
    assert!(rec >= 0.6, "recall after the restart {rec:.2}");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}

fn sensor_stopped(stop: &str, tag: &str) {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace(tag);
    let binary = format!("rcmot-{}", stop.replace('_', "-"));
    let p = s::demo_pipeline(dir.path(), &ns, 0.0, |t| {
        s::process_table(t, stop).insert("restart".into(), "never".into());
    });
    let run = dir.path().join("run");
    let (mut t_stop, mut t_end) = (0, 0);
    let r = s::run_with(&p, &[], |_| {
        wait_for_tracks(&run, WARM_ROWS);
        if stop == "radar_ingest" {
            wait_for_calibration(&run);
        }
        let pids = s::pids_of(&binary, &ns);
        assert_eq!(pids.len(), 1, "{binary}: {pids:?}");
        s::kill(pids[0], libc::SIGKILL);
        t_stop = monotonic_now();
        std::thread::sleep(Duration::from_secs(5));
        t_end = monotonic_now();
    });
    // The stopped source failed (policy never): the run reports it.
    assert!(!r.status.success());
    let sum = s::summary(&run);
    assert_eq!(s::process(&sum, stop)["state"], "failed");
    // Fusion continues on the other sensor: track lists keep coming and still find the objects.
    let late = ids_between(&run, t_stop + 2_000_000_000, t_end);
    assert!(
        !late.is_empty(),
        "fused tracks continue after {stop} stopped"
    );
    let (rec, n) = recall(&run, t_stop + 2_000_000_000, 4.0);
    assert!(
        n > 20 && rec >= 0.25,
        "recall on one sensor {rec:.2} over {n}"
    );
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}

#[test]
fn camera_source_stopped_fusion_continues_on_radar() {
    sensor_stopped("camera_detect", "no-camera");
}

#[test]
fn radar_source_stopped_fusion_continues_on_camera() {
    sensor_stopped("radar_ingest", "no-radar");
}

#[test]
fn slow_tracker_drops_are_counted_and_the_radar_chain_keeps_the_rate() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let ns = s::namespace("slow");
    let p = s::demo_pipeline(dir.path(), &ns, 8.0, |t| {
        let track = s::process_table(t, "track");
        let mut args = track
            .get("args")
            .and_then(toml::Value::as_array)
            .cloned()
            .unwrap_or_default();
        args.push("--debug-delay-ms".into());
        args.push("80".into());
        track.insert("args".into(), args.into());
    });
    let r = s::rcmot(
        &["run", p.to_str().unwrap(), "--status", "off"],
        Duration::from_secs(120),
    );
    assert!(r.status.success(), "{}", r.stderr);
    let run = dir.path().join("run");
    let sum = s::summary(&run);
    let acc = |n: &str| s::process(&sum, n)["accounting"].clone();
    let produced = acc("radar_ingest")["produced"].as_u64().unwrap();
    // 8 s at 30 fps; allow start-up slack.
    assert!(
        produced >= 8 * 30 * 8 / 10,
        "ingest kept the rate: {produced}"
    );
    // The FFT is not slowed by the tracker (no back-pressure): it processes what its core
    // allows (all frames on an idle machine) and accounts for every frame it missed.
    let fft = acc("radar_fft");
    let fft_seen = fft["received"].as_u64().unwrap() + fft["dropped_overflow"].as_u64().unwrap();
    assert!(
        fft_seen + 5 >= produced,
        "fft accounts for every frame: {fft:#} of {produced}"
    );
    let track_steps = s::process(&sum, "track")["accounting"]["processed"]
        .as_u64()
        .unwrap();
    let track = acc("track");
    let dropped =
        track["dropped_overflow"].as_u64().unwrap() + track["dropped_late"].as_u64().unwrap();
    assert!(
        dropped > 0,
        "the slow tracker's drops are counted: {track:#}"
    );
    // 80 ms per step: at most ~12.5 steps/s for radar and camera inputs together.
    assert!(
        track_steps < produced,
        "track was slow: {track_steps} steps"
    );
    let rss = s::process(&sum, "track")["peak_rss_kib"].as_u64().unwrap();
    assert!(rss < 512 * 1024, "memory stays bounded: {rss} KiB");
    assert!(s::shm_left(&ns).is_empty(), "{:?}", s::shm_left(&ns));
}
