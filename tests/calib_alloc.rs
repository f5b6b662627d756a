//! The calibrator's per-frame path (alignment, built-in CFD, window, decalibration check, and a
//! fit attempt that finds too few pairs) allocates nothing: counting allocator
//! (`tests/alloc_counter`), this thread.

mod alloc_counter;

use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
use shm_types::{CameraDetection, CameraDetections, ObjectClass, RadarDetection, RadarDetections};

/// Three objects walking in front of a toy pinhole camera at the radar origin.
fn frame(k: u64, r: &mut RadarDetections, c: &mut CameraDetections) {
    let t = k * 33_333_333;
    let ts = t as f32 * 1e-9;
    r.clear();
    c.clear();
    r.frame.t_capture_ns = t;
    c.frame.t_capture_ns = t;
    c.image_width = 640;
    c.image_height = 480;
    for (i, (x0, y0, vx, vy)) in [
        (-3.0f32, 6.0f32, 0.8f32, 0.3f32),
        (1.0, 12.0, -0.5, 0.9),
        (4.0, 18.0, 0.2, -1.2),
    ]
    .into_iter()
    .enumerate()
    {
        let (x, y) = (x0 + vx * (ts % 4.0), y0 + vy * (ts % 4.0));
        let range = x.hypot(y);
        r.push(RadarDetection {
            range_m: range,
            azimuth_rad: x.atan2(y),
            x_m: x,
            y_m: y,
            velocity_mps: (x * vx + y * vy) / range,
            snr_db: 20.0 + i as f32,
            ..RadarDetection::ZERO
        });
        let (u, v, h) = (320.0 + 500.0 * x / y, 240.0 + 750.0 / y, 850.0 / y);
        c.push(CameraDetection::from_box(
            ObjectClass::Person,
            0.9,
            [u - 0.2 * h, v - h, u + 0.2 * h, v],
        ));
    }
}

#[test]
fn per_frame_path_allocates_nothing() {
    let cfg = CalibConfig {
        min_pairs: 100_000, // every fit attempt stops early: the fit itself is not per frame
        ..Default::default()
    };
    let mut cal = OnlineCalibrator::new(cfg).unwrap();
    let mut r = Box::new(RadarDetections::EMPTY);
    let mut c = Box::new(CameraDetections::EMPTY);
    for k in 0..120 {
        frame(k, &mut r, &mut c);
        let _ = cal.on_camera(&c);
        let _ = cal.on_radar(&r);
    }
    // This thread only (the calibrator runs inline): with a global count, a slow machine once
    // saw 4 allocations of another thread, most likely the harness's (CI run of 2026-12-25;
    // the same code passed twice before).
    let n = alloc_counter::count_this_thread(|| {
        for k in 120..420 {
            frame(k, &mut r, &mut c);
            let _ = cal.on_camera(&c);
            let _ = cal.on_radar(&r);
        }
    })
    .allocs;
    let st = cal.stats();
    assert_eq!(st.aligned_frames, 420);
    assert!(
        st.pairs > 300,
        "the CFD must pair objects for this test to mean something: {st:?}"
    );
    assert_eq!(n, 0, "{n} allocations in 300 frames");
}
