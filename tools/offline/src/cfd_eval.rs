//! `rcmot cfd-eval`: one Common Feature Discriminator — the built-in one or the learned one —
//! judged on a simulated recording by what it is for (issue 17): the pairs it hands the
//! calibrator, the calibration those pairs give, and the fusion that calibration and the CFD's
//! stage-1 pairs give.
//!
//! One offline run of the whole pipeline with the pixel camera (frames rendered and detected
//! in the run, so camera detections carry their pixel features): the radar chain, one
//! calibrator (cartesian, Up/Down) and the tracker, both with the chosen CFD. With the learned
//! CFD the radar detector runs its radar branch and the camera detector its image branch, as
//! the live processes do. Evaluator side only, from the truth (`gt.csv`, the scenario's true
//! camera):
//!
//! - **pair precision**: share of the calibrator's accepted pairs whose radar point lies within
//!   [`PAIR_GATE_M`] of the true position of the object the camera box shows (a box that shows
//!   no object makes a wrong pair);
//! - **pair recall**: correct pairs over the pairable camera detections: boxes showing an object
//!   that has a radar detection within [`PAIR_GATE_M`] in the radar frame nearest in time;
//! - **CamToRad after 30 s and 120 s**: median |H(box ground point) − true position| (m) of the
//!   calibration current at each camera frame over the 5 s after that time;
//! - **decalibration recovery**: per event, seconds until the online error is back within
//!   max(1.5 × the error before, + 0.3 m) for good (the calibration report's rule);
//! - **fusion MOTA** of the tracker's fusion output (`rcmot eval`'s CLEAR MOT, 2 m gate).

use crate::OfflineError;
use crate::calib_report::{Recovery, error_of, median, recovery};
use crate::pipeline::{Event, PipelineConfig, TrackerSetup, replay_pipeline};
use rcmot_calibrate::CalibConfig;
use rcmot_camera_detect::pixels::PixelDetectorConfig;
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_detect::cfd_branch::RadarBranchConfig;
use rcmot_sim::truth_score::CameraTruth;
use rcmot_track::TrackConfig;
use serde::Serialize;
use shm_types::TrackerKind;
use std::path::{Path, PathBuf};

/// A radar point this close to the true position of the object a camera box shows makes a
/// correct pair, m.
pub const PAIR_GATE_M: f32 = 1.5;

/// The three files of the learned CFD.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedCfd {
    /// The radar branch (`cfd_radar.onnx`).
    pub radar: PathBuf,
    /// The image branch (`cfd_image.onnx`).
    pub image: PathBuf,
    /// The head (`cfd_head.onnx`).
    pub head: PathBuf,
}

impl LearnedCfd {
    /// `cfd_radar.onnx`, `cfd_image.onnx` and `cfd_head.onnx` in `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            radar: dir.join("cfd_radar.onnx"),
            image: dir.join("cfd_image.onnx"),
            head: dir.join("cfd_head.onnx"),
        }
    }

    /// Sets the learned CFD everywhere in `cfg`: the radar detector's branch, the pixel
    /// camera's branch, every calibrator's CFD and the tracker's stage-1 CFD.
    pub fn apply(&self, cfg: &mut PipelineConfig) {
        cfg.detector.cfd = Some(RadarBranchConfig {
            model: self.radar.clone(),
            onnxruntime: None,
            intra_threads: 1,
        });
        if let Some(p) = cfg.pixel_camera.as_mut() {
            p.cfd_model = Some(self.image.clone());
        }
        for c in &mut cfg.calibrators {
            c.cfd = rcmot_assoc::cfd::CfdKind::Onnx;
            c.cfd_model = Some(self.head.clone());
        }
        if let Some(t) = cfg.tracker.as_mut() {
            t.cfd_model = Some(self.head.clone());
        }
    }
}

/// What [`evaluate`] runs.
#[derive(Debug, Clone)]
pub struct CfdEvalOptions {
    /// The camera detector on the rendered frames.
    pub camera_model: PathBuf,
    /// The learned CFD; `None`: the built-in one.
    pub learned: Option<LearnedCfd>,
    /// The radar detector.
    pub detector: DetectorConfig,
    /// The calibrator (its `cfd` is set from `learned`).
    pub calib: CalibConfig,
    /// The tracker.
    pub track: TrackConfig,
}

/// The result for one recording.
#[derive(Debug, Clone, Serialize)]
pub struct CfdEval {
    /// The recording.
    pub recording: String,
    /// `builtin` or `onnx`.
    pub cfd: &'static str,
    /// Pairs the calibrator accepted.
    pub pairs: u64,
    /// Of those, correct.
    pub pairs_correct: u64,
    /// Pairable camera detections (see the module docs).
    pub pairable: u64,
    /// `pairs_correct / pairs`.
    pub pair_precision: f64,
    /// `pairs_correct / pairable`.
    pub pair_recall: f64,
    /// Time of the first calibration estimate, s.
    pub first_estimate_s: Option<f64>,
    /// Median online CamToRad over 30..35 s, m.
    pub cam_to_rad_30s_m: Option<f32>,
    /// Median online CamToRad over 120..125 s, m.
    pub cam_to_rad_120s_m: Option<f32>,
    /// Recovery after each decalibration event of the scenario.
    pub decalibration: Vec<Recovery>,
    /// CLEAR MOT MOTA of the fusion tracks (%).
    pub fusion_mota: f64,
    /// False-positive share of the fusion tracks (%).
    pub fusion_fpr: f64,
}

/// Runs the pipeline on the simulated recording `dir` with the CFD of `opts` and scores it.
pub fn evaluate(
    dir: &Path,
    opts: &CfdEvalOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<CfdEval, OfflineError> {
    let mut truth = CameraTruth::load(dir).map_err(|e| OfflineError::PixelCamera {
        recording: dir.to_path_buf(),
        reason: format!("cfd-eval needs a simulated recording's truth: {e}"),
    })?;
    let mut cfg = PipelineConfig {
        detector: opts.detector.clone(),
        calibrators: vec![opts.calib.clone()],
        tracker: Some(TrackerSetup {
            config: opts.track,
            use_cfd: true,
            initial: None,
            cfd_model: None,
        }),
        pixel_camera: Some(PixelDetectorConfig::for_model(opts.camera_model.clone())),
        log_pairs: true,
        ..PipelineConfig::default()
    };
    if let Some(l) = &opts.learned {
        l.apply(&mut cfg);
    }
    // Truth of every camera detection: (t, ground u, v) -> true (x, y).
    let mut scored = Vec::new();
    let mut frame = Vec::new();
    // Online CamToRad series (t, m) under the calibration current at each camera frame.
    let mut online: Vec<(u64, f32)> = Vec::new();
    // Radar frames: (t, detection positions).
    let mut radar: Vec<(u64, Vec<(f32, f32)>)> = Vec::new();
    let mut first_estimate_ns = None;
    let (mut rres, mut abins) = (0.195f32, 256u32);
    let out = replay_pipeline(dir, &cfg, progress, &mut |ev| match ev {
        Event::Radar(f) => {
            rres = f.header.range_resolution_m;
            abins = f.header.azimuth_bins;
            radar.push((
                f.t_ns,
                f.detections
                    .as_slice()
                    .iter()
                    .map(|d| (d.x_m, d.y_m))
                    .collect(),
            ));
        }
        Event::Camera {
            detections,
            calibrations,
            ..
        } => {
            frame.clear();
            truth.score_frame(detections, &mut frame);
            if let Some(Some(c)) = calibrations.first() {
                for s in &frame {
                    if let Some(e) = error_of(c, s.u, s.v, s.x, s.y, rres, abins) {
                        online.push((s.t_ns, e.cam_to_rad_m));
                    }
                }
            }
            scored.extend_from_slice(&frame);
        }
        Event::Estimate { calibration, .. } => {
            first_estimate_ns.get_or_insert(calibration.frame.t_capture_ns);
        }
        Event::Tracks(_) => {}
    })?;
    // Pairs against truth.
    let key = |t: u64, u: f32, v: f32| (t, u.to_bits(), v.to_bits());
    let truth_of: std::collections::HashMap<_, (f32, f32)> = scored
        .iter()
        .map(|s| (key(s.t_ns, s.u, s.v), (s.x, s.y)))
        .collect();
    let log = out.summary.pair_logs.first().cloned().unwrap_or_default();
    let correct = log
        .iter()
        .filter(|p| {
            truth_of
                .get(&key(p.t_ns, p.u, p.v))
                .is_some_and(|(x, y)| (p.x_m - x).hypot(p.y_m - y) <= PAIR_GATE_M)
        })
        .count() as u64;
    let pairable = scored
        .iter()
        .filter(|s| {
            let i = radar.partition_point(|(t, _)| *t < s.t_ns);
            let near = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| radar.get(k))
                .min_by_key(|(t, _)| t.abs_diff(s.t_ns));
            near.is_some_and(|(t, dets)| {
                t.abs_diff(s.t_ns) <= 20_000_000
                    && dets
                        .iter()
                        .any(|(x, y)| (x - s.x).hypot(y - s.y) <= PAIR_GATE_M)
            })
        })
        .count() as u64;
    let window = |t0: f64| {
        let mut v: Vec<f32> = online
            .iter()
            .filter(|(t, _)| {
                let s = *t as f64 * 1e-9;
                s >= t0 && s < t0 + 5.0
            })
            .map(|x| x.1)
            .collect();
        let m = median(&mut v);
        m.is_finite().then_some(m)
    };
    let decalibration = truth
        .decal_times_s()
        .iter()
        .map(|&t| recovery(&online, t))
        .collect();
    // Fusion MOTA against gt.csv.
    let rec = rcmot_recording::Recording::open(dir)?;
    let gt = rcmot_recording::read_gt_csv(&rec.gt_csv)?;
    let obj = rcmot_eval::Object::from_rows;
    let m = rcmot_eval::evaluate(
        &obj(&gt),
        &obj(&out.tracks[TrackerKind::Fusion as usize]),
        &rcmot_eval::EvalConfig::default(),
    )
    .map_err(|e| OfflineError::PixelCamera {
        recording: dir.to_path_buf(),
        reason: format!("evaluating the fusion tracks: {e}"),
    })?;
    let pairs = log.len() as u64;
    Ok(CfdEval {
        recording: dir.display().to_string(),
        cfd: if opts.learned.is_some() {
            "onnx"
        } else {
            "builtin"
        },
        pairs,
        pairs_correct: correct,
        pairable,
        pair_precision: correct as f64 / pairs.max(1) as f64,
        pair_recall: correct as f64 / pairable.max(1) as f64,
        first_estimate_s: first_estimate_ns.map(|t| t as f64 * 1e-9),
        cam_to_rad_30s_m: window(30.0),
        cam_to_rad_120s_m: window(120.0),
        decalibration,
        fusion_mota: 100.0 * m.total.mota(),
        fusion_fpr: 100.0 * m.total.fpr(),
    })
}
