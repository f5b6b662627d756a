//! The online calibrator: time alignment → CFD matching → sliding window of pairs → block sampling
//! → Up/Down RANSAC fits → [`Calibration`], with decalibration detection.

use crate::cfd::{
    BuiltinCfd, BuiltinCfdConfig, CommonFeatureDiscriminator, FrameView, Match, ScoreMatrix,
    match_unique,
};
use crate::homography::{HomographyError, Ransac, RansacConfig, median_in_place};
use crate::sampling::{BlockSampler, Part, SamplingConfig, part_of};
use rcmot_assoc::pairing::FrameRing;
use shm_types::{CalibMode, Calibration, CameraDetections, ObjectClass, RadarDetections};
use tracing::{debug, info, trace};

/// Target plane of the fit (config form of [`CalibMode`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetPlane {
    /// Image → radar ground (x, y) m.
    #[default]
    Cartesian,
    /// Image → (range m, azimuth rad).
    Polar,
}

impl TargetPlane {
    /// The shared-memory mode.
    pub fn mode(self) -> CalibMode {
        match self {
            Self::Cartesian => CalibMode::Cartesian,
            Self::Polar => CalibMode::Polar,
        }
    }
}

/// Settings of the online calibration (TOML/JSON; every field optional).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibConfig {
    /// Target plane.
    pub mode: TargetPlane,
    /// CFD score threshold for a pair to be used (paper: 0.8).
    pub cfd_threshold: f32,
    /// Built-in CFD settings.
    pub builtin_cfd: BuiltinCfdConfig,
    /// The discriminator: `builtin` (default) or `onnx` (the learned head `cfd_model` on the
    /// detectors' embeddings: run `radar_detect` with its `[cfd]` radar branch and
    /// `camera_detect --cfd-image-model`).
    pub cfd: rcmot_assoc::cfd::CfdKind,
    /// The learned CFD head (`models/cfd_head.onnx`) for `cfd = "onnx"`; relative to the
    /// config file.
    pub cfd_model: Option<std::path::PathBuf>,
    /// A camera frame is paired with the nearest radar frame within this tolerance (ms).
    pub align_tolerance_ms: f64,
    /// Sliding window of pairs (s; paper: 5 minutes).
    pub window_s: f64,
    /// Capacity of the pair window (oldest pairs are overwritten beyond it).
    pub max_window_pairs: usize,
    /// Minimum number of block-sampled pairs for a homography (per part with Up/Down).
    pub min_pairs: usize,
    /// Minimum spread of the sampled image points: standard deviation of u and of v as a fraction
    /// of the image width / height.
    pub min_spread_fraction: f32,
    /// Re-estimate at most this often (s of sensor time) while new pairs arrive.
    pub estimate_period_s: f64,
    /// Block sampling and Up/Down split.
    pub sampling: SamplingConfig,
    /// RANSAC (threshold in image pixels: the fit is radar plane → image).
    pub ransac: RansacConfig,
    /// Decalibration: median RadToCam error (px) of the most recent fresh pairs above which the
    /// calibration is suspect.
    pub decal_error_px: f32,
    /// Decalibration: the threshold is at least this multiple of the current calibration's own
    /// median reprojection error (so a coarse model, e.g. polar without split, is not flagged).
    pub decal_error_factor: f32,
    /// Decalibration: number of most recent fresh pairs in that median.
    pub decal_pairs: usize,
    /// Decalibration: the error must stay above the threshold this long (s) to trigger a
    /// re-estimate from fresh pairs only.
    pub decal_hold_s: f64,
    /// Decalibration: no check against an estimate fitted from fewer window pairs than this
    /// (0 = always check; 200 by default since session 16). An immature first fit (a few
    /// seconds of pairs in one part of the image) extrapolates hundreds of pixels off;
    /// declaring a knocked camera then throws the early pairs away and keeps a worse fit from
    /// fresh ones (docs/calibration.md). Later estimates re-fit the growing window anyway.
    pub decal_min_window_pairs: u32,
    /// A calibration given at start ([`OnlineCalibrator::set_initial`]: the persisted one),
    /// fitted from at least `decal_min_window_pairs` pairs, stays current until the window holds
    /// as many pairs as it was fitted from (`window_pairs`), or until a decalibration is detected
    /// against it (then fresh pairs only, as always), or for `window_s` of sensor time at most
    /// (where fewer objects pass than before the restart). Off (or for an immature one), the
    /// first fit of a few seconds of pairs replaces a calibration fitted from minutes of them.
    pub hold_initial: bool,
    /// Vehicle pairs give way to point-like ones (px; 0 = off): a pair of a car, bus or truck
    /// box is left out of the fit when a pair of a person, bicycle or motorcycle lies in the
    /// same `vehicle_cell_px`-square cell of the image. A vehicle's radar point is whichever face
    /// or corner the CFAR picks (metres from its box's ground point, which is not a point of the
    /// car); a walker's is its ground point. Vehicles still fill the parts of the image no
    /// walker visits (the middle of the road).
    pub vehicle_cell_px: f32,
    /// Image width override (px); 0 = from the camera detections.
    pub image_width_px: u32,
    /// Image height override (px); 0 = from the camera detections.
    pub image_height_px: u32,
}

impl Default for CalibConfig {
    fn default() -> Self {
        Self {
            mode: TargetPlane::Cartesian,
            cfd_threshold: 0.8,
            builtin_cfd: BuiltinCfdConfig::default(),
            cfd: rcmot_assoc::cfd::CfdKind::Builtin,
            cfd_model: None,
            align_tolerance_ms: 20.0,
            window_s: 300.0,
            max_window_pairs: 40_000,
            min_pairs: 16,
            min_spread_fraction: 0.03,
            estimate_period_s: 2.0,
            sampling: SamplingConfig::default(),
            ransac: RansacConfig::default(),
            decal_error_px: 12.0,
            decal_error_factor: 3.0,
            decal_pairs: 30,
            decal_hold_s: 3.0,
            decal_min_window_pairs: 200,
            hold_initial: true,
            vehicle_cell_px: 0.0,
            image_width_px: 0,
            image_height_px: 0,
        }
    }
}

/// Why a configuration is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read, or TOML syntax or shape error (the message names the file,
    /// line and column), or a value out of range (it names the dotted field).
    #[error("{0}")]
    Parse(String),
    /// The configured CFD cannot be loaded.
    #[error("calibration config: cfd: {0}")]
    Cfd(String),
    /// A field is out of range.
    #[error("calibration config: field `{field}`: {reason}")]
    Field {
        /// Dotted field path (e.g. `ransac.threshold`).
        field: String,
        /// What is wrong.
        reason: String,
    },
}

impl From<rcmot_config::ConfigError> for ConfigError {
    fn from(e: rcmot_config::ConfigError) -> Self {
        Self::Parse(e.to_string())
    }
}

impl CalibConfig {
    /// Parses TOML text and validates it (through `rcmot_config`: errors name line and column,
    /// or the dotted field).
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        rcmot_config::parse(text, "calibration config").map_err(ConfigError::from)
    }

    /// Reads and parses a calibration configuration file (errors name the file).
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let mut cfg: Self = rcmot_config::load(path).map_err(ConfigError::from)?;
        if let (Some(m), Some(dir)) = (cfg.cfd_model.as_mut(), path.parent())
            && m.is_relative()
        {
            *m = dir.join(&*m);
        }
        Ok(cfg)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        rcmot_config::Validate::validate(self).map_err(|e| ConfigError::Field {
            field: e.field,
            reason: e.message,
        })
    }
}

impl rcmot_config::Validate for CalibConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        use rcmot_config::{Invalid, check};
        check::in_range("cfd_threshold", self.cfd_threshold as f64, 0.0, 1.0)?;
        check::positive("align_tolerance_ms", self.align_tolerance_ms)?;
        check::positive("window_s", self.window_s)?;
        if self.max_window_pairs < 16 {
            return Err(Invalid::new("max_window_pairs", "must be ≥ 16"));
        }
        if self.min_pairs < 4 {
            return Err(Invalid::new(
                "min_pairs",
                "must be ≥ 4 (a homography needs 4 pairs)",
            ));
        }
        if self.sampling.block_px == 0 {
            return Err(Invalid::new("sampling.block_px", "must be ≥ 1"));
        }
        if self.sampling.stride == 0 {
            return Err(Invalid::new("sampling.stride", "must be ≥ 1"));
        }
        if !(self.sampling.split_ratio > 0.0 && self.sampling.split_ratio < 1.0) {
            return Err(Invalid::new("sampling.split_ratio", "must be in (0, 1)"));
        }
        check::positive("ransac.threshold", self.ransac.threshold)?;
        if !(self.vehicle_cell_px.is_finite() && self.vehicle_cell_px >= 0.0) {
            return Err(Invalid::new(
                "vehicle_cell_px",
                "must be a finite number ≥ 0 (0 = off)",
            ));
        }
        if !(self.ransac.confidence > 0.0 && self.ransac.confidence < 1.0) {
            return Err(Invalid::new("ransac.confidence", "must be in (0, 1)"));
        }
        check::int_in_range("decal_pairs", self.decal_pairs as u64, 1, 512)
    }
}

/// One radar–camera point pair in the window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairSample {
    /// Camera capture time (monotonic ns).
    pub t_ns: u64,
    /// Image ground point u (px).
    pub u: f32,
    /// Image ground point v (px).
    pub v: f32,
    /// Radar x (m).
    pub x_m: f32,
    /// Radar y (m).
    pub y_m: f32,
    /// Radar range (m).
    pub range_m: f32,
    /// Radar azimuth (rad).
    pub azimuth_rad: f32,
    /// CFD score.
    pub score: f32,
    /// Class of the camera box (`shm_types::ObjectClass` as u8; 0 = unknown, e.g. a pairs file).
    pub class: u8,
}

impl PairSample {
    /// The target-plane point for `mode`.
    pub fn target(&self, mode: CalibMode) -> [f64; 2] {
        match mode {
            CalibMode::Cartesian => [self.x_m as f64, self.y_m as f64],
            CalibMode::Polar => [self.range_m as f64, self.azimuth_rad as f64],
        }
    }
}

/// Counters of the online calibrator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OnlineStats {
    /// Radar frames received.
    pub radar_frames: u64,
    /// Camera frames received.
    pub camera_frames: u64,
    /// Camera frames paired with a radar frame and scored.
    pub aligned_frames: u64,
    /// Camera frames dropped for lack of a radar frame within the tolerance.
    pub unaligned_frames: u64,
    /// Camera frames skipped because the image size is unknown.
    pub no_image_size: u64,
    /// Pairs accepted by the CFD.
    pub pairs: u64,
    /// Estimates published.
    pub estimates: u64,
    /// Estimation attempts that failed (too few inliers, degenerate).
    pub failed_estimates: u64,
    /// Decalibrations detected.
    pub decalibrations: u64,
}

const RADAR_RING: usize = 8;
const CAMERA_RING: usize = 8;

/// Fixed-capacity ring of pairs.
#[derive(Debug)]
struct PairRing {
    buf: Vec<PairSample>,
    head: usize,
    len: usize,
}

impl PairRing {
    fn new(cap: usize) -> Self {
        Self {
            buf: vec![PairSample::default(); cap.max(1)],
            head: 0,
            len: 0,
        }
    }
    fn push(&mut self, p: PairSample) {
        let cap = self.buf.len();
        if let Some(slot) = self.buf.get_mut(self.head) {
            *slot = p;
        }
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
    }
    fn iter(&self) -> impl Iterator<Item = &PairSample> {
        let cap = self.buf.len();
        let start = (self.head + cap - self.len) % cap;
        (0..self.len).filter_map(move |k| self.buf.get((start + k) % cap))
    }
}

/// The online calibrator: feed radar and camera detection lists, get new [`Calibration`]s.
///
/// ```
/// use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
/// use shm_types::{CameraDetections, RadarDetections};
/// let mut cal = OnlineCalibrator::new(CalibConfig::default()).unwrap();
/// let radar = Box::new(RadarDetections::EMPTY);
/// let camera = Box::new(CameraDetections::EMPTY);
/// assert!(cal.on_radar(&radar).is_none());
/// assert!(cal.on_camera(&camera).is_none());
/// assert!(cal.current().is_none());
/// ```
pub struct OnlineCalibrator {
    cfg: CalibConfig,
    /// Every accepted pair, when an evaluation asked for them ([`OnlineCalibrator::log_pairs`]).
    pair_log: Option<Vec<PairSample>>,
    cfd: Box<dyn CommonFeatureDiscriminator + Send>,
    /// Recent radar frames (the shared pairer; a radar frame may pair several camera frames).
    radar: FrameRing<RadarDetections>,
    camera: Box<[CameraDetections]>,
    camera_head: usize,
    camera_len: usize,
    scores: ScoreMatrix,
    matches: Vec<Match>,
    window: PairRing,
    /// Pairs before this time are not used (set by a decalibration).
    window_start_ns: u64,
    reestimated: bool,
    /// `hold_initial`: no estimate while the window holds fewer pairs than this (0 = none).
    hold_until_pairs: u32,
    /// Sensor time of the first fit attempt under the hold.
    hold_since_ns: Option<u64>,
    new_pairs: usize,
    last_estimate_t_ns: Option<u64>,
    last_attempt_t_ns: Option<u64>,
    current: Option<Calibration>,
    /// Inverses (target → image) of the current matrices.
    current_inv: Option<([f64; 9], [f64; 9])>,
    fresh_err: Vec<(u64, f32)>,
    fresh_head: usize,
    fresh_len: usize,
    suspect_since_ns: Option<u64>,
    suspect_cut_ns: u64,
    /// Hold time expired: (cut time, error limit px) to confirm with a full-window refit.
    confirm_decal: Option<(u64, f32)>,
    latest_t_ns: u64,
    last_camera_frame: shm_types::FrameHeader,
    // Estimation buffers.
    ransac: Ransac,
    sampler: BlockSampler,
    sel: Vec<PairSample>,
    /// Image cells holding a point-like pair (`vehicle_cell_px`).
    cells: Vec<u64>,
    idx: Vec<usize>,
    src: Vec<[f64; 2]>,
    dst: Vec<[f64; 2]>,
    errs: Vec<f64>,
    stats: OnlineStats,
}

impl std::fmt::Debug for OnlineCalibrator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlineCalibrator")
            .field("cfd", &self.cfd.name())
            .field("stats", &self.stats)
            .field("current", &self.current.map(|c| c.epoch))
            .finish_non_exhaustive()
    }
}

/// Result of one fit of the window (for reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitReport {
    /// The calibration.
    pub calibration: Calibration,
    /// Block-sampled pairs used (upper, lower; lower = 0 without split).
    pub sampled: (usize, usize),
}

/// Why a fit of the window failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Not enough block-sampled pairs.
    #[error("only {have} block-sampled pairs, need {need}")]
    TooFewPairs {
        /// Sampled pairs available.
        have: usize,
        /// Required.
        need: usize,
    },
    /// The sampled image points are too concentrated.
    #[error("pairs are not spread over the image (std u {std_u:.1} px, std v {std_v:.1} px)")]
    NotSpread {
        /// Standard deviation of u.
        std_u: f32,
        /// Standard deviation of v.
        std_v: f32,
    },
    /// The image size is unknown.
    #[error("image size unknown")]
    NoImageSize,
    /// The homography estimation failed.
    #[error("{part} homography: {source}")]
    Homography {
        /// `upper`, `lower` or `single`.
        part: &'static str,
        /// The cause.
        source: HomographyError,
    },
}

#[cfg(feature = "onnx")]
fn load_onnx_cfd(
    model: Option<&std::path::Path>,
) -> Result<Box<dyn CommonFeatureDiscriminator + Send>, ConfigError> {
    let path = model.ok_or_else(|| {
        ConfigError::Cfd("cfd = \"onnx\" needs cfd_model (e.g. models/cfd_head.onnx)".into())
    })?;
    Ok(Box::new(
        rcmot_assoc::onnx_cfd::load_head(path).map_err(ConfigError::Cfd)?,
    ))
}

#[cfg(not(feature = "onnx"))]
fn load_onnx_cfd(
    _model: Option<&std::path::Path>,
) -> Result<Box<dyn CommonFeatureDiscriminator + Send>, ConfigError> {
    Err(ConfigError::Cfd(
        "cfd = \"onnx\" needs rcmot-calibrate built with its `onnx` feature".into(),
    ))
}

impl OnlineCalibrator {
    /// A calibrator with the CFD the config names (`cfd`): the built-in one, or the learned
    /// head `cfd_model` (loaded now; a missing or mismatched model is an error naming it).
    pub fn new(cfg: CalibConfig) -> Result<Self, ConfigError> {
        let cfd: Box<dyn CommonFeatureDiscriminator + Send> = match cfg.cfd {
            rcmot_assoc::cfd::CfdKind::Builtin => Box::new(BuiltinCfd::new(cfg.builtin_cfd)),
            rcmot_assoc::cfd::CfdKind::Onnx => load_onnx_cfd(cfg.cfd_model.as_deref())?,
        };
        Self::with_cfd(cfg, cfd)
    }

    /// A calibrator with a custom discriminator (e.g. the ONNX head).
    pub fn with_cfd(
        cfg: CalibConfig,
        cfd: Box<dyn CommonFeatureDiscriminator + Send>,
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let n_window = cfg.max_window_pairs;
        Ok(Self {
            ransac: Ransac::new(cfg.ransac),
            sampler: BlockSampler::new(cfg.sampling, 0, 0).with_capacity(n_window),
            pair_log: None,
            cfd,
            radar: FrameRing::new(RADAR_RING, RadarDetections::EMPTY),
            camera: vec![CameraDetections::EMPTY; CAMERA_RING].into_boxed_slice(),
            camera_head: 0,
            camera_len: 0,
            scores: ScoreMatrix::new(),
            matches: Vec::with_capacity(shm_types::MAX_CAMERA_DETECTIONS),
            window: PairRing::new(n_window),
            window_start_ns: 0,
            reestimated: false,
            hold_until_pairs: 0,
            hold_since_ns: None,
            new_pairs: 0,
            last_estimate_t_ns: None,
            last_attempt_t_ns: None,
            current: None,
            current_inv: None,
            fresh_err: vec![(0, 0.0); cfg.decal_pairs],
            fresh_head: 0,
            fresh_len: 0,
            suspect_since_ns: None,
            suspect_cut_ns: 0,
            confirm_decal: None,
            latest_t_ns: 0,
            last_camera_frame: shm_types::FrameHeader::default(),
            sel: Vec::with_capacity(n_window),
            cells: Vec::with_capacity(n_window),
            idx: Vec::with_capacity(n_window),
            src: Vec::with_capacity(n_window),
            dst: Vec::with_capacity(n_window),
            errs: Vec::with_capacity(n_window),
            stats: OnlineStats::default(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CalibConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> OnlineStats {
        self.stats
    }

    /// Starts keeping every pair the CFD accepts from now on (for evaluations: the log grows
    /// without bound; the live process never turns it on).
    pub fn log_pairs(&mut self) {
        self.pair_log.get_or_insert_with(Vec::new);
    }

    /// The pairs logged since [`log_pairs`](Self::log_pairs), emptying the log.
    pub fn take_pair_log(&mut self) -> Vec<PairSample> {
        self.pair_log
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// The current calibration (latest estimate, or the one given to [`Self::set_initial`]).
    pub fn current(&self) -> Option<&Calibration> {
        self.current.as_ref()
    }

    /// The pairs currently in the window (oldest first), e.g. for `rcmot calibrate` reports.
    pub fn window_pairs(&self) -> impl Iterator<Item = &PairSample> {
        self.window.iter()
    }

    /// Starts from a persisted calibration (e.g. [`crate::persist::load`]): it becomes
    /// [`Self::current`] at once, later epochs continue from its epoch, and decalibration is
    /// checked against it.
    pub fn set_initial(&mut self, c: Calibration) {
        // An immature one (fewer pairs than a decalibration check needs) is replaced as before.
        self.hold_until_pairs =
            if self.cfg.hold_initial && c.window_pairs >= self.cfg.decal_min_window_pairs {
                c.window_pairs
            } else {
                0
            };
        self.hold_since_ns = None;
        self.set_current(c);
    }

    fn set_current(&mut self, c: Calibration) {
        let inv = |m: &[f64; 9]| {
            crate::homography::Homography::from_array(*m)
                .inverse()
                .map(|h| h.to_array())
        };
        self.current_inv = match (inv(&c.upper), inv(&c.lower)) {
            (Some(u), Some(l)) => Some((u, l)),
            (Some(u), None) => Some((u, u)),
            _ => None,
        };
        self.current = Some(c);
    }

    /// Feeds one radar detection list. May return a new estimate when a camera frame that waited
    /// for this radar frame completes one.
    pub fn on_radar(&mut self, d: &RadarDetections) -> Option<Calibration> {
        self.stats.radar_frames += 1;
        self.radar.push(d, d.frame.t_capture_ns);
        self.drain(false)
    }

    /// Feeds one camera detection list. Returns a new estimate when one was made.
    pub fn on_camera(&mut self, d: &CameraDetections) -> Option<Calibration> {
        self.stats.camera_frames += 1;
        if self.camera_len == CAMERA_RING {
            // Oldest pending frame never found a radar frame.
            self.stats.unaligned_frames += 1;
            self.camera_len -= 1;
        }
        let slot = (self.camera_head + self.camera_len) % CAMERA_RING;
        if let Some(s) = self.camera.get_mut(slot) {
            *s = *d;
        }
        self.camera_len += 1;
        self.drain(false)
    }

    /// Processes every pending camera frame whose radar partner can no longer improve, or all of
    /// them when `flush` (end of a recording).
    pub fn flush(&mut self) -> Option<Calibration> {
        self.drain(true)
    }

    fn drain(&mut self, flush: bool) -> Option<Calibration> {
        let tol = (self.cfg.align_tolerance_ms * 1e6) as u64;
        let mut result = None;
        while self.camera_len > 0 {
            let ci = self.camera_head;
            let t_cam = self.camera.get(ci).map_or(0, |c| c.frame.t_capture_ns);
            // Wait while a later radar frame could still be nearer.
            let settled = flush || self.radar.any_at_or_after(t_cam);
            if !settled {
                break;
            }
            self.camera_head = (self.camera_head + 1) % CAMERA_RING;
            self.camera_len -= 1;
            match self.radar.nearest(t_cam, tol) {
                Some(ri) => {
                    if let Some(c) = self.process_frame(ci, ri) {
                        result = Some(c);
                    }
                }
                None => {
                    self.stats.unaligned_frames += 1;
                    trace!(t_cam, "camera frame without a radar frame within tolerance");
                }
            }
        }
        result
    }

    fn image_size(&self, cam: &CameraDetections) -> (u32, u32) {
        let w = if self.cfg.image_width_px > 0 {
            self.cfg.image_width_px
        } else {
            cam.image_width
        };
        let h = if self.cfg.image_height_px > 0 {
            self.cfg.image_height_px
        } else {
            cam.image_height
        };
        (w, h)
    }

    fn process_frame(&mut self, ci: usize, ri: usize) -> Option<Calibration> {
        let (Some(cam), Some((rad, _))) = (self.camera.get(ci), self.radar.get(ri)) else {
            return None;
        };
        let (w, h) = self.image_size(cam);
        if w == 0 || h == 0 {
            self.stats.no_image_size += 1;
            return None;
        }
        self.stats.aligned_frames += 1;
        let view = FrameView {
            t_radar_ns: rad.frame.t_capture_ns,
            t_camera_ns: cam.frame.t_capture_ns,
            radar: rad.as_slice(),
            camera: cam.as_slice(),
            image_width: w,
            image_height: h,
        };
        self.cfd.score_frame(&view, &mut self.scores);
        match_unique(&self.scores, self.cfg.cfd_threshold, &mut self.matches);
        let t = cam.frame.t_capture_ns;
        self.latest_t_ns = self.latest_t_ns.max(t);
        self.last_camera_frame = cam.frame;
        let mut new = [PairSample::default(); shm_types::MAX_CAMERA_DETECTIONS];
        let mut n_new = 0;
        for m in &self.matches {
            let (Some(c), Some(r)) = (cam.as_slice().get(m.camera), rad.as_slice().get(m.radar))
            else {
                continue;
            };
            if let Some(slot) = new.get_mut(n_new) {
                let [x_m, y_m, range_m, azimuth_rad] = self
                    .scores
                    .radar_point(m.radar)
                    .unwrap_or([r.x_m, r.y_m, r.range_m, r.azimuth_rad]);
                *slot = PairSample {
                    t_ns: t,
                    u: c.ground_u,
                    v: c.ground_v,
                    x_m,
                    y_m,
                    range_m,
                    azimuth_rad,
                    score: m.score,
                    class: c.class,
                };
                n_new += 1;
            }
        }
        for p in new.iter().take(n_new) {
            self.window.push(*p);
            self.check_fresh(p);
        }
        if let Some(log) = self.pair_log.as_mut() {
            log.extend_from_slice(&new[..n_new]);
        }
        self.stats.pairs += n_new as u64;
        self.new_pairs += n_new;
        if n_new > 0 {
            trace!(t, pairs = n_new, "CFD pairs");
        }
        self.maybe_estimate(t, (w, h))
    }

    /// Decalibration check of one fresh pair against the current calibration.
    fn check_fresh(&mut self, p: &PairSample) {
        let (Some(cur), Some((inv_u, inv_l))) = (self.current.as_ref(), self.current_inv.as_ref())
        else {
            return;
        };
        // An immature estimate is not checked (`decal_min_window_pairs`).
        if cur.window_pairs < self.cfg.decal_min_window_pairs {
            return;
        }
        let inv = if cur.split != 0 && part_of(p.v, cur.split_v_px) == Part::Lower {
            inv_l
        } else {
            inv_u
        };
        let e = match crate::homography::apply_array(inv, p.target(cur.calib_mode())) {
            Some(q) => (((q[0] - p.u as f64).powi(2) + (q[1] - p.v as f64).powi(2)).sqrt()) as f32,
            None => f32::INFINITY,
        };
        let n = self.fresh_err.len();
        if let Some(slot) = self.fresh_err.get_mut(self.fresh_head) {
            *slot = (p.t_ns, e);
        }
        self.fresh_head = (self.fresh_head + 1) % n;
        self.fresh_len = (self.fresh_len + 1).min(n);
        if self.fresh_len < n {
            return;
        }
        let mut tmp = [0.0f64; 512];
        for (k, (_, e)) in self.fresh_err.iter().enumerate() {
            if let Some(s) = tmp.get_mut(k) {
                *s = *e as f64;
            }
        }
        let med = median_in_place(&mut tmp[..n.min(512)]).unwrap_or(0.0) as f32;
        let limit = self
            .cfg
            .decal_error_px
            .max(self.cfg.decal_error_factor * cur.reproj_error_px);
        if med > limit {
            match self.suspect_since_ns {
                None => {
                    // The error median crossed: roughly half of the recent pairs are bad, so the
                    // event happened around the middle of the ring.
                    let mid = (self.fresh_head + n / 2) % n;
                    self.suspect_cut_ns = self.fresh_err.get(mid).map_or(p.t_ns, |x| x.0);
                    self.suspect_since_ns = Some(p.t_ns);
                    debug!(median_px = med, "calibration suspect");
                }
                Some(since)
                    if p.t_ns.saturating_sub(since) as f64 >= self.cfg.decal_hold_s * 1e9 =>
                {
                    debug!(
                        median_px = med,
                        cut_ns = self.suspect_cut_ns,
                        "calibration suspect for the hold time: checking with a full-window refit"
                    );
                    self.confirm_decal = Some((self.suspect_cut_ns, limit));
                    self.suspect_since_ns = None;
                    self.fresh_len = 0;
                    // Estimate again at once.
                    self.last_attempt_t_ns = None;
                }
                Some(_) => {}
            }
        } else {
            self.suspect_since_ns = None;
        }
    }

    /// True when a fit of the whole window explains the pairs since `cut_ns` within `limit` px:
    /// then the earlier estimate was merely immature (extrapolated), not decalibrated.
    fn full_window_explains_fresh(
        &mut self,
        t: u64,
        size: (u32, u32),
        cut_ns: u64,
        limit: f32,
    ) -> bool {
        let t_min = self
            .window_start_ns
            .max(t.saturating_sub((self.cfg.window_s * 1e9) as u64));
        self.sel.clear();
        let sel = &mut self.sel;
        sel.extend(self.window.iter().filter(|p| p.t_ns >= t_min).copied());
        let Ok(rep) = self.fit_selected(size) else {
            return false;
        };
        let c = rep.calibration;
        let inv = |m: &[f64; 9]| {
            crate::homography::Homography::from_array(*m)
                .inverse()
                .map(|h| h.to_array())
        };
        let (Some(iu), Some(il)) = (inv(&c.upper), inv(&c.lower)) else {
            return false;
        };
        self.errs.clear();
        for p in self.sel.iter().filter(|p| p.t_ns >= cut_ns) {
            let m = if c.split != 0 && part_of(p.v, c.split_v_px) == Part::Lower {
                &il
            } else {
                &iu
            };
            let e = crate::homography::apply_array(m, p.target(c.calib_mode()))
                .map_or(f64::INFINITY, |q| {
                    (q[0] - p.u as f64).hypot(q[1] - p.v as f64)
                });
            self.errs.push(e);
        }
        median_in_place(&mut self.errs).is_some_and(|m| m <= limit as f64)
    }

    fn maybe_estimate(&mut self, t: u64, size: (u32, u32)) -> Option<Calibration> {
        if let Some((cut, limit)) = self.confirm_decal.take() {
            if self.full_window_explains_fresh(t, size, cut, limit) {
                debug!("suspicion cleared: the whole window fits the fresh pairs");
            } else {
                info!(
                    cut_ns = cut,
                    "decalibration detected: re-estimating from fresh pairs only"
                );
                self.stats.decalibrations += 1;
                self.window_start_ns = cut;
                self.reestimated = true;
                self.current_inv = None;
            }
            self.last_attempt_t_ns = None;
        }
        if self.new_pairs == 0 || self.suspect_since_ns.is_some() {
            return None;
        }
        let period_ns = (self.cfg.estimate_period_s * 1e9) as u64;
        let have_estimate = self.current_inv.is_some() && self.last_estimate_t_ns.is_some();
        if let Some(last) = self.last_attempt_t_ns {
            // Before the first estimate try every 0.5 s; afterwards every period.
            let wait = if have_estimate {
                period_ns
            } else {
                period_ns.min(500_000_000)
            };
            if t.saturating_sub(last) < wait {
                return None;
            }
        }
        self.last_attempt_t_ns = Some(t);
        let t_min = self
            .window_start_ns
            .max(t.saturating_sub((self.cfg.window_s * 1e9) as u64));
        self.sel.clear();
        let sel = &mut self.sel;
        sel.extend(self.window.iter().filter(|p| p.t_ns >= t_min).copied());
        if self.hold_until_pairs > 0 && !self.reestimated {
            // The hold ends at the latest when the window has spanned its whole length.
            let since = *self.hold_since_ns.get_or_insert(t);
            let held_s = t.saturating_sub(since) as f64 * 1e-9;
            if (self.sel.len() as u64) < u64::from(self.hold_until_pairs)
                && held_s < self.cfg.window_s
            {
                trace!(
                    pairs = self.sel.len(),
                    hold_until = self.hold_until_pairs,
                    "keeping the initial calibration"
                );
                return None;
            }
        }
        match self.fit_selected(size) {
            Ok(rep) => {
                let mut c = rep.calibration;
                c.epoch = self.current.map_or(0, |c| c.epoch) + 1;
                c.frame = self.last_camera_frame;
                if self.reestimated {
                    c.flags |= Calibration::FLAG_REESTIMATED;
                }
                self.stats.estimates += 1;
                self.hold_until_pairs = 0;
                self.new_pairs = 0;
                self.last_estimate_t_ns = Some(t);
                debug!(
                    epoch = c.epoch,
                    pairs = c.window_pairs,
                    inliers_upper = c.inliers_upper,
                    inliers_lower = c.inliers_lower,
                    err_px = c.reproj_error_px,
                    err_m = c.reproj_error_m,
                    "new calibration"
                );
                self.set_current(c);
                Some(c)
            }
            Err(e) => {
                self.stats.failed_estimates += 1;
                trace!(error = %e, "no estimate yet");
                None
            }
        }
    }

    /// Fits a calibration to `pairs` (block sampling, Up/Down split, RANSAC) with this
    /// calibrator's configuration; used offline by `rcmot calibrate`. Epoch is 0 in the result.
    pub fn fit_pairs(
        &mut self,
        pairs: &[PairSample],
        image_width: u32,
        image_height: u32,
    ) -> Result<FitReport, FitError> {
        self.sel.clear();
        self.sel.extend_from_slice(pairs);
        self.fit_selected((image_width, image_height))
    }

    fn fit_selected(&mut self, (w, h): (u32, u32)) -> Result<FitReport, FitError> {
        if w == 0 || h == 0 {
            return Err(FitError::NoImageSize);
        }
        self.sampler.resize(w, h);
        let need = self.cfg.min_pairs;
        if !self.sample_vehicles_giving_way(self.cfg.sampling.split_ratio * h as f32, need) {
            self.sampler.sample(
                self.sel.iter().enumerate().map(|(i, p)| (i, p.u, p.v)),
                &mut self.idx,
            );
        }
        let n = self.idx.len();
        if n < need {
            return Err(FitError::TooFewPairs { have: n, need });
        }
        let (mut su, mut sv, mut suu, mut svv) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for &i in &self.idx {
            if let Some(p) = self.sel.get(i) {
                su += p.u as f64;
                sv += p.v as f64;
                suu += (p.u as f64).powi(2);
                svv += (p.v as f64).powi(2);
            }
        }
        let nn = n as f64;
        let std_u = (suu / nn - (su / nn).powi(2)).max(0.0).sqrt() as f32;
        let std_v = (svv / nn - (sv / nn).powi(2)).max(0.0).sqrt() as f32;
        let fr = self.cfg.min_spread_fraction;
        if std_u < fr * w as f32 || std_v < fr * h as f32 {
            return Err(FitError::NotSpread { std_u, std_v });
        }
        let mode = self.cfg.mode.mode();
        let split_v = self.cfg.sampling.split_ratio * h as f32;
        let single = self.fit_part(None, split_v, mode, "single")?;
        let (upper, lower, split, sampled) = if self.cfg.sampling.updown {
            let n_up = self.count_part(Part::Upper, split_v);
            let n_lo = n - n_up;
            let up = if n_up >= need {
                self.fit_part(Some(Part::Upper), split_v, mode, "upper")
                    .ok()
            } else {
                None
            };
            let lo = if n_lo >= need {
                self.fit_part(Some(Part::Lower), split_v, mode, "lower")
                    .ok()
            } else {
                None
            };
            (
                up.unwrap_or(single),
                lo.unwrap_or(single),
                true,
                (n_up, n_lo),
            )
        } else {
            (single, single, false, (n, 0))
        };
        let mut c = Calibration {
            mode: mode as u32,
            split: split as u32,
            split_v_px: if split { split_v } else { h as f32 },
            image_height_px: h as f32,
            upper: upper.0,
            lower: lower.0,
            inliers_upper: upper.1 as u32,
            inliers_lower: if split { lower.1 as u32 } else { 0 },
            window_pairs: self.sel.len() as u32,
            epoch: 1,
            ..Default::default()
        };
        // Errors on the sampled inliers of the final model (RadToCam px, CamToRad m).
        let (epx, em) = self.errors_of(&c);
        c.reproj_error_px = epx;
        c.reproj_error_m = em;
        c.epoch = 0;
        Ok(FitReport {
            calibration: c,
            sampled,
        })
    }

    /// The block sample (`idx`) of the window without the vehicle pairs that lie in an image
    /// cell holding a point-like pair (`vehicle_cell_px`); false (and `idx` to be sampled again
    /// from every pair) when that is off, or when it leaves fewer than `need` pairs in a part of
    /// the fit: an early estimate from a few walkers is worse than one with the cars.
    /// Allocates nothing for a window within `max_window_pairs`: the cell keys reuse `cells`.
    fn sample_vehicles_giving_way(&mut self, split_v: f32, need: usize) -> bool {
        let cell = self.cfg.vehicle_cell_px;
        if cell <= 0.0 {
            return false;
        }
        let key = |p: &PairSample| -> Option<u64> {
            let (cu, cv) = ((p.u / cell).floor(), (p.v / cell).floor());
            // Points outside the image are the sampler's to skip; they get no cell.
            let ok = |c: f32| c.is_finite() && (0.0..1e6).contains(&c);
            (ok(cu) && ok(cv)).then_some(((cv as u64) << 32) | cu as u64)
        };
        self.cells.clear();
        self.cells.extend(
            self.sel
                .iter()
                .filter(|p| is_point_like(p.class))
                .filter_map(key),
        );
        if self.cells.is_empty() {
            return false;
        }
        self.cells.sort_unstable();
        self.cells.dedup();
        let cells = &self.cells;
        // Parts that lost pairs to the rule, noted while the sample is drawn.
        let (mut cut_up, mut cut_lo) = (false, false);
        self.sampler.sample(
            self.sel
                .iter()
                .enumerate()
                .filter(|(_, p)| {
                    let gives_way = ObjectClass::from_u8(p.class).is_vehicle()
                        && key(p).is_some_and(|k| cells.binary_search(&k).is_ok());
                    if gives_way {
                        match part_of(p.v, split_v) {
                            Part::Upper => cut_up = true,
                            Part::Lower => cut_lo = true,
                        }
                    }
                    !gives_way
                })
                .map(|(i, p)| (i, p.u, p.v)),
            &mut self.idx,
        );
        let (mut up, mut lo) = (0usize, 0usize);
        for p in self.idx.iter().filter_map(|&i| self.sel.get(i)) {
            match part_of(p.v, split_v) {
                Part::Upper => up += 1,
                Part::Lower => lo += 1,
            }
        }
        if self.cfg.sampling.updown {
            // A part the rule took nothing from has what it would have had anyway.
            (up >= need || !cut_up) && (lo >= need || !cut_lo)
        } else {
            !(cut_up || cut_lo) || up + lo >= need
        }
    }

    fn count_part(&self, part: Part, split_v: f32) -> usize {
        self.idx
            .iter()
            .filter_map(|&i| self.sel.get(i))
            .filter(|p| part_of(p.v, split_v) == part)
            .count()
    }

    /// RANSAC target → image on the sampled pairs of `part`; returns (image→target matrix, inliers).
    fn fit_part(
        &mut self,
        part: Option<Part>,
        split_v: f32,
        mode: CalibMode,
        name: &'static str,
    ) -> Result<([f64; 9], usize), FitError> {
        self.src.clear();
        self.dst.clear();
        for &i in &self.idx {
            if let Some(p) = self.sel.get(i)
                && part.is_none_or(|pt| part_of(p.v, split_v) == pt)
            {
                self.src.push(p.target(mode));
                self.dst.push([p.u as f64, p.v as f64]);
            }
        }
        let err = |source| FitError::Homography { part: name, source };
        let fit = self.ransac.estimate(&self.src, &self.dst).map_err(err)?;
        let h = fit.h.inverse().ok_or(FitError::Homography {
            part: name,
            source: HomographyError::Degenerate("singular homography"),
        })?;
        Ok((h.to_array(), fit.inliers))
    }

    /// Median RadToCam (px) and CamToRad (m) errors of `c` over the sampled pairs that are within
    /// the RANSAC threshold.
    fn errors_of(&mut self, c: &Calibration) -> (f32, f32) {
        let inv = |m: &[f64; 9]| {
            crate::homography::Homography::from_array(*m)
                .inverse()
                .map(|h| h.to_array())
        };
        let (Some(iu), Some(il)) = (inv(&c.upper), inv(&c.lower)) else {
            return (f32::INFINITY, f32::INFINITY);
        };
        let mode = c.calib_mode();
        let thr = self.cfg.ransac.threshold;
        self.errs.clear();
        let mut metres: Vec<f64> = Vec::with_capacity(self.idx.len());
        for &i in &self.idx {
            let Some(p) = self.sel.get(i) else { continue };
            let m = if c.split != 0 && part_of(p.v, c.split_v_px) == Part::Lower {
                &il
            } else {
                &iu
            };
            let Some(q) = crate::homography::apply_array(m, p.target(mode)) else {
                continue;
            };
            let e = ((q[0] - p.u as f64).powi(2) + (q[1] - p.v as f64).powi(2)).sqrt();
            if e < thr {
                self.errs.push(e);
                if let Some((x, y)) = c.radar_from_image(p.u, p.v) {
                    metres
                        .push((((x - p.x_m) as f64).powi(2) + ((y - p.y_m) as f64).powi(2)).sqrt());
                }
            }
        }
        let px = median_in_place(&mut self.errs).unwrap_or(f64::INFINITY) as f32;
        let m = median_in_place(&mut metres).unwrap_or(f64::INFINITY) as f32;
        (px, m)
    }
}

/// Person, bicycle or motorcycle: the radar point is (nearly) the box's ground point.
fn is_point_like(class: u8) -> bool {
    let c = ObjectClass::from_u8(class);
    c != ObjectClass::Unknown && !c.is_vehicle()
}

#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn config_errors_name_line_or_dotted_field() {
        let c = CalibConfig::from_toml("cfd_threshold = 0.7\n[ransac]\nthreshold = 5.0\n").unwrap();
        assert_eq!(c.cfd_threshold, 0.7);
        assert_eq!(c.ransac.threshold, 5.0);
        assert_eq!(c.min_pairs, CalibConfig::default().min_pairs);
        let e = CalibConfig::from_toml("\n\nwindow = 3.0\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("calibration config:3:1: unknown field `window`"),
            "{e}"
        );
        let e = CalibConfig::from_toml("[ransac]\nthreshold = -1.0\n").unwrap_err();
        assert!(
            e.to_string().contains("ransac.threshold: must be > 0"),
            "{e}"
        );
        let e = CalibConfig::from_toml("[sampling]\nsplit_ratio = 1.5\n").unwrap_err();
        assert!(e.to_string().contains("sampling.split_ratio"), "{e}");
    }
}

#[cfg(test)]
mod behaviour_tests {
    use super::*;

    /// The toy camera of these tests (at the radar origin, looking along +y): ground (x, y) ↔
    /// image (u, v) = (320 + 500 x / y, 240 + 750 / y), a 640 × 480 image.
    fn ground_of(u: f32, v: f32) -> (f32, f32) {
        let y = 750.0 / (v - 240.0);
        ((u - 320.0) * y / 500.0, y)
    }

    fn pair(u: f32, v: f32, (x, y): (f32, f32), class: ObjectClass) -> PairSample {
        PairSample {
            u,
            v,
            x_m: x,
            y_m: y,
            range_m: x.hypot(y),
            azimuth_rad: x.atan2(y),
            score: 1.0,
            class: class as u8,
            ..Default::default()
        }
    }

    /// Median ground error (m) of `c` at the true ground points of an image grid.
    fn median_error_m(c: &Calibration) -> f32 {
        let mut e = Vec::new();
        for v in (280..470).step_by(15) {
            for u in (40..600).step_by(40) {
                let (u, v) = (u as f32, v as f32);
                let (x, y) = ground_of(u, v);
                e.push(
                    c.radar_from_image(u, v)
                        .map_or(f32::INFINITY, |(xe, ye)| (xe - x).hypot(ye - y)),
                );
            }
        }
        e.sort_by(f32::total_cmp);
        e[e.len() / 2]
    }

    /// Walkers on a sparse image grid (their radar point is their ground point) and cars on a
    /// dense one over the same image, whose radar point is 1 m beyond their box's ground point
    /// (the face the radar sees): the cars take most sample blocks.
    fn walkers_and_cars(walker_step: usize) -> Vec<PairSample> {
        let mut pairs = Vec::new();
        for v in (250..478).step_by(walker_step) {
            for u in (5..635).step_by(walker_step) {
                let (u, v) = (u as f32, v as f32);
                pairs.push(pair(u, v, ground_of(u, v), ObjectClass::Person));
            }
        }
        for v in (250..478).step_by(3) {
            for u in (5..635).step_by(3) {
                let (u, v) = (u as f32, v as f32);
                let (x, y) = ground_of(u, v);
                pairs.push(pair(u, v, (x, y + 1.0), ObjectClass::Car));
            }
        }
        pairs
    }

    #[test]
    fn vehicle_pairs_give_way_to_walkers_where_both_are() {
        let pairs = walkers_and_cars(25);
        let fit = |cell: f32| {
            let cfg = CalibConfig {
                vehicle_cell_px: cell,
                ..Default::default()
            };
            let mut cal = OnlineCalibrator::new(cfg).unwrap();
            let mut c = cal.fit_pairs(&pairs, 640, 480).unwrap().calibration;
            c.epoch = 1; // fit_pairs leaves it 0 (no estimate yet); valid for radar_from_image
            c
        };
        let (all, walkers) = (median_error_m(&fit(0.0)), median_error_m(&fit(40.0)));
        assert!(
            all > 0.5,
            "the cars' bias must show without the rule: {all} m"
        );
        assert!(
            walkers < 0.05,
            "walkers alone define the fit: {walkers} m (with the cars {all} m)"
        );
    }

    #[test]
    fn vehicle_pairs_stay_where_too_few_walkers_are() {
        // One cell over the whole image: any walker would take every car out, and 5 walkers
        // are too few for a fit, so the cars stay in.
        let mut pairs: Vec<_> = walkers_and_cars(25)
            .into_iter()
            .filter(|p| p.class == ObjectClass::Car as u8)
            .collect();
        for k in 0..5 {
            let (u, v) = (100.0 + 100.0 * k as f32, 300.0 + 30.0 * k as f32);
            pairs.push(pair(u, v, ground_of(u, v), ObjectClass::Person));
        }
        let fit = |cell: f32| {
            let cfg = CalibConfig {
                vehicle_cell_px: cell,
                ..Default::default()
            };
            let mut cal = OnlineCalibrator::new(cfg).unwrap();
            cal.fit_pairs(&pairs, 640, 480).unwrap()
        };
        let (off, on) = (fit(0.0), fit(1e4));
        assert_eq!(on.sampled, off.sampled);
        assert_eq!(on.calibration.upper, off.calibration.upper);
        assert_eq!(on.calibration.window_pairs, pairs.len() as u32);
    }

    #[test]
    fn vehicle_cell_must_be_finite_and_not_negative() {
        for bad in ["vehicle_cell_px = -1.0\n", "vehicle_cell_px = nan\n"] {
            let e = CalibConfig::from_toml(bad).unwrap_err();
            assert!(e.to_string().contains("vehicle_cell_px"), "{bad}: {e}");
        }
    }
}
