//! The tracker's per-frame path allocates nothing: a counting global allocator sees zero
//! allocations over many `TrackNode` updates after warm-up (radar + camera + fusion, 20 objects,
//! CFD stage 1 active).

use rcmot_track::fusion::PairScorer;
use rcmot_track::synthetic::SyntheticScene;
use rcmot_track::{TrackConfig, TrackNode};
use shm_types::{CameraDetection, CameraDetections, RadarDetection, RadarDetections, Tracks};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    // `try_with`: the thread-local may already be gone during thread teardown.
    if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Pairs detections of the same object index (the synthetic scene emits both lists in object
/// order), so stage 1 of the fusion runs every frame.
struct IndexCfd;
impl PairScorer for IndexCfd {
    fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32 {
        if r.feature[0] == c.feature[0] {
            0.95
        } else {
            0.1
        }
    }
}

#[test]
fn track_node_updates_allocate_nothing_after_warm_up() {
    let mut node = TrackNode::new(TrackConfig::default()).unwrap();
    node.set_scorer(Box::new(IndexCfd));
    node.on_calibration(&SyntheticScene::calibration());
    let mut scene = SyntheticScene::new(20, 5);
    let mut radar = Box::new(RadarDetections::EMPTY);
    let mut camera = Box::new(CameraDetections::EMPTY);
    let mut out = Box::new([Tracks::EMPTY; 3]);

    let mut run = |frames: usize, node: &mut TrackNode, out: &mut [Tracks; 3]| {
        let mut steps = 0;
        for _ in 0..frames {
            scene.step(&mut radar, &mut camera);
            for (k, d) in radar.detections.iter_mut().enumerate() {
                d.feature[0] = k as f32;
            }
            for (k, d) in camera.detections.iter_mut().enumerate() {
                d.feature[0] = k as f32;
            }
            let t = scene.t_ns();
            // Every 10th frame the camera is missing (unpaired radar step after the wait).
            if scene.frame % 10 != 0 {
                node.on_camera(&camera, t + 2_000_000);
            }
            node.on_radar(&radar, t + 3_000_000);
            while node.poll(t + 20_000_000, out) {
                steps += 1;
            }
        }
        steps
    };

    assert!(run(100, &mut node, &mut out) > 90);
    assert!(out[2].count >= 15, "fusion tracks: {}", out[2].count);

    COUNTING.with(|c| c.set(true));
    let steps = run(300, &mut node, &mut out);
    COUNTING.with(|c| c.set(false));
    let n = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(steps >= 290, "steps {steps}");
    assert_eq!(n, 0, "{n} allocations in {steps} tracking steps");
    assert!(node.stats().paired_steps > 250);
    // Sanity: the counter does count.
    COUNTING.with(|c| c.set(true));
    let v = std::hint::black_box(vec![1u8; 10]);
    COUNTING.with(|c| c.set(false));
    drop(v);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > 0);
}
