//! The per-frame radar detection path allocates nothing: a counting global allocator around
//! `RadarDetector::detect` after the first frame.

mod detect_common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;
static COUNT: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn detect_allocates_nothing_per_frame() {
    use rcmot_radar_detect::{CfarKind, DetectorConfig, RadarDetector};
    let h = detect_common::header(128, 128, 32);
    let mut cube = detect_common::noise_cube(&h, 3);
    for (r, a) in [(20.0, 30.0), (50.0, 64.0), (90.0, 100.0)] {
        detect_common::add_target(&h, &mut cube, r, a, 10.0, 80.0);
    }
    for kind in [CfarKind::Ca, CfarKind::Os] {
        let mut cfg = DetectorConfig::default();
        cfg.cfar.kind = kind;
        let mut det = RadarDetector::new(cfg, &h).unwrap();
        let mut out = Box::new(shm_types::RadarDetections::EMPTY);
        det.detect(&h, &cube, &mut out).unwrap();
        assert!(out.count >= 3, "{kind:?}: {:?}", det.last_stats());
        COUNT.store(0, Ordering::Relaxed);
        ARMED.store(true, Ordering::Relaxed);
        for _ in 0..3 {
            det.detect(&h, &cube, &mut out).unwrap();
        }
        ARMED.store(false, Ordering::Relaxed);
        assert_eq!(
            COUNT.load(Ordering::Relaxed),
            0,
            "{kind:?}: allocations in detect()"
        );
    }
}
