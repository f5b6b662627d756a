//! The calibration report of `rcmot calibrate --recording` (the paper's Table VI): the online
//! calibration of the offline pipeline run in four setups (both target planes, with and
//! without Up/Down) and scored against the simulator's truth.
//!
//! Evaluator side: [`evaluate`] reads `gt.csv` and `scenario.toml` (true camera pose, through
//! `rcmot_sim::truth_score`) only to decide which ground-truth object a camera detection shows;
//! the calibrators never see truth. The report is typed ([`CalibrationReport`]: `Serialize` for
//! `--json`, `Display` for the table).
//!
//! ```no_run
//! use rcmot_offline::calib_report::{ReportOptions, evaluate};
//! let report = evaluate("rec/".as_ref(), &ReportOptions::default(), |_| {}).unwrap();
//! println!("{report}");
//! ```

use crate::OfflineError;
use crate::pipeline::{Event, PipelineConfig, run_recording};
use crate::radar::RadarFrame;
use rcmot_calibrate::{CalibConfig, TargetPlane};
use serde::Serialize;
use shm_types::{CalibMode, Calibration};
use std::fmt;
use std::path::Path;

/// Errors of one calibration against reference pairs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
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
    let inv = rcmot_calibrate::homography::Homography::from_array(*m).inverse()?;
    let q = inv.apply(target)?;
    let rad_to_cam_px = ((q[0] - u as f64).hypot(q[1] - v as f64)) as f32;
    Some(ErrorSample {
        rad_to_cam_px,
        cam_to_rad_m,
        cam_to_rad_bins,
    })
}

/// The four setups of the report (the paper's Table VI).
pub const SETUPS: [(TargetPlane, bool, &str); 4] = [
    (TargetPlane::Cartesian, true, "cartesian + Up/Down"),
    (TargetPlane::Cartesian, false, "cartesian single"),
    (TargetPlane::Polar, true, "polar + Up/Down"),
    (TargetPlane::Polar, false, "polar single"),
];

/// What [`evaluate`] runs.
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    /// Base calibration config; each setup overrides the target plane and Up/Down.
    pub base: CalibConfig,
    /// The radar detector whose detections the calibrators see (default: built-in CFAR).
    pub detector: rcmot_radar_detect::DetectorConfig,
}

/// A calibration as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationSummary {
    /// `cartesian` | `polar`.
    pub mode: &'static str,
    /// Up/Down split active.
    pub split: bool,
    /// Split row (px).
    pub split_v_px: f32,
    /// Image height (px).
    pub image_height_px: f32,
    /// Upper (or single) homography, row-major.
    pub upper: [f64; 9],
    /// Lower homography, row-major.
    pub lower: [f64; 9],
    /// RANSAC inliers of `upper`.
    pub inliers_upper: u32,
    /// RANSAC inliers of `lower`.
    pub inliers_lower: u32,
    /// Median RadToCam of the window (px).
    pub reproj_error_px: f32,
    /// Median CamToRad of the window (m).
    pub reproj_error_m: f32,
    /// Pairs in the window.
    pub window_pairs: u32,
    /// Estimate counter.
    pub epoch: u64,
    /// `Calibration::FLAG_*`.
    pub flags: u32,
}

impl From<&Calibration> for CalibrationSummary {
    fn from(c: &Calibration) -> Self {
        Self {
            mode: c.calib_mode().name(),
            split: c.split != 0,
            split_v_px: c.split_v_px,
            image_height_px: c.image_height_px,
            upper: c.upper,
            lower: c.lower,
            inliers_upper: c.inliers_upper,
            inliers_lower: c.inliers_lower,
            reproj_error_px: c.reproj_error_px,
            reproj_error_m: c.reproj_error_m,
            window_pairs: c.window_pairs,
            epoch: c.epoch,
            flags: c.flags,
        }
    }
}

/// Errors of the final calibration against truth (detections after the last decalibration).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FinalErrors {
    /// Scored detections.
    pub detections: usize,
    /// Median RadToCam (px).
    pub rad_to_cam_px_median: f32,
    /// Mean RadToCam (px).
    pub rad_to_cam_px_mean: f32,
    /// Median CamToRad (m).
    pub cam_to_rad_m_median: f32,
    /// Mean CamToRad (m).
    pub cam_to_rad_m_mean: f32,
    /// Median CamToRad (RA bins).
    pub cam_to_rad_bins_median: f32,
}

/// Errors of the calibration current at each camera frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OnlineErrors {
    /// Detections scored under a calibration.
    pub scored_detections: usize,
    /// Truth-matched detections of the run.
    pub all_detections: usize,
    /// Median CamToRad (m).
    pub cam_to_rad_m_median: f32,
}

/// Recovery after one decalibration event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recovery {
    /// Event time (s).
    pub event_s: f64,
    /// Median CamToRad over the 3 s before (m); `None` without scored detections there.
    pub pre_m: Option<f32>,
    /// Worst 1 s median after the event (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_m: Option<f32>,
    /// Seconds until the 1 s median is back within max(1.5 × pre, pre + 0.3 m) and stays there.
    pub reconverged_after_s: Option<f64>,
}

/// One setup's row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetupReport {
    /// Setup name (see [`SETUPS`]).
    pub setup: &'static str,
    /// Pairs the calibrator collected.
    pub pairs: u64,
    /// Estimates published.
    pub estimates: u32,
    /// Decalibrations the calibrator detected.
    pub decalibrations_detected: u64,
    /// Time of the first estimate (s).
    pub first_estimate_s: Option<f64>,
    /// The final calibration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationSummary>,
    /// Its errors against truth.
    #[serde(rename = "final", skip_serializing_if = "Option::is_none")]
    pub final_errors: Option<FinalErrors>,
    /// Errors of the calibration current at each frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineErrors>,
    /// Recovery after each decalibration event of the scenario.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub decalibration: Vec<Recovery>,
    /// Median online CamToRad per second `(s, m)` (scenarios with decalibration events).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub online_per_second_m: Vec<(f64, f32)>,
}

/// The report of `rcmot calibrate --recording`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// The recording directory.
    pub recording: String,
    /// Radar frames processed.
    pub radar_frames: u64,
    /// Camera frames processed.
    pub camera_frames: u64,
    /// Radar detections.
    pub radar_detections: u64,
    /// Image size (px).
    pub image_size: [u32; 2],
    /// One row per setup.
    pub setups: Vec<SetupReport>,
    /// Final calibration of the default setup (cartesian + Up/Down), for `--save`.
    #[serde(skip)]
    pub default_calibration: Option<Calibration>,
}

type Scored = rcmot_sim::truth_score::ScoredDetection;
type Truth = rcmot_sim::truth_score::CameraTruth;

pub(crate) fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        f32::NAN
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

#[derive(Debug, Default, Clone)]
struct Series {
    /// (t_ns, CamToRad m) of each scored detection under the online calibration current then.
    online: Vec<(u64, f32)>,
    first_estimate_ns: Option<u64>,
    estimates: u32,
}

fn errors(c: &Calibration, scored: &[Scored], rres: f32, abins: u32) -> [Vec<f32>; 3] {
    let (mut px, mut m, mut bins) = (Vec::new(), Vec::new(), Vec::new());
    for s in scored {
        if let Some(e) = error_of(c, s.u, s.v, s.x, s.y, rres, abins) {
            px.push(e.rad_to_cam_px);
            m.push(e.cam_to_rad_m);
            bins.push(e.cam_to_rad_bins);
        }
    }
    [px, m, bins]
}

/// Median CamToRad over 1 s bins of the online series.
fn per_second(series: &[(u64, f32)]) -> Vec<(f64, f32)> {
    let mut bins: std::collections::BTreeMap<u64, Vec<f32>> = Default::default();
    for (t, e) in series {
        bins.entry(t / 1_000_000_000).or_default().push(*e);
    }
    bins.into_iter()
        .map(|(s, mut v)| (s as f64, median(&mut v)))
        .collect()
}

/// Recovery after a decalibration at `t_e` (s).
pub(crate) fn recovery(series: &[(u64, f32)], t_e: f64) -> Recovery {
    let secs = per_second(series);
    let mut pre: Vec<f32> = series
        .iter()
        .filter(|(t, _)| (*t as f64 * 1e-9) < t_e && (*t as f64 * 1e-9) >= t_e - 3.0)
        .map(|x| x.1)
        .collect();
    let pre = median(&mut pre);
    if !pre.is_finite() {
        return Recovery {
            event_s: t_e,
            pre_m: None,
            peak_m: None,
            reconverged_after_s: None,
        };
    }
    let after: Vec<_> = secs.iter().filter(|(s, _)| *s >= t_e.floor()).collect();
    let peak = after.iter().map(|x| x.1).fold(0.0f32, f32::max);
    let ok = |e: f32| e <= (1.5 * pre).max(pre + 0.3);
    let mut rec = None;
    for (i, (s, _)) in after.iter().enumerate() {
        if *s > t_e && after[i..].iter().all(|x| ok(x.1)) {
            rec = Some(*s + 1.0 - t_e);
            break;
        }
    }
    Recovery {
        event_s: t_e,
        pre_m: Some(pre),
        peak_m: Some(peak),
        reconverged_after_s: rec,
    }
}

/// Runs the four setups of [`SETUPS`] over the recording in `dir` and scores them against the
/// recording's truth when it has one (else the report has no error columns, and a warning
/// says why). `on_radar` sees every radar frame (e.g. `--dump-radar`).
pub fn evaluate(
    dir: &Path,
    opts: &ReportOptions,
    mut on_radar: impl FnMut(&RadarFrame<'_>),
) -> Result<CalibrationReport, OfflineError> {
    let calibrators: Vec<CalibConfig> = SETUPS
        .iter()
        .map(|(plane, updown, _)| {
            let mut c = opts.base.clone();
            c.mode = *plane;
            c.sampling.updown = *updown;
            c
        })
        .collect();
    let mut truth = match Truth::load(dir) {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::warn!("no truth scoring: {e:#}");
            None
        }
    };
    let mut scored: Vec<Scored> = Vec::new();
    let mut series = vec![Series::default(); calibrators.len()];
    let mut frame_scored = Vec::new();
    // Resolution of the default profile until the first radar frame says otherwise (camera
    // frames may come first).
    let (mut rres, mut abins) = (0.195f32, 256u32);
    let cfg = PipelineConfig {
        calibrators,
        detector: opts.detector.clone(),
        ..Default::default()
    };
    let summary = run_recording(dir, &cfg, |ev| match ev {
        Event::Camera {
            detections,
            calibrations,
            ..
        } => {
            if let Some(t) = truth.as_mut() {
                frame_scored.clear();
                t.score_frame(detections, &mut frame_scored);
                for (c, s) in calibrations.iter().zip(series.iter_mut()) {
                    if let Some(c) = c {
                        for f in &frame_scored {
                            if let Some(e) = error_of(c, f.u, f.v, f.x, f.y, rres, abins) {
                                s.online.push((f.t_ns, e.cam_to_rad_m));
                            }
                        }
                    }
                }
                scored.extend_from_slice(&frame_scored);
            }
        }
        Event::Estimate { index, calibration } => {
            if let Some(s) = series.get_mut(index) {
                s.estimates += 1;
                s.first_estimate_ns
                    .get_or_insert(calibration.frame.t_capture_ns);
            }
        }
        Event::Radar(f) => {
            rres = f.header.range_resolution_m;
            abins = f.header.azimuth_bins;
            on_radar(f);
        }
        Event::Tracks(_) => {}
    })?;
    let (rres, abins) = (summary.range_resolution_m, summary.azimuth_bins);
    let decal = truth
        .as_ref()
        .map(|t| t.decal_times_s())
        .unwrap_or_default();
    let mut setups = Vec::new();
    for (i, (_, _, name)) in SETUPS.iter().enumerate() {
        let st = summary.calibrator_stats.get(i).copied().unwrap_or_default();
        let fin = summary.final_calibrations.get(i).copied().flatten();
        let s = &series[i];
        let final_errors = match (fin, truth.is_some()) {
            (Some(c), true) => {
                // Scored on the detections after the last decalibration event (the pose it
                // was estimated for).
                let t_last = decal.iter().copied().fold(0.0f64, f64::max);
                let sel: Vec<Scored> = scored
                    .iter()
                    .copied()
                    .filter(|s| s.t_ns as f64 * 1e-9 >= t_last)
                    .collect();
                let [mut px, mut m, mut bins] = errors(&c, &sel, rres, abins);
                Some(FinalErrors {
                    detections: px.len(),
                    rad_to_cam_px_median: median(&mut px),
                    rad_to_cam_px_mean: mean(&px),
                    cam_to_rad_m_median: median(&mut m),
                    cam_to_rad_m_mean: mean(&m),
                    cam_to_rad_bins_median: median(&mut bins),
                })
            }
            _ => None,
        };
        let (online, decalibration, online_per_second_m) = if truth.is_some() {
            let mut on: Vec<f32> = s.online.iter().map(|x| x.1).collect();
            let rec: Vec<Recovery> = decal.iter().map(|&t| recovery(&s.online, t)).collect();
            let per_s = if rec.is_empty() {
                Vec::new()
            } else {
                per_second(&s.online)
            };
            (
                Some(OnlineErrors {
                    scored_detections: on.len(),
                    all_detections: scored.len(),
                    cam_to_rad_m_median: median(&mut on),
                }),
                rec,
                per_s,
            )
        } else {
            (None, Vec::new(), Vec::new())
        };
        setups.push(SetupReport {
            setup: name,
            pairs: st.pairs,
            estimates: s.estimates,
            decalibrations_detected: st.decalibrations,
            first_estimate_s: s.first_estimate_ns.map(|t| t as f64 * 1e-9),
            calibration: fin.as_ref().map(CalibrationSummary::from),
            final_errors,
            online,
            decalibration,
            online_per_second_m,
        });
    }
    Ok(CalibrationReport {
        recording: dir.display().to_string(),
        radar_frames: summary.radar_frames,
        camera_frames: summary.camera_frames,
        radar_detections: summary.radar_detections,
        image_size: [summary.image_size.0, summary.image_size.1],
        setups,
        default_calibration: summary.final_calibrations.first().copied().flatten(),
    })
}

fn num(x: Option<f64>) -> String {
    match x {
        Some(x) if x.is_finite() => format!("{x:.2}"),
        _ => "-".to_string(),
    }
}

impl fmt::Display for CalibrationReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "online calibration of {}: {} radar frames ({} detections), {} camera frames",
            self.recording, self.radar_frames, self.radar_detections, self.camera_frames
        )?;
        writeln!(
            f,
            "{:<22} {:>7} {:>6} {:>9} {:>12} {:>12} {:>12} {:>12}",
            "setup",
            "pairs",
            "est.",
            "first s",
            "RadToCam px",
            "CamToRad m",
            "CamToRad bin",
            "online m"
        )?;
        for r in &self.setups {
            let fe = r.final_errors.as_ref();
            writeln!(
                f,
                "{:<22} {:>7} {:>6} {:>9} {:>12} {:>12} {:>12} {:>12}",
                r.setup,
                r.pairs,
                r.estimates,
                num(r.first_estimate_s),
                num(fe.map(|e| e.rad_to_cam_px_median as f64)),
                num(fe.map(|e| e.cam_to_rad_m_median as f64)),
                num(fe.map(|e| e.cam_to_rad_bins_median as f64)),
                num(r.online.as_ref().map(|o| o.cam_to_rad_m_median as f64)),
            )?;
            for e in &r.decalibration {
                writeln!(
                    f,
                    "    decalibration at {} s: error {} m before, peak {} m, re-converged after {} s",
                    num(Some(e.event_s)),
                    num(e.pre_m.map(f64::from)),
                    num(e.peak_m.map(f64::from)),
                    num(e.reconverged_after_s)
                )?;
            }
        }
        write!(
            f,
            "(medians; RadToCam/CamToRad of the final calibration vs ground truth, online = calibration current at each frame)"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> CalibrationReport {
        let c = Calibration {
            epoch: 3,
            upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.],
            ..Default::default()
        };
        CalibrationReport {
            recording: "rec".into(),
            radar_frames: 10,
            camera_frames: 9,
            radar_detections: 42,
            image_size: [640, 480],
            setups: vec![SetupReport {
                setup: SETUPS[0].2,
                pairs: 100,
                estimates: 2,
                decalibrations_detected: 1,
                first_estimate_s: Some(1.5),
                calibration: Some(CalibrationSummary::from(&c)),
                final_errors: Some(FinalErrors {
                    detections: 7,
                    rad_to_cam_px_median: 3.25,
                    rad_to_cam_px_mean: 3.5,
                    cam_to_rad_m_median: 0.25,
                    cam_to_rad_m_mean: 0.3,
                    cam_to_rad_bins_median: f32::NAN,
                }),
                online: None,
                decalibration: vec![Recovery {
                    event_s: 15.0,
                    pre_m: Some(0.25),
                    peak_m: Some(3.0),
                    reconverged_after_s: None,
                }],
                online_per_second_m: Vec::new(),
            }],
            default_calibration: Some(c),
        }
    }

    #[test]
    fn json_keeps_the_report_field_names() {
        let v = serde_json::to_value(report()).unwrap();
        let s = &v["setups"][0];
        assert_eq!(v["image_size"], serde_json::json!([640, 480]));
        assert_eq!(s["setup"], "cartesian + Up/Down");
        assert_eq!(s["final"]["rad_to_cam_px_median"], 3.25);
        // Non-finite numbers are null, absent sections are left out.
        assert!(s["final"]["cam_to_rad_bins_median"].is_null());
        assert!(s.get("online").is_none());
        assert!(s.get("online_per_second_m").is_none());
        assert_eq!(s["calibration"]["epoch"], 3);
        assert_eq!(s["calibration"]["mode"], "cartesian");
        assert!(s["decalibration"][0]["reconverged_after_s"].is_null());
        assert!(v.get("default_calibration").is_none());
    }

    #[test]
    fn display_is_the_table() {
        let text = report().to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].starts_with(
            "online calibration of rec: 10 radar frames (42 detections), 9 camera frames"
        ));
        assert!(lines[2].starts_with("cartesian + Up/Down"), "{text}");
        assert!(
            lines[2].contains("3.25") && lines[2].contains("0.25"),
            "{text}"
        );
        assert!(
            lines[3].contains(
                "decalibration at 15.00 s: error 0.25 m before, peak 3.00 m, re-converged after - s"
            ),
            "{text}"
        );
    }
}
