//! Latency of the YOLO path through ort on the fixture models (overhead of the plumbing, not
//! accuracy): letterbox a 1280×720 RGB8 frame into the 64×64 input, `Session::run`, decode + NMS;
//! and the RadarYOLO path on a 256×256 dB map. Median and tails from an own loop plus criterion.
//!
//! The camera pixel path (`camera_detect --source frames`): a 640×480 camera frame (RGB8, NV12,
//! YUYV) letterboxed from its bytes into the 640×640 input of `yolov8_640_bench.onnx` (COCO
//! YOLOv8n shapes, `[1, 84, 8400]` output, near-free graph), then run + decode of the full-size
//! output, and the whole `PixelDetector::detect` per frame. This is rcmot's share of a
//! detector frame; a real YOLOv8n adds its own inference time (see docs/benchmarks.md).
//!
//! The shipped camera detector (`models/camera_detector.onnx`, 320×256 input): the whole
//! `PixelDetector::detect` on rendered 640×480 frames (campus-street, seed 121, every 30th frame,
//! so decode and NMS see real boxes) — the per-frame cost of `camera_detect` in
//! `configs/demo.toml`; its model card quotes these numbers.
//!
//! `taskset -c 1 cargo bench --bench ort_yolo` (needs .venv's ONNX Runtime, see tools/setup-python.sh)

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use rcmot_onnx::{Resize, YoloModel, YoloOptions, init_default};
use shm_types::{CameraDetections, CameraFrameHeader, FrameHeader, PixelFormat};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

fn p(sorted: &[f64], q: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * q).round() as usize]
}

fn timing(name: &str, iters: usize, mut f: impl FnMut()) {
    for _ in 0..20 {
        f();
    }
    let mut t: Vec<f64> = (0..iters)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    println!(
        "{name}: p50 {:.1} us  p99 {:.1} us  p99.9 {:.1} us  ({iters} iters)",
        p(&t, 0.5),
        p(&t, 0.99),
        p(&t, 0.999)
    );
}

/// CPU time of the calling thread, µs (what the work costs, without the waits for a core that
/// dominate wall time on the loaded 2-core machine).
fn thread_cpu_us() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux supports.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e6 + ts.tv_nsec as f64 / 1e3
}

/// Like [`timing`], with the on-CPU time per call next to the wall time.
fn timing_cpu(name: &str, iters: usize, mut f: impl FnMut()) {
    for _ in 0..10 {
        f();
    }
    let (mut wall, mut cpu): (Vec<f64>, Vec<f64>) = (0..iters)
        .map(|_| {
            let (s, c) = (Instant::now(), thread_cpu_us());
            f();
            (s.elapsed().as_secs_f64() * 1e6, thread_cpu_us() - c)
        })
        .unzip();
    wall.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    println!(
        "{name}: on-CPU p50 {:.0} us p99 {:.0} us | wall p50 {:.0} us p99 {:.0} us  ({iters} iters)",
        p(&cpu, 0.5),
        p(&cpu, 0.99),
        p(&wall, 0.5),
        p(&wall, 0.99)
    );
}

fn bench(c: &mut Criterion) {
    let rt = match init_default(None) {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("skipping ort_yolo: {e}");
            return;
        }
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models");
    let opts = YoloOptions {
        num_classes: Some(2),
        ..Default::default()
    };
    let mut v5 = YoloModel::load(&rt, &dir.join("yolov5_const.onnx"), opts.clone()).unwrap();
    let mut v8 = YoloModel::load(&rt, &dir.join("yolov8_const.onnx"), opts).unwrap();
    let img = vec![128u8; 1280 * 720 * 3];
    let db = vec![20f32; 256 * 256];
    timing("yolov5 fixture: run+decode+nms", 2000, || {
        black_box(v5.infer().unwrap().len());
    });
    timing("yolov8 fixture: run+decode+nms", 2000, || {
        black_box(v8.infer().unwrap().len());
    });
    timing("letterbox 1280x720 rgb8 -> 64x64", 2000, || {
        v5.set_input_rgb8(black_box(&img), 1280, 720).unwrap();
    });
    timing("letterbox 256x256 dB map -> 64x64", 2000, || {
        v5.set_input_gray_f32(black_box(&db), 256, 256, 0.0, 60.0)
            .unwrap();
    });
    let mut out = Box::new(CameraDetections::EMPTY);
    for resize in [Resize::Bilinear, Resize::Nearest] {
        let cfg = PixelDetectorConfig {
            resize,
            ..PixelDetectorConfig::for_model(dir.join("yolov8_640_bench.onnx"))
        };
        let mut det = PixelDetector::load_with(&rt, &cfg).unwrap();
        for format in [PixelFormat::Rgb8, PixelFormat::Nv12, PixelFormat::Yuyv] {
            let hdr = CameraFrameHeader::packed(FrameHeader::default(), 640, 480, format);
            let px: Vec<u8> = (0..hdr.payload_bytes).map(|i| (i % 251) as u8).collect();
            let tag = format!("{} 640x480 -> 640x640 {resize:?}", format.name());
            timing_cpu(&format!("pixels letterbox {tag}"), 300, || {
                black_box(det.set_input(&hdr, black_box(&px)).unwrap());
            });
            if resize == Resize::Bilinear && format == PixelFormat::Rgb8 {
                timing_cpu("pixels run only (ort, 640 bench model)", 300, || {
                    det.yolo_mut().run_only().unwrap();
                });
                timing_cpu("pixels run + decode [1,84,8400]", 300, || {
                    black_box(det.yolo_mut().infer().unwrap().len());
                });
            }
            timing_cpu(
                &format!("pixels detect (letterbox+run+decode) {tag}"),
                300,
                || {
                    det.detect(&hdr, black_box(&px), &mut out).unwrap();
                },
            );
        }
    }
    shipped_detector(&rt);
    let mut g = c.benchmark_group("ort_yolo");
    g.bench_function("yolov5_fixture_infer", |b| {
        b.iter(|| black_box(v5.infer().unwrap().len()))
    });
    g.bench_function("yolov8_fixture_infer", |b| {
        b.iter(|| black_box(v8.infer().unwrap().len()))
    });
    g.finish();
}

/// `PixelDetector::detect` with the shipped model on rendered frames (see the module docs).
fn shipped_detector(rt: &rcmot_onnx::Runtime) {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/camera_detector.onnx");
    let mut det = PixelDetector::load_with(rt, &PixelDetectorConfig::for_model(model)).unwrap();
    let scenario = rcmot_sim::Scenario::load("campus-street").unwrap();
    let mut r = rcmot_render::Renderer::new(&scenario, 121, rcmot_render::RenderOptions::default());
    let (w, h) = r.image_size();
    let frames: Vec<Vec<u8>> = (0..r.num_frames())
        .step_by(30)
        .map(|k| {
            let mut rgb = vec![0u8; 3 * (w * h) as usize];
            r.render(k, &mut rgb, 3 * w as usize).unwrap();
            rgb
        })
        .collect();
    let hdr = CameraFrameHeader::packed(FrameHeader::default(), w, h, PixelFormat::Rgb8);
    let mut out = Box::new(CameraDetections::EMPTY);
    let mut i = 0;
    timing_cpu(
        "camera_detector.onnx: detect (letterbox+run+decode+nms) rgb8 640x480 -> 320x256",
        600,
        || {
            det.detect(&hdr, black_box(&frames[i % frames.len()]), &mut out)
                .unwrap();
            i += 1;
        },
    );
    timing_cpu("camera_detector.onnx: run only (ort)", 600, || {
        det.yolo_mut().run_only().unwrap();
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
