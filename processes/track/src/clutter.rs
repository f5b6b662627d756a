//! [`ClutterMap`]: static radar clutter (poles, walls, parked objects) learned over time.
//!
//! A classic clutter map on the ground plane: square cells of `clutter_cell_m`, each holding
//! the recent *static presence* in seconds — every radar frame adds its period to the cell of
//! each detection with |radial velocity| ≤ `clutter_max_radial_mps`, and the value decays with
//! time constant `clutter_memory_s`. A static detection whose 3 × 3 cell neighbourhood holds
//! more presence than `clutter_min_presence_s` is clutter: the trackers do not see it (the
//! neighbourhood makes a reflector whose detections straddle a cell corner count fully). A
//! steady reflector gets there after about `clutter_min_presence_s` of being seen; a walker
//! crossing the 3-cell window (1.5 m by default) across the line of sight — the only way a
//! moving object shows zero Doppler — takes ~1.2 s at 1.2 m/s and stays under the default 2 s;
//! slower walkers across the line of sight, and objects standing still for longer, become
//! clutter to the radar and are then tracked through the camera. Lazy decay: a cell is decayed
//! when touched, so a frame costs O(detections).
//!
//! ```
//! use rcmot_track::clutter::ClutterMap;
//! use rcmot_track::TrackConfig;
//! let cfg = TrackConfig::default();
//! let mut map = ClutterMap::new(&cfg);
//! let period = 33_333_333u64;
//! // A reflector seen at (5, 10) with zero Doppler every frame becomes clutter.
//! let mut flagged = false;
//! for k in 0..120u64 {
//!     flagged = map.observe(k * period, 5.0, 10.0, 0.0, &cfg);
//! }
//! assert!(flagged);
//! // A moving detection is never clutter.
//! assert!(!map.observe(120 * period, 5.0, 10.0, 1.5, &cfg));
//! ```

use crate::TrackConfig;

/// Half-width of the mapped area, m (x ∈ [−R, R), y ∈ [−R, R)).
const EXTENT_M: f32 = 64.0;

/// See the [module docs](self).
#[derive(Debug, Clone)]
pub struct ClutterMap {
    cell_m: f32,
    side: usize,
    presence_s: Vec<f32>,
    t_ns: Vec<u64>,
    last_frame_ns: Option<u64>,
    frame_dt_s: f32,
}

impl ClutterMap {
    /// An empty map with the cell size of `cfg`.
    pub fn new(cfg: &TrackConfig) -> Self {
        let cell_m = cfg.clutter_cell_m.max(0.1);
        let side = ((2.0 * EXTENT_M / cell_m).ceil() as usize).max(1);
        Self {
            cell_m,
            side,
            presence_s: vec![0.0; side * side],
            t_ns: vec![0; side * side],
            last_frame_ns: None,
            frame_dt_s: 1.0 / 30.0,
        }
    }

    fn cell(&self, x: f32, y: f32) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let cx = ((x + EXTENT_M) / self.cell_m).floor();
        let cy = ((y + EXTENT_M) / self.cell_m).floor();
        let side = self.side as f32;
        if !(0.0..side).contains(&cx) || !(0.0..side).contains(&cy) {
            return None;
        }
        Some(cy as usize * self.side + cx as usize)
    }

    /// Records a detection at `(x, y)` with radial velocity `vr` in the frame at `t_ns`, and
    /// returns whether it is clutter. Call for every detection of a frame (same `t_ns`), frames
    /// in time order. Off (always false) when `cfg.clutter_min_presence_s` is 0.
    pub fn observe(&mut self, t_ns: u64, x: f32, y: f32, vr: f32, cfg: &TrackConfig) -> bool {
        if cfg.clutter_min_presence_s <= 0.0 {
            return false;
        }
        match self.last_frame_ns {
            Some(prev) if t_ns > prev => {
                // Frame period from the timestamps (bounded: a gap is not a long frame).
                let dt = ((t_ns - prev) as f64 * 1e-9) as f32;
                self.frame_dt_s = dt.clamp(1e-3, 0.2);
                self.last_frame_ns = Some(t_ns);
            }
            None => self.last_frame_ns = Some(t_ns),
            _ => {}
        }
        let static_ = !vr.is_finite() || vr.abs() <= cfg.clutter_max_radial_mps;
        if !static_ {
            return false;
        }
        let Some(k) = self.cell(x, y) else {
            return false;
        };
        let tau = cfg.clutter_memory_s.max(1e-3) as f64;
        let decayed =
            |p: f32, t: u64| p * (-(t_ns.saturating_sub(t) as f64 * 1e-9) / tau).exp() as f32;
        // Presence around the cell before this frame's contribution.
        let (cx, cy) = (k % self.side, k / self.side);
        let mut around = 0.0;
        for ny in cy.saturating_sub(1)..=(cy + 1).min(self.side - 1) {
            for nx in cx.saturating_sub(1)..=(cx + 1).min(self.side - 1) {
                let j = ny * self.side + nx;
                if self.t_ns[j] != t_ns {
                    around += decayed(self.presence_s[j], self.t_ns[j]);
                } else {
                    // Already touched in this frame: remove this frame's contribution.
                    around += (self.presence_s[j] - self.frame_dt_s).max(0.0);
                }
            }
        }
        let clutter = around > cfg.clutter_min_presence_s;
        // One contribution per cell and frame.
        if self.t_ns[k] != t_ns || t_ns == 0 {
            self.presence_s[k] = decayed(self.presence_s[k], self.t_ns[k]) + self.frame_dt_s;
            self.t_ns[k] = t_ns;
        }
        clutter
    }
}
