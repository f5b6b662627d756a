//! Measurements from detections, and the paper's two-stage radar–camera fusion.
//!
//! - Radar detection → position `(x_m, y_m)`, covariance from [`crate::config::RadarNoise`]
//!   built in polar form (σ along range, `range·σθ` across) and rotated ([`polar_noise`]).
//! - Camera detection → ground point (bottom centre of the box) mapped with
//!   `Calibration::radar_from_image`, covariance from [`crate::config::CameraNoise`] and the
//!   calibration's `reproj_error_m`. Without a valid calibration a camera detection cannot be
//!   placed and yields no measurement.
//! - Fusion ([`Fuser::fuse`]): stage 1 matches radar–camera pairs whose CFD score exceeds
//!   `fusion.cfd_threshold`, whose distance is ≤ `fusion.gate_m` and whose classes are
//!   compatible (`gate.category_check`: a radar detection's class is RadarYOLO's, or unknown
//!   for CFAR, which is compatible with every class) (optimal assignment on `1 − score`;
//!   scores from `rcmot_assoc`'s [`CommonFeatureDiscriminator::score_frame`], by default its
//!   calibration-free `BuiltinCfd`);
//!   stage 2 matches the rest by optimal assignment on distance (≤ `fusion.gate_m`, classes
//!   compatible). A matched pair gives the radar position (the paper's; with
//!   `fusion.combine_positions`, off by default, the covariance-weighted mean of both: radar
//!   range, camera bearing) with the camera class (the radar's when the camera has none); an
//!   unmatched radar detection gives the radar position with the detector's class (unknown
//!   for CFAR), which the tracker's category check and class vote use; an unmatched camera
//!   detection gives its calibrated position with the camera class.
//!
//! ```
//! use rcmot_assoc::cfd::FrameView;
//! use rcmot_track::fusion::{Fuser, NoCfd};
//! use rcmot_track::{Measurement, TrackConfig};
//! use shm_types::{CameraDetection, Calibration, ObjectClass, RadarDetection};
//! let mut cfg = TrackConfig::default();
//! cfg.fusion.combine_positions = true;
//! // Identity "homography": image (u, v) = radar (x, y).
//! let calib = Calibration { epoch: 1, upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.], ..Default::default() };
//! let r = RadarDetection { x_m: 1.0, y_m: 10.0, range_m: 10.05, ..RadarDetection::ZERO };
//! let c = CameraDetection::from_box(ObjectClass::Person, 0.9, [0.5, 0.0, 1.5, 10.5]);
//! let mut fuser = Fuser::new(&cfg);
//! let mut out: Vec<Measurement> = Vec::with_capacity(128);
//! let frame = FrameView { t_radar_ns: 0, t_camera_ns: 0, radar: &[r], camera: &[c], image_width: 640, image_height: 480 };
//! fuser.fuse(&frame, Some(&calib), &mut NoCfd, &cfg, &mut out);
//! assert_eq!(out.len(), 1);
//! assert_eq!(out[0].class, ObjectClass::Person);
//! // Between the radar's x = 1 and the camera's (box bottom centre) x = 1, y = 10.5 pushed back.
//! assert!((out[0].x - 1.0).abs() < 0.1 && out[0].y > 10.0);
//! ```

use crate::TrackConfig;
use crate::gate::push_back;
use crate::kalman::polar_noise;
use crate::tracker::{MAX_MEASUREMENTS, Measurement};
use nalgebra::Vector2;
use rcmot_assoc::cfd::{CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_assoc::clutter::ClutterMap;
use rcmot_assoc::lsap::{Lsap, UNASSIGNED};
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
        extent_m: 0.0,
        vr_mps: if d.velocity_mps.is_finite() {
            d.velocity_mps as f64
        } else {
            f64::NAN
        },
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
    // The ground point is the object's nearest face; its centre lies further along the ray.
    let class = ObjectClass::from_u8(d.class);
    let p = push_back(
        Vector2::new(x, y),
        cfg.priors.camera_depth_m.of(class) as f64,
    );
    let (x, y) = (p.x, p.y);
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
        class,
        sources: Track::SRC_CAMERA,
        vr_mps: f64::NAN,
        extent_m: 0.0,
    })
}

/// Candidate pairs a [`RadarClusterer`] sorts: every pair of a full detection list.
const PAIR_CAPACITY: usize = MAX_RADAR_DETECTIONS * (MAX_RADAR_DETECTIONS - 1) / 2;

/// Union-find root of `i` (with path halving).
fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// A confirmed track predicted to the radar frame: the clusterer keeps detections of two
/// tracks that move differently apart (`cluster.track_split_mps`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackAnchor {
    /// Predicted position, m.
    pub x: f64,
    /// Predicted position, m.
    pub y: f64,
    /// Velocity, m/s.
    pub vx: f64,
    /// Velocity, m/s.
    pub vy: f64,
    /// How far from the anchor its group of detections may reach, m (infinite: no limit;
    /// `cluster.person_reach_m` for a walker).
    pub reach_m: f64,
    /// How far a detection of its group links to others, m (`cluster.car_link_m` for a car, 0
    /// otherwise; below `cluster.distance_m` it is `cluster.distance_m`).
    pub link_m: f64,
}

/// Groups radar detections into objects: single linkage on the ground-plane distance
/// (≤ `cluster.distance_m`) among detections whose radial velocities differ by at most
/// `cluster.dv_mps`. One [`Measurement`] per group at the mean position, with the mean
/// radial velocity and the radar noise of its range. Buffers preallocated; no allocation per
/// call.
#[derive(Debug, Clone)]
pub struct RadarClusterer {
    parent: Vec<usize>,
    root_cluster: Vec<usize>,
    /// Cluster index of each detection of the last call (`UNASSIGNED` for a detection without a
    /// finite position).
    pub cluster_of: Vec<usize>,
    sums: Vec<[f64; 9]>,
    /// Confirmed tracks predicted to the next frame ([`Fuser::track_anchors`]).
    pub anchors: Vec<TrackAnchor>,
    /// Anchor of each detection, then of each union-find root's group (`UNASSIGNED`: none).
    anchor_of: Vec<usize>,
    /// Bounding box (min x, max x, min y, max y) of each union-find root's group.
    bbox: Vec<[f64; 4]>,
    /// Candidate pairs `(distance, i, j)` of the last call, joined nearest first.
    pairs: Vec<(f32, u32, u32)>,
    /// One measurement per cluster, in order of their first detection.
    pub clusters: Vec<Measurement>,
    clutter: ClutterMap,
    is_clutter: Vec<bool>,
    /// Per detection of the last call: not clutter, finite, inside `cluster.max_azimuth_deg`.
    usable: Vec<bool>,
    /// Detections of the last call dropped as static clutter.
    pub clutter_dropped: usize,
}

impl RadarClusterer {
    /// A clusterer for full detection lists, with an empty clutter map.
    pub fn new(cfg: &TrackConfig) -> Self {
        let n = MAX_RADAR_DETECTIONS;
        Self {
            parent: vec![0; n],
            root_cluster: vec![UNASSIGNED; n],
            cluster_of: vec![UNASSIGNED; n],
            sums: vec![[0.0; 9]; n],
            anchors: Vec::with_capacity(shm_types::MAX_TRACKS),
            anchor_of: vec![UNASSIGNED; n],
            bbox: vec![[0.0; 4]; n],
            pairs: Vec::with_capacity(PAIR_CAPACITY),
            clusters: Vec::with_capacity(n),
            clutter: ClutterMap::new(cfg.clutter),
            is_clutter: vec![false; n],
            usable: vec![false; n],
            clutter_dropped: 0,
        }
    }

    /// Joins the groups of detections `i` and `j` unless the track anchors forbid it
    /// (`cluster.track_split_mps`, `cluster.person_reach_m`).
    fn join(&mut self, i: usize, j: usize, split: f64) {
        let (ri, rj) = (find(&mut self.parent, i), find(&mut self.parent, j));
        if ri == rj {
            return;
        }
        // Two groups held by tracks that move differently are two bodies.
        let (ai, aj) = (self.anchor_of[ri], self.anchor_of[rj]);
        if ai != UNASSIGNED && aj != UNASSIGNED && ai != aj {
            let (p, q) = (&self.anchors[ai], &self.anchors[aj]);
            if (p.vx - q.vx).hypot(p.vy - q.vy) > split {
                return;
            }
        }
        // A walker's group stays a walker's size (a car's near face with the walker's
        // Doppler is not part of it).
        let (a, b) = (self.bbox[ri], self.bbox[rj]);
        let joined = [
            a[0].min(b[0]),
            a[1].max(b[1]),
            a[2].min(b[2]),
            a[3].max(b[3]),
        ];
        let anchor = if ai != UNASSIGNED { ai } else { aj };
        if anchor != UNASSIGNED {
            let p = &self.anchors[anchor];
            let dx = (p.x - joined[0]).abs().max((p.x - joined[1]).abs());
            let dy = (p.y - joined[2]).abs().max((p.y - joined[3]).abs());
            if dx.hypot(dy) > p.reach_m {
                return;
            }
        }
        let (root, child) = (ri.min(rj), ri.max(rj));
        self.parent[child] = root;
        self.anchor_of[root] = anchor;
        self.bbox[root] = joined;
    }

    /// Drops static clutter from `dets` (at most [`MAX_RADAR_DETECTIONS`]; radar frame at
    /// `t_ns`, frames in time order) and clusters the rest into [`RadarClusterer::clusters`].
    pub fn cluster(&mut self, dets: &[RadarDetection], t_ns: u64, cfg: &TrackConfig) {
        let dets = &dets[..dets.len().min(MAX_RADAR_DETECTIONS)];
        self.clutter_dropped = 0;
        for (i, d) in dets.iter().enumerate() {
            self.is_clutter[i] = self.clutter.observe(t_ns, d.x_m, d.y_m, d.velocity_mps);
            self.clutter_dropped += usize::from(self.is_clutter[i]);
        }
        self.group(dets, cfg);
    }

    /// [`cluster`](Self::cluster) of the same `dets` that `other` just clustered, with
    /// `other`'s clutter verdicts (this clusterer's own map is neither read nor taught) and
    /// this clusterer's [`anchors`](Self::anchors): the radar tracker's second pass.
    pub fn cluster_like(&mut self, dets: &[RadarDetection], other: &Self, cfg: &TrackConfig) {
        let dets = &dets[..dets.len().min(MAX_RADAR_DETECTIONS)];
        let n = dets.len();
        self.is_clutter[..n].copy_from_slice(&other.is_clutter[..n]);
        self.clutter_dropped = other.clutter_dropped;
        self.group(dets, cfg);
    }

    /// The grouping of [`cluster`](Self::cluster), clutter already marked in `is_clutter`.
    fn group(&mut self, dets: &[RadarDetection], cfg: &TrackConfig) {
        let n = dets.len();
        self.clusters.clear();
        self.pairs.clear();
        let eps = cfg.cluster.distance_m as f64;
        let dv = cfg.cluster.dv_mps as f64;
        let vs = cfg.static_tracks.moving_min_radial_mps as f64;
        let split = cfg.cluster.track_split_mps as f64;
        let radius = cfg.cluster.track_radius_m as f64;
        for (i, d) in dets.iter().enumerate() {
            self.parent[i] = i;
            self.root_cluster[i] = UNASSIGNED;
            self.cluster_of[i] = UNASSIGNED;
            self.anchor_of[i] = UNASSIGNED;
            let (x, y) = (d.x_m as f64, d.y_m as f64);
            self.bbox[i] = [x, x, y, y];
            if split > 0.0 {
                // Near it, with a Doppler its motion allows: within
                // `cluster.track_doppler_mps` of the radial velocity it predicts there, loose
                // enough for a walker turning round (the opposite Doppler for a few frames),
                // tight enough that a car passing a walker keeps its own scatterers.
                // (Squared distances: this runs for every detection × track.)
                let mut best = f64::INFINITY;
                let vr = d.velocity_mps as f64;
                let range = x.hypot(y);
                let dop = cfg.cluster.track_doppler_mps as f64;
                for (k, a) in self.anchors.iter().enumerate() {
                    let (ex, ey) = (a.x - x, a.y - y);
                    let e = ex * ex + ey * ey;
                    // A car holds detections over half its link distance (its body), others
                    // within `cluster.track_radius_m`.
                    let r = radius.max(0.5 * a.link_m);
                    if e > best || e > r * r {
                        continue;
                    }
                    let fits = dop <= 0.0
                        || !(vr.is_finite() && range > 1e-6)
                        || (vr - (a.vx * x + a.vy * y) / range).abs() <= dop;
                    if fits {
                        best = e;
                        self.anchor_of[i] = k;
                    }
                }
            }
        }
        let max_az = (cfg.cluster.max_azimuth_deg as f64).to_radians();
        // Once per detection: the pair loop below asks n² times.
        for (i, d) in dets.iter().enumerate() {
            self.usable[i] = !self.is_clutter[i]
                && d.x_m.is_finite()
                && d.y_m.is_finite()
                && (d.x_m as f64).atan2(d.y_m as f64).abs() <= max_az;
        }
        let usable = std::mem::take(&mut self.usable);
        // A car's detection links farther (`cluster.car_link_m`): its body is longer than
        // `cluster.distance_m`.
        let link_of = |anchors: &[TrackAnchor], k: usize| {
            if k == UNASSIGNED {
                eps
            } else {
                anchors[k].link_m.max(eps)
            }
        };
        if eps > 0.0 {
            for i in 0..n {
                if !usable[i] {
                    continue;
                }
                let link_i = link_of(&self.anchors, self.anchor_of[i]);
                for j in (i + 1)..n {
                    let (a, b) = (&dets[i], &dets[j]);
                    let (dx, dy) = ((a.x_m - b.x_m) as f64, (a.y_m - b.y_m) as f64);
                    let link = link_i.max(link_of(&self.anchors, self.anchor_of[j]));
                    if !usable[j] || dx * dx + dy * dy > link * link {
                        continue;
                    }
                    let d = dx.hypot(dy);
                    // One rigid body: similar Doppler, and never a moving scatterer with a
                    // static one (a person passing a pole is not one object).
                    // A body moving across the line of sight shows a Doppler that changes
                    // along its length (each scatterer sees the velocity on its own line of
                    // sight): allow `cluster.cross_mps` × the sine of the angle between
                    // the two lines of sight on top of `dv`.
                    let (va, vb) = (a.velocity_mps as f64, b.velocity_mps as f64);
                    let (ra, rb) = (
                        (a.x_m as f64).hypot(a.y_m as f64),
                        (b.x_m as f64).hypot(b.y_m as f64),
                    );
                    let sin_ab = if ra > 1e-6 && rb > 1e-6 {
                        ((a.x_m as f64 * b.y_m as f64 - a.y_m as f64 * b.x_m as f64) / (ra * rb))
                            .abs()
                    } else {
                        0.0
                    };
                    let dv_ab = dv + cfg.cluster.cross_mps as f64 * sin_ab;
                    let vel_ok = !(va.is_finite() && vb.is_finite())
                        || ((va - vb).abs() <= dv_ab && (va.abs() > vs) == (vb.abs() > vs));
                    // Detections a detector labelled with different classes (RadarYOLO) are
                    // different objects; CFAR's are all unknown and merge on distance alone.
                    let class_ok =
                        ObjectClass::from_u8(a.class).compatible(ObjectClass::from_u8(b.class));
                    if d <= link && vel_ok && class_ok {
                        // Room for every pair of a full list: never allocates.
                        self.pairs.push((d as f32, i as u32, j as u32));
                    }
                }
            }
        }
        // Nearest pairs first (Kruskal's order: without anchors the groups are the same in
        // any order; with them a detection between two bodies joins the nearer one).
        let mut pairs = std::mem::take(&mut self.pairs);
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
        for &(_, i, j) in &pairs {
            self.join(i as usize, j as usize, split);
        }
        self.pairs = pairs;
        for (i, d) in dets.iter().enumerate() {
            if !usable[i] {
                continue;
            }
            let root = find(&mut self.parent, i);
            let k = if self.root_cluster[root] == UNASSIGNED {
                // The first detection's measurement; the mean replaces it below for groups.
                let Some(m) = radar_measurement(d, cfg) else {
                    continue;
                };
                let k = self.clusters.len();
                self.root_cluster[root] = k;
                self.sums[k] = [
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    f64::MAX,
                    f64::MIN,
                    f64::MAX,
                    f64::MIN,
                ];
                self.clusters.push(m);
                k
            } else {
                self.root_cluster[root]
            };
            self.cluster_of[i] = k;
            let s = &mut self.sums[k];
            s[0] += d.x_m as f64;
            s[1] += d.y_m as f64;
            if d.velocity_mps.is_finite() {
                s[2] += d.velocity_mps as f64;
                s[3] += 1.0;
            }
            s[4] += 1.0;
            s[5] = s[5].min(d.x_m as f64);
            s[6] = s[6].max(d.x_m as f64);
            s[7] = s[7].min(d.y_m as f64);
            s[8] = s[8].max(d.y_m as f64);
        }
        self.usable = usable;
        for (k, m) in self.clusters.iter_mut().enumerate() {
            let s = self.sums[k];
            if s[4] < 2.0 {
                continue;
            }
            let (x, y) = (s[0] / s[4], s[1] / s[4]);
            let range = (x * x + y * y).sqrt();
            let nz = &cfg.radar;
            let cross = (range * nz.azimuth_std_rad as f64).max(nz.min_cross_std_m as f64);
            m.x = x;
            m.y = y;
            m.r = polar_noise(x, y, nz.range_std_m as f64, cross);
            m.vr_mps = if s[3] > 0.0 { s[2] / s[3] } else { f64::NAN };
            m.extent_m = (s[6] - s[5]).hypot(s[8] - s[7]);
        }
    }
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
    cluster_scores: Vec<f32>,
    clusterer: RadarClusterer,
    /// Pairs matched in stage 1 / stage 2 in the last call.
    pub last_stage_pairs: [u32; 2],
}

const FORBIDDEN: f32 = 1.0e9;

impl Fuser {
    /// A fuser for full radar and camera detection lists (`cfg` sizes its clutter map).
    pub fn new(cfg: &TrackConfig) -> Self {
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
            cluster_scores: vec![0.0; nr * nc],
            clusterer: RadarClusterer::new(cfg),
            last_stage_pairs: [0; 2],
        }
    }

    /// The confirmed tracks predicted to the next [`fuse`](Self::fuse) call's radar frame
    /// (`cluster.track_split_mps`; the caller fills it, at most `shm_types::MAX_TRACKS`
    /// without allocating, e.g. with [`crate::Tracker::anchors`]).
    pub fn track_anchors(&mut self) -> &mut Vec<TrackAnchor> {
        &mut self.clusterer.anchors
    }

    /// The clusterer behind [`radar_objects`](Self::radar_objects) (for
    /// [`RadarClusterer::cluster_like`]).
    pub fn clusterer(&self) -> &RadarClusterer {
        &self.clusterer
    }

    /// The radar objects (clusters of detections, clutter removed) of the last
    /// [`fuse`](Self::fuse) call: the radar tracker's measurements.
    pub fn radar_objects(&self) -> &[Measurement] {
        &self.clusterer.clusters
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
        // Radar objects: clusters of detections (one per detection when clustering is off).
        self.clusterer.cluster(radar, frame.t_radar_ns, cfg);
        let (nr, nc) = (self.clusterer.clusters.len(), camera.len());
        for (k, m) in self.clusterer.clusters.iter().enumerate() {
            self.radar[k] = Some(*m);
            self.radar_pair[k] = UNASSIGNED;
        }
        for (j, d) in camera.iter().enumerate() {
            self.camera[j] = calib.and_then(|c| camera_measurement(d, c, cfg));
            self.camera_taken[j] = false;
        }
        self.last_stage_pairs = [0; 2];
        let gate = cfg.fusion.gate_m as f64;

        if nr > 0 && nc > 0 {
            // Stage 1: CFD score above the threshold, within the gate.
            let view = FrameView {
                radar,
                camera,
                ..*frame
            };
            cfd.score_frame(&view, &mut self.scores);
            // A radar object scores its best detection.
            let cs = &mut self.cluster_scores[..nr * nc];
            cs.fill(f32::NEG_INFINITY);
            for (i, &k) in self.clusterer.cluster_of[..radar.len()].iter().enumerate() {
                if k == UNASSIGNED {
                    continue;
                }
                for j in 0..nc {
                    let s = self.scores.get(j, i);
                    if s.is_finite() && s > cs[k * nc + j] {
                        cs[k * nc + j] = s;
                    }
                }
            }
            let mut any = false;
            for i in 0..nr {
                for j in 0..nc {
                    let mut c = FORBIDDEN;
                    if let (Some(rm), Some(cm)) = (&self.radar[i], &self.camera[j])
                        && dist(rm, cm) <= gate
                        && (!cfg.gate.category_check || rm.class.compatible(cm.class))
                    {
                        let s = self.cluster_scores[i * nc + j];
                        if s.is_finite() && s > cfg.fusion.cfd_threshold {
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
                            if d <= gate
                                && (!cfg.gate.category_check || rm.class.compatible(cm.class))
                            {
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
                if cfg.fusion.combine_positions {
                    combine(&mut m, cm);
                }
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

/// The radar measurement `m` becomes the covariance-weighted mean of itself and its camera
/// partner `c` (information form, `R = (R_r⁻¹ + R_c⁻¹)⁻¹`): the radar's range with the
/// camera's bearing, which at 20 m is several times sharper than the radar's azimuth. Left
/// alone when either covariance is singular.
fn combine(m: &mut Measurement, c: &Measurement) {
    let (Some(ri), Some(ci)) = (m.r.try_inverse(), c.r.try_inverse()) else {
        return;
    };
    let Some(r) = (ri + ci).try_inverse() else {
        return;
    };
    let z = r * (ri * m.z() + ci * c.z());
    if z.x.is_finite() && z.y.is_finite() {
        m.x = z.x;
        m.y = z.y;
        m.r = r;
    }
}

fn dist(a: &Measurement, b: &Measurement) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A matched pair takes the radar's range and the camera's bearing: at 20 m straight
    /// ahead the radar is sharp along y (range) and the camera along x (across).
    #[test]
    fn a_matched_pair_combines_radar_range_and_camera_bearing() {
        let polar = |x: f64, y: f64, along: f64, across: f64| Measurement {
            r: polar_noise(x, y, along, across),
            ..Measurement::isotropic(x, y, 1.0, ObjectClass::Unknown, Track::SRC_RADAR)
        };
        // Truth (0, 20): the radar is 1 m off across (its azimuth), the camera 2 m off in range.
        let mut m = polar(1.0, 20.0, 0.15, 0.9);
        let c = polar(0.0, 22.0, 1.2, 0.3);
        combine(&mut m, &c);
        assert!(m.x.abs() < 0.15, "bearing from the camera: {}", m.x);
        assert!((m.y - 20.0).abs() < 0.1, "range from the radar: {}", m.y);
        assert!(m.r[(0, 0)] < 0.3f64.powi(2) && m.r[(1, 1)] < 0.16f64.powi(2));
    }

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

    /// [`rdet`] with a radial velocity.
    fn det(x: f32, y: f32, v: f32) -> RadarDetection {
        RadarDetection {
            velocity_mps: v,
            ..rdet(x, y)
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

    /// RadarYOLO's class takes part in fusion: a radar person pairs with the camera person even
    /// when a camera car is nearer and the CFD scores both; a radar-only detection keeps its
    /// class; two nearby radar detections of different classes stay two objects. CFAR's unknown
    /// class pairs with anything (the category check lets it through).
    #[test]
    fn the_learned_radar_class_gates_pairs_and_clusters() {
        let mut cfg = TrackConfig::default();
        cfg.fusion.combine_positions = false;
        let mut f = Fuser::new(&cfg);
        let mut out = Vec::with_capacity(MAX_MEASUREMENTS);
        let calib = identity_calib();
        let mut r = rdet(0.0, 10.0);
        r.class = ObjectClass::Person as u8;
        let car = cdet(ObjectClass::Car, 0.1, 10.0);
        let person = cdet(ObjectClass::Person, 0.8, 10.0);
        // Every pair scores 1 (equal tags): only the class tells them apart.
        f.fuse(
            &view(&[r], &[car, person]),
            Some(&calib),
            &mut TagCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [1, 0]);
        let fused = out
            .iter()
            .find(|m| m.sources == Track::SRC_RADAR | Track::SRC_CAMERA)
            .unwrap();
        assert_eq!((fused.x, fused.class), (0.0, ObjectClass::Person));
        // Without the category check the nearer car wins (stage 1 by score, ties by order).
        let mut open = cfg;
        open.gate.category_check = false;
        f.fuse(
            &view(&[r], &[car]),
            Some(&calib),
            &mut NoCfd,
            &open,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [0, 1]);
        f.fuse(
            &view(&[r], &[car]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [0, 0]);
        let radar_only = out.iter().find(|m| m.sources == Track::SRC_RADAR).unwrap();
        assert_eq!(radar_only.class, ObjectClass::Person);
        // A CFAR detection (unknown class) pairs with the car.
        f.fuse(
            &view(&[rdet(0.0, 10.0)], &[car]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(f.last_stage_pairs, [0, 1]);
        // Two detections 0.5 m apart, same Doppler: one body when unlabelled, two when
        // RadarYOLO calls one a person and the other a car.
        let a = rdet(0.0, 10.0);
        let b = rdet(0.5, 10.0);
        f.fuse(
            &view(&[a, b], &[]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(out.len(), 1);
        let (mut pa, mut cb) = (a, b);
        pa.class = ObjectClass::Person as u8;
        cb.class = ObjectClass::Car as u8;
        f.fuse(
            &view(&[pa, cb], &[]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut out,
        );
        assert_eq!(out.len(), 2);
        assert_eq!(
            (out[0].class, out[1].class),
            (ObjectClass::Person, ObjectClass::Car)
        );
    }

    #[test]
    fn stage_one_cfd_overrides_distance() {
        // Two detections 1.5 m apart: not one object for this test.
        let mut cfg = TrackConfig::default();
        cfg.cluster.distance_m = 0.0;
        // Pairs at the radar's position (the paper's), so the pairing shows in x.
        cfg.fusion.combine_positions = false;
        let mut f = Fuser::new(&cfg);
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
        let mut f = Fuser::new(&cfg);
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
        // The car's ground point is its near face: its centre lies `car_m` further away.
        let k = (200f64.sqrt() + cfg.priors.camera_depth_m.car_m as f64) / 200f64.sqrt();
        assert!((out[1].x - 10.0 * k).abs() < 1e-4 && (out[1].y - 10.0 * k).abs() < 1e-4);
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
    fn scatterers_of_one_body_are_one_measurement() {
        let cfg = TrackConfig::default();
        let mut c = RadarClusterer::new(&cfg);
        // A car's three scatterers (same Doppler, chained within 2 m), a person next to it with
        // another Doppler, a pole (static) next to the person, and a NaN detection.
        let dets = [
            det(0.0, 15.0, 2.9),
            det(0.3, 16.8, 3.0),
            det(0.1, 18.5, 2.8),
            det(1.5, 15.0, 1.0),
            det(2.0, 14.5, 0.0),
            det(f32::NAN, 3.0, 0.0),
        ];
        c.cluster(&dets, 1, &cfg);
        assert_eq!(c.clusters.len(), 3);
        assert_eq!(&c.cluster_of[..6], &[0, 0, 0, 1, 2, UNASSIGNED]);
        let car = c.clusters[0];
        assert!((car.x - 0.4 / 3.0).abs() < 1e-6 && (car.y - 50.3 / 3.0).abs() < 1e-5);
        assert!((car.vr_mps - 2.9).abs() < 1e-6);
        assert!(car.extent_m > 3.4 && car.extent_m < 3.6, "{}", car.extent_m);
        assert_eq!(c.clusters[1].extent_m, 0.0);
        // Off: one measurement per usable detection.
        let mut off = cfg;
        off.cluster.distance_m = 0.0;
        c.cluster(&dets, 2, &off);
        assert_eq!(c.clusters.len(), 5);
        // Outside the field of view (±60°): dropped.
        c.cluster(&[det(10.0, 2.0, 1.0)], 3, &cfg);
        assert!(c.clusters.is_empty());
    }

    /// The camera-failure scene at the walker's turn (session 15): a walker at (0.4, 14.3)
    /// walking away at 1 m/s, 3.2 m from a car's near face whose scatterers show the same
    /// Doppler. Without tracks single linkage makes one body of them; the walker's track and
    /// the car's track (moving differently) keep them two, and a walker's group never grows
    /// past `cluster.person_reach_m` even when the car is not tracked.
    #[test]
    fn tracks_that_move_differently_keep_their_detections_apart() {
        let cfg = TrackConfig::default();
        let dets = [
            det(0.4, 14.3, -1.0),
            det(-2.3, 16.1, -1.06),
            det(-3.3, 14.9, -1.3),
            det(-4.8, 15.2, -1.6),
        ];
        let anchor = |x: f64, y: f64, vx: f64, vy: f64, reach_m: f64| TrackAnchor {
            x,
            y,
            vx,
            vy,
            reach_m,
            link_m: 0.0,
        };
        let walker = anchor(0.4, 14.35, 0.0, -1.0, f64::INFINITY);
        let car = anchor(-3.3, 15.0, 3.5, 0.0, f64::INFINITY);
        let mut c = RadarClusterer::new(&cfg);
        c.cluster(&dets, 1, &cfg);
        assert_eq!(c.clusters.len(), 1, "no tracks: one chained body");

        c.anchors.extend([walker, car]);
        c.cluster(&dets, 2, &cfg);
        assert_eq!(c.clusters.len(), 2);
        assert_eq!(&c.cluster_of[..4], &[0, 1, 1, 1]);
        assert!((c.clusters[0].x - 0.4).abs() < 1e-6 && (c.clusters[0].y - 14.3).abs() < 1e-5);

        // Two tracks moving alike (one car's two tracks) do not split its body.
        c.anchors.clear();
        c.anchors
            .extend([anchor(-2.3, 16.0, 3.5, 0.0, f64::INFINITY), car]);
        c.cluster(&dets, 3, &cfg);
        assert_eq!(
            c.clusters.len(),
            1,
            "the car is one body (the untracked walker chains in)"
        );

        // The walker's track alone (a person, reach 1.5 m): the car cannot absorb it.
        c.anchors.clear();
        c.anchors.push(TrackAnchor {
            reach_m: cfg.cluster.person_reach_m as f64,
            ..walker
        });
        c.cluster(&dets, 4, &cfg);
        assert_eq!(c.clusters.len(), 2);
        assert_eq!(c.cluster_of[0], 0);

        // A car passing the walker at 8.5 m/s: its scatterer 0.3 m from the walker's track
        // is not the walker's (`cluster.track_doppler_mps`), and the car stays one body.
        let passing = [
            det(0.1, 14.3, -8.5),
            det(-1.5, 14.4, -8.4),
            det(-3.0, 14.5, -8.3),
            det(0.4, 14.4, -1.0),
        ];
        c.cluster(&passing, 5, &cfg);
        assert_eq!(&c.cluster_of[..4], &[0, 0, 0, 1]);

        // Off (`cluster.track_split_mps` = 0): anchors are ignored.
        let mut off = cfg;
        off.cluster.track_split_mps = 0.0;
        c.cluster(&dets, 6, &off);
        assert_eq!(c.clusters.len(), 1);
    }

    /// Camera-failure 3 with `[tdm] refine` (session 16): a car turning a corner shows its
    /// rear and its front 3.8 m apart, farther than `cluster.distance_m`. Without its track
    /// they are two bodies (the track followed the rear and lost the car); a car's track
    /// holds detections within half of `cluster.car_link_m` and links them that far.
    #[test]
    fn a_cars_track_keeps_its_turning_body_whole() {
        let cfg = TrackConfig::default();
        let dets = [
            det(-5.2, 15.1, -3.0),
            det(-4.8, 15.8, -3.0),
            det(-8.4, 17.3, -3.2),
        ];
        let car = TrackAnchor {
            x: -7.45,
            y: 15.4,
            vx: 0.5,
            vy: -3.6,
            reach_m: cfg.cluster.car_link_m as f64,
            link_m: cfg.cluster.car_link_m as f64,
        };
        let mut c = RadarClusterer::new(&cfg);
        c.cluster(&dets, 1, &cfg);
        assert_eq!(c.clusters.len(), 2, "no track: rear and front apart");
        c.anchors.push(car);
        c.cluster(&dets, 2, &cfg);
        assert_eq!(c.clusters.len(), 1, "the car's track: one body");
        let m = &c.clusters[0];
        assert!((m.x - (-6.1)).abs() < 0.05 && (m.y - 16.07).abs() < 0.05);

        // Not for a walker, and not past the car's reach.
        c.anchors[0] = TrackAnchor {
            reach_m: cfg.cluster.person_reach_m as f64,
            link_m: 0.0,
            ..car
        };
        c.cluster(&dets, 3, &cfg);
        assert_eq!(c.clusters.len(), 2);
        c.anchors[0] = car;
        // A second body chained to the front (3.2 m): the car's group would reach 5.8 m.
        let chain = [
            det(-8.4, 17.3, -3.2),
            det(-4.5, 16.0, -3.0),
            det(-2.0, 14.0, -3.0),
        ];
        c.cluster(&chain, 4, &cfg);
        assert_eq!(&c.cluster_of[..3], &[0, 1, 1]);
        // Off (`cluster.car_link_m` = 0).
        let mut off = cfg;
        off.cluster.car_link_m = 0.0;
        c.anchors[0] = TrackAnchor {
            link_m: 0.0,
            reach_m: f64::INFINITY,
            ..car
        };
        c.cluster(&dets, 5, &off);
        assert_eq!(c.clusters.len(), 2);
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
