//! The one offline pipeline of rcmot: the live processes' stage structs, on their data paths,
//! chained over a recording directory in one thread, deterministically. `rcmot replay`,
//! `rcmot detect`, `rcmot render`, `rcmot calibrate --recording` and the integration tests all
//! run it, so what they measure is what runs live.
//!
//! | live process | offline stage | same code |
//! | --- | --- | --- |
//! | `radar_ingest --source file` | [`radar::RadarStage`] | `rcmot_radar_ingest::FileSource` |
//! | `radar_fft` | [`radar::RadarStage`] | `RadFft::process_with_power` (cube + RA power map) |
//! | `radar_detect` | [`radar::RadarStage`] | `RadarDetector::detect_with_power` |
//! | `camera_detect --source csv` | [`camera::CameraStage`] | `rcmot_camera_detect::CsvSource` (row order, built-in features) |
//! | `calibrate` | [`pipeline::run_recording`] | `rcmot_calibrate::OnlineCalibrator` |
//! | `track` | [`pipeline::run_recording`] | `rcmot_track::TrackNode` |
//!
//! What differs from live, on purpose: the clock (a frame's time is its recording time, not
//! the monotonic time it was read), and the order of inputs, which is the recording's time
//! order instead of arrival order (see [`pipeline`]). All-zero radar frames (a simulated radar
//! outage) are passed over, as the live simulator publishes nothing during an outage.
//!
//! This crate sits above the process crates (it is a tool, like `tools/rcmot`); no process
//! depends on it. [`calib_report`] is evaluator-side: it reads the simulator's truth to score
//! the calibrations the pipeline produced; the pipeline itself never reads truth.
//!
//! ```no_run
//! use rcmot_offline::pipeline::{TrackerSetup, replay};
//! let setup = TrackerSetup { use_cfd: true, ..Default::default() };
//! let r = replay("rec/".as_ref(), setup, Default::default(), &mut |_, _| {}).unwrap();
//! println!("{} fusion track rows", r.tracks[2].len());
//! ```

pub mod calib_report;
pub mod camera;
pub mod cfd_eval;
#[cfg(feature = "mcap")]
pub mod mcap;
pub mod pipeline;
pub mod pixel_camera;
pub mod radar;

pub use pipeline::{
    Event, PipelineConfig, ReplayOutput, Summary, TrackerSetup, replay, replay_with_camera,
    run_recording,
};
pub use radar::{CSV_HEADER, RadarFrame, detect_recording, write_csv_rows};

use std::path::PathBuf;

/// Errors of the offline pipeline.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The recording directory is incomplete, or `meta.json` / `camera.csv` is malformed.
    #[error(transparent)]
    Recording(#[from] rcmot_recording::RecordingError),
    /// A file could not be inspected.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// `radar.cfg` is invalid.
    #[error("{path}: {source}")]
    RadarConfig {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: Box<rcmot_radar::RadarConfigError>,
    },
    /// `adc.bin` holds fewer frames than `meta.json` says it does (empty or cut short).
    #[error(
        "{adc} holds {frames} complete radar frames ({bytes} bytes, {frame_bytes} per frame) but {meta} says {expected}: the capture is empty or cut short"
    )]
    ShortCapture {
        /// `adc.bin`.
        adc: PathBuf,
        /// `meta.json`.
        meta: PathBuf,
        /// Complete frames in `adc.bin`.
        frames: u64,
        /// Size of `adc.bin`.
        bytes: u64,
        /// Frames `meta.json` says.
        expected: u64,
        /// Bytes per frame (from `radar.cfg`).
        frame_bytes: u64,
    },
    /// The file source failed on `adc.bin`.
    #[error("{path}: {source}")]
    Ingest {
        /// `adc.bin`.
        path: PathBuf,
        /// The cause.
        source: rcmot_radar_ingest::IngestError,
    },
    /// The FFT could not be set up or refused a frame.
    #[error("RAD FFT: {0}")]
    Fft(#[from] rcmot_radar_fft::RadFftError),
    /// The detector could not be set up.
    #[error(transparent)]
    DetectorInit(#[from] rcmot_radar_detect::DetectorInitError),
    /// Detection of a frame failed.
    #[error("radar frame {frame}: {source}")]
    Detect {
        /// Frame index.
        frame: u64,
        /// The cause.
        source: rcmot_radar_detect::DetectError,
    },
    /// The camera source failed on `camera.csv`.
    #[error("{path}: {source}")]
    Camera {
        /// `camera.csv`.
        path: PathBuf,
        /// The cause.
        source: rcmot_camera_detect::CameraError,
    },
    /// The pixel camera could not render or detect a recording's frames.
    #[error("pixel camera on {recording}: {reason}")]
    PixelCamera {
        /// The recording directory.
        recording: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The learned CFD head for the tracker could not be loaded.
    #[error("CFD model {path}: {reason}")]
    Cfd {
        /// The model.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// A calibration config is invalid.
    #[error("calibration config: {0}")]
    CalibConfig(#[from] rcmot_calibrate::ConfigError),
    /// The tracker config is invalid.
    #[error("tracker config: {0}")]
    TrackConfig(#[from] rcmot_track::TrackConfigError),
}
