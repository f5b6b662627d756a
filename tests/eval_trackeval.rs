//! `rcmot eval`'s HOTA (DetA, AssA, LocA) and IDF1 / IDP / IDR agree with TrackEval 1.3 on the
//! same data, and `rcmot eval --export-mot` writes what TrackEval's MOTChallenge loader reads back
//! unchanged. For every case the real `rcmot` binary evaluates and exports; then
//! `tests/eval_trackeval.py` (with `.venv/bin/python`, which `tools/setup-python.sh` creates with
//! `trackeval`) loads the export with TrackEval's `MotChallenge2DBox`, checks the round trip and
//! runs TrackEval's `HOTA` and `Identity` on the ground-plane similarity `max(0, 1 − d/max_dist)`.
//! Cases: hand-made edge cases (an id switch, a fragmented track, frames with only objects, only
//! tracks or nothing, two tracks swapping objects, no tracks at all), a random sequence, and
//! 10 s `rcmot sim` + `rcmot replay` recordings (all three trackers; the camera tracker starts
//! with the first online calibration, after about 6 s). Without the venv the
//! comparison is skipped with a note, as in `tests/eval_motmetrics.rs`.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rcmot_recording::{GtRow, write_gt_csv, write_tracks_csv};
use shm_types::ObjectClass;
use std::path::{Path, PathBuf};
use std::process::Command;

const MAX_DIST_M: f64 = 2.0;

/// Ground truth and tracks of one case.
type Case = (Vec<GtRow>, Vec<GtRow>);

fn row(frame: u64, id: u64, x: f32, y: f32) -> GtRow {
    GtRow {
        frame,
        t_ns: frame * 50_000_000,
        id,
        class: ObjectClass::Person,
        x,
        y,
        vx: 0.0,
        vy: 0.0,
    }
}

/// Small non-repeating offsets, so no two pairs tie exactly.
fn jitter(k: u64) -> f32 {
    0.05 + 0.37 * ((k as f32 * 0.618_034).fract())
}

fn id_switch() -> Case {
    let gt = (0..10)
        .map(|t| row(t, 1, 0.0, 5.0 + 0.3 * t as f32))
        .collect();
    let hyp = (0..10)
        .map(|t| {
            row(
                t,
                if t < 5 { 5 } else { 6 },
                jitter(t),
                5.0 + 0.3 * t as f32,
            )
        })
        .collect();
    (gt, hyp)
}

fn fragmentation() -> Case {
    let gt: Vec<_> = (0..12)
        .map(|t| row(t, 4, 2.0, 8.0 - 0.2 * t as f32))
        .collect();
    let mut hyp = Vec::new();
    for t in 0..12u64 {
        let y = 8.0 - 0.2 * t as f32;
        match t {
            4..=6 => {}                             // lost
            9 => hyp.push(row(t, 3, 2.0 + 2.7, y)), // too far: a miss and a false positive
            _ => hyp.push(row(t, 3, 2.0 - jitter(t), y)),
        }
    }
    (gt, hyp)
}

fn empty_frames() -> Case {
    // Frames 0–1 and 6–7 have objects; 3 only a false track; 4 nothing; 8 only a track; 9 only
    // an object.
    let mut gt = Vec::new();
    let mut hyp = Vec::new();
    for t in [0u64, 1, 6, 7] {
        gt.push(row(t, 1, -3.0, 10.0));
        gt.push(row(t, 2, 3.0, 12.0));
        hyp.push(row(t, 20, -3.0 + jitter(t), 10.0));
        if t != 6 {
            hyp.push(row(t, 21, 3.0, 12.0 + jitter(t + 3)));
        }
    }
    hyp.push(row(3, 22, 0.0, 20.0));
    hyp.push(row(8, 20, -3.0, 10.2));
    gt.push(row(9, 1, -3.0, 10.0));
    (gt, hyp)
}

fn swap() -> Case {
    // Two objects cross; the tracks follow them until frame 6 and then swap objects.
    let mut gt = Vec::new();
    let mut hyp = Vec::new();
    for t in 0..12u64 {
        let a = -2.0 + 0.4 * t as f32;
        let b = 2.0 - 0.4 * t as f32;
        gt.push(row(t, 1, a, 6.0));
        gt.push(row(t, 2, b, 6.5));
        let (ia, ib) = if t < 6 { (30, 31) } else { (31, 30) };
        hyp.push(row(t, ia, a + jitter(t), 6.0));
        hyp.push(row(t, ib, b - jitter(t + 5), 6.5));
    }
    (gt, hyp)
}

fn no_tracks() -> Case {
    ((0..5).map(|t| row(t, 1, 0.0, 5.0)).collect(), Vec::new())
}

/// Eight objects appearing and disappearing, misses, switches, errors beyond the threshold and
/// false tracks (the generator of `tests/eval_motmetrics.rs`, in brief).
fn random(seed: u64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut gt, mut hyp) = (Vec::new(), Vec::new());
    let mut follow: Vec<u64> = (0..8).map(|i| 100 + i).collect();
    let mut next = 200u64;
    for frame in 0..150u64 {
        for o in 0..8u64 {
            if (frame + o * 17) % 97 < 10 {
                continue;
            }
            let s = frame as f32 / 30.0;
            let x = -10.0 + 2.5 * o as f32 + 0.8 * (s + o as f32).sin();
            let y = 5.0 + 1.5 * o as f32 + 0.5 * s;
            gt.push(row(frame, o + 1, x, y));
            if rng.random_bool(0.08) {
                continue;
            }
            if rng.random_bool(0.015) {
                follow[o as usize] = next;
                next += 1;
            }
            let e = if rng.random_bool(0.05) {
                2.6
            } else {
                rng.random_range(0.0..1.5f32)
            };
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            hyp.push(row(
                frame,
                follow[o as usize],
                x + e * a.cos(),
                y + e * a.sin(),
            ));
        }
        if rng.random_bool(0.3) {
            let (x, y) = (rng.random_range(-12.0..12.0), rng.random_range(3.0..20.0));
            hyp.push(row(frame, 900 + frame % 5, x, y));
        }
    }
    (gt, hyp)
}

fn run_ok(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Evaluates and exports `tracks` against `gt` with `rcmot eval`, then compares with TrackEval.
fn compare(python: &Path, export: &Path, seq: &str, tracker: &str, gt: &Path, tracks: &Path) {
    let ours: serde_json::Value = serde_json::from_slice(&run_ok(
        Command::new(common::bin("rcmot"))
            .args(["eval", "--json", "--max-dist", &MAX_DIST_M.to_string()])
            .arg("--gt")
            .arg(gt)
            .arg("--tracks")
            .arg(tracks)
            .arg("--export-mot")
            .arg(export)
            .args(["--seq", seq, "--tracker-name", tracker]),
    ))
    .unwrap();
    let theirs: serde_json::Value = serde_json::from_slice(&run_ok(
        Command::new(python)
            .arg(common::repo_root().join("tests/eval_trackeval.py"))
            .arg(export)
            .args([seq, tracker])
            .arg(gt)
            .arg(tracks)
            .arg(MAX_DIST_M.to_string()),
    ))
    .unwrap();
    let t = &ours["total"];
    assert_eq!(theirs["rows_gt"], t["gt"], "{seq}/{tracker}: rows");
    for k in ["idtp", "idfp", "idfn"] {
        assert_eq!(theirs[k], t[k], "{seq}/{tracker}: {k}");
    }
    for k in ["hota", "deta", "assa", "loca", "idf1", "idp", "idr"] {
        let (a, b) = (t[k].as_f64().unwrap(), theirs[k].as_f64().unwrap());
        // Only the summation order differs (per-TP sums here, NumPy's pairwise sums there).
        assert!(
            (a - b).abs() < 1e-9,
            "{seq}/{tracker}: {k} rcmot {a} vs TrackEval {b}"
        );
    }
    eprintln!(
        "{seq}/{tracker}: HOTA {:.4} DetA {:.4} AssA {:.4} LocA {:.4} IDF1 {:.4} (agree)",
        t["hota"], t["deta"], t["assa"], t["loca"], t["idf1"]
    );
}

fn python() -> Option<PathBuf> {
    let python = common::repo_root().join(".venv/bin/python");
    if !python.exists() {
        eprintln!(
            "skipping: {} missing (run tools/setup-python.sh)",
            python.display()
        );
        return None;
    }
    Some(python)
}

#[test]
fn hota_and_idf1_match_trackeval_on_edge_cases_and_random_sequences() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("mot");
    let cases: Vec<(&str, Case)> = vec![
        ("id-switch", id_switch()),
        ("fragmentation", fragmentation()),
        ("empty-frames", empty_frames()),
        ("swap", swap()),
        ("no-tracks", no_tracks()),
        ("random-1", random(1)),
        ("random-2", random(2)),
    ];
    for (name, (gt, hyp)) in &cases {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        let (gp, hp) = (d.join("gt.csv"), d.join("tracks.csv"));
        write_gt_csv(&gp, gt).unwrap();
        write_tracks_csv(&hp, hyp).unwrap();
        compare(&python, &export, name, "t", &gp, &hp);
    }
}

#[test]
fn hota_and_idf1_match_trackeval_on_simulated_recordings() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("mot");
    for preset in ["controlled-1", "campus-street"] {
        let (rec, out) = (
            dir.path().join(preset),
            dir.path().join(format!("{preset}-out")),
        );
        run_ok(
            Command::new(common::bin("rcmot"))
                .args([
                    "sim",
                    "--scenario",
                    preset,
                    "--seconds",
                    "10",
                    "--seed",
                    "1",
                    "--quiet",
                ])
                .arg("--out")
                .arg(&rec),
        );
        run_ok(
            Command::new(common::bin("rcmot"))
                .arg("replay")
                .arg(&rec)
                .arg("--out")
                .arg(&out)
                .arg("--quiet"),
        );
        for tracker in ["radar", "camera", "fusion"] {
            compare(
                &python,
                &export,
                preset,
                tracker,
                &rec.join("gt.csv"),
                &out.join(format!("tracks_{tracker}.csv")),
            );
        }
    }
}
