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

/// How far behind the bottom centre of its box the centre of an object of each class lies,
/// along the line of sight, m. The ground point of a box is where the object's nearest face
/// meets the ground; the tracks (and the ground truth) are object centres, so a camera
/// position is pushed back along the ray from the sensor by this class prior (about half the
/// object's depth as seen from the sensor).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthOffsets {
    /// Person, m.
    pub person_m: f32,
    /// Bicycle, m.
    pub bicycle_m: f32,
    /// Car, m.
    pub car_m: f32,
    /// Motorcycle, m.
    pub motorcycle_m: f32,
    /// Bus, m.
    pub bus_m: f32,
    /// Truck, m.
    pub truck_m: f32,
}

impl Default for DepthOffsets {
    fn default() -> Self {
        Self {
            person_m: 0.15,
            bicycle_m: 0.3,
            car_m: 1.2,
            motorcycle_m: 0.4,
            bus_m: 2.0,
            truck_m: 2.0,
        }
    }
}

/// A `DepthOffsets` table as written in a config file: the classes it leaves out keep the
/// defaults of the field it configures (`[radar_outline_std_m] car_m = 1.0` leaves the person
/// at that field's 0, not at `DepthOffsets::default()`'s camera prior of 0.15 m).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialOffsets {
    person_m: Option<f32>,
    bicycle_m: Option<f32>,
    car_m: Option<f32>,
    motorcycle_m: Option<f32>,
    bus_m: Option<f32>,
    truck_m: Option<f32>,
}

impl PartialOffsets {
    fn over(self, base: DepthOffsets) -> DepthOffsets {
        DepthOffsets {
            person_m: self.person_m.unwrap_or(base.person_m),
            bicycle_m: self.bicycle_m.unwrap_or(base.bicycle_m),
            car_m: self.car_m.unwrap_or(base.car_m),
            motorcycle_m: self.motorcycle_m.unwrap_or(base.motorcycle_m),
            bus_m: self.bus_m.unwrap_or(base.bus_m),
            truck_m: self.truck_m.unwrap_or(base.truck_m),
        }
    }
}

fn radar_depth_offset_over_default<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<DepthOffsets, D::Error> {
    Ok(PartialOffsets::deserialize(d)?.over(TrackConfig::default().radar_depth_offset))
}

fn radar_outline_over_default<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<DepthOffsets, D::Error> {
    Ok(PartialOffsets::deserialize(d)?.over(TrackConfig::default().radar_outline_std_m))
}

impl DepthOffsets {
    /// The offset of `class` (0 for `Unknown`).
    pub fn of(&self, class: shm_types::ObjectClass) -> f32 {
        use shm_types::ObjectClass as C;
        match class {
            C::Person => self.person_m,
            C::Bicycle => self.bicycle_m,
            C::Car => self.car_m,
            C::Motorcycle => self.motorcycle_m,
            C::Bus => self.bus_m,
            C::Truck => self.truck_m,
            _ => 0.0,
        }
    }

    fn all(&self) -> [f32; 6] {
        [
            self.person_m,
            self.bicycle_m,
            self.car_m,
            self.motorcycle_m,
            self.bus_m,
            self.truck_m,
        ]
    }
}

/// Configuration of the three trackers and of the radar–camera frame pairing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// Association gate: a detection farther than this from a track's prediction never matches, m.
    pub gate_m: f32,
    /// Statistical association gate on top of `gate_m` for radar measurements (those with a
    /// Doppler; camera-only ones keep the distance gate): a detection whose squared Mahalanobis
    /// distance to a track's prediction (innovation covariance widened by half the object's
    /// extent, for an extended object's scatterers) exceeds this never matches it (16 ≈ 4σ; an
    /// established walker's track does not jump 3 m across the line of sight onto a passing
    /// car's scatterer while its own detection is masked). 0 = distance gate only (the paper).
    pub gate_chi2: f32,
    /// Category-consistency check: a known-class detection never matches a track of another
    /// known class.
    pub category_check: bool,
    /// M of the M-of-N confirmation.
    pub confirm_hits: u32,
    /// N of the M-of-N confirmation (≤ 32).
    pub confirm_window: u32,
    /// K: a confirmed track is deleted after more than this many consecutive misses.
    pub max_misses: u32,
    /// K for an established track (at least `established_hits` hits): it may coast this long
    /// through an occlusion or a sensor gap before it is deleted (it is not output while it
    /// coasts beyond `output_max_misses`).
    pub max_misses_established: u32,
    /// See `max_misses_established`.
    pub established_hits: u32,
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
    /// No new track is started from a measurement whose squared Mahalanobis distance to a
    /// confirmed track of a compatible class is below this (9.21 = 99 % of χ²₂): it is that
    /// track's object seen with an error, and a coasting track's uncertainty grows while a
    /// sensor is down. 0 = off.
    pub birth_gate_chi2: f32,
    /// No new track is started from a radar measurement within this distance of a confirmed
    /// moving track whose velocity predicts the measured Doppler there (within
    /// `radar_cluster_dv_mps`): it is another scatterer of the same body. m (0 = off).
    pub birth_same_body_m: f32,
    /// The same around vehicle tracks (vehicle class, or faster than `vehicle_speed_mps`): a
    /// car's scatterers spread over its length, m.
    pub birth_same_body_vehicle_m: f32,
    /// Track coalescence: a confirmed track within `merge_distance_m` (around vehicles
    /// `merge_distance_vehicle_m`) of an older confirmed track of a compatible class, with a
    /// velocity within `merge_velocity_mps`, for this many consecutive updates is a duplicate
    /// and deleted (the older id lives on). 0 = off.
    pub merge_updates: u32,
    /// See `merge_updates`, m.
    pub merge_distance_m: f32,
    /// See `merge_updates`, m.
    pub merge_distance_vehicle_m: f32,
    /// See `merge_updates`, m/s.
    pub merge_velocity_mps: f32,
    /// Tracks faster than this are treated as vehicles by `merge_updates` even without a
    /// camera class, m/s (0 = class only).
    pub vehicle_speed_mps: f32,
    /// Radar detections farther off boresight than this are not tracked (outside the antenna
    /// field of view the azimuth estimate is poor and sidelobes dominate), degrees.
    pub radar_max_azimuth_deg: f32,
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
    /// Fusion: a track the camera has never matched is not output once a usable camera could
    /// have seen it (its position inside the image) this many times — a radar ghost until the
    /// camera confirms it. Tracks outside the camera's view, or while it is down or
    /// uncalibrated, are not affected. 0 = off.
    pub fusion_first_camera_within: u32,
    /// Clutter map (see `rcmot_assoc::clutter`): cell size, m.
    pub clutter_cell_m: f32,
    /// Clutter map: detections with |radial velocity| up to this are static, m/s.
    pub clutter_max_radial_mps: f32,
    /// Clutter map: memory (decay time constant), s.
    pub clutter_memory_s: f32,
    /// Clutter map: a static detection in a cell with more recent static presence than this is
    /// clutter and not tracked, s (0 = no clutter map).
    pub clutter_min_presence_s: f32,
    /// Radar detections closer than this to each other (single linkage) whose radial
    /// velocities differ by at most `radar_cluster_dv_mps` are one object (an extended target
    /// such as a car gives a detection per scatterer); the object's measurement is their mean.
    /// 0 = every detection is its own measurement. m.
    pub radar_cluster_m: f32,
    /// See `radar_cluster_m`, m/s.
    pub radar_cluster_dv_mps: f32,
    /// See `radar_cluster_m`: the Doppler tolerance grows by this speed × the sine of the angle
    /// between the two detections' lines of sight — the Doppler of a body moving across the line
    /// of sight changes along its length (a car at 3.5 m/s across, 20 m away: 0.6 m/s between its
    /// ends). m/s (0 = a fixed tolerance, the default). Measured at 5 m/s (session 3): fusion
    /// MOTA +0.05 on controlled-1 (0.76 → 0.81, seeds 1–4) and campus-street, but a walker next
    /// to a car crossing in front of it joins the car's body and loses its track
    /// (camera-failure, `tests/track_scenarios.rs`), so it is off by default.
    pub radar_cluster_cross_mps: f32,
    /// Doppler in tracking: σ of a radar measurement's radial velocity as evidence of the
    /// object's velocity (Doppler noise plus the spread between an extended object's
    /// scatterers), m/s. A radar hit also updates the track's velocity along the line of sight
    /// (a scalar Kalman update), and association gates on it (`doppler_gate_sigma`). 0 = the
    /// tracker ignores Doppler (position only, the paper's model).
    pub doppler_std_mps: f32,
    /// Association: a radar measurement whose radial velocity differs from the one a track
    /// predicts at that place by more than this many σ (track and measurement together) never
    /// matches the track — a car crossing in front of a walker takes no detections from the
    /// walker's track. 0 = no Doppler gate.
    pub doppler_gate_sigma: f32,
    /// The Doppler gate leaves alone a measurement whose squared Mahalanobis position distance
    /// (see `gate_chi2`) is at most this: its position already confirms the association, and a
    /// manoeuvre (a walker turning round) changes the Doppler at once but the position only
    /// gradually. Such a hit opens the track's radial velocity variance so it follows the turn.
    pub doppler_gate_exempt_chi2: f32,
    /// Association cost per m/s of radial-velocity difference, m (of two tracks at similar
    /// distances, the one moving the way the radar measured gets the detection). 0 = distance only.
    pub doppler_cost_m_per_mps: f32,
    /// Static-clutter filter of the radar and fusion trackers: a track is output only once it
    /// has shown it is an object — `moving_min_hits` radar hits with |radial velocity| above
    /// `moving_min_radial_mps`, or a camera hit (or, when `moving_min_displacement_m` > 0, a
    /// displacement that far from its birth point with a speed above `moving_min_radial_mps`).
    /// A track that stops later stays output. Static reflectors (poles, walls, parked objects)
    /// are tracked internally, so they do not spawn new tracks, but not output; an object
    /// standing still from the start, or moving exactly across the line of sight from its
    /// birth, is seen only through the camera.
    pub hide_static_tracks: bool,
    /// See `hide_static_tracks`, m/s.
    pub moving_min_radial_mps: f32,
    /// See `hide_static_tracks`, m (0 = off, the default: a track born on a stray detection
    /// and pulled onto a reflector "moves" that far too).
    pub moving_min_displacement_m: f32,
    /// See `hide_static_tracks`: radar hits above `moving_min_radial_mps` needed (one noisy
    /// Doppler estimate, or a passer-by associated once, does not make a reflector an object).
    pub moving_min_hits: u32,
    /// Capacity of each tracker (internal, tentative included; output holds up to 64).
    pub max_tracks: u32,
    /// Process noise: white acceleration σ, m/s².
    pub accel_std_mps2: f32,
    /// Process noise of vehicle tracks (car, bus, truck by class vote, or of unknown class and
    /// faster than `vehicle_speed_mps`), m/s²: a car rounding a 4 m corner at 3.5 m/s
    /// accelerates sideways at 3 m/s², more than a walker does between its turns.
    pub vehicle_accel_std_mps2: f32,
    /// Initial velocity σ of a new track, m/s.
    pub init_velocity_std_mps: f32,
    /// Radar measurement noise.
    pub radar: RadarNoise,
    /// Camera measurement noise.
    pub camera: CameraNoise,
    /// Class prior of the object centre behind its box's ground point.
    pub camera_depth_offset: DepthOffsets,
    /// Class prior of the object centre behind the mean of its radar scatterers (the radar sees
    /// the faces turned to it), applied to radar-sourced hits of tracks whose class is known.
    #[serde(deserialize_with = "radar_depth_offset_over_default")]
    pub radar_depth_offset: DepthOffsets,
    /// Spread (1σ, m, along the heading) of where on an object's outline a radar body's
    /// position lies, by class. A vehicle's detections come from whichever of its corners and
    /// faces the CFAR picks up this frame, metres apart from frame to frame; this is added to
    /// the radar measurement covariance of tracks of known class (across the heading at 0.4 of
    /// it; isotropic below `vehicle_speed_mps`), so the filter averages the jumps instead of
    /// following them. 0 = off for that class.
    #[serde(deserialize_with = "radar_outline_over_default")]
    pub radar_outline_std_m: DepthOffsets,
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
            gate_chi2: 16.0,
            confirm_hits: 3,
            confirm_window: 5,
            max_misses: 20,
            max_misses_established: 60,
            established_hits: 30,
            early_delete_misses: 5,
            early_delete_hit_ratio: 0.5,
            output_max_misses: 5,
            birth_min_separation_m: 1.0,
            birth_min_separation_vehicle_m: 2.5,
            birth_gate_chi2: 9.21,
            birth_same_body_m: 1.5,
            birth_same_body_vehicle_m: 4.5,
            merge_updates: 10,
            merge_distance_m: 1.5,
            merge_distance_vehicle_m: 3.5,
            merge_velocity_mps: 1.0,
            vehicle_speed_mps: 2.5,
            radar_max_azimuth_deg: 60.0,
            fusion_hide_radar_only_after: 30,
            fusion_min_camera_ratio: 0.1,
            fusion_first_camera_within: 3,
            clutter_cell_m: 0.5,
            clutter_max_radial_mps: 0.15,
            clutter_memory_s: 10.0,
            clutter_min_presence_s: 2.0,
            radar_cluster_m: 3.5,
            radar_cluster_dv_mps: 0.6,
            radar_cluster_cross_mps: 0.0,
            doppler_std_mps: 0.12,
            doppler_gate_sigma: 3.0,
            doppler_gate_exempt_chi2: 4.0,
            doppler_cost_m_per_mps: 0.2,
            hide_static_tracks: true,
            moving_min_radial_mps: 0.3,
            moving_min_displacement_m: 0.0,
            moving_min_hits: 3,
            max_tracks: 128,
            accel_std_mps2: 2.0,
            vehicle_accel_std_mps2: 4.0,
            init_velocity_std_mps: 4.0,
            radar: RadarNoise::default(),
            camera: CameraNoise::default(),
            camera_depth_offset: DepthOffsets::default(),
            radar_depth_offset: DepthOffsets {
                person_m: 0.0,
                bicycle_m: 0.2,
                car_m: 0.7,
                motorcycle_m: 0.3,
                bus_m: 1.2,
                truck_m: 1.2,
            },
            radar_outline_std_m: DepthOffsets {
                person_m: 0.0,
                bicycle_m: 0.3,
                car_m: 0.8,
                motorcycle_m: 0.3,
                bus_m: 2.1,
                truck_m: 1.4,
            },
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
    /// The settings of the radar clutter map.
    pub fn clutter(&self) -> rcmot_assoc::clutter::ClutterConfig {
        rcmot_assoc::clutter::ClutterConfig {
            cell_m: self.clutter_cell_m,
            max_radial_mps: self.clutter_max_radial_mps,
            memory_s: self.clutter_memory_s,
            min_presence_s: self.clutter_min_presence_s,
        }
    }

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
            ("vehicle_accel_std_mps2", self.vehicle_accel_std_mps2),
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
            ("birth_gate_chi2", self.birth_gate_chi2),
            ("gate_chi2", self.gate_chi2),
            ("birth_same_body_m", self.birth_same_body_m),
            ("birth_same_body_vehicle_m", self.birth_same_body_vehicle_m),
            ("merge_distance_m", self.merge_distance_m),
            ("merge_distance_vehicle_m", self.merge_distance_vehicle_m),
            ("merge_velocity_mps", self.merge_velocity_mps),
            ("vehicle_speed_mps", self.vehicle_speed_mps),
            ("radar_max_azimuth_deg", self.radar_max_azimuth_deg),
            ("clutter_max_radial_mps", self.clutter_max_radial_mps),
            ("clutter_memory_s", self.clutter_memory_s),
            ("clutter_min_presence_s", self.clutter_min_presence_s),
            ("radar_cluster_m", self.radar_cluster_m),
            ("radar_cluster_dv_mps", self.radar_cluster_dv_mps),
            ("radar_cluster_cross_mps", self.radar_cluster_cross_mps),
            ("doppler_std_mps", self.doppler_std_mps),
            ("doppler_gate_sigma", self.doppler_gate_sigma),
            ("doppler_gate_exempt_chi2", self.doppler_gate_exempt_chi2),
            ("doppler_cost_m_per_mps", self.doppler_cost_m_per_mps),
            ("moving_min_radial_mps", self.moving_min_radial_mps),
            ("moving_min_displacement_m", self.moving_min_displacement_m),
        ] {
            if !nonneg(v) {
                return bad(field, "must be a finite number ≥ 0");
            }
        }
        if !self.camera_depth_offset.all().into_iter().all(nonneg) {
            return bad(
                "camera_depth_offset",
                "every offset must be a finite number ≥ 0",
            );
        }
        if !self.radar_outline_std_m.all().into_iter().all(nonneg) {
            return bad(
                "radar_outline_std_m",
                "every spread must be a finite number ≥ 0",
            );
        }
        if !self.radar_depth_offset.all().into_iter().all(nonneg) {
            return bad(
                "radar_depth_offset",
                "every offset must be a finite number ≥ 0",
            );
        }
        if !(self.clutter_cell_m.is_finite() && (0.1..=16.0).contains(&self.clutter_cell_m)) {
            return bad("clutter_cell_m", "must be in [0.1, 16] m");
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

    /// A per-class table that names some classes keeps the field's own defaults for the rest.
    #[test]
    fn partial_class_tables_keep_the_fields_defaults() {
        let d = TrackConfig::default();
        let c = TrackConfig::parse(
            "[radar_outline_std_m]\ncar_m = 1.0\n[radar_depth_offset]\nbus_m = 2.0\n[camera_depth_offset]\ncar_m = 1.5\n",
        )
        .unwrap();
        assert_eq!(c.radar_outline_std_m.car_m, 1.0);
        assert_eq!(
            c.radar_outline_std_m.person_m,
            d.radar_outline_std_m.person_m
        );
        assert_eq!(c.radar_outline_std_m.truck_m, d.radar_outline_std_m.truck_m);
        assert_eq!(c.radar_depth_offset.bus_m, 2.0);
        assert_eq!(c.radar_depth_offset.person_m, d.radar_depth_offset.person_m);
        assert_eq!(c.radar_depth_offset.car_m, d.radar_depth_offset.car_m);
        assert_eq!(c.camera_depth_offset.car_m, 1.5);
        assert_eq!(
            c.camera_depth_offset.person_m,
            d.camera_depth_offset.person_m
        );
        let e = TrackConfig::parse("[radar_outline_std_m]\ncar = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `car`"), "{e}");
        let e = TrackConfig::parse("[radar_outline_std_m]\ncar_m = -1.0\n").unwrap_err();
        assert!(e.to_string().contains("radar_outline_std_m"), "{e}");
    }
}
