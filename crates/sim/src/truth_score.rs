//! Evaluator-side truth of a simulated recording: which ground-truth object each camera detection
//! shows, so a calibration can be scored (CamToRad error) without the pipeline ever seeing truth.
//! Shared by `rcmot calibrate --recording` and the calibration tests.

use crate::scenario::{Scenario, ScenarioError};
use crate::world::{ObjectState, World};
use rcmot_recording::{GtRow, Recording, RecordingError};
use shm_types::CameraDetections;
use std::collections::HashMap;

/// Errors of [`CameraTruth::load`].
#[derive(Debug, thiserror::Error)]
pub enum TruthLoadError {
    /// A recording file is missing or malformed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// `scenario.toml` (the truth) could not be loaded.
    #[error("scoring needs the scenario truth: {0}")]
    Scenario(#[from] ScenarioError),
}

/// A camera detection's ground point with the true radar-frame position of the object it shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredDetection {
    /// Capture time of the camera frame, ns (scenario time).
    pub t_ns: u64,
    /// Ground point u (px).
    pub u: f32,
    /// Ground point v (px).
    pub v: f32,
    /// True x of the object at `t_ns`, m.
    pub x: f32,
    /// True y of the object at `t_ns`, m.
    pub y: f32,
}

/// Intersection over union of two `[u0, v0, u1, v1]` boxes.
pub fn iou(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let ua = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if ua > 0.0 { inter / ua } else { 0.0 }
}

/// Truth of a recording directory written by `rcmot sim`.
#[derive(Debug)]
pub struct CameraTruth {
    scenario: Scenario,
    world: World,
    gt: HashMap<u64, Vec<GtRow>>,
    period_ns: u64,
    states: Vec<ObjectState>,
}

impl CameraTruth {
    /// Loads `scenario.toml`, `meta.json` and `gt.csv` of the recording in `dir`.
    pub fn load(dir: &std::path::Path) -> Result<Self, TruthLoadError> {
        let rec = Recording::open(dir)?;
        let scenario = Scenario::from_file(&rec.scenario)?;
        let meta = rec.read_meta()?;
        let mut gt: HashMap<u64, Vec<GtRow>> = HashMap::new();
        for r in rcmot_recording::read_gt_csv(&rec.gt_csv)? {
            gt.entry(r.frame).or_default().push(r);
        }
        Ok(Self {
            world: World::new(&scenario),
            scenario,
            gt,
            period_ns: meta.radar_period_ns.max(1),
            states: Vec::new(),
        })
    }

    /// Times of the scenario's decalibration events, s.
    pub fn decal_times_s(&self) -> Vec<f64> {
        self.scenario.decalibrations.iter().map(|e| e.t_s).collect()
    }

    /// Appends the detections of this camera frame matched (IoU ≥ 0.3, one-to-one) to the true
    /// projected boxes, with the true position of the object they show.
    pub fn score_frame(&mut self, d: &CameraDetections, out: &mut Vec<ScoredDetection>) {
        let t = d.frame.t_capture_ns;
        self.match_frame(d, |i, g, dt| {
            if let Some(det) = d.as_slice().get(i) {
                out.push(ScoredDetection {
                    t_ns: t,
                    u: det.ground_u,
                    v: det.ground_v,
                    x: g.x + g.vx * dt,
                    y: g.y + g.vy * dt,
                });
            }
        });
    }

    /// Calls `f(detection index, ground-truth row, dt s)` for each detection of this camera
    /// frame matched (IoU ≥ 0.3, one-to-one, objects in `gt.csv` order) to the true projected
    /// box of an object (`dt`: the camera frame's time after the row's radar frame).
    pub fn match_frame(&mut self, d: &CameraDetections, mut f: impl FnMut(usize, &GtRow, f32)) {
        let t = d.frame.t_capture_ns;
        let t_s = t as f64 * 1e-9;
        self.world.states_at(t_s, &mut self.states);
        let cam = crate::PinholeCamera::from_scenario(&self.scenario, t_s);
        let k = ((t as f64) / self.period_ns as f64).round() as u64;
        let Some(rows) = self.gt.get(&k) else { return };
        let dt = ((t as f64 - (k * self.period_ns) as f64) * 1e-9) as f32;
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
            if best.1 < used.len() {
                used[best.1] = true;
                f(best.1, g, dt);
            }
        }
    }

    /// The ground-truth rows of radar frame `k` (`gt.csv`).
    pub fn rows(&self, k: u64) -> &[GtRow] {
        self.gt.get(&k).map_or(&[], Vec::as_slice)
    }
}
