//! The ONNX CFD head (the paper's learned discriminator) through ONNX Runtime: loads the fixture
//! model, scores a frame in one batch, and runs inside the online calibrator.

use rcmot_calibrate::cfd::{CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_calibrate::onnx_cfd::OnnxCfd;
use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
use shm_types::{CameraDetection, CameraDetections, ObjectClass, RadarDetection, RadarDetections};

fn model_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models/cfd_head.onnx")
}

#[test]
fn onnx_head_scores_pairs_in_unit_range() {
    let rt = rcmot_onnx::init_default(None).expect("ONNX Runtime (run tools/setup-python.sh)");
    let mut cfd = OnnxCfd::load(&rt, &model_path(), &Default::default()).expect("cfd_head.onnx");
    let mut radar = Vec::new();
    for k in 0..3 {
        let mut r = RadarDetection {
            range_m: 5.0 + k as f32,
            y_m: 5.0 + k as f32,
            snr_db: 20.0,
            ..RadarDetection::ZERO
        };
        for (i, f) in r.feature.iter_mut().enumerate() {
            *f = ((i + 7 * k) as f32 * 0.37).sin();
        }
        radar.push(r);
    }
    let mut camera = Vec::new();
    for k in 0..2 {
        let mut c = CameraDetection::from_box(
            ObjectClass::Person,
            0.9,
            [
                100.0 + 50.0 * k as f32,
                200.0,
                130.0 + 50.0 * k as f32,
                300.0,
            ],
        );
        for (i, f) in c.feature.iter_mut().enumerate() {
            *f = ((i + 3 * k) as f32 * 0.21).cos();
        }
        camera.push(c);
    }
    let frame = FrameView {
        t_radar_ns: 0,
        t_camera_ns: 0,
        radar: &radar,
        camera: &camera,
        image_width: 640,
        image_height: 480,
    };
    let mut s = ScoreMatrix::new();
    cfd.score_frame(&frame, &mut s);
    assert_eq!((s.n_camera, s.n_radar), (2, 3));
    for (i, c) in camera.iter().enumerate() {
        for (j, r) in radar.iter().enumerate() {
            let v = s.get(i, j);
            assert!((0.0..=1.0).contains(&v), "score {v}");
            // Batch and single-pair scoring agree.
            let single = cfd.score(r, c);
            assert!((single - v).abs() < 1e-5, "batch {v} vs single {single}");
        }
    }
    assert_eq!(cfd.failed_runs, 0);

    // Inside the online calibrator (no estimate from two frames, but no error either).
    let mut cal = OnlineCalibrator::with_cfd(CalibConfig::default(), Box::new(cfd)).unwrap();
    let mut rd = Box::new(RadarDetections::EMPTY);
    let mut cd = Box::new(CameraDetections::EMPTY);
    cd.image_width = 640;
    cd.image_height = 480;
    for r in &radar {
        rd.push(*r);
    }
    for c in &camera {
        cd.push(*c);
    }
    assert!(cal.on_camera(&cd).is_none());
    assert!(cal.on_radar(&rd).is_none());
    assert_eq!(cal.stats().aligned_frames, 1);
}

#[test]
fn wrong_model_is_a_clear_error() {
    let rt = rcmot_onnx::init_default(None).expect("ONNX Runtime (run tools/setup-python.sh)");
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models/image_feature.onnx");
    let e = OnnxCfd::load(&rt, &p, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("radar_feature") || e.contains("score"), "{e}");
    let e = OnnxCfd::load(&rt, "no/such/model.onnx".as_ref(), &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.onnx"), "{e}");
}
