//! One multi-object tracker: Kalman prediction, gated optimal assignment with the
//! category-consistency check, M-of-N track management and class voting.
//!
//! The three trackers of [`crate::TrackNode`] (radar, camera, fusion) are instances of
//! [`Tracker`] fed with different [`Measurement`]s.
//!
//! Track management, per update:
//! - a matched track gets a hit, an unmatched one a miss (its state coasts on the prediction);
//! - a tentative track is confirmed once it has `lifecycle.confirm_hits` hits in its first
//!   `lifecycle.confirm_window` updates, and deleted as soon as that has become impossible;
//! - a confirmed track is deleted after more than `lifecycle.max_misses` consecutive misses, or earlier
//!   ("mostly misses") with `lifecycle.early_delete_misses` consecutive misses and a lifetime hit ratio
//!   (hits / updates since birth) below `lifecycle.early_delete_hit_ratio`;
//! - ids are given at confirmation, from a counter starting at 1 that never goes back;
//! - a track's class is the majority vote over the classes of its camera-labelled hits
//!   (`Unknown` until one exists).
//!
//! ```
//! use rcmot_track::{Measurement, Tracker, TrackConfig};
//! use shm_types::{ObjectClass, TrackerKind, Tracks};
//! let cfg = TrackConfig::default();
//! let mut t = Tracker::new(TrackerKind::Radar, &cfg);
//! // A radar-only track is output from `lifecycle.radar_only_min_hits` (12) hits on.
//! for i in 0..12u64 {
//!     let m = Measurement::isotropic(0.0, 10.0 + 0.03 * i as f64, 0.2, ObjectClass::Unknown, 1);
//!     t.update(i * 33_000_000, &[m], &cfg);
//! }
//! let mut out = Tracks::EMPTY;
//! t.write(&mut out, &cfg);
//! assert_eq!(out.as_slice().len(), 1);
//! assert_eq!(out.as_slice()[0].id, 1);
//! ```

use crate::TrackConfig;
use crate::gate;
use crate::kalman::Kalman;
use crate::view::CameraView;
use nalgebra::{Matrix2, Vector2};
use rcmot_assoc::lsap::{Lsap, UNASSIGNED};
use shm_types::{ObjectClass, Track, TrackState, TrackerKind, Tracks};

/// Cost given to a forbidden pair (outside the gate or of incompatible class).
const FORBIDDEN: f32 = 1.0e9;

/// Maximum number of measurements per update (radar + camera lists).
pub const MAX_MEASUREMENTS: usize =
    shm_types::MAX_RADAR_DETECTIONS + shm_types::MAX_CAMERA_DETECTIONS;

/// A position measurement in the radar ground plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Position covariance, m².
    pub r: Matrix2<f64>,
    /// Class (`Unknown` for radar-only).
    pub class: ObjectClass,
    /// `Track::SRC_*` bits of the sensors behind the measurement.
    pub sources: u8,
    /// Radial velocity measured by the radar, m/s (NaN when the measurement has none).
    pub vr_mps: f64,
    /// Size of the object on the ground (diagonal of the box of its radar detections), m; 0
    /// for a point.
    pub extent_m: f64,
}

impl Measurement {
    /// A measurement with isotropic standard deviation `std_m`.
    pub fn isotropic(x: f64, y: f64, std_m: f64, class: ObjectClass, sources: u8) -> Self {
        Self {
            x,
            y,
            r: Matrix2::identity() * (std_m * std_m),
            class,
            sources,
            vr_mps: f64::NAN,
            extent_m: 0.0,
        }
    }

    pub(crate) fn z(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }
}

/// One track's state (crate-visible for the gate maths in [`crate::gate`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slot {
    /// 0 while tentative.
    pub(crate) id: u64,
    pub(crate) kf: Kalman,
    /// Updates since birth (birth included).
    pub(crate) age: u32,
    pub(crate) hits: u32,
    pub(crate) misses: u32,
    /// Bit i = hit i updates ago.
    pub(crate) history: u32,
    pub(crate) confirmed: bool,
    pub(crate) votes: [u32; 7],
    pub(crate) class: ObjectClass,
    pub(crate) sources: u8,
    /// Updates with a camera-sourced measurement.
    pub(crate) camera_hits: u32,
    /// Updates in which a usable camera saw nothing of this track.
    pub(crate) camera_chances: u32,
    /// Evidence that this is a moving object, not a static reflector (see
    /// `TrackConfig::hide_static_tracks`); latched.
    pub(crate) moving: bool,
    /// Born while the clutter map was still learning the static scene: until it shows it
    /// moves (or the camera confirms it) it stays unpublished after learning ends too.
    pub(crate) born_learning: bool,
    /// Where the track was born, m.
    pub(crate) birth: Vector2<f64>,
    /// Radar hits with a radial velocity above `static_tracks.moving_min_radial_mps`.
    pub(crate) moving_hits: u32,
    /// Hits with a measured radial velocity (the static filter needs Doppler to judge).
    pub(crate) doppler_hits: u32,
    /// Smoothed extent of the measurements it was updated with, m.
    pub(crate) extent_m: f64,
    /// Bit i = camera hit i camera-visible updates ago (visible: inside the camera's view, or
    /// hit by a camera measurement).
    pub(crate) cam_hist: u32,
    /// Camera-visible updates recorded in `cam_hist` (≤ 32).
    pub(crate) cam_n: u32,
    /// Updates with a radar-sourced measurement.
    pub(crate) radar_hits: u32,
    /// Updates in which a working radar saw nothing of this track inside its field of view.
    pub(crate) radar_chances: u32,
    /// Consecutive updates spent next to an older confirmed track moving the same way.
    pub(crate) shadow: u32,
    /// Consecutive radar-only hits with a static Doppler (|v_r| ≤
    /// `static_tracks.moving_min_radial_mps`); a camera hit or a moving radar hit resets it.
    pub(crate) still_hits: u32,
    /// `Track::SRC_*` bits and covariance of the last measurement it was updated with.
    pub(crate) last_sources: u8,
    pub(crate) last_r: Matrix2<f64>,
}

impl Slot {
    /// Updates the track with its assigned measurement `m` (position with the class outline,
    /// then Doppler) and records the hit. False when the filter rejected the update (the pair
    /// then counts as a miss and `m` stays free for a birth).
    fn hit(&mut self, m: &Measurement, cfg: &TrackConfig) -> bool {
        let s = self;
        let z = gate::centre_of(s, m, cfg);
        let r = m.r + gate::outline_cov(s, m, cfg).map_or_else(Matrix2::zeros, |o| o.0);
        if !s.kf.update(z, r) {
            return false;
        }
        // The line of sight is where the radar saw it (see `Kalman::radial_velocity`).
        if let Some((dv, sigma)) = gate::doppler_innovation(&s.kf, m, cfg) {
            // A Doppler far off the prediction on a measurement this close is a manoeuvre (a
            // walker turning round): open the velocity along the line of sight so the update
            // takes it.
            if gate::doppler_outlier(dv, sigma, cfg) {
                s.kf.inflate_radial_velocity(m.z(), dv * dv);
            }
            let var = (cfg.motion.doppler_std_mps as f64).powi(2);
            s.kf.update_radial(m.z(), m.vr_mps, var);
        }
        if m.vr_mps.is_finite() {
            s.doppler_hits = s.doppler_hits.saturating_add(1);
        }
        let moving_hit = m.vr_mps.abs() > cfg.static_tracks.moving_min_radial_mps as f64;
        if moving_hit {
            s.moving_hits = s.moving_hits.saturating_add(1);
            if s.moving_hits >= cfg.static_tracks.moving_min_hits {
                s.moving = true;
            }
        }
        if m.sources & Track::SRC_CAMERA != 0 || moving_hit {
            s.still_hits = 0;
        } else if m.sources & Track::SRC_RADAR != 0 && m.vr_mps.is_finite() {
            s.still_hits = s.still_hits.saturating_add(1);
        }
        s.extent_m = 0.8 * s.extent_m + 0.2 * m.extent_m;
        s.history |= 1;
        s.hits = s.hits.saturating_add(1);
        s.misses = 0;
        s.sources = m.sources;
        s.last_sources = m.sources;
        s.last_r = m.r;
        s.vote(m.class);
        true
    }

    /// The life-cycle step of one update after the assignment: camera hit or chance (inside
    /// `view`), age, the moving latch, the miss count; confirmation (taking an id from
    /// `next_id`) or deletion. False when the track is deleted.
    fn survives(
        &mut self,
        view: Option<&CameraView>,
        radar_up: bool,
        next_id: &mut u64,
        cfg: &TrackConfig,
    ) -> bool {
        let s = self;
        if s.sources & Track::SRC_RADAR != 0 {
            s.radar_hits = s.radar_hits.saturating_add(1);
        } else if radar_up {
            let p = s.kf.position();
            let max_az = (cfg.cluster.max_azimuth_deg as f64).to_radians();
            if p.y > 0.0 && p.x.atan2(p.y).abs() <= max_az {
                s.radar_chances = s.radar_chances.saturating_add(1);
            }
        }
        if s.sources & Track::SRC_CAMERA != 0 {
            s.camera_hits = s.camera_hits.saturating_add(1);
            s.cam_hist = (s.cam_hist << 1) | 1;
            s.cam_n = (s.cam_n + 1).min(32);
        } else if let Some(v) = view {
            let p = s.kf.position();
            if v.sees(p.x, p.y) {
                s.camera_chances = s.camera_chances.saturating_add(1);
                s.cam_hist <<= 1;
                s.cam_n = (s.cam_n + 1).min(32);
            }
        }
        s.age = s.age.saturating_add(1);
        // Displacement counts only with a speed to go with it: a reflector's track jitters
        // around a fixed point.
        if !s.moving
            && cfg.static_tracks.moving_min_displacement_m > 0.0
            && (s.kf.position() - s.birth).norm()
                > cfg.static_tracks.moving_min_displacement_m as f64
            && s.kf.velocity().norm() > cfg.static_tracks.moving_min_radial_mps as f64
            && s.hits >= cfg.static_tracks.moving_min_hits
        {
            s.moving = true;
        }
        if s.history & 1 == 0 {
            s.misses = s.misses.saturating_add(1);
        }
        if !s.confirmed {
            // A tentative track is never older than N updates, so all its hits lie in its
            // first N updates.
            if s.hits >= cfg.lifecycle.confirm_hits {
                s.confirmed = true;
                s.id = *next_id;
                *next_id += 1;
                return true;
            }
            // Can it still reach M hits within its first N updates?
            let left = cfg.lifecycle.confirm_window.saturating_sub(s.age);
            return s.hits + left >= cfg.lifecycle.confirm_hits;
        }
        // An established track coasts longer (occlusion by a passing object, a sensor gap).
        let k = if s.hits >= cfg.lifecycle.established_hits {
            cfg.lifecycle
                .max_misses
                .max(cfg.lifecycle.max_misses_established)
        } else {
            cfg.lifecycle.max_misses
        };
        if s.misses > k {
            return false;
        }
        if s.misses >= cfg.lifecycle.early_delete_misses.max(1) {
            let ratio = s.hits as f32 / s.age.max(1) as f32;
            if ratio < cfg.lifecycle.early_delete_hit_ratio {
                return false;
            }
        }
        true
    }

    /// Whether unassigned measurement `m` is already explained by this (confirmed) track, so
    /// that it starts no new one: too close (by class, and by the track's extent: an extended
    /// object's other scatterers are not new objects), another scatterer of its moving body
    /// (near it, with the Doppler its motion predicts there), or statistically compatible with
    /// it (`birth.gate_chi2`; its prediction's uncertainty grows while it coasts through a
    /// sensor gap).
    fn explains(&self, m: &Measurement, cfg: &TrackConfig) -> bool {
        let s = self;
        let sep2 = (cfg.birth.min_separation_m as f64).powi(2);
        let sep2_vehicle = (cfg.birth.min_separation_vehicle_m as f64)
            .max(cfg.birth.min_separation_m as f64)
            .powi(2);
        let p = s.kf.position();
        let mut lim = if s.class.is_vehicle() {
            sep2_vehicle
        } else {
            sep2
        };
        lim = lim.max((cfg.birth.min_separation_m as f64 + 0.5 * s.extent_m).powi(2));
        let d2 = (p.x - m.x).powi(2) + (p.y - m.y).powi(2);
        let body_m = if s.class.is_vehicle()
            || (cfg.motion.vehicle_speed_mps > 0.0
                && s.kf.velocity().norm() > cfg.motion.vehicle_speed_mps as f64)
        {
            cfg.birth.same_body_vehicle_m
        } else {
            cfg.birth.same_body_m
        } as f64;
        let same_body = s.moving && m.vr_mps.is_finite() && d2 < body_m.powi(2) && {
            let r = (m.x * m.x + m.y * m.y).sqrt().max(1e-6);
            let v = s.kf.velocity();
            let vr = (v.x * m.x + v.y * m.y) / r;
            (vr - m.vr_mps).abs() <= cfg.cluster.dv_mps as f64
        };
        s.confirmed
            && (d2 < lim
                || same_body
                || (cfg.birth.gate_chi2 > 0.0
                    && (!cfg.gate.category_check || s.class.compatible(m.class))
                    && gate::position_chi2(s, m, cfg) < cfg.birth.gate_chi2 as f64))
    }

    /// A tentative track born from measurement `m` (one hit, its class vote).
    fn born(m: &Measurement, cfg: &TrackConfig) -> Self {
        let camera = u32::from(m.sources & Track::SRC_CAMERA != 0);
        let mut s = Slot {
            id: 0,
            kf: Kalman::new(m.z(), m.r, cfg.motion.init_velocity_std_mps as f64),
            age: 1,
            hits: 1,
            misses: 0,
            history: 1,
            confirmed: false,
            votes: [0; 7],
            class: ObjectClass::Unknown,
            sources: m.sources,
            camera_hits: camera,
            camera_chances: 0,
            moving: false,
            born_learning: false,
            birth: m.z(),
            moving_hits: u32::from(m.vr_mps.abs() > cfg.static_tracks.moving_min_radial_mps as f64),
            doppler_hits: u32::from(m.vr_mps.is_finite()),
            extent_m: m.extent_m,
            cam_hist: camera,
            cam_n: camera,
            radar_hits: u32::from(m.sources & Track::SRC_RADAR != 0),
            radar_chances: 0,
            shadow: 0,
            still_hits: 0,
            last_sources: m.sources,
            last_r: m.r,
        };
        s.vote(m.class);
        s
    }

    fn vote(&mut self, c: ObjectClass) {
        if c == ObjectClass::Unknown {
            return;
        }
        let i = (c as usize).min(6);
        self.votes[i] = self.votes[i].saturating_add(1);
        // Majority; on a tie the class just voted for wins (it is the freshest evidence).
        let mut best = i;
        for k in 1..7 {
            if self.votes[k] > self.votes[best] {
                best = k;
            }
        }
        self.class = ObjectClass::from_u8(best as u8);
    }
}

/// Track ids one start generation of the `track` process may hand out per tracker
/// (see [`id_base`]).
pub const IDS_PER_GENERATION: u64 = 1_000_000_000;

/// The first track id of start generation `generation` (how many times the supervisor started
/// `track` before in this run, `rcmot_ipc::start_generation()`): `generation × 10⁹ + 1`. Ids of
/// different generations never meet as long as one generation confirms fewer than 10⁹ tracks
/// (at 100 new tracks per second, 300 years); generations beyond `u64::MAX / 10⁹ − 1` share the
/// last block. Generation 0 (a first start, the offline replay) starts at id 1.
pub fn id_base(generation: u64) -> u64 {
    generation.min(u64::MAX / IDS_PER_GENERATION - 1) * IDS_PER_GENERATION + 1
}

/// One tracker. All buffers are allocated in [`Tracker::new`]; [`Tracker::update`] allocates
/// nothing.
#[derive(Debug)]
pub struct Tracker {
    kind: TrackerKind,
    slots: Vec<Slot>,
    capacity: usize,
    next_id: u64,
    t_ns: Option<u64>,
    t_first_ns: Option<u64>,
    lsap: Lsap,
    cost: Vec<f32>,
    meas_taken: Vec<bool>,
    births_dropped: u64,
    camera_view: Option<CameraView>,
    radar_up: bool,
    hide_radar_only_after: u32,
}

impl Tracker {
    /// A tracker of `kind` with the capacity of `cfg.lifecycle.max_tracks`.
    pub fn new(kind: TrackerKind, cfg: &TrackConfig) -> Self {
        let capacity = cfg.lifecycle.max_tracks.max(1) as usize;
        Self {
            kind,
            slots: Vec::with_capacity(capacity),
            capacity,
            next_id: 1,
            t_ns: None,
            t_first_ns: None,
            lsap: Lsap::with_capacity(capacity, MAX_MEASUREMENTS),
            cost: vec![0.0; capacity * MAX_MEASUREMENTS],
            meas_taken: vec![false; MAX_MEASUREMENTS],
            births_dropped: 0,
            camera_view: None,
            radar_up: false,
            hide_radar_only_after: 0,
        }
    }

    /// The same tracker handing out ids from `base` on (e.g. [`id_base`] of the process's start
    /// generation) instead of 1, so that a restarted tracker never reuses an id of an earlier
    /// start in the same run.
    pub fn with_id_base(mut self, base: u64) -> Self {
        self.next_id = base;
        self
    }

    /// Which tracker this is.
    pub fn kind(&self) -> TrackerKind {
        self.kind
    }

    /// Time of the last update, ns.
    pub fn time_ns(&self) -> Option<u64> {
        self.t_ns
    }

    /// Appends the confirmed tracks last updated by the radar, predicted at constant velocity
    /// to `t_ns`, to `out` (cleared first; at most its capacity, so a buffer of
    /// `shm_types::MAX_TRACKS` never allocates): the clusterer's anchors
    /// (`cluster.track_split_mps`).
    pub fn anchors(&self, t_ns: u64, cfg: &TrackConfig, out: &mut Vec<crate::fusion::TrackAnchor>) {
        out.clear();
        let dt = self
            .t_ns
            .map_or(0.0, |p| t_ns.saturating_sub(p) as f64 * 1e-9);
        // A velocity estimated from camera positions alone is not Doppler-grade (see
        // `gate::doppler_mismatch`): only tracks the radar saw last are anchors.
        let anchors = self
            .slots
            .iter()
            .filter(|s| s.confirmed && s.last_sources & Track::SRC_RADAR != 0);
        for s in anchors {
            if out.len() == out.capacity() {
                break;
            }
            // Where the radar sees it: the face turned to the sensor, `priors.radar_depth_m`
            // in front of the centre the track estimates (see `gate::centre_of`).
            let v = s.kf.velocity();
            let depth = cfg.priors.radar_depth_m.of(prior_class(s, cfg)) as f64;
            let p = gate::push_back(s.kf.position() + v * dt, -depth);
            if p.x.is_finite() && p.y.is_finite() && v.x.is_finite() && v.y.is_finite() {
                out.push(crate::fusion::TrackAnchor {
                    x: p.x,
                    y: p.y,
                    vx: v.x,
                    vy: v.y,
                    reach_m: if s.class == ObjectClass::Person && cfg.cluster.person_reach_m > 0.0 {
                        cfg.cluster.person_reach_m as f64
                    } else if s.class == ObjectClass::Car && cfg.cluster.car_link_m > 0.0 {
                        cfg.cluster.car_link_m as f64
                    } else {
                        f64::INFINITY
                    },
                    link_m: if s.class == ObjectClass::Car {
                        cfg.cluster.car_link_m as f64
                    } else {
                        0.0
                    },
                });
            }
        }
    }

    /// Number of tracks held (tentative included).
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True when no track is held.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// What the camera can see in the next update (`None`: the camera is down or
    /// uncalibrated). A track inside the view without a camera hit had a *chance* (see
    /// [`Tracker::set_hide_radar_only_after`]).
    pub fn set_camera_view(&mut self, view: Option<CameraView>) {
        self.camera_view = view;
    }

    /// Whether a working radar measured the next update (false: a camera-only step while the
    /// radar is down). A track inside the radar's field of view without a radar hit then had a
    /// *chance* (see `fusion.first_radar_within`).
    pub fn set_radar_up(&mut self, up: bool) {
        self.radar_up = up;
    }

    /// Hide tracks mostly unseen by the camera once a usable camera missed them `n` times
    /// (0 = never; ratio `TrackConfig::fusion_min_camera_ratio`).
    pub fn set_hide_radar_only_after(&mut self, n: u32) {
        self.hide_radar_only_after = n;
    }

    /// New tracks not started because the tracker was full.
    pub fn births_dropped(&self) -> u64 {
        self.births_dropped
    }

    /// Predicts every track to `t_ns`, associates `meas` (at most [`MAX_MEASUREMENTS`]; extra
    /// ones are ignored), updates, and manages the track life cycle. A `t_ns` earlier than the
    /// last update is treated as the same time.
    pub fn update(&mut self, t_ns: u64, meas: &[Measurement], cfg: &TrackConfig) {
        let meas = &meas[..meas.len().min(MAX_MEASUREMENTS)];
        self.predict(t_ns, cfg);
        let any_pair = self.gate(meas, cfg);
        self.assign(meas, any_pair, cfg);
        self.lifecycle(cfg);
        self.birth(meas, cfg);
    }

    /// Phase 1: every track predicted to `t_ns` (process noise of its class).
    fn predict(&mut self, t_ns: u64, cfg: &TrackConfig) {
        let dt_s = match self.t_ns {
            Some(prev) if t_ns > prev => (t_ns - prev) as f64 * 1e-9,
            _ => 0.0,
        };
        self.t_ns = Some(self.t_ns.map_or(t_ns, |p| p.max(t_ns)));
        self.t_first_ns.get_or_insert(t_ns);
        for s in &mut self.slots {
            let accel = if prior_class(s, cfg).is_vehicle() {
                cfg.motion.vehicle_accel_std_mps2
            } else {
                cfg.motion.accel_std_mps2
            };
            s.kf.predict(dt_s, accel as f64);
        }
    }

    /// Phase 2: the cost of every (track, measurement) pair ([`gate::pair_cost`], `FORBIDDEN`
    /// outside the gates) into `self.cost`; true when any pair is allowed.
    fn gate(&mut self, meas: &[Measurement], cfg: &TrackConfig) -> bool {
        let nm = meas.len();
        self.meas_taken[..nm].fill(false);
        let mut any_pair = false;
        for (i, s) in self.slots.iter().enumerate() {
            for (j, m) in meas.iter().enumerate() {
                self.cost[i * nm + j] = match gate::pair_cost(s, m, cfg) {
                    Some(c) => {
                        any_pair = true;
                        c
                    }
                    None => FORBIDDEN,
                };
            }
        }
        any_pair
    }

    /// Phase 3: every track's hit flag shifted in as a miss, then the optimal assignment of the
    /// allowed pairs; each assigned track is updated with its measurement ([`Slot::hit`]).
    fn assign(&mut self, meas: &[Measurement], any_pair: bool, cfg: &TrackConfig) {
        let (nt, nm) = (self.slots.len(), meas.len());
        // Bit 0 of `history` becomes this update's hit flag.
        for s in &mut self.slots {
            s.history <<= 1;
            s.sources = 0;
        }
        if !(any_pair && nt > 0 && nm > 0) {
            return;
        }
        let cost = &self.cost[..nt * nm];
        let Ok(assign) = self.lsap.solve(nt, nm, cost) else {
            return;
        };
        for (i, &j) in assign.iter().enumerate() {
            if j == UNASSIGNED || cost[i * nm + j] >= FORBIDDEN {
                continue;
            }
            if self.slots[i].hit(&meas[j], cfg) {
                self.meas_taken[j] = true;
            }
        }
    }

    /// Phase 4: misses, camera chances, confirmation (ids from the id counter), deletion, then
    /// the removal of duplicates ([`Tracker::merge_duplicates`]).
    fn lifecycle(&mut self, cfg: &TrackConfig) {
        let next_id = &mut self.next_id;
        let (view, radar_up) = (self.camera_view, self.radar_up);
        self.slots
            .retain_mut(|s| s.survives(view.as_ref(), radar_up, next_id, cfg));
        self.merge_duplicates(cfg);
    }

    /// Coalescence: a confirmed track that shadows an older one (same place, same motion,
    /// compatible class) for `merge.updates` updates is a duplicate — another scatterer of
    /// the same body, or a camera placement of an object the radar already tracks.
    fn merge_duplicates(&mut self, cfg: &TrackConfig) {
        if cfg.merge.updates == 0 {
            return;
        }
        for i in 0..self.slots.len() {
            let s = &self.slots[i];
            if !s.confirmed {
                continue;
            }
            let (p, v) = (s.kf.position(), s.kf.velocity());
            let shadowing = self.slots.iter().any(|o| {
                if !o.confirmed || o.id >= s.id || !o.class.compatible(s.class) {
                    return false;
                }
                // Faster than a pedestrian: a vehicle, whatever the class says.
                let fast = cfg.motion.vehicle_speed_mps > 0.0
                    && v.norm().max(o.kf.velocity().norm()) > cfg.motion.vehicle_speed_mps as f64;
                let lim = if fast || o.class.is_vehicle() || s.class.is_vehicle() {
                    cfg.merge.distance_vehicle_m
                } else {
                    cfg.merge.distance_m
                } as f64;
                (o.kf.position() - p).norm() < lim
                    && (o.kf.velocity() - v).norm() < cfg.merge.velocity_mps as f64
            });
            let s = &mut self.slots[i];
            s.shadow = if shadowing { s.shadow + 1 } else { 0 };
        }
        self.slots.retain(|s| s.shadow < cfg.merge.updates);
    }

    /// Phase 5: a tentative track for every unassigned measurement that no held track explains
    /// ([`Slot::explains`]), while there is room (else counted in `births_dropped`).
    fn birth(&mut self, meas: &[Measurement], cfg: &TrackConfig) {
        let learning = self.learning(cfg);
        for (j, m) in meas.iter().enumerate() {
            if self.meas_taken[j] || !(m.x.is_finite() && m.y.is_finite()) {
                continue;
            }
            if self.slots.iter().any(|s| s.explains(m, cfg)) {
                continue;
            }
            if self.slots.len() >= self.capacity {
                self.births_dropped += 1;
                continue;
            }
            let mut s = Slot::born(m, cfg);
            s.born_learning = learning;
            if cfg.lifecycle.confirm_hits <= 1 {
                s.confirmed = true;
                s.id = self.next_id;
                self.next_id += 1;
            }
            self.slots.push(s);
        }
    }

    /// Whether the clutter map is still learning the static scene (its first
    /// `clutter.min_presence_s` + 1 s, or always without a clutter map): a radar track must
    /// show it moves before it is published.
    fn learning(&self, cfg: &TrackConfig) -> bool {
        let warm_ns = ((cfg.clutter.min_presence_s as f64 + 1.0) * 1e9) as u64;
        cfg.clutter.min_presence_s <= 0.0
            || self
                .t_ns
                .unwrap_or(0)
                .saturating_sub(self.t_first_ns.unwrap_or(0))
                < warm_ns
    }

    /// Writes the confirmed tracks (missed at most `lifecycle.output_max_misses` times in a row), sorted by
    /// id, into `out.tracks` and sets `out.tracker`, `out.count`, `out.overflow`,
    /// `out.t_update_ns`. Leaves `out.frame` and `out.flags` alone.
    pub fn write(&self, out: &mut Tracks, cfg: &TrackConfig) {
        out.clear();
        out.tracker = self.kind as u32;
        out.t_update_ns = self.t_ns.unwrap_or(0);
        // Until the clutter map has learned the static scene (or always, without one), a
        // track must show it moves; so must one born while it was learning, after too (a
        // static reflector tracked before the map knew it).
        let learning = self.learning(cfg);
        for s in &self.slots {
            if !s.confirmed || s.misses > cfg.lifecycle.output_max_misses {
                continue;
            }
            if s.camera_hits == 0 && s.hits < cfg.lifecycle.radar_only_min_hits {
                continue;
            }
            if cfg.static_tracks.hide
                && (learning || s.born_learning)
                && !s.moving
                && s.camera_hits == 0
                && s.doppler_hits > 0
            {
                continue;
            }
            // Never measured by a radar that could have seen it: a camera placement of an
            // object the radar tracks elsewhere (a duplicate), or a camera false positive.
            if self.hide_radar_only_after > 0
                && cfg.fusion.first_radar_within > 0
                && s.radar_hits == 0
                && s.radar_chances >= cfg.fusion.first_radar_within
            {
                continue;
            }
            if self.hide_radar_only_after > 0 {
                // Never seen by a camera that could have seen it: a radar ghost until shown
                // otherwise.
                if s.camera_hits == 0
                    && cfg.fusion.first_camera_within > 0
                    && s.camera_chances >= cfg.fusion.first_camera_within
                {
                    continue;
                }
                // Recently unseen by a camera that could see it (e.g. a track that slid from an
                // object onto a reflector).
                let n = s.cam_n.min(32);
                let mask = if n >= 32 { u32::MAX } else { (1u32 << n) - 1 };
                let recent_hits = (s.cam_hist & mask).count_ones();
                // ... unless the radar is measuring it moving: a reflector stands still (a car
                // at the image edge, whose clipped boxes miss the pairing gate, is not one).
                let max_v = cfg.fusion.min_camera_ratio_max_speed_mps as f64;
                let radar_moving = max_v > 0.0
                    && s.last_sources & Track::SRC_RADAR != 0
                    && s.kf.velocity().norm() > max_v;
                if n >= self.hide_radar_only_after.min(32)
                    && (recent_hits as f32) < cfg.fusion.min_camera_ratio * n as f32
                    && !radar_moving
                {
                    continue;
                }
            }
            // Standing still on static radar hits alone: a track that slid onto a reflector
            // the clutter map does not hold (a weak one, seen now and then), whenever born.
            if cfg.static_tracks.hide
                && cfg.static_tracks.still_hits > 0
                && s.still_hits >= cfg.static_tracks.still_hits
                && s.kf.velocity().norm() < cfg.static_tracks.still_max_speed_mps as f64
            {
                continue;
            }
            let (p, v) = (s.kf.position(), s.kf.velocity());
            let pc = s.kf.position_cov();
            out.push(Track {
                id: s.id,
                x_m: p.x as f32,
                y_m: p.y as f32,
                vx_mps: v.x as f32,
                vy_mps: v.y as f32,
                pos_std_m: (0.5 * (pc[(0, 0)] + pc[(1, 1)])).max(0.0).sqrt() as f32,
                hits: s.hits,
                misses: s.misses,
                class: s.class as u8,
                state: if s.misses == 0 {
                    TrackState::Confirmed as u8
                } else {
                    TrackState::Coasting as u8
                },
                sources: s.sources,
                reserved: 0,
            });
        }
        let n = (out.count as usize).min(out.tracks.len());
        out.tracks[..n].sort_unstable_by_key(|t| t.id);
    }
}

/// The class whose process noise a track gets: its voted class, or a
/// car for a track of unknown class faster than `motion.vehicle_speed_mps` (no camera class yet, as
/// before the first calibration or through a camera outage of a track born in it).
fn prior_class(s: &Slot, cfg: &TrackConfig) -> ObjectClass {
    if s.class == ObjectClass::Unknown
        && cfg.motion.vehicle_speed_mps > 0.0
        && s.kf.velocity().norm() > cfg.motion.vehicle_speed_mps as f64
    {
        ObjectClass::Car
    } else {
        s.class
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radar(x: f64, y: f64) -> Measurement {
        Measurement::isotropic(x, y, 0.2, ObjectClass::Unknown, Track::SRC_RADAR)
    }

    const DT: u64 = 33_333_333;

    #[test]
    fn confirms_after_m_of_n_and_deletes_after_k_misses() {
        let mut cfg = TrackConfig::default();
        // M-of-N alone (the radar-only output threshold has its own test).
        cfg.lifecycle.radar_only_min_hits = 0;
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        for i in 0..2u64 {
            t.update(i * DT, &[radar(0.0, 10.0)], &cfg);
        }
        t.write(&mut out, &cfg);
        assert_eq!(out.count, 0, "tentative after 2 hits");
        t.update(2 * DT, &[radar(0.0, 10.0)], &cfg);
        t.write(&mut out, &cfg);
        assert_eq!(out.count, 1);
        assert_eq!(out.as_slice()[0].id, 1);
        // Misses: coasting, then hidden, then deleted after K.
        let mut k = 3u64;
        t.update(k * DT, &[], &cfg);
        t.write(&mut out, &cfg);
        assert_eq!(out.as_slice()[0].state, TrackState::Coasting as u8);
        while !t.is_empty() {
            k += 1;
            t.update(k * DT, &[], &cfg);
            assert!(k < 100);
        }
        // 3 hits then misses; the early rule (5 misses, ratio 3/8 < 0.5) deletes it after 5.
        assert_eq!(k - 2, cfg.lifecycle.early_delete_misses as u64);
    }

    #[test]
    fn long_lived_track_survives_k_misses_then_dies() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut k = 0u64;
        for _ in 0..40 {
            t.update(k * DT, &[radar(0.0, 10.0)], &cfg);
            k += 1;
        }
        let mut misses = 0;
        while !t.is_empty() {
            t.update(k * DT, &[], &cfg);
            k += 1;
            misses += 1;
        }
        // 40 hits: established, so it may coast `lifecycle.max_misses_established`, unless it becomes
        // "mostly misses" first (hits / age below `lifecycle.early_delete_hit_ratio`).
        assert!(40 >= cfg.lifecycle.established_hits);
        let early = (1..)
            .find(|&m| {
                m >= cfg.lifecycle.early_delete_misses
                    && (40.0 / (40 + m) as f32) < cfg.lifecycle.early_delete_hit_ratio
            })
            .unwrap();
        assert_eq!(
            misses,
            (cfg.lifecycle.max_misses_established + 1).min(early)
        );
        assert!(misses > cfg.lifecycle.max_misses + 1);
    }

    #[test]
    fn clutter_never_confirms_and_ids_are_not_reused() {
        let mut cfg = TrackConfig::default();
        // M-of-N alone (the radar-only output threshold has its own test).
        cfg.lifecycle.radar_only_min_hits = 0;
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        // A blip every third frame at a new place never gets 3 hits in 5.
        for i in 0..30u64 {
            let m = if i % 3 == 0 {
                vec![radar(-20.0 + 4.0 * i as f64, 5.0)]
            } else {
                vec![]
            };
            t.update(i * DT, &m, &cfg);
            t.write(&mut out, &cfg);
            assert_eq!(out.count, 0);
        }
        // Object A lives and dies, object B appears: B gets id 2.
        let mut k = 30u64;
        for _ in 0..5 {
            t.update(k * DT, &[radar(0.0, 10.0)], &cfg);
            k += 1;
        }
        for _ in 0..40 {
            t.update(k * DT, &[], &cfg);
            k += 1;
        }
        for _ in 0..5 {
            t.update(k * DT, &[radar(0.0, 10.0)], &cfg);
            k += 1;
        }
        t.write(&mut out, &cfg);
        assert_eq!(out.as_slice().len(), 1);
        assert_eq!(out.as_slice()[0].id, 2);
    }

    /// Confirmed ids of a tracker of `generation` fed two objects, one of them dying and a new
    /// one appearing.
    fn ids_of_generation(generation: u64) -> Vec<u64> {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg).with_id_base(id_base(generation));
        let mut out = Tracks::EMPTY;
        let mut ids = Vec::new();
        for k in 0..120u64 {
            let mut m = vec![radar(-5.0, 12.0)];
            if k < 40 {
                m.push(radar(6.0, 20.0));
            } else if k >= 60 {
                m.push(radar(-1.0, 30.0));
            }
            t.update(k * DT, &m, &cfg);
            t.write(&mut out, &cfg);
            ids.extend(out.as_slice().iter().map(|tr| tr.id));
        }
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    #[test]
    fn two_generations_never_share_an_id() {
        let (g0, g1, g2) = (
            ids_of_generation(0),
            ids_of_generation(1),
            ids_of_generation(2),
        );
        assert_eq!(
            g0,
            vec![1, 2, 3],
            "generation 0 (and the offline replay) starts at 1"
        );
        assert_eq!(g1, vec![1_000_000_001, 1_000_000_002, 1_000_000_003]);
        assert!(g2.iter().all(|id| !g0.contains(id) && !g1.contains(id)));
        // Absurd generations saturate instead of overflowing.
        assert_eq!(
            id_base(u64::MAX),
            id_base(u64::MAX / IDS_PER_GENERATION - 1)
        );
        assert!(
            id_base(u64::MAX)
                .checked_add(IDS_PER_GENERATION - 1)
                .is_some()
        );
    }

    #[test]
    fn class_is_the_majority_of_camera_labelled_hits() {
        let mut cfg = TrackConfig::default();
        cfg.gate.category_check = false;
        let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
        let classes = [
            ObjectClass::Unknown,
            ObjectClass::Car,
            ObjectClass::Truck,
            ObjectClass::Car,
            ObjectClass::Unknown,
            ObjectClass::Truck,
            ObjectClass::Car,
        ];
        for (i, c) in classes.iter().enumerate() {
            let m = Measurement::isotropic(0.0, 10.0, 0.3, *c, Track::SRC_CAMERA);
            t.update(i as u64 * DT, &[m], &cfg);
        }
        let mut out = Tracks::EMPTY;
        t.write(&mut out, &cfg);
        assert_eq!(out.as_slice()[0].class, ObjectClass::Car as u8);
    }

    /// RadarYOLO's class on radar-only hits: the radar tracker's track takes the voted class,
    /// and with the category check a detection of another class does not update it.
    #[test]
    fn radar_only_hits_with_a_learned_class_vote_and_are_gated_by_it() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let person =
            |y: f64| Measurement::isotropic(0.0, y, 0.2, ObjectClass::Person, Track::SRC_RADAR);
        for i in 0..20u64 {
            t.update(i * DT, &[person(10.0 + 0.01 * i as f64)], &cfg);
        }
        let mut out = Tracks::EMPTY;
        t.write(&mut out, &cfg);
        assert_eq!(out.as_slice().len(), 1);
        assert_eq!(out.as_slice()[0].class, ObjectClass::Person as u8);
        let id = out.as_slice()[0].id;
        // A car detection 1.2 m beside the person (a loose one: inside the 3 m gate and the χ²
        // gate of the person track) starts its own track; without the category check the
        // person track explains it and no car track is born.
        for i in 20..40u64 {
            let car = Measurement::isotropic(1.2, 10.2, 1.0, ObjectClass::Car, Track::SRC_RADAR);
            t.update(i * DT, &[person(10.0 + 0.01 * i as f64), car], &cfg);
        }
        t.write(&mut out, &cfg);
        let person_track = out.as_slice().iter().find(|tr| tr.id == id).unwrap();
        assert_eq!(person_track.class, ObjectClass::Person as u8);
        assert!(
            out.as_slice()
                .iter()
                .any(|tr| tr.id != id && tr.class == ObjectClass::Car as u8),
            "{:?}",
            out.as_slice()
        );
    }

    fn identity_view() -> CameraView {
        // Image (u, v) = ground (x, y): the camera sees 0 ≤ x < 640, 0 ≤ y < 480.
        let c = shm_types::Calibration {
            epoch: 1,
            upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.],
            ..Default::default()
        };
        CameraView::new(&c, 640, 480).unwrap()
    }

    #[test]
    fn radar_only_tracks_are_hidden_once_the_camera_could_have_seen_them() {
        let mut cfg = TrackConfig::default();
        // M-of-N alone (the radar-only output threshold has its own test).
        cfg.lifecycle.radar_only_min_hits = 0;
        let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
        t.set_hide_radar_only_after(cfg.fusion.hide_radar_only_after);
        let mut out = Tracks::EMPTY;
        let visible =
            |out: &Tracks, x: f32| out.as_slice().iter().any(|tr| (tr.x_m - x).abs() < 0.5);
        // Camera down: radar-only tracks are output, in view (x = 1) or not (x = −5).
        for i in 0..10u64 {
            t.update(i * DT, &[radar(1.0, 10.0), radar(-5.0, 10.0)], &cfg);
        }
        t.write(&mut out, &cfg);
        assert!(visible(&out, 1.0) && visible(&out, -5.0));
        // Camera up, it never sees the one in view: hidden after `fusion.first_camera_within`
        // chances; the one outside its view stays.
        t.set_camera_view(Some(identity_view()));
        let cam =
            |x: f64| Measurement::isotropic(x, 12.0, 0.3, ObjectClass::Person, Track::SRC_CAMERA);
        for i in 10..20u64 {
            t.update(
                i * DT,
                &[radar(1.0, 10.0), radar(-5.0, 10.0), cam(5.0)],
                &cfg,
            );
            t.write(&mut out, &cfg);
            let chances = (i - 10 + 1) as u32;
            assert_eq!(
                visible(&out, 1.0),
                chances < cfg.fusion.first_camera_within,
                "frame {i}"
            );
            assert!(visible(&out, -5.0), "frame {i}");
        }
        // The camera-seen person is output.
        assert!(visible(&out, 5.0));
        // The person walks out of the camera's reach but the radar keeps it: recent camera
        // support falls below the ratio and it is hidden, after
        // `fusion.hide_radar_only_after` visible updates at most.
        let mut hidden_at = None;
        for i in 20..80u64 {
            t.update(
                i * DT,
                &[radar(1.0, 10.0), radar(-5.0, 10.0), radar(5.0, 12.0)],
                &cfg,
            );
            t.write(&mut out, &cfg);
            if hidden_at.is_none() && !visible(&out, 5.0) {
                hidden_at = Some(i - 20);
            }
        }
        let n = hidden_at.expect("hidden once the camera stopped confirming it");
        assert!(n <= cfg.fusion.hide_radar_only_after as u64, "{n}");
    }

    #[test]
    fn static_reflectors_are_hidden_until_they_move() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        let det = |x: f64, y: f64, vr: f64| Measurement {
            vr_mps: vr,
            ..radar(x, y)
        };
        for i in 0..20u64 {
            t.update(i * DT, &[det(0.0, 10.0, 0.0), det(5.0, 10.0, 1.0)], &cfg);
        }
        t.write(&mut out, &cfg);
        let xs: Vec<f32> = out.as_slice().iter().map(|tr| tr.x_m.round()).collect();
        assert_eq!(xs, vec![5.0], "only the Doppler-moving one: {xs:?}");
    }

    /// A walker the radar tracks stops on a spot the clutter map does not know: once its last
    /// `static_tracks.still_hits` radar hits were static and its speed fell below
    /// `still_max_speed_mps` it is hidden (its id kept); a moving hit brings it back.
    /// A radar tracker that followed a walker 5 s away from it at 1 m/s (past the clutter
    /// map's learning time), and where the walker is now.
    fn tracker_after_walking_away(cfg: &TrackConfig) -> (Tracker, f64) {
        let mut t = Tracker::new(TrackerKind::Radar, cfg);
        let mut y = 6.0;
        for i in 0..150u64 {
            y += 1.0 / 30.0;
            t.update(i * DT, &[radar_doppler(0.0, y, 0.0, 1.0)], cfg);
        }
        (t, y)
    }

    #[test]
    fn a_track_that_stops_on_static_radar_hits_is_hidden_until_it_moves() {
        let cfg = TrackConfig::default();
        let (mut t, y) = tracker_after_walking_away(&cfg);
        let mut out = Tracks::EMPTY;
        t.write(&mut out, &cfg);
        assert_eq!(out.as_slice().len(), 1, "the walker is output");
        let id = out.as_slice()[0].id;
        // It stops: static hits at one spot.
        let mut hidden_at = None;
        for k in 0..60u64 {
            t.update((150 + k) * DT, &[radar_doppler(0.0, y, 0.0, 0.0)], &cfg);
            t.write(&mut out, &cfg);
            if out.as_slice().is_empty() {
                hidden_at.get_or_insert(k + 1);
            } else {
                assert!(
                    hidden_at.is_none(),
                    "hidden for good once hidden (hit {})",
                    k + 1
                );
            }
        }
        let n = hidden_at.expect("hidden once it stood still on static hits");
        assert!(
            n >= u64::from(cfg.static_tracks.still_hits) && n <= 45,
            "hidden after {n} static hits"
        );
        // It walks on: the first moving hit ends the streak, same id.
        t.update(210 * DT, &[radar_doppler(0.0, y + 0.03, 0.0, 1.0)], &cfg);
        t.write(&mut out, &cfg);
        assert_eq!(
            out.as_slice().iter().map(|tr| tr.id).collect::<Vec<_>>(),
            [id]
        );
        // Off: the stopped track stays output.
        let mut off = cfg;
        off.static_tracks.still_hits = 0;
        let (mut t, y) = tracker_after_walking_away(&off);
        for k in 0..60u64 {
            t.update((150 + k) * DT, &[radar_doppler(0.0, y, 0.0, 0.0)], &off);
        }
        t.write(&mut out, &off);
        assert_eq!(out.as_slice().len(), 1);
    }

    /// A walker crossing the radar's line of sight shows a Doppler near zero for seconds, but
    /// a speed from its positions: it stays output all the way across.
    #[test]
    fn a_walker_crossing_the_line_of_sight_stays_output() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        // Moving away first (latches `moving`), then across at 1.4 m/s, 10 m out.
        for i in 0..60u64 {
            let y = 8.0 + i as f64 / 30.0;
            t.update(i * DT, &[radar_doppler(-6.0, y, 0.0, 1.0)], &cfg);
        }
        let mut static_hits = 0;
        for k in 0..257u64 {
            let x = -6.0 + 1.4 * k as f64 / 30.0;
            let m = radar_doppler(x, 10.0, 1.4, 0.0);
            if m.vr_mps.abs() <= f64::from(cfg.static_tracks.moving_min_radial_mps) {
                static_hits += 1;
            }
            t.update((60 + k) * DT, &[m], &cfg);
            t.write(&mut out, &cfg);
            assert_eq!(out.as_slice().len(), 1, "x = {x:.1}: output");
        }
        assert!(
            static_hits > 2 * cfg.static_tracks.still_hits,
            "the test crosses a zero-Doppler stretch: {static_hits} hits"
        );
    }

    /// The camera-ratio rule hides a track the camera stopped confirming only while it stands
    /// still: a car the radar measures moving (at the image edge, its boxes clipped) stays.
    #[test]
    fn the_camera_ratio_rule_spares_a_track_the_radar_measures_moving() {
        let mut cfg = TrackConfig::default();
        cfg.lifecycle.radar_only_min_hits = 0;
        for (max_v, expect_output) in [(0.5, true), (0.0, false)] {
            cfg.fusion.min_camera_ratio_max_speed_mps = max_v;
            let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
            t.set_hide_radar_only_after(cfg.fusion.hide_radar_only_after);
            t.set_camera_view(Some(identity_view()));
            let mut out = Tracks::EMPTY;
            // Radar and camera together for 1 s, then the radar alone for 3 s, inside the
            // camera's view, moving at 2 m/s along x.
            for i in 0..120u64 {
                let x = 5.0 + 2.0 * i as f64 / 30.0;
                let mut m = radar_doppler(x, 12.0, 2.0, 0.0);
                if i < 30 {
                    m.sources |= Track::SRC_CAMERA;
                    m.class = ObjectClass::Car;
                }
                t.update(i * DT, &[m], &cfg);
            }
            t.write(&mut out, &cfg);
            assert_eq!(
                !out.as_slice().is_empty(),
                expect_output,
                "max speed {max_v}"
            );
        }
    }

    /// A static reflector tracked from the start, before the clutter map has learned it
    /// (`clutter.min_presence_s` + 1 s), stays hidden after learning ends (the start-up leak:
    /// it was published from then on); a walker born in the same seconds is output.
    #[test]
    fn a_static_track_born_while_learning_stays_hidden_after_it() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        let det = |x: f64, y: f64, vr: f64| Measurement {
            vr_mps: vr,
            ..radar(x, y)
        };
        let learn_frames = ((cfg.clutter.min_presence_s as f64 + 1.0) * 30.0) as u64;
        for i in 0..learn_frames + 90 {
            let walker = det(5.0, 10.0 + 0.033 * i as f64, 1.0);
            t.update(i * DT, &[det(0.0, 30.0, 0.0), walker], &cfg);
            t.write(&mut out, &cfg);
            assert!(
                out.as_slice().iter().all(|tr| tr.y_m < 25.0),
                "frame {i}: the reflector at 30 m was published: {:?}",
                out.as_slice()
            );
        }
        assert_eq!(out.as_slice().len(), 1, "the walker");
    }

    /// A radar-only track is output from `lifecycle.radar_only_min_hits` hits on (a ghost
    /// lasting 8 frames never is); a camera-confirmed one at confirmation.
    #[test]
    fn radar_only_tracks_need_more_hits_than_camera_confirmed_ones() {
        let cfg = TrackConfig::default();
        assert!(cfg.lifecycle.radar_only_min_hits > cfg.lifecycle.confirm_hits);
        let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
        let mut out = Tracks::EMPTY;
        let cam = Measurement::isotropic(-5.0, 10.0, 0.3, ObjectClass::Person, Track::SRC_CAMERA);
        let (mut radar_first, mut camera_first) = (None, None);
        for i in 0..20u64 {
            // The ghost at x = 5 lives 8 frames; the radar object at x = 0 stays.
            let mut m = vec![radar(0.0, 10.0), cam];
            if (2..10).contains(&i) {
                m.push(radar(5.0, 10.0));
            }
            t.update(i * DT, &m, &cfg);
            t.write(&mut out, &cfg);
            let seen = |x: f32| out.as_slice().iter().any(|tr| (tr.x_m - x).abs() < 0.5);
            assert!(!seen(5.0), "frame {i}: the short ghost was output");
            if seen(0.0) && radar_first.is_none() {
                radar_first = Some(i + 1);
            }
            if seen(-5.0) && camera_first.is_none() {
                camera_first = Some(i + 1);
            }
        }
        assert_eq!(camera_first, Some(cfg.lifecycle.confirm_hits as u64));
        assert_eq!(radar_first, Some(cfg.lifecycle.radar_only_min_hits as u64));
    }

    /// Fusion: a camera-placed track that a working radar never measures (a duplicate of an
    /// object the radar tracks elsewhere, a camera false positive) is hidden after
    /// `fusion.first_radar_within` radar chances; while the radar is down it is output.
    #[test]
    fn camera_only_fusion_tracks_need_the_radar_while_it_works() {
        let mut cfg = TrackConfig::default();
        cfg.lifecycle.radar_only_min_hits = 0;
        let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
        t.set_hide_radar_only_after(cfg.fusion.hide_radar_only_after);
        t.set_camera_view(Some(identity_view()));
        let mut out = Tracks::EMPTY;
        let cam =
            |x: f64| Measurement::isotropic(x, 12.0, 0.3, ObjectClass::Person, Track::SRC_CAMERA);
        let fused = |x: f64| Measurement {
            sources: Track::SRC_RADAR | Track::SRC_CAMERA,
            ..cam(x)
        };
        let seen = |out: &Tracks, x: f32| out.as_slice().iter().any(|tr| (tr.x_m - x).abs() < 0.5);
        // Radar down: camera-only tracks are output.
        t.set_radar_up(false);
        for i in 0..10u64 {
            t.update(i * DT, &[cam(2.0)], &cfg);
        }
        t.write(&mut out, &cfg);
        assert!(seen(&out, 2.0));
        // Radar up: the camera-only one goes once the radar had its chances; the fused one stays.
        t.set_radar_up(true);
        for i in 10..30u64 {
            t.update(i * DT, &[cam(2.0), fused(6.0)], &cfg);
            t.write(&mut out, &cfg);
            let chances = (i - 10 + 1) as u32;
            assert_eq!(
                seen(&out, 2.0),
                chances < cfg.fusion.first_radar_within,
                "frame {i}"
            );
        }
        assert!(seen(&out, 6.0));
    }

    fn radar_doppler(x: f64, y: f64, vx: f64, vy: f64) -> Measurement {
        let r = (x * x + y * y).sqrt();
        Measurement {
            vr_mps: (x * vx + y * vy) / r,
            ..radar(x, y)
        }
    }

    /// A walker at x = 0.4 walks away from the radar at 1 m/s; from 1.5 s to 2.5 s its own
    /// detection is lost (a car crossing in front at 3.5 m/s masks it) and the car's detection
    /// passes within a metre of the walker's prediction. Returns the walker's track ids before
    /// and after, and the farthest the walker's track strays from the walker meanwhile.
    fn walker_behind_crossing_car(cfg: &TrackConfig) -> (u64, u64, f64) {
        let mut t = Tracker::new(TrackerKind::Radar, cfg);
        let mut out = Tracks::EMPTY;
        let walker = |s: f64| (0.4, 13.0 + s);
        let (mut before, mut after, mut stray) = (0, 0, 0.0f64);
        for i in 0..120u64 {
            let s = i as f64 / 30.0;
            let (wx, wy) = walker(s);
            let m = if !(1.5..2.5).contains(&s) {
                radar_doppler(wx, wy, 0.0, 1.0)
            } else {
                // The car's nearest scatterer, just beyond the walker, moving across.
                radar_doppler(-1.75 + 3.5 * (s - 1.5), wy + 0.8, 3.5, 0.0)
            };
            t.update(i * DT, &[m], cfg);
            t.write(&mut out, cfg);
            let dist = |tr: &Track| (tr.x_m as f64 - wx).hypot(tr.y_m as f64 - wy);
            let tracks = out.as_slice();
            if i == 44 {
                before = tracks
                    .iter()
                    .min_by(|a, b| dist(a).total_cmp(&dist(b)))
                    .map_or(0, |tr| tr.id);
            } else if i > 44
                && let Some(tr) = tracks.iter().find(|tr| tr.id == before)
            {
                stray = stray.max(dist(tr));
            }
            if i == 119 {
                after = tracks
                    .iter()
                    .min_by(|a, b| dist(a).total_cmp(&dist(b)))
                    .map_or(0, |tr| tr.id);
            }
        }
        (before, after, stray)
    }

    #[test]
    fn doppler_keeps_a_walker_off_a_passing_car() {
        let cfg = TrackConfig::default();
        let (before, after, stray) = walker_behind_crossing_car(&cfg);
        assert!(before > 0);
        assert_eq!(before, after, "walker's id changed");
        assert!(stray < 0.5, "walker's track strayed {stray} m");
        // Position only (the paper's model): the car drags the walker's track away.
        let mut plain = cfg;
        plain.motion.doppler_std_mps = 0.0;
        plain.gate.chi2 = 0.0;
        let (_, _, stray) = walker_behind_crossing_car(&plain);
        assert!(
            stray > 1.0,
            "without Doppler the car should drag the track ({stray} m)"
        );
    }

    /// Max distance (m) of the walker's track from the walker while a car drives through it
    /// head-on (its Doppler −8 m/s), the walker unseen meanwhile; position-only association,
    /// so only `gate.person_max_radial_mps` keeps the car's detections off the person track.
    fn person_track_stray_with_oncoming_car(cfg: &TrackConfig) -> f64 {
        let mut plain = *cfg;
        plain.motion.doppler_std_mps = 0.0;
        plain.gate.chi2 = 0.0;
        let cfg = &plain;
        let mut t = Tracker::new(TrackerKind::Radar, cfg);
        let mut out = Tracks::EMPTY;
        let person = |x: f64, y: f64, vy: f64| Measurement {
            class: ObjectClass::Person,
            ..radar_doppler(x, y, 0.0, vy)
        };
        let mut id = None;
        let mut stray = 0.0f64;
        for i in 0..120u64 {
            let s = i as f64 / 30.0;
            let wy = 10.0 + s;
            let m = if (2.0..2.5).contains(&s) {
                // Walker occluded; the car's detection closes through its position.
                radar_doppler(0.3, 14.5 - 8.0 * (s - 2.0), 0.0, -8.0)
            } else {
                person(0.0, wy, 1.0)
            };
            t.update(i * DT, &[m], cfg);
            t.write(&mut out, cfg);
            let near = |tr: &&Track| (tr.x_m as f64).hypot(tr.y_m as f64 - wy) < 1.0;
            if i == 50 {
                id = out.as_slice().iter().find(near).map(|tr| tr.id);
            } else if let Some(tr) = out.as_slice().iter().find(|tr| Some(tr.id) == id) {
                stray = stray.max((tr.x_m as f64).hypot(tr.y_m as f64 - wy));
            }
        }
        assert!(id.is_some(), "the walker is tracked before the car comes");
        stray
    }

    #[test]
    fn a_person_track_does_not_take_an_oncoming_cars_detections() {
        let cfg = TrackConfig::default();
        let stray = person_track_stray_with_oncoming_car(&cfg);
        assert!(stray < 0.6, "the person track strayed {stray} m");
        let mut off = cfg;
        off.gate.person_max_radial_mps = 0.0;
        let stray = person_track_stray_with_oncoming_car(&off);
        assert!(
            stray > 1.0,
            "without the limit the car drags it ({stray} m)"
        );
    }

    #[test]
    fn a_walker_turning_round_keeps_its_track() {
        // Away at 1 m/s for 2 s, then straight back: the Doppler flips from +1 to −1 at once.
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        let mut out = Tracks::EMPTY;
        for i in 0..120u64 {
            let s = i as f64 / 30.0;
            let (y, vy) = if s < 2.0 {
                (10.0 + s, 1.0)
            } else {
                (14.0 - s, -1.0)
            };
            t.update(i * DT, &[radar_doppler(0.0, y, 0.0, vy)], &cfg);
        }
        t.write(&mut out, &cfg);
        let tr = out.as_slice();
        assert_eq!(tr.len(), 1, "{tr:?}");
        assert_eq!(tr[0].id, 1);
        assert!((tr[0].vy_mps + 1.0).abs() < 0.2, "{:?}", tr[0]);
    }

    #[test]
    fn a_camera_biased_track_meets_its_radar_detections_again() {
        // Tracked on the camera alone (placed 1.6 m too far, σ 0.4 m), then the radar returns
        // with the true position: the same track takes it, no new one is born.
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Fusion, &cfg);
        let cam = |y: f64| {
            Measurement::isotropic(2.0, y + 1.6, 0.4, ObjectClass::Person, Track::SRC_CAMERA)
        };
        for i in 0..90u64 {
            let s = i as f64 / 30.0;
            t.update(i * DT, &[cam(15.0 + s)], &cfg);
        }
        for i in 90..120u64 {
            let s = i as f64 / 30.0;
            let m = Measurement {
                class: ObjectClass::Person,
                sources: Track::SRC_RADAR | Track::SRC_CAMERA,
                ..radar_doppler(2.0, 15.0 + s, 0.0, 1.0)
            };
            t.update(i * DT, &[m], &cfg);
        }
        let mut out = Tracks::EMPTY;
        t.write(&mut out, &cfg);
        let tr = out.as_slice();
        assert_eq!(tr.len(), 1, "{tr:?}");
        assert_eq!(tr[0].id, 1);
        assert!((tr[0].y_m as f64 - 19.0).abs() < 0.5, "{:?}", tr[0]);
    }

    /// A car (class from its first, camera-labelled hits) crosses at 16 m and 3.5 m/s; then the
    /// radar alone sees it, each frame at its front or its rear corner, 4 m apart. Returns the
    /// RMS error of the car track's velocity over the last two seconds, the largest distance of
    /// it from the car's centre there, and the most tracks reported at once.
    fn car_seen_at_either_end(cfg: &TrackConfig) -> (f64, f64, usize) {
        let mut t = Tracker::new(TrackerKind::Fusion, cfg);
        let mut out = Tracks::EMPTY;
        let (mut sq, mut n, mut worst, mut most) = (0.0, 0, 0.0f64, 0);
        let mut lcg = 12345u32;
        for i in 0..120u64 {
            let s = i as f64 / 30.0;
            let cx = -6.0 + 3.5 * s;
            let m = if i < 15 {
                Measurement::isotropic(
                    cx,
                    15.3,
                    0.3,
                    ObjectClass::Car,
                    Track::SRC_RADAR | Track::SRC_CAMERA,
                )
            } else {
                lcg = lcg.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let end = if (lcg >> 16) & 1 == 0 { 1.8 } else { -2.2 };
                radar_doppler(cx + end, 15.1, 3.5, 0.0)
            };
            t.update(i * DT, &[m], cfg);
            t.write(&mut out, cfg);
            let tracks = out.as_slice();
            most = most.max(tracks.len());
            if i >= 60 {
                let d = |tr: &Track| (tr.x_m as f64 - cx).hypot(tr.y_m as f64 - 16.0);
                let Some(tr) = tracks.iter().min_by(|a, b| d(a).total_cmp(&d(b))) else {
                    return (f64::INFINITY, f64::INFINITY, most);
                };
                sq += (tr.vx_mps as f64 - 3.5).powi(2) + (tr.vy_mps as f64).powi(2);
                n += 1;
                worst = worst.max(d(tr));
            }
        }
        ((sq / n as f64).sqrt(), worst, most)
    }

    #[test]
    fn a_car_seen_at_either_end_keeps_its_speed() {
        let cfg = TrackConfig::default();
        let (v_err, worst, most) = car_seen_at_either_end(&cfg);
        assert!(
            v_err < 0.4 && worst < 1.5 && most == 1,
            "{v_err} m/s, {worst} m, {most} tracks"
        );
        // As a point target the filter follows each jump: the corners become tracks of their
        // own (or the one track's speed is off).
        let mut point = cfg;
        point.priors.radar_outline_std_m.car_m = 0.0;
        let (v_err_point, _, most_point) = car_seen_at_either_end(&point);
        eprintln!(
            "outline: {v_err:.2} m/s, {worst:.2} m, {most} tracks; point: {v_err_point:.2} m/s, {most_point} tracks"
        );
        assert!(
            most_point > 1 || v_err_point > 2.0 * v_err,
            "{most_point} tracks, {v_err_point} m/s"
        );
    }

    #[test]
    fn follows_two_targets_and_reports_velocity() {
        let cfg = TrackConfig::default();
        let mut t = Tracker::new(TrackerKind::Radar, &cfg);
        for i in 0..60u64 {
            let s = i as f64 / 30.0;
            t.update(
                i * DT,
                &[radar(-5.0 + 1.0 * s, 10.0), radar(5.0, 15.0 - 2.0 * s)],
                &cfg,
            );
        }
        let mut out = Tracks::EMPTY;
        t.write(&mut out, &cfg);
        let tr = out.as_slice();
        assert_eq!(tr.len(), 2);
        assert!((tr[0].vx_mps - 1.0).abs() < 0.2, "{:?}", tr[0]);
        assert!((tr[1].vy_mps + 2.0).abs() < 0.2, "{:?}", tr[1]);
    }
}
