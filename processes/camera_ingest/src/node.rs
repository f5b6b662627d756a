//! [`CameraIngest`]: the process `camera_ingest` as a [`rcmot_ipc::runtime::Source`], and its
//! command-line options ([`CameraArgs`]).
//!
//! Publishes `camera_frames` (`[u8]` + [`CameraFrameHeader`]); the service's slice length is
//! `--max-frame-bytes` (the pipeline's `[camera]` maximum, `{camera_max_frame_bytes}`), every
//! frame is written once into the loaned sample by its source and the header says which part
//! of the slice it uses. The runner paces, stamps, sends and records `produce`, `age`, `late`;
//! frames the camera skipped (outage) are `dropped_overflow`, frames the simulator skipped to
//! catch up `dropped_late`, refused frames (too large, undecodable, a format or size
//! `camera_frames` cannot carry) `rejected`.

use std::path::PathBuf;

use clap::ValueEnum;
use rcmot_ipc::SlicePublisher;
use rcmot_ipc::runtime::{BoxError, FrameInfo, Produced, Setup, Source};
use rcmot_ipc::service::SliceLoan;
use shm_types::{
    CameraFrameHeader, DEFAULT_MAX_FRAME_BYTES, FrameHeader, ServiceSizing, Stage,
    service_names as names,
};

use crate::{FrameSource, ImageDirSource, Next};

/// Where frames come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    /// The simulator's renderer (live, truth-free).
    Sim,
    /// A directory of PNG/JPEG files, read as they appear.
    Images,
    /// A GStreamer pipeline ending in an appsink (`--pipeline`; feature `gstreamer`).
    Gstreamer,
}

/// The process's source options.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Where frames come from.
    #[arg(long, value_enum, default_value = "sim")]
    pub source: SourceKind,
    /// sim: scenario preset name or TOML path.
    #[arg(long, default_value = "campus-street")]
    pub scenario: String,
    /// sim: seed (same seed → the images `rcmot render-camera` writes).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// sim: scenario time 0 (CLOCK_MONOTONIC ns, default: now); give the radar the same epoch.
    #[arg(long)]
    pub sim_epoch_ns: Option<u64>,
    /// sim: clear, rain or night (default: the scenario's; rain for urban-intersection).
    #[arg(long)]
    pub weather: Option<String>,
    /// images: the directory.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// images: pace the files at this rate (0 = publish each file as it appears).
    #[arg(long, default_value_t = 0.0)]
    pub images_fps: f64,
    /// gstreamer: the pipeline, gst-launch syntax, ending in `appsink` (`! appsink name=sink`;
    /// without one, `! videoconvert ! appsink` is appended). See docs/camera.md.
    #[arg(long)]
    pub pipeline: Option<String>,
    /// Bytes of the largest frame (the service's slice length; the pipeline's `[camera]`
    /// max_width × max_height × 3). Larger frames are refused.
    #[arg(long, default_value_t = DEFAULT_MAX_FRAME_BYTES)]
    pub max_frame_bytes: usize,
}

/// Errors of building the source.
#[derive(Debug, thiserror::Error)]
pub enum CameraSetupError {
    /// `--source sim` in a binary built without the `sim` feature.
    #[error("--source sim needs the `sim` feature (this binary was built without the simulator)")]
    NoSimulator,
    /// `--source images` without `--images`.
    #[error("--source images needs --images <dir>")]
    NoDirectory,
    /// `--source gstreamer` in a binary built without the `gstreamer` feature.
    #[error(
        "--source gstreamer needs the `gstreamer` feature: this binary was built without it; build with `cargo build --release -p rcmot-camera-ingest --features gstreamer` (needs GStreamer >= 1.14 with its development files and pkg-config: Debian libgstreamer1.0-dev libgstreamer-plugins-base1.0-dev; see docs/camera.md)"
    )]
    NoGstreamer,
    /// `--source gstreamer` without `--pipeline`.
    #[error("--source gstreamer needs --pipeline \"<source> ! ... ! appsink name=sink\"")]
    NoPipeline,
    /// `--weather` is not a known name.
    #[error("--weather {0:?}: expected clear, rain or night")]
    Weather(String),
    /// `--max-frame-bytes 0`.
    #[error("--max-frame-bytes must be > 0")]
    ZeroMaximum,
    /// A source failed to open.
    #[error(transparent)]
    Open(#[from] crate::IngestError),
}

fn make_source(args: &CameraArgs) -> Result<Box<dyn FrameSource>, CameraSetupError> {
    Ok(match args.source {
        #[cfg(not(feature = "sim"))]
        SourceKind::Sim => return Err(CameraSetupError::NoSimulator),
        #[cfg(feature = "sim")]
        SourceKind::Sim => {
            let weather = match args.weather.as_deref() {
                None => None,
                Some(w) => Some(
                    rcmot_render::Weather::from_name(w)
                        .ok_or_else(|| CameraSetupError::Weather(w.to_string()))?,
                ),
            };
            let epoch_ns = args.sim_epoch_ns.unwrap_or_else(shm_types::monotonic_ns);
            let src = crate::SimSource::new(&args.scenario, args.seed, epoch_ns, weather)?;
            let (w, h) = src.image_size();
            tracing::info!(scenario = %args.scenario, seed = args.seed, width = w, height = h, period_ms = src.period_ns() as f64 * 1e-6, "rendering the simulated camera");
            Box::new(src)
        }
        SourceKind::Images => {
            let dir = args.images.clone().ok_or(CameraSetupError::NoDirectory)?;
            let src = ImageDirSource::new(&dir, args.images_fps)?;
            tracing::info!(dir = %dir.display(), fps = args.images_fps, "reading images");
            Box::new(src)
        }
        #[cfg(not(feature = "gstreamer"))]
        SourceKind::Gstreamer => return Err(CameraSetupError::NoGstreamer),
        #[cfg(feature = "gstreamer")]
        SourceKind::Gstreamer => {
            let pipeline = args
                .pipeline
                .as_deref()
                .ok_or(CameraSetupError::NoPipeline)?;
            Box::new(crate::GstSource::new(pipeline)?)
        }
    })
}

/// The `camera_ingest` process: one source writing into the loaned camera frame.
pub struct CameraIngest {
    source: Box<dyn FrameSource>,
}

impl std::fmt::Debug for CameraIngest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraIngest").finish_non_exhaustive()
    }
}

impl Source for CameraIngest {
    type Config = CameraArgs;
    type Output = SlicePublisher<u8, CameraFrameHeader>;
    const ID: Stage = Stage::CameraIngest;

    fn new(args: CameraArgs, setup: &mut Setup<'_>) -> Result<(Self, Self::Output), BoxError> {
        if args.max_frame_bytes == 0 {
            return Err(CameraSetupError::ZeroMaximum.into());
        }
        let source = make_source(&args)?;
        let output = SlicePublisher::open(
            setup.node(),
            names::CAMERA_FRAMES,
            &ServiceSizing::CAMERA_FRAMES,
            args.max_frame_bytes,
        )?;
        tracing::info!(source = ?args.source, max_frame_bytes = args.max_frame_bytes, "camera_ingest ready");
        Ok((Self { source }, output))
    }

    fn next_start_ns(&self) -> u64 {
        self.source.next_start_ns()
    }

    fn produce(
        &mut self,
        loan: &mut SliceLoan<'_, u8, CameraFrameHeader>,
    ) -> Result<Produced, BoxError> {
        let (h, payload) = loan.parts_mut();
        let f = match self.source.next_frame(payload)? {
            Next::Frame(f) => f,
            Next::Nothing => return Ok(Produced::Nothing),
            Next::End => return Ok(Produced::End),
        };
        let mut header =
            CameraFrameHeader::packed(FrameHeader::default(), f.width, f.height, f.format);
        header.stride = f.stride;
        header.payload_bytes = f.format.image_bytes(f.stride, f.height);
        header.dropped_before = (f.skipped_frames + f.late_frames).min(u64::from(u32::MAX)) as u32;
        *h = header;
        Ok(Produced::Frame(FrameInfo {
            seq: f.seq,
            t_capture_ns: f.t_capture_ns,
            t_wall_ns: f.t_wall_ns,
            flags: f.flags,
            due_ns: f.due_ns,
            skipped_frames: f.skipped_frames,
            late_frames: f.late_frames,
            missing_bytes: 0,
            t_recorded_ns: None,
        }))
    }

    fn rejected(&self) -> u64 {
        self.source.rejected()
    }

    fn shutdown(&mut self) {
        self.source.log_summary();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        camera: CameraArgs,
    }

    fn setup_error(args: &[&str]) -> String {
        let cli = Cli::try_parse_from(std::iter::once("test").chain(args.iter().copied()))
            .expect("arguments parse");
        match make_source(&cli.camera) {
            Ok(_) => panic!("{args:?}: a source"),
            Err(e) => e.to_string(),
        }
    }

    #[cfg(not(feature = "gstreamer"))]
    #[test]
    fn gstreamer_without_the_feature_names_the_feature() {
        let e = setup_error(&[
            "--source",
            "gstreamer",
            "--pipeline",
            "videotestsrc ! appsink",
        ]);
        assert!(
            e.contains("`gstreamer` feature") && e.contains("--features gstreamer"),
            "{e}"
        );
    }

    #[cfg(feature = "gstreamer")]
    #[test]
    fn gstreamer_needs_a_pipeline_and_names_a_bad_one() {
        let e = setup_error(&["--source", "gstreamer"]);
        assert!(e.contains("--pipeline"), "{e}");
        let e = setup_error(&[
            "--source",
            "gstreamer",
            "--pipeline",
            "rcmotnosuch ! appsink",
        ]);
        assert!(e.contains("rcmotnosuch"), "{e}");
    }
}
