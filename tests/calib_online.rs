//! Online calibration on simulated presets, end to end: simulated ADC → RAD FFT → CFAR
//! detections + simulated camera detections → built-in CFD → block sampling → Up/Down RANSAC.
//! No truth enters the calibrators; the scoring uses truth evaluator-side.

mod calib_support;
mod calib_toy;

use calib_support::{SETUPS, median, run_scored, run_scored_with, score, simulate};
use calib_toy::walkers_frame;
use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
use shm_types::{Calibration, CameraDetections, RadarDetections};

/// Debug aid: with `RCMOT_CALIB_KEEP=<dir>` the recording is kept as `<dir>/<name>` for
/// `rcmot calibrate --recording`.
fn keep(dir: &std::path::Path, name: &str) {
    if let Ok(keep) = std::env::var("RCMOT_CALIB_KEEP") {
        let to = std::path::Path::new(&keep).join(name);
        let _ = std::fs::create_dir_all(&to);
        for f in [
            "radar.cfg",
            "adc.bin",
            "camera.csv",
            "gt.csv",
            "scenario.toml",
            "meta.json",
        ] {
            let _ = std::fs::copy(dir.join(f), to.join(f));
        }
    }
}

/// Median of the online CamToRad errors with `t0_s ≤ t < t1_s`.
fn window_median(series: &[(u64, f32)], t0_s: f64, t1_s: f64) -> f32 {
    let mut v: Vec<f32> = series
        .iter()
        .filter(|(t, _)| (*t as f64 * 1e-9) >= t0_s && (*t as f64 * 1e-9) < t1_s)
        .map(|x| x.1)
        .collect();
    median(&mut v)
}

#[test]
fn controlled_1_converges_without_truth() {
    let dir = tempfile::tempdir().unwrap();
    simulate("controlled-1", dir.path(), None);
    keep(dir.path(), "controlled-1");
    let run = run_scored(dir.path());
    eprintln!(
        "controlled-1: {} radar frames, {} detections, {} camera frames, {} scored camera detections",
        run.summary.radar_frames,
        run.summary.radar_detections,
        run.summary.camera_frames,
        run.scored.len()
    );
    eprintln!(
        "{:<22} {:>6} {:>5} {:>9} {:>12} {:>11} {:>11} {:>9}",
        "setup", "pairs", "est", "first_s", "RadToCam_px", "CamToRad_m", "RA_bins", "online_m"
    );
    let mut cart_updown = f32::NAN;
    for (i, (_, _, name)) in SETUPS.iter().enumerate() {
        let st = run.summary.calibrator_stats[i];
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
    assert!(
        run.summary.final_calibrations[0].is_some(),
        "no calibration estimated"
    );
    assert!(
        cart_updown <= 0.5,
        "median CamToRad {cart_updown} m > 0.5 m"
    );
}

#[test]
fn decalibration_is_detected_and_reconverges() {
    decalibration_check(&CalibConfig::default());
}

/// With `decal_min_window_pairs` (no knock declared against an immature estimate) the knock at
/// 15 s, against a mature estimate, is still detected and re-converged from.
#[test]
fn decalibration_is_detected_after_the_estimate_matures() {
    decalibration_check(&CalibConfig {
        decal_min_window_pairs: 200,
        ..Default::default()
    });
}

fn decalibration_check(base: &CalibConfig) {
    let dir = tempfile::tempdir().unwrap();
    simulate("decalibration", dir.path(), None);
    keep(dir.path(), "decalibration");
    let run = run_scored_with(dir.path(), base);
    let events = run.truth.decal_times_s();
    assert!(!events.is_empty(), "the preset has decalibration events");
    let t_e = events[0];
    let t_next = events.get(1).copied().unwrap_or(f64::INFINITY);
    let i = 0; // cartesian + Up/Down (the default)
    let online = &run.online[i];
    let before = window_median(online, t_e - 4.0, t_e);
    let just_after = window_median(online, t_e, t_e + 1.5);
    // Per-second medians after the event: when is the error back near the pre-event level?
    let mut recovered_at = None;
    let mut t = t_e.floor();
    let end = t_next.min(run.summary.camera_frames as f64 / 30.0);
    while t + 1.0 <= end {
        let m = window_median(online, t, t + 1.0);
        eprintln!("  t = {t:>4.0} s: CamToRad median {m:.3} m");
        if recovered_at.is_none() && t > t_e && m <= (1.5 * before).max(before + 0.3) {
            recovered_at = Some(t + 1.0 - t_e);
        }
        t += 1.0;
    }
    let reest: Vec<_> = run.estimates[i]
        .iter()
        .filter(|(_, f)| f & Calibration::FLAG_REESTIMATED != 0)
        .map(|(t, _)| *t as f64 * 1e-9)
        .collect();
    eprintln!(
        "decalibration at {t_e} s: error {before:.3} m before, {just_after:.3} m just after; \
         decalibrations detected {}; first re-estimate at {:?} s; back within 1.5x (or +0.3 m) of \
         the pre-event error {recovered_at:?} s after the event",
        run.summary.calibrator_stats[i].decalibrations,
        reest.first()
    );
    assert!(
        before.is_finite() && before < 1.0,
        "pre-event error {before} m"
    );
    assert!(
        just_after > before * 1.5,
        "the error did not rise: {before} → {just_after}"
    );
    assert!(
        run.summary.calibrator_stats[i].decalibrations >= 1,
        "decalibration not detected"
    );
    assert!(
        reest.first().is_some_and(|t| *t > t_e),
        "no re-estimate after the event"
    );
    let end_err = window_median(online, (end - 3.0).max(t_e), end);
    assert!(
        end_err <= (1.5 * before).max(before + 0.3),
        "not re-converged before the next event: {end_err} m vs {before} m"
    );
}

/// Frames `0..n`: (frame index, pairs in the window) of every estimate published.
fn estimates(cal: &mut OnlineCalibrator, n: u64) -> Vec<(u64, u32)> {
    let (mut r, mut c) = (
        Box::new(RadarDetections::EMPTY),
        Box::new(CameraDetections::EMPTY),
    );
    let mut out = Vec::new();
    for k in 0..n {
        walkers_frame(k, &mut r, &mut c);
        for e in [cal.on_camera(&c), cal.on_radar(&r)].into_iter().flatten() {
            out.push((k, e.window_pairs));
        }
    }
    out
}

/// `hold_initial` (docs/calibration.md, "Persistence and restart").
#[test]
fn a_persisted_calibration_is_held_until_the_window_is_as_mature() {
    let mature = {
        let mut cal = OnlineCalibrator::new(CalibConfig::default()).unwrap();
        estimates(&mut cal, 600);
        *cal.current().expect("an estimate from 20 s of walkers")
    };
    assert!(mature.window_pairs > 600, "{}", mature.window_pairs);
    let first = |hold: bool, initial: Calibration| {
        let mut cal = OnlineCalibrator::new(CalibConfig {
            hold_initial: hold,
            ..Default::default()
        })
        .unwrap();
        cal.set_initial(initial);
        let e = estimates(&mut cal, 900);
        (e.first().copied(), cal.current().map(|c| c.epoch))
    };
    let (Some((_, early)), _) = first(false, mature) else {
        panic!("no estimate without hold_initial")
    };
    assert!(early < mature.window_pairs / 2, "{early}");
    // An immature persisted calibration (fewer than decal_min_window_pairs) is not held.
    let immature = Calibration {
        window_pairs: CalibConfig::default().decal_min_window_pairs - 1,
        ..mature
    };
    assert_eq!(first(true, immature).0.map(|e| e.1), Some(early));
    let (Some((_, held)), epoch) = first(true, mature) else {
        panic!("no estimate in 30 s with hold_initial")
    };
    assert!(
        held >= mature.window_pairs,
        "{held} < {}",
        mature.window_pairs
    );
    // Later epochs continue from the persisted one.
    assert!(epoch.unwrap() > mature.epoch);
    // Where fewer objects pass than before, the hold ends after window_s of sensor time.
    let mut cal = OnlineCalibrator::new(CalibConfig {
        window_s: 10.0,
        ..Default::default()
    })
    .unwrap();
    cal.set_initial(Calibration {
        window_pairs: 1_000_000,
        ..mature
    });
    let (k, _) = estimates(&mut cal, 900)[0];
    assert!((300..400).contains(&k), "first estimate at frame {k}");
}
