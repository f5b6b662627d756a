//! The tracker's per-frame path allocates nothing: a counting global allocator sees zero
//! allocations over many `TrackNode` updates after warm-up (radar + camera + fusion, 20 objects,
//! CFD stage 1 active).

use rcmot_sim::synthetic::SyntheticScene;
use rcmot_track::CommonFeatureDiscriminator;
use rcmot_track::{TrackConfig, TrackNode};
use shm_types::{CameraDetection, CameraDetections, RadarDetection, RadarDetections, Tracks};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so tests running in parallel do not see each other's allocations.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the thread-locals may already be gone during thread teardown.
    if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
    }
}

fn allocations() -> u64 {
    ALLOCATIONS.with(|a| a.get())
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
impl CommonFeatureDiscriminator for IndexCfd {
    fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32 {
        if r.feature[0] == c.feature[0] {
            0.95
        } else {
            0.1
        }
    }
    fn name(&self) -> &'static str {
        "index"
    }
}

#[test]
fn track_node_updates_allocate_nothing_after_warm_up() {
    check(Some(Box::new(IndexCfd)));
}

#[test]
fn track_node_with_the_builtin_cfd_allocates_nothing_after_warm_up() {
    check(None);
}

fn check(cfd: Option<Box<dyn CommonFeatureDiscriminator + Send>>) {
    let mut node = TrackNode::new(TrackConfig::default()).unwrap();
    if let Some(cfd) = cfd {
        node.set_cfd(cfd);
    }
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
            if !scene.frame.is_multiple_of(10) {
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
    let n = allocations();
    assert!(steps >= 290, "steps {steps}");
    assert_eq!(n, 0, "{n} allocations in {steps} tracking steps");
    assert!(node.stats().paired_steps > 250);
    // Sanity: the counter does count.
    COUNTING.with(|c| c.set(true));
    let v = std::hint::black_box(vec![1u8; 10]);
    COUNTING.with(|c| c.set(false));
    drop(v);
    assert!(allocations() > n);
}
