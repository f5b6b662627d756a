//! Tracking on simulated presets through the offline pipeline (`rcmot_offline::replay`: the live
//! stage structs, ADC → FFT with RA power → CFAR → online calibration → TrackNode), scored with
//! `rcmot_eval` against gt.csv.
//!
//! These simulate and replay several hundred radar frames each: they are `#[ignore]`d in the
//! README test command and meant for `cargo test --release -p rcmot-workspace --test
//! track_scenarios -- --ignored`, which `.ci/run` runs after the test command. Same checks as
//! issue 6.

use rcmot_eval::{EvalConfig, Object, evaluate};
use rcmot_offline::{ReplayOutput, TrackerSetup, replay};
use rcmot_recording::read_gt_csv;
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use rcmot_track::TrackConfig;
use std::collections::HashMap;
use std::path::Path;

fn simulate(preset: &str, seconds: f64, seed: u64, dir: &Path) {
    let s = Scenario::load(preset).unwrap();
    let opts = RecordOptions {
        seconds: Some(seconds),
        seed: Some(seed),
    };
    write_recording(&s, dir, &opts, &mut |_, _| {}).unwrap();
}

fn run(dir: &Path, initial: Option<shm_types::Calibration>) -> ReplayOutput {
    let setup = TrackerSetup {
        config: TrackConfig::default(),
        use_cfd: true,
        initial,
        cfd_model: None,
    };
    replay(dir, setup, Default::default(), &mut |_, _| {}).unwrap()
}

#[test]
#[ignore = "slow: whole chain; run with --release -- --ignored"]
fn replay_is_deterministic() {
    let d = tempfile::tempdir().unwrap();
    simulate("controlled-2", 4.0, 3, d.path());
    let a = run(d.path(), None);
    let b = run(d.path(), None);
    assert!(!a.tracks[0].is_empty());
    assert_eq!(a.tracks, b.tracks);
    assert_eq!(a.detections_csv, b.detections_csv);
    assert_eq!(a.calibration, b.calibration);
}

/// Mean over three seeds: one 24 s run's FNR varies by about ±0.01 from seed to seed, as much
/// as the difference this compares.
#[test]
#[ignore = "slow: whole chain; run with --release -- --ignored"]
fn fusion_misses_less_than_radar_on_controlled_1() {
    let (mut radar, mut fusion) = (0.0, 0.0);
    for seed in 1..=3 {
        let d = tempfile::tempdir().unwrap();
        simulate("controlled-1", 24.0, seed, d.path());
        let r = run(d.path(), None);
        assert!(r.calibration.is_some(), "the online calibration converged");
        let gt = Object::from_rows(&read_gt_csv(&d.path().join("gt.csv")).unwrap());
        let eval = |k: usize| {
            evaluate(
                &gt,
                &Object::from_rows(&r.tracks[k]),
                &EvalConfig::default(),
            )
            .unwrap()
            .total
        };
        let (rm, fm) = (eval(0), eval(2));
        eprintln!(
            "seed {seed}: radar FNR {:.4} MOTA {:.4}; fusion FNR {:.4} MOTA {:.4}",
            rm.fnr(),
            rm.mota(),
            fm.fnr(),
            fm.mota()
        );
        radar += rm.fnr() / 3.0;
        fusion += fm.fnr() / 3.0;
    }
    assert!(
        fusion < radar,
        "mean fusion FNR {fusion} vs radar FNR {radar}"
    );
}

/// What happened to each object tracked just before the outage.
struct OutageIds {
    /// `(object, class, kept)`: kept = the fusion track matched to it (nearest within 2 m)
    /// 0.5 s before the outage is the one matched 1.5 s after it.
    objects: Vec<(u64, shm_types::ObjectClass, bool)>,
    /// Objects matched to a fusion track half-way through the outage.
    during: usize,
}

fn outage_ids(preset: &str, start_s: f64, end_s: f64, seed: u64) -> OutageIds {
    let d = tempfile::tempdir().unwrap();
    simulate(preset, end_s + 3.0, seed, d.path());
    // Warm start, as the calibrate process does from its persisted calibration.json: first
    // session estimates it, second session starts with it.
    let first = run(d.path(), None);
    let calib = first
        .calibration
        .expect("a calibration from the first session");
    let r = run(d.path(), Some(calib));
    let gt = read_gt_csv(&d.path().join("gt.csv")).unwrap();
    let period_s = 1.0 / 30.0;
    let frame_at = |t: f64| (t / period_s).round() as u64;
    // Object → fusion track, one-to-one, nearest pairs first, within 2 m: a walker next to
    // the car cannot borrow the car's track.
    let matched = |frame: u64| -> HashMap<u64, u64> {
        let mut pairs: Vec<(f32, u64, u64)> = Vec::new();
        for g in gt.iter().filter(|g| g.frame == frame) {
            for t in r.tracks[2].iter().filter(|t| t.frame == frame) {
                let d = (t.x - g.x).hypot(t.y - g.y);
                if d < 2.0 {
                    pairs.push((d, g.id, t.id));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut m = HashMap::new();
        let mut taken = std::collections::HashSet::new();
        for (_, g, t) in pairs {
            if !m.contains_key(&g) && taken.insert(t) {
                m.insert(g, t);
            }
        }
        m
    };
    let before = matched(frame_at(start_s - 0.5));
    let during = matched(frame_at(0.5 * (start_s + end_s))).len();
    let after_frame = frame_at(end_s + 1.5);
    let after = matched(after_frame);
    let class_of: HashMap<u64, _> = gt.iter().map(|g| (g.id, g.class)).collect();
    let mut objs: Vec<_> = before.iter().collect();
    objs.sort();
    let objects = objs
        .into_iter()
        .filter(|(obj, _)| {
            // An object gone from the scene by then is not a lost identity.
            let present = gt.iter().any(|g| g.frame == after_frame && g.id == **obj);
            if !present {
                eprintln!("{preset} seed {seed}: object {obj} has left the scene after the outage");
            }
            present
        })
        .map(|(obj, id)| {
            let class = class_of[obj];
            let id_after = after.get(obj);
            eprintln!(
                "{preset} seed {seed}: object {obj} ({class:?}): track {id} before, {id_after:?} after"
            );
            (*obj, class, id_after == Some(id))
        })
        .collect();
    OutageIds { objects, during }
}

/// For every object present just before and just after the outage, pedestrian or car, the
/// fusion track matched to it (nearest within 2 m) before and after is the same track.
fn keeps_ids_through_outage(preset: &str, start_s: f64, end_s: f64) {
    let o = outage_ids(preset, start_s, end_s, 1);
    let cars = o
        .objects
        .iter()
        .filter(|(_, c, _)| *c == shm_types::ObjectClass::Car)
        .count();
    assert!(
        o.objects.len() >= 2 && cars >= 1,
        "{preset}: {} objects tracked before the outage, {cars} cars",
        o.objects.len()
    );
    let changed: Vec<_> = o.objects.iter().filter(|(_, _, kept)| !kept).collect();
    assert!(
        changed.is_empty(),
        "{preset}: objects {changed:?} changed track id across the outage (or lost it)"
    );
    assert!(
        o.during > 0,
        "{preset}: fusion keeps tracking during the outage"
    );
}

#[test]
#[ignore = "slow: whole chain; run with --release -- --ignored"]
fn fusion_keeps_ids_through_a_camera_outage() {
    keeps_ids_through_outage("camera-failure", 10.0, 20.0);
}

#[test]
#[ignore = "slow: whole chain; run with --release -- --ignored"]
fn fusion_keeps_ids_through_a_radar_outage() {
    keeps_ids_through_outage("radar-failure", 10.0, 20.0);
}

/// Seeds 1–5 of both outage presets (35 object–outage pairs): every car keeps its id, and at
/// most one object in all loses it (on camera-failure seed 5 the third walker turns round 0.6 m
/// from the passing car and the radar merges the two; docs/tracking.md).
///
/// `RCMOT_OUTAGE_SEEDS=A-B` runs seeds A..=B instead, with the same assertions — a measurement
/// on other seeds (the held-out 101–110 fail it: docs/tracking.md, session 12). The lost
/// objects are printed either way.
#[test]
#[ignore = "slow: whole chain; run with --release -- --ignored"]
fn ids_through_outages_over_five_seeds() {
    let seeds = match std::env::var("RCMOT_OUTAGE_SEEDS") {
        Ok(v) => {
            let (a, b) = v
                .split_once('-')
                .and_then(|(a, b)| Some((a.trim().parse::<u64>().ok()?, b.trim().parse().ok()?)))
                .unwrap_or_else(|| panic!("RCMOT_OUTAGE_SEEDS={v:?}: expected A-B, e.g. 101-110"));
            a..=b
        }
        Err(_) => 1..=5,
    };
    let mut lost = Vec::new();
    let mut pairs = 0;
    for preset in ["camera-failure", "radar-failure"] {
        for seed in seeds.clone() {
            for (obj, class, kept) in outage_ids(preset, 10.0, 20.0, seed).objects {
                pairs += 1;
                if !kept {
                    lost.push((preset, seed, obj, class));
                }
            }
        }
    }
    eprintln!(
        "{} of {pairs} object-outage pairs lost their id: {lost:?}",
        lost.len()
    );
    let cars: Vec<_> = lost
        .iter()
        .filter(|l| l.3 == shm_types::ObjectClass::Car)
        .collect();
    assert!(
        pairs >= 30,
        "only {pairs} objects tracked before the outages"
    );
    assert!(cars.is_empty(), "cars lost their id: {cars:?}");
    assert!(
        lost.len() <= 1,
        "{} of {pairs} lost their id: {lost:?}",
        lost.len()
    );
}
