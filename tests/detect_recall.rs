//! Detection recall and precision against ground truth on simulated recordings (`controlled-1`,
//! `urban-intersection`): a ground-truth object is found when a detection of the same frame lies
//! within 1.5 m (greedy nearest matching). Precision counts every detection, including real
//! static reflectors of the scenario (poles, parked cars, ground clutter) that have no
//! ground-truth entry, so it is a floor.

use rcmot_offline::detect_recording;
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_fft::FftOptions;
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use std::collections::HashMap;

const GATE_M: f32 = 1.5;

fn evaluate(preset: &str, seconds: f64) -> (f64, f64, usize, usize) {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(preset).unwrap();
    write_recording(
        &s,
        dir.path(),
        &RecordOptions {
            seconds: Some(seconds),
            seed: None,
        },
        &mut |_, _| {},
    )
    .unwrap();
    let mut gt: HashMap<u64, Vec<(f32, f32)>> = HashMap::new();
    for r in rcmot_recording::read_gt_csv(&dir.path().join("gt.csv")).unwrap() {
        gt.entry(r.frame).or_default().push((r.x, r.y));
    }
    let (mut n_gt, mut hit_gt, mut n_det, mut hit_det) = (0usize, 0usize, 0usize, 0usize);
    detect_recording(
        dir.path(),
        &DetectorConfig::default(),
        FftOptions::default(),
        None,
        |f| {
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
        },
    )
    .unwrap();
    let recall = hit_gt as f64 / n_gt.max(1) as f64;
    let precision = hit_det as f64 / n_det.max(1) as f64;
    eprintln!(
        "{preset}: recall {recall:.3} ({hit_gt}/{n_gt}), precision {precision:.3} ({hit_det}/{n_det} detections)"
    );
    (recall, precision, n_gt, n_det)
}

#[test]
fn recall_and_precision_on_controlled_1() {
    let (recall, precision, n_gt, _) = evaluate("controlled-1", 1.0);
    assert!(n_gt > 0);
    assert!(recall >= 0.7, "recall {recall}");
    assert!(precision >= 0.1, "precision {precision}");
}

#[test]
fn recall_and_precision_on_urban_intersection() {
    let (recall, precision, n_gt, _) = evaluate("urban-intersection", 1.0);
    assert!(n_gt > 0);
    assert!(recall >= 0.6, "recall {recall}");
    assert!(precision >= 0.1, "precision {precision}");
}
