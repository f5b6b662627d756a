//! `rcmot-fleet`: one site picture from the tracks of many rigs (docs/fleet.md).
//!
//! Each rig's radar stands at a known pose in the site frame ([`rcmot_net::RigPose`]). The
//! [`FleetTracker`] takes every rig's track lists as they arrive (rig frame, stamped with the
//! rig's clock), places them in the site frame at their own stamp (time alignment: a rig's
//! tracks are predicted to the common update time with their velocity), and keeps **global
//! tracks**:
//!
//! - a rig track that is already linked to a global track (same rig, same local id) updates it;
//!   a link whose positions drifted apart beyond [`FleetSection::break_gate_m`] is broken (the
//!   rig's tracker swapped ids);
//! - an unlinked rig track is associated with the nearest global track that no other live
//!   track of the same rig holds, by the Mahalanobis distance of the two position estimates
//!   (variances: the rig track's `pos_std_m²` plus the global track's, grown while it coasts),
//!   gated by χ²(2) and a metre bound; otherwise it starts a new global track;
//! - the global state is the inverse-variance weighted mean of its live contributions, each
//!   predicted to the update time (track-to-track fusion without cross-covariances: each rig's
//!   estimate is treated as independent);
//! - a global track that no rig holds any more coasts on its last state for
//!   [`FleetSection::coast_s`] (the gap between two adjacent fields of view) and is picked up by
//!   the next rig's track within the grown gate, so its global id survives the hand-off;
//! - two global tracks that stay closer than [`FleetSection::merge_m`] for
//!   [`FleetSection::merge_updates`] updates are merged into the older id;
//! - per rig, the age of its stamps on arrival (site clock − rig stamp) is watched: a rig whose
//!   stamps come from the future or are older than [`FleetSection::max_age_ms`] is flagged
//!   (`rigs_clock_suspect`, a warning, the status report) and aligned by its arrival time
//!   instead.
//!
//! Global ids are never reused. [`FleetTracker::update`] allocates nothing once warm (its
//! vectors keep their capacity).
//!
//! ```
//! use rcmot_fleet::{FleetTracker, FleetSection, RigSection};
//! use shm_types::{Track, Tracks, SiteTracks};
//! let rigs = vec![RigSection::at("a", 0.0, 0.0, 0.0), RigSection::at("b", 10.0, 0.0, 0.0)];
//! let cfg = FleetSection { min_updates: 1, ..Default::default() }; // publish at once
//! let mut fleet = FleetTracker::new(cfg, &rigs);
//! let mut list = Box::new(Tracks::EMPTY);
//! list.push(Track { id: 1, x_m: 5.0, y_m: 10.0, pos_std_m: 0.3, state: 1, ..Default::default() });
//! fleet.on_tracks(0, &list, 1_000_000_000, 1_000_000_000);
//! let mut other = Box::new(Tracks::EMPTY);
//! other.push(Track { id: 9, x_m: -5.0, y_m: 10.1, pos_std_m: 0.3, state: 1, ..Default::default() });
//! fleet.on_tracks(1, &other, 1_000_000_000, 1_000_000_000);
//! let mut out = Box::new(rcmot_fleet::empty_site_tracks());
//! fleet.update(1_000_000_000, &mut out);
//! assert_eq!(out.count, 1, "one object seen by both rigs");
//! assert_eq!(out.tracks[0].rig_count, 2);
//! ```

#![warn(missing_docs)]

use std::collections::HashMap;
use std::path::PathBuf;

use rcmot_config::{Invalid, Validate};
use rcmot_net::{RigPose, ZenohSection, keys};
use serde::{Deserialize, Serialize};
use shm_types::{FrameHeader, SiteTrack, SiteTracks, TrackState, Tracks};

/// Most rigs of one site (bits of a `u32`).
pub const MAX_RIGS: usize = 32;

/// χ² quantile of 2 degrees of freedom at 99 %.
const CHI2_2DOF_99: f64 = 9.21;

fn d_update() -> u64 {
    33
}
fn d_min_gate() -> f64 {
    3.0
}
fn d_max_gate() -> f64 {
    6.0
}
fn d_break() -> f64 {
    8.0
}
fn d_coast() -> f64 {
    2.5
}
fn d_stale() -> f64 {
    0.4
}
fn d_merge() -> f64 {
    2.5
}
fn d_report_coast() -> f64 {
    0.15
}
fn d_min_updates() -> u32 {
    8
}
fn d_merge_updates() -> u32 {
    5
}
fn d_max_age() -> u64 {
    1000
}
fn d_future() -> u64 {
    50
}
fn d_accel() -> f64 {
    2.0
}
fn d_nominal_latency() -> u64 {
    20
}
fn d_range_std() -> f64 {
    0.03
}

/// The `[fleet]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetSection {
    /// Site name.
    #[serde(default)]
    pub site: String,
    /// Period of the site update and of its publication (ms).
    #[serde(default = "d_update")]
    pub update_period_ms: u64,
    /// Association gate: at least this many metres (on top of the χ²(2) 99 % gate).
    #[serde(default = "d_min_gate")]
    pub min_gate_m: f64,
    /// Association gate: never more than this many metres; along the direction of motion of a
    /// moving object (> 2 m/s) the gate is this wide, since two rigs see opposite faces.
    #[serde(default = "d_max_gate")]
    pub max_gate_m: f64,
    /// A linked rig track farther than this from its global track breaks the link (m).
    #[serde(default = "d_break")]
    pub break_gate_m: f64,
    /// How long a global track no rig holds coasts before it is deleted (s).
    #[serde(default = "d_coast")]
    pub coast_s: f64,
    /// A global track no rig holds is published (as coasting) for this long; it keeps coasting
    /// internally for `coast_s` so that a later rig track can pick up its id (s).
    #[serde(default = "d_report_coast")]
    pub report_coast_s: f64,
    /// A new global track is published once rigs updated it in this many site updates (a rig's
    /// short-lived false track does not reach the site picture).
    #[serde(default = "d_min_updates")]
    pub min_updates: u32,
    /// A rig contribution older than this no longer counts in the fused state (s).
    #[serde(default = "d_stale")]
    pub stale_s: f64,
    /// Two global tracks this close across their direction of motion (m; along it up to
    /// `max_gate_m`) ...
    #[serde(default = "d_merge")]
    pub merge_m: f64,
    /// ... for this many consecutive updates are merged into the older id.
    #[serde(default = "d_merge_updates")]
    pub merge_updates: u32,
    /// Process noise of a coasting track: acceleration standard deviation (m/s²).
    #[serde(default = "d_accel")]
    pub accel_std_mps2: f64,
    /// Clock check: stamps older than this on arrival flag the rig (ms).
    #[serde(default = "d_max_age")]
    pub max_age_ms: u64,
    /// Clock check: stamps more than this in the future flag the rig (ms).
    #[serde(default = "d_future")]
    pub future_tolerance_ms: u64,
    /// Latency assumed for a flagged rig, aligned by arrival time (ms).
    #[serde(default = "d_nominal_latency")]
    pub nominal_latency_ms: u64,
    /// A rig track's positional standard deviation grows by this many metres per metre of range
    /// from its rig's radar (the angular error: 0.03 ≈ 1.7°), added in quadrature to its
    /// `pos_std_m`: far tracks weigh less in the fusion and get wider association gates. 0
    /// turns it off. Chosen on tuning seeds 3–5 (docs/fleet.md).
    #[serde(default = "d_range_std")]
    pub range_std_per_m: f64,
}

impl Default for FleetSection {
    fn default() -> Self {
        Self {
            site: "site".into(),
            update_period_ms: d_update(),
            min_gate_m: d_min_gate(),
            max_gate_m: d_max_gate(),
            break_gate_m: d_break(),
            coast_s: d_coast(),
            report_coast_s: d_report_coast(),
            min_updates: d_min_updates(),
            stale_s: d_stale(),
            merge_m: d_merge(),
            merge_updates: d_merge_updates(),
            accel_std_mps2: d_accel(),
            max_age_ms: d_max_age(),
            future_tolerance_ms: d_future(),
            nominal_latency_ms: d_nominal_latency(),
            range_std_per_m: d_range_std(),
        }
    }
}

fn d_fov() -> f64 {
    60.0
}
fn d_range() -> f64 {
    50.0
}

/// One `[[rigs]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// Rig name (its key expressions `rcmot/<site>/<rig>/...`).
    pub name: String,
    /// Radar position, site x (m).
    pub x_m: f64,
    /// Radar position, site y (m).
    pub y_m: f64,
    /// Boresight yaw from site +y towards +x (degrees).
    pub yaw_deg: f64,
    /// Half-angle of the field of view (degrees): what the rig can see, for reports.
    #[serde(default = "d_fov")]
    pub fov_deg: f64,
    /// Range of the field of view (m).
    #[serde(default = "d_range")]
    pub range_m: f64,
}

impl RigSection {
    /// A rig at `(x_m, y_m)` looking along `yaw_deg`, default field of view.
    pub fn at(name: &str, x_m: f64, y_m: f64, yaw_deg: f64) -> Self {
        Self {
            name: name.into(),
            x_m,
            y_m,
            yaw_deg,
            fov_deg: d_fov(),
            range_m: d_range(),
        }
    }

    /// The radar's pose in the site frame.
    pub fn pose(&self) -> RigPose {
        RigPose {
            x_m: self.x_m,
            y_m: self.y_m,
            yaw_deg: self.yaw_deg,
        }
    }

    /// Whether the site point lies in the rig's field of view.
    pub fn sees(&self, x: f64, y: f64) -> bool {
        let [rx, ry] = self.pose().rig_from_site(x, y);
        ry > 0.0 && rx.atan2(ry).abs() <= self.fov_deg.to_radians() && rx.hypot(ry) < self.range_m
    }
}

/// A fleet config file: `[fleet]`, `[[rigs]]`, `[zenoh]`, optional `status_file`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// The tracker.
    pub fleet: FleetSection,
    /// The rigs.
    pub rigs: Vec<RigSection>,
    /// How to reach Zenoh.
    #[serde(default)]
    pub zenoh: ZenohSection,
    /// A JSON status report rewritten once a second (per rig: messages, ages, clock check).
    #[serde(default)]
    pub status_file: Option<PathBuf>,
}

impl Validate for FleetSection {
    fn validate(&self) -> Result<(), Invalid> {
        keys::validate_name("site", &self.site).map_err(|e| Invalid::new("site", e.to_string()))?;
        if !(1..=10_000).contains(&self.update_period_ms) {
            return Err(Invalid::new("update_period_ms", "must be 1..=10000"));
        }
        for (f, v) in [
            ("min_gate_m", self.min_gate_m),
            ("max_gate_m", self.max_gate_m),
            ("break_gate_m", self.break_gate_m),
            ("coast_s", self.coast_s),
            ("report_coast_s", self.report_coast_s),
            ("stale_s", self.stale_s),
            ("merge_m", self.merge_m),
            ("accel_std_mps2", self.accel_std_mps2),
        ] {
            rcmot_config::check::positive(f, v)?;
        }
        rcmot_config::check::in_range("range_std_per_m", self.range_std_per_m, 0.0, 0.5)?;
        if self.max_gate_m < self.min_gate_m {
            return Err(Invalid::new("max_gate_m", "smaller than min_gate_m"));
        }
        Ok(())
    }
}

impl Validate for FleetConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.fleet.validate().map_err(|e| e.within("fleet"))?;
        self.zenoh.validate().map_err(|e| e.within("zenoh"))?;
        if self.rigs.is_empty() || self.rigs.len() > MAX_RIGS {
            return Err(Invalid::new(
                "rigs",
                format!("1 to {MAX_RIGS} rigs, got {}", self.rigs.len()),
            ));
        }
        for (i, r) in self.rigs.iter().enumerate() {
            let at = format!("rigs[{i}]");
            keys::validate_name("rig", &r.name)
                .map_err(|e| Invalid::new(format!("{at}.name"), e.to_string()))?;
            if self.rigs[..i].iter().any(|o| o.name == r.name) {
                return Err(Invalid::new(
                    format!("{at}.name"),
                    format!("{:?} twice", r.name),
                ));
            }
            r.pose().validate().map_err(|e| e.within(&at))?;
            rcmot_config::check::in_range(&format!("{at}.fov_deg"), r.fov_deg, 1.0, 180.0)?;
            rcmot_config::check::positive(&format!("{at}.range_m"), r.range_m)?;
        }
        Ok(())
    }
}

/// An empty site list (heap it: 10 KiB).
pub fn empty_site_tracks() -> SiteTracks {
    SiteTracks::EMPTY
}

/// One rig's estimate of an object, in the site frame at its own time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Contribution {
    rig: u8,
    local_id: u64,
    t_ns: u64,
    p: [f64; 2],
    v: [f64; 2],
    var: f64,
    class: u8,
}

impl Contribution {
    fn at(&self, t_ns: u64, accel: f64) -> ([f64; 2], f64) {
        let dt = (t_ns as f64 - self.t_ns as f64) * 1e-9;
        let q = 0.5 * accel * dt * dt;
        (
            [self.p[0] + self.v[0] * dt, self.p[1] + self.v[1] * dt],
            self.var + q * q + (0.3 * dt).powi(2),
        )
    }
}

#[derive(Debug, Clone)]
struct Global {
    id: u64,
    contribs: Vec<Contribution>,
    /// Fused state at `t_ns`.
    p: [f64; 2],
    v: [f64; 2],
    var: f64,
    t_ns: u64,
    /// Newest contribution time.
    seen_ns: u64,
    class: u8,
    /// Site updates with at least one live contribution.
    updates: u32,
    /// Updates this track has been within `merge_m` of `near` (the other id).
    near: Option<(u64, u32)>,
    alive: bool,
}

impl Global {
    fn predicted(&self, t_ns: u64, accel: f64) -> ([f64; 2], f64) {
        let dt = (t_ns as f64 - self.t_ns as f64) * 1e-9;
        let dts = dt.max(0.0);
        let q = 0.5 * accel * dts * dts;
        (
            [self.p[0] + self.v[0] * dt, self.p[1] + self.v[1] * dt],
            self.var + q * q + (0.5 * dts).powi(2),
        )
    }
}

/// Clock check of one rig.
#[derive(Debug, Clone, Default)]
struct ClockWatch {
    ages_ms: Vec<f64>,
    next: usize,
    suspect: bool,
    median_ms: f64,
}

const CLOCK_WINDOW: usize = 30;

impl ClockWatch {
    fn observe(&mut self, age_ms: f64, max_age_ms: f64, future_ms: f64) -> Option<bool> {
        if self.ages_ms.len() < CLOCK_WINDOW {
            self.ages_ms.push(age_ms);
        } else {
            self.ages_ms[self.next] = age_ms;
        }
        self.next = (self.next + 1) % CLOCK_WINDOW;
        if self.ages_ms.len() < 5 {
            return None;
        }
        let mut sorted = [0f64; CLOCK_WINDOW];
        let n = self.ages_ms.len();
        sorted[..n].copy_from_slice(&self.ages_ms);
        sorted[..n].sort_by(f64::total_cmp);
        self.median_ms = sorted[n / 2];
        let suspect = self.median_ms < -future_ms || self.median_ms > max_age_ms;
        if suspect != self.suspect {
            self.suspect = suspect;
            return Some(suspect);
        }
        None
    }
}

/// Per-rig counters and clock state, for the status report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RigStatus {
    /// Rig name.
    pub name: String,
    /// Track lists received.
    pub lists: u64,
    /// Track lists refused (stale: older than the rig's previous list).
    pub out_of_order: u64,
    /// Site time of the newest list (ns), 0 = none yet.
    pub last_ns: u64,
    /// Median age of its stamps on arrival over the last 30 lists (ms).
    pub median_age_ms: f64,
    /// The rig's clock looks wrong (see the module docs).
    pub clock_suspect: bool,
    /// Tracks in its newest list.
    pub tracks: u32,
}

/// The fleet tracker (see the module docs).
#[derive(Debug)]
pub struct FleetTracker {
    cfg: FleetSection,
    rigs: Vec<RigSection>,
    globals: Vec<Global>,
    links: HashMap<(u8, u64), u64>,
    next_id: u64,
    clocks: Vec<ClockWatch>,
    status: Vec<RigStatus>,
    seq: u64,
    /// Scratch: (cost, rig-track index, global index).
    pairs: Vec<(f64, usize, usize)>,
    /// Scratch: the rig list in the site frame.
    incoming: Vec<Contribution>,
    taken_rig: Vec<bool>,
    taken_global: Vec<bool>,
    /// Scratch for merging.
    merge_into: Vec<(usize, usize)>,
}

impl FleetTracker {
    /// A tracker for `rigs` (index = position, as in `SiteTrack::rigs` bits).
    pub fn new(cfg: FleetSection, rigs: &[RigSection]) -> Self {
        let n = rigs.len().min(MAX_RIGS);
        Self {
            cfg,
            rigs: rigs[..n].to_vec(),
            globals: Vec::with_capacity(256),
            links: HashMap::with_capacity(1024),
            next_id: 1,
            clocks: vec![ClockWatch::default(); n],
            status: rigs[..n]
                .iter()
                .map(|r| RigStatus {
                    name: r.name.clone(),
                    ..Default::default()
                })
                .collect(),
            seq: 0,
            pairs: Vec::with_capacity(4096),
            incoming: Vec::with_capacity(64),
            taken_rig: Vec::with_capacity(64),
            taken_global: Vec::with_capacity(256),
            merge_into: Vec::with_capacity(16),
        }
    }

    /// The rig index of `name`.
    pub fn rig_index(&self, name: &str) -> Option<usize> {
        self.rigs.iter().position(|r| r.name == name)
    }

    /// Per-rig status.
    pub fn status(&self) -> &[RigStatus] {
        &self.status
    }

    /// Global tracks alive now.
    pub fn live_tracks(&self) -> usize {
        self.globals.iter().filter(|g| g.alive).count()
    }

    /// A rig's track list arrived: `t_stamp_ns` is its state time in site wall-clock ns (the
    /// rig's stamp converted with the offset its bridge sent), `t_rx_ns` the site clock at
    /// arrival. Associates its tracks with the global tracks.
    pub fn on_tracks(&mut self, rig: usize, tracks: &Tracks, t_stamp_ns: u64, t_rx_ns: u64) {
        if rig >= self.rigs.len() {
            return;
        }
        let age_ms = (t_rx_ns as f64 - t_stamp_ns as f64) * 1e-6;
        if let Some(now_suspect) = self.clocks[rig].observe(
            age_ms,
            self.cfg.max_age_ms as f64,
            self.cfg.future_tolerance_ms as f64,
        ) {
            // The time base of this rig changes (stamps ↔ arrival): its order starts anew.
            self.status[rig].last_ns = 0;
            let median = self.clocks[rig].median_ms;
            if now_suspect {
                tracing::warn!(
                    rig = %self.rigs[rig].name,
                    median_age_ms = median,
                    "clock offset suspected: the rig's stamps are {} on arrival; aligning its tracks by arrival time",
                    if median < 0.0 { "in the future" } else { "too old" }
                );
            } else {
                tracing::info!(rig = %self.rigs[rig].name, median_age_ms = median, "rig clock back in range");
            }
        }
        let suspect = self.clocks[rig].suspect;
        let t = if suspect {
            t_rx_ns.saturating_sub(self.cfg.nominal_latency_ms * 1_000_000)
        } else {
            t_stamp_ns
        };
        let st = &mut self.status[rig];
        st.median_age_ms = self.clocks[rig].median_ms;
        st.clock_suspect = suspect;
        if t < st.last_ns {
            st.out_of_order += 1;
            return;
        }
        st.lists += 1;
        st.last_ns = t;
        st.tracks = tracks.count;

        let pose = self.rigs[rig].pose();
        self.incoming.clear();
        for tr in tracks.as_slice() {
            if !(tr.x_m.is_finite()
                && tr.y_m.is_finite()
                && tr.vx_mps.is_finite()
                && tr.vy_mps.is_finite())
            {
                continue;
            }
            let p = pose.site_from_rig(f64::from(tr.x_m), f64::from(tr.y_m));
            let v = pose.site_vec_from_rig(f64::from(tr.vx_mps), f64::from(tr.vy_mps));
            let std = if tr.pos_std_m.is_finite() && tr.pos_std_m > 0.0 {
                f64::from(tr.pos_std_m)
            } else {
                0.5
            };
            self.incoming.push(Contribution {
                rig: rig as u8,
                local_id: tr.id,
                t_ns: t,
                p,
                v,
                // The rig's angular error grows the cross-range error with range.
                var: std * std
                    + (self.cfg.range_std_per_m * f64::from(tr.x_m).hypot(f64::from(tr.y_m)))
                        .powi(2),
                class: tr.class,
            });
        }
        self.associate(rig as u8, t);
    }

    fn associate(&mut self, rig: u8, t: u64) {
        let accel = self.cfg.accel_std_mps2;
        // The rig's tracks that vanished from its list: drop their contributions and links.
        for g in self.globals.iter_mut().filter(|g| g.alive) {
            let inc = &self.incoming;
            g.contribs
                .retain(|c| c.rig != rig || inc.iter().any(|i| i.local_id == c.local_id));
        }
        let links = &mut self.links;
        let inc = &self.incoming;
        links.retain(|(r, id), _| *r != rig || inc.iter().any(|i| i.local_id == *id));

        self.taken_rig.clear();
        self.taken_rig.resize(self.incoming.len(), false);
        self.taken_global.clear();
        self.taken_global.resize(self.globals.len(), false);
        // 1. Existing links.
        for (i, c) in self.incoming.iter().enumerate() {
            let Some(&gid) = self.links.get(&(rig, c.local_id)) else {
                continue;
            };
            let Some(gi) = self.globals.iter().position(|g| g.alive && g.id == gid) else {
                self.links.remove(&(rig, c.local_id));
                continue;
            };
            let (p, _) = self.globals[gi].predicted(t, accel);
            let others = self.globals[gi].contribs.iter().any(|o| o.rig != rig);
            if others && dist(p, c.p) > self.cfg.break_gate_m {
                tracing::debug!(
                    gid,
                    rig,
                    local = c.local_id,
                    "link broken: positions drifted apart"
                );
                self.links.remove(&(rig, c.local_id));
                self.globals[gi]
                    .contribs
                    .retain(|o| !(o.rig == rig && o.local_id == c.local_id));
                continue;
            }
            self.taken_rig[i] = true;
            self.taken_global[gi] = true;
            upsert(&mut self.globals[gi], *c);
        }
        // 2. Gated nearest-neighbour pairs for the unlinked tracks, cheapest first.
        self.pairs.clear();
        for (i, c) in self.incoming.iter().enumerate() {
            if self.taken_rig[i] {
                continue;
            }
            for (gi, g) in self.globals.iter().enumerate() {
                if !g.alive || self.taken_global[gi] {
                    continue;
                }
                // A global track another live track of this rig holds is not this one.
                if g.contribs.iter().any(|o| o.rig == rig) {
                    continue;
                }
                let (p, var) = g.predicted(t, accel);
                let gate = (CHI2_2DOF_99 * (var + c.var))
                    .sqrt()
                    .max(self.cfg.min_gate_m)
                    .min(self.cfg.max_gate_m);
                // Along the direction of motion two rigs see opposite faces of a vehicle (the
                // radar measures the nearest one): there the gate is `max_gate_m`.
                let (along, cross) = along_cross(p, c.p, g.v, c.v);
                if cross > gate || along > self.cfg.max_gate_m.max(gate) {
                    continue;
                }
                let d = cross.hypot(0.5 * along);
                // Moving objects: the velocities must roughly agree.
                let dv = dist(g.v, c.v);
                if dv > 3.0 + 0.3 * norm(g.v).max(norm(c.v)) {
                    continue;
                }
                self.pairs.push((d * d / (var + c.var), i, gi));
            }
        }
        self.pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for k in 0..self.pairs.len() {
            let (_, i, gi) = self.pairs[k];
            if self.taken_rig[i] || self.taken_global[gi] {
                continue;
            }
            self.taken_rig[i] = true;
            self.taken_global[gi] = true;
            let c = self.incoming[i];
            self.links.insert((rig, c.local_id), self.globals[gi].id);
            upsert(&mut self.globals[gi], c);
        }
        // 3. New global tracks.
        for i in 0..self.incoming.len() {
            if self.taken_rig[i] {
                continue;
            }
            let c = self.incoming[i];
            let id = self.next_id;
            self.next_id += 1;
            self.links.insert((rig, c.local_id), id);
            let mut contribs = Vec::with_capacity(4);
            contribs.push(c);
            let g = Global {
                id,
                contribs,
                p: c.p,
                v: c.v,
                var: c.var,
                t_ns: c.t_ns,
                seen_ns: c.t_ns,
                class: c.class,
                updates: 0,
                near: None,
                alive: true,
            };
            if let Some(slot) = self.globals.iter_mut().find(|g| !g.alive) {
                *slot = g;
            } else {
                self.globals.push(g);
            }
        }
    }

    /// The site update at `t_ns` (site clock): fuses every global track's live contributions
    /// at `t_ns`, coasts or deletes the others, merges duplicates and writes the site list.
    pub fn update(&mut self, t_ns: u64, out: &mut SiteTracks) {
        let accel = self.cfg.accel_std_mps2;
        let stale_ns = (self.cfg.stale_s * 1e9) as u64;
        let coast_ns = (self.cfg.coast_s * 1e9) as u64;
        for g in self.globals.iter_mut().filter(|g| g.alive) {
            g.contribs
                .retain(|c| t_ns.saturating_sub(c.t_ns) <= stale_ns);
            if g.contribs.is_empty() {
                if t_ns.saturating_sub(g.seen_ns) > coast_ns {
                    g.alive = false;
                    continue;
                }
                let (p, var) = g.predicted(t_ns, accel);
                g.p = p;
                g.var = var;
                g.t_ns = t_ns.max(g.t_ns);
                continue;
            }
            let (mut wsum, mut px, mut py, mut vx, mut vy) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for c in &g.contribs {
                let (p, var) = c.at(t_ns, accel);
                let w = 1.0 / var.max(1e-4);
                wsum += w;
                px += w * p[0];
                py += w * p[1];
                vx += w * c.v[0];
                vy += w * c.v[1];
                g.seen_ns = g.seen_ns.max(c.t_ns);
            }
            g.updates = g.updates.saturating_add(1);
            g.p = [px / wsum, py / wsum];
            g.v = [vx / wsum, vy / wsum];
            g.var = 1.0 / wsum;
            g.t_ns = t_ns;
            // Class: the contribution with the smallest variance that has a class.
            if let Some(c) = g
                .contribs
                .iter()
                .filter(|c| c.class != 0)
                .min_by(|a, b| a.var.total_cmp(&b.var))
            {
                g.class = c.class;
            }
        }
        self.merge();
        self.write(t_ns, out);
    }

    fn merge(&mut self) {
        let m = self.cfg.merge_m;
        self.merge_into.clear();
        let n = self.globals.len();
        for a in 0..n {
            if !self.globals[a].alive {
                continue;
            }
            let mut found = None;
            for b in 0..n {
                if a == b || !self.globals[b].alive || self.globals[b].id > self.globals[a].id {
                    continue;
                }
                // `b` is older than `a`.
                let (ga, gb) = (&self.globals[a], &self.globals[b]);
                let disjoint = !ga
                    .contribs
                    .iter()
                    .any(|c| gb.contribs.iter().any(|o| o.rig == c.rig));
                let (along, cross) = along_cross(ga.p, gb.p, ga.v, gb.v);
                if disjoint && cross < m && along < self.cfg.max_gate_m && dist(ga.v, gb.v) < 2.0 {
                    found = Some(b);
                    break;
                }
            }
            let g = &mut self.globals[a];
            match found {
                Some(b) => {
                    let other = self.globals[b].id;
                    let g = &mut self.globals[a];
                    let count = match g.near {
                        Some((id, k)) if id == other => k + 1,
                        _ => 1,
                    };
                    g.near = Some((other, count));
                    if count >= self.cfg.merge_updates {
                        self.merge_into.push((a, b));
                    }
                }
                None => g.near = None,
            }
        }
        for k in 0..self.merge_into.len() {
            let (a, b) = self.merge_into[k];
            if !self.globals[a].alive || !self.globals[b].alive {
                continue;
            }
            let (from, into) = (self.globals[a].id, self.globals[b].id);
            let moved = std::mem::take(&mut self.globals[a].contribs);
            self.globals[a].alive = false;
            for c in moved {
                upsert(&mut self.globals[b], c);
            }
            for v in self.links.values_mut() {
                if *v == from {
                    *v = into;
                }
            }
            tracing::debug!(from, into, "merged duplicate global tracks");
        }
    }

    fn write(&mut self, t_ns: u64, out: &mut SiteTracks) {
        self.seq += 1;
        out.clear();
        out.frame = FrameHeader {
            seq: self.seq,
            t_capture_ns: t_ns,
            t_sensor_wall_ns: t_ns,
            ..Default::default()
        };
        out.t_site_ns = t_ns;
        out.rigs_live = 0;
        out.rigs_clock_suspect = 0;
        for (i, s) in self.status.iter().enumerate() {
            if s.last_ns > 0 && t_ns.saturating_sub(s.last_ns) < 1_000_000_000 {
                out.rigs_live |= 1 << i;
            }
            if s.clock_suspect {
                out.rigs_clock_suspect |= 1 << i;
            }
        }
        let period_ns = self.cfg.update_period_ms * 1_000_000;
        let report_ns = (self.cfg.report_coast_s * 1e9) as u64;
        for g in self.globals.iter().filter(|g| g.alive) {
            if g.contribs.is_empty() && t_ns.saturating_sub(g.seen_ns) > report_ns {
                continue; // coasting silently: kept for its id, not published
            }
            if g.updates < self.cfg.min_updates {
                continue; // not yet confirmed at the site level
            }
            let mut rigs = 0u32;
            let mut fresh = 0u8;
            for c in &g.contribs {
                rigs |= 1 << c.rig;
                fresh += 1;
            }
            let coast_ms = (t_ns.saturating_sub(g.seen_ns) / 1_000_000) as u32;
            let coasting = g.contribs.is_empty() || t_ns.saturating_sub(g.seen_ns) > 3 * period_ns;
            out.push(SiteTrack {
                global_id: g.id,
                x_m: g.p[0] as f32,
                y_m: g.p[1] as f32,
                vx_mps: g.v[0] as f32,
                vy_mps: g.v[1] as f32,
                pos_std_m: g.var.sqrt() as f32,
                rigs,
                coast_ms,
                class: g.class,
                state: if coasting {
                    TrackState::Coasting as u8
                } else {
                    TrackState::Confirmed as u8
                },
                rig_count: fresh,
                reserved: 0,
            });
        }
    }
}

fn upsert(g: &mut Global, c: Contribution) {
    if let Some(o) = g.contribs.iter_mut().find(|o| o.rig == c.rig) {
        *o = c;
    } else {
        g.contribs.push(c);
    }
    g.seen_ns = g.seen_ns.max(c.t_ns);
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The distance of `a` and `b` along and across the mean direction of motion of `va` and `vb`
/// (both the plain distance when slower than 2 m/s).
fn along_cross(a: [f64; 2], b: [f64; 2], va: [f64; 2], vb: [f64; 2]) -> (f64, f64) {
    let v = [0.5 * (va[0] + vb[0]), 0.5 * (va[1] + vb[1])];
    let s = norm(v);
    let d = [b[0] - a[0], b[1] - a[1]];
    if s < 2.0 {
        let n = norm(d);
        return (n, n);
    }
    let u = [v[0] / s, v[1] / s];
    (
        (d[0] * u[0] + d[1] * u[1]).abs(),
        (d[0] * u[1] - d[1] * u[0]).abs(),
    )
}

fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::Track;

    const S: u64 = 1_000_000_000;

    /// Defaults, but tracks are published from their first update.
    fn cfg() -> FleetSection {
        FleetSection {
            min_updates: 1,
            ..Default::default()
        }
    }

    fn list(items: &[(u64, f32, f32, f32, f32)]) -> Box<Tracks> {
        let mut t = Box::new(Tracks::EMPTY);
        for &(id, x, y, vx, vy) in items {
            t.push(Track {
                id,
                x_m: x,
                y_m: y,
                vx_mps: vx,
                vy_mps: vy,
                pos_std_m: 0.3,
                state: 1,
                class: 3,
                ..Default::default()
            });
        }
        t
    }

    /// Two rigs side by side looking +y, 20 m apart; an object drives along +x at y = 15 from
    /// rig a's view into rig b's (overlap in the middle), then only b sees it.
    #[test]
    fn global_id_survives_the_hand_off() {
        let rigs = [
            RigSection::at("a", 0.0, 0.0, 0.0),
            RigSection::at("b", 20.0, 0.0, 0.0),
        ];
        let mut f = FleetTracker::new(cfg(), &rigs);
        let mut out = Box::new(empty_site_tracks());
        let mut ids = std::collections::BTreeSet::new();
        for k in 0..300u64 {
            let t = k * S / 30;
            let x = -5.0 + 10.0 * (k as f32 / 30.0); // site x
            // Rig a sees x < 14, rig b sees x > 6 (local ids differ: 11 and 77).
            if x < 14.0 {
                f.on_tracks(0, &list(&[(11, x, 15.0, 10.0, 0.0)]), t, t);
            } else {
                f.on_tracks(0, &list(&[]), t, t);
            }
            if x > 6.0 {
                f.on_tracks(1, &list(&[(77, x - 20.0 + 0.2, 15.1, 10.0, 0.0)]), t, t);
            } else {
                f.on_tracks(1, &list(&[]), t, t);
            }
            f.update(t, &mut out);
            assert_eq!(out.count, 1, "frame {k}: {:?}", &out.as_slice());
            ids.insert(out.tracks[0].global_id);
            if (7.0..13.0).contains(&x) {
                assert_eq!(out.tracks[0].rig_count, 2, "both rigs fuse at x={x}");
            }
        }
        assert_eq!(ids.len(), 1, "one global id through the hand-off: {ids:?}");
    }

    /// Adjacent, non-overlapping views: the global track coasts across a 1 s gap.
    #[test]
    fn coasting_bridges_a_gap_between_views() {
        let rigs = [
            RigSection::at("a", 0.0, 0.0, 0.0),
            RigSection::at("b", 30.0, 0.0, 0.0),
        ];
        let mut f = FleetTracker::new(cfg(), &rigs);
        let mut out = Box::new(empty_site_tracks());
        let mut ids = std::collections::BTreeSet::new();
        for k in 0..200u64 {
            let t = k * S / 30;
            let x = 0.0 + 8.0 * (k as f32 / 30.0);
            let a = if x < 10.0 {
                list(&[(5, x, 12.0, 8.0, 0.0)])
            } else {
                list(&[])
            };
            let b = if x > 18.0 {
                list(&[(6, x - 30.0, 12.0, 8.0, 0.0)])
            } else {
                list(&[])
            };
            f.on_tracks(0, &a, t, t);
            f.on_tracks(1, &b, t, t);
            f.update(t, &mut out);
            for s in out.as_slice() {
                ids.insert(s.global_id);
            }
        }
        assert_eq!(ids.len(), 1, "{ids:?}");
    }

    #[test]
    fn distinct_objects_keep_distinct_ids_and_ids_are_never_reused() {
        let rigs = [RigSection::at("a", 0.0, 0.0, 0.0)];
        let mut f = FleetTracker::new(cfg(), &rigs);
        let mut out = Box::new(empty_site_tracks());
        f.on_tracks(
            0,
            &list(&[(1, 0.0, 10.0, 0.0, 0.0), (2, 5.0, 10.0, 0.0, 0.0)]),
            S,
            S,
        );
        f.update(S, &mut out);
        assert_eq!(out.count, 2);
        let first: Vec<u64> = out.as_slice().iter().map(|t| t.global_id).collect();
        // Both vanish and coast out; a new object gets a new id.
        f.on_tracks(0, &list(&[]), 2 * S, 2 * S);
        f.update(6 * S, &mut out);
        assert_eq!(out.count, 0);
        f.on_tracks(0, &list(&[(3, 0.0, 10.0, 0.0, 0.0)]), 7 * S, 7 * S);
        f.update(7 * S, &mut out);
        assert_eq!(out.count, 1);
        assert!(!first.contains(&out.tracks[0].global_id));
    }

    #[test]
    fn a_rig_with_stamps_from_the_future_is_flagged() {
        let rigs = [
            RigSection::at("a", 0.0, 0.0, 0.0),
            RigSection::at("b", 0.0, 0.0, 0.0),
        ];
        let mut f = FleetTracker::new(cfg(), &rigs);
        let mut out = Box::new(empty_site_tracks());
        for k in 1..40u64 {
            let t = k * S / 30;
            f.on_tracks(0, &list(&[(1, 0.0, 10.0, 0.0, 0.0)]), t, t + 5_000_000);
            f.on_tracks(
                1,
                &list(&[(1, 0.0, 10.0, 0.0, 0.0)]),
                t + 2 * S,
                t + 5_000_000,
            );
            f.update(t + 5_000_000, &mut out);
        }
        assert_eq!(out.rigs_clock_suspect, 0b10);
        assert!(f.status()[1].clock_suspect && !f.status()[0].clock_suspect);
        assert!(f.status()[1].median_age_ms < -1900.0);
        // Aligned by arrival, its object still fuses with rig a's.
        assert_eq!(out.count, 1);
    }

    #[test]
    fn bad_values_are_ignored_not_panicked_on() {
        let rigs = [RigSection::at("a", 0.0, 0.0, 0.0)];
        let mut f = FleetTracker::new(cfg(), &rigs);
        let mut out = Box::new(empty_site_tracks());
        let mut l = list(&[
            (1, f32::NAN, 10.0, 0.0, 0.0),
            (2, 1.0, 1.0, f32::INFINITY, 0.0),
        ]);
        l.count = 2;
        f.on_tracks(0, &l, S, S);
        f.on_tracks(5, &l, S, S); // unknown rig index
        f.update(S, &mut out);
        assert_eq!(out.count, 0);
    }

    #[test]
    fn config_errors_name_the_field() {
        let e = rcmot_config::parse::<FleetConfig>(
            "[fleet]\nsite = \"s\"\n[[rigs]]\nname = \"a\"\nx_m = 0.0\ny_m = 0.0\nyaw_deg = 0.0\n[[rigs]]\nname = \"a\"\nx_m = 1.0\ny_m = 0.0\nyaw_deg = 0.0\n[zenoh]\nconnect = [\"tcp/127.0.0.1:1\"]\n",
            "fleet.toml",
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "fleet.toml: rigs[1].name: \"a\" twice");
        let e = rcmot_config::parse::<FleetConfig>(
            "[fleet]\nsite = \"s\"\n[[rigs]]\nname = \"a\"\nx_m = 0.0\ny_m = 0.0\nyaw_deg = nan\n[zenoh]\nconnect = [\"tcp/127.0.0.1:1\"]\n",
            "fleet.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("rigs[0].yaw_deg"), "{e}");
        let e = rcmot_config::parse::<FleetConfig>(
            "[fleet]\nsite = \"s\"\nrange_std_per_m = 0.9\n[[rigs]]\nname = \"a\"\nx_m = 0.0\ny_m = 0.0\nyaw_deg = 0.0\n[zenoh]\nconnect = [\"tcp/127.0.0.1:1\"]\n",
            "fleet.toml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "fleet.toml: fleet.range_std_per_m: must be in [0, 0.5], got 0.9"
        );
    }

    /// Two rigs see one object, one at 5 m and one at 40 m, 1 m apart: with the range term the
    /// fused position lies near the close rig's track; without it, halfway.
    #[test]
    fn a_far_rig_track_weighs_less() {
        let rigs = [
            RigSection::at("near", 0.0, 0.0, 0.0),
            RigSection::at("far", 0.0, -35.0, 0.0),
        ];
        for (k, lo, hi) in [(0.03, 5.0, 5.2), (0.0, 5.4, 5.6)] {
            let mut f = FleetTracker::new(
                FleetSection {
                    range_std_per_m: k,
                    ..cfg()
                },
                &rigs,
            );
            let mut out = Box::new(empty_site_tracks());
            for i in 0..10u64 {
                let t = i * S / 30;
                f.on_tracks(0, &list(&[(1, 5.0, 0.0, 0.0, 0.0)]), t, t);
                // The far rig sees the same object 1 m further right (site x 6).
                f.on_tracks(1, &list(&[(2, 6.0, 35.0, 0.0, 0.0)]), t, t);
                f.update(t, &mut out);
            }
            assert_eq!(out.count, 1, "{:?}", out.as_slice());
            let x = f64::from(out.tracks[0].x_m);
            assert!((lo..hi).contains(&x), "k = {k}: fused x {x}");
        }
    }
}
