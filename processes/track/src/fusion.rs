//! Measurements from detections, and the paper's two-stage radar–camera fusion.
//!
//! - Radar detection → position `(x_m, y_m)`, covariance from [`crate::config::RadarNoise`]
//!   built in polar form (σ along range, `range·σθ` across) and rotated ([`polar_noise`]).
//! - Camera detection → ground point (bottom centre of the box) mapped with
//!   `Calibration::radar_from_image`, covariance from [`crate::config::CameraNoise`] and the
//!   calibration's `reproj_error_m`. Without a valid calibration a camera detection cannot be
//!   placed and yields no measurement.
//! - Fusion ([`Fuser::fuse`]): stage 1 matches radar–camera pairs whose CFD score exceeds
//!   `cfd_threshold` and whose distance is ≤ `fusion_gate_m` (optimal assignment on `1 − score`;
//!   scores from `rcmot_calibrate`'s [`CommonFeatureDiscriminator::score_frame`], by default its
//!   calibration-free `BuiltinCfd`);
//!   stage 2 matches the rest by optimal assignment on distance (≤ `fusion_gate_m`, classes
//!   compatible). A matched pair gives the radar position with the camera class; an unmatched
//!   radar detection gives the radar position with an unknown class; an unmatched camera
//!   detection gives its calibrated position with the camera class.
//!
//! ```
//! use rcmot_calibrate::cfd::FrameView;
//! use rcmot_track::fusion::{Fuser, NoCfd};
//! use rcmot_track::{Measurement, TrackConfig};
//! use shm_types::{CameraDetection, Calibration, ObjectClass, RadarDetection};
//! let cfg = TrackConfig::default();
//! // Identity "homography": image (u, v) = radar (x, y).
//! let calib = Calibration { epoch: 1, upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.], ..Default::default() };
//! let r = RadarDetection { x_m: 1.0, y_m: 10.0, range_m: 10.05, ..RadarDetection::ZERO };
//! let c = CameraDetection::from_box(ObjectClass::Person, 0.9, [0.5, 0.0, 1.5, 10.5]);
//! let mut fuser = Fuser::new();
//! let mut out: Vec<Measurement> = Vec::with_capacity(128);
//! let frame = FrameView { t_radar_ns: 0, t_camera_ns: 0, radar: &[r], camera: &[c], image_width: 640, image_height: 480 };
//! fuser.fuse(&frame, Some(&calib), &mut NoCfd, &cfg, &mut out);
//! assert_eq!(out.len(), 1);
//! assert_eq!((out[0].x, out[0].class), (1.0, ObjectClass::Person));
//! ```

use crate::TrackConfig;
use crate::kalman::polar_noise;
use crate::tracker::{MAX_MEASUREMENTS, Measurement};
use rcmot_calibrate::cfd::{CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_eval::lsap::{Lsap, UNASSIGNED};
use shm_types::{
    Calibration, CameraDetection, MAX_CAMERA_DETECTIONS, MAX_RADAR_DETECTIONS, ObjectClass,
    RadarDetection, Track,
};

/// No discriminator: every score is 0, so stage 1 never fires and fusion is distance-only.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoCfd;

impl CommonFeatureDiscriminator for NoCfd {
    fn score(&mut self, _radar: &RadarDetection, _camera: &CameraDetection) -> f32 {
        0.0
    }

    fn score_frame(&mut self, frame: &FrameView<'_>, out: &mut ScoreMatrix) {
        out.reset(frame.camera.len(), frame.radar.len());
    }

    fn name(&self) -> &'static str {
        "none"
    }
}

/// The radar measurement of a detection (`None` if its position is not finite).
pub fn radar_measurement(d: &RadarDetection, cfg: &TrackConfig) -> Option<Measurement> {
    let (x, y) = (d.x_m as f64, d.y_m as f64);
    if !(x.is_finite() && y.is_finite()) {
        return None;
    }
    let range = if d.range_m.is_finite() && d.range_m > 0.0 {
        d.range_m as f64
    } else {
        (x * x + y * y).sqrt()
    };
    let n = &cfg.radar;
    let cross = (range * n.azimuth_std_rad as f64).max(n.min_cross_std_m as f64);
    Some(Measurement {
        x,
        y,
        r: polar_noise(x, y, n.range_std_m as f64, cross),
        class: ObjectClass::from_u8(d.class),
        sources: Track::SRC_RADAR,
    })
}

/// The camera measurement of a detection: its ground point mapped by `calib` (`None` without a
/// valid calibration or when the point does not map to a finite ground position).
pub fn camera_measurement(
    d: &CameraDetection,
    calib: &Calibration,
    cfg: &TrackConfig,
) -> Option<Measurement> {
    let (x, y) = calib.radar_from_image(d.ground_u, d.ground_v)?;
    let (x, y) = (x as f64, y as f64);
    if !(x.is_finite() && y.is_finite()) {
        return None;
    }
    let n = &cfg.camera;
    let err = if calib.reproj_error_m.is_finite() {
        calib.reproj_error_m.max(0.0)
    } else {
        0.0
    };
    let base = (n.min_std_m as f64).max(n.reproj_error_scale as f64 * err as f64);
    let range = (x * x + y * y).sqrt();
    Some(Measurement {
        x,
        y,
        r: polar_noise(x, y, base + n.range_std_per_m as f64 * range, base),
        class: ObjectClass::from_u8(d.class),
        sources: Track::SRC_CAMERA,
    })
}

/// Builds fused measurements; all buffers preallocated in [`Fuser::new`].
#[derive(Debug)]
pub struct Fuser {
    lsap: Lsap,
    cost: Vec<f32>,
    radar: Vec<Option<Measurement>>,
    camera: Vec<Option<Measurement>>,
    radar_pair: Vec<usize>,
    camera_taken: Vec<bool>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    scores: ScoreMatrix,
    /// Pairs matched in stage 1 / stage 2 in the last call.
    pub last_stage_pairs: [u32; 2],
}

impl Default for Fuser {
    fn default() -> Self {
        Self::new()
    }
}

const FORBIDDEN: f32 = 1.0e9;

impl Fuser {
    /// A fuser for full radar and camera detection lists.
    pub fn new() -> Self {
        let (nr, nc) = (MAX_RADAR_DETECTIONS, MAX_CAMERA_DETECTIONS);
        Self {
            lsap: Lsap::with_capacity(nr, nc),
            cost: vec![0.0; nr * nc],
            radar: vec![None; nr],
            camera: vec![None; nc],
            radar_pair: vec![UNASSIGNED; nr],
            camera_taken: vec![false; nc],
            rows: Vec::with_capacity(nr),
            cols: Vec::with_capacity(nc),
            scores: ScoreMatrix::new(),
            last_stage_pairs: [0; 2],
        }
    }

    /// Appends to `out` (cleared first) one measurement per matched pair, unmatched radar
    /// detection and placeable unmatched camera detection (radar-derived ones first, in input
    /// order). Without a valid calibration camera detections cannot be placed and the output is
    /// radar-only.
    pub fn fuse(
        &mut self,
        frame: &FrameView<'_>,
        calib: Option<&Calibration>,
        cfd: &mut dyn CommonFeatureDiscriminator,
        cfg: &TrackConfig,
        out: &mut Vec<Measurement>,
    ) {
        out.clear();
        let (radar, camera) = (frame.radar, frame.camera);
        let radar = &radar[..radar.len().min(MAX_RADAR_DETECTIONS)];
        let camera = match calib.filter(|c| c.is_valid()) {
            Some(_) => &camera[..camera.len().min(MAX_CAMERA_DETECTIONS)],
            None => &camera[..0],
        };
        let (nr, nc) = (radar.len(), camera.len());
        for (i, d) in radar.iter().enumerate() {
            self.radar[i] = radar_measurement(d, cfg);
            self.radar_pair[i] = UNASSIGNED;
        }
        for (j, d) in camera.iter().enumerate() {
            self.camera[j] = calib.and_then(|c| camera_measurement(d, c, cfg));
            self.camera_taken[j] = false;
        }
        self.last_stage_pairs = [0; 2];
        let gate = cfg.fusion_gate_m as f64;

        if nr > 0 && nc > 0 {
            // Stage 1: CFD score above the threshold, within the gate.
            let view = FrameView {
                radar,
                camera,
                ..*frame
            };
            cfd.score_frame(&view, &mut self.scores);
            let mut any = false;
            for i in 0..nr {
                for j in 0..nc {
                    let mut c = FORBIDDEN;
                    if let (Some(rm), Some(cm)) = (&self.radar[i], &self.camera[j])
                        && dist(rm, cm) <= gate
                    {
                        let s = self.scores.get(j, i);
                        if s.is_finite() && s > cfg.cfd_threshold {
                            c = 1.0 - s;
                            any = true;
                        }
                    }
                    self.cost[i * nc + j] = c;
                }
            }
            if any && let Ok(assign) = self.lsap.solve(nr, nc, &self.cost[..nr * nc]) {
                for (i, &j) in assign.iter().enumerate() {
                    if j != UNASSIGNED && self.cost[i * nc + j] < FORBIDDEN {
                        self.radar_pair[i] = j;
                        self.camera_taken[j] = true;
                        self.last_stage_pairs[0] += 1;
                    }
                }
            }
            // Stage 2: distance for the rest.
            self.rows.clear();
            self.cols.clear();
            self.rows.extend(
                (0..nr).filter(|&i| self.radar_pair[i] == UNASSIGNED && self.radar[i].is_some()),
            );
            self.cols
                .extend((0..nc).filter(|&j| !self.camera_taken[j] && self.camera[j].is_some()));
            let (r2, c2) = (self.rows.len(), self.cols.len());
            if r2 > 0 && c2 > 0 {
                let mut any = false;
                for (a, &i) in self.rows.iter().enumerate() {
                    for (b, &j) in self.cols.iter().enumerate() {
                        let mut c = FORBIDDEN;
                        if let (Some(rm), Some(cm)) = (&self.radar[i], &self.camera[j]) {
                            let d = dist(rm, cm);
                            if d <= gate && rm.class.compatible(cm.class) {
                                c = d as f32;
                                any = true;
                            }
                        }
                        self.cost[a * c2 + b] = c;
                    }
                }
                if any && let Ok(assign) = self.lsap.solve(r2, c2, &self.cost[..r2 * c2]) {
                    for (a, &b) in assign.iter().enumerate() {
                        if b != UNASSIGNED && self.cost[a * c2 + b] < FORBIDDEN {
                            let (i, j) = (self.rows[a], self.cols[b]);
                            self.radar_pair[i] = j;
                            self.camera_taken[j] = true;
                            self.last_stage_pairs[1] += 1;
                        }
                    }
                }
            }
        }

        // Emit.
        for i in 0..nr {
            let Some(mut m) = self.radar[i] else { continue };
            let j = self.radar_pair[i];
            if j != UNASSIGNED
                && let Some(cm) = &self.camera[j]
            {
                if cm.class != ObjectClass::Unknown {
                    m.class = cm.class;
                }
                m.sources |= Track::SRC_CAMERA;
            }
            if out.len() < MAX_MEASUREMENTS {
                out.push(m);
            }
        }
        for j in 0..nc {
            if self.camera_taken[j] {
                continue;
            }
            if let Some(m) = self.camera[j]
                && out.len() < MAX_MEASUREMENTS
            {
                out.push(m);
            }
        }
    }
}

fn dist(a: &Measurement, b: &Measurement) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity_calib() -> Calibration {
        Calibration {
            epoch: 1,
            upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.],
            ..Default::default()
        }
    }

    fn rdet(x: f32, y: f32) -> RadarDetection {
        RadarDetection {
            x_m: x,
            y_m: y,
            range_m: (x * x + y * y).sqrt(),
            ..RadarDetection::ZERO
        }
    }

    /// Camera detection whose ground point maps (identity calibration) to (x, y).
    fn cdet(class: ObjectClass, x: f32, y: f32) -> CameraDetection {
        CameraDetection::from_box(class, 0.9, [x - 0.5, y - 2.0, x + 0.5, y])
    }

    /// Scores by the feature's first element: pairs with equal tags score 1.
    struct TagCfd;
    impl CommonFeatureDiscriminator for TagCfd {
        fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32 {
            if r.feature[0] == c.feature[0] {
                1.0
            } else {
                0.0
            }
        }
        fn name(&self) -> &'static str {
            "tag"
        }
    }

    fn view<'a>(r: &'a [RadarDetection], c: &'a [CameraDetection]) -> FrameView<'a> {
        FrameView {
            t_radar_ns: 0,
            t_camera_ns: 0,
            radar: r,
            camera: c,
            image_width: 640,
            image_height: 480,
        }
    }

    #[test]
    fn stage_one_cfd_overrides_distance() {
        let cfg = TrackConfig::default();
        let mut f = Fuser::new();
        let mut out = Vec::with_capacity(MAX_MEASUREMENTS);
        // Radar A at (0, 10) tag 1, radar B at (1.5, 10) tag 2.
        // Camera person tag 2 at (0.2, 10) (nearest to A), camera car tag 1 at (1.4, 10).
        let mut ra = rdet(0.0, 10.0);
        ra.feature[0] = 1.0;
        let mut rb = rdet(1.5, 10.0);
        rb.feature[0] = 2.0;
        let mut cp = cdet(ObjectClass::Person, 0.2, 10.0);
        cp.feature[0] = 2.0;
        let mut cc = cdet(ObjectClass::Car, 1.4, 10.0);
        cc.feature[0] = 1.0;
        let calib = identity_calib();
        f.fuse(
            &view(&[ra, rb], &[cp, cc]),
            Some(&calib),
            &mut TagCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [2, 0]);
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].x, out[0].class), (0.0, ObjectClass::Car));
        assert_eq!((out[1].x, out[1].class), (1.5, ObjectClass::Person));
        // Without CFD stage 2 pairs by distance.
        f.fuse(
            &view(&[ra, rb], &[cp, cc]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [0, 2]);
        assert_eq!(out[0].class, ObjectClass::Person);
        assert_eq!(out[1].class, ObjectClass::Car);
        assert!(
            out.iter()
                .all(|m| m.sources == Track::SRC_RADAR | Track::SRC_CAMERA)
        );
    }

    #[test]
    fn unmatched_detections_keep_their_sensor() {
        let cfg = TrackConfig::default();
        let mut f = Fuser::new();
        let mut out = Vec::with_capacity(MAX_MEASUREMENTS);
        let calib = identity_calib();
        // Radar at (0, 10); camera at (10, 10) (beyond the gate).
        let r = rdet(0.0, 10.0);
        let c = cdet(ObjectClass::Car, 10.0, 10.0);
        f.fuse(&view(&[r], &[c]), Some(&calib), &mut NoCfd, &cfg, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(
            (out[0].class, out[0].sources),
            (ObjectClass::Unknown, Track::SRC_RADAR)
        );
        assert_eq!((out[1].x, out[1].y), (10.0, 10.0));
        assert_eq!(
            (out[1].class, out[1].sources),
            (ObjectClass::Car, Track::SRC_CAMERA)
        );
        // Camera noise is larger than radar noise along range at this distance.
        assert!(out[1].r[(1, 1)] > out[0].r[(1, 1)]);
        // No calibration: the camera detection cannot be placed.
        f.fuse(&view(&[r], &[c]), None, &mut NoCfd, &cfg, &mut out);
        assert_eq!(out.len(), 1);
        f.fuse(
            &view(&[r], &[c]),
            Some(&Calibration::default()),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn radar_cross_range_noise_grows_with_range() {
        let cfg = TrackConfig::default();
        let near = radar_measurement(&rdet(0.0, 5.0), &cfg).unwrap();
        let far = radar_measurement(&rdet(0.0, 20.0), &cfg).unwrap();
        assert!(far.r[(0, 0)] > 4.0 * near.r[(0, 0)]);
        assert!((far.r[(1, 1)] - near.r[(1, 1)]).abs() < 1e-9);
        assert!(radar_measurement(&rdet(f32::NAN, 5.0), &cfg).is_none());
    }
}
