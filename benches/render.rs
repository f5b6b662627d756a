//! Camera image rendering speed: one 640×480 RGB8 frame of `campus-street` (7+ objects on a
//! street with markings, clear) and of `urban-intersection` (rain: streaks and haze), noise on.
//! Budget: ≤ 3 ms per frame on one core (a 30 fps live camera leaves the core mostly idle).
//!
//! Also the crop descriptor (`rcmot_camera_detect::crop`, the camera feature from pixels) of
//! every labelled box of a rendered campus-street frame, per box.
//!
//! `cargo bench --bench render` (optionally `taskset -c 1`).

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_render::{RenderOptions, Renderer};
use rcmot_sim::Scenario;
use std::hint::black_box;
use std::time::Duration;

/// CPU time of this thread (ns): on a shared machine the wall time of criterion also counts the
/// time other processes had the core.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn bench(c: &mut Criterion) {
    for name in ["campus-street", "urban-intersection"] {
        let s = Scenario::load(name).expect("preset");
        let mut r = Renderer::new(&s, 1, RenderOptions::default());
        let (w, h) = r.image_size();
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        let (t0, n) = (thread_cpu_ns(), 300u64);
        for k in 0..n {
            black_box(r.render(k * 3, &mut rgb, 3 * w as usize).expect("render"));
        }
        println!(
            "render_{name}_640x480: {:.3} ms CPU per frame (thread CPU time, {n} frames)",
            (thread_cpu_ns() - t0) as f64 / n as f64 * 1e-6
        );
        let mut k = 0u64;
        c.bench_function(&format!("render_{name}_640x480"), |b| {
            b.iter(|| {
                k = (k + 1) % 900;
                black_box(
                    r.render(black_box(k), &mut rgb, 3 * w as usize)
                        .expect("render"),
                );
            })
        });
    }
}

fn crop(c: &mut Criterion) {
    use rcmot_camera_detect::crop::{LEN, crop_descriptor};
    let s = Scenario::load("campus-street").expect("preset");
    let mut r = Renderer::new(&s, 1, RenderOptions::default());
    let (w, h) = r.image_size();
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    r.render(150, &mut rgb, 3 * w as usize).expect("render");
    let boxes: Vec<[f32; 4]> = r.labels().iter().map(|l| l.box_px).collect();
    assert!(!boxes.is_empty(), "no object in the frame");
    let view = rcmot_onnx::FrameView::new(
        &rgb,
        w as usize,
        h as usize,
        3 * w as usize,
        shm_types::PixelFormat::Rgb8,
    )
    .expect("view");
    let mut out = [0f32; LEN];
    let (t0, n) = (thread_cpu_ns(), 20_000u64);
    for k in 0..n {
        crop_descriptor(&view, boxes[k as usize % boxes.len()], &mut out);
        black_box(&out);
    }
    println!(
        "crop_descriptor: {:.2} µs CPU per box (thread CPU time, {n} boxes of {} sizes)",
        (thread_cpu_ns() - t0) as f64 / n as f64 * 1e-3,
        boxes.len()
    );
    let mut k = 0usize;
    c.bench_function("crop_descriptor_per_box", |b| {
        b.iter(|| {
            k = (k + 1) % boxes.len();
            crop_descriptor(&view, black_box(boxes[k]), &mut out);
            black_box(&out);
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(5)).sample_size(30);
    targets = bench, crop
}
criterion_main!(benches);
