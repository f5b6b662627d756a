//! [`ClutterMap`]: static radar clutter (poles, walls, parked objects) learned over time — the
//! one map used by the tracker's radar clustering and by the built-in CFD.
//!
//! A classic clutter map on the ground plane: square cells of [`ClutterConfig::cell_m`], each
//! holding the recent *static presence* in seconds — every radar frame adds its period to the
//! cell of each detection with |radial velocity| ≤ [`ClutterConfig::max_radial_mps`], and the
//! value decays with time constant [`ClutterConfig::memory_s`]. A static detection whose 3 × 3
//! cell neighbourhood held more presence than [`ClutterConfig::min_presence_s`] *before this
//! frame* is clutter (the neighbourhood makes a reflector whose detections straddle a cell corner
//! count fully). A steady reflector gets there after about `min_presence_s` of being seen.
//!
//! Choices (the calibrator's CFD and the tracker each had a map before; this one keeps the
//! tracker's behaviour, for these reasons):
//! - **One contribution per cell and frame**: an object fragmented into several detections of
//!   one cell is not learnt faster than a single reflector, and a radar frame scored twice (two
//!   camera frames paired with it) adds nothing the second time.
//! - **The frame's own contribution is not counted** when judging it: whether a detection is
//!   clutter depends on the past only, not on how many detections this frame has.
//! - **Lazy decay**: a cell is decayed when touched, so a frame costs O(detections), not O(cells).
//! - The frame period comes from the timestamps, bounded to [1 ms, 200 ms] (a gap is not a long
//!   frame). A non-finite radial velocity counts as static; a non-finite position is never clutter.
//!
//! ```
//! use rcmot_assoc::clutter::{ClutterConfig, ClutterMap};
//! let mut map = ClutterMap::new(ClutterConfig::default());
//! let period = 33_333_333u64;
//! // A reflector seen at (5, 10) with zero Doppler every frame becomes clutter.
//! let mut flagged = false;
//! for k in 0..120u64 {
//!     flagged = map.observe(k * period, 5.0, 10.0, 0.0);
//! }
//! assert!(flagged);
//! // A moving detection is never clutter.
//! assert!(!map.observe(120 * period, 5.0, 10.0, 1.5));
//! ```

/// Half-width of the mapped area, m (x ∈ [−R, R), y ∈ [−R, R)).
pub const EXTENT_M: f32 = 64.0;

/// Settings of a [`ClutterMap`] (a TOML section; every field optional).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterConfig {
    /// Cell size, m (at least 0.1).
    pub cell_m: f32,
    /// Detections with |radial velocity| at most this are static, m/s.
    pub max_radial_mps: f32,
    /// Time constant of the presence decay, s.
    pub memory_s: f32,
    /// Presence in a 3 × 3 neighbourhood above which a static detection is clutter, s
    /// (0 = no clutter map).
    pub min_presence_s: f32,
}

impl Default for ClutterConfig {
    /// The tracker's map: 0.5 m cells, static ≤ 0.15 m/s, 10 s memory, clutter after 2 s.
    fn default() -> Self {
        Self {
            cell_m: 0.5,
            max_radial_mps: 0.15,
            memory_s: 10.0,
            min_presence_s: 2.0,
        }
    }
}

impl ClutterConfig {
    /// Whether the map is on (`min_presence_s > 0`).
    pub fn enabled(&self) -> bool {
        self.min_presence_s > 0.0
    }
}

impl rcmot_config::Validate for ClutterConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        use rcmot_config::check;
        check::in_range("cell_m", self.cell_m as f64, 0.1, 16.0)?;
        check::non_negative("max_radial_mps", self.max_radial_mps as f64)?;
        check::non_negative("memory_s", self.memory_s as f64)?;
        check::non_negative("min_presence_s", self.min_presence_s as f64)
    }
}

/// See the [module docs](self).
#[derive(Debug, Clone)]
pub struct ClutterMap {
    cfg: ClutterConfig,
    cell_m: f32,
    side: usize,
    presence_s: Vec<f32>,
    t_ns: Vec<u64>,
    last_frame_ns: Option<u64>,
    frame_dt_s: f32,
}

impl ClutterMap {
    /// An empty map (allocates its grid once; [`ClutterMap::observe`] allocates nothing).
    pub fn new(cfg: ClutterConfig) -> Self {
        let cell_m = if cfg.cell_m.is_finite() {
            cfg.cell_m.max(0.1)
        } else {
            0.5
        };
        let side = ((2.0 * EXTENT_M / cell_m).ceil() as usize).max(1);
        Self {
            cfg,
            cell_m,
            side,
            presence_s: vec![0.0; side * side],
            t_ns: vec![0; side * side],
            last_frame_ns: None,
            frame_dt_s: 1.0 / 30.0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &ClutterConfig {
        &self.cfg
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
    /// in time order. Off (always false) when the map is not [enabled](ClutterConfig::enabled).
    pub fn observe(&mut self, t_ns: u64, x: f32, y: f32, vr: f32) -> bool {
        let cfg = self.cfg;
        if !cfg.enabled() {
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
        let static_ = !vr.is_finite() || vr.abs() <= cfg.max_radial_mps;
        if !static_ {
            return false;
        }
        let Some(k) = self.cell(x, y) else {
            return false;
        };
        let tau = cfg.memory_s.max(1e-3) as f64;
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
        let clutter = around > cfg.min_presence_s;
        // One contribution per cell and frame.
        if self.t_ns[k] != t_ns || t_ns == 0 {
            self.presence_s[k] = decayed(self.presence_s[k], self.t_ns[k]) + self.frame_dt_s;
            self.t_ns[k] = t_ns;
        }
        clutter
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: u64 = 33_333_333;

    #[test]
    fn a_fragmented_reflector_is_learnt_no_faster_than_a_single_one() {
        // Three detections of one cell per frame count once: the same frame flags both maps.
        let first_flag = |fragments: usize| {
            let mut map = ClutterMap::new(ClutterConfig::default());
            (1..200u64)
                .find(|&k| {
                    let mut any = false;
                    for _ in 0..fragments {
                        any |= map.observe(k * PERIOD, 5.1, 10.1, 0.0);
                    }
                    any
                })
                .unwrap_or(0)
        };
        let single = first_flag(1);
        assert!(single > 50, "learnt after {single} frames");
        assert_eq!(first_flag(3), single);
    }

    #[test]
    fn a_frame_seen_twice_adds_nothing_and_decay_forgets() {
        let mut map = ClutterMap::new(ClutterConfig::default());
        let mut k = 1u64;
        while !map.observe(k * PERIOD, -3.0, 20.0, 0.05) {
            // Re-observing the same frame never flags it earlier.
            assert!(!map.observe(k * PERIOD, -3.0, 20.0, 0.05));
            k += 1;
            assert!(k < 1000);
        }
        // After 10 memory time constants without a sighting the cell is forgotten.
        assert!(!map.observe((k + 3000) * PERIOD, -3.0, 20.0, 0.0));
        // Non-finite positions and moving or off-map detections are never clutter.
        assert!(!map.observe((k + 3001) * PERIOD, f32::NAN, 20.0, 0.0));
        assert!(!map.observe((k + 3001) * PERIOD, 500.0, 20.0, 0.0));
    }

    #[test]
    fn off_when_min_presence_is_zero() {
        let mut map = ClutterMap::new(ClutterConfig {
            min_presence_s: 0.0,
            ..ClutterConfig::default()
        });
        assert!((1..400u64).all(|k| !map.observe(k * PERIOD, 1.0, 1.0, 0.0)));
    }
}
