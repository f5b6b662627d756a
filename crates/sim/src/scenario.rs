//! Scenario files: what the simulated world contains (TOML, `deny_unknown_fields`).
//!
//! A scenario names the radar profile and pose, the camera (intrinsics, mounting, detector
//! model), the objects with their trajectories, static clutter, noise, sensor outages and
//! decalibration events. Every section except `objects` has defaults, so a minimal file is
//!
//! ```
//! # #[cfg(feature = "truth")] {
//! let s = rcmot_sim::Scenario::parse(
//!     "duration_s = 5.0\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, -4.0, 10.0], [5.0, 4.0, 10.0]]\n",
//!     "inline.toml",
//! ).unwrap();
//! assert_eq!(s.objects.len(), 1);
//! assert_eq!(s.camera.width_px, 640);
//! # }
//! ```
//!
//! Coordinates: the world frame is the radar's ground frame when the radar pose is left at its
//! default (x right, y forward, z up, metres, origin on the ground below the radar). Angles in
//! degrees; yaw is measured from +y towards +x (the azimuth convention of DESIGN.md).

use rcmot_radar::RadarConfig;
use serde::{Deserialize, Serialize};
use shm_types::ObjectClass;
use std::path::{Path, PathBuf};

/// The shipped default radar profile, embedded so presets work from any directory.
pub const DEFAULT_RADAR_CFG_PATH: &str = "configs/radar/awr1843_rad256.cfg";
/// Text of [`DEFAULT_RADAR_CFG_PATH`].
pub const DEFAULT_RADAR_CFG: &str = include_str!("../../../configs/radar/awr1843_rad256.cfg");

/// The preset scenarios shipped under `scenarios/`, embedded: `(name, TOML text)`.
pub const PRESETS: &[(&str, &str)] = &[
    ("controlled-1", include_str!("../../../scenarios/controlled-1.toml")),
    ("controlled-2", include_str!("../../../scenarios/controlled-2.toml")),
    ("controlled-3", include_str!("../../../scenarios/controlled-3.toml")),
    ("campus-street", include_str!("../../../scenarios/campus-street.toml")),
    (
        "urban-intersection",
        include_str!("../../../scenarios/urban-intersection.toml"),
    ),
    ("camera-failure", include_str!("../../../scenarios/camera-failure.toml")),
    ("radar-failure", include_str!("../../../scenarios/radar-failure.toml")),
    (
        "radar-then-camera-failure",
        include_str!("../../../scenarios/radar-then-camera-failure.toml"),
    ),
    ("decalibration", include_str!("../../../scenarios/decalibration.toml")),
];

/// Largest scenario file (bytes), checked before the TOML is parsed: parsing builds every
/// value, so a 60 MB file of 10^6 objects cost 3.9 GB before the object count was looked at.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;
/// Most objects in a scenario (also checked on the raw text, before parsing).
pub const MAX_OBJECTS: usize = 256;
/// Longest scenario (s). Live generators loop it; `rcmot sim` writes it.
pub const MAX_DURATION_S: f64 = 3600.0;
/// Most entries of one list in a scenario (`waypoints`, `path_m`, `speed_profile`,
/// `clutter.points`, `outages`, `decalibrations`).
pub const MAX_LIST_LEN: usize = 10_000;
/// Largest recording `rcmot sim` writes (bytes, `adc.bin` + CSVs, estimated before writing).
pub const MAX_RECORDING_BYTES: u64 = 8 << 30;

/// Errors of loading or validating a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the schema (the message names line and column).
    #[error("{origin}: {message}")]
    Toml {
        /// File name or preset label.
        origin: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A value parses but is out of range or inconsistent.
    #[error("{origin}: {field}: {reason}")]
    Invalid {
        /// File name or preset label.
        origin: String,
        /// The offending field, e.g. `objects[2].waypoints`.
        field: String,
        /// Why it is rejected.
        reason: String,
    },
    /// Neither a preset name nor an existing file.
    #[error("unknown scenario {name:?}: not a file and not a preset (presets: {available})")]
    UnknownPreset {
        /// What was asked for.
        name: String,
        /// The preset names.
        available: String,
    },
    /// The radar `.cfg` the scenario names is invalid.
    #[error("scenario {origin}: radar config: {source}")]
    RadarConfig {
        /// The scenario file.
        origin: String,
        /// The config error (names file and line).
        source: Box<rcmot_radar::RadarConfigError>,
    },
}

/// Object classes the simulator knows (the RADDet/COCO names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SimClass {
    /// A pedestrian (limb micro-Doppler).
    Person,
    /// A bicycle with rider.
    Bicycle,
    /// A car.
    Car,
    /// A motorcycle with rider.
    Motorcycle,
    /// A bus.
    Bus,
    /// A truck.
    Truck,
}

impl SimClass {
    /// The shared-memory class.
    pub fn object_class(self) -> ObjectClass {
        match self {
            Self::Person => ObjectClass::Person,
            Self::Bicycle => ObjectClass::Bicycle,
            Self::Car => ObjectClass::Car,
            Self::Motorcycle => ObjectClass::Motorcycle,
            Self::Bus => ObjectClass::Bus,
            Self::Truck => ObjectClass::Truck,
        }
    }

    /// Default physical extent `[length, width, height]` in metres.
    pub fn default_extent_m(self) -> [f64; 3] {
        match self {
            Self::Person => [0.45, 0.55, 1.75],
            Self::Bicycle => [1.8, 0.6, 1.75],
            Self::Car => [4.5, 1.8, 1.5],
            Self::Motorcycle => [2.1, 0.8, 1.5],
            Self::Bus => [12.0, 2.5, 3.2],
            Self::Truck => [8.0, 2.5, 3.0],
        }
    }

    /// Default radius (m) of a `path_m` corner: people turn on the spot, vehicles cannot (a
    /// car's kerb-to-kerb turning circle is 10–12 m; the path is that of its centre).
    pub fn default_turn_radius_m(self) -> f64 {
        match self {
            Self::Person => 0.0,
            Self::Bicycle => 2.0,
            Self::Car | Self::Motorcycle => 4.0,
            Self::Bus | Self::Truck => 8.0,
        }
    }

    /// Default radar cross-section in m² (77 GHz, typical aspect).
    pub fn default_rcs_m2(self) -> f64 {
        match self {
            Self::Person => 0.6,
            Self::Bicycle => 2.0,
            Self::Car => 10.0,
            Self::Motorcycle => 4.0,
            Self::Bus => 50.0,
            Self::Truck => 30.0,
        }
    }

    /// True for classes with moving limbs (walking or pedalling micro-Doppler).
    pub fn has_limbs(self) -> bool {
        matches!(self, Self::Person | Self::Bicycle)
    }
}

/// Radar section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadarSection {
    /// TI mmWave `.cfg` file, relative to the scenario file, then to the working directory.
    /// Absent: the shipped default profile (embedded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cfg: Option<String>,
    /// Radar position in the world, x (m).
    pub x_m: f64,
    /// Radar position in the world, y (m).
    pub y_m: f64,
    /// Mounting height above ground (m).
    pub height_m: f64,
    /// Boresight yaw in the world, from +y towards +x (degrees).
    pub yaw_deg: f64,
    /// Half-angle of the field of view (degrees): objects outside are left out of `gt.csv`.
    pub fov_deg: f64,
    /// ADC amplitude (counts) of a 1 m² point target at 10 m on boresight; scales the radar
    /// equation `A ∝ √σ / R²`.
    pub amplitude_counts_1m2_at_10m: f64,
    /// Amplitude factor applied to a scatterer whose line of sight passes through a nearer
    /// object (radar shadowing), e.g. 0.2 ≈ −14 dB.
    pub shadow_amplitude_factor: f64,
}

impl Default for RadarSection {
    fn default() -> Self {
        Self {
            cfg: None,
            x_m: 0.0,
            y_m: 0.0,
            height_m: 1.0,
            yaw_deg: 0.0,
            fov_deg: 60.0,
            amplitude_counts_1m2_at_10m: 40.0,
            shadow_amplitude_factor: 0.2,
        }
    }
}

/// Camera detector model: how the simulated detector errs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorSection {
    /// Standard deviation of each box edge (px), at a 100 px tall box; scales with √(height/100).
    pub box_noise_px: f64,
    /// Probability that a visible, unoccluded object is missed in a frame.
    pub miss_rate: f64,
    /// Extra miss probability from weather (rain): added to `miss_rate`.
    pub weather_miss_rate: f64,
    /// Mean number of false-positive boxes per frame (Poisson).
    pub false_positives_per_frame: f64,
    /// Probability that a detection gets a confusable class (person↔bicycle, car↔truck, ...).
    pub class_confusion: f64,
    /// An object whose box is covered by nearer objects by more than this fraction is missed.
    pub occlusion_miss_fraction: f64,
    /// Boxes lower than this (px) are missed (too small to detect).
    pub min_box_height_px: f64,
    /// Fraction of the box that must lie inside the image for a detection.
    pub min_visible_fraction: f64,
    /// Mean confidence of large, unoccluded detections.
    pub confidence_mean: f64,
    /// Standard deviation of the confidence.
    pub confidence_std: f64,
}

impl Default for DetectorSection {
    fn default() -> Self {
        Self {
            box_noise_px: 2.0,
            miss_rate: 0.05,
            weather_miss_rate: 0.0,
            false_positives_per_frame: 0.05,
            class_confusion: 0.02,
            occlusion_miss_fraction: 0.6,
            min_box_height_px: 12.0,
            min_visible_fraction: 0.5,
            confidence_mean: 0.85,
            confidence_std: 0.07,
        }
    }
}

/// Camera section: intrinsics, mounting relative to the radar, rate and detector model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Focal length in x (px).
    pub fx_px: f64,
    /// Focal length in y (px).
    pub fy_px: f64,
    /// Principal point u (px).
    pub cx_px: f64,
    /// Principal point v (px).
    pub cy_px: f64,
    /// Camera height above ground (m).
    pub height_m: f64,
    /// Pitch (degrees), negative looking down.
    pub pitch_deg: f64,
    /// Yaw relative to the radar boresight (degrees, positive to the right).
    pub yaw_deg: f64,
    /// Roll (degrees, positive clockwise as seen from behind the camera).
    pub roll_deg: f64,
    /// Offset from the radar along the radar's x axis (m).
    pub offset_x_m: f64,
    /// Offset from the radar along the radar's y axis (m).
    pub offset_y_m: f64,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Time of camera frame 0 relative to radar frame 0 (ms), in `[0, 1000/rate_hz)`.
    pub time_offset_ms: f64,
    /// The simulated detector.
    pub detector: DetectorSection,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            width_px: 640,
            height_px: 480,
            fx_px: 545.0,
            fy_px: 545.0,
            cx_px: 315.0,
            cy_px: 250.0,
            height_m: 1.635,
            pitch_deg: -5.0,
            yaw_deg: 0.0,
            roll_deg: 0.0,
            offset_x_m: 0.0,
            offset_y_m: 0.0,
            rate_hz: 30.0,
            time_offset_ms: 0.0,
            detector: DetectorSection::default(),
        }
    }
}

/// Receiver noise and target scintillation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSection {
    /// Standard deviation of the thermal noise per I and Q component (ADC counts).
    pub thermal_std_counts: f64,
    /// Frame-to-frame log-normal fluctuation of each moving scatterer's RCS (dB, 1σ).
    pub rcs_fluctuation_db: f64,
}

impl Default for NoiseSection {
    fn default() -> Self {
        Self {
            thermal_std_counts: 20.0,
            rcs_fluctuation_db: 1.5,
        }
    }
}

/// One fixed clutter reflector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClutterPoint {
    /// World x (m).
    pub x_m: f64,
    /// World y (m).
    pub y_m: f64,
    /// Height above ground (m).
    #[serde(default = "half_metre")]
    pub z_m: f64,
    /// Radar cross-section (m²).
    pub rcs_m2: f64,
}

fn half_metre() -> f64 {
    0.5
}

/// Static clutter: fixed reflectors plus random ones drawn from the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterSection {
    /// Explicit reflectors (poles, parked objects, walls).
    pub points: Vec<ClutterPoint>,
    /// Number of random ground reflectors.
    pub random_count: u32,
    /// RCS range `[min, max]` of the random reflectors (m², log-uniform).
    pub random_rcs_m2: [f64; 2],
    /// Region `[x_min, x_max, y_min, y_max]` of the random reflectors (world, m).
    pub random_region_m: [f64; 4],
}

impl Default for ClutterSection {
    fn default() -> Self {
        Self {
            points: Vec::new(),
            random_count: 0,
            random_rcs_m2: [0.05, 1.0],
            random_region_m: [-15.0, 15.0, 2.0, 40.0],
        }
    }
}

/// One simulated object and its trajectory.
///
/// The trajectory is either `waypoints` (`[t_s, x_m, y_m]`, linear in between, held before the
/// first and after the last) or a `path_m` polyline travelled at `speed_mps` or along a
/// `speed_profile` (`[t_s, v_mps]`, linear in between) from `start_s`; a `closed` path repeats
/// forever, an open one ends at its last point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Track id in the ground truth (default: index + 1). Unique.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
    /// Class.
    pub class: SimClass,
    /// `[length, width, height]` (m); default by class.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extent_m: Option<[f64; 3]>,
    /// Radar cross-section (m²); default by class.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rcs_m2: Option<f64>,
    /// Timed waypoints `[t_s, x_m, y_m]`, times strictly increasing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub waypoints: Vec<[f64; 3]>,
    /// Path polyline `[x_m, y_m]` (alternative to `waypoints`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path_m: Vec<[f64; 2]>,
    /// The path returns to its first point and repeats.
    #[serde(default)]
    pub closed: bool,
    /// Constant speed along the path (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Radius (m) of the arc that replaces each corner of `path_m` (default by class: 0 for a
    /// person, who can pivot; 4 m for a car). Clamped so an arc uses at most half of each
    /// adjacent segment; a reversal (turn over 175°) stays a sharp turn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_radius_m: Option<f64>,
    /// Speed profile `[t_s, v_mps]` along the path (overrides `speed_mps`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub speed_profile: Vec<[f64; 2]>,
    /// Time the object starts moving along its path (s).
    #[serde(default)]
    pub start_s: f64,
    /// The object exists from this time (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub appear_s: Option<f64>,
    /// The object exists until this time (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disappear_s: Option<f64>,
    /// Fixed heading (degrees from +y towards +x) used while the object stands still.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
}

/// Which sensor an outage silences.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensor {
    /// The radar (no ADC frames).
    Radar,
    /// The camera (no detection frames).
    Camera,
}

/// A sensor silent from `start_s` (inclusive) to `end_s` (exclusive).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    /// The silenced sensor.
    pub sensor: Sensor,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// A step change of the camera pose at `t_s` (deltas accumulate over events).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Decalibration {
    /// Time of the change (s).
    pub t_s: f64,
    /// Yaw change (degrees).
    #[serde(default)]
    pub delta_yaw_deg: f64,
    /// Pitch change (degrees).
    #[serde(default)]
    pub delta_pitch_deg: f64,
    /// Roll change (degrees).
    #[serde(default)]
    pub delta_roll_deg: f64,
    /// Offset change along radar x (m).
    #[serde(default)]
    pub delta_x_m: f64,
    /// Offset change along radar y (m).
    #[serde(default)]
    pub delta_y_m: f64,
    /// Height change (m).
    #[serde(default)]
    pub delta_height_m: f64,
}

/// A complete scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name.
    #[serde(default)]
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// Length (s). Live generators loop the scenario with this period.
    pub duration_s: f64,
    /// Random seed (noise, detector errors, clutter), overridable with `--seed`.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The radar.
    #[serde(default)]
    pub radar: RadarSection,
    /// The camera.
    #[serde(default)]
    pub camera: CameraSection,
    /// Receiver noise.
    #[serde(default)]
    pub noise: NoiseSection,
    /// Static clutter.
    #[serde(default)]
    pub clutter: ClutterSection,
    /// Objects.
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    /// Sensor outages.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<Outage>,
    /// Camera pose changes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decalibrations: Vec<Decalibration>,
    /// Where the scenario came from (for messages and relative paths).
    #[serde(skip)]
    pub origin: String,
    /// Directory relative `cfg` paths are resolved against first.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

fn default_seed() -> u64 {
    1
}

impl Scenario {
    /// Loads a preset by name (see [`PRESETS`]) or a scenario file by path.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some((name, text)) = PRESETS.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text, &format!("preset {name}"));
        }
        let p = Path::new(name_or_path);
        if p.is_file() {
            return Self::from_file(p);
        }
        Err(ScenarioError::UnknownPreset {
            name: name_or_path.to_string(),
            available: PRESETS
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// Reads and validates a scenario file; relative `cfg` paths resolve against its directory.
    /// A file over [`MAX_SCENARIO_BYTES`] is refused before it is read.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let io = |source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        };
        let len = std::fs::metadata(path).map_err(io)?.len();
        if len > MAX_SCENARIO_BYTES {
            return Err(too_big(&path.display().to_string(), len));
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        let mut s = Self::parse(&text, &path.display().to_string())?;
        s.base_dir = path.parent().map(Path::to_path_buf);
        Ok(s)
    }

    /// Parses and validates scenario TOML (through `rcmot_config`); `origin` labels messages.
    /// Size and object count are checked on the text before it is parsed.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        if text.len() as u64 > MAX_SCENARIO_BYTES {
            return Err(too_big(origin, text.len() as u64));
        }
        let objects = text
            .lines()
            .filter(|l| l.trim_start().starts_with("[[objects]]"))
            .count();
        if objects > MAX_OBJECTS {
            return Err(ScenarioError::Invalid {
                origin: origin.to_string(),
                field: "objects".into(),
                reason: format!("{objects} objects, at most {MAX_OBJECTS}"),
            });
        }
        let mut s: Scenario = rcmot_config::parse_unvalidated(text, origin).map_err(|e| match e {
            rcmot_config::ConfigError::Parse {
                line,
                column,
                message,
                ..
            } => ScenarioError::Toml {
                origin: origin.to_string(),
                message: format!("line {line}, column {column}: {message}"),
            },
            other => ScenarioError::Toml {
                origin: origin.to_string(),
                message: other.to_string(),
            },
        })?;
        s.origin = origin.to_string();
        s.validate()?;
        Ok(s)
    }

    /// Bytes `rcmot sim` would write for this scenario with radar profile `radar` (an upper
    /// estimate: `adc.bin` exactly, the CSVs at their widest row per object and frame).
    pub fn recording_bytes(&self, radar: &RadarConfig) -> u64 {
        let period_ns = radar.frame_period_ns().max(1);
        let radar_frames = (self.duration_s.max(0.0) * 1e9 / period_ns as f64).ceil();
        let camera_frames = (self.duration_s.max(0.0) * self.camera.rate_hz).ceil();
        let adc = radar_frames * radar.adc_frame_len() as f64 * 4.0;
        let objects = self.objects.len() as f64 + 1.0;
        let fps = self.camera.detector.false_positives_per_frame;
        let csv = radar_frames * objects * 96.0 + camera_frames * (objects + fps + 1.0) * 96.0;
        let total = adc + csv;
        if total >= u64::MAX as f64 {
            u64::MAX
        } else {
            total as u64
        }
    }

    /// Refuses a scenario whose recording would exceed [`MAX_RECORDING_BYTES`] (field
    /// `duration_s`); `rcmot sim` and `rcmot validate` call it before anything is written.
    pub fn check_recording_size(&self, radar: &RadarConfig) -> Result<(), ScenarioError> {
        let bytes = self.recording_bytes(radar);
        if bytes > MAX_RECORDING_BYTES {
            return Err(self.invalid(
                "duration_s",
                format!(
                    "{} s would make a {:.1} GB recording ({} ADC bytes per frame at {:.1} fps), \
                     more than the {:.1} GB limit: shorten duration_s or pass --seconds",
                    self.duration_s,
                    bytes as f64 / 1e9,
                    radar.adc_frame_len() * 4,
                    radar.frame_rate_hz(),
                    MAX_RECORDING_BYTES as f64 / 1e9
                ),
            ));
        }
        Ok(())
    }

    /// The resolved scenario as TOML (defaults filled in).
    pub fn to_toml(&self) -> String {
        // Serialising plain data with finite numbers cannot fail; fall back to a comment anyway.
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise scenario: {e}\n"))
    }

    /// The radar profile: the `cfg` file (relative to the scenario directory, then the working
    /// directory; the shipped default name resolves to the embedded copy) or the default profile.
    pub fn radar_config(&self) -> Result<RadarConfig, ScenarioError> {
        let wrap = |source| ScenarioError::RadarConfig {
            origin: self.origin.clone(),
            source: Box::new(source),
        };
        let Some(cfg) = &self.radar.cfg else {
            return RadarConfig::parse(DEFAULT_RADAR_CFG, DEFAULT_RADAR_CFG_PATH).map_err(wrap);
        };
        let p = Path::new(cfg);
        let mut candidates: Vec<PathBuf> = Vec::new();
        if p.is_relative()
            && let Some(dir) = &self.base_dir
        {
            candidates.push(dir.join(p));
        }
        candidates.push(p.to_path_buf());
        if let Some(found) = candidates.iter().find(|c| c.is_file()) {
            return RadarConfig::from_file(found).map_err(wrap);
        }
        if cfg == DEFAULT_RADAR_CFG_PATH {
            return RadarConfig::parse(DEFAULT_RADAR_CFG, DEFAULT_RADAR_CFG_PATH).map_err(wrap);
        }
        Err(ScenarioError::Invalid {
            origin: self.origin.clone(),
            field: "radar.cfg".into(),
            reason: format!(
                "file {cfg:?} not found (looked in {})",
                candidates
                    .iter()
                    .map(|c| c.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })
    }

    /// The effective id of object `i`.
    pub fn object_id(&self, i: usize) -> u32 {
        self.objects
            .get(i)
            .and_then(|o| o.id)
            .unwrap_or(i as u32 + 1)
    }

    /// True when `sensor` is silent at scenario time `t_s`.
    pub fn in_outage(&self, sensor: Sensor, t_s: f64) -> bool {
        self.outages
            .iter()
            .any(|o| o.sensor == sensor && t_s >= o.start_s && t_s < o.end_s)
    }

    fn invalid(&self, field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.clone(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Checks ranges and consistency; called by [`Scenario::parse`].
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        if !finite_pos(self.duration_s) {
            return Err(self.invalid("duration_s", "must be a positive number of seconds"));
        }
        if self.duration_s > MAX_DURATION_S {
            return Err(self.invalid(
                "duration_s",
                format!("{} s is longer than the {MAX_DURATION_S} s limit", self.duration_s),
            ));
        }
        for (f, n) in [
            ("clutter.points", self.clutter.points.len()),
            ("outages", self.outages.len()),
            ("decalibrations", self.decalibrations.len()),
        ] {
            if n > MAX_LIST_LEN {
                return Err(self.invalid(f, format!("{n} entries, at most {MAX_LIST_LEN}")));
            }
        }
        let r = &self.radar;
        for (f, v) in [
            ("radar.x_m", r.x_m),
            ("radar.y_m", r.y_m),
            ("radar.height_m", r.height_m),
            ("radar.yaw_deg", r.yaw_deg),
        ] {
            if !v.is_finite() {
                return Err(self.invalid(f, "must be finite"));
            }
        }
        if !(r.fov_deg > 0.0 && r.fov_deg <= 90.0) {
            return Err(self.invalid("radar.fov_deg", "must be in (0, 90]"));
        }
        if !(r.amplitude_counts_1m2_at_10m.is_finite() && r.amplitude_counts_1m2_at_10m >= 0.0) {
            return Err(self.invalid("radar.amplitude_counts_1m2_at_10m", "must be ≥ 0"));
        }
        if !(0.0..=1.0).contains(&r.shadow_amplitude_factor) {
            return Err(self.invalid("radar.shadow_amplitude_factor", "must be in [0, 1]"));
        }
        let c = &self.camera;
        if c.width_px == 0 || c.height_px == 0 || c.width_px > 16384 || c.height_px > 16384 {
            return Err(self.invalid("camera.width_px/height_px", "must be in 1..=16384"));
        }
        for (f, v) in [
            ("camera.fx_px", c.fx_px),
            ("camera.fy_px", c.fy_px),
            ("camera.rate_hz", c.rate_hz),
        ] {
            if !finite_pos(v) {
                return Err(self.invalid(f, "must be positive"));
            }
        }
        if c.rate_hz > 1000.0 {
            return Err(self.invalid("camera.rate_hz", "must be ≤ 1000"));
        }
        for (f, v) in [
            ("camera.cx_px", c.cx_px),
            ("camera.cy_px", c.cy_px),
            ("camera.height_m", c.height_m),
            ("camera.pitch_deg", c.pitch_deg),
            ("camera.yaw_deg", c.yaw_deg),
            ("camera.roll_deg", c.roll_deg),
            ("camera.offset_x_m", c.offset_x_m),
            ("camera.offset_y_m", c.offset_y_m),
            ("camera.time_offset_ms", c.time_offset_ms),
        ] {
            if !v.is_finite() {
                return Err(self.invalid(f, "must be finite"));
            }
        }
        if !(c.time_offset_ms >= 0.0 && c.time_offset_ms < 1000.0 / c.rate_hz) {
            return Err(self.invalid(
                "camera.time_offset_ms",
                "must be in [0, camera frame period): camera frame j is at offset + j/rate",
            ));
        }
        let d = &c.detector;
        for (f, v) in [
            ("camera.detector.miss_rate", d.miss_rate),
            ("camera.detector.weather_miss_rate", d.weather_miss_rate),
            ("camera.detector.class_confusion", d.class_confusion),
            ("camera.detector.occlusion_miss_fraction", d.occlusion_miss_fraction),
            ("camera.detector.min_visible_fraction", d.min_visible_fraction),
            ("camera.detector.confidence_mean", d.confidence_mean),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(self.invalid(f, "must be in [0, 1]"));
            }
        }
        for (f, v) in [
            ("camera.detector.box_noise_px", d.box_noise_px),
            ("camera.detector.false_positives_per_frame", d.false_positives_per_frame),
            ("camera.detector.min_box_height_px", d.min_box_height_px),
            ("camera.detector.confidence_std", d.confidence_std),
        ] {
            if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
                return Err(self.invalid(f, "must be in [0, 1000]"));
            }
        }
        let n = &self.noise;
        if !(n.thermal_std_counts.is_finite() && (0.0..=10_000.0).contains(&n.thermal_std_counts)) {
            return Err(self.invalid("noise.thermal_std_counts", "must be in [0, 10000]"));
        }
        if !(n.rcs_fluctuation_db.is_finite() && (0.0..=20.0).contains(&n.rcs_fluctuation_db)) {
            return Err(self.invalid("noise.rcs_fluctuation_db", "must be in [0, 20]"));
        }
        let cl = &self.clutter;
        for (i, p) in cl.points.iter().enumerate() {
            let ok = [p.x_m, p.y_m, p.z_m].iter().all(|v| v.is_finite())
                && p.rcs_m2.is_finite()
                && p.rcs_m2 >= 0.0;
            if !ok {
                return Err(self.invalid(
                    format!("clutter.points[{i}]"),
                    "coordinates must be finite and rcs_m2 ≥ 0",
                ));
            }
        }
        if cl.random_count > 10_000 {
            return Err(self.invalid("clutter.random_count", "must be ≤ 10000"));
        }
        let [lo, hi] = cl.random_rcs_m2;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
            return Err(self.invalid("clutter.random_rcs_m2", "must be [min, max] with 0 < min ≤ max"));
        }
        let [x0, x1, y0, y1] = cl.random_region_m;
        if ![x0, x1, y0, y1].iter().all(|v| v.is_finite()) || x1 < x0 || y1 < y0 {
            return Err(self.invalid(
                "clutter.random_region_m",
                "must be [x_min, x_max, y_min, y_max] with min ≤ max",
            ));
        }
        if self.objects.len() > MAX_OBJECTS {
            return Err(self.invalid(
                "objects",
                format!("{} objects, at most {MAX_OBJECTS}", self.objects.len()),
            ));
        }
        let mut ids: Vec<u32> = Vec::with_capacity(self.objects.len());
        for (i, o) in self.objects.iter().enumerate() {
            self.validate_object(i, o)?;
            let id = self.object_id(i);
            if ids.contains(&id) {
                return Err(self.invalid(format!("objects[{i}].id"), format!("id {id} is used twice")));
            }
            ids.push(id);
        }
        for (i, o) in self.outages.iter().enumerate() {
            if !(o.start_s.is_finite() && o.end_s.is_finite() && o.end_s > o.start_s) {
                return Err(self.invalid(format!("outages[{i}]"), "needs finite start_s < end_s"));
            }
        }
        for (i, e) in self.decalibrations.iter().enumerate() {
            let vals = [
                e.t_s,
                e.delta_yaw_deg,
                e.delta_pitch_deg,
                e.delta_roll_deg,
                e.delta_x_m,
                e.delta_y_m,
                e.delta_height_m,
            ];
            if !vals.iter().all(|v| v.is_finite()) {
                return Err(self.invalid(format!("decalibrations[{i}]"), "values must be finite"));
            }
        }
        Ok(())
    }

    fn validate_object(&self, i: usize, o: &ObjectSpec) -> Result<(), ScenarioError> {
        let f = |name: &str| format!("objects[{i}].{name}");
        for (name, n) in [
            ("waypoints", o.waypoints.len()),
            ("path_m", o.path_m.len()),
            ("speed_profile", o.speed_profile.len()),
        ] {
            if n > MAX_LIST_LEN {
                return Err(self.invalid(f(name), format!("{n} entries, at most {MAX_LIST_LEN}")));
            }
        }
        if let Some(e) = o.extent_m
            && !e.iter().all(|v| v.is_finite() && *v > 0.0 && *v < 100.0)
        {
            return Err(self.invalid(f("extent_m"), "each extent must be in (0, 100) m"));
        }
        if let Some(r) = o.rcs_m2
            && !(r.is_finite() && (0.0..1e6).contains(&r))
        {
            return Err(self.invalid(f("rcs_m2"), "must be in [0, 1e6) m²"));
        }
        match (o.waypoints.is_empty(), o.path_m.is_empty()) {
            (true, true) => {
                return Err(self.invalid(f("waypoints"), "give `waypoints` or `path_m`"));
            }
            (false, false) => {
                return Err(self.invalid(f("path_m"), "give either `waypoints` or `path_m`, not both"));
            }
            _ => {}
        }
        if !o.waypoints.iter().flatten().all(|v| v.is_finite()) {
            return Err(self.invalid(f("waypoints"), "values must be finite"));
        }
        if o.waypoints.windows(2).any(|w| w[1][0] <= w[0][0]) {
            return Err(self.invalid(f("waypoints"), "times must increase strictly"));
        }
        if !o.path_m.is_empty() {
            if !o.path_m.iter().flatten().all(|v| v.is_finite()) {
                return Err(self.invalid(f("path_m"), "values must be finite"));
            }
            if o.speed_mps.is_none() && o.speed_profile.is_empty() {
                return Err(self.invalid(f("speed_mps"), "a path needs `speed_mps` or `speed_profile`"));
            }
            if o.closed && o.path_m.len() < 2 {
                return Err(self.invalid(f("closed"), "a closed path needs ≥ 2 points"));
            }
        } else if o.speed_mps.is_some() || !o.speed_profile.is_empty() || o.closed {
            return Err(self.invalid(
                f("speed_mps"),
                "`speed_mps`, `speed_profile` and `closed` apply to `path_m` only",
            ));
        }
        if let Some(r) = o.turn_radius_m {
            if o.path_m.is_empty() {
                return Err(self.invalid(f("turn_radius_m"), "applies to `path_m` only"));
            }
            if !(r.is_finite() && (0.0..=1000.0).contains(&r)) {
                return Err(self.invalid(f("turn_radius_m"), "must be in [0, 1000] m"));
            }
        }
        if let Some(v) = o.speed_mps
            && !(v.is_finite() && (0.0..=100.0).contains(&v))
        {
            return Err(self.invalid(f("speed_mps"), "must be in [0, 100] m/s"));
        }
        if !o
            .speed_profile
            .iter()
            .all(|p| p[0].is_finite() && p[1].is_finite() && (0.0..=100.0).contains(&p[1]))
        {
            return Err(self.invalid(f("speed_profile"), "speeds must be in [0, 100] m/s"));
        }
        if o.speed_profile.windows(2).any(|w| w[1][0] <= w[0][0]) {
            return Err(self.invalid(f("speed_profile"), "times must increase strictly"));
        }
        for (name, v) in [
            ("start_s", Some(o.start_s)),
            ("appear_s", o.appear_s),
            ("disappear_s", o.disappear_s),
            ("heading_deg", o.heading_deg),
        ] {
            if let Some(v) = v
                && !v.is_finite()
            {
                return Err(self.invalid(f(name), "must be finite"));
            }
        }
        if let (Some(a), Some(d)) = (o.appear_s, o.disappear_s)
            && d <= a
        {
            return Err(self.invalid(f("disappear_s"), "must be after appear_s"));
        }
        Ok(())
    }
}

fn too_big(origin: &str, len: u64) -> ScenarioError {
    ScenarioError::Invalid {
        origin: origin.to_string(),
        field: "(file)".into(),
        reason: format!(
            "{len} bytes, scenario files are limited to {MAX_SCENARIO_BYTES} bytes \
             (at most {MAX_OBJECTS} objects)"
        ),
    }
}

impl rcmot_config::Validate for Scenario {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        Scenario::validate(self).map_err(|e| match e {
            ScenarioError::Invalid { field, reason, .. } => rcmot_config::Invalid::new(field, reason),
            other => rcmot_config::Invalid::new("(scenario)", other.to_string()),
        })
    }
}

#[cfg(all(test, feature = "truth"))]
mod tests {
    use super::*;

    const ONE_CAR: &str = "[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, -4.0, 10.0], [5.0, 4.0, 10.0]]\n";

    fn field_of(e: &ScenarioError) -> &str {
        match e {
            ScenarioError::Invalid { field, .. } => field,
            _ => "",
        }
    }

    #[test]
    fn an_absurd_duration_is_refused_naming_the_field() {
        // Issue 14: `duration_s = 1e12` passed `validate`; `rcmot sim` then wrote 1.4 GB in 8 s.
        let e = Scenario::parse(&format!("duration_s = 1e12\n{ONE_CAR}"), "d.toml").unwrap_err();
        assert_eq!(field_of(&e), "duration_s", "{e}");
        assert!(e.to_string().starts_with("d.toml: duration_s: "), "{e}");
        assert!(Scenario::parse(&format!("duration_s = 3600.0\n{ONE_CAR}"), "d.toml").is_ok());
    }

    #[test]
    fn the_recording_size_is_bounded_before_writing() {
        let s = Scenario::parse(&format!("duration_s = 3600.0\n{ONE_CAR}"), "d.toml").unwrap();
        let radar = s.radar_config().unwrap();
        // 30 fps × 786 432 ADC bytes per frame × 3600 s ≈ 85 GB.
        assert!(s.recording_bytes(&radar) > 80_000_000_000);
        let e = s.check_recording_size(&radar).unwrap_err();
        assert_eq!(field_of(&e), "duration_s", "{e}");
        assert!(e.to_string().contains("GB limit"), "{e}");
        // `rcmot sim` refuses it before it creates the directory.
        let dir = std::env::temp_dir().join(format!("rcmot-sim-size-{}", std::process::id()));
        let r = crate::write_recording(&s, &dir, &Default::default(), &mut |_, _| {});
        assert!(matches!(r, Err(crate::RecordError::Scenario(_))), "{r:?}");
        assert!(!dir.exists(), "nothing is written for a refused scenario");
        // Every preset fits.
        for (name, text) in PRESETS {
            let p = Scenario::parse(text, name).unwrap();
            p.check_recording_size(&p.radar_config().unwrap()).unwrap();
        }
    }

    #[test]
    fn a_million_objects_are_refused_before_parsing() {
        // Issue 14: 10^6 objects cost 3.9 GB before the error. The text limit and the object
        // count on the raw text answer before TOML builds a single value.
        let many = ONE_CAR.repeat(300);
        let e = Scenario::parse(&format!("duration_s = 5.0\n{many}"), "o.toml").unwrap_err();
        assert_eq!(field_of(&e), "objects", "{e}");
        assert!(e.to_string().contains("300 objects, at most 256"), "{e}");
        let huge = "[[objects]]\nclass=\"car\"\nwaypoints=[[0.0,0.0,1.0]]\n".repeat(1_000_000);
        let e = Scenario::parse(&format!("duration_s = 5.0\n{huge}"), "o.toml").unwrap_err();
        assert!(e.to_string().contains("bytes, scenario files are limited to"), "{e}");
        // An inline list of many waypoints is bounded by the same text limit.
        let pts = "[0.0, 1.0, 2.0],".repeat(100_000);
        let text = format!("duration_s = 5.0\n[[objects]]\nclass = \"car\"\nwaypoints = [{pts}]\n");
        let e = Scenario::parse(&text, "w.toml").unwrap_err();
        assert_eq!(field_of(&e), "(file)", "{e}");
    }

    #[test]
    fn long_lists_are_refused_naming_the_field() {
        let pts: String = (0..10_001).map(|i| format!("[{i}.0,0,1],")).collect();
        let text = format!("duration_s = 5.0\n[[objects]]\nclass = \"car\"\nwaypoints = [{pts}]\n");
        let e = Scenario::parse(&text, "w.toml").unwrap_err();
        assert_eq!(field_of(&e), "objects[0].waypoints", "{e}");
    }

    #[test]
    fn syntax_errors_keep_line_and_column() {
        let e = Scenario::parse("duration_s = 1.0\n[radar]\nheigth_m = 1.0\n", "bad.toml")
            .unwrap_err();
        assert!(matches!(e, ScenarioError::Toml { .. }), "{e}");
        assert!(e.to_string().starts_with("bad.toml: line 3, column 1: unknown field `heigth_m`"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(1000),
        ))]
        /// Arbitrary text: an error or a scenario that validates, never a panic.
        #[test]
        fn arbitrary_text_never_panics(text in "(?s).{0,300}") {
            if let Ok(s) = Scenario::parse(&text, "fuzz.toml") {
                proptest::prop_assert!(s.validate().is_ok());
            }
        }

        /// A preset with one line replaced, or one number changed to an arbitrary value:
        /// an error or a valid scenario whose recording size can be computed.
        #[test]
        fn mutated_presets_never_panic(
            preset in 0usize..PRESETS.len(),
            line in 0usize..200,
            value in proptest::num::f64::ANY,
            junk in "[\\[\\]a-z_=.0-9\" ]{0,30}",
            replace_number in proptest::bool::ANY,
        ) {
            let text = PRESETS[preset].1;
            let lines: Vec<&str> = text.lines().collect();
            let k = line % lines.len();
            let mutated: Vec<String> = lines.iter().enumerate().map(|(i, l)| {
                if i != k {
                    (*l).to_owned()
                } else if replace_number {
                    match l.split_once('=') {
                        Some((key, _)) => format!("{key}= {value:?}"),
                        None => (*l).to_owned(),
                    }
                } else {
                    junk.clone()
                }
            }).collect();
            if let Ok(s) = Scenario::parse(&mutated.join("\n"), "fuzz.toml")
                && let Ok(radar) = s.radar_config()
            {
                let _ = s.check_recording_size(&radar);
            }
        }
    }
}
