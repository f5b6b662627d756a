//! Live equals replay: the supervised pipeline in lockstep (`configs/lockstep.toml`: file
//! sources, `[run] lockstep = true`) on a simulated recording gives the same fused tracks as
//! `rcmot replay` on that recording.
//!
//! What is compared: `tracks_fusion.csv` of the run directory against replay's
//! `tracks_fusion.csv`, byte for byte (header and every row: frame, t_ns, id, class, x, y, vx,
//! vy), on campus-street seed 1, 10 s (300 radar / 299 camera frames). The tracker must also
//! have been calibrated (replay's `calibration.json` exists), so the comparison covers fusion
//! with camera positions, not radar-only tracking.

use std::path::Path;
use std::time::Duration;

mod supervisor_support;
use supervisor_support as s;

const LIMIT: Duration = Duration::from_secs(300);

/// The shipped lockstep pipeline pointed at `rec`, with a private namespace and output dir.
fn pipeline(dir: &Path, rec: &Path, out: &Path, ns: &str) -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("configs/lockstep.toml")).expect("lockstep.toml");
    let text = text
        .replace(
            "output_dir = \"runs/lockstep-{timestamp}\"",
            &format!("output_dir = \"{}\"", out.display()),
        )
        .replace("namespace = \"lockstep\"", &format!("namespace = \"{ns}\""))
        .replace(
            "recording = \"../rec/campus\"",
            &format!("recording = \"{}\"", rec.display()),
        )
        .replace(
            "radar_cfg = \"radar/awr1843_rad256.cfg\"",
            &format!(
                "radar_cfg = \"{}\"",
                root.join("configs/radar/awr1843_rad256.cfg").display()
            ),
        );
    assert!(text.contains(ns) && text.contains("lockstep = true"));
    s::write(dir, "lockstep.toml", &text)
}

fn rows(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(str::to_owned)
        .collect()
}

#[test]
fn lockstep_run_gives_the_tracks_of_replay() {
    let dir = tempfile::tempdir().expect("tempdir");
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
            "--out",
            rec.to_str().unwrap(),
        ],
        LIMIT,
    );
    assert!(r.status.success(), "sim failed: {}", r.stderr);

    let ns = s::namespace("lockstep");
    let out = dir.path().join("run");
    let p = pipeline(dir.path(), &rec, &out, &ns);
    let r = s::rcmot(&["run", p.to_str().unwrap(), "--status", "off"], LIMIT);
    assert!(
        r.status.success(),
        "lockstep run failed: {}\n{}",
        r.stdout,
        r.stderr
    );
    assert!(
        s::shm_left(&ns).is_empty(),
        "left in /dev/shm: {:?}",
        s::shm_left(&ns)
    );

    let rep = dir.path().join("replay");
    let r = s::rcmot(
        &[
            "replay",
            rec.to_str().unwrap(),
            "--out",
            rep.to_str().unwrap(),
            "--quiet",
        ],
        LIMIT,
    );
    assert!(r.status.success(), "replay failed: {}", r.stderr);

    assert!(
        rep.join("calibration.json").exists(),
        "the recording must be long enough for a calibration (fusion with camera positions)"
    );
    let live = rows(&out.join("tracks_fusion.csv"));
    let replay = rows(&rep.join("tracks_fusion.csv"));
    assert!(replay.len() > 50, "replay made only {} rows", replay.len());
    let first_diff = live.iter().zip(&replay).position(|(a, b)| a != b);
    assert!(
        first_diff.is_none() && live.len() == replay.len(),
        "live {} rows, replay {} rows; first difference at row {:?}:\n live   {:?}\n replay {:?}",
        live.len(),
        replay.len(),
        first_diff,
        first_diff.and_then(|i| live.get(i)),
        first_diff.and_then(|i| replay.get(i)),
    );
}
