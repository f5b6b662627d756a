//! The calibrator's per-frame path (alignment, built-in CFD, window, decalibration check, and a
//! fit attempt that finds too few pairs) allocates nothing: counting allocator
//! (`tests/alloc_counter`), this thread.

mod alloc_counter;
mod calib_toy;

use calib_toy::walkers_frame as frame;
use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
use shm_types::{CameraDetections, RadarDetections};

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
