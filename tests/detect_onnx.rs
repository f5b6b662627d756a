//! ONNX Runtime path on the fixture models (fixtures/models, built by tools/make_fixtures.py):
//! YOLO decode + NMS for both layouts through ort, unexpected output shape, missing model,
//! unavailable execution provider, the image feature extractor, the CFD head, RadarYOLO boxes →
//! detections, and the camera `images` source.
//!
//! Needs the ONNX Runtime library (tools/setup-python.sh). Without it the tests print why and
//! pass, unless `RCMOT_REQUIRE_ORT=1` is set (CI sets it).

use rcmot_onnx::{
    ExecutionProvider, FeatureModel, Model, ModelError, ModelOptions, Runtime, YoloLayout,
    YoloModel, YoloOptions, init_default,
};
use shm_types::{FEATURE_DIM, ObjectClass};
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

fn opts() -> YoloOptions {
    YoloOptions {
        num_classes: Some(2),
        ..Default::default()
    }
}

#[test]
fn yolov5_fixture_decodes_with_nms() {
    let Some(rt) = runtime() else { return };
    let mut m = YoloModel::load(&rt, &fixture("yolov5_const.onnx"), opts()).unwrap();
    assert_eq!(m.input_size(), (64, 64));
    // A 128×128 image: letterbox scale 0.5, no padding → boxes ×2 in the source.
    m.set_input_rgb8(&vec![90u8; 128 * 128 * 3], 128, 128)
        .unwrap();
    let d = m.infer().unwrap().to_vec();
    assert_eq!(d.len(), 2, "{d:?}");
    assert_eq!(d[0].class_index, 1);
    assert!((d[0].score - 0.72).abs() < 1e-5);
    assert_eq!(d[0].bbox, [30.0, 30.0, 50.0, 50.0]);
    assert_eq!(d[1].class_index, 0);
    assert!((d[1].score - 0.56).abs() < 1e-5);
    assert_eq!(d[1].bbox, [80.0, 64.0, 96.0, 96.0]);
}

#[test]
fn yolov8_fixture_decodes_with_nms() {
    let Some(rt) = runtime() else { return };
    let mut m = YoloModel::load(&rt, &fixture("yolov8_const.onnx"), opts()).unwrap();
    // 128×64 image: scale 0.5, pad_y = 16.
    m.set_input_rgb8(&vec![0u8; 128 * 64 * 3], 128, 64).unwrap();
    let d = m.infer().unwrap().to_vec();
    // v8 scores: A 0.8 (cls 1), dup 0.7 (cls 1, suppressed), B 0.7 (cls 0), D 0.9 (cls 0).
    assert_eq!(d.len(), 3, "{d:?}");
    assert!((d[0].score - 0.9).abs() < 1e-5);
    assert_eq!(d[0].bbox, [92.0, -24.0, 108.0, 0.0]);
    assert_eq!(d[1].class_index, 1);
    assert_eq!(d[1].bbox, [30.0, -2.0, 50.0, 18.0]);
    let mut forced = YoloModel::load(
        &rt,
        &fixture("yolov8_const.onnx"),
        YoloOptions {
            layout: YoloLayout::V5,
            num_classes: None,
            ..opts()
        },
    );
    assert!(
        forced.is_err(),
        "a v8 model forced to v5 with shape [1,6,4] must not load"
    );
    forced = YoloModel::load(
        &rt,
        &fixture("yolov5_const.onnx"),
        YoloOptions {
            layout: YoloLayout::V5,
            num_classes: None,
            ..opts()
        },
    );
    assert!(forced.is_ok());
}

#[test]
fn unexpected_output_shape_is_a_clear_error() {
    let Some(rt) = runtime() else { return };
    let e =
        YoloModel::load(&rt, &fixture("yolo_bad_shape.onnx"), YoloOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ModelError::Signature { .. }), "{msg}");
    assert!(
        msg.contains("[1, 7]") && msg.contains("yolo_bad_shape.onnx"),
        "{msg}"
    );
    // The image feature model is not a YOLO model either.
    let e =
        YoloModel::load(&rt, &fixture("image_feature.onnx"), YoloOptions::default()).unwrap_err();
    assert!(e.to_string().contains("output"), "{e}");
}

#[test]
fn missing_model_and_unavailable_provider_are_errors() {
    let Some(rt) = runtime() else { return };
    let e = YoloModel::load(
        &rt,
        Path::new("/nonexistent/model.onnx"),
        YoloOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, ModelError::MissingFile(_)), "{e}");
    assert!(e.to_string().contains("/nonexistent/model.onnx"));
    let providers = rt.available_providers();
    assert!(
        providers.iter().any(|p| p == "CPUExecutionProvider"),
        "{providers:?}"
    );
    for ep in [ExecutionProvider::Cuda, ExecutionProvider::Tensorrt] {
        let o = ModelOptions::with_provider(ep, false);
        match Model::load(&rt, &fixture("yolov5_const.onnx"), &o) {
            Ok(m) => assert!(
                rt.provider_available(ep),
                "{ep:?} loaded but is not in {providers:?}: {m:?}"
            ),
            Err(e) => {
                assert!(
                    !rt.provider_available(ep) || matches!(e, ModelError::Ort { .. }),
                    "{e}"
                );
                eprintln!("{ep:?}: {e}");
            }
        }
    }
}

#[test]
fn feature_model_and_cfd_head_give_known_outputs() {
    let Some(rt) = runtime() else { return };
    let mut fm = FeatureModel::load(
        &rt,
        &fixture("image_feature.onnx"),
        &ModelOptions::default(),
    )
    .unwrap();
    // Uniform colour (r, g, b) → feature ∝ r·W0 + g·W1 + b·W2, W[c, j] = cos(0.1 (j+1)(c+1)).
    let (w, h) = (40usize, 30usize);
    let px = [51u8, 102, 204];
    let img: Vec<u8> = (0..w * h).flat_map(|_| px).collect();
    let mut f = [0f32; FEATURE_DIM];
    fm.extract_rgb8(&img, w, h, [5.0, 5.0, 30.0, 25.0], &mut f)
        .unwrap();
    let m: Vec<f32> = px.iter().map(|&v| v as f32 / 255.0).collect();
    let mut want: Vec<f32> = (0..128)
        .map(|j| {
            (0..3)
                .map(|c| m[c] * (0.1 * (j + 1) as f32 * (c + 1) as f32).cos())
                .sum()
        })
        .collect();
    let n = want.iter().map(|x| x * x).sum::<f32>().sqrt();
    want.iter_mut().for_each(|x| *x /= n);
    for (a, b) in f.iter().zip(&want) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }

    let mut cfd = Model::load(&rt, &fixture("cfd_head.onnx"), &ModelOptions::default()).unwrap();
    let names: Vec<_> = cfd.inputs().iter().map(|i| i.name.clone()).collect();
    assert_eq!(names, ["radar_feature", "camera_feature"]);
    let r = vec![0.1f32; 2 * 128];
    let mut c = r.clone();
    for x in &mut c[128..132] {
        *x += 1.0;
    }
    let mut out = Vec::new();
    let shape = cfd
        .run_f32(
            &[
                ("radar_feature", &[2, 128], &r),
                ("camera_feature", &[2, 128], &c),
            ],
            "score",
            &mut out,
        )
        .unwrap();
    assert_eq!(shape, [2, 1]);
    let sig = |z: f32| 1.0 / (1.0 + (-z).exp());
    assert!((out[0] - sig(4.0)).abs() < 1e-5, "{out:?}");
    assert!((out[1] - sig(0.0)).abs() < 1e-5, "{out:?}");
}

#[test]
fn radar_yolo_backend_turns_box_centres_into_detections() {
    use rcmot_radar_detect::{Backend, DetectorConfig, RadarDetector, yolo::RadarYoloConfig};
    if runtime().is_none() {
        return;
    }
    let h = shm_types::RadCubeHeader {
        range_bins: 64,
        azimuth_bins: 64,
        doppler_bins: 16,
        range_resolution_m: 0.2,
        velocity_resolution_mps: 0.25,
        wavelength_m: 0.004,
        ..Default::default()
    };
    let cfg = DetectorConfig {
        backend: Backend::Yolo,
        yolo: Some(RadarYoloConfig {
            model: fixture("yolov5_const.onnx"),
            class_names: Some(fixture("yolo_fixture.names")),
            onnxruntime: None,
            execution_provider: ExecutionProvider::Cpu,
            execution_provider_fallback: false,
            layout: YoloLayout::Auto,
            conf_threshold: 0.25,
            iou_threshold: 0.45,
            db_min_db: 0.0,
            db_max_db: 0.0,
        }),
        ..Default::default()
    };
    let mut det = RadarDetector::new(cfg, &h).unwrap();
    let cube = vec![shm_types::C32::new(1.0, 0.5); h.len()];
    let mut out = Box::new(shm_types::RadarDetections::EMPTY);
    det.detect(&h, &cube, &mut out).unwrap();
    let d = out.as_slice();
    assert_eq!(d.len(), 2);
    // Box A: centre (20, 20) input px = RA bins (19.5, 19.5); class car.
    assert_eq!(ObjectClass::from_u8(d[0].class), ObjectClass::Car);
    assert!((d[0].range_m - 19.5 * 0.2).abs() < 1e-4, "{}", d[0].range_m);
    assert!((d[0].azimuth_rad.sin() - h.sin_azimuth(19.5)).abs() < 1e-5);
    assert!((d[0].score - 0.72).abs() < 1e-5);
    assert_eq!((d[0].azimuth_bin_lo, d[0].azimuth_bin_hi), (15, 24));
    assert_eq!(ObjectClass::from_u8(d[1].class), ObjectClass::Person);
}

#[test]
fn camera_image_source_runs_yolo_on_png_frames() {
    use rcmot_camera_detect::{CameraSource, ImageSource, ImageSourceConfig, Pacing};
    if runtime().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for i in 0..2 {
        let img = image::RgbImage::from_pixel(128, 128, image::Rgb([10 * i as u8, 100, 200]));
        img.save(dir.path().join(format!("f{i:03}.png"))).unwrap();
    }
    std::fs::write(
        dir.path().join("ts.csv"),
        "file,t_ns\nf000.png,1000\nf001.png,34334\n",
    )
    .unwrap();
    let cfg = ImageSourceConfig {
        dir: dir.path().to_path_buf(),
        timestamps: Some(dir.path().join("ts.csv")),
        period_ms: 33.3,
        model: fixture("yolov5_const.onnx"),
        class_names: Some(fixture("yolo_fixture.names")),
        feature_model: Some(fixture("image_feature.onnx")),
        onnxruntime: None,
        execution_provider: ExecutionProvider::Cpu,
        execution_provider_fallback: false,
        layout: YoloLayout::Auto,
        conf_threshold: 0.25,
        iou_threshold: 0.45,
        pacing: Pacing::AsFastAsPossible,
    };
    let mut src = ImageSource::open(&cfg).unwrap();
    let mut out = Box::new(shm_types::CameraDetections::EMPTY);
    let info = src.next(&mut out).unwrap().unwrap();
    assert_eq!(info.t_sensor_ns, 1000);
    assert_eq!((out.image_width, out.image_height), (128, 128));
    let d = out.as_slice();
    assert_eq!(d.len(), 2);
    assert_eq!(ObjectClass::from_u8(d[0].class), ObjectClass::Car);
    assert_eq!(
        [d[0].u0, d[0].v0, d[0].u1, d[0].v1],
        [30.0, 30.0, 50.0, 50.0]
    );
    assert_eq!((d[0].ground_u, d[0].ground_v), (40.0, 50.0));
    let norm: f32 = d[0].feature.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-4);
    assert_eq!(src.next(&mut out).unwrap().unwrap().t_sensor_ns, 34334);
    assert!(src.next(&mut out).unwrap().is_none());
    // A missing image is a clear error naming it.
    std::fs::write(dir.path().join("ts.csv"), "gone.png,5\n").unwrap();
    let mut src = ImageSource::open(&cfg).unwrap();
    let e = src.next(&mut out).unwrap_err();
    assert!(e.to_string().contains("gone.png"), "{e}");
}
