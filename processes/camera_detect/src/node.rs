//! [`CameraNode`]: the process `camera_detect` as a [`rcmot_ipc::runtime::Source`], and its
//! command-line options ([`CameraArgs`]).
//!
//! - `--source sim`: camera frame `j` is captured at `sim_epoch + offset + j·period` of the
//!   scenario (the same epoch as the radar's `sim` source, so both see one world); a camera
//!   outage publishes nothing.
//! - `--source csv`: replays a recording's `camera.csv` (`frame,t_ns,class,conf,u0,v0,u1,v1`),
//!   frame by frame at `sim_epoch + t_ns` (`--pace realtime`, default) or as fast as possible;
//!   the image size comes from the recording's `meta.json` next to the CSV, else
//!   `--image-width/--image-height`. A row due more than `--max-gap-ms` after the previous frame
//!   (e.g. `t_ns = 1e18`) is refused and counted as `rejected` instead of being waited for.
//! - `--source images`: a directory of image files through a YOLO ONNX model
//!   ([`crate::ImageSource`]; `--model`, `--onnxruntime`, `--timestamps`).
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
    /// Built-in simulator (live, truth-free).
    Sim,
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
    /// images: ONNX Runtime library (default: the usual search, see rcmot_onnx).
    #[arg(long)]
    pub onnxruntime: Option<PathBuf>,
}

/// Errors of building the camera source.
#[derive(Debug, thiserror::Error)]
pub enum CameraSetupError {
    /// A required option is missing.
    #[error("{0}")]
    Missing(&'static str),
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
                class_names: None,
                feature_model: None,
                onnxruntime: args.onnxruntime.clone(),
                provider: Default::default(),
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
