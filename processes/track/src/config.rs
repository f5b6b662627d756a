//! Tracker configuration (`[track]` table of a pipeline TOML, or a file of its own).

use serde::{Deserialize, Serialize};

/// Errors of [`TrackConfig::parse`] and [`TrackConfig::validate`].
#[derive(Debug, thiserror::Error)]
pub enum TrackConfigError {
    /// The TOML text does not parse or has unknown fields.
    #[error("track config: {0}")]
    Toml(#[from] toml::de::Error),
    /// A field has a value outside its range.
    #[error("track config field `{field}`: {reason}")]
    Invalid {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Radar measurement noise: small along the line of sight, larger across, growing with range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadarNoise {
    /// Standard deviation along range, m.
    pub range_std_m: f32,
    /// Standard deviation of the azimuth, rad (cross-range σ = range · this).
    pub azimuth_std_rad: f32,
    /// Lower bound of the cross-range σ, m.
    pub min_cross_std_m: f32,
}

impl Default for RadarNoise {
    fn default() -> Self {
        Self {
            range_std_m: 0.2,
            azimuth_std_rad: 0.035,
            min_cross_std_m: 0.15,
        }
    }
}

/// Camera measurement noise (positions via the calibration's homography).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraNoise {
    /// Lower bound of the σ, m.
    pub min_std_m: f32,
    /// σ = max(`min_std_m`, this · `Calibration::reproj_error_m`) across range.
    pub reproj_error_scale: f32,
    /// Added to the along-range σ per metre of range (ground-plane depth error grows with range).
    pub range_std_per_m: f32,
}

impl Default for CameraNoise {
    fn default() -> Self {
        Self {
            min_std_m: 0.3,
            reproj_error_scale: 1.5,
            range_std_per_m: 0.04,
        }
    }
}

/// Configuration of the three trackers and of the radar–camera frame pairing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// Association gate: a detection farther than this from a track's prediction never matches, m.
    pub gate_m: f32,
    /// Category-consistency check: a known-class detection never matches a track of another
    /// known class.
    pub category_check: bool,
    /// M of the M-of-N confirmation.
    pub confirm_hits: u32,
    /// N of the M-of-N confirmation (≤ 32).
    pub confirm_window: u32,
    /// K: a confirmed track is deleted after more than this many consecutive misses.
    pub max_misses: u32,
    /// Early deletion: a confirmed track with at least this many consecutive misses whose
    /// lifetime hit ratio (hits / updates since birth) is below `early_delete_hit_ratio` is
    /// deleted.
    pub early_delete_misses: u32,
    /// See `early_delete_misses`.
    pub early_delete_hit_ratio: f32,
    /// Confirmed tracks missed more than this many times in a row are kept but not output.
    pub output_max_misses: u32,
    /// No new track is started within this distance of an existing confirmed track, m.
    pub birth_min_separation_m: f32,
    /// The same around confirmed vehicle tracks (car, bus, truck: one vehicle often gives
    /// several radar detections), m.
    pub birth_min_separation_vehicle_m: f32,
    /// Fusion: a track whose camera-matched share of updates (among those where a usable,
    /// calibrated camera could have seen it) is below `fusion_min_camera_ratio` is not output
    /// once the camera had this many chances — static radar clutter is not an object. Tracks
    /// born while the camera is down or uncalibrated are output until then. 0 = output
    /// radar-only fusion tracks always (the paper's behaviour).
    pub fusion_hide_radar_only_after: u32,
    /// See `fusion_hide_radar_only_after`.
    pub fusion_min_camera_ratio: f32,
    /// Capacity of each tracker (internal, tentative included; output holds up to 64).
    pub max_tracks: u32,
    /// Process noise: white acceleration σ, m/s².
    pub accel_std_mps2: f32,
    /// Initial velocity σ of a new track, m/s.
    pub init_velocity_std_mps: f32,
    /// Radar measurement noise.
    pub radar: RadarNoise,
    /// Camera measurement noise.
    pub camera: CameraNoise,
    /// Fusion stage 1: a radar–camera pair with a CFD score above this (and within
    /// `fusion_gate_m`) is matched first.
    pub cfd_threshold: f32,
    /// Fusion: maximum distance between a radar detection and a camera ground point, m.
    pub fusion_gate_m: f32,
    /// A radar frame is paired with the nearest camera frame within this time, ms.
    pub pair_tolerance_ms: f32,
    /// Longest a radar frame waits for its camera partner, ms.
    pub pair_wait_ms: f32,
    /// The radar is considered down after this long without a radar frame, ms (≈ 3 periods).
    pub radar_timeout_ms: f32,
    /// The camera is considered down after this long without a camera frame, ms.
    pub camera_timeout_ms: f32,
    /// Debug: added delay per update (slow-consumer tests), ms.
    pub debug_delay_ms: f32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            gate_m: 3.0,
            category_check: true,
            confirm_hits: 3,
            confirm_window: 5,
            max_misses: 20,
            early_delete_misses: 5,
            early_delete_hit_ratio: 0.5,
            output_max_misses: 5,
            birth_min_separation_m: 1.0,
            birth_min_separation_vehicle_m: 2.5,
            fusion_hide_radar_only_after: 15,
            fusion_min_camera_ratio: 0.3,
            max_tracks: 128,
            accel_std_mps2: 2.0,
            init_velocity_std_mps: 4.0,
            radar: RadarNoise::default(),
            camera: CameraNoise::default(),
            cfd_threshold: 0.8,
            fusion_gate_m: 3.0,
            pair_tolerance_ms: 20.0,
            pair_wait_ms: 15.0,
            radar_timeout_ms: 100.0,
            camera_timeout_ms: 100.0,
            debug_delay_ms: 0.0,
        }
    }
}

impl TrackConfig {
    /// Parses a TOML table (unknown fields are errors) and validates it.
    pub fn parse(text: &str) -> Result<Self, TrackConfigError> {
        let cfg: Self = toml::from_str(text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), TrackConfigError> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        let bad = |field, reason| Err(TrackConfigError::Invalid { field, reason });
        if !pos(self.gate_m) {
            return bad("gate_m", "must be > 0");
        }
        if !pos(self.fusion_gate_m) {
            return bad("fusion_gate_m", "must be > 0");
        }
        if self.confirm_window == 0 || self.confirm_window > 32 {
            return bad("confirm_window", "must be in 1..=32");
        }
        if self.confirm_hits == 0 || self.confirm_hits > self.confirm_window {
            return bad("confirm_hits", "must be in 1..=confirm_window");
        }
        if self.max_tracks == 0 || self.max_tracks > 1024 {
            return bad("max_tracks", "must be in 1..=1024");
        }
        if !(0.0..=1.0).contains(&self.early_delete_hit_ratio) {
            return bad("early_delete_hit_ratio", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.fusion_min_camera_ratio) {
            return bad("fusion_min_camera_ratio", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.cfd_threshold) {
            return bad("cfd_threshold", "must be in [0, 1]");
        }
        for (field, v) in [
            ("birth_min_separation_m", self.birth_min_separation_m),
            (
                "birth_min_separation_vehicle_m",
                self.birth_min_separation_vehicle_m,
            ),
            ("accel_std_mps2", self.accel_std_mps2),
            ("init_velocity_std_mps", self.init_velocity_std_mps),
            ("pair_tolerance_ms", self.pair_tolerance_ms),
            ("pair_wait_ms", self.pair_wait_ms),
            ("radar_timeout_ms", self.radar_timeout_ms),
            ("camera_timeout_ms", self.camera_timeout_ms),
            ("debug_delay_ms", self.debug_delay_ms),
            ("radar.range_std_m", self.radar.range_std_m),
            ("radar.azimuth_std_rad", self.radar.azimuth_std_rad),
            ("radar.min_cross_std_m", self.radar.min_cross_std_m),
            ("camera.min_std_m", self.camera.min_std_m),
            ("camera.reproj_error_scale", self.camera.reproj_error_scale),
            ("camera.range_std_per_m", self.camera.range_std_per_m),
        ] {
            if !nonneg(v) {
                return bad(field, "must be a finite number ≥ 0");
            }
        }
        if !pos(self.radar.range_std_m) || !pos(self.radar.min_cross_std_m) {
            return bad("radar", "range_std_m and min_cross_std_m must be > 0");
        }
        if !pos(self.camera.min_std_m) {
            return bad("camera.min_std_m", "must be > 0");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_unknown_fields_fail() {
        TrackConfig::default().validate().unwrap();
        let c = TrackConfig::parse("gate_m = 2.5\n[radar]\nrange_std_m = 0.1\n").unwrap();
        assert_eq!(c.gate_m, 2.5);
        assert_eq!(c.radar.range_std_m, 0.1);
        assert_eq!(
            c.radar.azimuth_std_rad,
            RadarNoise::default().azimuth_std_rad
        );
        let e = TrackConfig::parse("gate = 2.5").unwrap_err();
        assert!(e.to_string().contains("gate"), "{e}");
        let e = TrackConfig::parse("confirm_hits = 9").unwrap_err();
        assert!(e.to_string().contains("confirm_hits"), "{e}");
        assert!(TrackConfig::parse("gate_m = -1.0").is_err());
    }
}
