//! ONNX Runtime availability for the tests of learned models (root package tests only: they
//! have `rcmot_onnx` as a dev-dependency).

/// Whether ONNX Runtime can be found (`rcmot_onnx::find_onnxruntime`): tests of learned models
/// skip without it, except under CI (`CI`) or `RCMOT_REQUIRE_ORT`, where its absence fails.
pub fn ort_available() -> bool {
    match rcmot_onnx::find_onnxruntime(None) {
        Ok(_) => true,
        Err(e) => {
            let required =
                std::env::var_os("CI").is_some() || std::env::var_os("RCMOT_REQUIRE_ORT").is_some();
            assert!(
                !required,
                "ONNX Runtime required (CI / RCMOT_REQUIRE_ORT set): {e}"
            );
            eprintln!("skipping: {e}");
            false
        }
    }
}
