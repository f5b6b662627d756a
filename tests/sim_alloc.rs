//! The live generators' per-frame path allocates nothing once warmed up (counting allocator,
//! `tests/alloc_counter`, this thread).

mod alloc_counter;

use rcmot_radar::RadarConfig;
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveCamera, LiveRadar};
use shm_types::{CI16, CameraDetections};

#[test]
fn live_frames_allocate_nothing_after_warm_up() {
    let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut dets = Box::new(CameraDetections::EMPTY);
    for preset in ["urban-intersection", "controlled-3"] {
        let mut radar = LiveRadar::new(preset, &cfg, 2).unwrap();
        let mut cam = LiveCamera::new(preset, 2).unwrap();
        for k in 0..3 {
            radar.frame(k, &mut adc);
            cam.frame(k, &mut dets);
        }
        // This thread only: the generators run inline, and another thread's allocation
        // (the harness's) must not count.
        let n = alloc_counter::count_this_thread(|| {
            for k in (3..600).step_by(37) {
                radar.frame(k, &mut adc);
            }
            for j in 3..400 {
                cam.frame(j, &mut dets);
            }
        })
        .allocs;
        assert_eq!(n, 0, "{preset}: {n} allocations in the per-frame path");
    }
}
