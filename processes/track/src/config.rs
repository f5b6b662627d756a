//! Tracker configuration (`[track]` table of a pipeline TOML, or a file of its own), in
//! sections: `[gate]`, `[lifecycle]`, `[birth]`, `[merge]`, `[motion]`, `[static_tracks]`,
//! `[cluster]`, `[priors.*]`, `[fusion]`, `[clutter]`, `[pairing]`, `[radar]`, `[camera]`, and
//! `debug_delay_ms` at the top. Every field is optional (a section or field left out keeps its
//! default); unknown fields are errors. Loaded with `rcmot_config` ([`TrackConfig::load`],
//! [`TrackConfig::parse`]): errors name the file, line and column, or the dotted field.
//!
//! ```
//! use rcmot_track::TrackConfig;
//! let c = TrackConfig::parse("[gate]\ndistance_m = 2.5\n[priors.radar_outline_std_m]\ncar_m = 1.0\n").unwrap();
//! assert_eq!(c.gate.distance_m, 2.5);
//! assert_eq!(c.gate.chi2, TrackConfig::default().gate.chi2);
//! let e = TrackConfig::parse("[gate]\ndistance_m = -1.0\n").unwrap_err();
//! assert!(e.to_string().contains("gate.distance_m: must be > 0"), "{e}");
//! ```

use rcmot_config::{Invalid, Validate, check};
use serde::{Deserialize, Serialize};

pub use rcmot_assoc::clutter::ClutterConfig;

/// Errors of [`TrackConfig::parse`], [`TrackConfig::load`] and [`TrackConfig::validate`].
#[derive(Debug, thiserror::Error)]
pub enum TrackConfigError {
    /// The file could not be read, the TOML does not parse or has unknown or mistyped fields
    /// (the message names file, line and column), or a value is out of range (dotted field).
    #[error("{0}")]
    Config(#[from] rcmot_config::ConfigError),
    /// A field has a value outside its range (dotted field path, e.g. `gate.distance_m`).
    #[error("track config: {0}")]
    Invalid(#[from] Invalid),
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

fn radar_depth_over_default<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<DepthOffsets, D::Error> {
    Ok(PartialOffsets::deserialize(d)?.over(ClassPriors::default().radar_depth_m))
}

fn radar_outline_over_default<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<DepthOffsets, D::Error> {
    Ok(PartialOffsets::deserialize(d)?.over(ClassPriors::default().radar_outline_std_m))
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

/// Association gates and costs (`[gate]`): which (track, measurement) pairs may match.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateConfig {
    /// Association gate: a detection farther than this from a track's prediction never matches, m.
    pub distance_m: f32,
    /// Statistical association gate on top of `gate.distance_m` for radar measurements (those with a
    /// Doppler; camera-only ones keep the distance gate): a detection whose squared Mahalanobis
    /// distance to a track's prediction (innovation covariance widened by half the object's
    /// extent, for an extended object's scatterers) exceeds this never matches it (16 ≈ 4σ; an
    /// established walker's track does not jump 3 m across the line of sight onto a passing
    /// car's scatterer while its own detection is masked). 0 = distance gate only (the paper).
    pub chi2: f32,
    /// Category-consistency check: a known-class detection never matches a track of another
    /// known class.
    pub category_check: bool,
    /// Association: a radar measurement whose radial velocity differs from the one a track
    /// predicts at that place by more than this many σ (track and measurement together) never
    /// matches the track — a car crossing in front of a walker takes no detections from the
    /// walker's track. 0 = no Doppler gate.
    pub doppler_sigma: f32,
    /// The Doppler gate leaves alone a measurement whose squared Mahalanobis position distance
    /// (see `gate.chi2`) is at most this: its position already confirms the association, and a
    /// manoeuvre (a walker turning round) changes the Doppler at once but the position only
    /// gradually. Such a hit opens the track's radial velocity variance so it follows the turn.
    pub doppler_exempt_chi2: f32,
    /// Association cost per m/s of radial-velocity difference, m (of two tracks at similar
    /// distances, the one moving the way the radar measured gets the detection). 0 = distance only.
    pub doppler_cost_m_per_mps: f32,
    /// A radar measurement whose |radial velocity| is above this never matches a track of class
    /// person, m/s: a walker cannot close at car speed, and a person track that took a passing
    /// car's detection (the radar cannot tell them apart at 20 m when they meet) followed the
    /// car off. The simulator's walkers reach 1.6 m/s; raise it where people run (a jogger
    /// shows 3–4 m/s). 0 = off.
    pub person_max_radial_mps: f32,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            distance_m: 3.0,
            chi2: 16.0,
            category_check: true,
            doppler_sigma: 3.0,
            doppler_exempt_chi2: 4.0,
            doppler_cost_m_per_mps: 0.2,
            person_max_radial_mps: 2.5,
        }
    }
}

/// Track life cycle (`[lifecycle]`): M-of-N confirmation, deletion, output, capacity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LifecycleConfig {
    /// M of the M-of-N confirmation.
    pub confirm_hits: u32,
    /// N of the M-of-N confirmation (≤ 32).
    pub confirm_window: u32,
    /// K: a confirmed track is deleted after more than this many consecutive misses.
    pub max_misses: u32,
    /// K for an established track (at least `lifecycle.established_hits` hits): it may coast this long
    /// through an occlusion or a sensor gap before it is deleted (it is not output while it
    /// coasts beyond `lifecycle.output_max_misses`).
    pub max_misses_established: u32,
    /// See `lifecycle.max_misses_established`.
    pub established_hits: u32,
    /// Early deletion: a confirmed track with at least this many consecutive misses whose
    /// lifetime hit ratio (hits / updates since birth) is below `lifecycle.early_delete_hit_ratio` is
    /// deleted.
    pub early_delete_misses: u32,
    /// See `lifecycle.early_delete_misses`.
    pub early_delete_hit_ratio: f32,
    /// Confirmed tracks missed more than this many times in a row are kept but not output.
    pub output_max_misses: u32,
    /// Capacity of each tracker (internal, tentative included; output holds up to 64).
    pub max_tracks: u32,
    /// A confirmed track the camera has never matched (every radar-tracker track, a radar-only
    /// fusion track) is output only once it has this many hits: radar ghosts (multipath,
    /// sidelobes) whose Doppler matches a real object pass an M-of-N confirmation but rarely
    /// last this long. Tracks stay internal (and keep their id) until then. 0 = off.
    pub radar_only_min_hits: u32,
}

impl Default for LifecycleConfig {
    fn default() -> Self {
        Self {
            confirm_hits: 3,
            confirm_window: 5,
            max_misses: 20,
            max_misses_established: 60,
            established_hits: 30,
            early_delete_misses: 5,
            early_delete_hit_ratio: 0.5,
            output_max_misses: 5,
            max_tracks: 128,
            radar_only_min_hits: 12,
        }
    }
}

/// Track births (`[birth]`): when an unassigned measurement starts no new track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BirthConfig {
    /// No new track is started within this distance of an existing confirmed track, m.
    pub min_separation_m: f32,
    /// The same around confirmed vehicle tracks (car, bus, truck: one vehicle often gives
    /// several radar detections), m.
    pub min_separation_vehicle_m: f32,
    /// No new track is started from a measurement whose squared Mahalanobis distance to a
    /// confirmed track of a compatible class is below this (9.21 = 99 % of χ²₂): it is that
    /// track's object seen with an error, and a coasting track's uncertainty grows while a
    /// sensor is down. 0 = off.
    pub gate_chi2: f32,
    /// No new track is started from a radar measurement within this distance of a confirmed
    /// moving track whose velocity predicts the measured Doppler there (within
    /// `cluster.dv_mps`): it is another scatterer of the same body. m (0 = off).
    pub same_body_m: f32,
    /// The same around vehicle tracks (vehicle class, or faster than `motion.vehicle_speed_mps`): a
    /// car's scatterers spread over its length, m.
    pub same_body_vehicle_m: f32,
}

impl Default for BirthConfig {
    fn default() -> Self {
        Self {
            min_separation_m: 1.0,
            min_separation_vehicle_m: 2.5,
            gate_chi2: 9.21,
            same_body_m: 1.5,
            same_body_vehicle_m: 4.5,
        }
    }
}

/// Track coalescence (`[merge]`): duplicates of an older track are deleted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MergeConfig {
    /// Track coalescence: a confirmed track within `merge.distance_m` (around vehicles
    /// `merge.distance_vehicle_m`) of an older confirmed track of a compatible class, with a
    /// velocity within `merge.velocity_mps`, for this many consecutive updates is a duplicate
    /// and deleted (the older id lives on). 0 = off.
    pub updates: u32,
    /// See `merge.updates`, m.
    pub distance_m: f32,
    /// See `merge.updates`, m.
    pub distance_vehicle_m: f32,
    /// See `merge.updates`, m/s.
    pub velocity_mps: f32,
}

impl Default for MergeConfig {
    fn default() -> Self {
        Self {
            updates: 10,
            distance_m: 1.5,
            distance_vehicle_m: 3.5,
            velocity_mps: 1.0,
        }
    }
}

/// Motion model (`[motion]`): process noise, vehicles, Doppler as velocity evidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// Process noise: white acceleration σ, m/s².
    pub accel_std_mps2: f32,
    /// Process noise of vehicle tracks (car, bus, truck by class vote, or of unknown class and
    /// faster than `motion.vehicle_speed_mps`), m/s²: a car rounding a 4 m corner at 3.5 m/s
    /// accelerates sideways at 3 m/s², more than a walker does between its turns.
    pub vehicle_accel_std_mps2: f32,
    /// Initial velocity σ of a new track, m/s.
    pub init_velocity_std_mps: f32,
    /// Tracks faster than this are treated as vehicles by `merge.updates` even without a
    /// camera class, m/s (0 = class only).
    pub vehicle_speed_mps: f32,
    /// Doppler in tracking: σ of a radar measurement's radial velocity as evidence of the
    /// object's velocity (Doppler noise plus the spread between an extended object's
    /// scatterers), m/s. A radar hit also updates the track's velocity along the line of sight
    /// (a scalar Kalman update), and association gates on it (`gate.doppler_sigma`). 0 = the
    /// tracker ignores Doppler (position only, the paper's model).
    pub doppler_std_mps: f32,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            accel_std_mps2: 2.0,
            vehicle_accel_std_mps2: 4.0,
            init_velocity_std_mps: 4.0,
            vehicle_speed_mps: 2.5,
            doppler_std_mps: 0.12,
        }
    }
}

/// Static-track filter of the radar and fusion trackers (`[static_tracks]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StaticTracksConfig {
    /// Static-clutter filter of the radar and fusion trackers: a track is output only once it
    /// has shown it is an object — `static_tracks.moving_min_hits` radar hits with |radial velocity| above
    /// `static_tracks.moving_min_radial_mps`, or a camera hit (or, when `static_tracks.moving_min_displacement_m` > 0, a
    /// displacement that far from its birth point with a speed above `static_tracks.moving_min_radial_mps`).
    /// A track that stops later stays output. Static reflectors (poles, walls, parked objects)
    /// are tracked internally, so they do not spawn new tracks, but not output; an object
    /// standing still from the start, or moving exactly across the line of sight from its
    /// birth, is seen only through the camera.
    pub hide: bool,
    /// See `static_tracks.hide`, m/s.
    pub moving_min_radial_mps: f32,
    /// See `static_tracks.hide`, m (0 = off, the default: a track born on a stray detection
    /// and pulled onto a reflector "moves" that far too).
    pub moving_min_displacement_m: f32,
    /// See `static_tracks.hide`: radar hits above `static_tracks.moving_min_radial_mps` needed (one noisy
    /// Doppler estimate, or a passer-by associated once, does not make a reflector an object).
    pub moving_min_hits: u32,
    /// With `static_tracks.hide`: a track is not output while its last `still_hits` hits were
    /// radar-only with |radial velocity| ≤ `static_tracks.moving_min_radial_mps` and its speed
    /// is below `static_tracks.still_max_speed_mps` — a track that slid from an object onto a
    /// reflector the clutter map does not hold (a weak one, detected now and then), at any time
    /// after start. A camera hit or a moving radar hit ends the streak; the track keeps its id.
    /// A walker crossing the line of sight shows zero Doppler too, but a speed from its
    /// positions. 0 = off.
    pub still_hits: u32,
    /// See `static_tracks.still_hits`, m/s.
    pub still_max_speed_mps: f32,
}

impl Default for StaticTracksConfig {
    fn default() -> Self {
        Self {
            hide: true,
            moving_min_radial_mps: 0.3,
            moving_min_displacement_m: 0.0,
            moving_min_hits: 3,
            still_hits: 8,
            still_max_speed_mps: 0.6,
        }
    }
}

/// Radar detections into bodies (`[cluster]`): field of view and single linkage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    /// Radar detections farther off boresight than this are not tracked (outside the antenna
    /// field of view the azimuth estimate is poor and sidelobes dominate), degrees.
    pub max_azimuth_deg: f32,
    /// Radar detections closer than this to each other (single linkage) whose radial
    /// velocities differ by at most `cluster.dv_mps` are one object (an extended target
    /// such as a car gives a detection per scatterer); the object's measurement is their mean.
    /// 0 = every detection is its own measurement. m.
    pub distance_m: f32,
    /// See `cluster.distance_m`, m/s.
    pub dv_mps: f32,
    /// See `cluster.distance_m`: the Doppler tolerance grows by this speed × the sine of the angle
    /// between the two detections' lines of sight — the Doppler of a body moving across the line
    /// of sight changes along its length (a car at 3.5 m/s across, 20 m away: 0.6 m/s between its
    /// ends). m/s (0 = a fixed tolerance, the default). Measured at 5 m/s (session 3): fusion
    /// MOTA +0.05 on controlled-1 (0.76 → 0.81, seeds 1–4) and campus-street, but a walker next
    /// to a car crossing in front of it joins the car's body and loses its track
    /// (camera-failure, `tests/track_scenarios.rs`), so it is off by default.
    pub cross_mps: f32,
    /// See `cluster.distance_m`: two groups of detections near two different confirmed
    /// fusion tracks whose velocities differ by more than this are never one object, m/s
    /// (0 = clustering ignores the tracks). Single linkage chains: a walker 3 m in front of a
    /// car whose near face shows the walker's Doppler would otherwise join the car's body
    /// and lose its own track. Each detection belongs to the nearest track predicted within
    /// `cluster.track_radius_m`.
    pub track_split_mps: f32,
    /// See `cluster.track_split_mps`, m.
    pub track_radius_m: f32,
    /// See `cluster.track_split_mps`: a detection belongs to a track only with a Doppler
    /// within this of the radial velocity the track predicts there, m/s (0 = position only).
    pub track_doppler_mps: f32,
    /// See `cluster.track_split_mps`: a group of detections held by a walker's track (class
    /// person) reaches at most this far from the track's predicted position, m (0 = no
    /// limit).
    pub person_reach_m: f32,
    /// See `cluster.track_split_mps`: a detection within half of this distance of a car's
    /// track (class car; a camera's class, so the radar-only tracker never has one) belongs to
    /// it, links to others up to this far (instead of `cluster.distance_m`), and the car's
    /// group reaches at most this far from the track's predicted radar face, m (0 = off). A car
    /// is longer than the linkage distance: turning a corner, its rear and front scatterers are
    /// 3.5–4.8 m apart, the track kept the rear and lost the car (camera-failure 3 with
    /// `[tdm] refine`). Measured and not adopted: the same for trucks and buses (neutral) and
    /// for fast tracks of unknown class (urban-intersection −0.5 ± 0.4 fusion MOTA, tuning
    /// seeds 1–10).
    pub car_link_m: f32,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self {
            max_azimuth_deg: 60.0,
            distance_m: 3.5,
            dv_mps: 0.6,
            cross_mps: 0.0,
            track_split_mps: 1.0,
            track_radius_m: 0.5,
            track_doppler_mps: 3.0,
            person_reach_m: 1.5,
            car_link_m: 5.0,
        }
    }
}

/// Per-class geometry priors (`[priors.*]` tables; a table that names some classes keeps the field's own defaults for the others).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassPriors {
    /// Class prior of the object centre behind its box's ground point.
    pub camera_depth_m: DepthOffsets,
    /// Class prior of the object centre behind the mean of its radar scatterers (the radar sees
    /// the faces turned to it), applied to radar-sourced hits of tracks whose class is known.
    #[serde(deserialize_with = "radar_depth_over_default")]
    pub radar_depth_m: DepthOffsets,
    /// Spread (1σ, m, along the heading) of where on an object's outline a radar body's
    /// position lies, by class. A vehicle's detections come from whichever of its corners and
    /// faces the CFAR picks up this frame, metres apart from frame to frame; this is added to
    /// the radar measurement covariance of tracks of known class (across the heading at 0.4 of
    /// it; isotropic below `motion.vehicle_speed_mps`), so the filter averages the jumps instead of
    /// following them. 0 = off for that class.
    #[serde(deserialize_with = "radar_outline_over_default")]
    pub radar_outline_std_m: DepthOffsets,
}

impl Default for ClassPriors {
    fn default() -> Self {
        Self {
            camera_depth_m: DepthOffsets::default(),
            radar_depth_m: DepthOffsets {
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
        }
    }
}

/// Radar–camera fusion (`[fusion]`): the two-stage association and the radar-only filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Fusion stage 1: a radar–camera pair with a CFD score above this (and within
    /// `fusion.gate_m`) is matched first.
    pub cfd_threshold: f32,
    /// Fusion: maximum distance between a radar detection and a camera ground point, m.
    pub gate_m: f32,
    /// Fusion: a track whose camera-matched share of updates (among those where a usable,
    /// calibrated camera could have seen it) is below `fusion.min_camera_ratio` is not output
    /// once the camera had this many chances — static radar clutter is not an object. Tracks
    /// born while the camera is down or uncalibrated are output until then. 0 = output
    /// radar-only fusion tracks always (the paper's behaviour).
    pub hide_radar_only_after: u32,
    /// See `fusion.hide_radar_only_after`.
    pub min_camera_ratio: f32,
    /// The `fusion.min_camera_ratio` rule spares a track the radar last measured and whose
    /// speed is above this, m/s: a reflector stands still, and a moving object the radar keeps
    /// measuring is not one (a car at the image edge, whose clipped boxes miss the pairing
    /// gate, was hidden for its last seconds in view). 0 = the rule applies to every track.
    pub min_camera_ratio_max_speed_mps: f32,
    /// Fusion: a track the camera has never matched is not output once a usable camera could
    /// have seen it (its position inside the image) this many times — a radar ghost until the
    /// camera confirms it. Tracks outside the camera's view, or while it is down or
    /// uncalibrated, are not affected. 0 = off.
    pub first_camera_within: u32,
    /// Fusion: a track the radar has never matched is not output once a working radar could
    /// have seen it (inside its field of view, `cluster.max_azimuth_deg`) this many times — a
    /// camera placement of an object the radar already tracks elsewhere, or a camera false
    /// positive. While the radar is down nothing changes, so fusion rides on the camera through a
    /// radar outage. 0 = off.
    pub first_radar_within: u32,
    /// Fusion: a matched radar–camera pair is placed at the covariance-weighted mean of both
    /// positions (radar range, camera bearing) instead of the radar's position (the paper's).
    /// Off by default: it gained 0.1–2.2 fusion MOTA on the tuning presets, but on
    /// camera-failure seed 4 a car and a walker got new ids across the camera outage
    /// (`tests/track_scenarios.rs`, `ids_through_outages_over_five_seeds`; not yet understood).
    pub combine_positions: bool,
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            cfd_threshold: 0.8,
            gate_m: 3.0,
            hide_radar_only_after: 30,
            min_camera_ratio: 0.1,
            min_camera_ratio_max_speed_mps: 0.5,
            first_camera_within: 3,
            first_radar_within: 5,
            combine_positions: false,
        }
    }
}

/// Radar–camera frame pairing and sensor timeouts (`[pairing]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PairingConfig {
    /// A radar frame is paired with the nearest camera frame within this time, ms.
    pub tolerance_ms: f32,
    /// Longest a radar frame waits for its camera partner, ms.
    pub wait_ms: f32,
    /// The radar is considered down after this long without a radar frame, ms (≈ 3 periods).
    pub radar_timeout_ms: f32,
    /// The camera is considered down after this long without a camera frame, ms.
    pub camera_timeout_ms: f32,
}

impl Default for PairingConfig {
    fn default() -> Self {
        Self {
            tolerance_ms: 20.0,
            wait_ms: 15.0,
            radar_timeout_ms: 100.0,
            camera_timeout_ms: 100.0,
        }
    }
}

/// Configuration of the three trackers and of the radar–camera frame pairing (see the
/// [module docs](self) for the sections).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// Association gates and costs.
    pub gate: GateConfig,
    /// Track life cycle.
    pub lifecycle: LifecycleConfig,
    /// Track births.
    pub birth: BirthConfig,
    /// Track coalescence.
    pub merge: MergeConfig,
    /// Motion model.
    pub motion: MotionConfig,
    /// Static-track filter.
    pub static_tracks: StaticTracksConfig,
    /// Radar bodies.
    pub cluster: ClusterConfig,
    /// Per-class geometry priors.
    pub priors: ClassPriors,
    /// Radar–camera fusion.
    pub fusion: FusionConfig,
    /// Static-clutter map of the radar detections (see `rcmot_assoc::clutter`).
    pub clutter: ClutterConfig,
    /// Frame pairing and sensor timeouts.
    pub pairing: PairingConfig,
    /// Radar measurement noise.
    pub radar: RadarNoise,
    /// Camera measurement noise.
    pub camera: CameraNoise,
    /// Debug: added delay per update (slow-consumer tests), ms.
    pub debug_delay_ms: f32,
}

impl TrackConfig {
    /// Parses a TOML table (unknown fields are errors) and validates it.
    pub fn parse(text: &str) -> Result<Self, TrackConfigError> {
        Ok(rcmot_config::parse(text, "track config")?)
    }

    /// Reads and parses a tracker configuration file.
    pub fn load(path: &std::path::Path) -> Result<Self, TrackConfigError> {
        Ok(rcmot_config::load(path)?)
    }

    /// Checks ranges (the first bad field, as a dotted path).
    pub fn validate(&self) -> Result<(), TrackConfigError> {
        Ok(Validate::validate(self)?)
    }
}

/// Each `(name, value)` finite and ≥ 0.
fn non_negative(fields: &[(&str, f32)]) -> Result<(), Invalid> {
    fields
        .iter()
        .try_for_each(|&(f, v)| check::non_negative(f, v as f64))
}

impl Validate for GateConfig {
    fn validate(&self) -> Result<(), Invalid> {
        check::positive("distance_m", self.distance_m as f64)?;
        non_negative(&[
            ("chi2", self.chi2),
            ("doppler_sigma", self.doppler_sigma),
            ("doppler_exempt_chi2", self.doppler_exempt_chi2),
            ("doppler_cost_m_per_mps", self.doppler_cost_m_per_mps),
            ("person_max_radial_mps", self.person_max_radial_mps),
        ])
    }
}

impl Validate for LifecycleConfig {
    fn validate(&self) -> Result<(), Invalid> {
        check::int_in_range("confirm_window", self.confirm_window as u64, 1, 32)?;
        if self.confirm_hits == 0 || self.confirm_hits > self.confirm_window {
            return Err(Invalid::new(
                "confirm_hits",
                format!(
                    "must be in 1..=confirm_window ({}), got {}",
                    self.confirm_window, self.confirm_hits
                ),
            ));
        }
        check::int_in_range("max_tracks", self.max_tracks as u64, 1, 1024)?;
        check::in_range(
            "early_delete_hit_ratio",
            self.early_delete_hit_ratio as f64,
            0.0,
            1.0,
        )
    }
}

impl Validate for BirthConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("min_separation_m", self.min_separation_m),
            ("min_separation_vehicle_m", self.min_separation_vehicle_m),
            ("gate_chi2", self.gate_chi2),
            ("same_body_m", self.same_body_m),
            ("same_body_vehicle_m", self.same_body_vehicle_m),
        ])
    }
}

impl Validate for MergeConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("distance_m", self.distance_m),
            ("distance_vehicle_m", self.distance_vehicle_m),
            ("velocity_mps", self.velocity_mps),
        ])
    }
}

impl Validate for MotionConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("accel_std_mps2", self.accel_std_mps2),
            ("vehicle_accel_std_mps2", self.vehicle_accel_std_mps2),
            ("init_velocity_std_mps", self.init_velocity_std_mps),
            ("vehicle_speed_mps", self.vehicle_speed_mps),
            ("doppler_std_mps", self.doppler_std_mps),
        ])
    }
}

impl Validate for StaticTracksConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("moving_min_radial_mps", self.moving_min_radial_mps),
            ("moving_min_displacement_m", self.moving_min_displacement_m),
            ("still_max_speed_mps", self.still_max_speed_mps),
        ])
    }
}

impl Validate for ClusterConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("max_azimuth_deg", self.max_azimuth_deg),
            ("distance_m", self.distance_m),
            ("dv_mps", self.dv_mps),
            ("cross_mps", self.cross_mps),
            ("track_split_mps", self.track_split_mps),
            ("track_radius_m", self.track_radius_m),
            ("track_doppler_mps", self.track_doppler_mps),
            ("person_reach_m", self.person_reach_m),
            ("car_link_m", self.car_link_m),
        ])
    }
}

impl Validate for DepthOffsets {
    fn validate(&self) -> Result<(), Invalid> {
        let names = [
            "person_m",
            "bicycle_m",
            "car_m",
            "motorcycle_m",
            "bus_m",
            "truck_m",
        ];
        names
            .iter()
            .zip(self.all())
            .try_for_each(|(f, v)| check::non_negative(f, v as f64))
    }
}

impl Validate for ClassPriors {
    fn validate(&self) -> Result<(), Invalid> {
        let w = |name| move |e: Invalid| e.within(name);
        self.camera_depth_m
            .validate()
            .map_err(w("camera_depth_m"))?;
        self.radar_depth_m.validate().map_err(w("radar_depth_m"))?;
        self.radar_outline_std_m
            .validate()
            .map_err(w("radar_outline_std_m"))
    }
}

impl Validate for FusionConfig {
    fn validate(&self) -> Result<(), Invalid> {
        check::in_range("cfd_threshold", self.cfd_threshold as f64, 0.0, 1.0)?;
        check::positive("gate_m", self.gate_m as f64)?;
        check::in_range("min_camera_ratio", self.min_camera_ratio as f64, 0.0, 1.0)?;
        check::non_negative(
            "min_camera_ratio_max_speed_mps",
            self.min_camera_ratio_max_speed_mps as f64,
        )
    }
}

impl Validate for PairingConfig {
    fn validate(&self) -> Result<(), Invalid> {
        non_negative(&[
            ("tolerance_ms", self.tolerance_ms),
            ("wait_ms", self.wait_ms),
            ("radar_timeout_ms", self.radar_timeout_ms),
            ("camera_timeout_ms", self.camera_timeout_ms),
        ])
    }
}

impl Validate for RadarNoise {
    fn validate(&self) -> Result<(), Invalid> {
        check::positive("range_std_m", self.range_std_m as f64)?;
        check::non_negative("azimuth_std_rad", self.azimuth_std_rad as f64)?;
        check::positive("min_cross_std_m", self.min_cross_std_m as f64)
    }
}

impl Validate for CameraNoise {
    fn validate(&self) -> Result<(), Invalid> {
        check::positive("min_std_m", self.min_std_m as f64)?;
        non_negative(&[
            ("reproj_error_scale", self.reproj_error_scale),
            ("range_std_per_m", self.range_std_per_m),
        ])
    }
}

impl Validate for TrackConfig {
    fn validate(&self) -> Result<(), Invalid> {
        let w = |name| move |e: Invalid| e.within(name);
        self.gate.validate().map_err(w("gate"))?;
        self.lifecycle.validate().map_err(w("lifecycle"))?;
        self.birth.validate().map_err(w("birth"))?;
        self.merge.validate().map_err(w("merge"))?;
        self.motion.validate().map_err(w("motion"))?;
        self.static_tracks.validate().map_err(w("static_tracks"))?;
        self.cluster.validate().map_err(w("cluster"))?;
        self.priors.validate().map_err(w("priors"))?;
        self.fusion.validate().map_err(w("fusion"))?;
        Validate::validate(&self.clutter).map_err(w("clutter"))?;
        self.pairing.validate().map_err(w("pairing"))?;
        self.radar.validate().map_err(w("radar"))?;
        self.camera.validate().map_err(w("camera"))?;
        check::non_negative("debug_delay_ms", self.debug_delay_ms as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_unknown_fields_fail() {
        TrackConfig::default().validate().unwrap();
        let c =
            TrackConfig::parse("[gate]\ndistance_m = 2.5\n[radar]\nrange_std_m = 0.1\n").unwrap();
        assert_eq!(c.gate.distance_m, 2.5);
        assert_eq!(c.gate.chi2, GateConfig::default().chi2);
        assert_eq!(c.radar.range_std_m, 0.1);
        assert_eq!(
            c.radar.azimuth_std_rad,
            RadarNoise::default().azimuth_std_rad
        );
        // The old flat names are unknown fields now, with their line.
        let e = TrackConfig::parse("\ngate_m = 2.5").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("track config:2:1: unknown field `gate_m`"),
            "{e}"
        );
        let e = TrackConfig::parse("[gate]\ndistance = 2.5").unwrap_err();
        assert!(e.to_string().contains("unknown field `distance`"), "{e}");
        let e = TrackConfig::parse("[lifecycle]\nconfirm_hits = 9").unwrap_err();
        assert!(e.to_string().contains("lifecycle.confirm_hits"), "{e}");
        let e = TrackConfig::parse("[gate]\ndistance_m = -1.0").unwrap_err();
        assert!(
            e.to_string().contains("gate.distance_m: must be > 0"),
            "{e}"
        );
        let e = TrackConfig::parse("[clutter]\ncell_m = 0.01").unwrap_err();
        assert!(e.to_string().contains("clutter.cell_m"), "{e}");
    }

    /// A per-class table that names some classes keeps the field's own defaults for the rest.
    #[test]
    fn partial_class_tables_keep_the_fields_defaults() {
        let d = TrackConfig::default().priors;
        let c = TrackConfig::parse(
            "[priors.radar_outline_std_m]\ncar_m = 1.0\n[priors.radar_depth_m]\nbus_m = 2.0\n[priors.camera_depth_m]\ncar_m = 1.5\n",
        )
        .unwrap()
        .priors;
        assert_eq!(c.radar_outline_std_m.car_m, 1.0);
        assert_eq!(
            c.radar_outline_std_m.person_m,
            d.radar_outline_std_m.person_m
        );
        assert_eq!(c.radar_outline_std_m.truck_m, d.radar_outline_std_m.truck_m);
        assert_eq!(c.radar_depth_m.bus_m, 2.0);
        assert_eq!(c.radar_depth_m.person_m, d.radar_depth_m.person_m);
        assert_eq!(c.radar_depth_m.car_m, d.radar_depth_m.car_m);
        assert_eq!(c.camera_depth_m.car_m, 1.5);
        assert_eq!(c.camera_depth_m.person_m, d.camera_depth_m.person_m);
        let e = TrackConfig::parse("[priors.radar_outline_std_m]\ncar = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `car`"), "{e}");
        let e = TrackConfig::parse("[priors.radar_outline_std_m]\ncar_m = -1.0\n").unwrap_err();
        assert!(
            e.to_string().contains("priors.radar_outline_std_m.car_m"),
            "{e}"
        );
    }

    /// The sections' defaults are the values the flat config had (replays stay identical).
    #[test]
    fn section_defaults_are_the_former_flat_defaults() {
        let c = TrackConfig::default();
        assert_eq!(
            (
                c.gate.distance_m,
                c.gate.chi2,
                c.lifecycle.confirm_hits,
                c.lifecycle.max_tracks
            ),
            (3.0, 16.0, 3, 128)
        );
        assert_eq!((c.clutter.cell_m, c.clutter.min_presence_s), (0.5, 2.0));
        assert_eq!((c.pairing.tolerance_ms, c.pairing.wait_ms), (20.0, 15.0));
        assert_eq!(c.priors.radar_depth_m.car_m, 0.7);
        assert_eq!(c.priors.camera_depth_m.car_m, 1.2);
        assert_eq!(c.fusion.hide_radar_only_after, 30);
    }
}
