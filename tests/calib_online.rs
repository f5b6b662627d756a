//! Online calibration on simulated presets, end to end: simulated ADC → RAD FFT → CFAR
//! detections + simulated camera detections → built-in CFD → block sampling → Up/Down RANSAC.
//! No truth enters the calibrators; the scoring uses truth evaluator-side.

mod calib_support;

use calib_support::{SETUPS, median, run_scored, score, simulate};

#[test]
fn controlled_1_converges_without_truth() {
    let dir = tempfile::tempdir().unwrap();
    simulate("controlled-1", dir.path(), None);
    if let Ok(keep) = std::env::var("RCMOT_CALIB_KEEP") {
        // Debug aid: keep the recording for `rcmot calibrate --recording`.
        let _ = std::fs::create_dir_all(&keep);
        for f in ["radar.cfg", "adc.bin", "camera.csv", "gt.csv", "scenario.toml", "meta.json"] {
            let _ = std::fs::copy(dir.path().join(f), std::path::Path::new(&keep).join(f));
        }
    }
    let run = run_scored(dir.path());
    eprintln!(
        "controlled-1: {} radar frames, {} detections, {} camera frames, {} scored camera detections",
        run.summary.radar_frames,
        run.summary.radar_detections,
        run.summary.camera_frames,
        run.scored.len()
    );
    eprintln!("{:<22} {:>6} {:>5} {:>9} {:>12} {:>11} {:>11} {:>9}", "setup", "pairs", "est", "first_s", "RadToCam_px", "CamToRad_m", "RA_bins", "online_m");
    let mut cart_updown = f32::NAN;
    for (i, (_, _, name)) in SETUPS.iter().enumerate() {
        let st = run.summary.stats[i];
        let first = run.estimates[i].first().map(|e| e.0 as f64 * 1e-9);
        let mut online: Vec<f32> = run.online[i].iter().map(|x| x.1).collect();
        let (px, m, bins, n) = match run.summary.final_calibrations[i] {
            Some(c) => score(&c, &run.scored),
            None => (f32::NAN, f32::NAN, f32::NAN, 0),
        };
        eprintln!(
            "{name:<22} {:>6} {:>5} {:>9.2} {px:>12.2} {m:>11.3} {bins:>11.2} {:>9.3}   (n={n})",
            st.pairs,
            run.estimates[i].len(),
            first.unwrap_or(f64::NAN),
            median(&mut online)
        );
        if i == 0 {
            cart_updown = m;
        }
    }
    assert!(run.summary.final_calibrations[0].is_some(), "no calibration estimated");
    assert!(cart_updown <= 0.5, "median CamToRad {cart_updown} m > 0.5 m");
}
