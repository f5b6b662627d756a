//! The per-frame pixel detection path allocates nothing of rcmot's own: a counting global
//! allocator (`tests/alloc_counter`, the calling thread) around
//! [`PixelDetector::set_input`] (header check + letterbox straight from the
//! frame bytes, every pixel format), [`PixelDetector::fill`] (class mapping, features, the
//! message) and the decode of [`YoloModel::infer`] (f32 and f16 outputs, v8 and end-to-end),
//! after one warm-up frame. ONNX Runtime's own `Session::run` allocates inside the library (its
//! output tensors, the input/output name lists of ort's Rust wrapper): measured with
//! [`YoloModel::run_only`] and printed, and `infer` must not allocate more than that.

mod alloc_counter;

use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use shm_types::{CameraDetections, CameraFrameHeader, FrameHeader, PixelFormat};
use std::path::Path;

/// `f`'s result and the allocations this thread made in it (the code under test runs inline;
/// another thread's allocation, the harness's say, must not count).
fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let mut r = None;
    let n = alloc_counter::count_this_thread(|| r = Some(f())).allocs;
    (r.expect("ran"), n)
}

fn frame(format: PixelFormat, w: u32, h: u32) -> (CameraFrameHeader, Vec<u8>) {
    let hdr = CameraFrameHeader::packed(FrameHeader::default(), w, h, format);
    let bytes = (0..hdr.payload_bytes).map(|i| (i % 251) as u8).collect();
    (hdr, bytes)
}

#[test]
fn pixel_detection_allocates_nothing_of_ours_per_frame() {
    let rt = match rcmot_onnx::init_default(None) {
        Ok(rt) => rt,
        Err(e) => {
            assert!(
                std::env::var_os("RCMOT_REQUIRE_ORT").is_none(),
                "ONNX Runtime required: {e}"
            );
            eprintln!("skipping: {e}");
            return;
        }
    };
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models");
    let mut out = Box::new(CameraDetections::EMPTY);
    for model in ["yolov8_const.onnx", "yolov8_f16.onnx", "yolov10_e2e.onnx"] {
        let mut cfg = PixelDetectorConfig::for_model(models.join(model));
        cfg.class_names = Some(models.join("yolo_fixture.names"));
        if model == "yolov10_e2e.onnx" {
            cfg.class_names = None; // names from the metadata
        }
        let mut det = PixelDetector::load_with(&rt, &cfg).unwrap();
        for format in PixelFormat::ALL {
            let (hdr, bytes) = frame(format, 640, 480);
            det.detect(&hdr, &bytes, &mut out).unwrap(); // warm-up
            assert!(out.count > 0, "{model} {}", format.name());
            for _ in 0..3 {
                let (r, n) = counted(|| det.set_input(&hdr, &bytes));
                r.unwrap();
                assert_eq!(n, 0, "{model} {}: letterbox allocated {n}×", format.name());
                let (view, n) = counted(|| det.view(&hdr, &bytes));
                let view = view.unwrap();
                assert_eq!(n, 0, "{model} {}: frame view allocated {n}×", format.name());
                let (r, ort_only) = counted(|| det.yolo_mut().run_only());
                r.unwrap();
                let (r, with_decode) = counted(|| det.yolo_mut().infer().map(|d| d.len()));
                assert!(r.unwrap() > 0);
                assert!(
                    with_decode <= ort_only,
                    "{model}: infer allocated {with_decode}×, ONNX Runtime's run alone {ort_only}×"
                );
                let ((), n) = counted(|| det.fill(&view, &mut out));
                assert_eq!(
                    n, 0,
                    "{model}: fill (crop descriptors included) allocated {n}×"
                );
                assert!(out.count > 0);
                assert!(
                    out.as_slice()[0].feature[72..].iter().any(|&x| x != 0.0),
                    "{model} {}: the crop descriptor of the first box is all zeros",
                    format.name()
                );
                eprintln!(
                    "{model} {}: ours 0, ONNX Runtime run {ort_only} allocation(s) per frame (infer {with_decode})",
                    format.name()
                );
            }
        }
    }
}
