//! RadarYOLO backend: any YOLO ONNX model on the RA image.
//!
//! The dB heatmap (R rows = range, A columns = azimuth) is mapped from `[db_min, db_max]` to
//! `[0, 1]` (per-frame min/max when both are 0), letterboxed into the model input (size read from
//! the model) and replicated to its channels; boxes after decode + NMS are mapped back to RA bins,
//! and each box centre becomes a detection (as in the paper), its class from the class-name file.

use rcmot_onnx::{ExecutionProvider, ModelOptions, YoloLayout, YoloModel, YoloOptions};
use serde::{Deserialize, Serialize};
use shm_types::ObjectClass;
use std::path::PathBuf;

/// `[yolo]` table of the detector config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadarYoloConfig {
    /// The ONNX model.
    pub model: PathBuf,
    /// Class names, one per line, in model order (RADDet/COCO names; others map to unknown).
    #[serde(default)]
    pub class_names: Option<PathBuf>,
    /// The ONNX Runtime library (default: `ORT_DYLIB_PATH`, then `.venv`).
    #[serde(default)]
    pub onnxruntime: Option<PathBuf>,
    /// Execution provider: `cpu`, `cuda` or `tensorrt` (`provider` is read as an older
    /// spelling). One the loaded ONNX Runtime lacks is an error naming it and the library.
    #[serde(default, alias = "provider")]
    pub execution_provider: ExecutionProvider,
    /// Run on the CPU (with a warning) when `execution_provider` is not available.
    #[serde(default)]
    pub execution_provider_fallback: bool,
    /// Output layout (`auto`, `v5`, `v8`).
    #[serde(default)]
    pub layout: YoloLayout,
    /// Minimum score.
    #[serde(default = "default_conf")]
    pub conf_threshold: f32,
    /// NMS IoU threshold.
    #[serde(default = "default_iou")]
    pub iou_threshold: f32,
    /// dB mapped to 0 (with `db_max_db = 0` too: per-frame minimum).
    #[serde(default)]
    pub db_min_db: f32,
    /// dB mapped to 1 (with `db_min_db = 0` too: per-frame maximum).
    #[serde(default)]
    pub db_max_db: f32,
}

fn default_conf() -> f32 {
    0.25
}
fn default_iou() -> f32 {
    0.45
}

/// Errors of the RadarYOLO backend.
#[derive(Debug, thiserror::Error)]
pub enum RadarYoloError {
    /// ONNX Runtime could not be found or loaded.
    #[error(transparent)]
    Runtime(#[from] rcmot_onnx::InitError),
    /// Model loading or inference failed.
    #[error(transparent)]
    Model(#[from] rcmot_onnx::ModelError),
    /// The class-name file could not be read.
    #[error("reading class names {path}: {source}")]
    ClassNames {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

/// A box in RA bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaBox {
    /// Centre range bin (fractional).
    pub center_row: f32,
    /// Centre azimuth bin (fractional).
    pub center_col: f32,
    /// Box range bins, inclusive, clamped to the map.
    pub row_lo: usize,
    /// Box range bins.
    pub row_hi: usize,
    /// Box azimuth bins.
    pub col_lo: usize,
    /// Box azimuth bins.
    pub col_hi: usize,
    /// Model score.
    pub score: f32,
    /// Class.
    pub class: ObjectClass,
}

/// The loaded model and reused buffers.
#[derive(Debug)]
pub struct RadarYolo {
    model: YoloModel,
    classes: Vec<ObjectClass>,
    db_range: (f32, f32),
    boxes: Vec<RaBox>,
    scratch: Vec<f32>,
}

/// Reads a class-name file: one name per line, blank lines and `#` comments skipped.
pub fn read_class_names(path: &std::path::Path) -> Result<Vec<String>, std::io::Error> {
    Ok(std::fs::read_to_string(path)?
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect())
}

impl RadarYolo {
    /// Initialises ONNX Runtime (once per process), loads the model and the class names.
    pub fn new(cfg: &RadarYoloConfig, rows: usize, cols: usize) -> Result<Self, RadarYoloError> {
        let rt = rcmot_onnx::init_default(cfg.onnxruntime.as_deref())?;
        let names = match &cfg.class_names {
            Some(p) => read_class_names(p).map_err(|source| RadarYoloError::ClassNames {
                path: p.clone(),
                source,
            })?,
            None => Vec::new(),
        };
        let classes = names
            .iter()
            .map(|n| ObjectClass::from_name(n).unwrap_or(ObjectClass::Unknown))
            .collect::<Vec<_>>();
        let opts = YoloOptions {
            model: ModelOptions::with_provider(
                cfg.execution_provider,
                cfg.execution_provider_fallback,
            ),
            layout: cfg.layout,
            num_classes: (!names.is_empty()).then_some(names.len()),
            conf_threshold: cfg.conf_threshold,
            iou_threshold: cfg.iou_threshold,
            max_detections: 100,
            default_input_size: 256,
            ..YoloOptions::default()
        };
        let model = YoloModel::load(&rt, &cfg.model, opts)?;
        let mut y = Self {
            model,
            classes,
            db_range: (cfg.db_min_db, cfg.db_max_db),
            boxes: Vec::with_capacity(128),
            scratch: Vec::with_capacity(rows * cols),
        };
        // One run on an empty map at start: ONNX Runtime's first run of a session plans and
        // allocates (~100 ms here), which would otherwise land on the first radar frame.
        y.scratch.resize(rows * cols, 0.0);
        let blank = std::mem::take(&mut y.scratch);
        let warm = y.run(&blank, rows, cols);
        y.scratch = blank;
        y.scratch.clear();
        warm?;
        y.boxes.clear();
        Ok(y)
    }

    /// Makes room for `rows × cols` maps (the noise reference's scratch), so frames of these
    /// dims allocate nothing.
    pub fn reserve(&mut self, rows: usize, cols: usize) {
        let n = rows * cols;
        if self.scratch.capacity() < n {
            self.scratch.reserve(n - self.scratch.len());
        }
    }

    /// Runs the model on the dB heatmap (`rows × cols`).
    pub fn run(&mut self, db: &[f32], rows: usize, cols: usize) -> Result<(), RadarYoloError> {
        let (lo, hi) = if self.db_range == (0.0, 0.0) {
            db.iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)))
        } else {
            self.db_range
        };
        self.model.set_input_gray_f32(db, cols, rows, lo, hi)?;
        let dets = self.model.infer()?;
        self.boxes.clear();
        for d in dets {
            let [x0, y0, x1, y1] = d.bbox;
            let clamp_c = |x: f32| (x.max(0.0) as usize).min(cols - 1);
            let clamp_r = |y: f32| (y.max(0.0) as usize).min(rows - 1);
            // Pixel (col, row) covers [c, c+1): the bin of a centre x is x − 0.5.
            self.boxes.push(RaBox {
                center_row: (0.5 * (y0 + y1) - 0.5).clamp(0.0, (rows - 1) as f32),
                center_col: (0.5 * (x0 + x1) - 0.5).clamp(0.0, (cols - 1) as f32),
                row_lo: clamp_r(y0),
                row_hi: clamp_r(y1 - 1e-3).max(clamp_r(y0)),
                col_lo: clamp_c(x0),
                col_hi: clamp_c(x1 - 1e-3).max(clamp_c(x0)),
                score: d.score,
                class: self
                    .classes
                    .get(d.class_index)
                    .copied()
                    .unwrap_or(ObjectClass::Unknown),
            });
        }
        Ok(())
    }

    /// Boxes of the last run, by descending score.
    pub fn boxes(&self) -> &[RaBox] {
        &self.boxes
    }

    /// Median linear power (noise reference for the SNR of YOLO detections).
    pub fn noise_reference(&mut self, power: &[f32]) -> f32 {
        self.scratch.clear();
        self.scratch.extend_from_slice(power);
        if self.scratch.is_empty() {
            return 1.0;
        }
        let mid = self.scratch.len() / 2;
        let (_, m, _) = self.scratch.select_nth_unstable_by(mid, f32::total_cmp);
        *m
    }
}
