//! Camera detection on pixels: a YOLO ONNX model run on camera frames read in place from the
//! `camera_frames` shared-memory service ([`PixelDetector`]; the process adapter is
//! [`crate::frames_node::FramesStage`]).
//!
//! Per frame: [`CameraFrameHeader::validate`] (a bad header is counted and refused, its pixels
//! never read) → letterbox straight from the sample's bytes into the model's input tensor
//! ([`rcmot_onnx::Letterboxer`]: RGB8, BGR8, GRAY8, NV12, YUYV) → ONNX Runtime → decode (+ NMS) →
//! classes mapped to [`ObjectClass`] → [`CameraDetections`] with the frame's own
//! [`shm_types::FrameHeader`] (so latency is measured from capture) and the built-in feature
//! (box geometry + the crop descriptor of the box's pixels, read in place: [`crate::pixel_feature`]).
//! The input tensor, the sampling tables and the output buffers are allocated at load; rcmot's
//! per-frame work allocates nothing (`tests/detect_frames_alloc.rs`).
//!
//! Classes: a `class_names` file (one name per line, model order) if configured, else the
//! model's ultralytics `names` metadata, else COCO-80 indices. Names that are not an rcmot
//! class (`traffic light`, …) are dropped and counted ([`PixelStats::unknown_class`]).

use crate::{CameraError, pixel_feature};
use rcmot_onnx::{
    ExecutionProvider, FrameView, ModelOptions, Resize, Runtime, YoloLayout, YoloModel, YoloOptions,
};
use serde::{Deserialize, Serialize};
use shm_types::{
    CameraDetection, CameraDetections, CameraFrameError, CameraFrameHeader, ObjectClass,
};
use std::path::{Path, PathBuf};

/// Detector settings of the `frames` source (TOML, or the `--model …` command-line options).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PixelDetectorConfig {
    /// YOLO detector model (ultralytics ONNX export: v5, v8/v11, or end-to-end).
    pub model: PathBuf,
    /// Class names in model order, one per line; default: the model's `names` metadata, else
    /// COCO-80 indices.
    #[serde(default)]
    pub class_names: Option<PathBuf>,
    /// ONNX Runtime library (default: `ORT_DYLIB_PATH`, then `.venv`).
    #[serde(default)]
    pub onnxruntime: Option<PathBuf>,
    /// Execution provider: `cpu`, `cuda` or `tensorrt`.
    #[serde(default)]
    pub execution_provider: ExecutionProvider,
    /// Run on the CPU (with a warning) when `execution_provider` is not available.
    #[serde(default)]
    pub execution_provider_fallback: bool,
    /// Output layout: `auto`, `v5`, `v8`, `end2end`.
    #[serde(default)]
    pub layout: YoloLayout,
    /// Minimum score.
    #[serde(default = "default_conf")]
    pub conf_threshold: f32,
    /// NMS IoU threshold (v5/v8 outputs).
    #[serde(default = "default_iou")]
    pub iou_threshold: f32,
    /// Most boxes per frame kept from the model (the message holds
    /// [`shm_types::MAX_CAMERA_DETECTIONS`]).
    #[serde(default = "default_max_detections")]
    pub max_detections: usize,
    /// Letterbox sampling: `bilinear` (as ultralytics) or `nearest`.
    #[serde(default)]
    pub resize: Resize,
    /// ONNX Runtime intra-op threads (0 = its default, all cores).
    #[serde(default = "default_threads")]
    pub intra_threads: usize,
    /// The learned CFD's image branch (`models/cfd_image.onnx`, [`crate::cfd_branch`]): when
    /// set, each box's feature is its 128-d embedding instead of the built-in feature; pair it
    /// with the radar branch in `radar_detect` and `cfd = "onnx"` in `calibrate` and `track`.
    #[serde(default)]
    pub cfd_model: Option<PathBuf>,
}

fn default_conf() -> f32 {
    0.25
}
fn default_iou() -> f32 {
    0.45
}
fn default_max_detections() -> usize {
    shm_types::MAX_CAMERA_DETECTIONS
}
fn default_threads() -> usize {
    1
}

impl PixelDetectorConfig {
    /// The defaults for `model`.
    pub fn for_model(model: PathBuf) -> Self {
        Self {
            model,
            class_names: None,
            onnxruntime: None,
            execution_provider: ExecutionProvider::Cpu,
            execution_provider_fallback: false,
            layout: YoloLayout::Auto,
            conf_threshold: default_conf(),
            iou_threshold: default_iou(),
            max_detections: default_max_detections(),
            resize: Resize::Bilinear,
            intra_threads: default_threads(),
            cfd_model: None,
        }
    }

    /// Reads the config from TOML (`rcmot_config::load`).
    pub fn load(path: &Path) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::load(path)
    }

    /// Parses the config; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::parse(text, origin)
    }
}

impl rcmot_config::Validate for PixelDetectorConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        use rcmot_config::check;
        check::in_range("conf_threshold", f64::from(self.conf_threshold), 0.0, 1.0)?;
        check::in_range("iou_threshold", f64::from(self.iou_threshold), 0.0, 1.0)?;
        check::in_range("max_detections", self.max_detections as f64, 1.0, 100_000.0)?;
        check::in_range("intra_threads", self.intra_threads as f64, 0.0, 1024.0)?;
        Ok(())
    }
}

/// Errors of detecting one frame.
#[derive(Debug, thiserror::Error)]
pub enum PixelError {
    /// The frame's header does not describe a readable image in its sample (counted in
    /// [`PixelStats::bad_headers`]; the pixels were not read).
    #[error("camera frame seq {seq}: {source}")]
    BadHeader {
        /// The frame's `seq`.
        seq: u64,
        /// What is wrong.
        source: CameraFrameError,
    },
    /// Running the model failed.
    #[error(transparent)]
    Model(#[from] rcmot_onnx::ModelError),
}

/// What a [`PixelDetector`] did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PixelStats {
    /// Frames detected.
    pub frames: u64,
    /// Frames refused because their header was invalid.
    pub bad_headers: u64,
    /// Boxes dropped because their class is not an rcmot class.
    pub unknown_class: u64,
    /// Boxes dropped because the frame's message was full.
    pub overflow: u64,
}

/// A YOLO model on camera frames (one session, created once).
#[derive(Debug)]
pub struct PixelDetector {
    yolo: YoloModel,
    /// Class of each model class index; `None` = not ours. Empty: COCO-80 indices.
    classes: Vec<Option<ObjectClass>>,
    max_detections: usize,
    stats: PixelStats,
    cfd: Option<crate::cfd_branch::ImageBranch>,
}

impl PixelDetector {
    /// Loads ONNX Runtime (once per process) and the model.
    pub fn load(cfg: &PixelDetectorConfig) -> Result<Self, CameraError> {
        let rt = rcmot_onnx::init_default(cfg.onnxruntime.as_deref())?;
        Self::load_with(&rt, cfg)
    }

    /// Loads the model into the runtime `rt`.
    pub fn load_with(rt: &Runtime, cfg: &PixelDetectorConfig) -> Result<Self, CameraError> {
        let names = match &cfg.class_names {
            Some(p) => Some(
                std::fs::read_to_string(p)
                    .map_err(|source| CameraError::Io {
                        what: "reading class names",
                        path: p.clone(),
                        source,
                    })?
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .map(str::to_string)
                    .collect::<Vec<_>>(),
            ),
            None => None,
        };
        let mut model =
            ModelOptions::with_provider(cfg.execution_provider, cfg.execution_provider_fallback);
        model.intra_threads = cfg.intra_threads;
        let yolo = YoloModel::load(
            rt,
            &cfg.model,
            YoloOptions {
                model: model.clone(),
                layout: cfg.layout,
                num_classes: names.as_ref().map(Vec::len),
                conf_threshold: cfg.conf_threshold,
                iou_threshold: cfg.iou_threshold,
                max_detections: cfg.max_detections,
                resize: cfg.resize,
                ..YoloOptions::default()
            },
        )?;
        let names = names.or_else(|| yolo.metadata().names.clone());
        let classes: Vec<Option<ObjectClass>> = names
            .unwrap_or_default()
            .iter()
            .map(|s| ObjectClass::from_name(s).filter(|c| *c != ObjectClass::Unknown))
            .collect();
        tracing::info!(
            model = %cfg.model.display(),
            input = ?yolo.input_size(),
            layout = ?yolo.layout(),
            input_f16 = yolo.input_is_f16(),
            output_f16 = yolo.output_is_f16(),
            classes = classes.iter().flatten().count(),
            provider = ?yolo.model().provider(),
            "pixel detector ready"
        );
        let cfd = match &cfg.cfd_model {
            Some(p) => Some(crate::cfd_branch::ImageBranch::load(rt, p, &model)?),
            None => None,
        };
        Ok(Self {
            yolo,
            classes,
            max_detections: cfg.max_detections,
            stats: PixelStats::default(),
            cfd,
        })
    }

    /// The model.
    pub fn yolo(&self) -> &YoloModel {
        &self.yolo
    }

    /// The model, to run it step by step (benchmarks, the allocation test).
    pub fn yolo_mut(&mut self) -> &mut YoloModel {
        &mut self.yolo
    }

    /// Counters so far.
    pub fn stats(&self) -> PixelStats {
        self.stats
    }

    /// The rcmot class of model class `idx`, if it is one.
    pub fn class_of(&self, idx: usize) -> Option<ObjectClass> {
        if self.classes.is_empty() {
            ObjectClass::from_coco_index(idx)
        } else {
            self.classes.get(idx).copied().flatten()
        }
    }

    /// Validates the frame's header against its sample (counted and refused when bad; the
    /// pixels are not read then) and returns a view of its pixels in place.
    pub fn view<'a>(
        &mut self,
        header: &CameraFrameHeader,
        pixels: &'a [u8],
    ) -> Result<FrameView<'a>, PixelError> {
        let bad = |source| PixelError::BadHeader {
            seq: header.frame.seq,
            source,
        };
        let format = match header.validate(pixels.len()) {
            Ok(f) => f,
            Err(e) => {
                self.stats.bad_headers += 1;
                return Err(bad(e));
            }
        };
        // `validate` checked payload_bytes ≤ len and the size/stride/format arithmetic.
        let used = &pixels[..header.payload_bytes as usize];
        FrameView::new(
            used,
            header.width as usize,
            header.height as usize,
            header.stride as usize,
            format,
        )
        .map_err(|e| {
            self.stats.bad_headers += 1;
            bad(CameraFrameError::PayloadMismatch {
                payload_bytes: header.payload_bytes,
                expected: match e {
                    rcmot_onnx::FrameViewError::TooSmall { need, .. } => need,
                    _ => header.payload_bytes,
                },
                slice_len: pixels.len(),
            })
        })
    }

    /// Validates the frame and letterboxes it into the model input (reading the pixels in
    /// place); returns the image size. Allocates nothing.
    pub fn set_input(
        &mut self,
        header: &CameraFrameHeader,
        pixels: &[u8],
    ) -> Result<(u32, u32), PixelError> {
        let view = self.view(header, pixels)?;
        self.yolo.set_input_frame(&view);
        Ok((header.width, header.height))
    }

    /// Writes the boxes of the last run on `frame` into `out` (cleared first; `out.frame` is
    /// left to the caller): classes mapped, boxes clipped to the image, the built-in feature
    /// with the crop descriptor of each box's pixels — or, with `cfd_model`, each box's
    /// embedding by the CFD image branch (one batched run). Allocates nothing of rcmot's (the
    /// image branch's ONNX Runtime run allocates its output: `tests/cfd_alloc.rs`).
    pub fn fill(&mut self, frame: &FrameView<'_>, out: &mut CameraDetections) {
        let (width, height) = (frame.width() as u32, frame.height() as u32);
        out.clear();
        out.image_width = width;
        out.image_height = height;
        let (wf, hf) = (width as f32, height as f32);
        let mut unknown = 0u64;
        let mut kept = 0usize;
        for d in self.yolo.last_detections() {
            let Some(class) = self.class_of(d.class_index) else {
                unknown += 1;
                continue;
            };
            if kept >= self.max_detections {
                break;
            }
            let b = [
                d.bbox[0].clamp(0.0, wf),
                d.bbox[1].clamp(0.0, hf),
                d.bbox[2].clamp(0.0, wf),
                d.bbox[3].clamp(0.0, hf),
            ];
            let mut cd = CameraDetection::from_box(class, d.score, b);
            cd.feature = pixel_feature(&cd, frame);
            out.push(cd);
            kept += 1;
        }
        self.stats.unknown_class += unknown;
        self.stats.overflow += u64::from(out.overflow);
        if let Some(b) = self.cfd.as_mut() {
            b.embed(frame, out);
        }
    }

    /// Detects one frame: [`PixelDetector::view`], letterbox, the model, [`PixelDetector::fill`];
    /// `out.frame` becomes the frame's header (seq, capture time, stage stamps).
    pub fn detect(
        &mut self,
        header: &CameraFrameHeader,
        pixels: &[u8],
        out: &mut CameraDetections,
    ) -> Result<(), PixelError> {
        let view = self.view(header, pixels)?;
        self.yolo.set_input_frame(&view);
        self.yolo.infer()?;
        self.fill(&view, out);
        out.frame = header.frame;
        self.stats.frames += 1;
        Ok(())
    }
}
