//! Detection recall and precision against ground truth on simulated recordings (`controlled-1`,
//! `urban-intersection`, 5 s = 150 frames each): a ground-truth object is found when a detection
//! of the same frame lies within 1.5 m (greedy nearest matching). Precision counts every
//! detection, including real static reflectors of the scenario (poles, parked cars, ground
//! clutter) that have no ground-truth entry, so it is a floor. The default detector (`[tdm]
//! refine` on since session 16) and `configs/radar_detect_no_tdm.toml` are both held to the
//! floors; docs/bench/detection.md has the measured values of both.

use rcmot_offline::detect_recording;
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_fft::FftOptions;
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use std::collections::HashMap;
use std::path::Path;

const GATE_M: f32 = 1.5;
const SECONDS: f64 = 5.0;

fn no_tdm() -> DetectorConfig {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/radar_detect_no_tdm.toml");
    let c = DetectorConfig::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(!c.tdm.refine);
    c
}

/// `SECONDS` of `preset` (default seed), simulated once for every detector config checked on it.
fn record(preset: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(preset).unwrap();
    write_recording(
        &s,
        dir.path(),
        &RecordOptions {
            seconds: Some(SECONDS),
            seed: None,
        },
        &mut |_, _| {},
    )
    .unwrap();
    dir
}

fn evaluate(dir: &Path, preset: &str, cfg: &DetectorConfig) -> (f64, f64, usize, usize) {
    let mut gt: HashMap<u64, Vec<(f32, f32)>> = HashMap::new();
    for r in rcmot_recording::read_gt_csv(&dir.join("gt.csv")).unwrap() {
        gt.entry(r.frame).or_default().push((r.x, r.y));
    }
    let (mut n_gt, mut hit_gt, mut n_det, mut hit_det) = (0usize, 0usize, 0usize, 0usize);
    detect_recording(dir, cfg, FftOptions::default(), None, |f| {
        let dets: Vec<(f32, f32)> = f
            .detections
            .as_slice()
            .iter()
            .map(|d| (d.x_m, d.y_m))
            .collect();
        let truth = gt.get(&f.index).cloned().unwrap_or_default();
        let mut used = vec![false; dets.len()];
        for &(gx, gy) in &truth {
            let best = dets
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, &(x, y))| (i, ((x - gx).powi(2) + (y - gy).powi(2)).sqrt()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, d)) = best
                && d <= GATE_M
            {
                used[i] = true;
                hit_gt += 1;
            }
        }
        n_gt += truth.len();
        n_det += dets.len();
        hit_det += used.iter().filter(|u| **u).count();
        true
    })
    .unwrap();
    let recall = hit_gt as f64 / n_gt.max(1) as f64;
    let precision = hit_det as f64 / n_det.max(1) as f64;
    eprintln!(
        "{preset} (refine {}): recall {recall:.3} ({hit_gt}/{n_gt}), precision {precision:.3} ({hit_det}/{n_det} detections)",
        cfg.tdm.refine
    );
    (recall, precision, n_gt, n_det)
}

/// Both shipped detector configs on one recording of `preset`.
fn check(preset: &str, min_recall: f64) {
    let dir = record(preset);
    for cfg in [DetectorConfig::default(), no_tdm()] {
        let (recall, precision, n_gt, _) = evaluate(dir.path(), preset, &cfg);
        assert!(n_gt > 0);
        assert!(
            recall >= min_recall,
            "{preset} (refine {}): recall {recall:.3} < {min_recall}",
            cfg.tdm.refine
        );
        assert!(precision >= 0.1, "{preset}: precision {precision:.3}");
    }
}

// Floors under the values measured on 2026-12-25 (docs/bench/detection.md): controlled-1 0.787
// (refine) / 0.807 (not), urban-intersection 0.707 / 0.751.
#[test]
fn recall_and_precision_on_controlled_1() {
    check("controlled-1", 0.72);
}

#[test]
fn recall_and_precision_on_urban_intersection() {
    check("urban-intersection", 0.62);
}
