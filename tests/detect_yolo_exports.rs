//! What users export from ultralytics, through ONNX Runtime on the fixture models
//! (tools/make_fixtures.py): the end-to-end `[1, N, 6]` layout with `names` metadata, f16
//! input and output (`half=True`), a channels-last model refused with the model path and the
//! shapes, the pixel detector on camera-frame bytes (classes from metadata, unknown names
//! dropped and counted, a lying header refused without reading), and execution providers
//! (`cuda` refused with the provider and library named; with fallback it runs on the CPU).
//!
//! Needs the ONNX Runtime library; skipped with a note without it unless `RCMOT_REQUIRE_ORT=1`.

use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig, PixelError};
use rcmot_onnx::{
    ExecutionProvider, ModelError, ModelOptions, Runtime, YoloLayout, YoloModel, YoloOptions,
    init_default,
};
use shm_types::{CameraDetections, CameraFrameHeader, FrameHeader, ObjectClass, PixelFormat};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/models")
        .join(name)
}

fn runtime() -> Option<Runtime> {
    match init_default(None) {
        Ok(rt) => Some(rt),
        Err(e) => {
            assert!(
                std::env::var_os("RCMOT_REQUIRE_ORT").is_none(),
                "ONNX Runtime required: {e}"
            );
            eprintln!("skipping: {e}");
            None
        }
    }
}

#[test]
fn end_to_end_output_decodes_exactly_with_names_from_metadata() {
    let Some(rt) = runtime() else { return };
    let mut m = YoloModel::load(&rt, &fixture("yolov10_e2e.onnx"), YoloOptions::default()).unwrap();
    assert_eq!(
        m.layout(),
        YoloLayout::EndToEnd,
        "from the shape and end2end metadata"
    );
    assert!(m.metadata().end2end);
    assert_eq!(
        m.metadata().names.as_deref(),
        Some(&["person".to_string(), "car".into(), "traffic light".into()][..])
    );
    assert_eq!(m.options().num_classes, Some(3));
    // 128×128 → 64×64: scale 0.5, no padding; boxes ×2. No NMS: sorted by score.
    m.set_input_rgb8(&vec![0u8; 128 * 128 * 3], 128, 128)
        .unwrap();
    let d = m.infer().unwrap().to_vec();
    assert_eq!(d.len(), 3, "padding row dropped: {d:?}");
    assert_eq!((d[0].class_index, d[0].score), (1, 0.9));
    assert_eq!(d[0].bbox, [20.0, 24.0, 60.0, 104.0]);
    assert_eq!((d[1].class_index, d[1].score), (2, 0.8));
    assert_eq!(d[1].bbox, [4.0, 4.0, 12.0, 24.0]);
    assert_eq!((d[2].class_index, d[2].score), (0, 0.6));
    assert_eq!(d[2].bbox, [80.0, 16.0, 96.0, 80.0]);
}

#[test]
fn half_precision_input_and_output_decode() {
    let Some(rt) = runtime() else { return };
    let mut m = YoloModel::load(&rt, &fixture("yolov8_f16.onnx"), YoloOptions::default()).unwrap();
    assert!(m.input_is_f16() && m.output_is_f16());
    assert_eq!(m.layout(), YoloLayout::V8);
    assert_eq!(m.options().num_classes, Some(2), "from the names metadata");
    m.set_input_rgb8(&vec![0u8; 128 * 64 * 3], 128, 64).unwrap();
    let d = m.infer().unwrap().to_vec();
    // Same candidates as yolov8_const (see detect_onnx.rs), scores in f16 precision.
    assert_eq!(d.len(), 3, "{d:?}");
    assert!((d[0].score - 0.9).abs() < 1e-3);
    assert_eq!(d[0].bbox, [92.0, -24.0, 108.0, 0.0]);
    assert_eq!(d[1].class_index, 1);
    assert_eq!(d[1].bbox, [30.0, -2.0, 50.0, 18.0]);
}

#[test]
fn a_channels_last_model_is_refused_naming_path_and_shape() {
    let Some(rt) = runtime() else { return };
    let p = fixture("yolo_nhwc.onnx");
    let e = YoloModel::load(&rt, &p, YoloOptions::default()).unwrap_err();
    assert!(matches!(e, ModelError::Signature { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains(&p.display().to_string()), "{msg}");
    assert!(
        msg.contains("[1, 64, 64, 3]") && msg.contains("NHWC"),
        "{msg}"
    );
    let e = YoloModel::load(&rt, &fixture("yolo_bad_shape.onnx"), YoloOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("yolo_bad_shape.onnx") && e.contains("[1, 7]"),
        "{e}"
    );
}

fn frame_header(seq: u64, w: u32, h: u32, format: PixelFormat) -> CameraFrameHeader {
    let frame = FrameHeader {
        seq,
        t_capture_ns: 1234 + seq,
        ..FrameHeader::default()
    };
    CameraFrameHeader::packed(frame, w, h, format)
}

#[test]
fn pixel_detector_maps_classes_and_refuses_a_lying_header() {
    let Some(rt) = runtime() else { return };
    let cfg = PixelDetectorConfig::for_model(fixture("yolov10_e2e.onnx"));
    let mut det = PixelDetector::load_with(&rt, &cfg).unwrap();
    let (w, h) = (128u32, 128u32);
    let pixels = vec![7u8; (w * h * 3) as usize];
    let mut out = Box::new(CameraDetections::EMPTY);
    let hdr = frame_header(5, w, h, PixelFormat::Bgr8);
    det.detect(&hdr, &pixels, &mut out).unwrap();
    assert_eq!(out.frame.seq, 5);
    assert_eq!(out.frame.t_capture_ns, 1239);
    let got: Vec<_> = out
        .as_slice()
        .iter()
        .map(|d| (d.class, [d.u0, d.v0, d.u1, d.v1]))
        .collect();
    assert_eq!(
        got,
        [
            (ObjectClass::Car as u8, [20.0, 24.0, 60.0, 104.0]),
            (ObjectClass::Person as u8, [80.0, 16.0, 96.0, 80.0]),
        ],
        "traffic light dropped"
    );
    assert!(
        out.as_slice()[0].feature[ObjectClass::Car as usize] == 1.0,
        "built-in feature"
    );
    assert_eq!(det.stats().unknown_class, 1);
    // payload_bytes beyond the sample: refused and counted; `out` untouched by the model.
    let mut bad = frame_header(6, w, h, PixelFormat::Rgb8);
    bad.payload_bytes += 1;
    let e = det.detect(&bad, &pixels, &mut out).unwrap_err();
    assert!(matches!(e, PixelError::BadHeader { seq: 6, .. }), "{e}");
    let short = frame_header(7, w, h + 2, PixelFormat::Rgb8);
    assert!(det.detect(&short, &pixels, &mut out).is_err());
    let unknown_format = CameraFrameHeader {
        format: 99,
        ..frame_header(8, w, h, PixelFormat::Rgb8)
    };
    assert!(det.detect(&unknown_format, &pixels, &mut out).is_err());
    assert_eq!(det.stats().bad_headers, 3);
    assert_eq!(det.stats().frames, 1);
    // A class-name file overrides the metadata: here index 2 is a truck.
    let dir = tempfile::tempdir().unwrap();
    let names = dir.path().join("names.txt");
    std::fs::write(&names, "person\ncar\ntruck\n").unwrap();
    let cfg = PixelDetectorConfig {
        class_names: Some(names),
        ..cfg
    };
    let mut det = PixelDetector::load_with(&rt, &cfg).unwrap();
    det.detect(&hdr, &pixels, &mut out).unwrap();
    assert_eq!(out.count, 3);
    assert_eq!(out.as_slice()[1].class, ObjectClass::Truck as u8);
}

#[test]
fn an_unavailable_provider_is_refused_unless_fallback_is_asked() {
    let Some(rt) = runtime() else { return };
    if rt.provider_available(ExecutionProvider::Cuda) {
        eprintln!(
            "skipping: this ONNX Runtime has CUDA ({:?})",
            rt.available_providers()
        );
        return;
    }
    let model = fixture("yolov8_const.onnx");
    let e = YoloModel::load(
        &rt,
        &model,
        YoloOptions {
            model: ModelOptions::with_provider(ExecutionProvider::Cuda, false),
            ..YoloOptions::default()
        },
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ModelError::ProviderUnavailable { .. }), "{msg}");
    assert!(msg.contains("CUDAExecutionProvider"), "{msg}");
    assert!(
        msg.contains(&rt.library_path().display().to_string()),
        "names the library: {msg}"
    );
    // The pixel detector config (execution_provider in TOML) says the same.
    let toml = format!(
        "model = {:?}\nexecution_provider = \"cuda\"\n",
        model.display().to_string()
    );
    let cfg = PixelDetectorConfig::parse(&toml, "cam.toml").unwrap();
    let e = PixelDetector::load_with(&rt, &cfg).unwrap_err().to_string();
    assert!(
        e.contains("CUDAExecutionProvider") && e.contains("fallback"),
        "{e}"
    );
    // With fallback: loads on the CPU and runs.
    let mut m = YoloModel::load(
        &rt,
        &model,
        YoloOptions {
            model: ModelOptions::with_provider(ExecutionProvider::Cuda, true),
            num_classes: Some(2),
            ..YoloOptions::default()
        },
    )
    .unwrap();
    assert_eq!(m.model().provider(), ExecutionProvider::Cpu);
    m.set_input_rgb8(&vec![0u8; 64 * 64 * 3], 64, 64).unwrap();
    assert_eq!(m.infer().unwrap().len(), 3);
    // `provider` is still read as the older key.
    let old: ModelOptions = toml::from_str("provider = \"tensorrt\"\n").unwrap();
    assert_eq!(old.execution_provider, ExecutionProvider::Tensorrt);
    assert!(!old.execution_provider_fallback);
}
