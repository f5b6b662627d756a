//! Camera detections for rcmot: sources (`csv` recording, `sim` live generator, `images` through a
//! YOLO ONNX model) behind one [`CameraSource`] trait, and the 128-f32 camera feature.
//!
//! Every source fills a [`CameraDetections`] (image size, boxes, class, confidence, ground point
//! = bottom centre, feature) and returns a [`CameraFrameInfo`] with its timing, or `None` at the
//! end of the data. A camera outage produces no frame (never an empty "alive" frame).
//!
//! Features: an ONNX image feature extractor ([`rcmot_onnx::FeatureModel`]) when configured for
//! the `images` source, else the built-in feature: box geometry ([`builtin_feature`], slots
//! 0..72) and, where the source has the pixels (`frames`, `images`), the crop descriptor of the
//! box's pixels ([`crop::crop_descriptor`], slots 72..128; see [`pixel_feature`]).
//!
//! ```
//! use rcmot_camera_detect::builtin_feature;
//! use shm_types::{CameraDetection, ObjectClass};
//! let d = CameraDetection::from_box(ObjectClass::Car, 0.9, [100.0, 200.0, 300.0, 320.0]);
//! let f = builtin_feature(&d, 1280, 720);
//! assert_eq!(f[ObjectClass::Car as usize], 1.0);
//! ```

#![warn(missing_docs)]

pub mod cfd_branch;
pub mod crop;
pub mod frames_node;
pub mod node;
pub mod pixels;

use rcmot_onnx::{
    ExecutionProvider, FeatureModel, ModelOptions, YoloLayout, YoloModel, YoloOptions,
};
use serde::{Deserialize, Serialize};
use shm_types::{
    CameraDetection, CameraDetections, FEATURE_DIM, FrameHeader, ObjectClass, monotonic_ns,
};
use std::path::{Path, PathBuf};

/// Timing of one emitted camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraFrameInfo {
    /// Frame index of the source.
    pub seq: u64,
    /// CLOCK_MONOTONIC ns when the frame was complete (emitted, for replayed sources).
    pub t_capture_ns: u64,
    /// Sensor/recording time of the frame, ns (the CSV's `t_ns`, scenario time for sim).
    pub t_sensor_ns: u64,
    /// When to publish (CLOCK_MONOTONIC ns) for a source paced *ahead*: it returned at once and
    /// the caller waits until then; 0 = publish now (the source waited itself, or is unpaced).
    pub due_ns: u64,
    /// Frames skipped before this one because the source fell more than a frame behind.
    pub skipped: u64,
}

/// Errors of the camera sources.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// Reading a recording failed.
    #[error(transparent)]
    Recording(#[from] rcmot_recording::RecordingError),
    /// The simulator refused the scenario.
    #[error("camera simulator, scenario `{scenario}`: {reason}")]
    Sim {
        /// Scenario.
        scenario: String,
        /// Cause.
        reason: String,
    },
    /// A file or directory could not be read.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was read.
        what: &'static str,
        /// Path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A timestamp list line is malformed.
    #[error("{path} line {line}: {reason}")]
    Timestamps {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// An image could not be decoded.
    #[error("decoding image {path}: {reason}")]
    Image {
        /// File.
        path: PathBuf,
        /// Decoder message.
        reason: String,
    },
    /// ONNX Runtime could not be loaded.
    #[error(transparent)]
    Runtime(#[from] rcmot_onnx::InitError),
    /// A model failed to load or run.
    #[error(transparent)]
    Model(#[from] rcmot_onnx::ModelError),
    /// A configuration cannot be used where it was given.
    #[error("{what}: {reason}")]
    Config {
        /// What was configured.
        what: &'static str,
        /// Why it does not fit.
        reason: String,
    },
}

/// A source of camera detection frames.
pub trait CameraSource: Send {
    /// Fills `out` with the next frame; `None` at the end. A paced source either blocks until
    /// the frame is due, or (paced ahead: the epoch-synchronised `sim` and `csv` sources) returns
    /// at once with [`CameraFrameInfo::due_ns`] for the caller to wait for. `out.frame` gets
    /// seq, t_capture_ns, t_sensor_wall_ns and flags.
    fn next(&mut self, out: &mut CameraDetections) -> Result<Option<CameraFrameInfo>, CameraError>;
    /// Nominal frame period, ns (0 when unknown).
    fn period_ns(&self) -> u64;
    /// Image size `(width, height)`.
    fn image_size(&self) -> (u32, u32);
    /// Rows or detections the source dropped so far (duplicates, beyond a frame's capacity):
    /// counted as `rejected` in the process's telemetry.
    fn rejected(&self) -> u64 {
        0
    }
}

// Replayed sources pace with the runtime's one blocking sleep.
use rcmot_ipc::runtime::sleep_until_ns as sleep_until;

/// Pacing of replayed sources.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pacing {
    /// Frames are emitted at their recorded time offsets (frame i at start + t_i − t_0).
    #[default]
    Realtime,
    /// As fast as the consumer asks.
    AsFastAsPossible,
}

// ---------------------------------------------------------------------------------------------
// Built-in feature

/// The built-in 128-f32 camera feature of a detection in a `w × h` image. Layout:
///
/// | index | content |
/// | --- | --- |
/// | 0..7 | class one-hot (index = `ObjectClass as u8`: 0 unknown, 1 person … 6 truck) |
/// | 7 | confidence |
/// | 8..12 | u0/W, v0/H, u1/W, v1/H |
/// | 12..14 | box centre u/W, v/H |
/// | 14..16 | box width/W, height/H |
/// | 16 | ln(width/height) / 2 |
/// | 17 | ground point v/H (bottom edge) |
/// | 18 | ground point u/W − 0.5 (bearing proxy) |
/// | 19 | sqrt(area / (W·H)) |
/// | 20 | H / (10 · box height) (inverse-height range proxy, clamped to 1) |
/// | 21..24 | reserved 0 |
/// | 24..40 | `sin(kπ·u_g/W), cos(kπ·u_g/W)`, k = 1..8 (interleaved) |
/// | 40..56 | `sin(kπ·v_g/H), cos(kπ·v_g/H)`, k = 1..8 |
/// | 56..64 | `sin(kπ·h_box/H), cos(kπ·h_box/H)`, k = 1..4 |
/// | 64..72 | `sin(kπ·w_box/W), cos(kπ·w_box/W)`, k = 1..4 |
/// | 72..128 | 0 here; the crop descriptor of the box's pixels where the source has them ([`pixel_feature`], layout in [`crop`]) |
pub fn builtin_feature(d: &CameraDetection, w: u32, h: u32) -> [f32; FEATURE_DIM] {
    let mut f = [0f32; FEATURE_DIM];
    let (wf, hf) = (w.max(1) as f32, h.max(1) as f32);
    let c = ObjectClass::from_u8(d.class) as usize;
    f[c.min(6)] = 1.0;
    f[7] = d.confidence;
    let (bw, bh) = ((d.u1 - d.u0).max(0.0), (d.v1 - d.v0).max(0.0));
    f[8] = d.u0 / wf;
    f[9] = d.v0 / hf;
    f[10] = d.u1 / wf;
    f[11] = d.v1 / hf;
    f[12] = 0.5 * (d.u0 + d.u1) / wf;
    f[13] = 0.5 * (d.v0 + d.v1) / hf;
    f[14] = bw / wf;
    f[15] = bh / hf;
    f[16] = if bw > 0.0 && bh > 0.0 {
        (bw / bh).ln() / 2.0
    } else {
        0.0
    };
    f[17] = d.ground_v / hf;
    f[18] = d.ground_u / wf - 0.5;
    f[19] = (bw * bh / (wf * hf)).sqrt();
    f[20] = if bh > 0.0 {
        (hf / (10.0 * bh)).min(1.0)
    } else {
        1.0
    };
    let pe = |f: &mut [f32; FEATURE_DIM], at: usize, x: f32, k_max: usize| {
        for k in 1..=k_max {
            let a = k as f32 * std::f32::consts::PI * x;
            f[at + 2 * (k - 1)] = a.sin();
            f[at + 2 * (k - 1) + 1] = a.cos();
        }
    };
    pe(&mut f, 24, d.ground_u / wf, 8);
    pe(&mut f, 40, d.ground_v / hf, 8);
    pe(&mut f, 56, bh / hf, 4);
    pe(&mut f, 64, bw / wf, 4);
    for x in &mut f {
        if !x.is_finite() {
            *x = 0.0;
        }
    }
    f
}

/// The built-in feature of a detection whose pixels are at hand: [`builtin_feature`] (geometry,
/// slots 0..72) plus [`crop::crop_descriptor`] of the box in `view` (slots 72..128).
/// Allocates nothing.
pub fn pixel_feature(d: &CameraDetection, view: &rcmot_onnx::FrameView<'_>) -> [f32; FEATURE_DIM] {
    let mut f = builtin_feature(d, view.width() as u32, view.height() as u32);
    crop::crop_descriptor(
        view,
        [d.u0, d.v0, d.u1, d.v1],
        &mut f[crop::OFFSET..crop::OFFSET + crop::LEN],
    );
    f
}

fn fill_builtin(out: &mut CameraDetections) {
    let (w, h) = (out.image_width, out.image_height);
    let n = out.as_slice().len();
    for d in &mut out.detections[..n] {
        d.feature = builtin_feature(d, w, h);
    }
}

// ---------------------------------------------------------------------------------------------
// CSV

/// A recording's `camera.csv`, one frame per distinct frame index (frames without rows — no
/// detections or an outage — are not emitted), paced by its timestamps or as fast as possible.
///
/// Rows are ordered by `(frame, t_ns)` (a stable sort: boxes of one frame keep their file
/// order), so an unsorted file gives the same frames as a sorted one; the offline pipeline
/// (`rcmot-offline`) reads camera.csv through this same source. Exact duplicate rows (same
/// frame, time, class, confidence and box) are dropped, and boxes beyond a frame's capacity
/// ([`shm_types::MAX_CAMERA_DETECTIONS`]) are truncated; both are warned about with counts and
/// totalled in [`CsvSource::stats`].
#[derive(Debug)]
pub struct CsvSource {
    rows: Vec<rcmot_recording::CameraRow>,
    pos: usize,
    pacing: Pacing,
    size: (u32, u32),
    period_ns: u64,
    start: Option<(u64, u64)>,
    epoch_ns: Option<u64>,
    stats: CsvStats,
}

/// What a [`CsvSource`] did to the rows of its file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CsvStats {
    /// Rows read from the file.
    pub rows: u64,
    /// Rows that were out of `(frame, t_ns)` order in the file (they were sorted into place).
    pub unsorted_rows: u64,
    /// Exact duplicate rows dropped.
    pub duplicate_rows: u64,
    /// Rows dropped because their frame already held the maximum number of detections.
    pub truncated_rows: u64,
    /// Frames that had rows truncated.
    pub truncated_frames: u64,
}

impl CsvStats {
    /// Rows read but not emitted (duplicates and truncated rows).
    pub fn rejected_rows(&self) -> u64 {
        self.duplicate_rows + self.truncated_rows
    }
}

/// Orders camera.csv rows as every reader of a recording must: by `(frame, t_ns)`, stable, then
/// drops exact duplicates within a frame. Returns (rows out of order, duplicates dropped).
pub fn order_camera_rows(rows: &mut Vec<rcmot_recording::CameraRow>) -> (u64, u64) {
    let key = |r: &rcmot_recording::CameraRow| (r.frame, r.t_ns);
    let unsorted = rows.windows(2).filter(|w| key(&w[1]) < key(&w[0])).count() as u64;
    if unsorted > 0 {
        rows.sort_by_key(key);
    }
    let bits = |r: &rcmot_recording::CameraRow| {
        (
            r.frame,
            r.t_ns,
            r.class as u8,
            [r.conf, r.u0, r.v0, r.u1, r.v1].map(f32::to_bits),
        )
    };
    let before = rows.len();
    let mut seen = std::collections::HashSet::new();
    let mut frame = None;
    rows.retain(|r| {
        if frame != Some(r.frame) {
            frame = Some(r.frame);
            seen.clear();
        }
        seen.insert(bits(r))
    });
    (unsorted, (before - rows.len()) as u64)
}

impl CsvSource {
    /// Opens the recording directory `dir` (camera.csv + meta.json for the image size/period).
    pub fn open(dir: &Path, pacing: Pacing) -> Result<Self, CameraError> {
        let rec = rcmot_recording::Recording::open(dir)?;
        let meta = rec.read_meta()?;
        Self::from_csv(
            &rec.camera_csv,
            (meta.image_width, meta.image_height),
            meta.camera_period_ns,
            pacing,
        )
    }

    /// Opens a `camera.csv` file directly.
    pub fn from_csv(
        path: &Path,
        image_size: (u32, u32),
        period_ns: u64,
        pacing: Pacing,
    ) -> Result<Self, CameraError> {
        let mut rows = rcmot_recording::read_camera_csv(path)?;
        let read = rows.len() as u64;
        let (unsorted_rows, duplicate_rows) = order_camera_rows(&mut rows);
        if unsorted_rows > 0 {
            tracing::info!(
                path = %path.display(),
                unsorted_rows,
                "camera.csv rows are not in frame order: sorted by (frame, t_ns)"
            );
        }
        if duplicate_rows > 0 {
            tracing::warn!(
                path = %path.display(),
                duplicate_rows,
                "camera.csv has exact duplicate rows: dropped"
            );
        }
        Ok(Self {
            rows,
            pos: 0,
            pacing,
            size: image_size,
            period_ns,
            start: None,
            epoch_ns: None,
            stats: CsvStats {
                rows: read,
                unsorted_rows,
                duplicate_rows,
                ..CsvStats::default()
            },
        })
    }

    /// Paces ahead on a shared clock: a frame with recording time `t_ns` is due at
    /// `epoch_ns + t_ns` (the radar's file source gets the same epoch, so both replay in sync);
    /// `next` returns at once with `due_ns` set. Only with [`Pacing::Realtime`].
    pub fn with_epoch(mut self, epoch_ns: u64) -> Self {
        self.epoch_ns = Some(epoch_ns);
        self
    }

    /// Rows read, sorted, dropped and truncated so far.
    pub fn stats(&self) -> CsvStats {
        self.stats
    }
}

impl CameraSource for CsvSource {
    fn rejected(&self) -> u64 {
        self.stats.rejected_rows()
    }

    fn next(&mut self, out: &mut CameraDetections) -> Result<Option<CameraFrameInfo>, CameraError> {
        out.clear();
        let Some(first) = self.rows.get(self.pos).copied() else {
            return Ok(None);
        };
        let mut due_ns = 0;
        if self.pacing == Pacing::Realtime {
            match self.epoch_ns {
                Some(epoch) => due_ns = epoch.saturating_add(first.t_ns),
                None => {
                    let (mono0, t0) = *self.start.get_or_insert((monotonic_ns(), first.t_ns));
                    sleep_until(mono0 + first.t_ns.saturating_sub(t0));
                }
            }
        }
        out.image_width = self.size.0;
        out.image_height = self.size.1;
        while let Some(r) = self.rows.get(self.pos) {
            if r.frame != first.frame {
                break;
            }
            out.push(CameraDetection::from_box(
                r.class,
                r.conf,
                [r.u0, r.v0, r.u1, r.v1],
            ));
            self.pos += 1;
        }
        if out.overflow > 0 {
            // Not a per-frame log in a healthy run: only a malformed file gets here.
            if self.stats.truncated_frames == 0 {
                tracing::warn!(
                    frame = first.frame,
                    dropped_rows = out.overflow,
                    capacity = shm_types::MAX_CAMERA_DETECTIONS,
                    "camera.csv frame has more boxes than a frame holds: truncated (further frames at debug)"
                );
            } else {
                tracing::debug!(
                    frame = first.frame,
                    dropped_rows = out.overflow,
                    "camera.csv frame truncated"
                );
            }
            self.stats.truncated_frames += 1;
            self.stats.truncated_rows += out.overflow as u64;
        }
        fill_builtin(out);
        let info = CameraFrameInfo {
            seq: first.frame,
            t_capture_ns: if due_ns > 0 { due_ns } else { monotonic_ns() },
            t_sensor_ns: first.t_ns,
            due_ns,
            skipped: 0,
        };
        set_header(out, &info, FrameHeader::FLAG_REPLAYED);
        Ok(Some(info))
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    fn image_size(&self) -> (u32, u32) {
        self.size
    }
}

fn set_header(out: &mut CameraDetections, info: &CameraFrameInfo, flags: u32) {
    out.frame.seq = info.seq;
    out.frame.t_capture_ns = info.t_capture_ns;
    out.frame.t_sensor_wall_ns = info.t_sensor_ns;
    out.frame.flags |= flags;
}

// ---------------------------------------------------------------------------------------------
// Sim

/// The simulator's live camera (feature `sim`): frame `i` shows scenario time `offset + i·period` and is due at
/// `epoch + offset + i·period` (monotonic ns), so radar and camera processes started separately
/// with the same epoch agree on the world. Paced, it returns each frame at once with
/// [`CameraFrameInfo::due_ns`] (stamped `t_capture_ns` = due); started late (e.g. restarted) it
/// resumes at the first frame not yet due, and a source more than a frame behind skips ahead
/// (counted in [`CameraFrameInfo::skipped`]). Outage frames are passed over (nothing returned
/// for them); a scenario whose camera never comes back ends the source.
#[cfg(feature = "sim")]
#[derive(Debug)]
pub struct SimSource {
    cam: rcmot_sim::live::LiveCamera,
    epoch_ns: u64,
    next_index: Option<u64>,
    paced: bool,
}

#[cfg(feature = "sim")]
impl SimSource {
    /// A live camera for `scenario` (preset or TOML path) with `seed`, paced from `epoch_ns`.
    pub fn new(scenario: &str, seed: u64, epoch_ns: u64) -> Result<Self, CameraError> {
        let cam =
            rcmot_sim::live::LiveCamera::new(scenario, seed).map_err(|e| CameraError::Sim {
                scenario: scenario.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            cam,
            epoch_ns,
            next_index: None,
            paced: true,
        })
    }

    /// Emits frames as fast as asked (tests, offline use), starting at frame 0.
    pub fn unpaced(mut self) -> Self {
        self.paced = false;
        self
    }

    fn due_ns(&self, i: u64) -> u64 {
        let t = self.cam.offset_ns() + (i * self.cam.period_ns()) as i64;
        (self.epoch_ns as i64 + t).max(0) as u64
    }
}

#[cfg(feature = "sim")]
impl CameraSource for SimSource {
    fn next(&mut self, out: &mut CameraDetections) -> Result<Option<CameraFrameInfo>, CameraError> {
        let period = self.cam.period_ns().max(1);
        let mut skipped = 0;
        let mut i = match self.next_index {
            Some(i) => i,
            None if self.paced => {
                let now = monotonic_ns() as i64;
                let since = now - self.epoch_ns as i64 - self.cam.offset_ns();
                if since <= 0 {
                    0
                } else {
                    (since as u64).div_ceil(period)
                }
            }
            None => 0,
        };
        if self.paced {
            // More than a frame behind: skip to the oldest frame less than a period overdue.
            let now = monotonic_ns();
            while self.due_ns(i + 1) < now {
                i += 1;
                skipped += 1;
            }
        }
        // An outage spans at most the scenario; past one full pass without a frame the camera
        // never comes back.
        let give_up = i.saturating_add(self.cam.num_frames().max(1) + 1);
        loop {
            // Unpaced (offline) use gives one pass of the scenario; a paced live source follows
            // the live generator, which loops the scenario, for as long as the pipeline runs.
            if (!self.paced && i >= self.cam.num_frames()) || i >= give_up {
                self.next_index = Some(i);
                return Ok(None);
            }
            if self.cam.frame(i, out) {
                fill_builtin(out);
                let due = self.due_ns(i);
                let info = CameraFrameInfo {
                    seq: i,
                    t_capture_ns: if self.paced { due } else { monotonic_ns() },
                    t_sensor_ns: (self.cam.offset_ns() + (i * period) as i64).max(0) as u64,
                    due_ns: if self.paced { due } else { 0 },
                    skipped,
                };
                set_header(out, &info, FrameHeader::FLAG_SIMULATED);
                self.next_index = Some(i + 1);
                return Ok(Some(info));
            }
            tracing::trace!(i, "camera outage: no frame");
            i += 1;
        }
    }

    fn period_ns(&self) -> u64 {
        self.cam.period_ns()
    }

    fn image_size(&self) -> (u32, u32) {
        self.cam.image_size()
    }
}

// ---------------------------------------------------------------------------------------------
// Images

/// `images` source settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSourceConfig {
    /// Directory of `.png` / `.jpg` / `.jpeg` frames.
    pub dir: PathBuf,
    /// Timestamp list: CSV `file,t_ns` (header line optional); default: files sorted by name at
    /// `period_ms` spacing.
    #[serde(default)]
    pub timestamps: Option<PathBuf>,
    /// Frame spacing when there is no timestamp list, ms.
    #[serde(default = "default_period_ms")]
    pub period_ms: f64,
    /// YOLO detector model (COCO-80 order unless `class_names` is given).
    pub model: PathBuf,
    /// Class names in model order; default: COCO indices.
    #[serde(default)]
    pub class_names: Option<PathBuf>,
    /// Optional image feature extractor (`[1,3,H,W]` → 128).
    #[serde(default)]
    pub feature_model: Option<PathBuf>,
    /// ONNX Runtime library.
    #[serde(default)]
    pub onnxruntime: Option<PathBuf>,
    /// Execution provider: `cpu`, `cuda` or `tensorrt` (`provider` is read as an older
    /// spelling). One the loaded ONNX Runtime lacks is an error naming it and the library.
    #[serde(default, alias = "provider")]
    pub execution_provider: ExecutionProvider,
    /// Run on the CPU (with a warning) when `execution_provider` is not available.
    #[serde(default)]
    pub execution_provider_fallback: bool,
    /// YOLO output layout.
    #[serde(default)]
    pub layout: YoloLayout,
    /// Minimum score.
    #[serde(default = "default_conf")]
    pub conf_threshold: f32,
    /// NMS IoU threshold.
    #[serde(default = "default_iou")]
    pub iou_threshold: f32,
    /// Pacing.
    #[serde(default)]
    pub pacing: Pacing,
}

fn default_period_ms() -> f64 {
    1000.0 / 30.0
}
fn default_conf() -> f32 {
    0.25
}
fn default_iou() -> f32 {
    0.45
}

/// A directory of image frames run through a YOLO model (one session, created once). Decoding an
/// image allocates (the `image` crate); the model input is a reused tensor.
#[derive(Debug)]
pub struct ImageSource {
    frames: Vec<(PathBuf, u64)>,
    pos: usize,
    yolo: YoloModel,
    feature: Option<FeatureModel>,
    classes: Option<Vec<Option<ObjectClass>>>,
    pacing: Pacing,
    period_ns: u64,
    size: (u32, u32),
    start: Option<(u64, u64)>,
}

fn is_image(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("png" | "jpg" | "jpeg")
    )
}

impl ImageSource {
    /// Lists the frames, loads ONNX Runtime and the models.
    pub fn open(cfg: &ImageSourceConfig) -> Result<Self, CameraError> {
        let io = |what, path: &Path| {
            let path = path.to_path_buf();
            move |source| CameraError::Io { what, path, source }
        };
        let period_ns = (cfg.period_ms.max(0.0) * 1e6) as u64;
        let frames = match &cfg.timestamps {
            Some(ts) => {
                let text = std::fs::read_to_string(ts).map_err(io("reading timestamps", ts))?;
                let mut v = Vec::new();
                for (i, line) in text.lines().enumerate() {
                    let l = line.trim();
                    if l.is_empty() || l.starts_with('#') || (i == 0 && l.starts_with("file")) {
                        continue;
                    }
                    let Some((f, t)) = l.split_once(',') else {
                        return Err(CameraError::Timestamps {
                            path: ts.clone(),
                            line: i + 1,
                            reason: format!("expected `file,t_ns`, got `{l}`"),
                        });
                    };
                    let t: u64 = t.trim().parse().map_err(|e| CameraError::Timestamps {
                        path: ts.clone(),
                        line: i + 1,
                        reason: format!("t_ns `{}`: {e}", t.trim()),
                    })?;
                    v.push((cfg.dir.join(f.trim()), t));
                }
                v
            }
            None => {
                let mut files: Vec<PathBuf> = std::fs::read_dir(&cfg.dir)
                    .map_err(io("listing images", &cfg.dir))?
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| is_image(p))
                    .collect();
                files.sort();
                files
                    .into_iter()
                    .enumerate()
                    .map(|(i, p)| (p, i as u64 * period_ns))
                    .collect()
            }
        };
        let names = match &cfg.class_names {
            Some(p) => Some(
                std::fs::read_to_string(p)
                    .map_err(io("reading class names", p))?
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .map(str::to_string)
                    .collect::<Vec<_>>(),
            ),
            None => None,
        };
        let rt = rcmot_onnx::init_default(cfg.onnxruntime.as_deref())?;
        let mopts =
            ModelOptions::with_provider(cfg.execution_provider, cfg.execution_provider_fallback);
        let yolo = YoloModel::load(
            &rt,
            &cfg.model,
            YoloOptions {
                model: mopts.clone(),
                layout: cfg.layout,
                num_classes: Some(names.as_ref().map_or(80, Vec::len)),
                conf_threshold: cfg.conf_threshold,
                iou_threshold: cfg.iou_threshold,
                max_detections: 100,
                default_input_size: 640,
                ..YoloOptions::default()
            },
        )?;
        let feature = match &cfg.feature_model {
            Some(p) => Some(FeatureModel::load(&rt, p, &mopts)?),
            None => None,
        };
        let classes = names.map(|n| {
            n.iter()
                .map(|s| ObjectClass::from_name(s).filter(|c| *c != ObjectClass::Unknown))
                .collect()
        });
        Ok(Self {
            frames,
            pos: 0,
            yolo,
            feature,
            classes,
            pacing: cfg.pacing,
            period_ns,
            size: (0, 0),
            start: None,
        })
    }

    /// Frames listed.
    pub fn num_frames(&self) -> usize {
        self.frames.len()
    }

    fn class_of(&self, idx: usize) -> Option<ObjectClass> {
        match &self.classes {
            Some(c) => c.get(idx).copied().flatten(),
            None => ObjectClass::from_coco_index(idx),
        }
    }
}

impl CameraSource for ImageSource {
    fn next(&mut self, out: &mut CameraDetections) -> Result<Option<CameraFrameInfo>, CameraError> {
        out.clear();
        let Some((path, t)) = self.frames.get(self.pos).cloned() else {
            return Ok(None);
        };
        self.pos += 1;
        let img = image::open(&path)
            .map_err(|e| CameraError::Image {
                path: path.clone(),
                reason: e.to_string(),
            })?
            .to_rgb8();
        let (w, h) = img.dimensions();
        self.size = (w, h);
        if self.pacing == Pacing::Realtime {
            let (mono0, t0) = *self.start.get_or_insert((monotonic_ns(), t));
            sleep_until(mono0 + t.saturating_sub(t0));
        }
        let t_capture_ns = monotonic_ns();
        self.yolo
            .set_input_rgb8(img.as_raw(), w as usize, h as usize)?;
        out.image_width = w;
        out.image_height = h;
        let n = self.yolo.infer()?.len();
        for k in 0..n {
            let Some(d) = self.yolo.last_detections().get(k).copied() else {
                break;
            };
            let Some(class) = self.class_of(d.class_index) else {
                continue;
            };
            let b = [
                d.bbox[0].clamp(0.0, w as f32),
                d.bbox[1].clamp(0.0, h as f32),
                d.bbox[2].clamp(0.0, w as f32),
                d.bbox[3].clamp(0.0, h as f32),
            ];
            let mut cd = CameraDetection::from_box(class, d.score, b);
            match self.feature.as_mut() {
                Some(fm) => {
                    fm.extract_rgb8(img.as_raw(), w as usize, h as usize, b, &mut cd.feature)?
                }
                None => {
                    cd.feature = match rcmot_onnx::FrameView::new(
                        img.as_raw(),
                        w as usize,
                        h as usize,
                        3 * w as usize,
                        shm_types::PixelFormat::Rgb8,
                    ) {
                        Ok(view) => pixel_feature(&cd, &view),
                        Err(_) => builtin_feature(&cd, w, h),
                    }
                }
            }
            out.push(cd);
        }
        let info = CameraFrameInfo {
            seq: (self.pos - 1) as u64,
            t_capture_ns,
            t_sensor_ns: t,
            due_ns: 0,
            skipped: 0,
        };
        set_header(out, &info, 0);
        Ok(Some(info))
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    fn image_size(&self) -> (u32, u32) {
        self.size
    }
}

// ---------------------------------------------------------------------------------------------
// Config

/// `[source]` of the camera process config: `kind = "csv" | "sim-boxes" | "images" | "frames"`
/// (`sim` is read as an older name of `sim-boxes`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum SourceConfig {
    /// A recording's camera.csv.
    Csv {
        /// Recording directory.
        recording: PathBuf,
        /// Pacing.
        #[serde(default)]
        pacing: Pacing,
    },
    /// Boxes from the live simulator's truth, no pixels (an error when built without feature
    /// `sim`).
    #[serde(rename = "sim-boxes", alias = "sim")]
    Sim {
        /// Preset name or scenario TOML.
        scenario: String,
        /// Seed.
        #[serde(default)]
        seed: u64,
    },
    /// Image frames through YOLO.
    Images(ImageSourceConfig),
    /// Camera frames from shared memory through YOLO (`camera_detect --source frames`; a stage,
    /// not a [`CameraSource`]).
    Frames(pixels::PixelDetectorConfig),
}

impl ImageSourceConfig {
    /// Reads an `images` source config from TOML (`rcmot_config::load`).
    pub fn load(path: &Path) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::load(path)
    }

    /// Parses an `images` source config; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::parse(text, origin)
    }
}

impl rcmot_config::Validate for ImageSourceConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        use rcmot_config::check;
        check::in_range("period_ms", self.period_ms, 0.001, 60_000.0)?;
        check::in_range("conf_threshold", f64::from(self.conf_threshold), 0.0, 1.0)?;
        check::in_range("iou_threshold", f64::from(self.iou_threshold), 0.0, 1.0)?;
        Ok(())
    }
}

impl SourceConfig {
    /// Reads a `[source]`-style config (`kind = "csv" | "sim" | "images"`) from TOML.
    pub fn load(path: &Path) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::load(path)
    }

    /// Parses a source config; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::parse(text, origin)
    }
}

impl rcmot_config::Validate for SourceConfig {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        match self {
            Self::Csv { .. } => Ok(()),
            Self::Sim { scenario, .. } => {
                if scenario.trim().is_empty() {
                    Err(rcmot_config::Invalid::new(
                        "scenario",
                        "needs a preset name or a scenario file",
                    ))
                } else {
                    Ok(())
                }
            }
            Self::Images(c) => c.validate(),
            Self::Frames(c) => c.validate(),
        }
    }
}

/// Opens the configured source (`epoch_ns`: the supervisor's sim epoch, for `sim`).
pub fn open_source(
    cfg: &SourceConfig,
    epoch_ns: u64,
) -> Result<Box<dyn CameraSource>, CameraError> {
    Ok(match cfg {
        SourceConfig::Csv { recording, pacing } => Box::new(CsvSource::open(recording, *pacing)?),
        #[cfg(feature = "sim")]
        SourceConfig::Sim { scenario, seed } => {
            Box::new(SimSource::new(scenario, *seed, epoch_ns)?)
        }
        #[cfg(not(feature = "sim"))]
        SourceConfig::Sim { scenario, .. } => {
            let _ = epoch_ns;
            return Err(CameraError::Sim {
                scenario: scenario.clone(),
                reason: "rcmot-camera-detect was built without feature `sim`".to_string(),
            });
        }
        SourceConfig::Images(c) => Box::new(ImageSource::open(c)?),
        SourceConfig::Frames(c) => {
            return Err(CameraError::Config {
                what: "source kind \"frames\"",
                reason: format!(
                    "model {} runs on live camera frames (rcmot-camera-detect --source frames), \
                     not as a detection source",
                    c.model.display()
                ),
            });
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_configs_load_through_rcmot_config() {
        let c = SourceConfig::parse("kind = \"sim\"\nscenario = \"controlled-1\"\n", "cam.toml")
            .unwrap();
        assert!(matches!(c, SourceConfig::Sim { seed: 0, .. }));
        let text = "kind = \"images\"\ndir = \"frames\"\nmodel = \"m.onnx\"\nperiod_ms = 0\n";
        let e = SourceConfig::parse(text, "cam.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "cam.toml: period_ms: must be in [0.001, 60000], got 0"
        );
        let e = ImageSourceConfig::parse(
            "dir = \"d\"\nmodel = \"m\"\nconf_threshold = 7\n",
            "img.toml",
        )
        .unwrap_err();
        assert_eq!(e.field(), Some("conf_threshold"), "{e}");
        let e = ImageSourceConfig::parse("dir = \"d\"\nmodel = \"m\"\nmodle = 1\n", "img.toml")
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("img.toml:3:1: unknown field `modle`"),
            "{e}"
        );
    }

    #[test]
    fn csv_source_drops_duplicates_and_counts_truncated_rows() {
        let dir = std::env::temp_dir().join(format!("rcmot-csvsource-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("camera.csv");
        let mut text = String::from("frame,t_ns,class,conf,u0,v0,u1,v1\n");
        // One duplicated row, and 70 boxes in frame 2 (rows out of frame order are refused by
        // the reader with their line: see `an_unsorted_csv_is_refused_with_its_line`).
        text.push_str("0,0,person,0.8,1,1,2,2\n");
        text.push_str("0,0,car,0.7,3,3,4,4\n");
        text.push_str("1,33,car,0.9,10,10,20,20\n");
        text.push_str("1,33,car,0.9,10,10,20,20\n");
        for k in 0..70 {
            text.push_str(&format!("2,66,person,0.5,{k},0,{},5\n", k + 1));
        }
        std::fs::write(&path, text).unwrap();
        let mut src = CsvSource::from_csv(&path, (640, 480), 33, Pacing::AsFastAsPossible).unwrap();
        let mut out = Box::new(CameraDetections::EMPTY);
        let mut frames = Vec::new();
        while let Some(info) = src.next(&mut out).unwrap() {
            frames.push((info.seq, out.count));
        }
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            frames,
            [(0, 2), (1, 1), (2, shm_types::MAX_CAMERA_DETECTIONS as u32)]
        );
        let st = src.stats();
        assert_eq!(st.rows, 74);
        assert_eq!(st.duplicate_rows, 1);
        assert_eq!(
            st.truncated_rows,
            70 - shm_types::MAX_CAMERA_DETECTIONS as u64
        );
        assert_eq!(st.truncated_frames, 1);
        assert_eq!(st.unsorted_rows, 0);
    }

    #[test]
    fn an_unsorted_csv_is_refused_with_its_line() {
        let dir = std::env::temp_dir().join(format!("rcmot-csvunsorted-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("camera.csv");
        let text =
            "frame,t_ns,class,conf,u0,v0,u1,v1\n1,33,car,0.9,10,10,20,20\n0,0,person,0.8,1,1,2,2\n";
        std::fs::write(&path, text).unwrap();
        let e = CsvSource::from_csv(&path, (640, 480), 33, Pacing::AsFastAsPossible).unwrap_err();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(e.to_string().contains("3"), "names the line: {e}");
    }

    #[test]
    fn builtin_feature_encodes_class_and_geometry() {
        let d = CameraDetection::from_box(ObjectClass::Person, 0.8, [600.0, 300.0, 680.0, 500.0]);
        let f = builtin_feature(&d, 1280, 720);
        assert_eq!(f[1], 1.0);
        assert_eq!(f[0] + f[2] + f[3] + f[4] + f[5] + f[6], 0.0);
        assert!((f[7] - 0.8).abs() < 1e-6);
        assert!((f[17] - 500.0 / 720.0).abs() < 1e-6);
        assert!(f[16] < 0.0, "a person is taller than wide");
        let far = CameraDetection::from_box(ObjectClass::Person, 0.8, [600.0, 300.0, 620.0, 350.0]);
        assert!(builtin_feature(&far, 1280, 720)[20] > f[20]);
        assert!(f.iter().all(|x| x.is_finite()));
    }

    #[cfg(feature = "sim")]
    #[test]
    fn sim_source_is_paced_ahead_on_the_shared_epoch_and_skips_when_behind() {
        let mut out = Box::new(CameraDetections::EMPTY);
        let epoch = monotonic_ns() + 2_000_000_000;
        let mut src = SimSource::new("controlled-1", 1, epoch).unwrap();
        let period = src.period_ns();
        let f = src.next(&mut out).unwrap().unwrap();
        assert!(monotonic_ns() < f.due_ns, "returned ahead of the due time");
        let due = (epoch as i64 + src.cam.offset_ns() + (f.seq * period) as i64) as u64;
        assert_eq!((f.due_ns, f.t_capture_ns), (due, due));
        assert_eq!(out.frame.t_capture_ns, due);
        assert!(out.frame.flags & FrameHeader::FLAG_SIMULATED != 0);
        assert_eq!(f.skipped, 0);
        let g = src.next(&mut out).unwrap().unwrap();
        assert!(g.seq > f.seq && g.due_ns > f.due_ns);
        // 100 frames behind: skip ahead to the current frame and say how many were skipped.
        let mut late = SimSource::new("controlled-1", 1, monotonic_ns() - 100 * period).unwrap();
        late.next_index = Some(0);
        let h = late.next(&mut out).unwrap().unwrap();
        assert!(h.skipped >= 98 && h.seq >= 98, "{h:?}");
        // Offline: one pass from frame 0, not paced.
        let mut offline = SimSource::new("controlled-1", 1, 0).unwrap().unpaced();
        let o = offline.next(&mut out).unwrap().unwrap();
        assert_eq!(o.due_ns, 0);
    }

    #[test]
    fn sim_boxes_is_the_source_name_and_sim_an_alias_and_frames_loads_a_detector() {
        for kind in ["sim-boxes", "sim"] {
            let c = SourceConfig::parse(
                &format!("kind = \"{kind}\"\nscenario = \"controlled-1\"\n"),
                "cam.toml",
            )
            .unwrap();
            assert!(matches!(c, SourceConfig::Sim { .. }), "{kind}");
        }
        let c = SourceConfig::parse(
            "kind = \"frames\"\nmodel = \"m.onnx\"\nexecution_provider = \"tensorrt\"\n\
             execution_provider_fallback = true\nlayout = \"end2end\"\nresize = \"nearest\"\n",
            "cam.toml",
        )
        .unwrap();
        let SourceConfig::Frames(f) = c else {
            panic!("{c:?}")
        };
        assert_eq!(f.execution_provider, ExecutionProvider::Tensorrt);
        assert!(f.execution_provider_fallback);
        assert_eq!(f.layout, YoloLayout::EndToEnd);
        assert_eq!(f.resize, rcmot_onnx::Resize::Nearest);
        assert_eq!(f.max_detections, shm_types::MAX_CAMERA_DETECTIONS);
        let e = SourceConfig::parse(
            "kind = \"frames\"\nmodel = \"m.onnx\"\nexecution_provider = \"npu\"\n",
            "cam.toml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("npu"), "{e}");
        let e = SourceConfig::parse(
            "kind = \"frames\"\nmodel = \"m.onnx\"\nconf_threshold = 2\n",
            "cam.toml",
        )
        .unwrap_err();
        assert_eq!(e.field(), Some("conf_threshold"), "{e}");
        assert!(open_source(&SourceConfig::Frames(f), 0).is_err());
    }

    #[test]
    fn source_config_parses() {
        let c: SourceConfig =
            toml::from_str("kind = \"sim\"\nscenario = \"controlled-1\"\nseed = 3\n").unwrap();
        assert!(matches!(c, SourceConfig::Sim { seed: 3, .. }));
        let c: SourceConfig =
            toml::from_str("kind = \"csv\"\nrecording = \"r\"\npacing = \"as-fast-as-possible\"\n")
                .unwrap();
        assert!(matches!(
            c,
            SourceConfig::Csv {
                pacing: Pacing::AsFastAsPossible,
                ..
            }
        ));
    }
}
