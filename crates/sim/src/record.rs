//! Writing a simulated recording directory (DESIGN.md): `radar.cfg`, `adc.bin`, `camera.csv`,
//! `gt.csv`, `scenario.toml` (resolved), `meta.json`.
//!
//! Time base: scenario time (`t_ns` = ns since radar frame 0; `meta.t0_wall_ns = 0`), so the
//! recording is byte-identical for a seed. Radar frame `k` is at `k · period`; its ground truth
//! is the object state at that instant. During a radar outage the frame in `adc.bin` is all
//! zeros (as a capture whose packets were all lost) and ground truth is still written; during
//! a camera outage the camera frame has no rows (it still counts in `meta.camera_frames`).
//!
//! ```no_run
//! use rcmot_sim::{Scenario, RecordOptions, write_recording};
//! let s = Scenario::load("controlled-1").unwrap();
//! let summary = write_recording(&s, "out/c1".as_ref(), &RecordOptions { seconds: Some(2.0), seed: None }, &mut |_, _| {}).unwrap();
//! assert_eq!(summary.radar_frames, 60);
//! ```

use crate::live::{CameraGen, LiveError, RadarGen, frames_in};
use crate::scenario::{Scenario, ScenarioError};
use rcmot_radar::dca1000::{BinWriteError, BinWriter};
use rcmot_recording::{CameraRow, GtRow, Meta, Recording, RecordingError};
use shm_types::CI16;
use std::path::{Path, PathBuf};

/// Options of [`write_recording`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordOptions {
    /// Simulate this many seconds instead of the scenario's `duration_s`.
    pub seconds: Option<f64>,
    /// Use this seed instead of the scenario's.
    pub seed: Option<u64>,
}

/// What was written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordSummary {
    /// Radar frames in `adc.bin`.
    pub radar_frames: u64,
    /// Of those, all-zero outage frames.
    pub radar_outage_frames: u64,
    /// Camera frames in the time span (outage frames included).
    pub camera_frames: u64,
    /// Camera frames without data (outage).
    pub camera_outage_frames: u64,
    /// Rows of `camera.csv`.
    pub camera_rows: u64,
    /// Rows of `gt.csv`.
    pub gt_rows: u64,
    /// ADC values clipped at the int16 range over the recording.
    pub saturated_values: u64,
    /// The seed used.
    pub seed: u64,
}

/// Errors of [`write_recording`].
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The scenario (or its radar config) is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The output directory or a text file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing `adc.bin` failed.
    #[error(transparent)]
    Bin(#[from] BinWriteError),
    /// Writing a CSV or `meta.json` failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// Rendering failed (internal buffer mismatch).
    #[error(transparent)]
    Render(#[from] LiveError),
}

/// Simulates `scenario` into the recording directory `dir` (created if needed). `progress` is
/// called with `(frames done, frames total)` over radar and camera frames.
pub fn write_recording(
    scenario: &Scenario,
    dir: &Path,
    opts: &RecordOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<RecordSummary, RecordError> {
    let mut s = scenario.clone();
    if let Some(sec) = opts.seconds {
        s.duration_s = sec;
    }
    if let Some(seed) = opts.seed {
        s.seed = seed;
    }
    s.validate()?;
    let cfg = s.radar_config()?;
    // Before anything is created or written: a 1e12 s scenario once filled the disk.
    s.check_recording_size(&cfg)?;
    std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let rec = Recording::at(dir);
    let write = |path: &Path, text: &str| {
        std::fs::write(path, text).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })
    };
    write(&rec.radar_cfg, &cfg.text)?;
    let mut resolved = s.clone();
    resolved.radar.cfg = Some("radar.cfg".into());
    write(&rec.scenario, &resolved.to_toml())?;

    let seed = s.seed;
    let mut radar = RadarGen::new(&s, &cfg, seed);
    let mut camera = CameraGen::new(&s, seed);
    let n_radar = frames_in(s.duration_s, radar.period_ns);
    let cam_span = s.duration_s - camera.offset_ns as f64 * 1e-9;
    let n_camera = frames_in(cam_span.max(0.0), camera.period_ns);
    let total = n_radar + n_camera;
    let mut summary = RecordSummary {
        seed,
        ..Default::default()
    };

    let mut bin = BinWriter::create(&rec.adc, cfg.adc_frame_len())?;
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut gt: Vec<GtRow> = Vec::new();
    let mut truth = Vec::new();
    let mut outage_frames = Vec::new();
    for k in 0..n_radar {
        let (t, up) = radar.advance(k);
        let t_ns = k * radar.period_ns;
        radar
            .scene
            .truth(&radar.states, radar.max_range_m, &mut truth);
        gt.extend(truth.iter().map(|o| GtRow {
            frame: k,
            t_ns,
            id: u64::from(o.id),
            class: o.class.object_class(),
            x: o.x_m as f32,
            y: o.y_m as f32,
            vx: o.vx_mps as f32,
            vy: o.vy_mps as f32,
        }));
        if up {
            let st = radar.render(k, t, &mut adc)?;
            summary.saturated_values += st.saturated as u64;
        } else {
            adc.fill(CI16::default());
            summary.radar_outage_frames += 1;
            outage_frames.push(k);
        }
        bin.write_frame(&adc)?;
        progress(k + 1, total);
    }
    summary.radar_frames = bin.finish()?;

    let mut rows: Vec<CameraRow> = Vec::new();
    for j in 0..n_camera {
        let t_ns = camera.raw_time_ns(j).max(0.0).round() as u64;
        if camera.frame(j) {
            rows.extend(camera.detections.iter().map(|d| CameraRow {
                frame: j,
                t_ns,
                class: d.class,
                conf: d.confidence,
                u0: d.box_px[0],
                v0: d.box_px[1],
                u1: d.box_px[2],
                v1: d.box_px[3],
            }));
        } else {
            summary.camera_outage_frames += 1;
        }
        progress(n_radar + j + 1, total);
    }
    summary.camera_frames = n_camera;
    summary.camera_rows = rows.len() as u64;
    summary.gt_rows = gt.len() as u64;
    rcmot_recording::write_camera_csv(&rec.camera_csv, &rows)?;
    rcmot_recording::write_gt_csv(&rec.gt_csv, &gt)?;
    let label = if s.name.is_empty() {
        s.origin.clone()
    } else {
        s.name.clone()
    };
    rcmot_recording::write_meta(
        &rec.meta,
        &Meta {
            producer: format!("rcmot-sim {}", env!("CARGO_PKG_VERSION")),
            scenario: label,
            seed,
            radar_frames: summary.radar_frames,
            radar_period_ns: radar.period_ns,
            camera_frames: n_camera,
            camera_period_ns: camera.period_ns,
            image_width: s.camera.width_px,
            image_height: s.camera.height_px,
            t0_wall_ns: 0,
            duration_s: s.duration_s,
            radar_outage_frames: outage_frames,
        },
    )?;
    tracing::debug!(?summary, dir = %dir.display(), "recording written");
    Ok(summary)
}
