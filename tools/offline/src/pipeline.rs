//! The whole pipeline on a recording, in one thread, deterministically: [`RadarStage`] and
//! [`CameraStage`] merged in time order, each frame handed first to the tracker
//! ([`TrackNode`], `on_*` then `poll` with `now` = the frame's time, so pairing and timeouts
//! behave as live) and then to the online calibrators ([`OnlineCalibrator`], as the
//! `calibrate` process receives the same frames); a new estimate reaches the tracker before the
//! next frame, as the `calibration` service delivers it before the next detections.
//!
//! Order of one radar frame at time `t`: every camera frame with `t_cam ≤ t` first (they wait
//! inside the calibrator and the tracker for the radar frame that settles them), then the radar
//! frame. After the last radar frame the remaining camera frames, then
//! [`OnlineCalibrator::flush`] and a final `poll` at `u64::MAX`.

use crate::OfflineError;
use crate::camera::CameraStage;
use crate::radar::{CSV_HEADER, RadarFrame, RadarStage, write_csv_rows};
use rcmot_calibrate::{CalibConfig, OnlineCalibrator, OnlineStats};
use rcmot_camera_detect::CsvStats;
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_fft::FftOptions;
use rcmot_recording::{Recording, TrackRow};
use rcmot_track::{NoCfd, TrackConfig, TrackNode, TrackNodeStats};
use shm_types::{Calibration, CameraDetections, TrackerKind, Tracks};
use std::path::Path;

/// What the pipeline runs.
#[derive(Debug, Clone, Default)]
pub struct PipelineConfig {
    /// Radar detector (`radar_detect --config`).
    pub detector: DetectorConfig,
    /// RAD FFT options (`radar_fft --fft-config`).
    pub fft: FftOptions,
    /// Online calibrators run side by side (e.g. every target plane, with and without Up/Down);
    /// the first one's estimates feed the tracker.
    pub calibrators: Vec<CalibConfig>,
    /// The tracker, if one runs.
    pub tracker: Option<TrackerSetup>,
    /// Camera detections from this file instead of the recording's `camera.csv` (same format;
    /// e.g. the pixel camera's, [`crate::pixel_camera`]).
    pub camera_csv: Option<std::path::PathBuf>,
    /// The pixel camera in place of any camera CSV: each frame rendered and detected with this
    /// detector in the run ([`crate::pixel_camera::PixelFrames`]), so the detections carry
    /// what the live `camera_detect --source frames` puts in their features (the crop
    /// descriptor, or the CFD image branch's embedding).
    pub pixel_camera: Option<rcmot_camera_detect::pixels::PixelDetectorConfig>,
    /// Keep every pair each calibrator's CFD accepts ([`Summary::pair_logs`]; evaluations).
    pub log_pairs: bool,
}

/// The tracking stage of a [`PipelineConfig`].
#[derive(Debug, Clone, Default)]
pub struct TrackerSetup {
    /// Tracker configuration.
    pub config: TrackConfig,
    /// Fusion stage 1 with the built-in CFD (false: distance-only association).
    pub use_cfd: bool,
    /// Calibration the tracker starts with (a persisted `calibration.json`); the calibrators
    /// start from it too, as the live calibrate process does from its state file (with
    /// `hold_initial`, the default, their own estimates replace it once their window holds as
    /// many pairs as it was fitted from, or at once after a decalibration).
    pub initial: Option<Calibration>,
    /// Fusion stage 1 with the learned CFD head at this path (with `use_cfd`) instead of the
    /// built-in CFD.
    pub cfd_model: Option<std::path::PathBuf>,
}

/// What the pipeline reports while it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// One radar frame was detected.
    Radar(&'a RadarFrame<'a>),
    /// One camera frame, with the calibration each calibrator had *before* seeing it.
    Camera {
        /// The detections (with features, as `camera_detect` publishes them).
        detections: &'a CameraDetections,
        /// Current calibration of each calibrator (same order as the configs).
        calibrations: &'a [Option<Calibration>],
        /// The frame's RGB8 pixels, width and height (the pixel camera only).
        pixels: Option<(&'a [u8], u32, u32)>,
    },
    /// Calibrator `index` produced a new estimate.
    Estimate {
        /// Index into the configs.
        index: usize,
        /// The estimate.
        calibration: &'a Calibration,
    },
    /// The tracker published (radar, camera, fusion tracks, indexed by `TrackerKind as usize`).
    Tracks(&'a [Tracks; 3]),
}

/// Totals of a run.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Radar frames processed.
    pub radar_frames: u64,
    /// All-zero radar frames passed over (simulated outage).
    pub radar_outage_frames: u64,
    /// Camera frames processed.
    pub camera_frames: u64,
    /// Radar detections over the run.
    pub radar_detections: u64,
    /// What the camera source did to camera.csv's rows.
    pub camera_rows: CsvStats,
    /// Final calibration of each calibrator.
    pub final_calibrations: Vec<Option<Calibration>>,
    /// Counters of each calibrator.
    pub calibrator_stats: Vec<OnlineStats>,
    /// Every pair each calibrator's CFD accepted (with [`PipelineConfig::log_pairs`]).
    pub pair_logs: Vec<Vec<rcmot_calibrate::PairSample>>,
    /// Counters of the tracker, if one ran.
    pub tracker_stats: Option<TrackNodeStats>,
    /// Radar range resolution (m), for RA-bin errors.
    pub range_resolution_m: f32,
    /// Azimuth bins of the RAD cube.
    pub azimuth_bins: u32,
    /// Image size (px).
    pub image_size: (u32, u32),
    /// `meta.json`'s radar frame count (frames in adc.bin).
    pub meta_radar_frames: u64,
}

struct Consumers<'e, F: FnMut(Event<'_>)> {
    cals: Vec<OnlineCalibrator>,
    current: Vec<Option<Calibration>>,
    node: Option<TrackNode>,
    tracks: Box<[Tracks; 3]>,
    on_event: &'e mut F,
}

impl<F: FnMut(Event<'_>)> Consumers<'_, F> {
    fn poll(&mut self, now: u64) {
        if let Some(node) = self.node.as_mut() {
            while node.poll(now, &mut self.tracks) {
                (self.on_event)(Event::Tracks(&self.tracks));
            }
        }
    }

    fn estimate(&mut self, index: usize, c: Option<Calibration>) {
        let Some(c) = c else { return };
        (self.on_event)(Event::Estimate {
            index,
            calibration: &c,
        });
        if index == 0
            && let Some(node) = self.node.as_mut()
        {
            node.on_calibration(&c);
        }
        if let Some(slot) = self.current.get_mut(index) {
            *slot = Some(c);
        }
    }

    fn camera(&mut self, d: &CameraDetections, pixels: Option<(&[u8], u32, u32)>) {
        (self.on_event)(Event::Camera {
            detections: d,
            calibrations: &self.current,
            pixels,
        });
        let t = d.frame.t_capture_ns;
        if let Some(node) = self.node.as_mut() {
            node.on_camera(d, t);
        }
        self.poll(t);
        for i in 0..self.cals.len() {
            let c = self.cals[i].on_camera(d);
            self.estimate(i, c);
        }
    }

    fn radar(&mut self, f: &RadarFrame<'_>) {
        (self.on_event)(Event::Radar(f));
        let (d, t) = (f.detections, f.t_ns);
        if let Some(node) = self.node.as_mut() {
            node.on_radar(d, t);
        }
        self.poll(t);
        for i in 0..self.cals.len() {
            let c = self.cals[i].on_radar(d);
            self.estimate(i, c);
        }
    }
}

/// Runs the pipeline `cfg` over the recording in `dir`, reporting every step to `on_event`.
pub fn run_recording<F: FnMut(Event<'_>)>(
    dir: &Path,
    cfg: &PipelineConfig,
    mut on_event: F,
) -> Result<Summary, OfflineError> {
    let mut rec = Recording::open(dir)?;
    let meta = rec.read_meta()?;
    if let Some(p) = &cfg.camera_csv {
        rec.camera_csv = p.clone();
    }
    let mut radar = RadarStage::open(&rec, &meta, &cfg.detector, cfg.fft)?;
    let mut camera = match &cfg.pixel_camera {
        Some(det) => CameraStage::open_pixels(&rec, det)?,
        None => CameraStage::open(&rec, &meta)?,
    };
    let mut cals = cfg
        .calibrators
        .iter()
        .map(|c| OnlineCalibrator::new(c.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    if cfg.log_pairs {
        cals.iter_mut().for_each(OnlineCalibrator::log_pairs);
    }
    // A warm start, as the live calibrate process makes one from its persisted calibration:
    // the calibrators start from it too (`hold_initial` keeps it until their window is as
    // mature).
    if let Some(c) = cfg.tracker.as_ref().and_then(|t| t.initial) {
        cals.iter_mut().for_each(|k| k.set_initial(c));
    }
    let node = match &cfg.tracker {
        Some(t) => {
            let mut node = TrackNode::new(t.config)?;
            if !t.use_cfd {
                node.set_cfd(Box::new(NoCfd));
            } else if let Some(p) = &t.cfd_model {
                node.set_cfd(rcmot_track::load_onnx_cfd(p).map_err(|reason| {
                    OfflineError::Cfd {
                        path: p.clone(),
                        reason,
                    }
                })?);
            }
            if let Some(c) = &t.initial {
                node.on_calibration(c);
            }
            Some(node)
        }
        None => None,
    };
    let mut c = Consumers {
        current: vec![None; cals.len()],
        cals,
        node,
        tracks: Box::new([Tracks::EMPTY; 3]),
        on_event: &mut on_event,
    };
    let tmpl = *radar.template();
    let mut summary = Summary {
        range_resolution_m: tmpl.range_resolution_m,
        azimuth_bins: tmpl.azimuth_bins,
        image_size: (meta.image_width, meta.image_height),
        meta_radar_frames: meta.radar_frames,
        ..Default::default()
    };
    while let Some(f) = radar.next(&rec.adc, u64::MAX)? {
        while camera.peek_t_ns()?.is_some_and(|t| t <= f.t_ns) {
            if camera.take().is_some() {
                summary.camera_frames += 1;
                c.camera(camera.last(), camera.pixels());
            }
        }
        summary.radar_frames += 1;
        summary.radar_detections += f.detections.count as u64;
        c.radar(&f);
    }
    while camera.peek_t_ns()?.is_some() {
        if camera.take().is_some() {
            summary.camera_frames += 1;
            c.camera(camera.last(), camera.pixels());
        }
    }
    for i in 0..c.cals.len() {
        let e = c.cals[i].flush();
        c.estimate(i, e);
    }
    c.poll(u64::MAX);
    summary.radar_outage_frames = radar.outage_frames();
    summary.camera_rows = camera.stats();
    summary.final_calibrations = c.cals.iter().map(|k| k.current().copied()).collect();
    summary.calibrator_stats = c.cals.iter().map(|k| k.stats()).collect();
    summary.pair_logs = c.cals.iter_mut().map(|k| k.take_pair_log()).collect();
    summary.tracker_stats = c.node.as_ref().map(|n| n.stats());
    let rows = summary.camera_rows;
    if rows.rejected_rows() > 0 {
        tracing::warn!(
            path = %rec.camera_csv.display(),
            duplicate_rows = rows.duplicate_rows,
            truncated_rows = rows.truncated_rows,
            truncated_frames = rows.truncated_frames,
            "camera.csv rows were dropped"
        );
    }
    Ok(summary)
}

/// Everything a replay produced, in memory.
#[derive(Debug, Default)]
pub struct ReplayOutput {
    /// Track rows per tracker (indexed by `TrackerKind as usize`).
    pub tracks: [Vec<TrackRow>; 3],
    /// `detections_radar.csv` text ([`CSV_HEADER`] format).
    pub detections_csv: String,
    /// Final calibration (the calibrator's, else the initial one).
    pub calibration: Option<Calibration>,
    /// Totals of the run.
    pub summary: Summary,
}

impl ReplayOutput {
    /// The tracker's counters.
    pub fn stats(&self) -> TrackNodeStats {
        self.summary.tracker_stats.unwrap_or_default()
    }
}

/// Collects the rows of one tracker: one row per track per radar frame index; a later update
/// that maps to the same frame replaces the earlier one (camera-driven steps can be denser).
#[derive(Debug, Default)]
struct Collector {
    rows: Vec<TrackRow>,
    cur_frame: Option<u64>,
    cur_start: usize,
}

impl Collector {
    fn push(&mut self, frame: u64, t: &Tracks) {
        if self.cur_frame == Some(frame) {
            self.rows.truncate(self.cur_start);
        } else {
            self.cur_frame = Some(frame);
            self.cur_start = self.rows.len();
        }
        self.rows.extend(rcmot_recording::track_rows(frame, t));
    }
}

/// Replays the whole pipeline (one calibrator `calib`, the tracker `tracker`) on `dir` and
/// returns tracks, detections and the final calibration (no files written).
/// `progress(done, total)` is called after every radar frame.
pub fn replay(
    dir: &Path,
    tracker: TrackerSetup,
    calib: CalibConfig,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayOutput, OfflineError> {
    replay_with_camera(dir, tracker, calib, None, progress)
}

/// [`replay`] with the camera detections of `camera_csv` (same format as `camera.csv`, e.g.
/// the pixel camera's, [`crate::pixel_camera::detect_rendered`]) instead of the recording's.
pub fn replay_with_camera(
    dir: &Path,
    tracker: TrackerSetup,
    calib: CalibConfig,
    camera_csv: Option<&Path>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayOutput, OfflineError> {
    let cfg = PipelineConfig {
        calibrators: vec![calib],
        tracker: Some(tracker),
        camera_csv: camera_csv.map(Path::to_path_buf),
        ..Default::default()
    };
    replay_pipeline(dir, &cfg, progress, &mut |_| {})
}

/// [`replay`] of any pipeline `cfg` that has a tracker (its first calibrator feeds the
/// tracker): `on_event` sees every step as well (e.g. to score the calibration against truth).
pub fn replay_pipeline(
    dir: &Path,
    cfg: &PipelineConfig,
    progress: &mut dyn FnMut(u64, u64),
    on_event: &mut dyn FnMut(&Event<'_>),
) -> Result<ReplayOutput, OfflineError> {
    let meta = Recording::open(dir)?.read_meta()?;
    let period = meta.radar_period_ns.max(1);
    let t0 = meta.t0_wall_ns;
    let frame_of = |t: u64| -> u64 { (t.saturating_sub(t0) + period / 2) / period };
    let initial = cfg.tracker.as_ref().and_then(|t| t.initial);
    let mut collectors: [Collector; 3] = Default::default();
    let mut detections_csv = String::from(CSV_HEADER);
    detections_csv.push('\n');
    let mut done = 0;
    let summary = run_recording(dir, cfg, |ev| {
        on_event(&ev);
        match ev {
            Event::Radar(f) => {
                write_csv_rows(f.index, f.t_ns, f.detections, &mut detections_csv);
                done += 1;
                progress(done, meta.radar_frames);
            }
            Event::Tracks(out) => {
                let frame = frame_of(out[TrackerKind::Fusion as usize].t_update_ns);
                for (c, t) in collectors.iter_mut().zip(out.iter()) {
                    c.push(frame, t);
                }
            }
            Event::Camera { .. } | Event::Estimate { .. } => {}
        }
    })?;
    let calibration = summary
        .final_calibrations
        .first()
        .copied()
        .flatten()
        .or(initial);
    Ok(ReplayOutput {
        tracks: collectors.map(|c| c.rows),
        detections_csv,
        calibration,
        summary,
    })
}
