//! Shared helpers of the `calib_*` integration tests: simulate a preset into a recording and
//! score calibrations against the simulator's truth (evaluator side only).

#![allow(dead_code)]

use rcmot_calibrate::{CalibConfig, TargetPlane};
use rcmot_offline::calib_report::error_of;
use rcmot_offline::{Event, PipelineConfig, Summary, run_recording};
use shm_types::Calibration;
use std::path::Path;

/// Writes `preset` (optionally shortened) into `dir`.
pub fn simulate(preset: &str, dir: &Path, seconds: Option<f64>) -> rcmot_sim::Scenario {
    let s = rcmot_sim::Scenario::load(preset).expect("preset loads");
    let opts = rcmot_sim::RecordOptions {
        seconds,
        ..Default::default()
    };
    rcmot_sim::write_recording(&s, dir, &opts, &mut |_, _| {}).expect("recording written");
    s
}

/// A detection ground point with the true radar-frame position of the object it shows.
pub type Scored = rcmot_sim::truth_score::ScoredDetection;

/// Evaluator-side truth of a simulated recording.
pub type Truth = rcmot_sim::truth_score::CameraTruth;

/// The four setups of the paper's Table VI.
pub const SETUPS: [(TargetPlane, bool, &str); 4] = [
    (TargetPlane::Cartesian, true, "cartesian + Up/Down"),
    (TargetPlane::Cartesian, false, "cartesian single"),
    (TargetPlane::Polar, true, "polar + Up/Down"),
    (TargetPlane::Polar, false, "polar single"),
];

/// Output of [`run_scored`].
pub struct Run {
    pub summary: Summary,
    /// All truth-matched camera detections of the run.
    pub scored: Vec<Scored>,
    /// Per setup: (t_ns, CamToRad m) under the calibration current at that frame.
    pub online: Vec<Vec<(u64, f32)>>,
    /// Per setup: time of each estimate and its flags.
    pub estimates: Vec<Vec<(u64, u32)>>,
    pub truth: Truth,
}

/// Runs the four setups over the recording in `dir` and scores them.
pub fn run_scored(dir: &Path) -> Run {
    run_scored_with(dir, &CalibConfig::default())
}

/// [`run_scored`] with `base`'s settings for every setup (its mode and Up/Down replaced).
pub fn run_scored_with(dir: &Path, base: &CalibConfig) -> Run {
    let cfgs: Vec<CalibConfig> = SETUPS
        .iter()
        .map(|(plane, updown, _)| {
            let mut c = CalibConfig {
                mode: *plane,
                ..base.clone()
            };
            c.sampling.updown = *updown;
            c
        })
        .collect();
    let mut truth = Truth::load(dir).expect("recording truth (scenario.toml, meta.json, gt.csv)");
    let mut scored = Vec::new();
    let mut online = vec![Vec::new(); cfgs.len()];
    let mut estimates = vec![Vec::new(); cfgs.len()];
    let mut frame = Vec::new();
    let cfg = PipelineConfig {
        calibrators: cfgs.clone(),
        ..Default::default()
    };
    let summary = run_recording(dir, &cfg, |ev| match ev {
        Event::Camera {
            detections,
            calibrations,
            ..
        } => {
            frame.clear();
            truth.score_frame(detections, &mut frame);
            for (i, c) in calibrations.iter().enumerate() {
                if let Some(c) = c {
                    for f in &frame {
                        if let Some(e) = error_of(c, f.u, f.v, f.x, f.y, 0.195, 256) {
                            online[i].push((f.t_ns, e.cam_to_rad_m));
                        }
                    }
                }
            }
            scored.extend_from_slice(&frame);
        }
        Event::Estimate { index, calibration } => {
            estimates[index].push((calibration.frame.t_capture_ns, calibration.flags));
        }
        Event::Radar(_) | Event::Tracks(_) => {}
    })
    .expect("offline run");
    Run {
        summary,
        scored,
        online,
        estimates,
        truth,
    }
}

pub fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// (RadToCam px, CamToRad m, CamToRad RA bins) medians of `c` over `scored`, and the count.
pub fn score(c: &Calibration, scored: &[Scored]) -> (f32, f32, f32, usize) {
    let (mut px, mut m, mut b) = (Vec::new(), Vec::new(), Vec::new());
    for s in scored {
        if let Some(e) = error_of(c, s.u, s.v, s.x, s.y, 0.195, 256) {
            px.push(e.rad_to_cam_px);
            m.push(e.cam_to_rad_m);
            b.push(e.cam_to_rad_bins);
        }
    }
    let n = m.len();
    (median(&mut px), median(&mut m), median(&mut b), n)
}
