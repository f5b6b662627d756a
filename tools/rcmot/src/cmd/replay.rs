//! `rcmot replay`: the whole pipeline offline on a recording, in one process, deterministically.
//!
//! ```text
//! rcmot replay rec/c1 --out out/c1 [--track-config track.toml] [--no-cfd] [--quiet]
//! rcmot replay rec/c1 --out out/c1p --camera-model models/camera_detector.onnx --camera-conf 0.45
//! ```
//!
//! `--camera-model`: the camera on pixels instead of the recording's `camera.csv` (simulated
//! recordings): every camera frame is rendered as `camera_ingest` renders it live and detected
//! with the model as `camera_detect --source frames` does (`rcmot_offline::pixel_camera`); the
//! boxes are written to `<out>/camera_pixels.csv` and replayed in place of `camera.csv`.
//!
//! The chain is the offline pipeline (`rcmot_offline::replay`): the live processes' stage
//! structs on their data paths — the file source, `RadFft::process_with_power`,
//! `RadarDetector::detect_with_power`, the csv camera source with its features, the
//! `OnlineCalibrator` and the `TrackNode` — merged in time order; each input is followed by
//! `poll` with `now` = that frame's timestamp, so pairing and timeouts behave as live.
//!
//! Writes `tracks_radar.csv`, `tracks_camera.csv`, `tracks_fusion.csv`
//! (`frame,t_ns,id,class,x,y,vx,vy`, frame = radar frame index of the update time), `calibration.json`
//! (final calibration, if one was estimated), `detections_radar.csv` (the `rcmot detect` format,
//! docs/detection.md) and `replay.json` (counters). Same input → byte-identical output.

use anyhow::{Context, Result};
use rcmot_calibrate::CalibConfig;
use rcmot_offline::TrackerSetup;
use rcmot_recording::write_tracks_csv;
use rcmot_track::TrackConfig;
use shm_types::TrackerKind;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (radar.cfg, adc.bin, camera.csv, meta.json), or an MCAP recording
    /// (`rcmot-recorder`, `rcmot export-mcap`), imported first into `<out>/recording/`.
    pub recording: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Tracker configuration TOML (`TrackConfig` fields; default: built-in defaults).
    #[arg(long)]
    pub track_config: Option<PathBuf>,
    /// Calibration configuration TOML (`CalibConfig` fields; default: built-in defaults).
    #[arg(long)]
    pub calib_config: Option<PathBuf>,
    /// RAD FFT options TOML (`radar_fft --fft-config`: `azimuth_bins`, windows,
    /// `clutter_removal`, `doppler_compensation`; default: DESIGN.md's definition).
    #[arg(long)]
    pub fft_config: Option<PathBuf>,
    /// Radar detector TOML (`radar_detect --config`: `[cfar]`, `[grouping]`, `[tdm]`, ...;
    /// default: built-in CFAR settings). A `[yolo]` or `[cfd]` table is used as given.
    #[arg(long)]
    pub detector_config: Option<PathBuf>,
    /// Start the tracker and the online calibrator with this calibration (a `calibration.json`
    /// persisted by an earlier session, as the `calibrate` process reloads at start); the
    /// calibrator's own estimates replace it once its window holds as many pairs as it was
    /// fitted from (`hold_initial`), at once when it is immature or a decalibration is found.
    #[arg(long)]
    pub initial_calibration: Option<PathBuf>,
    /// Fusion without the CFD stage (distance-only association of radar and camera).
    #[arg(long)]
    pub no_cfd: bool,
    /// Camera on pixels: render the recording's camera frames (simulated recordings) and detect
    /// them with this YOLO ONNX model (the shipped `models/camera_detector.onnx`, or an own
    /// ultralytics export) instead of replaying its `camera.csv`; boxes in
    /// `<out>/camera_pixels.csv`.
    #[arg(long)]
    pub camera_model: Option<PathBuf>,
    /// Score threshold of `--camera-model` (configs/demo.toml passes 0.45 for the shipped model).
    #[arg(long, default_value_t = 0.45, requires = "camera_model")]
    pub camera_conf: f32,
    /// The learned CFD (the demo's): the radar branch in the radar detector, the image branch
    /// in the pixel camera, the head in calibrator and tracker — `cfd_radar.onnx`,
    /// `cfd_image.onnx`, `cfd_head.onnx` from this directory (e.g. `models`). Needs
    /// `--camera-model` (the image branch needs pixels); the camera then runs inside the replay
    /// (no `camera_pixels.csv`).
    #[arg(long, requires = "camera_model")]
    pub cfd_models: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn load_toml_text(path: &Option<PathBuf>) -> Result<Option<String>> {
    path.as_ref()
        .map(|p| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())))
        .transpose()
}

/// The recording directory to replay: `path` itself, or the MCAP file `path` imported into
/// `<out>/recording/` (`rcmot_offline::mcap::import`).
fn input_dir(path: &Path, out: &Path) -> Result<PathBuf> {
    if path.is_dir() {
        return Ok(path.to_path_buf());
    }
    #[cfg(feature = "mcap")]
    {
        Ok(rcmot_offline::mcap::recording_dir(
            path,
            &out.join("recording"),
        )?)
    }
    #[cfg(not(feature = "mcap"))]
    {
        let _ = out;
        anyhow::bail!(
            "{}: not a recording directory (MCAP input needs the `mcap` feature)",
            path.display()
        )
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let track_cfg = match load_toml_text(&args.track_config)? {
        Some(t) => TrackConfig::parse(&t).with_context(|| {
            format!(
                "{}",
                args.track_config
                    .as_deref()
                    .unwrap_or(Path::new(""))
                    .display()
            )
        })?,
        None => TrackConfig::default(),
    };
    let calib_cfg = match load_toml_text(&args.calib_config)? {
        Some(t) => CalibConfig::from_toml(&t).with_context(|| {
            format!(
                "{}",
                args.calib_config
                    .as_deref()
                    .unwrap_or(Path::new(""))
                    .display()
            )
        })?,
        None => CalibConfig::default(),
    };
    let fft = rcmot_radar_fft::FftOptions::load_or_default(args.fft_config.as_deref())?;
    let detector = crate::cmd::detect::load_config(args.detector_config.as_ref())?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "replay {bar:40} {pos}/{len} radar frames {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let initial = args
        .initial_calibration
        .as_ref()
        .map(|p| rcmot_calibrate::load(p).with_context(|| format!("loading {}", p.display())))
        .transpose()?;
    let setup = TrackerSetup {
        config: track_cfg,
        use_cfd: !args.no_cfd,
        initial,
        cfd_model: None,
    };
    let recording = input_dir(&args.recording, &args.out)?;
    if let (Some(dir), Some(model)) = (&args.cfd_models, &args.camera_model) {
        let learned = rcmot_offline::cfd_eval::LearnedCfd::in_dir(dir);
        for p in [&learned.radar, &learned.image, &learned.head] {
            anyhow::ensure!(p.is_file(), "--cfd-models: {} is missing", p.display());
        }
        let mut cfg = rcmot_offline::pipeline::PipelineConfig {
            calibrators: vec![calib_cfg],
            tracker: Some(setup),
            fft,
            detector: detector.clone(),
            pixel_camera: Some(rcmot_camera_detect::pixels::PixelDetectorConfig {
                conf_threshold: args.camera_conf,
                ..rcmot_camera_detect::pixels::PixelDetectorConfig::for_model(model.clone())
            }),
            ..Default::default()
        };
        learned.apply(&mut cfg);
        bar.set_message("(learned CFD, camera on pixels)");
        let r = rcmot_offline::pipeline::replay_pipeline(
            &recording,
            &cfg,
            &mut |done, total| {
                bar.set_length(total);
                bar.set_position(done);
            },
            &mut |_| {},
        )
        .with_context(|| format!("replaying {}", args.recording.display()))?;
        bar.finish_and_clear();
        return write_outputs(&args, &r, None);
    }
    let pixels = match &args.camera_model {
        Some(model) => {
            anyhow::ensure!(
                (0.0..=1.0).contains(&args.camera_conf),
                "--camera-conf {}: expected a score in [0, 1]",
                args.camera_conf
            );
            std::fs::create_dir_all(&args.out)
                .with_context(|| format!("creating {}", args.out.display()))?;
            let csv = args.out.join("camera_pixels.csv");
            let cfg = rcmot_camera_detect::pixels::PixelDetectorConfig {
                conf_threshold: args.camera_conf,
                ..rcmot_camera_detect::pixels::PixelDetectorConfig::for_model(model.clone())
            };
            let rec = rcmot_recording::Recording::open(&recording)?;
            bar.set_message("(camera: rendering and detecting)");
            let s = rcmot_offline::pixel_camera::detect_rendered(&rec, &cfg, &csv, |d, t| {
                bar.set_length(t);
                bar.set_position(d);
            })
            .with_context(|| format!("pixel camera on {}", recording.display()))?;
            bar.set_message("");
            Some((csv, s))
        }
        None => None,
    };
    let cfg = rcmot_offline::pipeline::PipelineConfig {
        calibrators: vec![calib_cfg],
        tracker: Some(setup),
        camera_csv: pixels.as_ref().map(|(p, _)| p.clone()),
        fft,
        detector,
        ..Default::default()
    };
    let r = rcmot_offline::pipeline::replay_pipeline(
        &recording,
        &cfg,
        &mut |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
        &mut |_| {},
    )
    .with_context(|| format!("replaying {}", args.recording.display()))?;
    bar.finish_and_clear();
    write_outputs(&args, &r, pixels.as_ref().map(|(_, s)| s))
}

/// Writes the tracks, detections, calibration and `replay.json` of a replay into `--out`.
fn write_outputs(
    args: &Args,
    r: &rcmot_offline::pipeline::ReplayOutput,
    pixels: Option<&rcmot_offline::pixel_camera::PixelCameraSummary>,
) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    for kind in TrackerKind::ALL {
        let p = args.out.join(format!("tracks_{}.csv", kind.name()));
        write_tracks_csv(&p, &r.tracks[kind as usize])
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let p = args.out.join("detections_radar.csv");
    std::fs::write(&p, &r.detections_csv).with_context(|| format!("writing {}", p.display()))?;
    let p = args.out.join("calibration.json");
    match &r.calibration {
        Some(c) => {
            // The calibrate process's file format, but stamped with the recording time of the
            // estimate instead of the wall clock, so that replays are byte-identical.
            let mut f = rcmot_calibrate::persist::CalibrationFile::from_calibration(c);
            f.saved_wall_ns = c.frame.t_sensor_wall_ns;
            std::fs::write(&p, serde_json::to_string_pretty(&f)? + "\n")
                .with_context(|| format!("writing {}", p.display()))?;
            rcmot_calibrate::load(&p).with_context(|| format!("re-reading {}", p.display()))?;
        }
        None => {
            // A stale file from an earlier run must not pass for this run's result.
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
            tracing::warn!("no calibration was estimated: camera detections were never placed");
        }
    }
    let s = r.stats();
    let rows = r.summary.camera_rows;
    let mut info = serde_json::json!({
        "recording": args.recording.display().to_string(),
        "radar_frames": r.summary.radar_frames, "camera_frames": r.summary.camera_frames,
        "radar_steps": s.radar_steps, "paired_steps": s.paired_steps,
        "camera_steps": s.camera_steps, "uncalibrated_steps": s.uncalibrated_steps,
        "radar_dropped": s.radar_dropped, "camera_unused": s.camera_unused,
        "calibration_epoch": r.calibration.map_or(0, |c| c.epoch),
        "calibration_error_m": r.calibration.map(|c| c.reproj_error_m),
        "track_rows": { "radar": r.tracks[0].len(), "camera": r.tracks[1].len(), "fusion": r.tracks[2].len() },
    });
    if rows.rejected_rows() > 0 {
        // Only a malformed camera.csv has these (clean recordings keep the same replay.json).
        info["camera_rows_duplicate"] = rows.duplicate_rows.into();
        info["camera_rows_truncated"] = rows.truncated_rows.into();
    }
    if let Some(px) = pixels {
        info["pixel_camera"] = serde_json::to_value(px)?;
    }
    if let Some(d) = &args.cfd_models {
        info["cfd"] = serde_json::json!({ "learned": d.display().to_string() });
    }
    let p = args.out.join("replay.json");
    std::fs::write(&p, serde_json::to_string_pretty(&info)? + "\n")
        .with_context(|| format!("writing {}", p.display()))?;
    eprintln!(
        "replayed {} radar / {} camera frames: {} radar steps ({} paired), {} camera-only steps, \
         calibration epoch {} → {}",
        r.summary.radar_frames,
        r.summary.camera_frames,
        s.radar_steps,
        s.paired_steps,
        s.camera_steps,
        r.calibration.map_or(0, |c| c.epoch),
        args.out.display()
    );
    Ok(())
}
