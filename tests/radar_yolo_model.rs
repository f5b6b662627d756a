//! The shipped RadarYOLO-lite (`models/radar_yolo.onnx`, model card `models/radar_yolo.md`) on
//! radar frames it has never seen: the simulator renders seed 121 of four scenario presets — not
//! a training seed (1000+), not a tuning seed (1–10), not one of the model card's evaluation
//! seeds (101–120) — and rcmot's own radar chain (`rcmot_offline::detect_recording`: the live
//! file source, the FFT with the fused RA power map, `RadarDetector::detect_with_power` with
//! `backend = "yolo"` from `configs/radar_yolo.toml`) detects on them.
//!
//! Scored as the model card's numbers are (`tools/train/radar_yolo_eval.py`): a ground-truth
//! object inside the RA map counts; a detection matches it within 1.5 m (greedy, shortest pairs
//! first); precision counts every detection (static reflectors of the scenes have no ground
//! truth, so it is a floor); class accuracy is over matched pairs. The floors sit well under what
//! the model measures (printed with `--nocapture`), so a broken model, normalisation or decode
//! fails and a good model does not flake; the test is deterministic (simulator and model are).
//!
//! Also: a model of the wrong input layout, a wrong output shape and a missing file are refused
//! at start with errors naming the file.
//!
//! Needs ONNX Runtime (`ORT_DYLIB_PATH` or `.venv`): skipped with a note without it, a failure
//! when `CI` or `RCMOT_REQUIRE_ORT` is set.

mod ort_support;

use rcmot_offline::detect_recording;
use rcmot_radar_detect::yolo::RadarYoloConfig;
use rcmot_radar_detect::{Backend, DetectorConfig, RadarDetector};
use rcmot_radar_fft::FftOptions;
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use shm_types::{ObjectClass, RadCubeHeader};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The held-out seed.
const SEED: u64 = 121;
const SECONDS: f64 = 3.0;
const GATE_M: f32 = 1.5;
const PRESETS: [&str; 4] = [
    "campus-street",
    "controlled-1",
    "controlled-2",
    "urban-intersection",
];
/// Floors (measured values in the model card and printed by this test).
const RECALL_FLOOR: f64 = 0.6;
const PRECISION_FLOOR: f64 = 0.65;
const CLASS_ACCURACY_FLOOR: f64 = 0.85;
const PRESET_RECALL_FLOOR: f64 = 0.45;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The model's classes: the simulator's bus is the model's `truck`, a motorcycle its `bicycle`.
fn model_class(c: ObjectClass) -> ObjectClass {
    match c {
        ObjectClass::Bus => ObjectClass::Truck,
        ObjectClass::Motorcycle => ObjectClass::Bicycle,
        c => c,
    }
}

#[derive(Default, Debug)]
struct Score {
    truth: usize,
    found: usize,
    detections: usize,
    matched: usize,
    class_right: usize,
    err_m: f64,
}

impl Score {
    fn recall(&self) -> f64 {
        self.found as f64 / self.truth.max(1) as f64
    }
    fn precision(&self) -> f64 {
        self.matched as f64 / self.detections.max(1) as f64
    }
    fn class_accuracy(&self) -> f64 {
        self.class_right as f64 / self.matched.max(1) as f64
    }
}

/// Greedy matching, shortest pairs first: (truth, detection, distance).
fn greedy(truth: &[(f32, f32)], dets: &[(f32, f32)]) -> Vec<(usize, usize, f32)> {
    let mut pairs = Vec::new();
    for (i, t) in truth.iter().enumerate() {
        for (j, d) in dets.iter().enumerate() {
            let dist = ((t.0 - d.0).powi(2) + (t.1 - d.1).powi(2)).sqrt();
            if dist <= GATE_M {
                pairs.push((dist, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut ut, mut ud, mut out) = (vec![false; truth.len()], vec![false; dets.len()], vec![]);
    for (dist, i, j) in pairs {
        if !ut[i] && !ud[j] {
            ut[i] = true;
            ud[j] = true;
            out.push((i, j, dist));
        }
    }
    out
}

fn score_preset(cfg: &DetectorConfig, preset: &str) -> Score {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(preset).unwrap();
    write_recording(
        &s,
        dir.path(),
        &RecordOptions {
            seconds: Some(SECONDS),
            seed: Some(SEED),
        },
        &mut |_, _| {},
    )
    .unwrap();
    let mut gt: HashMap<u64, Vec<(f32, f32, ObjectClass)>> = HashMap::new();
    for r in rcmot_recording::read_gt_csv(&dir.path().join("gt.csv")).unwrap() {
        gt.entry(r.frame)
            .or_default()
            .push((r.x, r.y, model_class(r.class)));
    }
    let mut score = Score::default();
    detect_recording(dir.path(), cfg, FftOptions::default(), None, |f| {
        let h = f.header;
        let max_range = h.range_bins as f32 * h.range_resolution_m;
        // Objects inside the RA map (in front, within the range bins).
        let truth: Vec<_> = gt
            .get(&f.index)
            .map(|v| {
                v.iter()
                    .filter(|(x, y, _)| *y > 0.0 && x.hypot(*y) < max_range - h.range_resolution_m)
                    .copied()
                    .collect()
            })
            .unwrap_or_default();
        let dets = f.detections.as_slice();
        let m = greedy(
            &truth.iter().map(|t| (t.0, t.1)).collect::<Vec<_>>(),
            &dets.iter().map(|d| (d.x_m, d.y_m)).collect::<Vec<_>>(),
        );
        score.truth += truth.len();
        score.detections += dets.len();
        score.found += m.len();
        score.matched += m.len();
        for &(i, j, dist) in &m {
            score.err_m += dist as f64;
            if truth[i].2 == ObjectClass::from_u8(dets[j].class) {
                score.class_right += 1;
            }
        }
        true
    })
    .unwrap();
    score
}

#[test]
fn shipped_radar_yolo_detects_and_classifies_held_out_frames() {
    if !ort_support::ort_available() {
        return;
    }
    let cfg = DetectorConfig::from_file(root().join("configs/radar_yolo.toml")).unwrap();
    assert_eq!(cfg.backend, Backend::Yolo);
    let mut all = Score::default();
    for preset in PRESETS {
        let s = score_preset(&cfg, preset);
        eprintln!(
            "{preset}: recall {:.3} ({}/{}), precision {:.3} ({}/{}), class accuracy {:.3}, error {:.2} m",
            s.recall(),
            s.found,
            s.truth,
            s.precision(),
            s.matched,
            s.detections,
            s.class_accuracy(),
            s.err_m / s.matched.max(1) as f64
        );
        assert!(s.truth > 0, "{preset}: no ground truth in the map");
        assert!(
            s.recall() >= PRESET_RECALL_FLOOR,
            "{preset}: recall {:.3} < {PRESET_RECALL_FLOOR}",
            s.recall()
        );
        all.truth += s.truth;
        all.found += s.found;
        all.detections += s.detections;
        all.matched += s.matched;
        all.class_right += s.class_right;
        all.err_m += s.err_m;
    }
    eprintln!(
        "all: recall {:.3}, precision {:.3}, class accuracy {:.3} over {} objects",
        all.recall(),
        all.precision(),
        all.class_accuracy(),
        all.truth
    );
    assert!(all.recall() >= RECALL_FLOOR, "recall {:.3}", all.recall());
    assert!(
        all.precision() >= PRECISION_FLOOR,
        "precision {:.3}",
        all.precision()
    );
    assert!(
        all.class_accuracy() >= CLASS_ACCURACY_FLOOR,
        "class accuracy {:.3}",
        all.class_accuracy()
    );
}

fn yolo_config(model: &Path) -> DetectorConfig {
    let shipped = DetectorConfig::from_file(root().join("configs/radar_yolo.toml")).unwrap();
    let y = shipped.yolo.unwrap();
    DetectorConfig {
        backend: Backend::Yolo,
        yolo: Some(RadarYoloConfig {
            model: model.to_path_buf(),
            ..y
        }),
        ..DetectorConfig::default()
    }
}

fn header() -> RadCubeHeader {
    RadCubeHeader {
        range_bins: 256,
        azimuth_bins: 256,
        doppler_bins: 64,
        range_resolution_m: 0.2,
        velocity_resolution_mps: 0.1,
        wavelength_m: 0.0039,
        ..Default::default()
    }
}

#[test]
fn wrong_layout_wrong_output_and_missing_models_are_refused_by_name() {
    if !ort_support::ort_available() {
        return;
    }
    for (name, needle) in [
        ("fixtures/models/yolo_nhwc.onnx", "yolo_nhwc.onnx"),
        ("fixtures/models/yolo_bad_shape.onnx", "yolo_bad_shape.onnx"),
        ("models/no_such_radar_yolo.onnx", "no_such_radar_yolo.onnx"),
    ] {
        let e = RadarDetector::new(yolo_config(&root().join(name)), &header())
            .expect_err(name)
            .to_string();
        eprintln!("{name}: {e}");
        assert!(
            e.contains(needle),
            "{name}: error does not name the file: {e}"
        );
    }
}
