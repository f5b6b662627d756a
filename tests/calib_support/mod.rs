//! Shared helpers of the `calib_*` integration tests: simulate a preset into a recording and
//! score calibrations against the simulator's truth (evaluator side only).

#![allow(dead_code)]

use rcmot_calibrate::offline::{Event, Summary, error_of, run_recording};
use rcmot_calibrate::{CalibConfig, TargetPlane};
use shm_types::{Calibration, CameraDetections};
use std::collections::HashMap;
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
#[derive(Debug, Clone, Copy)]
pub struct Scored {
    pub t_ns: u64,
    pub u: f32,
    pub v: f32,
    pub x: f32,
    pub y: f32,
}

fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let ua = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if ua > 0.0 { inter / ua } else { 0.0 }
}

/// Evaluator-side truth of a simulated recording.
pub struct Truth {
    scenario: rcmot_sim::Scenario,
    world: rcmot_sim::world::World,
    gt: HashMap<u64, Vec<rcmot_recording::GtRow>>,
    period_ns: u64,
    states: Vec<rcmot_sim::world::ObjectState>,
}

impl Truth {
    pub fn load(dir: &Path) -> Self {
        let rec = rcmot_recording::Recording::open(dir).expect("recording");
        let scenario = rcmot_sim::Scenario::from_file(&rec.scenario).expect("scenario.toml");
        let meta = rec.read_meta().expect("meta.json");
        let mut gt: HashMap<u64, Vec<_>> = HashMap::new();
        for r in rcmot_recording::read_gt_csv(&rec.gt_csv).expect("gt.csv") {
            gt.entry(r.frame).or_default().push(r);
        }
        Self {
            world: rcmot_sim::world::World::new(&scenario),
            scenario,
            gt,
            period_ns: meta.radar_period_ns.max(1),
            states: Vec::new(),
        }
    }

    pub fn decal_times_s(&self) -> Vec<f64> {
        self.scenario.decalibrations.iter().map(|e| e.t_s).collect()
    }

    /// Camera detections of this frame matched (IoU ≥ 0.3) to the true projected boxes.
    pub fn score_frame(&mut self, d: &CameraDetections, out: &mut Vec<Scored>) {
        let t = d.frame.t_capture_ns;
        let t_s = t as f64 * 1e-9;
        self.world.states_at(t_s, &mut self.states);
        let cam = rcmot_sim::PinholeCamera::from_scenario(&self.scenario, t_s);
        let k = ((t as f64) / self.period_ns as f64).round() as u64;
        let Some(rows) = self.gt.get(&k) else { return };
        let dt = (t as f64 - (k * self.period_ns) as f64) * 1e-9;
        let mut used = vec![false; d.as_slice().len()];
        for st in &self.states {
            let Some(b) = cam.object_box(st) else {
                continue;
            };
            let b = [b[0] as f32, b[1] as f32, b[2] as f32, b[3] as f32];
            let Some(g) = rows.iter().find(|r| r.id == st.id as u64) else {
                continue;
            };
            let mut best = (0.3f32, usize::MAX);
            for (i, det) in d.as_slice().iter().enumerate() {
                let o = iou(b, [det.u0, det.v0, det.u1, det.v1]);
                if !used[i] && o > best.0 {
                    best = (o, i);
                }
            }
            if let Some(det) = d.as_slice().get(best.1) {
                used[best.1] = true;
                out.push(Scored {
                    t_ns: t,
                    u: det.ground_u,
                    v: det.ground_v,
                    x: g.x + g.vx * dt as f32,
                    y: g.y + g.vy * dt as f32,
                });
            }
        }
    }
}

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
    let cfgs: Vec<CalibConfig> = SETUPS
        .iter()
        .map(|(plane, updown, _)| {
            let mut c = CalibConfig {
                mode: *plane,
                ..Default::default()
            };
            c.sampling.updown = *updown;
            c
        })
        .collect();
    let mut truth = Truth::load(dir);
    let mut scored = Vec::new();
    let mut online = vec![Vec::new(); cfgs.len()];
    let mut estimates = vec![Vec::new(); cfgs.len()];
    let mut frame = Vec::new();
    let summary = run_recording(dir, &Default::default(), &cfgs, |ev| match ev {
        Event::Camera {
            detections,
            calibrations,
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
        Event::Radar(_) => {}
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
