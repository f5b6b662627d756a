//! The learned CFD's per-frame paths allocate nothing of rcmot's own: a counting global
//! allocator around `RadarDetector::detect` with the radar branch (`[cfd]`: RAD crops into a
//! reused buffer, one batched run), `PixelDetector::fill` with the image branch (crops of the
//! boxes, one batched run) and `OnnxCfd::score_frame` (every pair of a frame, one batched run),
//! after a warm-up frame. ONNX Runtime allocates inside its run (output tensors, ort's input
//! list): that is measured with a bare `Model::run2_f32_views` on the same model and batch, and
//! each path must not allocate more than that.
//!
//! Needs ONNX Runtime and the shipped models (`models/cfd_*.onnx`): skipped with a note without
//! ONNX Runtime, a failure when `CI` or `RCMOT_REQUIRE_ORT` is set.

mod alloc_counter;
mod detect_common;
mod ort_support;

use rcmot_assoc::cfd::{CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use rcmot_radar_detect::cfd_branch::{self, RadarBranchConfig};
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use shm_types::{
    CameraDetections, CameraFrameHeader, FEATURE_DIM, FrameHeader, PixelFormat, RadarDetections,
};
use std::path::PathBuf;

fn counted(f: impl FnOnce()) -> u64 {
    let c = alloc_counter::count_this_thread(f);
    c.allocs + c.loan_rcs
}

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models")
}

/// Allocations of a bare run of `model` on zero inputs of the given shapes (after a warm-up).
fn ort_only(model: &str, a: (&str, Vec<usize>), b: (&str, Vec<usize>), out_len: usize) -> u64 {
    let rt = rcmot_onnx::init_default(None).unwrap();
    let mut m = rcmot_onnx::Model::load(&rt, &models().join(model), &Default::default()).unwrap();
    let da = vec![0f32; a.1.iter().product()];
    let db = vec![0f32; b.1.iter().product()];
    let mut out = vec![0f32; out_len];
    let output = if model == "cfd_head.onnx" {
        "score"
    } else {
        "embedding"
    };
    let mut run = || {
        m.run2_f32_views((a.0, &a.1, &da), (b.0, &b.1, &db), output, &mut out)
            .unwrap();
    };
    run();
    counted(run)
}

#[test]
fn the_learned_cfd_allocates_nothing_of_ours_per_frame() {
    if !ort_support::ort_available() {
        return;
    }
    // Radar: a 128×128×64 cube with three targets, CFAR + the radar branch.
    let h = detect_common::header(128, 128, 64);
    let mut cube = detect_common::noise_cube(&h, 5);
    for (r, a) in [(20.0, 30.0), (50.0, 64.0), (90.0, 100.0)] {
        detect_common::add_target(&h, &mut cube, r, a, 10.0, 80.0);
    }
    let cfg = DetectorConfig {
        cfd: Some(RadarBranchConfig {
            model: models().join("cfd_radar.onnx"),
            onnxruntime: None,
            intra_threads: 1,
        }),
        ..DetectorConfig::default()
    };
    let mut det = RadarDetector::new(cfg, &h).unwrap();
    let mut radar = Box::new(RadarDetections::EMPTY);
    det.detect(&h, &cube, &mut radar).unwrap();
    let n = radar.count as usize;
    assert!(n >= 3, "{n} radar detections");
    let ours = counted(|| det.detect(&h, &cube, &mut radar).unwrap());
    let ort = ort_only(
        "cfd_radar.onnx",
        (
            cfd_branch::CROP_INPUT,
            vec![n, 2, cfd_branch::CROP_RANGE, cfd_branch::CROP_AZIMUTH, 64],
        ),
        (
            cfd_branch::GEOMETRY_INPUT,
            vec![n, cfd_branch::GEOMETRY_LEN],
        ),
        64 * FEATURE_DIM,
    );
    eprintln!("radar detect + branch: {ours} allocation(s), ONNX Runtime's run alone {ort}");
    assert!(
        ours <= ort,
        "radar detect + branch allocated {ours}×, ORT alone {ort}×"
    );
    assert!(radar.as_slice()[0].feature.iter().any(|&x| x != 0.0));

    // Camera: a rendered frame, the shipped detector + the image branch.
    let sc = rcmot_sim::Scenario::load("campus-street").unwrap();
    let mut r = rcmot_render::Renderer::new(&sc, 121, Default::default());
    let (w, hh) = r.image_size();
    let mut rgb = vec![0u8; 3 * (w * hh) as usize];
    r.render(60, &mut rgb, 3 * w as usize).unwrap();
    let hdr = CameraFrameHeader::packed(FrameHeader::default(), w, hh, PixelFormat::Rgb8);
    let mut pd = PixelDetector::load(&PixelDetectorConfig {
        cfd_model: Some(models().join("cfd_image.onnx")),
        ..PixelDetectorConfig::for_model(models().join("camera_detector.onnx"))
    })
    .unwrap();
    let mut cam = Box::new(CameraDetections::EMPTY);
    pd.detect(&hdr, &rgb, &mut cam).unwrap();
    let nc = cam.count as usize;
    assert!(nc >= 1, "no camera boxes");
    let view = pd.view(&hdr, &rgb).unwrap();
    let ours = counted(|| pd.fill(&view, &mut cam));
    let ort = ort_only(
        "cfd_image.onnx",
        (
            rcmot_camera_detect::cfd_branch::CROP_INPUT,
            vec![nc, 3, 32, 32],
        ),
        (rcmot_camera_detect::cfd_branch::GEOMETRY_INPUT, vec![nc, 4]),
        64 * FEATURE_DIM,
    );
    eprintln!("camera fill + branch: {ours} allocation(s), ONNX Runtime's run alone {ort}");
    assert!(
        ours <= ort,
        "fill + image branch allocated {ours}×, ORT alone {ort}×"
    );

    // The head on every pair of the frame.
    let mut head = rcmot_assoc::onnx_cfd::load_head(&models().join("cfd_head.onnx")).unwrap();
    let fv = FrameView {
        t_radar_ns: 0,
        t_camera_ns: 0,
        radar: radar.as_slice(),
        camera: cam.as_slice(),
        image_width: w,
        image_height: hh,
    };
    let mut scores = ScoreMatrix::new();
    head.score_frame(&fv, &mut scores);
    let ours = counted(|| head.score_frame(&fv, &mut scores));
    let ort = ort_only(
        "cfd_head.onnx",
        ("radar_feature", vec![n * nc, FEATURE_DIM]),
        ("camera_feature", vec![n * nc, FEATURE_DIM]),
        64 * 64,
    );
    eprintln!("head score_frame: {ours} allocation(s), ONNX Runtime's run alone {ort}");
    assert!(
        ours <= ort,
        "score_frame allocated {ours}×, ORT alone {ort}×"
    );
    assert_eq!(head.failed_runs, 0);
}
