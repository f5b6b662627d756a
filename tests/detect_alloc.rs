//! The per-frame radar detection path allocates nothing: a counting global allocator around
//! `RadarDetector::detect` (map from the cube) and `RadarDetector::detect_with_power` (the
//! pipeline's path, map from the FFT) after the first frame, and around the FFT's
//! `RadFft::process_with_power` that produces cube and map; with `[tdm] refine` and the FFT's
//! `doppler_compensation` as well.

mod detect_common;

mod alloc_counter;

/// Allocations made by this thread while `f` runs (per thread: the harness printing the other
/// test's result once counted 7 allocations into the FFT's window with a process-wide count).
fn counted(f: impl FnOnce()) -> u64 {
    let c = alloc_counter::count_this_thread(f);
    c.allocs + c.loan_rcs
}

#[test]
fn detect_allocates_nothing_per_frame() {
    use rcmot_radar_detect::{CfarKind, DetectorConfig, RadarDetector};
    let mut h = detect_common::header(128, 128, 32);
    // The default profile's layout, so that `[tdm] refine` has a refiner to run.
    assert!(h.set_tdm_layout(&[0, 0, 0, 0, 2, 2, 2, 2], 3));
    let mut cube = detect_common::noise_cube(&h, 3);
    for (r, a) in [(20.0, 30.0), (50.0, 64.0), (90.0, 100.0)] {
        detect_common::add_target(&h, &mut cube, r, a, 10.0, 80.0);
    }
    for (kind, refine) in [
        (CfarKind::Ca, false),
        (CfarKind::Os, false),
        (CfarKind::Ca, true),
    ] {
        let mut cfg = DetectorConfig::default();
        cfg.cfar.kind = kind;
        cfg.tdm.refine = refine;
        let mut det = RadarDetector::new(cfg, &h).unwrap();
        let mut out = Box::new(shm_types::RadarDetections::EMPTY);
        det.detect(&h, &cube, &mut out).unwrap();
        assert!(out.count >= 3, "{kind:?}: {:?}", det.last_stats());
        let power = det.power().to_vec();
        let n_allocs = counted(|| {
            for _ in 0..3 {
                det.detect(&h, &cube, &mut out).unwrap();
            }
        });
        assert_eq!(n_allocs, 0, "{kind:?}: allocations in detect()");
        let n = out.count;
        let n_allocs = counted(|| {
            for _ in 0..3 {
                det.detect_with_power(&h, &cube, &power, &mut out).unwrap();
            }
        });
        assert_eq!(n_allocs, 0, "{kind:?}: allocations in detect_with_power()");
        assert_eq!(out.count, n, "{kind:?}: same detections from the same map");
    }
}

#[test]
fn fft_with_power_allocates_nothing_per_frame() {
    use rcmot_radar_fft::{FftOptions, RadFft};
    let cfg = rcmot_radar::RadarConfig::parse(
        include_str!("../configs/radar/awr1843_rad256.cfg"),
        "awr1843_rad256.cfg",
    )
    .unwrap();
    for compensation in [false, true] {
        let opts = FftOptions {
            azimuth_bins: 64,
            doppler_compensation: compensation,
            ..FftOptions::default()
        };
        let mut fft = RadFft::new(&cfg, opts).unwrap();
        let adc: Vec<shm_types::CI16> = (0..cfg.adc_frame_len())
            .map(|i| shm_types::CI16 {
                re: (i % 2001) as i16 - 1000,
                im: (i % 1701) as i16 - 850,
            })
            .collect();
        let mut cube = vec![shm_types::C32::default(); fft.output_len()];
        let mut power = vec![0f32; fft.power_len()];
        fft.process_with_power_into(&adc, &mut cube, &mut power)
            .unwrap();
        let n_allocs = counted(|| {
            for _ in 0..2 {
                fft.process_with_power_into(&adc, &mut cube, &mut power)
                    .unwrap();
            }
        });
        assert_eq!(
            n_allocs, 0,
            "allocations in process_with_power() (compensation {compensation})"
        );
        assert!(power.iter().all(|p| p.is_finite() && *p >= 0.0));
    }
}
