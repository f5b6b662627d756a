//! A missing or bogus ONNX Runtime library is a clear error, never a panic. Its own test binary,
//! so no real library is loaded in this process first (ONNX Runtime is process-global).

use std::path::Path;

#[test]
fn missing_and_bogus_libraries_are_errors() {
    let e =
        rcmot_onnx::init_runtime(Path::new("/nonexistent/libonnxruntime.so.1.31.1")).unwrap_err();
    assert!(
        e.to_string()
            .contains("/nonexistent/libonnxruntime.so.1.31.1"),
        "{e}"
    );
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("libonnxruntime.so.1.99.0");
    std::fs::write(&fake, b"not a shared library").unwrap();
    let e = rcmot_onnx::init_runtime(&fake).unwrap_err();
    assert!(matches!(e, rcmot_onnx::InitError::Load { .. }), "{e}");
    assert!(e.to_string().contains("libonnxruntime.so.1.99.0"), "{e}");
    // A config path that does not exist is reported as such by the search.
    let e = rcmot_onnx::init_default(Some(Path::new("/nonexistent/ort.so"))).unwrap_err();
    assert!(
        e.to_string().contains("/nonexistent/ort.so") && e.to_string().contains("config"),
        "{e}"
    );
    // The RadarYOLO backend reports it too.
    let h = shm_types::RadCubeHeader {
        range_bins: 8,
        azimuth_bins: 8,
        doppler_bins: 4,
        range_resolution_m: 0.2,
        ..Default::default()
    };
    let cfg = rcmot_radar_detect::DetectorConfig::parse(
        "backend = \"yolo\"\n[yolo]\nmodel = \"fixtures/models/yolov5_const.onnx\"\nonnxruntime = \"/nonexistent/ort.so\"\n",
        "inline",
    )
    .unwrap();
    let e = rcmot_radar_detect::RadarDetector::new(cfg, &h).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/ort.so"), "{e}");
}
