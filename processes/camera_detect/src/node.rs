//! [`CameraNode`]: the process `camera_detect` as a [`rcmot_ipc::runtime::Source`], and its
//! command-line options ([`CameraArgs`]).
//!
//! - `--source sim-boxes` (`sim` is an older spelling, deprecated): boxes from the simulator's
//!   truth, no pixels; camera frame `j` is captured at `sim_epoch + offset + j·period` of the
//!   scenario (the same epoch as the radar's `sim` source, so both see one world); a camera
//!   outage publishes nothing.
//! - `--source csv`: replays a recording's `camera.csv` (`frame,t_ns,class,conf,u0,v0,u1,v1`),
//!   frame by frame at `sim_epoch + t_ns` (`--pace realtime`, default) or as fast as possible;
//!   the image size comes from the recording's `meta.json` next to the CSV, else
//!   `--image-width/--image-height`. A row due more than `--max-gap-ms` after the previous frame
//!   (e.g. `t_ns = 1e18`) is refused and counted as `rejected` instead of being waited for.
//! - `--source images`: a directory of image files through a YOLO ONNX model
//!   ([`crate::ImageSource`]; `--model`, `--onnxruntime`, `--timestamps`).
//! - `--source frames`: camera frames from `camera_ingest` over shared memory through a YOLO
//!   ONNX model: not a source but a stage ([`crate::frames_node::FramesStage`], started by
//!   `main` through [`CameraArgs::frames_config`]); `--model` or `--source-config`.
//!
//! Every detection gets the built-in 128-d camera feature ([`crate::builtin_feature`]) unless
//! the source computed one. `seq` is gap-free per run (outage frames are not published).

use std::path::PathBuf;

use clap::ValueEnum;
use rcmot_ipc::ValuePublisher;
use rcmot_ipc::runtime::{BoxError, FrameInfo, Produced, Setup, Source};
use rcmot_ipc::service::ValueLoan;
use shm_types::{
    CameraDetections, FrameHeader, ServiceSizing, Stage, monotonic_ns, service_names as names,
};

#[cfg(feature = "sim")]
use crate::SimSource;
use crate::{CameraError, CameraSource, CsvSource, ImageSource, Pacing};

/// Where detections come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    /// Boxes from the built-in simulator (live, no pixels); `sim` is accepted as an older name.
    #[value(name = "sim-boxes", alias = "sim")]
    Sim,
    /// Camera frames (`camera_frames` service) through a YOLO ONNX model.
    Frames,
    /// A recording's camera.csv.
    Csv,
    /// Image files through a YOLO ONNX model.
    Images,
}

/// Replay pacing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Pace {
    /// At the recorded capture times.
    Realtime,
    /// As fast as possible.
    Fast,
}

/// The process's source options.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Where detections come from.
    #[arg(long, value_enum, default_value = "sim")]
    pub source: SourceKind,
    /// sim: scenario preset name or TOML path.
    #[arg(long, default_value = "campus-street")]
    pub scenario: String,
    /// sim: seed (same seed → same data as `rcmot sim`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// sim / csv: time 0 of the scenario / recording as CLOCK_MONOTONIC ns (default: now).
    #[arg(long)]
    pub sim_epoch_ns: Option<u64>,
    /// csv: the camera.csv of a recording.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// csv: pacing.
    #[arg(long, value_enum, default_value = "realtime")]
    pub pace: Pace,
    /// csv: image width when the recording has no meta.json.
    #[arg(long, default_value_t = 640)]
    pub image_width: u32,
    /// csv: image height when the recording has no meta.json.
    #[arg(long, default_value_t = 480)]
    pub image_height: u32,
    /// images: directory of image files.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// images: YOLO ONNX model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// images: `file,t_ns` timestamp list (default: files by name at 30 fps).
    #[arg(long)]
    pub timestamps: Option<PathBuf>,
    /// images / frames: ONNX Runtime library (default: the usual search, see rcmot_onnx).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
    /// frames: a camera source TOML with `kind = "frames"` (model, classes, provider,
    /// thresholds; see `crate::pixels::PixelDetectorConfig`) instead of the options below.
    #[arg(long)]
    pub source_config: Option<PathBuf>,
    /// images / frames: class names, one per line in model order (default for frames: the
    /// model's `names` metadata, else COCO-80).
    #[arg(long)]
    pub class_names: Option<PathBuf>,
    /// images / frames: ONNX Runtime execution provider (`cpu`, `cuda`, `tensorrt`).
    #[arg(long, default_value = "cpu")]
    pub execution_provider: rcmot_onnx::ExecutionProvider,
    /// images / frames: run on the CPU (warning) when the provider is not available.
    #[arg(long)]
    pub execution_provider_fallback: bool,
    /// frames: minimum score.
    #[arg(long, default_value_t = 0.25)]
    pub conf_threshold: f32,
    /// frames: letterbox sampling (`bilinear`, `nearest`).
    #[arg(long, default_value = "bilinear")]
    pub resize: String,
    /// frames: the learned CFD's image branch (e.g. models/cfd_image.onnx): each box's
    /// feature becomes its 128-d embedding (for `cfd = "onnx"` in calibrate and track).
    #[arg(long)]
    pub cfd_image_model: Option<PathBuf>,
}

impl CameraArgs {
    /// The detector of `--source frames`: `--source-config` (`kind = "frames"`), else built
    /// from `--model` and the other options.
    pub fn frames_config(&self) -> Result<crate::pixels::PixelDetectorConfig, CameraSetupError> {
        if let Some(p) = &self.source_config {
            return match crate::SourceConfig::load(p) {
                Ok(crate::SourceConfig::Frames(c)) => Ok(c),
                Ok(_) => Err(CameraSetupError::Config(format!(
                    "{}: --source frames needs kind = \"frames\"",
                    p.display()
                ))),
                Err(e) => Err(CameraSetupError::Config(e.to_string())),
            };
        }
        let model = self.model.clone().ok_or(CameraSetupError::Missing(
            "--source frames needs --model <yolo.onnx> or --source-config <toml>",
        ))?;
        let resize = match self.resize.as_str() {
            "bilinear" => rcmot_onnx::Resize::Bilinear,
            "nearest" => rcmot_onnx::Resize::Nearest,
            other => {
                return Err(CameraSetupError::Config(format!(
                    "--resize {other}: expected bilinear or nearest"
                )));
            }
        };
        let cfg = crate::pixels::PixelDetectorConfig {
            class_names: self.class_names.clone(),
            onnxruntime: self.onnxruntime.clone(),
            execution_provider: self.execution_provider,
            execution_provider_fallback: self.execution_provider_fallback,
            conf_threshold: self.conf_threshold,
            resize,
            cfd_model: self.cfd_image_model.clone(),
            ..crate::pixels::PixelDetectorConfig::for_model(model)
        };
        rcmot_config::Validate::validate(&cfg)
            .map_err(|e| CameraSetupError::Config(format!("command line: {e}")))?;
        Ok(cfg)
    }
}

/// Errors of building the camera source.
#[derive(Debug, thiserror::Error)]
pub enum CameraSetupError {
    /// A required option is missing.
    #[error("{0}")]
    Missing(&'static str),
    /// A config file or option value is invalid.
    #[error("{0}")]
    Config(String),
    /// A source or its metadata failed to open.
    #[error("{what}: {source}")]
    Open {
        /// What was opened.
        what: String,
        /// The cause.
        source: CameraError,
    },
}

fn make_source(args: &CameraArgs) -> Result<Box<dyn CameraSource>, CameraSetupError> {
    let epoch_ns = args.sim_epoch_ns.unwrap_or_else(monotonic_ns);
    let pacing = match args.pace {
        Pace::Realtime => Pacing::Realtime,
        Pace::Fast => Pacing::AsFastAsPossible,
    };
    let open = |what: String| move |source| CameraSetupError::Open { what, source };
    Ok(match args.source {
        #[cfg(not(feature = "sim"))]
        SourceKind::Sim => {
            return Err(CameraSetupError::Missing(
                "--source sim needs the `sim` feature (this binary was built without the simulator)",
            ));
        }
        SourceKind::Frames => {
            return Err(CameraSetupError::Missing(
                "--source frames runs as a stage (FramesStage), not a source",
            ));
        }
        #[cfg(feature = "sim")]
        SourceKind::Sim => Box::new(
            SimSource::new(&args.scenario, args.seed, epoch_ns)
                .map_err(open(format!("loading scenario {:?}", args.scenario)))?,
        ),
        SourceKind::Csv => {
            let path = args.csv.clone().ok_or(CameraSetupError::Missing(
                "--source csv needs --csv <camera.csv>",
            ))?;
            let meta = path.parent().map(|d| d.join("meta.json"));
            let (size, period_ns) = match meta.filter(|m| m.exists()) {
                Some(m) => {
                    let meta = rcmot_recording::read_meta(&m)
                        .map_err(|e| open(format!("reading {}", m.display()))(e.into()))?;
                    ((meta.image_width, meta.image_height), meta.camera_period_ns)
                }
                None => ((args.image_width, args.image_height), 0),
            };
            let src = CsvSource::from_csv(&path, size, period_ns, pacing)
                .map_err(open(format!("reading {}", path.display())))?;
            Box::new(src.with_epoch(epoch_ns))
        }
        SourceKind::Images => {
            let (Some(dir), Some(model)) = (args.images.clone(), args.model.clone()) else {
                return Err(CameraSetupError::Missing(
                    "--source images needs --images <dir> and --model <yolo.onnx>",
                ));
            };
            let cfg = crate::ImageSourceConfig {
                dir,
                timestamps: args.timestamps.clone(),
                period_ms: 1000.0 / 30.0,
                model,
                class_names: args.class_names.clone(),
                feature_model: None,
                onnxruntime: args.onnxruntime.clone(),
                execution_provider: args.execution_provider,
                execution_provider_fallback: args.execution_provider_fallback,
                layout: Default::default(),
                conf_threshold: 0.25,
                iou_threshold: 0.45,
                pacing,
            };
            Box::new(ImageSource::open(&cfg).map_err(open("opening the image source".into()))?)
        }
    })
}

/// Gives every detection without a feature the built-in one.
fn fill_features(d: &mut CameraDetections) {
    let (w, h) = (d.image_width, d.image_height);
    let n = d.as_slice().len();
    for det in d.detections.iter_mut().take(n) {
        if det.feature.iter().all(|&x| x == 0.0) {
            det.feature = crate::builtin_feature(det, w, h);
        }
    }
}

/// The `camera_detect` process: one of the camera sources writing into the loaned detections.
pub struct CameraNode {
    source: Box<dyn CameraSource>,
    /// Frames published so far: the next frame's `seq` (gap-free).
    seq: u64,
    /// Lockstep replay of a recording: the sensor time is the recorded `t_ns`.
    recorded: bool,
}

impl std::fmt::Debug for CameraNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraNode")
            .field("seq", &self.seq)
            .finish_non_exhaustive()
    }
}

impl Source for CameraNode {
    type Config = CameraArgs;
    type Output = ValuePublisher<CameraDetections>;
    const ID: Stage = Stage::CameraDetect;

    fn new(args: CameraArgs, setup: &mut Setup<'_>) -> Result<(Self, Self::Output), BoxError> {
        let source = make_source(&args)?;
        let output = ValuePublisher::open(
            setup.node(),
            names::CAMERA_DETECTIONS,
            &ServiceSizing::DETECTIONS,
        )?;
        tracing::info!(source = ?args.source, "camera_detect ready");
        // Lockstep on a recording: frames carry the recorded `t_ns`, as in `rcmot replay`.
        let recorded = args.source == SourceKind::Csv && setup.lockstep();
        Ok((
            Self {
                source,
                seq: 0,
                recorded,
            },
            output,
        ))
    }

    fn produce(
        &mut self,
        loan: &mut ValueLoan<'_, CameraDetections>,
    ) -> Result<Produced, BoxError> {
        let d = loan.payload_mut();
        let Some(frame) = self.source.next(d)? else {
            return Ok(Produced::End);
        };
        fill_features(d);
        if d.overflow > 0 {
            tracing::debug!(
                seq = self.seq,
                overflow = d.overflow,
                "camera detections beyond capacity were counted"
            );
        }
        Ok(Produced::Frame(FrameInfo {
            seq: self.seq,
            t_capture_ns: frame.t_capture_ns,
            t_recorded_ns: self.recorded.then_some(frame.t_sensor_ns),
            due_ns: frame.due_ns,
            late_frames: frame.skipped,
            ..FrameInfo::default()
        }))
    }

    fn published(&mut self, _frame: &FrameHeader) {
        self.seq += 1;
    }

    fn rejected(&self) -> u64 {
        self.source.rejected()
    }
}
