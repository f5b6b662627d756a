//! `rcmot_eval` agrees with py-motmetrics 1.4 (the standard implementation) on the same data:
//! a random multi-object sequence with misses, false tracks, id switches and tracks crossing the
//! threshold (CLEAR MOT counts, MOTA, MOTP, and IDF1 / IDP / IDR). Runs
//! `tests/eval_motmetrics.py` with `.venv/bin/python` when the venv exists (CI creates it with
//! `tools/setup-python.sh`); otherwise the comparison is skipped with a note.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rcmot_eval::{EvalConfig, Object, evaluate};
use rcmot_recording::{GtRow, write_gt_csv, write_tracks_csv};
use shm_types::ObjectClass;
use std::path::Path;
use std::process::Command;

fn sequence(seed: u64) -> (Vec<GtRow>, Vec<GtRow>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut gt, mut hyp) = (Vec::new(), Vec::new());
    let n_obj = 8u64;
    // Track id currently following each object; changes now and then (switches).
    let mut follow: Vec<u64> = (0..n_obj).map(|i| 100 + i).collect();
    let mut next_track = 200u64;
    for frame in 0..200u64 {
        let t_ns = frame * 33_333_333;
        for o in 0..n_obj {
            // Objects appear and disappear.
            if (frame + o * 17) % 97 < 10 {
                continue;
            }
            let s = frame as f32 / 30.0;
            let x = -10.0 + 2.5 * o as f32 + 0.8 * (s + o as f32).sin();
            let y = 5.0 + 1.5 * o as f32 + 0.5 * s;
            let class = if o % 3 == 0 {
                ObjectClass::Car
            } else {
                ObjectClass::Person
            };
            gt.push(GtRow {
                frame,
                t_ns,
                id: o + 1,
                class,
                x,
                y,
                vx: 0.0,
                vy: 0.0,
            });
            if rng.random_bool(0.08) {
                continue; // miss
            }
            if rng.random_bool(0.01) {
                follow[o as usize] = next_track;
                next_track += 1;
            }
            // Error mostly small, sometimes beyond the 2 m threshold.
            let big = rng.random_bool(0.05);
            let e = if big {
                2.6
            } else {
                rng.random_range(0.0..1.2f32)
            };
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            hyp.push(GtRow {
                frame,
                t_ns,
                id: follow[o as usize],
                class,
                x: x + e * a.cos(),
                y: y + e * a.sin(),
                vx: 0.0,
                vy: 0.0,
            });
        }
        // False tracks.
        if rng.random_bool(0.3) {
            hyp.push(GtRow {
                frame,
                t_ns,
                id: 900 + frame % 5,
                class: ObjectClass::Unknown,
                x: rng.random_range(-12.0..12.0),
                y: rng.random_range(3.0..20.0),
                vx: 0.0,
                vy: 0.0,
            });
        }
    }
    (gt, hyp)
}

#[test]
fn clear_mot_matches_py_motmetrics() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        eprintln!(
            "skipping: {} missing (run tools/setup-python.sh)",
            python.display()
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for seed in [1u64, 2, 3] {
        let (gt, hyp) = sequence(seed);
        let (gp, hp) = (dir.path().join("gt.csv"), dir.path().join("tracks.csv"));
        write_gt_csv(&gp, &gt).unwrap();
        write_tracks_csv(&hp, &hyp).unwrap();
        // Evaluate what was written (the CSV rounds to 4 decimals).
        let gt = rcmot_recording::read_gt_csv(&gp).unwrap();
        let hyp = rcmot_recording::read_tracks_csv(&hp).unwrap();
        let m = evaluate(
            &Object::from_rows(&gt),
            &Object::from_rows(&hyp),
            &EvalConfig { max_dist_m: 2.0 },
        )
        .unwrap();
        let out = Command::new(&python)
            .arg(root.join("tests/eval_motmetrics.py"))
            .args([&gp, &hp])
            .arg("2.0")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let t = m.total;
        assert!(
            t.idsw > 0 && t.fp > 0 && t.fn_ > 0,
            "the sequence must exercise every count"
        );
        assert_eq!(v["gt"], t.gt, "seed {seed}: gt");
        // py-motmetrics counts MATCH and SWITCH events separately; ours counts all matches.
        assert_eq!(
            v["matches"].as_u64().unwrap() + v["idsw"].as_u64().unwrap(),
            t.matches,
            "seed {seed}: matches"
        );
        assert_eq!(v["fp"], t.fp, "seed {seed}: fp");
        assert_eq!(v["fn"], t.fn_, "seed {seed}: fn");
        assert_eq!(v["idsw"], t.idsw, "seed {seed}: idsw");
        let mota = v["mota"].as_f64().unwrap();
        let motp = v["motp_m"].as_f64().unwrap();
        assert!(
            (mota - t.mota()).abs() < 1e-9,
            "seed {seed}: {mota} vs {}",
            t.mota()
        );
        assert!(
            (motp - t.motp_m()).abs() < 1e-6,
            "seed {seed}: {motp} vs {}",
            t.motp_m()
        );
        // IDF1 with the same match rule (d ≤ max_dist), an independent check beside TrackEval's.
        for (k, ours) in [("idf1", t.idf1()), ("idp", t.idp()), ("idr", t.idr())] {
            let theirs = v[k].as_f64().unwrap();
            assert!(
                (theirs - ours).abs() < 1e-9,
                "seed {seed}: {k} py-motmetrics {theirs} vs {ours}"
            );
        }
    }
}
