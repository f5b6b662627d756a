//! CFAR on synthetic RAD cubes: single/double targets within 1 bin, separation, empirical
//! false-alarm rate vs the configured Pfa, overflow accounting, bad input.

mod detect_common;

use detect_common::{add_target, header, noise_cube};
use rcmot_radar_detect::{CfarKind, DetectError, DetectorConfig, RadarDetector};
use shm_types::{C32, MAX_RADAR_DETECTIONS, RadCubeHeader, RadarDetections};

fn iid_config(kind: CfarKind, pfa: f64, looks: f64) -> DetectorConfig {
    let mut c = DetectorConfig::default();
    c.cfar.kind = kind;
    c.cfar.pfa = pfa;
    c.cfar.noise_looks = looks;
    c
}

fn bins(h: &RadCubeHeader, d: &shm_types::RadarDetection) -> (f32, f32) {
    let r = d.range_m / h.range_resolution_m;
    let a = d.azimuth_rad.sin() * h.azimuth_bins as f32 / 2.0 + h.azimuth_bins as f32 / 2.0;
    (r, a)
}

fn run(
    cfg: DetectorConfig,
    h: &RadCubeHeader,
    cube: &[C32],
) -> (Box<RadarDetections>, RadarDetector) {
    let mut det = RadarDetector::new(cfg, h).unwrap();
    let mut out = Box::new(RadarDetections::EMPTY);
    det.detect(h, cube, &mut out).unwrap();
    (out, det)
}

#[test]
fn single_target_within_one_bin() {
    let h = header(256, 256, 64);
    for (seed, (r0, a0, d0)) in [
        (1u64, (100.3, 150.6, 40.2)),
        (2, (30.8, 90.2, 20.0)),
        (3, (200.0, 128.0, 32.0)),
    ] {
        let mut cube = noise_cube(&h, seed);
        add_target(&h, &mut cube, r0, a0, d0, 150.0);
        for kind in [CfarKind::Ca, CfarKind::Os] {
            let (out, det) = run(iid_config(kind, 1e-6, 64.0), &h, &cube);
            let dets = out.as_slice();
            assert!(
                !dets.is_empty(),
                "{kind:?} seed {seed}: no detection; stats {:?}",
                det.last_stats()
            );
            let (r, a) = bins(&h, &dets[0]);
            assert!(
                (r - r0 as f32).abs() <= 1.0,
                "{kind:?}: range bin {r} vs {r0}"
            );
            assert!(
                (a - a0 as f32).abs() <= 1.0,
                "{kind:?}: azimuth bin {a} vs {a0}"
            );
            let v_true = (d0 as f32 - 32.0) * h.velocity_resolution_mps;
            assert!(
                (dets[0].velocity_mps - v_true).abs() <= h.velocity_resolution_mps,
                "velocity {} vs {v_true}",
                dets[0].velocity_mps
            );
            assert!(dets[0].snr_db > 10.0, "snr {}", dets[0].snr_db);
            assert!((dets[0].x_m - dets[0].range_m * dets[0].azimuth_rad.sin()).abs() < 1e-4);
            assert!(dets[0].feature.iter().all(|f| f.is_finite()));
            assert!(
                dets.len() <= 2,
                "{kind:?}: {} detections for one target",
                dets.len()
            );
        }
    }
}

#[test]
fn double_targets_are_separated() {
    let h = header(256, 256, 64);
    // Same range, 64 azimuth bins apart (two main-lobe widths), different Doppler.
    let mut cube = noise_cube(&h, 11);
    add_target(&h, &mut cube, 80.0, 96.0, 40.0, 150.0);
    add_target(&h, &mut cube, 80.0, 160.0, 24.0, 100.0);
    let (out, _) = run(iid_config(CfarKind::Ca, 1e-6, 64.0), &h, &cube);
    let found: Vec<_> = out.as_slice().iter().map(|d| bins(&h, d)).collect();
    for (r0, a0) in [(80.0, 96.0), (80.0, 160.0)] {
        assert!(
            found
                .iter()
                .any(|&(r, a)| (r - r0).abs() <= 1.0 && (a - a0).abs() <= 1.0),
            "target at ({r0}, {a0}) not found in {found:?}"
        );
    }
    // Same azimuth, 8 range bins apart.
    let mut cube = noise_cube(&h, 12);
    add_target(&h, &mut cube, 60.0, 128.0, 36.0, 150.0);
    add_target(&h, &mut cube, 68.0, 128.0, 36.0, 120.0);
    let (out, _) = run(iid_config(CfarKind::Ca, 1e-6, 64.0), &h, &cube);
    let found: Vec<_> = out.as_slice().iter().map(|d| bins(&h, d)).collect();
    for r0 in [60.0, 68.0] {
        assert!(
            found
                .iter()
                .any(|&(r, a)| (r - r0).abs() <= 1.0 && (a - 128.0).abs() <= 1.0),
            "target at range bin {r0} not found in {found:?}"
        );
    }
}

fn false_alarm_rate(kind: CfarKind, pfa: f64, frames: u64) -> (f64, f64) {
    let h = header(128, 128, 32);
    let mut det = RadarDetector::new(iid_config(kind, pfa, 32.0), &h).unwrap();
    let mut out = Box::new(RadarDetections::EMPTY);
    let (lo, hi) = det.cfar_rows();
    let cells = ((hi - lo) * 128) as f64 * frames as f64;
    let mut hits = 0u64;
    for f in 0..frames {
        let cube = noise_cube(&h, 1000 + f);
        det.detect(&h, &cube, &mut out).unwrap();
        hits += det.last_stats().cfar_cells as u64;
    }
    (hits as f64 / cells, cells)
}

#[test]
fn ca_false_alarm_rate_matches_pfa() {
    for pfa in [1e-3, 1e-4] {
        let (rate, cells) = false_alarm_rate(CfarKind::Ca, pfa, 24);
        eprintln!("CA pfa {pfa:e}: measured {rate:.3e} over {cells} cells");
        assert!(
            rate > pfa / 2.0 && rate < pfa * 2.0,
            "CA: Pfa {pfa:e}, measured {rate:e}"
        );
    }
}

#[test]
fn os_false_alarm_rate_matches_pfa() {
    let pfa = 1e-3;
    let (rate, cells) = false_alarm_rate(CfarKind::Os, pfa, 12);
    eprintln!("OS pfa {pfa:e}: measured {rate:.3e} over {cells} cells");
    assert!(
        rate > pfa / 2.0 && rate < pfa * 2.0,
        "OS: Pfa {pfa:e}, measured {rate:e}"
    );
}

#[test]
fn overflow_is_counted_not_truncated_silently() {
    let h = header(256, 256, 64);
    let mut cube = noise_cube(&h, 5);
    let mut n = 0;
    let mut d = 4.0;
    for r in (12..236).step_by(8) {
        for a in [40.0, 128.0, 216.0] {
            add_target(&h, &mut cube, r as f64, a, d, 40.0);
            d = if d > 58.0 { 4.0 } else { d + 3.0 };
            n += 1;
        }
    }
    assert!(n > MAX_RADAR_DETECTIONS);
    let (out, det) = run(iid_config(CfarKind::Ca, 1e-6, 64.0), &h, &cube);
    assert_eq!(out.count as usize, MAX_RADAR_DETECTIONS);
    let total = out.count as usize + out.overflow as usize;
    assert!(
        total >= n - 4 && total <= n + 4,
        "{total} objects for {n} targets, stats {:?}",
        det.last_stats()
    );
    // Strongest first.
    let p: Vec<f32> = out.as_slice().iter().map(|d| d.peak_power_db).collect();
    assert!(p.windows(2).all(|w| w[0] >= w[1]));
}

#[test]
fn near_range_rows_are_ignored() {
    let h = header(128, 128, 32);
    let mut cube = noise_cube(&h, 6);
    // Strong DC leakage in range bins 0..2.
    for r in 0..3 {
        for a in 0..128 {
            for d in 0..32 {
                cube[h.index(r, a, d)] = C32::new(1000.0, 0.0);
            }
        }
    }
    let (out, _) = run(iid_config(CfarKind::Ca, 1e-6, 32.0), &h, &cube);
    assert!(
        out.as_slice().iter().all(|d| d.range_m >= 0.6 - 0.2),
        "{:?}",
        out.as_slice().iter().map(|d| d.range_m).collect::<Vec<_>>()
    );
}

#[test]
fn bad_input_is_a_clear_error() {
    let h = header(64, 64, 16);
    let mut det = RadarDetector::new(DetectorConfig::default(), &h).unwrap();
    let mut out = Box::new(RadarDetections::EMPTY);
    let mut cube = noise_cube(&h, 7);
    cube[h.index(10, 20, 3)].re = f32::NAN;
    let e = det.detect(&h, &cube, &mut out).unwrap_err();
    assert!(
        matches!(
            e,
            DetectError::NotFinite {
                range_bin: 10,
                azimuth_bin: 20,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("range bin 10"), "{e}");
    let e = det.detect(&h, &[], &mut out).unwrap_err();
    assert!(matches!(e, DetectError::EmptyFrame { .. }), "{e}");
    let h2 = header(64, 32, 16);
    let e = det.detect(&h2, &cube[..h2.len()], &mut out).unwrap_err();
    assert!(matches!(e, DetectError::Shape { .. }), "{e}");
    let e = det.detect(&h, &cube[..100], &mut out).unwrap_err();
    assert!(matches!(e, DetectError::Shape { .. }), "{e}");
    assert!(RadarDetector::new(DetectorConfig::default(), &header(0, 64, 16)).is_err());
    // A zero cube is valid and gives nothing.
    let zero = vec![C32::default(); h.len()];
    det.detect(&h, &zero, &mut out).unwrap();
    assert_eq!(out.count, 0);
}

#[test]
fn features_do_not_depend_on_absolute_power() {
    let h = header(128, 128, 32);
    let mut a = vec![C32::default(); h.len()];
    let mut b = vec![C32::default(); h.len()];
    add_target(&h, &mut a, 50.0, 70.0, 20.0, 10.0);
    add_target(&h, &mut b, 50.0, 70.0, 20.0, 1000.0);
    let n = noise_cube(&h, 9);
    for (x, y) in a.iter_mut().zip(&n) {
        x.re += 0.01 * y.re;
        x.im += 0.01 * y.im;
    }
    for (x, y) in b.iter_mut().zip(&n) {
        x.re += 1.0 * y.re;
        x.im += 1.0 * y.im;
    }
    let (oa, _) = run(iid_config(CfarKind::Ca, 1e-6, 32.0), &h, &a);
    let (ob, _) = run(iid_config(CfarKind::Ca, 1e-6, 32.0), &h, &b);
    let (fa, fb) = (
        &oa.as_slice()[0].feature[..96],
        &ob.as_slice()[0].feature[..96],
    );
    let dot: f32 = fa.iter().zip(fb).map(|(x, y)| x * y).sum();
    let na: f32 = fa.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = fb.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!(dot / (na * nb) > 0.95, "cosine {}", dot / (na * nb));
}

#[test]
fn a_given_power_map_gives_the_same_detections_and_is_checked() {
    let h = header(128, 128, 32);
    let mut cube = noise_cube(&h, 11);
    for (r, a, d) in [(20.0, 30.0, 8.0), (60.0, 64.0, 20.0), (100.0, 100.0, 12.0)] {
        add_target(&h, &mut cube, r, a, d, 80.0);
    }
    let mut det = RadarDetector::new(iid_config(CfarKind::Ca, 1e-6, 32.0), &h).unwrap();
    let mut from_cube = Box::new(RadarDetections::EMPTY);
    det.detect(&h, &cube, &mut from_cube).unwrap();
    assert!(from_cube.count >= 3, "{:?}", det.last_stats());
    // The map as the FFT stage computes it (split re/im order of summation, not the
    // detector's): same detections, values equal up to float rounding.
    let dbins = h.doppler_bins as usize;
    let power: Vec<f32> = cube
        .chunks_exact(dbins)
        .map(|c| c.iter().map(|v| v.re * v.re + v.im * v.im).sum())
        .collect();
    let mut fused = Box::new(RadarDetections::EMPTY);
    det.detect_with_power(&h, &cube, &power, &mut fused)
        .unwrap();
    assert_eq!(fused.count, from_cube.count);
    for (a, b) in fused.as_slice().iter().zip(from_cube.as_slice()) {
        assert_eq!(
            (
                a.range_bin_lo,
                a.range_bin_hi,
                a.azimuth_bin_lo,
                a.azimuth_bin_hi
            ),
            (
                b.range_bin_lo,
                b.range_bin_hi,
                b.azimuth_bin_lo,
                b.azimuth_bin_hi
            )
        );
        assert!(
            (a.range_m - b.range_m).abs() < 1e-3,
            "{} vs {}",
            a.range_m,
            b.range_m
        );
        assert!((a.azimuth_rad - b.azimuth_rad).abs() < 1e-4);
        assert_eq!(a.velocity_mps, b.velocity_mps);
        assert!((a.snr_db - b.snr_db).abs() < 1e-3);
    }
    // Bad maps: a NaN names its cell, a wrong length is a shape error.
    let mut bad = power.clone();
    bad[h.index(7, 9, 0) / dbins] = f32::NAN;
    let e = det
        .detect_with_power(&h, &cube, &bad, &mut fused)
        .unwrap_err();
    assert!(
        matches!(
            e,
            DetectError::NotFinite {
                range_bin: 7,
                azimuth_bin: 9,
                ..
            }
        ),
        "{e}"
    );
    bad[h.index(7, 9, 0) / dbins] = f32::INFINITY;
    assert!(matches!(
        det.detect_with_power(&h, &cube, &bad, &mut fused),
        Err(DetectError::NotFinite { .. })
    ));
    let e = det
        .detect_with_power(&h, &cube, &power[..100], &mut fused)
        .unwrap_err();
    assert!(matches!(e, DetectError::PowerShape { got: 100, .. }), "{e}");
    assert_eq!(fused.count, 0, "a rejected frame leaves no detections");
}
