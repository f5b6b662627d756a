//! Common Feature Discriminators (CFD): which radar detection and which camera detection are the
//! same object — decided without the calibration that is being built.
//!
//! Two implementations of [`CommonFeatureDiscriminator`]:
//!
//! * [`BuiltinCfd`] — documented, calibration-free physical cues (see its docs): rank-order
//!   consistency of image rows ↔ radar depth and image columns ↔ azimuth across the objects of a
//!   frame, motion consistency of short tracklets (relative box-height rate ↔ −range-rate / range;
//!   lateral image motion ↔ azimuth rate), and class plausibility of the radar return's extent.
//! * `rcmot_assoc::onnx_cfd::OnnxCfd` (feature `onnx`; re-exported as
//!   `rcmot_calibrate::onnx_cfd`) — the paper's learned head (concat of the 128-d radar and
//!   image embeddings → MLP → sigmoid) as an ONNX model; the shipped one is
//!   `models/cfd_head.onnx` (models/cfd.md), selected by [`CfdKind::Onnx`].
//!
//! Matching ([`match_unique`]) keeps a pair only when its score reaches the threshold (default 0.8)
//! and no other candidate in its row or column does (one-to-one; ambiguous pairs are skipped).
//!
//! ```
//! use rcmot_assoc::cfd::{BuiltinCfd, CommonFeatureDiscriminator, FrameView, ScoreMatrix, match_unique};
//! use shm_types::{CameraDetection, ObjectClass, RadarDetection};
//! let r = RadarDetection { range_m: 10.0, x_m: 0.0, y_m: 10.0, snr_db: 20.0, ..RadarDetection::ZERO };
//! let c = CameraDetection::from_box(ObjectClass::Person, 0.9, [300.0, 200.0, 330.0, 300.0]);
//! let mut cfd = BuiltinCfd::default();
//! let mut scores = ScoreMatrix::new();
//! let frame = FrameView { t_radar_ns: 0, t_camera_ns: 0, radar: &[r], camera: &[c], image_width: 640, image_height: 480 };
//! cfd.score_frame(&frame, &mut scores);
//! let mut pairs = Vec::new();
//! match_unique(&scores, 0.8, &mut pairs);
//! assert_eq!(pairs.len(), 1); // a single object in view pairs up
//! ```

use crate::clutter::{ClutterConfig, ClutterMap};
use shm_types::{
    CameraDetection, MAX_CAMERA_DETECTIONS, MAX_RADAR_DETECTIONS, ObjectClass, RadarDetection,
};

/// Which discriminator a process runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CfdKind {
    /// [`BuiltinCfd`]: calibration-free physical cues (the default).
    #[default]
    Builtin,
    /// The learned head (`rcmot_assoc::onnx_cfd::OnnxCfd`) on the detectors' embeddings.
    Onnx,
}

impl std::str::FromStr for CfdKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "builtin" => Ok(Self::Builtin),
            "onnx" => Ok(Self::Onnx),
            other => Err(format!("unknown CFD `{other}`: expected builtin or onnx")),
        }
    }
}

/// One time-aligned radar frame and camera frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    /// Capture time of the radar frame (monotonic ns).
    pub t_radar_ns: u64,
    /// Capture time of the camera frame (monotonic ns).
    pub t_camera_ns: u64,
    /// The radar detections.
    pub radar: &'a [RadarDetection],
    /// The camera detections.
    pub camera: &'a [CameraDetection],
    /// Image width (px).
    pub image_width: u32,
    /// Image height (px).
    pub image_height: u32,
}

/// Scores of every (camera i, radar j) pair of one frame, in [0, 1]. Fixed capacity 64 × 64.
#[derive(Debug, Clone)]
pub struct ScoreMatrix {
    /// Number of camera detections (rows).
    pub n_camera: usize,
    /// Number of radar detections (columns).
    pub n_radar: usize,
    data: Box<[f32]>,
    /// Optional refined radar point per radar column: (x m, y m, range m, azimuth rad).
    points: Box<[Option<[f32; 4]>]>,
}

impl Default for ScoreMatrix {
    fn default() -> Self {
        Self::new()
    }
}

impl ScoreMatrix {
    /// An empty 0 × 0 matrix with room for 64 × 64.
    pub fn new() -> Self {
        Self {
            n_camera: 0,
            n_radar: 0,
            data: vec![0.0; MAX_CAMERA_DETECTIONS * MAX_RADAR_DETECTIONS].into_boxed_slice(),
            points: vec![None; MAX_RADAR_DETECTIONS].into_boxed_slice(),
        }
    }

    /// Resets to `n_camera × n_radar` zeros (sizes clamped to the capacity).
    pub fn reset(&mut self, n_camera: usize, n_radar: usize) {
        self.n_camera = n_camera.min(MAX_CAMERA_DETECTIONS);
        self.n_radar = n_radar.min(MAX_RADAR_DETECTIONS);
        self.data.fill(0.0);
        self.points.fill(None);
    }

    /// Sets the refined radar-plane point of radar column `j` (e.g. the centroid of a fragmented
    /// object): (x m, y m, range m, azimuth rad). Pairs then use it instead of the detection's.
    pub fn set_radar_point(&mut self, j: usize, p: [f32; 4]) {
        if let Some(slot) = self.points.get_mut(j) {
            *slot = Some(p);
        }
    }

    /// The refined radar point of column `j`, if the discriminator set one.
    pub fn radar_point(&self, j: usize) -> Option<[f32; 4]> {
        self.points.get(j).copied().flatten()
    }

    /// Score of camera `i` with radar `j` (0 outside the matrix).
    pub fn get(&self, i: usize, j: usize) -> f32 {
        if i < self.n_camera && j < self.n_radar {
            self.data
                .get(i * MAX_RADAR_DETECTIONS + j)
                .copied()
                .unwrap_or(0.0)
        } else {
            0.0
        }
    }

    /// Sets the score of camera `i` with radar `j` (ignored outside the matrix; NaN → 0).
    pub fn set(&mut self, i: usize, j: usize, s: f32) {
        if i < self.n_camera
            && j < self.n_radar
            && let Some(x) = self.data.get_mut(i * MAX_RADAR_DETECTIONS + j)
        {
            *x = if s.is_finite() {
                s.clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
    }
}

/// Scores whether a radar detection and a camera detection are the same object.
pub trait CommonFeatureDiscriminator {
    /// Score of one pair in [0, 1] from what the two detections carry alone.
    fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32;

    /// Scores all pairs of a time-aligned frame into `out` (resized to camera × radar). The
    /// default scores each pair independently with [`CommonFeatureDiscriminator::score`];
    /// frame-aware implementations use the other objects and the recent past as well.
    fn score_frame(&mut self, frame: &FrameView<'_>, out: &mut ScoreMatrix) {
        out.reset(frame.camera.len(), frame.radar.len());
        for (i, c) in frame.camera.iter().enumerate().take(out.n_camera) {
            for (j, r) in frame.radar.iter().enumerate().take(out.n_radar) {
                let s = self.score(r, c);
                out.set(i, j, s);
            }
        }
    }

    /// Short name for logs and reports.
    fn name(&self) -> &'static str;
}

/// A matched pair: camera index, radar index, score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Index into the camera detections.
    pub camera: usize,
    /// Index into the radar detections.
    pub radar: usize,
    /// CFD score.
    pub score: f32,
}

/// One-to-one matching: keeps `(i, j)` when `s(i, j) ≥ threshold` and no other entry of row `i`
/// or column `j` reaches the threshold (ambiguous candidates are skipped, never guessed).
pub fn match_unique(scores: &ScoreMatrix, threshold: f32, out: &mut Vec<Match>) {
    out.clear();
    for i in 0..scores.n_camera {
        let mut hit = None;
        let mut n_hits = 0;
        for j in 0..scores.n_radar {
            if scores.get(i, j) >= threshold {
                n_hits += 1;
                hit = Some(j);
            }
        }
        let (1, Some(j)) = (n_hits, hit) else {
            continue;
        };
        let col_hits = (0..scores.n_camera)
            .filter(|&k| scores.get(k, j) >= threshold)
            .count();
        if col_hits == 1 {
            out.push(Match {
                camera: i,
                radar: j,
                score: scores.get(i, j),
            });
        }
    }
}

/// Settings of [`BuiltinCfd`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BuiltinCfdConfig {
    /// Frames with more camera (or radar) detections than this are skipped (too ambiguous and
    /// the assignment enumeration grows factorially).
    pub max_objects: usize,
    /// Image-row margin (px) below which two camera ground points count as the same row.
    pub order_margin_v_px: f32,
    /// Radar depth margin (m) below which two radar detections count as equally far.
    pub order_margin_y_m: f32,
    /// Image-column margin (px) for the lateral order.
    pub order_margin_u_px: f32,
    /// Margin on `tan(azimuth)` for the lateral order.
    pub order_margin_tan: f32,
    /// Pairs whose single-pair compatibility (class × motion) is below this are excluded.
    pub min_compat: f32,
    /// Tracklet association gate for radar detections (m).
    pub radar_gate_m: f32,
    /// Tracklet association gate for camera ground points, as a fraction of the box height
    /// (plus 8 px).
    pub camera_gate_box: f32,
    /// History used for the motion rates (s).
    pub motion_window_s: f32,
    /// Minimum number of samples in the window before motion cues are used.
    pub motion_min_samples: usize,
    /// Absolute tolerance of the relative-rate comparison (1/s).
    pub motion_sigma_abs: f32,
    /// Relative tolerance of the relative-rate comparison.
    pub motion_sigma_rel: f32,
    /// Use the lateral (du/dt ↔ dθ/dt) sign cue.
    pub lateral_motion: bool,
    /// Radar detections below this SNR (dB) are ignored (sidelobes, multipath ghosts).
    pub min_snr_db: f32,
    /// Radial speed (m/s) below which a radar detection counts as static (for fragment merging;
    /// the clutter map takes detections up to this speed as static).
    pub static_speed_mps: f32,
    /// Static clutter map ([`crate::clutter::ClutterMap`], 0.5 m cells): time constant of the
    /// presence (s).
    pub clutter_time_s: f32,
    /// Static clutter map: presence in 3×3 cells, as a fraction of `clutter_time_s`, above which
    /// a static detection is clutter (the map's `min_presence_s` = this × `clutter_time_s`;
    /// 0 disables the map).
    pub clutter_occupancy: f32,
    /// Moving radar detections with similar Doppler closer than this (m) are fragments of one
    /// object and are merged (SNR-weighted centroid).
    pub merge_moving_m: f32,
    /// Static radar detections closer than this (m) are merged.
    pub merge_static_m: f32,
    /// Camera boxes closer than this to the image border (px) are truncated and not used.
    pub border_px: f32,
    /// Camera detections below this confidence are not used.
    pub min_confidence: f32,
}

impl BuiltinCfdConfig {
    /// The clutter-map settings these fields describe.
    pub fn clutter(&self) -> ClutterConfig {
        ClutterConfig {
            cell_m: 0.5,
            max_radial_mps: self.static_speed_mps,
            memory_s: self.clutter_time_s,
            min_presence_s: self.clutter_occupancy.max(0.0) * self.clutter_time_s.max(0.0),
        }
    }
}

impl Default for BuiltinCfdConfig {
    fn default() -> Self {
        Self {
            max_objects: 7,
            order_margin_v_px: 3.0,
            order_margin_y_m: 1.0,
            order_margin_u_px: 5.0,
            order_margin_tan: 0.06,
            min_compat: 0.3,
            radar_gate_m: 1.5,
            camera_gate_box: 0.5,
            motion_window_s: 1.0,
            motion_min_samples: 10,
            motion_sigma_abs: 0.05,
            motion_sigma_rel: 0.25,
            lateral_motion: true,
            min_snr_db: 8.0,
            static_speed_mps: 0.3,
            clutter_time_s: 3.0,
            clutter_occupancy: 0.6,
            merge_moving_m: 3.0,
            merge_static_m: 1.0,
            border_px: 3.0,
            min_confidence: 0.3,
        }
    }
}

const HIST: usize = 48;
const MAX_TRACKLETS: usize = 64;
const MAX_FRAME: usize = 8;

/// A short-lived per-sensor track: a ring of (t, a, b) samples.
#[derive(Debug, Clone, Copy)]
struct Tracklet {
    alive: bool,
    /// Last position used for association (radar: x, y m; camera: ground u, v px).
    pos: [f32; 2],
    /// Camera: box height of the last sample (px) for the gate.
    size: f32,
    last_t_ns: u64,
    n: usize,
    head: usize,
    t: [f64; HIST],
    /// Radar: range (m); camera: ln(box height).
    a: [f32; HIST],
    /// Radar: tan(azimuth); camera: ground u (px).
    b: [f32; HIST],
}

impl Tracklet {
    const EMPTY: Self = Self {
        alive: false,
        pos: [0.0; 2],
        size: 0.0,
        last_t_ns: 0,
        n: 0,
        head: 0,
        t: [0.0; HIST],
        a: [0.0; HIST],
        b: [0.0; HIST],
    };

    fn push(&mut self, t_ns: u64, pos: [f32; 2], size: f32, a: f32, b: f32) {
        self.pos = pos;
        self.size = size;
        self.last_t_ns = t_ns;
        self.t[self.head] = t_ns as f64 * 1e-9;
        self.a[self.head] = a;
        self.b[self.head] = b;
        self.head = (self.head + 1) % HIST;
        self.n = (self.n + 1).min(HIST);
    }

    /// Least-squares slopes (da/dt, db/dt) over samples within `window_s` of the newest, and the
    /// newest value of `a`; `None` with fewer than `min_samples`.
    fn slopes(&self, window_s: f64, min_samples: usize) -> Option<(f64, f64, f64)> {
        if self.n < min_samples.max(3) {
            return None;
        }
        let newest = (self.head + HIST - 1) % HIST;
        let t_new = self.t[newest];
        let (mut st, mut sa, mut sb, mut stt, mut sta, mut stb, mut k) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for s in 0..self.n {
            let i = (newest + HIST - s) % HIST;
            let dt = self.t[i] - t_new;
            if -dt > window_s {
                break;
            }
            let (a, b) = (self.a[i] as f64, self.b[i] as f64);
            st += dt;
            sa += a;
            sb += b;
            stt += dt * dt;
            sta += dt * a;
            stb += dt * b;
            k += 1.0;
        }
        if (k as usize) < min_samples.max(3) {
            return None;
        }
        let den = k * stt - st * st;
        if den <= 1e-9 {
            return None;
        }
        let da = (k * sta - st * sa) / den;
        let db = (k * stb - st * sb) / den;
        Some((da, db, self.a[newest] as f64))
    }
}

/// Nearest-neighbour tracklets of one sensor.
#[derive(Debug, Clone)]
struct TrackletSet {
    tracks: Box<[Tracklet]>,
}

impl TrackletSet {
    fn new() -> Self {
        Self {
            tracks: vec![Tracklet::EMPTY; MAX_TRACKLETS].into_boxed_slice(),
        }
    }

    /// Associates `pos` (with per-item gate) greedily by distance; writes the tracklet index per
    /// item into `assigned`. Items beyond the capacity get `usize::MAX`.
    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        t_ns: u64,
        items: &[([f32; 2], f32, f32, f32, f32)], // pos, gate, size, a, b
        assigned: &mut [usize; MAX_FRAME],
    ) {
        // Expire stale tracklets (no update for 0.5 s).
        for tr in self.tracks.iter_mut() {
            if tr.alive && t_ns.saturating_sub(tr.last_t_ns) > 500_000_000 {
                tr.alive = false;
            }
        }
        let n = items.len().min(MAX_FRAME);
        *assigned = [usize::MAX; MAX_FRAME];
        let mut taken = [false; MAX_TRACKLETS];
        // Greedy: repeatedly take the globally closest (item, tracklet) within gate.
        for _ in 0..n {
            let mut best = (f32::INFINITY, usize::MAX, usize::MAX);
            for (k, it) in items.iter().enumerate().take(n) {
                if assigned[k] != usize::MAX {
                    continue;
                }
                for (ti, tr) in self.tracks.iter().enumerate() {
                    if !tr.alive || taken[ti] {
                        continue;
                    }
                    let d = ((it.0[0] - tr.pos[0]).powi(2) + (it.0[1] - tr.pos[1]).powi(2)).sqrt();
                    if d <= it.1 && d < best.0 {
                        best = (d, k, ti);
                    }
                }
            }
            if best.1 == usize::MAX {
                break;
            }
            assigned[best.1] = best.2;
            taken[best.2] = true;
        }
        for (k, it) in items.iter().enumerate().take(n) {
            if assigned[k] == usize::MAX {
                // New tracklet in a free slot (or the stalest one).
                let mut slot = usize::MAX;
                let mut oldest = u64::MAX;
                for (ti, tr) in self.tracks.iter().enumerate() {
                    if taken[ti] {
                        continue;
                    }
                    if !tr.alive {
                        slot = ti;
                        break;
                    }
                    if tr.last_t_ns < oldest {
                        oldest = tr.last_t_ns;
                        slot = ti;
                    }
                }
                if slot == usize::MAX {
                    continue;
                }
                if let Some(tr) = self.tracks.get_mut(slot) {
                    *tr = Tracklet::EMPTY;
                    tr.alive = true;
                }
                assigned[k] = slot;
                taken[slot] = true;
            }
            if let Some(tr) = self.tracks.get_mut(assigned[k]) {
                tr.push(t_ns, it.0, it.2, it.3, it.4);
            }
        }
    }

    fn get(&self, i: usize) -> Option<&Tracklet> {
        self.tracks.get(i).filter(|t| t.alive)
    }
}

/// The built-in, calibration-free discriminator.
///
/// Cues (each documented with its reason):
///
/// 1. **Rank-order consistency** across the objects of a frame. For a camera looking roughly along
///    the radar boresight over level ground, a ground point lower in the image is nearer (image row
///    `v` is monotonic in depth `y`), and a ground point further right is at a larger azimuth
///    (`u` is monotonic in `tan θ`). Every one-to-one assignment between the camera boxes and the
///    radar detections of the frame (the smaller set fully assigned) is enumerated; assignments
///    that contradict either order by more than the margins are discarded. Each surviving
///    assignment weighs the product of its pairs' compatibilities (cues 2 and 3); a pair's score
///    is its compatibility times the weight share of the assignments containing it (1 when the
///    frame's assignment is unique and fully compatible).
/// 2. **Motion consistency** of short nearest-neighbour tracklets (1 s): for a pinhole camera the
///    relative box-height rate `d ln h / dt` equals `−ṙ / r` for an object moving in range, and the
///    sign of the lateral image motion `du/dt` matches that of `d tan θ / dt`. Pairs whose rates
///    disagree get a low compatibility and are excluded from the assignments.
/// 3. **Class plausibility** of the radar return: a camera "person" paired with a radar return
///    more than 2.5 m deep in range is unlikely (compatibility 0.5). (The cross-range extent is
///    not used: with 8 virtual antennas the azimuth resolution smears every object over metres.)
///
/// Before scoring, both sides are cleaned without any calibration: radar detections under
/// `min_snr_db` (sidelobes, ghosts) and static detections in a persistent-occupancy clutter map
/// (poles, walls, parked cars) are dropped, fragments of one object (moving with the same Doppler
/// within `merge_moving_m`) are merged into their SNR-weighted centroid (reported through
/// [`ScoreMatrix::set_radar_point`]); camera boxes truncated by the image border (their bottom
/// centre is not the object's) and low-confidence boxes are dropped.
///
/// None of this uses the calibration being estimated.
#[derive(Debug)]
pub struct BuiltinCfd {
    cfg: BuiltinCfdConfig,
    radar_tracks: TrackletSet,
    camera_tracks: TrackletSet,
    radar_of: [usize; MAX_FRAME],
    camera_of: [usize; MAX_FRAME],
    compat: [[f32; MAX_FRAME]; MAX_FRAME],
    weights: [[f64; MAX_FRAME]; MAX_FRAME],
    stats: BuiltinCfdStats,
    clutter: ClutterMap,
    /// Clutter verdict of each radar detection of the frame being scored.
    is_clutter: [bool; MAX_RADAR_DETECTIONS],
    cam_buf: [CameraDetection; MAX_FRAME],
    cam_idx: [usize; MAX_FRAME],
    rad_buf: [RadarDetection; MAX_FRAME],
    rad_idx: [usize; MAX_FRAME],
}

/// Counters of [`BuiltinCfd`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BuiltinCfdStats {
    /// Frames scored.
    pub frames: u64,
    /// Frames skipped because they had more objects than `max_objects`.
    pub skipped_crowded: u64,
    /// Frames where no consistent assignment existed.
    pub no_consistent_assignment: u64,
}

impl Default for BuiltinCfd {
    fn default() -> Self {
        Self::new(BuiltinCfdConfig::default())
    }
}

impl BuiltinCfd {
    /// A new discriminator.
    pub fn new(cfg: BuiltinCfdConfig) -> Self {
        Self {
            cfg,
            radar_tracks: TrackletSet::new(),
            camera_tracks: TrackletSet::new(),
            radar_of: [usize::MAX; MAX_FRAME],
            camera_of: [usize::MAX; MAX_FRAME],
            compat: [[0.0; MAX_FRAME]; MAX_FRAME],
            weights: [[0.0; MAX_FRAME]; MAX_FRAME],
            stats: BuiltinCfdStats::default(),
            clutter: ClutterMap::new(cfg.clutter()),
            is_clutter: [false; MAX_RADAR_DETECTIONS],
            cam_buf: [CameraDetection::ZERO; MAX_FRAME],
            cam_idx: [0; MAX_FRAME],
            rad_buf: [RadarDetection::ZERO; MAX_FRAME],
            rad_idx: [0; MAX_FRAME],
        }
    }

    /// Counters.
    pub fn stats(&self) -> BuiltinCfdStats {
        self.stats
    }

    /// Judges every radar detection of this frame against the static-clutter map (detections
    /// under `min_snr_db` are neither judged nor learnt) and records it there.
    fn update_clutter(&mut self, t_ns: u64, radar: &[RadarDetection]) {
        for (i, r) in radar.iter().enumerate().take(MAX_RADAR_DETECTIONS) {
            self.is_clutter[i] = r.snr_db >= self.cfg.min_snr_db
                && self.clutter.observe(t_ns, r.x_m, r.y_m, r.velocity_mps);
        }
    }

    /// Usable camera boxes into `cam_buf`; `None` when more than `max`.
    fn select_camera(&mut self, frame: &FrameView<'_>, max: usize) -> Option<usize> {
        let b = self.cfg.border_px;
        let (w, h) = (frame.image_width as f32, frame.image_height as f32);
        let mut n = 0;
        for (i, c) in frame.camera.iter().enumerate() {
            let truncated = c.u0 < b || c.v0 < b || c.u1 > w - b || c.v1 > h - b;
            if truncated || c.confidence < self.cfg.min_confidence || !(c.v1 > c.v0) {
                continue;
            }
            if n >= max {
                return None;
            }
            self.cam_buf[n] = *c;
            self.cam_idx[n] = i;
            n += 1;
        }
        Some(n)
    }

    /// Radar objects into `rad_buf`: SNR filter, clutter removal, fragment merging (greedy in
    /// SNR order, SNR-weighted centroid). `None` when more than `max` objects remain.
    fn select_radar(&mut self, radar: &[RadarDetection], max: usize) -> Option<usize> {
        let mut order = [0usize; MAX_RADAR_DETECTIONS];
        let mut m = 0;
        for (i, r) in radar.iter().enumerate().take(MAX_RADAR_DETECTIONS) {
            if r.snr_db >= self.cfg.min_snr_db && r.range_m > 0.3 && !self.is_clutter[i] {
                order[m] = i;
                m += 1;
            }
        }
        order[..m].sort_by(|&a, &b| {
            let (sa, sb) = (
                radar.get(a).map_or(0.0, |r| r.snr_db),
                radar.get(b).map_or(0.0, |r| r.snr_db),
            );
            sb.total_cmp(&sa)
        });
        // Group accumulators: weight, Σw·x, Σw·y, Σw·v.
        let mut acc = [[0.0f32; 4]; MAX_FRAME];
        let mut n = 0;
        for &i in &order[..m] {
            let Some(r) = radar.get(i) else { continue };
            let moving = r.velocity_mps.abs() >= self.cfg.static_speed_mps;
            let mut joined = false;
            for g in 0..n {
                let rep = &self.rad_buf[g];
                let rep_moving = rep.velocity_mps.abs() >= self.cfg.static_speed_mps;
                if moving != rep_moving {
                    continue;
                }
                let d = (r.x_m - rep.x_m).hypot(r.y_m - rep.y_m);
                let (gate, dv) = if moving {
                    (self.cfg.merge_moving_m, 0.6)
                } else {
                    (self.cfg.merge_static_m, self.cfg.static_speed_mps)
                };
                if d <= gate && (r.velocity_mps - rep.velocity_mps).abs() <= dv {
                    let w = 10f32.powf(r.snr_db / 10.0);
                    acc[g][0] += w;
                    acc[g][1] += w * r.x_m;
                    acc[g][2] += w * r.y_m;
                    acc[g][3] += w * r.velocity_mps;
                    joined = true;
                    break;
                }
            }
            if joined {
                continue;
            }
            if n >= max {
                return None;
            }
            let w = 10f32.powf(r.snr_db / 10.0);
            acc[n] = [w, w * r.x_m, w * r.y_m, w * r.velocity_mps];
            self.rad_buf[n] = *r;
            self.rad_idx[n] = i;
            n += 1;
        }
        for g in 0..n {
            let [w, sx, sy, sv] = acc[g];
            if w > 0.0 {
                let r = &mut self.rad_buf[g];
                r.x_m = sx / w;
                r.y_m = sy / w;
                r.velocity_mps = sv / w;
                r.range_m = r.x_m.hypot(r.y_m);
                r.azimuth_rad = r.x_m.atan2(r.y_m);
            }
        }
        Some(n)
    }

    fn class_plausibility(r: &RadarDetection, c: &CameraDetection) -> f32 {
        match ObjectClass::from_u8(c.class) {
            ObjectClass::Person if r.extent_range_m > 2.5 => 0.5,
            _ => 1.0,
        }
    }

    /// Motion compatibility of camera tracklet `ci` and radar tracklet `ri` (1 when unknown).
    fn motion_compat(&self, ci: usize, ri: usize, det: &RadarDetection) -> f32 {
        let Some(ct) = self.camera_tracks.get(ci) else {
            return 1.0;
        };
        let w = self.cfg.motion_window_s as f64;
        let m = self.cfg.motion_min_samples;
        let Some((dlnh, du, _)) = ct.slopes(w, m) else {
            return 1.0;
        };
        let r = det.range_m as f64;
        if r <= 0.5 {
            return 1.0;
        }
        // Doppler is the radial velocity (positive receding): d ln h / dt ≈ −ṙ / r.
        let expected = -(det.velocity_mps as f64) / r;
        let dtan = self
            .radar_tracks
            .get(ri)
            .and_then(|t| t.slopes(w, m))
            .map_or(0.0, |s| s.1);
        let sigma = self.cfg.motion_sigma_abs as f64
            + self.cfg.motion_sigma_rel as f64 * dlnh.abs().max(expected.abs());
        let z = (dlnh - expected) / sigma;
        let mut s = (-0.5 * z * z).exp() as f32;
        if self.cfg.lateral_motion
            && du.abs() > 15.0
            && dtan.abs() > 0.05
            && du.signum() != dtan.signum()
        {
            s *= 0.3;
        }
        s
    }

    /// True when pairing camera a ↔ radar p together with camera b ↔ radar q contradicts the
    /// image-row/depth or image-column/azimuth order.
    fn conflict(
        &self,
        ca: &CameraDetection,
        rp: &RadarDetection,
        cb: &CameraDetection,
        rq: &RadarDetection,
    ) -> bool {
        let c = &self.cfg;
        let dv = ca.ground_v - cb.ground_v;
        let dy = rp.y_m - rq.y_m;
        // a lower in the image (larger v) must not be farther.
        if (dv > c.order_margin_v_px && dy > c.order_margin_y_m)
            || (dv < -c.order_margin_v_px && dy < -c.order_margin_y_m)
        {
            return true;
        }
        let du = ca.ground_u - cb.ground_u;
        let dt = tan_az(rp) - tan_az(rq);
        (du > c.order_margin_u_px && dt < -c.order_margin_tan)
            || (du < -c.order_margin_u_px && dt > c.order_margin_tan)
    }
}

fn tan_az(r: &RadarDetection) -> f32 {
    if r.y_m.abs() > 1e-3 {
        r.x_m / r.y_m
    } else {
        r.azimuth_rad.tan()
    }
}

/// Enumeration state: rows are the smaller set.
struct Enumerator<'a> {
    cfd: &'a BuiltinCfd,
    radar: &'a [RadarDetection],
    camera: &'a [CameraDetection],
    rows_are_camera: bool,
    n_rows: usize,
    n_cols: usize,
    assign: [usize; MAX_FRAME],
    used: [bool; MAX_FRAME],
    leaves: u64,
    total: f64,
    weights: [[f64; MAX_FRAME]; MAX_FRAME],
}

impl Enumerator<'_> {
    fn cam_radar(&self, row: usize, col: usize) -> (usize, usize) {
        if self.rows_are_camera {
            (row, col)
        } else {
            (col, row)
        }
    }

    fn recurse(&mut self, row: usize) {
        if self.leaves > 200_000 {
            return;
        }
        if row == self.n_rows {
            self.leaves += 1;
            let mut w = 1.0f64;
            for r in 0..self.n_rows {
                let (ci, rj) = self.cam_radar(r, self.assign[r]);
                w *= self.cfd.compat[ci][rj] as f64;
            }
            self.total += w;
            for r in 0..self.n_rows {
                let (ci, rj) = self.cam_radar(r, self.assign[r]);
                self.weights[ci][rj] += w;
            }
            return;
        }
        for col in 0..self.n_cols {
            if self.used[col] {
                continue;
            }
            let (ci, rj) = self.cam_radar(row, col);
            if self.cfd.compat[ci][rj] < self.cfd.cfg.min_compat {
                continue;
            }
            let (Some(c), Some(r)) = (self.camera.get(ci), self.radar.get(rj)) else {
                continue;
            };
            let mut ok = true;
            for prev in 0..row {
                let (cp, rp) = self.cam_radar(prev, self.assign[prev]);
                let (Some(c2), Some(r2)) = (self.camera.get(cp), self.radar.get(rp)) else {
                    ok = false;
                    break;
                };
                if self.cfd.conflict(c, r, c2, r2) {
                    ok = false;
                    break;
                }
            }
            if !ok {
                continue;
            }
            self.used[col] = true;
            self.assign[row] = col;
            self.recurse(row + 1);
            self.used[col] = false;
        }
    }
}

impl CommonFeatureDiscriminator for BuiltinCfd {
    fn score(&mut self, r: &RadarDetection, c: &CameraDetection) -> f32 {
        Self::class_plausibility(r, c)
    }

    fn score_frame(&mut self, frame: &FrameView<'_>, out: &mut ScoreMatrix) {
        out.reset(frame.camera.len(), frame.radar.len());
        self.stats.frames += 1;
        self.update_clutter(frame.t_radar_ns, frame.radar);
        let max = self.cfg.max_objects.min(MAX_FRAME);
        let Some(nc) = self.select_camera(frame, max) else {
            self.stats.skipped_crowded += 1;
            return;
        };
        let Some(nr) = self.select_radar(frame.radar, max) else {
            self.stats.skipped_crowded += 1;
            return;
        };
        if nc == 0 || nr == 0 {
            return;
        }
        // Tracklet updates (both sensors), allocation-free.
        let mut items = [([0.0f32; 2], 0.0f32, 0.0f32, 0.0f32, 0.0f32); MAX_FRAME];
        for (k, r) in self.rad_buf.iter().enumerate().take(nr) {
            items[k] = (
                [r.x_m, r.y_m],
                self.cfg.radar_gate_m,
                0.0,
                r.range_m,
                tan_az(r),
            );
        }
        self.radar_tracks
            .update(frame.t_radar_ns, &items[..nr], &mut self.radar_of);
        for (k, c) in self.cam_buf.iter().enumerate().take(nc) {
            let h = (c.v1 - c.v0).max(1.0);
            items[k] = (
                [c.ground_u, c.ground_v],
                self.cfg.camera_gate_box * h + 8.0,
                h,
                h.ln(),
                c.ground_u,
            );
        }
        self.camera_tracks
            .update(frame.t_camera_ns, &items[..nc], &mut self.camera_of);

        for i in 0..nc {
            for j in 0..nr {
                let (c, r) = (&self.cam_buf[i], &self.rad_buf[j]);
                let m = self.motion_compat(self.camera_of[i], self.radar_of[j], r);
                self.compat[i][j] = Self::class_plausibility(r, c) * m;
            }
        }
        let rows_are_camera = nc <= nr;
        let (cam_buf, rad_buf) = (self.cam_buf, self.rad_buf);
        let mut e = Enumerator {
            cfd: self,
            radar: &rad_buf[..nr],
            camera: &cam_buf[..nc],
            rows_are_camera,
            n_rows: nc.min(nr),
            n_cols: nc.max(nr),
            assign: [0; MAX_FRAME],
            used: [false; MAX_FRAME],
            leaves: 0,
            total: 0.0,
            weights: [[0.0; MAX_FRAME]; MAX_FRAME],
        };
        e.recurse(0);
        let total = e.total;
        self.weights = e.weights;
        if total <= 0.0 {
            self.stats.no_consistent_assignment += 1;
            return;
        }
        for i in 0..nc {
            for j in 0..nr {
                let share = (self.weights[i][j] / total) as f32;
                out.set(self.cam_idx[i], self.rad_idx[j], share * self.compat[i][j]);
            }
        }
        for j in 0..nr {
            let r = &self.rad_buf[j];
            out.set_radar_point(self.rad_idx[j], [r.x_m, r.y_m, r.range_m, r.azimuth_rad]);
        }
    }

    fn name(&self) -> &'static str {
        "builtin"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radar(x: f32, y: f32) -> RadarDetection {
        RadarDetection {
            range_m: (x * x + y * y).sqrt(),
            azimuth_rad: x.atan2(y),
            x_m: x,
            y_m: y,
            snr_db: 20.0,
            ..RadarDetection::ZERO
        }
    }

    /// A toy pinhole: camera at the radar origin, 1.5 m high, f = 500 px, 640 × 480.
    fn camera(x: f32, y: f32, class: ObjectClass) -> CameraDetection {
        let f = 500.0;
        let (cu, cv) = (320.0, 240.0);
        let u = cu + f * x / y;
        let v = cv + f * 1.5 / y;
        let h = f * 1.7 / y;
        CameraDetection::from_box(class, 0.9, [u - 0.2 * h, v - h, u + 0.2 * h, v])
    }

    fn frame<'a>(t: u64, r: &'a [RadarDetection], c: &'a [CameraDetection]) -> FrameView<'a> {
        FrameView {
            t_radar_ns: t,
            t_camera_ns: t,
            radar: r,
            camera: c,
            image_width: 640,
            image_height: 480,
        }
    }

    #[test]
    fn rank_order_disambiguates_three_objects() {
        let objs = [(-3.0, 8.0), (0.5, 15.0), (4.0, 25.0)];
        let r: Vec<_> = objs.iter().map(|&(x, y)| radar(x, y)).collect();
        // Camera boxes in a different order than the radar list.
        let c: Vec<_> = [2usize, 0, 1]
            .iter()
            .map(|&k| camera(objs[k].0, objs[k].1, ObjectClass::Person))
            .collect();
        let mut cfd = BuiltinCfd::default();
        let mut s = ScoreMatrix::new();
        cfd.score_frame(&frame(0, &r, &c), &mut s);
        let mut m = Vec::new();
        match_unique(&s, 0.8, &mut m);
        let got: Vec<_> = m.iter().map(|m| (m.camera, m.radar)).collect();
        assert_eq!(got, vec![(0, 2), (1, 0), (2, 1)]);
    }

    #[test]
    fn ambiguous_frames_give_no_pairs() {
        // Two objects at the same depth and the same azimuth band: unresolvable; and one camera
        // box with two radar candidates and no motion history.
        let r = [radar(-1.0, 10.0), radar(1.0, 10.0)];
        let c = [camera(0.0, 10.0, ObjectClass::Car)];
        let mut cfd = BuiltinCfd::default();
        let mut s = ScoreMatrix::new();
        cfd.score_frame(&frame(0, &r, &c), &mut s);
        let mut m = Vec::new();
        match_unique(&s, 0.8, &mut m);
        assert!(m.is_empty());
    }

    #[test]
    fn motion_picks_the_moving_radar_return() {
        // One person walking away (y: 8 → 11 m over 2 s), plus a static clutter return at a
        // different position that ordering alone cannot exclude.
        let mut cfd = BuiltinCfd::default();
        let mut s = ScoreMatrix::new();
        let mut m = Vec::new();
        let mut last = Vec::new();
        for k in 0..60u64 {
            let t = k * 33_333_333;
            let y = 8.0 + 1.5 * (t as f32 * 1e-9);
            let walker = RadarDetection {
                velocity_mps: 1.5,
                ..radar(0.0, y)
            };
            let r = [radar(6.0, 20.0), walker];
            let c = [camera(0.0, y, ObjectClass::Person)];
            cfd.score_frame(&frame(t, &r, &c), &mut s);
            match_unique(&s, 0.8, &mut m);
            last = m.clone();
            if k < 5 {
                assert!(m.is_empty(), "no motion evidence yet at frame {k}");
            }
        }
        assert_eq!(last.len(), 1);
        assert_eq!((last[0].camera, last[0].radar), (0, 1));
    }

    #[test]
    fn uniqueness_rule() {
        let mut s = ScoreMatrix::new();
        s.reset(2, 2);
        s.set(0, 0, 0.9);
        s.set(0, 1, 0.85); // row 0 ambiguous
        s.set(1, 1, 0.95);
        let mut m = Vec::new();
        match_unique(&s, 0.8, &mut m);
        assert!(m.is_empty(), "column 1 is ambiguous too: {m:?}");
        s.set(0, 1, 0.1);
        match_unique(&s, 0.8, &mut m);
        assert_eq!(m.len(), 2);
        s.set(1, 0, f32::NAN);
        assert_eq!(s.get(1, 0), 0.0);
    }
}
