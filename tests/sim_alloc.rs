//! The live generators' per-frame path allocates nothing once warmed up (counting allocator).

use rcmot_radar::RadarConfig;
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveCamera, LiveRadar};
use shm_types::{CI16, CameraDetections};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let before = ALLOCS.load(Ordering::Relaxed);
        for k in (3..600).step_by(37) {
            radar.frame(k, &mut adc);
        }
        for j in 3..400 {
            cam.frame(j, &mut dets);
        }
        let n = ALLOCS.load(Ordering::Relaxed) - before;
        assert_eq!(n, 0, "{preset}: {n} allocations in the per-frame path");
    }
}
