//! Offline online-calibration of a recording directory (feature `offline`): `adc.bin` →
//! [`RadFft`] → [`RadarDetector`] → radar detections, `camera.csv` → camera detections, both fed
//! in time order to one or more [`OnlineCalibrator`]s (e.g. both target planes, with and without
//! Up/Down). Uses no ground truth: scoring against truth is the caller's business (the CLI and
//! the tests do it evaluator-side).
//!
//! ```no_run
//! use rcmot_calibrate::{CalibConfig, offline::{run_recording, Event}};
//! let cfgs = [CalibConfig::default()];
//! let summary = run_recording("rec/".as_ref(), &Default::default(), &cfgs, |ev| {
//!     if let Event::Estimate { index, calibration } = ev {
//!         println!("calibrator {index}: epoch {}", calibration.epoch);
//!     }
//! }).unwrap();
//! println!("{} radar frames", summary.radar_frames);
//! ```

use crate::{CalibConfig, OnlineCalibrator};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReader, FrameRead};
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_recording::{CameraRow, Recording};
use shm_types::{
    C32, CI16, CalibMode, Calibration, CameraDetection, CameraDetections, FrameHeader,
    RadarDetections,
};
use std::path::{Path, PathBuf};

/// What the runner reports while it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// One radar frame was detected.
    Radar(&'a RadarDetections),
    /// One camera frame, with the calibration each calibrator had *before* seeing it.
    Camera {
        /// The detections.
        detections: &'a CameraDetections,
        /// Current calibration of each calibrator (same order as the configs).
        calibrations: &'a [Option<Calibration>],
    },
    /// Calibrator `index` produced a new estimate.
    Estimate {
        /// Index into the configs.
        index: usize,
        /// The estimate.
        calibration: &'a Calibration,
    },
}

/// Totals of a run.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Radar frames processed.
    pub radar_frames: u64,
    /// Camera frames processed.
    pub camera_frames: u64,
    /// Radar detections over the run.
    pub radar_detections: u64,
    /// Final calibration of each calibrator.
    pub final_calibrations: Vec<Option<Calibration>>,
    /// Counters of each calibrator.
    pub stats: Vec<crate::OnlineStats>,
    /// Radar range resolution (m) and azimuth bins, for RA-bin errors.
    pub range_resolution_m: f32,
    /// Azimuth bins of the RAD cube.
    pub azimuth_bins: u32,
    /// Image size (px).
    pub image_size: (u32, u32),
}

/// Errors of [`run_recording`].
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The recording directory is incomplete or a file is malformed.
    #[error(transparent)]
    Recording(#[from] rcmot_recording::RecordingError),
    /// `radar.cfg` is invalid.
    #[error("{path}: {source}")]
    RadarConfig {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: Box<rcmot_radar::RadarConfigError>,
    },
    /// `adc.bin` could not be read.
    #[error("{path}: {message}")]
    Adc {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// The FFT or detector could not be set up or failed on a frame.
    #[error("radar processing: {0}")]
    Radar(String),
    /// A calibration config is invalid.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
}

fn camera_frames(rows: &[CameraRow]) -> Vec<(u64, u64, std::ops::Range<usize>)> {
    // (frame index, t_ns, row range), rows are grouped by frame in file order.
    let mut out: Vec<(u64, u64, std::ops::Range<usize>)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        match out.last_mut() {
            Some(last) if last.0 == r.frame => last.2.end = i + 1,
            _ => out.push((r.frame, r.t_ns, i..i + 1)),
        }
    }
    out.sort_by_key(|f| f.1);
    out
}

/// Runs the calibrators `cfgs` over the recording in `dir`.
pub fn run_recording(
    dir: &Path,
    detector: &DetectorConfig,
    cfgs: &[CalibConfig],
    mut on_event: impl FnMut(Event<'_>),
) -> Result<Summary, OfflineError> {
    let rec = Recording::open(dir)?;
    let meta = rec.read_meta().ok();
    let cfg =
        RadarConfig::from_file(&rec.radar_cfg).map_err(|source| OfflineError::RadarConfig {
            path: rec.radar_cfg.clone(),
            source: Box::new(source),
        })?;
    let mut fft =
        RadFft::new(&cfg, FftOptions::default()).map_err(|e| OfflineError::Radar(e.to_string()))?;
    let tmpl = fft.header_template();
    let mut det = RadarDetector::new(detector.clone(), &tmpl)
        .map_err(|e| OfflineError::Radar(e.to_string()))?;
    let frame_bytes = cfg.adc_frame_len() * std::mem::size_of::<CI16>();
    let adc_err = |e: &dyn std::fmt::Display| OfflineError::Adc {
        path: rec.adc.clone(),
        message: e.to_string(),
    };
    let mut reader = BinReader::open(&rec.adc, frame_bytes).map_err(|e| adc_err(&e))?;
    let rows = rcmot_recording::read_camera_csv(&rec.camera_csv)?;
    let frames = camera_frames(&rows);
    let (w, h) = meta
        .as_ref()
        .map_or((0, 0), |m| (m.image_width, m.image_height));
    let period = meta
        .as_ref()
        .map(|m| m.radar_period_ns)
        .filter(|p| *p > 0)
        .unwrap_or_else(|| cfg.frame_period_ns());
    let t0 = meta.as_ref().map_or(0, |m| m.t0_wall_ns);

    let mut cals = cfgs
        .iter()
        .map(|c| OnlineCalibrator::new(c.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut current: Vec<Option<Calibration>> = vec![None; cals.len()];
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut cube = vec![C32::default(); fft.output_len()];
    let mut rdets = Box::new(RadarDetections::EMPTY);
    let mut cdets = Box::new(CameraDetections::EMPTY);
    let mut summary = Summary {
        range_resolution_m: tmpl.range_resolution_m,
        azimuth_bins: tmpl.azimuth_bins,
        image_size: (w, h),
        ..Default::default()
    };
    let mut next_cam = 0usize;
    let mut k: u64 = 0;

    let mut feed_camera = |upto_ns: Option<u64>,
                           next_cam: &mut usize,
                           cals: &mut Vec<OnlineCalibrator>,
                           current: &mut Vec<Option<Calibration>>,
                           summary: &mut Summary,
                           on_event: &mut dyn FnMut(Event<'_>)| {
        while let Some((fidx, t, range)) = frames.get(*next_cam) {
            if upto_ns.is_some_and(|u| *t > u) {
                break;
            }
            *next_cam += 1;
            cdets.clear();
            cdets.frame = FrameHeader {
                seq: *fidx,
                t_capture_ns: *t,
                t_sensor_wall_ns: *t,
                flags: FrameHeader::FLAG_REPLAYED,
                ..Default::default()
            };
            cdets.image_width = w;
            cdets.image_height = h;
            for r in rows.get(range.clone()).unwrap_or(&[]) {
                cdets.push(CameraDetection::from_box(
                    r.class,
                    r.conf,
                    [r.u0, r.v0, r.u1, r.v1],
                ));
            }
            summary.camera_frames += 1;
            on_event(Event::Camera {
                detections: &cdets,
                calibrations: current,
            });
            for (i, cal) in cals.iter_mut().enumerate() {
                if let Some(c) = cal.on_camera(&cdets) {
                    on_event(Event::Estimate {
                        index: i,
                        calibration: &c,
                    });
                    if let Some(slot) = current.get_mut(i) {
                        *slot = Some(c);
                    }
                }
            }
        }
    };

    loop {
        match reader.read_frame(&mut adc).map_err(|e| adc_err(&e))? {
            FrameRead::End => break,
            FrameRead::Complete { .. } | FrameRead::Truncated { .. } => {}
        }
        let t = t0 + k * period;
        // Camera frames up to this radar time first (they wait inside the calibrator for the
        // radar frame that settles them).
        feed_camera(
            Some(t),
            &mut next_cam,
            &mut cals,
            &mut current,
            &mut summary,
            &mut on_event,
        );
        let outage = adc.iter().all(|s| s.re == 0 && s.im == 0);
        k += 1;
        if outage {
            continue;
        }
        fft.process_into(&adc, &mut cube)
            .map_err(|e| OfflineError::Radar(e.to_string()))?;
        let mut hdr = tmpl;
        hdr.frame = FrameHeader {
            seq: k - 1,
            t_capture_ns: t,
            t_sensor_wall_ns: t,
            flags: FrameHeader::FLAG_REPLAYED,
            ..Default::default()
        };
        det.detect(&hdr, &cube, &mut rdets)
            .map_err(|e| OfflineError::Radar(e.to_string()))?;
        summary.radar_frames += 1;
        summary.radar_detections += rdets.count as u64;
        on_event(Event::Radar(&rdets));
        for (i, cal) in cals.iter_mut().enumerate() {
            if let Some(c) = cal.on_radar(&rdets) {
                on_event(Event::Estimate {
                    index: i,
                    calibration: &c,
                });
                if let Some(slot) = current.get_mut(i) {
                    *slot = Some(c);
                }
            }
        }
    }
    feed_camera(
        None,
        &mut next_cam,
        &mut cals,
        &mut current,
        &mut summary,
        &mut on_event,
    );
    for (i, cal) in cals.iter_mut().enumerate() {
        if let Some(c) = cal.flush() {
            on_event(Event::Estimate {
                index: i,
                calibration: &c,
            });
        }
    }
    summary.final_calibrations = cals.iter().map(|c| c.current().copied()).collect();
    summary.stats = cals.iter().map(|c| c.stats()).collect();
    Ok(summary)
}

/// Errors of one calibration against reference pairs (evaluation helper, no truth access
/// itself: the caller supplies the reference points).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorSample {
    /// RadToCam: |H⁻¹(reference radar point) − image point| (px).
    pub rad_to_cam_px: f32,
    /// CamToRad: |H(image point) − reference radar point| (m).
    pub cam_to_rad_m: f32,
    /// CamToRad in RA bins: `hypot(Δr / Δr_bin, Δsinθ · A/2)`.
    pub cam_to_rad_bins: f32,
}

/// Errors of `c` for the image ground point `(u, v)` whose true radar-plane position is `(x, y)`.
/// `None` if the calibration cannot map the point.
pub fn error_of(
    c: &Calibration,
    u: f32,
    v: f32,
    x: f32,
    y: f32,
    range_res_m: f32,
    azimuth_bins: u32,
) -> Option<ErrorSample> {
    let (xe, ye) = c.radar_from_image(u, v)?;
    let cam_to_rad_m = (xe - x).hypot(ye - y);
    let (re, se) = (xe.hypot(ye), xe / xe.hypot(ye).max(1e-6));
    let (rt, st) = (x.hypot(y), x / x.hypot(y).max(1e-6));
    let cam_to_rad_bins =
        ((re - rt) / range_res_m.max(1e-6)).hypot((se - st) * azimuth_bins as f32 / 2.0);
    let target = match c.calib_mode() {
        CalibMode::Cartesian => [x as f64, y as f64],
        CalibMode::Polar => [x.hypot(y) as f64, x.atan2(y) as f64],
    };
    let m = c.matrix_for(v);
    let inv = crate::homography::Homography::from_array(*m).inverse()?;
    let q = inv.apply(target)?;
    let rad_to_cam_px = ((q[0] - u as f64).hypot(q[1] - v as f64)) as f32;
    Some(ErrorSample {
        rad_to_cam_px,
        cam_to_rad_m,
        cam_to_rad_bins,
    })
}
