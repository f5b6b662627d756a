//! The paper's learned Common Feature Discriminator head as an ONNX model (feature `onnx`),
//! used by `calibrate` (`cfd = "onnx"`, `cfd_model`) and by `track` (`--cfd-model`).
//!
//! Model signature: inputs `radar_feature` `[N, 128]` and `camera_feature` `[N, 128]` (f32), output
//! `score` `[N, 1]` in [0, 1] (concat → MLP → sigmoid). All pairs of a frame are scored in one
//! batch. The features are the ones the detectors put into `RadarDetection::feature` and
//! `CameraDetection::feature`: for the shipped `models/cfd_head.onnx`, the embeddings of the
//! radar branch (`radar_detect`, `[cfd]` of its TOML) and the image branch (`camera_detect
//! --cfd-image-model`), trained together by `tools/train/cfd.py`.
//!
//! ```no_run
//! use rcmot_assoc::onnx_cfd::OnnxCfd;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let rt = rcmot_onnx::init_default(None)?;
//! let cfd = OnnxCfd::load(&rt, "models/cfd_head.onnx".as_ref(), &Default::default())?;
//! # Ok(()) }
//! ```

use crate::cfd::{CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_onnx::{Model, ModelError, ModelOptions, Runtime};
use shm_types::{
    CameraDetection, FEATURE_DIM, MAX_CAMERA_DETECTIONS, MAX_RADAR_DETECTIONS, RadarDetection,
};
use std::path::Path;

/// Input name of the radar features.
pub const RADAR_INPUT: &str = "radar_feature";
/// Input name of the camera features.
pub const CAMERA_INPUT: &str = "camera_feature";
/// Output name of the scores.
pub const SCORE_OUTPUT: &str = "score";

/// ONNX CFD head. Failures of a run are logged once per frame at `warn` and score 0 (no pairs).
#[derive(Debug)]
pub struct OnnxCfd {
    model: Model,
    radar: Vec<f32>,
    camera: Vec<f32>,
    out: Vec<f32>,
    /// Runs that failed (counted, the frame gets no pairs).
    pub failed_runs: u64,
}

impl OnnxCfd {
    /// Loads the model and checks its input and output names.
    pub fn load(rt: &Runtime, path: &Path, opts: &ModelOptions) -> Result<Self, ModelError> {
        let model = Model::load(rt, path, opts)?;
        for name in [RADAR_INPUT, CAMERA_INPUT] {
            if !model.inputs().iter().any(|i| i.name == name) {
                return Err(ModelError::Signature {
                    model: path.to_path_buf(),
                    reason: format!("the CFD head needs an input named `{name}`"),
                });
            }
        }
        if !model.outputs().iter().any(|o| o.name == SCORE_OUTPUT) {
            return Err(ModelError::Signature {
                model: path.to_path_buf(),
                reason: format!("the CFD head needs an output named `{SCORE_OUTPUT}`"),
            });
        }
        let n = MAX_CAMERA_DETECTIONS * MAX_RADAR_DETECTIONS * FEATURE_DIM;
        Ok(Self {
            model,
            radar: Vec::with_capacity(n),
            camera: Vec::with_capacity(n),
            out: vec![0.0; MAX_CAMERA_DETECTIONS * MAX_RADAR_DETECTIONS],
            failed_runs: 0,
        })
    }

    fn run(&mut self, n: usize) -> bool {
        let shape = [n, FEATURE_DIM];
        let res = self.model.run2_f32_views(
            (RADAR_INPUT, &shape, &self.radar[..n * FEATURE_DIM]),
            (CAMERA_INPUT, &shape, &self.camera[..n * FEATURE_DIM]),
            SCORE_OUTPUT,
            &mut self.out,
        );
        match res {
            Ok(len) if len >= n => true,
            Ok(len) => {
                self.failed_runs += 1;
                tracing::warn!(len, n, "CFD head returned too few scores");
                false
            }
            Err(e) => {
                self.failed_runs += 1;
                tracing::warn!(error = %e, "CFD head run failed");
                false
            }
        }
    }
}

/// Loads ONNX Runtime (the usual search: `ORT_DYLIB_PATH`, then `.venv`) and the head at `path`.
pub fn load_head(path: &Path) -> Result<OnnxCfd, String> {
    let rt = rcmot_onnx::init_default(None).map_err(|e| e.to_string())?;
    OnnxCfd::load(&rt, path, &ModelOptions::default()).map_err(|e| e.to_string())
}

impl CommonFeatureDiscriminator for OnnxCfd {
    fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32 {
        self.radar.clear();
        self.camera.clear();
        self.radar.extend_from_slice(&r.feature);
        self.camera.extend_from_slice(&c.feature);
        if self.run(1) {
            self.out
                .first()
                .copied()
                .filter(|s| s.is_finite())
                .unwrap_or(0.0)
        } else {
            0.0
        }
    }

    fn score_frame(&mut self, frame: &FrameView<'_>, out: &mut ScoreMatrix) {
        let nc = frame.camera.len().min(MAX_CAMERA_DETECTIONS);
        let nr = frame.radar.len().min(MAX_RADAR_DETECTIONS);
        out.reset(nc, nr);
        if nc == 0 || nr == 0 {
            return;
        }
        self.radar.clear();
        self.camera.clear();
        for c in frame.camera.iter().take(nc) {
            for r in frame.radar.iter().take(nr) {
                self.radar.extend_from_slice(&r.feature);
                self.camera.extend_from_slice(&c.feature);
            }
        }
        if !self.run(nc * nr) {
            return;
        }
        for i in 0..nc {
            for j in 0..nr {
                out.set(i, j, self.out.get(i * nr + j).copied().unwrap_or(0.0));
            }
        }
    }

    fn name(&self) -> &'static str {
        "onnx"
    }
}
