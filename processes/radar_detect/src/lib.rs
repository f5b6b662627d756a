//! Radar detection on the range–azimuth (RA) map of a RAD cube: 2-D CFAR (cell averaging or
//! ordered statistic) or a RadarYOLO ONNX model, peak grouping, and a 128-f32 feature per object.
//!
//! Per frame ([`RadarDetector::detect`]), with no allocation:
//! 1. one streaming pass over the `(R, A, D)` cube: linear RA power `P = Σ_d |RAD|²` (NaN/∞ → error),
//!    and the display heatmap `10·log10(P + 1)` ([`RadarDetector::heatmap`]);
//! 2. CFAR on `P` (statistics in linear power; thresholds solved exactly for Gamma(L) noise cells,
//!    see [`stats`]) from running band sums and prefix sums (4 lookups per cell); range bins below `min_range_m` (DC / near-range
//!    leakage) are neither tested nor used as training cells;
//! 3. grouping: every CFAR cell that is the maximum of `P` in a `±peak_range_cells × ±peak_azimuth_cells`
//!    window is an object peak; the 8-connected CFAR component of a peak gives its box (cells of
//!    a component with several peaks go to the nearest peak); a weaker peak at the same range
//!    (±`sidelobe_range_cells`) and Doppler (±1 bin) as a stronger one whose power above the
//!    noise estimate is more than `sidelobe_suppression_db` below the stronger one's is an azimuth
//!    sidelobe and dropped (the 8-element array's first sidelobe is −12.8 dB);
//! 4. per object (strongest first, capacity 64, the rest counted in `overflow`): range and azimuth
//!    from the parabolic-interpolated peak of ln P (range: ±1 bin; azimuth: ±A/64 bins, as the
//!    main lobe is ~A/8 bins wide; `sin θ = 2(m − A/2)/A`), `x = r sinθ`, `y = r cosθ`,
//!    radial velocity from the interpolated peak of the Doppler profile of the peak cell
//!    (`v = (d − D/2)Δv`), Doppler RMS spread over the profile bins within 10 dB of its peak,
//!    extents, SNR over the CFAR noise estimate, and the feature vector of [`features`].
//!
//! ```
//! use rcmot_radar_detect::{DetectorConfig, RadarDetector};
//! use shm_types::{C32, RadCubeHeader, RadarDetections};
//! let h = RadCubeHeader {
//!     range_bins: 64, azimuth_bins: 64, doppler_bins: 16,
//!     range_resolution_m: 0.2, velocity_resolution_mps: 0.25, wavelength_m: 0.004,
//!     ..Default::default()
//! };
//! let mut cube = vec![C32::new(0.01, 0.0); h.len()];
//! for d in 0..16 { cube[h.index(30, 40, d)] = C32::new(if d == 10 { 50.0 } else { 1.0 }, 0.0); }
//! let mut det = RadarDetector::new(DetectorConfig::default(), &h).unwrap();
//! let mut out = Box::new(RadarDetections::EMPTY);
//! det.detect(&h, &cube, &mut out).unwrap();
//! assert!(out.as_slice().iter().any(|d| (d.range_m - 6.0).abs() < 0.25));
//! ```

#![warn(missing_docs)]

pub mod node;

pub mod cfar;
pub mod cfd_branch;
pub mod features;
pub mod heatmap;
pub mod stats;
pub mod tdm;
pub mod yolo;

pub use cfar::CfarKind;
use cfar::{Cfar, CfarParams};
use serde::{Deserialize, Serialize};
use shm_types::{
    C32, FEATURE_DIM, MAX_RADAR_DETECTIONS, ObjectClass, RadCubeHeader, RadarDetection,
    RadarDetections,
};
use std::path::Path;
use tracing::trace;

/// Detector backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// 2-D CFAR + grouping (default, no model needed).
    #[default]
    Cfar,
    /// A YOLO ONNX model on the RA image ([`yolo`]).
    Yolo,
}

/// CFAR settings (`[cfar]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CfarConfig {
    /// `ca` (cell averaging, default) or `os` (ordered statistic).
    pub kind: CfarKind,
    /// False-alarm probability per RA cell.
    pub pfa: f64,
    /// Guard half-width along range, cells.
    pub guard_range_cells: usize,
    /// Guard half-width along azimuth, cells (the 8-element array's main lobe is ±A/8 bins
    /// null to null: keep it inside the guard).
    pub guard_azimuth_cells: usize,
    /// Training depth beyond the guard along range, cells.
    pub training_range_cells: usize,
    /// Training depth beyond the guard along azimuth, cells.
    pub training_azimuth_cells: usize,
    /// OS-CFAR rank as a fraction of the training cells.
    pub os_rank_fraction: f64,
    /// Gamma shape (number of independent looks) of a noise cell; 0 = the effective looks of
    /// a Doppler sum under the default Hann window, `(Σw²)²/Σw⁴` (≈ 0.51·D).
    pub noise_looks: f64,
    /// Range below which bins are ignored (DC / near-range leakage), metres.
    pub min_range_m: f32,
    /// Range above which bins are ignored, metres; 0 = no limit.
    pub max_range_m: f32,
    /// Objects with a lower peak SNR are dropped, dB.
    pub min_snr_db: f32,
}

impl Default for CfarConfig {
    fn default() -> Self {
        Self {
            kind: CfarKind::Ca,
            pfa: 1e-6,
            guard_range_cells: 2,
            guard_azimuth_cells: 24,
            training_range_cells: 6,
            training_azimuth_cells: 16,
            os_rank_fraction: 0.75,
            noise_looks: 0.0,
            min_range_m: 0.6,
            max_range_m: 0.0,
            min_snr_db: 0.0,
        }
    }
}

/// Grouping settings (`[grouping]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroupingConfig {
    /// Peak window half-width along range, cells.
    pub peak_range_cells: usize,
    /// Peak window half-width along azimuth, cells.
    pub peak_azimuth_cells: usize,
    /// A weaker peak at the same range and Doppler this far below a stronger one is a sidelobe, dB;
    /// 0 disables the suppression.
    pub sidelobe_suppression_db: f32,
    /// Range tolerance of the sidelobe test, cells.
    pub sidelobe_range_cells: usize,
    /// Feature crop half-size along range, cells.
    pub crop_range_cells: usize,
    /// Feature crop half-size along azimuth, cells.
    pub crop_azimuth_cells: usize,
}

impl Default for GroupingConfig {
    fn default() -> Self {
        Self {
            peak_range_cells: 2,
            peak_azimuth_cells: 8,
            sidelobe_suppression_db: 9.0,
            sidelobe_range_cells: 1,
            crop_range_cells: 6,
            crop_azimuth_cells: 16,
        }
    }
}

/// Detector configuration (the `[detector]` part of a pipeline TOML, or its own file).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// `cfar` (default) or `yolo`.
    pub backend: Backend,
    /// CFAR settings.
    pub cfar: CfarConfig,
    /// Grouping settings.
    pub grouping: GroupingConfig,
    /// RadarYOLO settings (required when `backend = "yolo"`).
    pub yolo: Option<yolo::RadarYoloConfig>,
    /// The learned CFD's radar branch ([`cfd_branch`]): when set, each detection's feature is
    /// its 128-d RAD-crop embedding instead of the hand-made one.
    pub cfd: Option<cfd_branch::RadarBranchConfig>,
    /// TDM-MIMO azimuth compensation and velocity disambiguation per detection ([`tdm`]).
    pub tdm: tdm::TdmConfig,
}

/// Errors of [`DetectorConfig::from_file`] / [`DetectorConfig::parse`] / validation.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Reading or parsing the file failed, or a value is out of range (through
    /// `rcmot_config`: names the file and the line and column, or the dotted field).
    #[error("detector config: {0}")]
    Load(#[from] rcmot_config::ConfigError),
    /// A field value is out of range (a config built in code, checked by
    /// [`DetectorConfig::validate`]).
    #[error("detector config: {0}")]
    Invalid(#[from] rcmot_config::Invalid),
}

/// Largest CFAR guard/training or grouping window half-width, cells (RA maps are at most
/// 65536 bins a side; wider windows only cost time and overflow index arithmetic).
pub const MAX_WINDOW_CELLS: usize = 4096;

impl DetectorConfig {
    /// Reads a TOML detector config (`rcmot_config::load`). Relative paths in `[yolo]`
    /// (`model`, `class_names`, `onnxruntime`) are relative to the file's directory, so a
    /// config next to its model works from any working directory.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let mut cfg: Self = rcmot_config::load(path)?;
        if let (Some(y), Some(dir)) = (cfg.yolo.as_mut(), path.parent()) {
            let rebase = |p: &mut std::path::PathBuf| {
                if p.is_relative() {
                    *p = dir.join(&*p);
                }
            };
            rebase(&mut y.model);
            if let Some(p) = y.class_names.as_mut() {
                rebase(p);
            }
            if let Some(p) = y.onnxruntime.as_mut() {
                rebase(p);
            }
        }
        if let (Some(c), Some(dir)) = (cfg.cfd.as_mut(), path.parent()) {
            for p in std::iter::once(&mut c.model).chain(c.onnxruntime.as_mut()) {
                if p.is_relative() {
                    *p = dir.join(&*p);
                }
            }
        }
        Ok(cfg)
    }

    /// Parses TOML text; `origin` names it in errors (`rcmot_config::parse`).
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Ok(rcmot_config::parse(text, origin)?)
    }

    /// Checks value ranges ([`rcmot_config::Validate`]).
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(rcmot_config::Validate::validate(self)?)
    }
}

impl rcmot_config::Validate for DetectorConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        use rcmot_config::{Invalid, check};
        let c = &self.cfar;
        if !(c.pfa > 0.0 && c.pfa < 0.5) {
            return Err(Invalid::new(
                "cfar.pfa",
                format!("{} is not in (0, 0.5)", c.pfa),
            ));
        }
        if !(c.os_rank_fraction > 0.0 && c.os_rank_fraction <= 1.0) {
            return Err(Invalid::new(
                "cfar.os_rank_fraction",
                format!("{} is not in (0, 1]", c.os_rank_fraction),
            ));
        }
        if c.training_range_cells == 0 && c.training_azimuth_cells == 0 {
            return Err(Invalid::new(
                "cfar.training_range_cells",
                "training range and azimuth cells are both 0",
            ));
        }
        check::int_in_range(
            "tdm.max_alias",
            self.tdm.max_alias as u64,
            0,
            tdm::MAX_ALIAS as u64,
        )?;
        if !(self.tdm.margin.is_finite() && self.tdm.margin >= 1.0) {
            return Err(Invalid::new(
                "tdm.margin",
                format!("{} is not a factor ≥ 1", self.tdm.margin),
            ));
        }
        if !(self.tdm.min_alias_speed_mps.is_finite() && self.tdm.min_alias_speed_mps >= 0.0) {
            return Err(Invalid::new(
                "tdm.min_alias_speed_mps",
                format!("{} is not a speed ≥ 0", self.tdm.min_alias_speed_mps),
            ));
        }
        let g = &self.grouping;
        for (field, v) in [
            ("cfar.guard_range_cells", c.guard_range_cells),
            ("cfar.guard_azimuth_cells", c.guard_azimuth_cells),
            ("cfar.training_range_cells", c.training_range_cells),
            ("cfar.training_azimuth_cells", c.training_azimuth_cells),
            ("grouping.peak_range_cells", g.peak_range_cells),
            ("grouping.peak_azimuth_cells", g.peak_azimuth_cells),
            ("grouping.sidelobe_range_cells", g.sidelobe_range_cells),
            ("grouping.crop_range_cells", g.crop_range_cells),
            ("grouping.crop_azimuth_cells", g.crop_azimuth_cells),
        ] {
            check::int_in_range(field, v as u64, 0, MAX_WINDOW_CELLS as u64)?;
        }
        if !(c.noise_looks >= 0.0 && c.noise_looks.is_finite()) {
            return Err(Invalid::new(
                "cfar.noise_looks",
                format!("{} is not a finite number ≥ 0", c.noise_looks),
            ));
        }
        check::in_range("cfar.min_range_m", f64::from(c.min_range_m), 0.0, 1e4)?;
        check::in_range("cfar.max_range_m", f64::from(c.max_range_m), 0.0, 1e4)?;
        check::in_range("cfar.min_snr_db", f64::from(c.min_snr_db), -100.0, 300.0)?;
        check::in_range(
            "grouping.sidelobe_suppression_db",
            f64::from(g.sidelobe_suppression_db),
            0.0,
            300.0,
        )?;
        if self.backend == Backend::Yolo && self.yolo.is_none() {
            return Err(Invalid::new(
                "yolo",
                "backend = \"yolo\" needs a [yolo] table (model path)",
            ));
        }
        if let Some(c) = &self.cfd {
            check::in_range("cfd.intra_threads", c.intra_threads as f64, 0.0, 1024.0)?;
        }
        if let Some(y) = &self.yolo {
            check::in_range("yolo.conf_threshold", f64::from(y.conf_threshold), 0.0, 1.0)?;
            check::in_range("yolo.iou_threshold", f64::from(y.iou_threshold), 0.0, 1.0)?;
            check::in_range("yolo.db_min_db", f64::from(y.db_min_db), -1000.0, 1000.0)?;
            check::in_range("yolo.db_max_db", f64::from(y.db_max_db), -1000.0, 1000.0)?;
        }
        Ok(())
    }
}

/// Errors of [`RadarDetector::new`].
#[derive(Debug, thiserror::Error)]
pub enum DetectorInitError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The cube header has zero dimensions or bad resolutions.
    #[error("RAD cube header is unusable: {0}")]
    Header(String),
    /// The RadarYOLO model could not be loaded.
    #[error("RadarYOLO backend: {0}")]
    Yolo(#[from] yolo::RadarYoloError),
    /// The CFD radar branch could not be loaded.
    #[error("CFD radar branch: {0}")]
    CfdBranch(#[from] cfd_branch::RadarBranchError),
}

/// Errors of [`RadarDetector::detect`].
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The frame is empty (zero bins or no payload).
    #[error("empty RAD frame (seq {seq}): header {range}×{azimuth}×{doppler}, {len} values")]
    EmptyFrame {
        /// Frame sequence number.
        seq: u64,
        /// Header dims.
        range: u32,
        /// Header dims.
        azimuth: u32,
        /// Header dims.
        doppler: u32,
        /// Payload length.
        len: usize,
    },
    /// Header dims differ from those the detector was built for, or the payload length differs.
    #[error(
        "RAD frame (seq {seq}) shape {got:?} / {len} values does not match the detector's {expected:?}"
    )]
    Shape {
        /// Frame sequence number.
        seq: u64,
        /// Header (R, A, D).
        got: (u32, u32, u32),
        /// Detector (R, A, D).
        expected: (u32, u32, u32),
        /// Payload length.
        len: usize,
    },
    /// The RA power map given to [`RadarDetector::detect_with_power`] is not R×A.
    #[error("RA power map of frame {seq} has {got} values, R×A is {expected}")]
    PowerShape {
        /// Frame sequence number.
        seq: u64,
        /// Values given.
        got: usize,
        /// R·A.
        expected: usize,
    },
    /// A NaN or infinite value in the cube (or in the RA power map given with it).
    #[error(
        "RAD frame (seq {seq}) has a non-finite value at range bin {range_bin}, azimuth bin {azimuth_bin}"
    )]
    NotFinite {
        /// Frame sequence number.
        seq: u64,
        /// Cell.
        range_bin: usize,
        /// Cell.
        azimuth_bin: usize,
    },
    /// RadarYOLO inference failed.
    #[error("RadarYOLO inference on frame {seq}: {source}")]
    Yolo {
        /// Frame sequence number.
        seq: u64,
        /// Cause.
        source: yolo::RadarYoloError,
    },
    /// The CFD radar branch cannot run on this frame.
    #[error("CFD radar branch on frame {seq}: {reason}")]
    CfdBranch {
        /// Frame sequence number.
        seq: u64,
        /// Cause.
        reason: String,
    },
}

/// Counters of the last frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DetectStats {
    /// CFAR cells above threshold.
    pub cfar_cells: u32,
    /// Object peaks before sidelobe suppression.
    pub peaks: u32,
    /// Peaks dropped as sidelobes.
    pub sidelobes: u32,
    /// Peaks dropped below `min_snr_db`.
    pub low_snr: u32,
    /// Detections written.
    pub detections: u32,
    /// Detections beyond capacity.
    pub overflow: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Peak {
    cell: u32,
    power: f32,
    noise: f32,
    doppler_bin: u16,
    component: u32,
    r_lo: u16,
    r_hi: u16,
    a_lo: u16,
    a_hi: u16,
    cells: u32,
    keep: bool,
}

const NO_LABEL: u32 = u32::MAX;

/// The radar detector: all buffers sized once for one cube shape.
#[derive(Debug)]
pub struct RadarDetector {
    cfg: DetectorConfig,
    dims: (u32, u32, u32),
    range_res_m: f32,
    vel_res_mps: f32,
    power: Vec<f32>,
    db: Vec<f32>,
    /// CFAR noise estimate of hit cells (NaN elsewhere is not needed: guarded by `hit`).
    noise: Vec<f32>,
    hit: Vec<bool>,
    label: Vec<u32>,
    hit_cells: Vec<u32>,
    comp_cells: Vec<u32>,
    comp_peaks: Vec<u32>,
    stack: Vec<u32>,
    peaks: Vec<Peak>,
    cfar: Cfar,
    feature_scratch: features::FeatureScratch,
    stats: DetectStats,
    yolo: Option<yolo::RadarYolo>,
    cfd: Option<cfd_branch::RadarBranch>,
    tdm: Option<tdm::TdmRefiner>,
}

impl RadarDetector {
    /// Builds a detector for cubes shaped like `h` (solves the CFAR thresholds, allocates buffers,
    /// loads the RadarYOLO model if selected).
    pub fn new(cfg: DetectorConfig, h: &RadCubeHeader) -> Result<Self, DetectorInitError> {
        Self::with_yolo(cfg, h, None)
    }

    /// [`new`](Self::new) with a RadarYOLO model loaded before ([`yolo::RadarYolo::new`]), so a
    /// process can load it at start instead of when the first cube (and its dims) arrives;
    /// `None` loads it here when the config selects it. Ignored for `backend = "cfar"`.
    pub fn with_yolo(
        cfg: DetectorConfig,
        h: &RadCubeHeader,
        preloaded: Option<yolo::RadarYolo>,
    ) -> Result<Self, DetectorInitError> {
        Self::with_models(cfg, h, preloaded, None)
    }

    /// [`with_yolo`](Self::with_yolo) with the CFD radar branch loaded before too (`None`
    /// loads it here when the config has a `[cfd]` table).
    pub fn with_models(
        cfg: DetectorConfig,
        h: &RadCubeHeader,
        preloaded: Option<yolo::RadarYolo>,
        preloaded_cfd: Option<cfd_branch::RadarBranch>,
    ) -> Result<Self, DetectorInitError> {
        cfg.validate()?;
        let (rows, cols, dbins) = (
            h.range_bins as usize,
            h.azimuth_bins as usize,
            h.doppler_bins as usize,
        );
        if rows == 0 || cols == 0 || dbins == 0 {
            return Err(DetectorInitError::Header(format!(
                "dims {rows}×{cols}×{dbins} contain a zero"
            )));
        }
        if !(h.range_resolution_m > 0.0 && h.range_resolution_m.is_finite()) {
            return Err(DetectorInitError::Header(format!(
                "range_resolution_m = {}",
                h.range_resolution_m
            )));
        }
        if !(h.velocity_resolution_mps >= 0.0 && h.velocity_resolution_mps.is_finite()) {
            return Err(DetectorInitError::Header(format!(
                "velocity_resolution_mps = {}",
                h.velocity_resolution_mps
            )));
        }
        let c = &cfg.cfar;
        let row_lo = ((c.min_range_m / h.range_resolution_m).ceil() as usize).min(rows);
        let row_hi = if c.max_range_m > 0.0 {
            ((c.max_range_m / h.range_resolution_m).floor() as usize + 1).min(rows)
        } else {
            rows
        };
        let looks = if c.noise_looks > 0.0 {
            c.noise_looks
        } else {
            stats::hann_looks(dbins)
        };
        let cfar = Cfar::new(
            rows,
            cols,
            CfarParams {
                kind: c.kind,
                pfa: c.pfa,
                guard: (c.guard_range_cells, c.guard_azimuth_cells),
                training: (c.training_range_cells, c.training_azimuth_cells),
                os_rank_fraction: c.os_rank_fraction,
                looks,
                rows_valid: (row_lo, row_hi),
            },
        );
        let yolo = match (&cfg.backend, &cfg.yolo, preloaded) {
            (Backend::Yolo, Some(_), Some(mut y)) => {
                y.reserve(rows, cols);
                Some(y)
            }
            (Backend::Yolo, Some(y), None) => Some(yolo::RadarYolo::new(y, rows, cols)?),
            _ => None,
        };
        let cfd = match (&cfg.cfd, preloaded_cfd) {
            (Some(_), Some(b)) => Some(b),
            (Some(c), None) => Some(cfd_branch::RadarBranch::load(c)?),
            (None, _) => None,
        };
        if let Some(b) = &cfd
            && b.doppler_bins() != dbins
        {
            return Err(DetectorInitError::Header(format!(
                "the CFD radar branch {} was trained on {} Doppler bins; the cubes have {dbins}",
                b.path().display(),
                b.doppler_bins()
            )));
        }
        let n = rows * cols;
        tracing::debug!(
            rows,
            cols,
            dbins,
            looks,
            row_lo,
            row_hi,
            alpha = cfar.alpha(row_lo.min(rows - 1)),
            "radar detector ready"
        );
        Ok(Self {
            dims: (h.range_bins, h.azimuth_bins, h.doppler_bins),
            range_res_m: h.range_resolution_m,
            vel_res_mps: h.velocity_resolution_mps,
            power: vec![0.0; n],
            db: vec![0.0; n],
            noise: vec![0.0; n],
            hit: vec![false; n],
            label: vec![NO_LABEL; n],
            hit_cells: Vec::with_capacity(n),
            comp_cells: Vec::with_capacity(n),
            comp_peaks: Vec::with_capacity(n.min(1 << 16)),
            stack: Vec::with_capacity(n),
            peaks: Vec::with_capacity(n.min(1 << 16)),
            cfar,
            feature_scratch: features::FeatureScratch::new(dbins),
            stats: DetectStats::default(),
            yolo,
            cfd,
            tdm: tdm::TdmRefiner::new(h, &cfg.tdm),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    /// The RA heatmap `10·log10(Σ_d |RAD|² + 1)` of the last frame, R×A row-major, dB.
    pub fn heatmap(&self) -> &[f32] {
        &self.db
    }

    /// The linear RA power `Σ_d |RAD|²` the detector computed itself in the last
    /// [`detect`](Self::detect) call, R×A row-major ([`detect_with_power`](Self::detect_with_power)
    /// reads the caller's map and leaves this one untouched).
    pub fn power(&self) -> &[f32] {
        &self.power
    }

    /// (range, azimuth) bins of the heatmap.
    pub fn heatmap_dims(&self) -> (usize, usize) {
        (self.dims.0 as usize, self.dims.1 as usize)
    }

    /// Counters of the last frame.
    pub fn last_stats(&self) -> DetectStats {
        self.stats
    }

    /// The range rows CFAR tests: `[first, one past last)`.
    pub fn cfar_rows(&self) -> (usize, usize) {
        self.cfar.rows_valid()
    }

    /// CFAR threshold factor of range row `r` (linear power, relative to the noise estimate).
    pub fn cfar_alpha(&self, r: usize) -> f64 {
        self.cfar.alpha(r)
    }

    /// Detects the objects of one cube into `out` (cleared first; `out.frame` is copied from `h`,
    /// the caller stamps the publish time), computing the RA power map from the cube itself (one
    /// streaming pass over it). Allocates nothing.
    pub fn detect(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        self.check_frame(h, cube, out)?;
        let (cols, dbins) = (self.dims.1 as usize, self.dims.2 as usize);
        // Moved out for the frame so the core can borrow it next to `&mut self`; `take` leaves
        // an empty Vec behind, which does not allocate.
        let mut power = std::mem::take(&mut self.power);
        let r = match heatmap::ra_power(cube, dbins, &mut power) {
            Some(i) => Err(DetectError::NotFinite {
                seq: h.frame.seq,
                range_bin: i / cols,
                azimuth_bin: i % cols,
            }),
            None => self.detect_core(h, cube, &power, out),
        };
        self.power = power;
        r
    }

    /// [`detect`](Self::detect) from an RA power map computed elsewhere — the FFT stage's fused
    /// `Σ_d |RAD[r,a,d]|²` (`RadFft::process_with_power`, service `ra_power`), R×A row-major:
    /// the cube is then only read at the peak cells' Doppler profiles and the detections' RAD
    /// crops, never streamed whole. A non-finite map value is [`DetectError::NotFinite`], a map
    /// of the wrong length [`DetectError::PowerShape`]. Allocates nothing.
    pub fn detect_with_power(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        self.check_frame(h, cube, out)?;
        let (rows, cols) = (self.dims.0 as usize, self.dims.1 as usize);
        if power.len() != rows * cols {
            return Err(DetectError::PowerShape {
                seq: h.frame.seq,
                got: power.len(),
                expected: rows * cols,
            });
        }
        // A finite sum of non-negative terms means every term is finite; only when it is not
        // (NaN, ∞, or an overflowing sum) is the map searched for the cell.
        if !heatmap::sum(power).is_finite()
            && let Some(i) = power.iter().position(|p| !p.is_finite())
        {
            return Err(DetectError::NotFinite {
                seq: h.frame.seq,
                range_bin: i / cols,
                azimuth_bin: i % cols,
            });
        }
        self.detect_core(h, cube, power, out)
    }

    /// Clears `out`, copies the frame identity and checks the frame against the detector.
    fn check_frame(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        out.clear();
        out.frame = h.frame;
        self.stats = DetectStats::default();
        let seq = h.frame.seq;
        if h.is_empty() || cube.is_empty() {
            return Err(DetectError::EmptyFrame {
                seq,
                range: h.range_bins,
                azimuth: h.azimuth_bins,
                doppler: h.doppler_bins,
                len: cube.len(),
            });
        }
        let got = (h.range_bins, h.azimuth_bins, h.doppler_bins);
        if got != self.dims || cube.len() != h.len() {
            return Err(DetectError::Shape {
                seq,
                got,
                expected: self.dims,
                len: cube.len(),
            });
        }
        Ok(())
    }

    /// Everything after the RA power map: dB map, CFAR or YOLO, grouping, measurements, then
    /// the CFD radar branch's embeddings when one is loaded.
    fn detect_core(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        self.detect_measure(h, cube, power, out)?;
        if let Some(b) = self.cfd.as_mut() {
            b.embed(h, cube, out)
                .map_err(|reason| DetectError::CfdBranch {
                    seq: h.frame.seq,
                    reason,
                })?;
        }
        Ok(())
    }

    fn detect_measure(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        let seq = h.frame.seq;
        let (rows, cols, dbins) = (
            self.dims.0 as usize,
            self.dims.1 as usize,
            self.dims.2 as usize,
        );
        heatmap::to_db(power, &mut self.db);
        if self.yolo.is_some() {
            return self.detect_yolo(h, cube, power, out);
        }

        // CFAR.
        self.hit.fill(false);
        self.hit_cells.clear();
        {
            let (hit, noise, cells) = (&mut self.hit, &mut self.noise, &mut self.hit_cells);
            self.stats.cfar_cells = self.cfar.run(power, |i, n| {
                hit[i] = true;
                noise[i] = n;
                cells.push(i as u32);
            }) as u32;
        }

        // Peaks: CFAR cells that are the maximum of their window.
        self.peaks.clear();
        let (wr, wa) = (
            self.cfg.grouping.peak_range_cells as isize,
            self.cfg.grouping.peak_azimuth_cells.min(cols / 2) as isize,
        );
        for &ci in &self.hit_cells {
            let i = ci as usize;
            let (r, a) = (i / cols, i % cols);
            let p = power[i];
            let is_max = is_window_max(power, rows, cols, (r, a), (wr as usize, wa as usize), p);
            if is_max {
                let base = h.index(r, a, 0);
                let prof = &cube[base..base + dbins];
                let mut best = (0usize, f32::MIN);
                for (d, v) in prof.iter().enumerate() {
                    let q = v.norm_sqr();
                    if q > best.1 {
                        best = (d, q);
                    }
                }
                self.peaks.push(Peak {
                    cell: ci,
                    power: p,
                    noise: self.noise[i],
                    doppler_bin: best.0 as u16,
                    component: NO_LABEL,
                    r_lo: r as u16,
                    r_hi: r as u16,
                    a_lo: a as u16,
                    a_hi: a as u16,
                    cells: 0,
                    keep: true,
                });
            }
        }
        self.stats.peaks = self.peaks.len() as u32;
        self.group(rows, cols);
        self.suppress_sidelobes(cols);

        // Measurements, strongest first.
        self.peaks
            .sort_unstable_by(|a, b| b.power.total_cmp(&a.power).then(a.cell.cmp(&b.cell)));
        let min_snr = self.cfg.cfar.min_snr_db;
        for k in 0..self.peaks.len() {
            let p = self.peaks[k];
            if !p.keep {
                continue;
            }
            let snr_db = 10.0 * (p.power / p.noise.max(f32::MIN_POSITIVE)).log10();
            if snr_db < min_snr {
                self.stats.low_snr += 1;
                continue;
            }
            if out.count as usize >= MAX_RADAR_DETECTIONS {
                out.overflow += 1;
                continue;
            }
            let d = self.measure(h, cube, power, &p, snr_db, 1.0, ObjectClass::Unknown);
            out.push(d);
        }
        self.stats.detections = out.count;
        self.stats.overflow = out.overflow;
        trace!(seq, ?self.stats, "radar detections");
        Ok(())
    }

    /// Connected components of the CFAR mask; each cell goes to the nearest peak of its component.
    fn group(&mut self, rows: usize, cols: usize) {
        for &ci in &self.hit_cells {
            self.label[ci as usize] = NO_LABEL;
        }
        let mut comp = 0u32;
        // Peak index by cell for quick component assignment.
        for pi in 0..self.peaks.len() {
            let start = self.peaks[pi].cell;
            if self.label[start as usize] != NO_LABEL {
                continue;
            }
            // Flood fill from this peak.
            self.comp_cells.clear();
            self.stack.clear();
            self.stack.push(start);
            self.label[start as usize] = comp;
            while let Some(ci) = self.stack.pop() {
                self.comp_cells.push(ci);
                let (r, a) = (ci as usize / cols, ci as usize % cols);
                for dr in -1isize..=1 {
                    let rr = r as isize + dr;
                    if rr < 0 || rr as usize >= rows {
                        continue;
                    }
                    for da in -1isize..=1 {
                        let aa = a as isize + da;
                        if aa < 0 || aa as usize >= cols {
                            continue;
                        }
                        let ni = rr as usize * cols + aa as usize;
                        if self.hit[ni] && self.label[ni] == NO_LABEL {
                            self.label[ni] = comp;
                            self.stack.push(ni as u32);
                        }
                    }
                }
            }
            // Peaks of this component (the component is found from its first peak in scan order,
            // later peaks of it are skipped above).
            let (wr, wa) = (
                self.cfg.grouping.peak_range_cells.max(1) as f32,
                self.cfg.grouping.peak_azimuth_cells.max(1) as f32,
            );
            self.comp_peaks.clear();
            for (k, p) in self.peaks.iter_mut().enumerate().skip(pi) {
                if self.label[p.cell as usize] == comp {
                    p.component = comp;
                    self.comp_peaks.push(k as u32);
                }
            }
            for &ci in &self.comp_cells {
                let (r, a) = ((ci as usize / cols) as f32, (ci as usize % cols) as f32);
                let mut best = (usize::MAX, f32::MAX);
                for &k in &self.comp_peaks {
                    let Some(p) = self.peaks.get(k as usize) else {
                        continue;
                    };
                    let pr = (p.cell as usize / cols) as f32;
                    let pa = (p.cell as usize % cols) as f32;
                    let d = ((r - pr) / wr).powi(2) + ((a - pa) / wa).powi(2);
                    if d < best.1 {
                        best = (k as usize, d);
                    }
                }
                if let Some(p) = self.peaks.get_mut(best.0) {
                    let (r, a) = ((ci as usize / cols) as u16, (ci as usize % cols) as u16);
                    p.r_lo = p.r_lo.min(r);
                    p.r_hi = p.r_hi.max(r);
                    p.a_lo = p.a_lo.min(a);
                    p.a_hi = p.a_hi.max(a);
                    p.cells += 1;
                }
            }
            comp += 1;
        }
    }

    fn suppress_sidelobes(&mut self, cols: usize) {
        let db = self.cfg.grouping.sidelobe_suppression_db;
        if db <= 0.0 || self.peaks.len() < 2 {
            return;
        }
        let ratio = 10f32.powf(-db / 10.0);
        let tol_r = self.cfg.grouping.sidelobe_range_cells as isize;
        let dbins = self.dims.2 as isize;
        self.peaks
            .sort_unstable_by(|a, b| b.power.total_cmp(&a.power).then(a.cell.cmp(&b.cell)));
        for i in 1..self.peaks.len() {
            let p = self.peaks[i];
            let pr = (p.cell as usize / cols) as isize;
            for q in &self.peaks[..i] {
                if !q.keep {
                    continue;
                }
                let qr = (q.cell as usize / cols) as isize;
                let dd = (p.doppler_bin as isize - q.doppler_bin as isize).rem_euclid(dbins);
                let dd = dd.min(dbins - dd);
                // Compare power above the noise estimate (noise adds to a sidelobe's power).
                let (pe, qe) = ((p.power - p.noise).max(0.0), (q.power - q.noise).max(0.0));
                if (pr - qr).abs() <= tol_r && dd <= 1 && pe < qe * ratio {
                    self.peaks[i].keep = false;
                    self.stats.sidelobes += 1;
                    break;
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn measure(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        p: &Peak,
        snr_db: f32,
        score: f32,
        class: ObjectClass,
    ) -> RadarDetection {
        let (rows, cols, dbins) = (
            self.dims.0 as usize,
            self.dims.1 as usize,
            self.dims.2 as usize,
        );
        let (r, a) = (p.cell as usize / cols, p.cell as usize % cols);
        let pw = |rr: usize, aa: usize| power[rr * cols + aa].max(1e-30).ln();
        // Parabolic interpolation on ln power.
        let dr = if r > 0 && r + 1 < rows {
            parabolic(pw(r - 1, a), pw(r, a), pw(r + 1, a))
        } else {
            0.0
        };
        // Azimuth: the 8-element main lobe spans ~A/8 bins, so fit over ±A/64 bins (≥ 1).
        let k = (cols / 64).max(1);
        let (al, ar) = ((a + cols - k) % cols, (a + k) % cols);
        let da = k as f32 * parabolic(pw(r, al), pw(r, a), pw(r, ar));
        let range_m = ((r as f32 + dr) * self.range_res_m).max(0.0);
        let mut azimuth_bin = a as f32 + da;

        // Doppler profile of the peak cell.
        let base = h.index(r, a, 0);
        let prof = &cube[base..base + dbins];
        let d0 = p.doppler_bin as usize;
        let q = |d: usize| prof[d % dbins].norm_sqr().max(1e-30).ln();
        let dd = if dbins >= 3 {
            parabolic(q(d0 + dbins - 1), q(d0), q(d0 + 1))
        } else {
            0.0
        };
        let mut velocity_mps = h.velocity_mps(d0 as f32 + dd);
        if let Some(rf) = self
            .tdm
            .as_ref()
            .and_then(|t| t.refine(h, cube, r, d0, velocity_mps))
        {
            velocity_mps = rf.velocity_mps;
            azimuth_bin = rf.azimuth_bin;
        }
        let sin_t = h.sin_azimuth(azimuth_bin).clamp(-1.0, 1.0);
        let theta = sin_t.asin();
        let cos_t = (1.0 - sin_t * sin_t).max(0.0).sqrt();
        let pmax = prof[d0].norm_sqr();
        let (mut sw, mut sv, mut svv) = (0f32, 0f32, 0f32);
        for (d, v) in prof.iter().enumerate() {
            let w = v.norm_sqr();
            if w >= 0.1 * pmax {
                let vel = h.velocity_mps(d as f32);
                sw += w;
                sv += w * vel;
                svv += w * vel * vel;
            }
        }
        let doppler_spread_mps = if sw > 0.0 {
            let m = sv / sw;
            (svv / sw - m * m).max(0.0).sqrt()
        } else {
            0.0
        };
        let extent_range_m = (p.r_hi - p.r_lo + 1) as f32 * self.range_res_m;
        let th = |m: f32| h.sin_azimuth(m).clamp(-1.0, 1.0).asin();
        let extent_cross_m =
            range_m.max(self.range_res_m) * (th(p.a_hi as f32 + 0.5) - th(p.a_lo as f32 - 0.5));
        let peak_power_db = heatmap::fast_db(p.power.max(0.0) + 1.0);

        let g = &self.cfg.grouping;
        let crop = features::CropBox {
            r_lo: (p.r_lo as usize).max(r.saturating_sub(g.crop_range_cells)),
            r_hi: (p.r_hi as usize).min(r + g.crop_range_cells),
            a_lo: (p.a_lo as usize).max(a.saturating_sub(g.crop_azimuth_cells)),
            a_hi: (p.a_hi as usize).min(a + g.crop_azimuth_cells),
            peak: (r, a),
        };
        let scal = features::FeatureScalars {
            range_m,
            sin_azimuth: sin_t,
            velocity_mps,
            doppler_spread_mps,
            extent_range_m,
            extent_cross_m,
            num_cells: p.cells,
            snr_db,
            peak_power_db,
        };
        let mut feature = [0f32; FEATURE_DIM];
        let max_range = rows as f32 * self.range_res_m;
        let max_vel = dbins as f32 / 2.0 * self.vel_res_mps;
        features::compute(
            h,
            cube,
            power,
            crop,
            &scal,
            max_range,
            max_vel,
            &mut self.feature_scratch,
            &mut feature,
        );
        RadarDetection {
            range_m,
            azimuth_rad: theta,
            x_m: range_m * sin_t,
            y_m: range_m * cos_t,
            velocity_mps,
            peak_power_db,
            snr_db,
            doppler_spread_mps,
            extent_range_m,
            extent_cross_m,
            score,
            range_bin_lo: p.r_lo,
            range_bin_hi: p.r_hi,
            azimuth_bin_lo: p.a_lo,
            azimuth_bin_hi: p.a_hi,
            num_cells: p.cells.min(u16::MAX as u32) as u16,
            class: class as u8,
            reserved: 0,
            feature,
        }
    }

    fn detect_yolo(
        &mut self,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        out: &mut RadarDetections,
    ) -> Result<(), DetectError> {
        let (rows, cols, dbins) = (
            self.dims.0 as usize,
            self.dims.1 as usize,
            self.dims.2 as usize,
        );
        let Some(mut y) = self.yolo.take() else {
            return Ok(());
        };
        let r = self.detect_yolo_with(&mut y, h, cube, power, out, (rows, cols, dbins));
        self.yolo = Some(y);
        r
    }

    #[allow(clippy::too_many_arguments)]
    fn detect_yolo_with(
        &mut self,
        y: &mut yolo::RadarYolo,
        h: &RadCubeHeader,
        cube: &[C32],
        power: &[f32],
        out: &mut RadarDetections,
        (rows, cols, dbins): (usize, usize, usize),
    ) -> Result<(), DetectError> {
        y.run(&self.db, rows, cols)
            .map_err(|source| DetectError::Yolo {
                seq: h.frame.seq,
                source,
            })?;
        // Median power as the noise reference for SNR.
        let noise = y.noise_reference(power);
        for k in 0..y.boxes().len() {
            let Some(b) = y.boxes().get(k).copied() else {
                break;
            };
            if out.count as usize >= MAX_RADAR_DETECTIONS {
                out.overflow += 1;
                continue;
            }
            // Box centre → cell; box in RA bins.
            let r = (b.center_row.round().max(0.0) as usize).min(rows - 1);
            let a = (b.center_col.round().max(0.0) as usize).min(cols - 1);
            let i = r * cols + a;
            let base = h.index(r, a, 0);
            let prof = &cube[base..base + dbins];
            let mut best = (0usize, f32::MIN);
            for (d, v) in prof.iter().enumerate() {
                if v.norm_sqr() > best.1 {
                    best = (d, v.norm_sqr());
                }
            }
            let peak = Peak {
                cell: i as u32,
                power: power[i],
                noise,
                doppler_bin: best.0 as u16,
                component: 0,
                r_lo: b.row_lo as u16,
                r_hi: b.row_hi as u16,
                a_lo: b.col_lo as u16,
                a_hi: b.col_hi as u16,
                cells: ((b.row_hi - b.row_lo + 1) * (b.col_hi - b.col_lo + 1)) as u32,
                keep: true,
            };
            let snr_db = 10.0 * (peak.power / noise.max(f32::MIN_POSITIVE)).log10();
            let mut d = self.measure(h, cube, power, &peak, snr_db, b.score, b.class);
            // The box centre (not the interpolated peak) is the position, as in the paper.
            let sin_t = h.sin_azimuth(b.center_col).clamp(-1.0, 1.0);
            d.range_m = b.center_row.max(0.0) * self.range_res_m;
            d.azimuth_rad = sin_t.asin();
            d.x_m = d.range_m * sin_t;
            d.y_m = d.range_m * (1.0 - sin_t * sin_t).max(0.0).sqrt();
            out.push(d);
        }
        self.stats.detections = out.count;
        self.stats.overflow = out.overflow;
        Ok(())
    }
}

/// Whether `p = power[r·cols + a]` is the maximum of the `±wr × ±wa` window around it (azimuth
/// wrapping, range clipped); ties go to the earlier cell in scan order. The 3×3 neighbourhood
/// is tested first: most CFAR cells lie on the slope of a peak and fail there.
fn is_window_max(
    power: &[f32],
    rows: usize,
    cols: usize,
    (r, a): (usize, usize),
    (wr, wa): (usize, usize),
    p: f32,
) -> bool {
    // `beats(q, earlier)`: q displaces p as the window maximum.
    let beats = |q: f32, earlier: bool| q > p || (q == p && earlier);
    let any = |s: &[f32], earlier: bool| s.iter().any(|&q| beats(q, earlier));
    // Columns a−w .. a and a+1 ..= a+w of `row` (wrapping), as contiguous slices.
    let scan = |row: &[f32], w: usize, earlier_left: bool, earlier_right: bool| -> bool {
        if 2 * w + 1 > cols {
            // The window covers the whole row (tiny maps): every other column, wrapped as
            // `da` in −w..=w would visit it first.
            return (1..=w).any(|k| {
                beats(row[(a + cols - k % cols) % cols], earlier_left)
                    || beats(row[(a + k) % cols], earlier_right)
            });
        }
        let left = if a >= w {
            any(&row[a - w..a], earlier_left)
        } else {
            any(&row[cols - (w - a)..], earlier_left) || any(&row[..a], earlier_left)
        };
        left || if a + w < cols {
            any(&row[a + 1..=a + w], earlier_right)
        } else {
            any(&row[a + 1..], earlier_right) || any(&row[..a + w + 1 - cols], earlier_right)
        }
    };
    let row_at = |rr: usize| &power[rr * cols..(rr + 1) * cols];
    let centre = row_at(r);
    let r_lo = r.saturating_sub(wr);
    let r_hi = (r + wr).min(rows - 1);
    // 3×3 first.
    if wa > 0 && scan(centre, 1, true, false) {
        return false;
    }
    for rr in r_lo.max(r.saturating_sub(1))..=r_hi.min(r + 1) {
        if rr == r {
            continue;
        }
        let row = row_at(rr);
        let earlier = rr < r;
        if beats(row[a], earlier) || (wa > 0 && scan(row, 1, earlier, earlier)) {
            return false;
        }
    }
    // Then the whole window.
    for rr in r_lo..=r_hi {
        let row = row_at(rr);
        if rr == r {
            if scan(row, wa, true, false) {
                return false;
            }
            continue;
        }
        let earlier = rr < r;
        if beats(row[a], earlier) || scan(row, wa, earlier, earlier) {
            return false;
        }
    }
    true
}

/// Vertex offset of the parabola through (−1, a), (0, b), (1, c), clamped to ±0.5.
fn parabolic(a: f32, b: f32, c: f32) -> f32 {
    let den = a - 2.0 * b + c;
    if den.abs() < 1e-12 || !den.is_finite() {
        return 0.0;
    }
    (0.5 * (a - c) / den).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_model_paths_are_relative_to_the_config_file() {
        let dir = std::env::temp_dir().join(format!("rcmot-detcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("det.toml");
        std::fs::write(
            &file,
            "backend = \"yolo\"\n[yolo]\nmodel = \"../models/m.onnx\"\nclass_names = \"/abs/n.names\"\n",
        )
        .unwrap();
        let c = DetectorConfig::from_file(&file).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let y = c.yolo.unwrap();
        assert_eq!(y.model, dir.join("../models/m.onnx"));
        assert_eq!(y.class_names.as_deref(), Some(Path::new("/abs/n.names")));
        assert_eq!(y.onnxruntime, None);
    }

    #[test]
    fn config_rejects_unknown_and_bad_fields() {
        let e = DetectorConfig::parse("[cfar]\npfaa = 1e-3\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("pfaa"), "{e}");
        let e = DetectorConfig::parse("[cfar]\npfa = 0.7\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("cfar.pfa"), "{e}");
        let e = DetectorConfig::parse("backend = \"yolo\"\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("yolo"), "{e}");
        let c = DetectorConfig::parse("[cfar]\nkind = \"os\"\npfa = 1e-4\n", "t.toml").unwrap();
        assert_eq!(c.cfar.kind, CfarKind::Os);
        // Through rcmot_config: file, line and column for syntax, dotted field for values.
        let e = DetectorConfig::parse("\n[cfar]\npfaa = 1e-3\n", "t.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("detector config: t.toml:3:1: unknown field `pfaa`"),
            "{e}"
        );
        let e = DetectorConfig::parse("[cfar]\nguard_range_cells = 1000000000\n", "t.toml")
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("t.toml: cfar.guard_range_cells: must be in 0..=4096"),
            "{e}"
        );
        let e = DetectorConfig::parse("[cfar]\nmin_snr_db = nan\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("cfar.min_snr_db"), "{e}");
        for (text, field) in [
            ("[tdm]\nmax_alias = 5\n", "tdm.max_alias"),
            ("[tdm]\nmargin = 0.5\n", "tdm.margin"),
            ("[tdm]\nmargin = nan\n", "tdm.margin"),
            (
                "[tdm]\nmin_alias_speed_mps = -1\n",
                "tdm.min_alias_speed_mps",
            ),
        ] {
            let e = DetectorConfig::parse(text, "t.toml").unwrap_err();
            assert!(e.to_string().contains(field), "{text}: {e}");
        }
        let c = DetectorConfig::parse("[tdm]\nrefine = false\n", "t.toml").unwrap();
        assert!(!c.tdm.refine && c.tdm.max_alias == 1);
        assert!(DetectorConfig::default().tdm.refine, "on by default");
    }

    /// A cube without a TDM layout (older producers) or `refine = false` builds no refiner;
    /// the FFT's header gets one.
    #[test]
    fn tdm_refiner_needs_refine_and_a_layout() {
        let on = tdm::TdmConfig {
            refine: true,
            ..tdm::TdmConfig::default()
        };
        let mut h = RadCubeHeader {
            range_bins: 16,
            azimuth_bins: 64,
            doppler_bins: 16,
            velocity_resolution_mps: 0.25,
            ..RadCubeHeader::default()
        };
        assert!(tdm::TdmRefiner::new(&h, &on).is_none(), "no layout");
        assert!(h.set_tdm_layout(&[0, 0, 0, 0, 2, 2, 2, 2], 3));
        assert!(tdm::TdmRefiner::new(&h, &on).is_some());
        let off = tdm::TdmConfig {
            refine: false,
            ..tdm::TdmConfig::default()
        };
        assert!(tdm::TdmRefiner::new(&h, &off).is_none(), "off");
        // An all-zero cell gives nothing to refine.
        let cube = vec![shm_types::C32::default(); h.len()];
        let r = tdm::TdmRefiner::new(&h, &on).unwrap();
        assert_eq!(r.refine(&h, &cube, 3, 5, 0.0), None);
        // Out of range indices are None, not a panic.
        assert_eq!(r.refine(&h, &cube, 99, 5, 0.0), None);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(1000),
        ))]
        /// Arbitrary text and mutated valid configs: an error or a config that validates.
        #[test]
        fn parse_never_panics(
            text in "(?s).{0,200}",
            key in proptest::sample::select(vec![
                "cfar.pfa", "cfar.guard_range_cells", "cfar.training_azimuth_cells",
                "cfar.noise_looks", "cfar.max_range_m", "grouping.crop_range_cells",
                "grouping.sidelobe_suppression_db", "cfar.os_rank_fraction",
            ]),
            value in proptest::num::f64::ANY,
            int in proptest::num::i64::ANY,
        ) {
            if let Ok(c) = DetectorConfig::parse(&text, "fuzz.toml") {
                proptest::prop_assert!(c.validate().is_ok());
            }
            let (table, field) = key.split_once('.').unwrap_or(("cfar", key));
            for v in [format!("{value:?}").to_lowercase(), int.to_string()] {
                let text = format!("[{table}]\n{field} = {v}\n");
                if let Ok(c) = DetectorConfig::parse(&text, "fuzz.toml") {
                    proptest::prop_assert!(c.validate().is_ok());
                }
            }
        }
    }

    #[test]
    fn parabolic_vertex() {
        assert_eq!(parabolic(1.0, 2.0, 1.0), 0.0);
        assert!(parabolic(1.0, 2.0, 1.5) > 0.0);
    }
}
