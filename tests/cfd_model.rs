//! The shipped learned CFD (`models/cfd_radar.onnx`, `cfd_image.onnx`, `cfd_head.onnx`; model
//! card `models/cfd.md`) on a recording it has never seen: the simulator records seed 121 of
//! `controlled-1` — not a training seed (1000+), not a validation seed (1–10), not one of the
//! comparison's seeds (101–120) — and the whole offline pipeline runs on it with the learned CFD
//! everywhere the live processes run it (`rcmot_offline::cfd_eval`: the radar branch in the
//! radar detector, the image branch in the pixel camera's detector, the head in the calibrator
//! and the tracker).
//!
//! Floors sit well under what the models measure (printed with `--nocapture`), so a broken or
//! mismatched model (a wrong crop layout, a branch from another training run) fails, and a good
//! one does not flake: the run is deterministic.
//!
//! Also: each part refuses a model of the wrong layout at load, naming the file.
//!
//! Needs ONNX Runtime (`ORT_DYLIB_PATH` or `.venv`): skipped with a note without it, a failure
//! when `CI` or `RCMOT_REQUIRE_ORT` is set.

mod ort_support;

use rcmot_offline::cfd_eval::{CfdEvalOptions, LearnedCfd, evaluate};
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use std::path::PathBuf;

const SEED: u64 = 121;
const SECONDS: f64 = 40.0;
/// Floors (measured values in the model card and printed by this test).
const PRECISION_FLOOR: f64 = 0.8;
const MIN_PAIRS: u64 = 800;
const CAM_TO_RAD_30S_CEILING_M: f32 = 1.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_shipped_cfd_pairs_and_calibrates_on_a_held_out_recording() {
    if !ort_support::ort_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sc = Scenario::load("controlled-1").unwrap();
    write_recording(
        &sc,
        dir.path(),
        &RecordOptions {
            seconds: Some(SECONDS),
            seed: Some(SEED),
        },
        &mut |_, _| {},
    )
    .unwrap();
    let opts = CfdEvalOptions {
        camera_model: root().join("models/camera_detector.onnx"),
        learned: Some(LearnedCfd::in_dir(&root().join("models"))),
        detector: Default::default(),
        calib: Default::default(),
        track: Default::default(),
    };
    let r = evaluate(dir.path(), &opts, &mut |_, _| {}).unwrap();
    eprintln!(
        "learned CFD, controlled-1 seed {SEED}, {SECONDS} s: {} pairs, precision {:.3}, recall \
         {:.3}, CamToRad 30 s {:?} m, fusion MOTA {:.1}",
        r.pairs, r.pair_precision, r.pair_recall, r.cam_to_rad_30s_m, r.fusion_mota
    );
    assert!(r.pairs >= MIN_PAIRS, "{} pairs < {MIN_PAIRS}", r.pairs);
    assert!(
        r.pair_precision >= PRECISION_FLOOR,
        "pair precision {:.3} < {PRECISION_FLOOR}",
        r.pair_precision
    );
    let e = r.cam_to_rad_30s_m.expect("a calibration by 30 s");
    assert!(
        e <= CAM_TO_RAD_30S_CEILING_M,
        "CamToRad after 30 s {e:.2} m > {CAM_TO_RAD_30S_CEILING_M} m"
    );
}

#[test]
fn each_part_refuses_a_model_of_another_layout() {
    if !ort_support::ort_available() {
        return;
    }
    let models = root().join("models");
    let rt = rcmot_onnx::init_default(None).unwrap();
    // The image branch as the radar branch, the radar branch as the image branch, a branch
    // as the head: each refused at load with the file and the input it lacks.
    let e = rcmot_radar_detect::cfd_branch::RadarBranch::load(
        &rcmot_radar_detect::cfd_branch::RadarBranchConfig {
            model: models.join("cfd_image.onnx"),
            onnxruntime: None,
            intra_threads: 1,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("cfd_image.onnx") && e.contains("rad_crop"),
        "{e}"
    );
    let e = rcmot_camera_detect::cfd_branch::ImageBranch::load(
        &rt,
        &models.join("cfd_radar.onnx"),
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("cfd_radar.onnx") && e.contains("image_crop"),
        "{e}"
    );
    let e = rcmot_assoc::onnx_cfd::load_head(&models.join("cfd_radar.onnx")).unwrap_err();
    assert!(
        e.contains("cfd_radar.onnx") && e.contains("radar_feature"),
        "{e}"
    );
    // A missing file names the file.
    let e = rcmot_assoc::onnx_cfd::load_head(&models.join("no_such_head.onnx")).unwrap_err();
    assert!(e.contains("no_such_head.onnx"), "{e}");
    // The calibrator with `cfd = "onnx"` and no model says what is missing.
    let cfg = rcmot_calibrate::CalibConfig {
        cfd: rcmot_assoc::cfd::CfdKind::Onnx,
        ..Default::default()
    };
    let e = match rcmot_calibrate::OnlineCalibrator::new(cfg) {
        Ok(_) => panic!("cfd = \"onnx\" without cfd_model was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("cfd_model"), "{e}");
}
