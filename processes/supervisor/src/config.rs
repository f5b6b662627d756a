//! Pipeline TOML: what the supervisor launches and how.
//!
//! ```
//! let text = r#"
//! [run]
//! duration_s = 5
//! [[process]]
//! name = "fft"
//! binary = "rcmot-radar-fft"
//! args = ["--namespace", "{namespace}"]
//! restart = "on-failure"
//! "#;
//! let cfg = rcmot_supervisor::config::PipelineConfig::parse(text, "inline.toml").unwrap();
//! assert_eq!(cfg.process[0].name, "fft");
//! assert_eq!(cfg.run.duration_s, 5.0);
//! ```
//!
//! Strings in `args`, `env` values and `[run] output_dir` may contain placeholders that the
//! supervisor fills in at launch: see [`PLACEHOLDERS`].

use serde::{Deserialize, Serialize};
use shm_types::{ServiceSizing, service_names};
use std::collections::BTreeMap;
use std::path::Path;

/// Placeholders accepted in `args`, `env` values and `output_dir`, with their meaning.
pub const PLACEHOLDERS: [(&str, &str); 9] = [
    (
        "namespace",
        "the run's iceoryx2 namespace ([run] namespace or --namespace)",
    ),
    (
        "sim_epoch_ns",
        "shared CLOCK_MONOTONIC start time of the simulated scenario",
    ),
    ("sim_seed", "[run] sim_seed"),
    (
        "scenario",
        "[run] scenario (preset name or scenario TOML path)",
    ),
    (
        "radar_cfg",
        "[run] radar_cfg, resolved against the pipeline file's directory",
    ),
    (
        "recording",
        "[run] recording, resolved against the pipeline file's directory",
    ),
    ("output_dir", "the run's output directory"),
    ("config_dir", "directory of the pipeline file"),
    (
        "camera_max_frame_bytes",
        "[camera] max_width × max_height × 3: the camera_frames slice length every opener uses",
    ),
];

/// A pipeline file: `[run]`, `[[process]]`, optional `[services.<name>]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    /// Run-wide settings.
    #[serde(default)]
    pub run: RunConfig,
    /// The processes, started in this order and stopped in reverse order.
    #[serde(default)]
    pub process: Vec<ProcessConfig>,
    /// Service sizing overrides keyed by service name (see `shm_types::service_names`).
    #[serde(default)]
    pub services: BTreeMap<String, SizingOverride>,
    /// Camera frames: the largest frame the `camera_frames` service carries.
    #[serde(default)]
    pub camera: CameraConfig,
    /// `[record]`: an MCAP recording of the run (`rcmot-recorder`, see [`RecordConfig`]).
    /// Parsing turns an enabled section into the first `[[process]]` (started first, stopped
    /// last), so it is not serialised again.
    #[serde(default, skip_serializing)]
    pub record: RecordConfig,
}

/// `[camera]`: the largest camera frame of the pipeline. Its bytes (`max_width × max_height ×
/// 3`, RGB8, the widest pixel format) are the `camera_frames` slice length, handed to every
/// process that opens the service as `{camera_max_frame_bytes}` and counted in the /dev/shm
/// budget; a source refuses (counts) a larger frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Widest frame (px).
    pub max_width: u32,
    /// Tallest frame (px).
    pub max_height: u32,
}

/// Largest accepted `[camera]` side (px): 8K.
pub const MAX_CAMERA_SIDE_PX: u32 = 8192;

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            max_width: 1280,
            max_height: 720,
        }
    }
}

impl CameraConfig {
    /// Bytes of the largest frame (`max_width × max_height × 3`).
    pub fn max_frame_bytes(&self) -> u64 {
        u64::from(self.max_width) * u64::from(self.max_height) * 3
    }
}

/// `[record]`: what `rcmot-recorder` records (see `docs/record.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Record this run.
    pub enabled: bool,
    /// The MCAP file (placeholders allowed, e.g. `{output_dir}/recording.mcap`).
    pub path: String,
    /// Services to record (`adc`, `camera_frames`, `radar_detections`, `camera_detections`,
    /// `calibration`, `tracks/fusion`, `tracks/radar`, `tracks/camera`, `telemetry`,
    /// `ra_power`, `rad`); empty = all but `rad`.
    pub channels: Vec<String>,
    /// Samples in flight between the recorder's receive loop and its writer thread; beyond
    /// that samples are dropped and counted (the pipeline is never slowed down).
    pub queue_frames: usize,
    /// Camera frames as JPEG (Foxglove `CompressedImage`) instead of raw bytes.
    pub compress_images: bool,
    /// JPEG quality, 1..=100.
    pub jpeg_quality: u8,
    /// Also write the Foxglove views (images, RA heatmap, scene updates).
    pub foxglove: bool,
    /// Camera intrinsics `[fx, fy, cx, cy]` (px): with them the recorder writes
    /// `foxglove.FrameTransform` (the camera pose in the radar frame implied by each
    /// calibration); without, no camera pose is recorded.
    pub camera_intrinsics: Option<[f64; 4]>,
    /// CPU core of the recorder (none = any).
    pub core: Option<usize>,
    /// The recorder executable.
    pub binary: String,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            path: "{output_dir}/recording.mcap".into(),
            channels: Vec::new(),
            queue_frames: 16,
            compress_images: false,
            jpeg_quality: 80,
            foxglove: true,
            camera_intrinsics: None,
            core: None,
            binary: "rcmot-recorder".into(),
        }
    }
}

/// The services whose subscribers get the largest queue in a lockstep run (see
/// [`PipelineConfig::parse`]).
pub const LOCKSTEP_OBSERVED: [&str; 6] = [
    service_names::RADAR_DETECTIONS,
    service_names::CAMERA_DETECTIONS,
    service_names::CALIBRATION,
    service_names::TRACKS_FUSION,
    service_names::TRACKS_RADAR,
    service_names::TRACKS_CAMERA,
];

/// Name of the process an enabled `[record]` section adds.
pub const RECORDER_PROCESS: &str = "recorder";

impl RecordConfig {
    fn validate(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, m: String| Err((format!("record.{f}"), m));
        if self.path.trim().is_empty() {
            return bad("path", "must not be empty".into());
        }
        check_placeholders(&self.path, false).or_else(|m| bad("path", m))?;
        for (i, c) in self.channels.iter().enumerate() {
            if !service_names::ALL.contains(&c.as_str()) {
                return bad(
                    &format!("channels[{i}]"),
                    format!(
                        "unknown service {c:?}; known: {}",
                        service_names::ALL.join(", ")
                    ),
                );
            }
        }
        if !(1..=4096).contains(&self.queue_frames) {
            return bad(
                "queue_frames",
                format!("must be 1..=4096, got {}", self.queue_frames),
            );
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return bad(
                "jpeg_quality",
                format!("must be 1..=100, got {}", self.jpeg_quality),
            );
        }
        if self.binary.trim().is_empty() {
            return bad("binary", "must not be empty".into());
        }
        if let Some(k) = self.camera_intrinsics
            && let Some(i) = k.iter().position(|v| !v.is_finite() || *v <= 0.0)
        {
            return bad(
                &format!("camera_intrinsics[{i}]"),
                format!("must be a finite positive number of pixels, got {}", k[i]),
            );
        }
        Ok(())
    }

    /// The `[[process]]` that runs the recorder. `recording` is `[run] recording`: a recording
    /// directory's `meta.json` and `gt.csv` are stored as attachments too, so the file alone
    /// replays in lockstep (frame clock) and evaluates (`rcmot eval --gt rec.mcap`).
    pub fn process(&self, recording: &str) -> ProcessConfig {
        let mut args: Vec<String> = [
            "--namespace",
            "{namespace}",
            "--output",
            &self.path,
            "--queue-frames",
            &self.queue_frames.to_string(),
            "--jpeg-quality",
            &self.jpeg_quality.to_string(),
            "--attach",
            "radar.cfg={radar_cfg}",
            "--meta",
            "scenario={scenario}",
            "--meta",
            "sim_seed={sim_seed}",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if !recording.is_empty() && !rcmot_mcap::is_mcap(Path::new(recording)) {
            for f in ["meta.json", "gt.csv"] {
                args.push("--attach".into());
                args.push(format!("{f}={{recording}}/{f}"));
            }
        }
        if let Some([fx, fy, cx, cy]) = self.camera_intrinsics {
            args.push("--camera-intrinsics".into());
            args.push(format!("{fx},{fy},{cx},{cy}"));
        }
        if !self.channels.is_empty() {
            args.push("--channels".into());
            args.push(self.channels.join(","));
        }
        if self.compress_images {
            args.push("--compress-images".into());
        }
        if !self.foxglove {
            args.push("--no-foxglove".into());
        }
        ProcessConfig {
            name: RECORDER_PROCESS.into(),
            binary: self.binary.clone(),
            args,
            env: BTreeMap::new(),
            core: self.core,
            realtime_priority: None,
            restart: RestartPolicy::Never,
            max_restarts: default_max_restarts(),
            restart_delay_ms: default_restart_delay_ms(),
            restart_window_s: default_restart_window_s(),
            enabled: true,
            stall_timeout_ms: None,
            on_stall: Some(StallPolicy::Report),
            upstream: Vec::new(),
        }
    }
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// How long to run, seconds; 0 = until Ctrl-C.
    pub duration_s: f64,
    /// Where the run report goes (placeholders allowed; `{timestamp}` too).
    pub output_dir: String,
    /// iceoryx2 namespace of the run's services (`rcmot/<namespace>/...`).
    pub namespace: String,
    /// SCHED_FIFO for every child plus mlockall; falls back to normal scheduling with a warning.
    pub realtime: bool,
    /// SCHED_FIFO priority used when `realtime` is on (1..=99).
    pub realtime_priority: i32,
    /// Seed of the simulated sources.
    pub sim_seed: u64,
    /// Simulated scenario: preset name or scenario TOML path.
    pub scenario: String,
    /// Radar profile (.cfg), relative to the pipeline file.
    pub radar_cfg: String,
    /// Recording directory for file sources, relative to the pipeline file ("" = none).
    pub recording: String,
    /// Delay between the supervisor start and the scenario epoch, so every source is up at t = 0.
    pub sim_start_delay_ms: u64,
    /// Time children get to exit after SIGTERM before SIGKILL.
    pub shutdown_grace_ms: u64,
    /// Status line refresh period.
    pub status_period_ms: u64,
    /// Interval of the latency interval log (`latency.hlog`).
    pub hlog_interval_ms: u64,
    /// Default stall timeout of every process (see [`ProcessConfig::stall_timeout_ms`]); 0 = off.
    pub stall_timeout_ms: u64,
    /// Default stall policy of every process.
    pub on_stall: StallPolicy,
    /// Let the run's group read and write its files (/dev/shm, run directory: 0660 / 0770
    /// instead of 0600 / 0700).
    pub group_access: bool,
    /// Lockstep on a recording (env `RCMOT_LOCKSTEP=1` for every child): each source publishes
    /// its next frame only after the last stages consumed the previous one, in sensor-time
    /// order, so nothing is dropped or reordered (see `rcmot_ipc::runtime::lockstep`).
    pub lockstep: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            duration_s: 20.0,
            output_dir: "runs/{timestamp}".into(),
            namespace: service_names::DEFAULT_NAMESPACE.into(),
            realtime: false,
            realtime_priority: 40,
            sim_seed: 1,
            scenario: "campus-street".into(),
            radar_cfg: "radar/awr1843_rad256.cfg".into(),
            recording: String::new(),
            sim_start_delay_ms: 1500,
            shutdown_grace_ms: 3000,
            status_period_ms: 1000,
            hlog_interval_ms: 1000,
            stall_timeout_ms: 3000,
            on_stall: StallPolicy::Restart,
            group_access: false,
            lockstep: false,
        }
    }
}

/// What the supervisor does with a stalled process (no telemetry, or no progress while its
/// upstream produced frames, for longer than the stall timeout).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StallPolicy {
    /// Log it, count it, SIGKILL the process; its restart policy then applies.
    #[default]
    Restart,
    /// Log it and count it only.
    Report,
}

/// Largest accepted duration in milliseconds (one day): keeps every `Instant + Duration` and
/// `ms × 10⁶` of the supervisor far from overflow.
pub const MAX_DURATION_MS: u64 = 86_400_000;
/// Largest accepted run duration / restart window in seconds (one year).
pub const MAX_DURATION_S: f64 = 31_536_000.0;

/// Restart policy of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Never restart.
    Never,
    /// Restart when the process exits with a non-zero status or is killed by a signal.
    #[default]
    OnFailure,
}

/// `[[process]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessConfig {
    /// Unique name, used in status lines, logs and the report.
    pub name: String,
    /// Executable: a bare name is looked up next to the running `rcmot`, then in `PATH`; a path
    /// (containing `/`) is used as is, relative to the current directory.
    pub binary: String,
    /// Command line arguments (placeholders allowed).
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment variables (placeholders allowed in values).
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// CPU core to pin the process to (none = any core).
    #[serde(default)]
    pub core: Option<usize>,
    /// SCHED_FIFO priority of this process in real-time mode (1..=99; default
    /// `[run] realtime_priority`). Give downstream stages higher priorities than upstream ones
    /// so a frame already in the pipeline finishes before the next one starts on a shared core.
    #[serde(default)]
    pub realtime_priority: Option<i32>,
    /// Restart policy.
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restarts allowed within `restart_window_s` before the supervisor gives up.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Delay before a restart.
    #[serde(default = "default_restart_delay_ms")]
    pub restart_delay_ms: u64,
    /// Window over which restarts are counted.
    #[serde(default = "default_restart_window_s")]
    pub restart_window_s: f64,
    /// Start this process (false keeps it in the file but skips it).
    #[serde(default = "default_true")]
    pub enabled: bool,
    /// Stall timeout of this process in ms (default `[run] stall_timeout_ms`; 0 = off): it is
    /// stalled when it sends no telemetry (its heartbeat) for this long, or when its counters do
    /// not advance for this long while a process of `upstream` produced frames.
    #[serde(default)]
    pub stall_timeout_ms: Option<u64>,
    /// Stall policy of this process (default `[run] on_stall`).
    #[serde(default)]
    pub on_stall: Option<StallPolicy>,
    /// Names of the processes whose output this one consumes (for the progress rule of the
    /// stall check; empty = heartbeat rule only).
    #[serde(default)]
    pub upstream: Vec<String>,
}

impl ProcessConfig {
    /// The effective stall timeout (`None` = off).
    pub fn stall_timeout(&self, run: &RunConfig) -> Option<std::time::Duration> {
        let ms = self.stall_timeout_ms.unwrap_or(run.stall_timeout_ms);
        (ms > 0).then(|| std::time::Duration::from_millis(ms))
    }

    /// The effective stall policy.
    pub fn stall_policy(&self, run: &RunConfig) -> StallPolicy {
        self.on_stall.unwrap_or(run.on_stall)
    }
}

fn default_max_restarts() -> u32 {
    5
}
fn default_restart_delay_ms() -> u64 {
    200
}
fn default_restart_window_s() -> f64 {
    60.0
}
fn default_true() -> bool {
    true
}

/// `[services.<name>]`: any subset of the sizing fields of [`ServiceSizing`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SizingOverride {
    /// See [`ServiceSizing::max_publishers`].
    pub max_publishers: Option<usize>,
    /// See [`ServiceSizing::max_subscribers`].
    pub max_subscribers: Option<usize>,
    /// See [`ServiceSizing::subscriber_max_buffer_size`].
    pub subscriber_max_buffer_size: Option<usize>,
    /// See [`ServiceSizing::subscriber_max_borrowed_samples`].
    pub subscriber_max_borrowed_samples: Option<usize>,
    /// See [`ServiceSizing::history_size`].
    pub history_size: Option<usize>,
    /// See [`ServiceSizing::max_loaned_samples`].
    pub max_loaned_samples: Option<usize>,
    /// See [`ServiceSizing::max_nodes`].
    pub max_nodes: Option<usize>,
}

impl SizingOverride {
    /// `base` with the fields set here replaced.
    pub fn apply(&self, base: ServiceSizing) -> ServiceSizing {
        ServiceSizing {
            max_publishers: self.max_publishers.unwrap_or(base.max_publishers),
            max_subscribers: self.max_subscribers.unwrap_or(base.max_subscribers),
            subscriber_max_buffer_size: self
                .subscriber_max_buffer_size
                .unwrap_or(base.subscriber_max_buffer_size),
            subscriber_max_borrowed_samples: self
                .subscriber_max_borrowed_samples
                .unwrap_or(base.subscriber_max_borrowed_samples),
            history_size: self.history_size.unwrap_or(base.history_size),
            max_loaned_samples: self.max_loaned_samples.unwrap_or(base.max_loaned_samples),
            max_nodes: self.max_nodes.unwrap_or(base.max_nodes),
        }
    }

    /// `name=value` pairs of the fields that are set, for the `RCMOT_SERVICE_SIZING` variable.
    fn pairs(&self) -> Vec<(&'static str, usize)> {
        [
            ("max_publishers", self.max_publishers),
            ("max_subscribers", self.max_subscribers),
            (
                "subscriber_max_buffer_size",
                self.subscriber_max_buffer_size,
            ),
            (
                "subscriber_max_borrowed_samples",
                self.subscriber_max_borrowed_samples,
            ),
            ("history_size", self.history_size),
            ("max_loaned_samples", self.max_loaned_samples),
            ("max_nodes", self.max_nodes),
        ]
        .into_iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .collect()
    }
}

/// Error of [`PipelineConfig::load`] / [`PipelineConfig::parse`]: the one config error of
/// rcmot (file, line and column, or the dotted field).
pub use rcmot_config::{ConfigError, line_col};

impl PipelineConfig {
    /// Reads, parses and validates a pipeline file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates pipeline TOML; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let mut cfg: Self = rcmot_config::parse_unvalidated(text, origin)?;
        cfg.validate(origin)?;
        if cfg.run.lockstep {
            // Lockstep runs as fast as its stages: detections, calibrations and track lists
            // come in bursts that the observers outside the lockstep (the supervisor's tracks
            // log, drained every 20 ms; a recorder; the viewer) would lose from an 8-sample
            // queue on a loaded machine — a recording of a lockstep run that misses a
            // detection list no longer replays to the run's tracks. The largest queue every
            // subscriber may ask for, unless the file sets one.
            for name in LOCKSTEP_OBSERVED {
                let o = cfg.services.entry(name.to_string()).or_default();
                o.subscriber_max_buffer_size
                    .get_or_insert(rcmot_ipc::sizing::MAX_SIZING_VALUE);
            }
        }
        if cfg.record.enabled {
            cfg.record
                .validate()
                .map_err(|(field, message)| ConfigError::Invalid {
                    path: origin.to_string(),
                    field,
                    message,
                })?;
            if cfg.process.iter().any(|p| p.name == RECORDER_PROCESS) {
                return Err(ConfigError::Invalid {
                    path: origin.to_string(),
                    field: "record.enabled".into(),
                    message: format!(
                        "a [[process]] is already named {RECORDER_PROCESS:?}: remove it or the [record] section"
                    ),
                });
            }
            // First: subscribed before any data flows, stopped after every producer.
            cfg.process
                .insert(0, cfg.record.process(&cfg.run.recording));
        }
        Ok(cfg)
    }

    /// Semantic checks (names, ranges, placeholders, service names).
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |field: String, message: String| ConfigError::Invalid {
            path: origin.to_string(),
            field,
            message,
        };
        let r = &self.run;
        if !(r.duration_s.is_finite() && (0.0..=MAX_DURATION_S).contains(&r.duration_s)) {
            return Err(bad(
                "run.duration_s".into(),
                format!(
                    "must be 0..={MAX_DURATION_S} s (0 = until Ctrl-C), got {}",
                    r.duration_s
                ),
            ));
        }
        if r.namespace.is_empty()
            || !r
                .namespace
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(bad(
                "run.namespace".into(),
                format!("must be non-empty [A-Za-z0-9_-], got {:?}", r.namespace),
            ));
        }
        if r.realtime && !(1..=99).contains(&r.realtime_priority) {
            return Err(bad(
                "run.realtime_priority".into(),
                format!("must be 1..=99, got {}", r.realtime_priority),
            ));
        }
        for (key, v) in [
            ("run.shutdown_grace_ms", r.shutdown_grace_ms),
            ("run.status_period_ms", r.status_period_ms),
            ("run.hlog_interval_ms", r.hlog_interval_ms),
        ] {
            if v == 0 {
                return Err(bad(key.into(), "must be > 0".into()));
            }
        }
        for (key, v) in [
            ("run.shutdown_grace_ms", r.shutdown_grace_ms),
            ("run.status_period_ms", r.status_period_ms),
            ("run.hlog_interval_ms", r.hlog_interval_ms),
            ("run.sim_start_delay_ms", r.sim_start_delay_ms),
            ("run.stall_timeout_ms", r.stall_timeout_ms),
        ] {
            check_ms(v).map_err(|m| bad(key.into(), m))?;
        }
        check_placeholders(&r.output_dir, true).map_err(|m| bad("run.output_dir".into(), m))?;
        if self.process.is_empty() {
            return Err(bad(
                "process".into(),
                "no [[process]] entries: nothing to run".into(),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (i, p) in self.process.iter().enumerate() {
            let at = |k: &str| format!("process[{i}].{k}");
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(bad(
                    at("name"),
                    format!("must be non-empty [A-Za-z0-9_-], got {:?}", p.name),
                ));
            }
            if !seen.insert(p.name.as_str()) {
                return Err(bad(
                    at("name"),
                    format!("duplicate process name {:?}", p.name),
                ));
            }
            if p.binary.trim().is_empty() {
                return Err(bad(at("binary"), "must not be empty".into()));
            }
            if let Some(prio) = p.realtime_priority
                && !(1..=99).contains(&prio)
            {
                return Err(bad(
                    at("realtime_priority"),
                    format!("must be 1..=99, got {prio}"),
                ));
            }
            for (j, a) in p.args.iter().enumerate() {
                check_placeholders(a, false)
                    .map_err(|m| bad(format!("process[{i}].args[{j}]"), m))?;
            }
            for (k, v) in &p.env {
                if k.is_empty() || k.contains('=') {
                    return Err(bad(at("env"), format!("invalid variable name {k:?}")));
                }
                check_placeholders(v, false)
                    .map_err(|m| bad(format!("process[{i}].env.{k}"), m))?;
            }
            if p.restart == RestartPolicy::OnFailure
                && !(p.restart_window_s.is_finite()
                    && p.restart_window_s > 0.0
                    && p.restart_window_s <= MAX_DURATION_S)
            {
                return Err(bad(
                    at("restart_window_s"),
                    format!(
                        "must be > 0 and ≤ {MAX_DURATION_S} s, got {}",
                        p.restart_window_s
                    ),
                ));
            }
            check_ms(p.restart_delay_ms).map_err(|m| bad(at("restart_delay_ms"), m))?;
            if let Some(ms) = p.stall_timeout_ms {
                check_ms(ms).map_err(|m| bad(at("stall_timeout_ms"), m))?;
            }
        }
        let names: std::collections::BTreeSet<&str> =
            self.process.iter().map(|p| p.name.as_str()).collect();
        for (i, p) in self.process.iter().enumerate() {
            for (j, u) in p.upstream.iter().enumerate() {
                if !names.contains(u.as_str()) || *u == p.name {
                    return Err(bad(
                        format!("process[{i}].upstream[{j}]"),
                        format!("{u:?} is not the name of another [[process]]"),
                    ));
                }
            }
        }
        for (field, v) in [
            ("camera.max_width", self.camera.max_width),
            ("camera.max_height", self.camera.max_height),
        ] {
            if !(1..=MAX_CAMERA_SIDE_PX).contains(&v) {
                return Err(bad(
                    field.into(),
                    format!("must be 1..={MAX_CAMERA_SIDE_PX} px, got {v}"),
                ));
            }
        }
        for (name, o) in &self.services {
            if !service_names::ALL.contains(&name.as_str()) {
                return Err(bad(
                    format!("services.{name}"),
                    format!(
                        "unknown service {name:?}; known: {}",
                        service_names::ALL.join(", ")
                    ),
                ));
            }
            for (field, value) in o.pairs() {
                rcmot_ipc::sizing::check_field(field, value)
                    .map_err(|m| bad(format!("services.{name}.{field}"), m))?;
            }
            let s = o.apply(ServiceSizing::for_service(name));
            rcmot_ipc::sizing::check_service_with(&s, self.sample_bytes(name))
                .map_err(|m| bad(format!("services.{name}"), m))?;
        }
        if !self.services.contains_key(service_names::CAMERA_FRAMES) {
            let n = service_names::CAMERA_FRAMES;
            rcmot_ipc::sizing::check_service_with(&self.sizing(n), self.sample_bytes(n))
                .map_err(|m| bad("camera".into(), m))?;
        }
        let total: u64 = service_names::ALL
            .iter()
            .map(|n| {
                rcmot_ipc::sizing::service_shm_bytes_with(&self.sizing(n), self.sample_bytes(n))
            })
            .fold(0u64, u64::saturating_add);
        if total > rcmot_ipc::sizing::PIPELINE_SHM_CEILING_BYTES {
            return Err(bad(
                "services".into(),
                format!(
                    "the services would preallocate {} MiB of /dev/shm, more than the ceiling of {} MiB",
                    total >> 20,
                    rcmot_ipc::sizing::PIPELINE_SHM_CEILING_BYTES >> 20
                ),
            ));
        }
        Ok(())
    }

    /// Bytes of one sample of service `name` in this pipeline: `[camera]`'s largest frame for
    /// `camera_frames`, the nominal size ([`rcmot_ipc::sizing::nominal_sample_bytes`]) otherwise.
    pub fn sample_bytes(&self, name: &str) -> u64 {
        if name == service_names::CAMERA_FRAMES {
            self.camera.max_frame_bytes()
        } else {
            rcmot_ipc::sizing::nominal_sample_bytes(name)
        }
    }

    /// The sizing of service `name` with this pipeline's overrides.
    pub fn sizing(&self, name: &str) -> ServiceSizing {
        let base = ServiceSizing::for_service(name);
        self.services.get(name).map_or(base, |o| o.apply(base))
    }

    /// The `[services.*]` overrides as `rcmot_ipc` applies them: the supervisor opens its own
    /// services with these and hands [`PipelineConfig::sizing_env`] to every child, so every
    /// node of the run agrees on each service's sizing.
    pub fn sizing_overrides(&self) -> rcmot_ipc::SizingOverrides {
        let mut o = rcmot_ipc::SizingOverrides::none();
        for (name, patch) in &self.services {
            for (field, value) in patch.pairs() {
                o.set(name, field, value);
            }
        }
        o
    }

    /// Value of the `RCMOT_SERVICE_SIZING` variable given to every child
    /// (`rad:subscriber_max_buffer_size=1,max_loaned_samples=1;adc:...`), empty when no overrides.
    pub fn sizing_env(&self) -> String {
        self.sizing_overrides().to_env()
    }

    /// The enabled processes.
    pub fn enabled(&self) -> impl Iterator<Item = &ProcessConfig> {
        self.process.iter().filter(|p| p.enabled)
    }
}

/// A duration field in ms must lie within [`MAX_DURATION_MS`].
fn check_ms(v: u64) -> Result<(), String> {
    if v > MAX_DURATION_MS {
        Err(format!(
            "{v} ms is more than the largest accepted value, {MAX_DURATION_MS} ms (one day)"
        ))
    } else {
        Ok(())
    }
}

/// Checks that every `{name}` in `s` is a known placeholder (`{timestamp}` only if `allow_ts`).
fn check_placeholders(s: &str, allow_ts: bool) -> Result<(), String> {
    let mut rest = s;
    while let Some(open) = rest.find('{') {
        let after = rest.get(open + 1..).unwrap_or("");
        let Some(close) = after.find('}') else {
            return Err(format!("unclosed '{{' in {s:?}"));
        };
        let name = after.get(..close).unwrap_or("");
        let known =
            PLACEHOLDERS.iter().any(|(n, _)| *n == name) || (allow_ts && name == "timestamp");
        if !known {
            let list: Vec<&str> = PLACEHOLDERS.iter().map(|(n, _)| *n).collect();
            return Err(format!(
                "unknown placeholder {{{name}}} in {s:?}; known: {}{}",
                list.join(", "),
                if allow_ts { ", timestamp" } else { "" }
            ));
        }
        rest = after.get(close + 1..).unwrap_or("");
    }
    Ok(())
}

/// Replaces every `{name}` in `s` whose name is a key of `values`.
pub fn substitute(s: &str, values: &BTreeMap<&str, String>) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(open) = rest.find('{') {
        out.push_str(rest.get(..open).unwrap_or(""));
        let after = rest.get(open + 1..).unwrap_or("");
        match after.find('}') {
            Some(close) => {
                let name = after.get(..close).unwrap_or("");
                match values.get(name) {
                    Some(v) => out.push_str(v),
                    None => {
                        out.push('{');
                        out.push_str(name);
                        out.push('}');
                    }
                }
                rest = after.get(close + 1..).unwrap_or("");
            }
            None => {
                out.push_str(rest.get(open..).unwrap_or(""));
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "[[process]]\nname = \"a\"\nbinary = \"true\"\n";

    #[test]
    fn minimal_file_gets_defaults() {
        let c = PipelineConfig::parse(MIN, "t.toml").unwrap();
        assert_eq!(c.run, RunConfig::default());
        assert_eq!(c.process[0].restart, RestartPolicy::OnFailure);
        assert_eq!(c.process[0].max_restarts, 5);
        assert!(c.process[0].enabled);
    }

    #[test]
    fn camera_frame_size_is_checked_and_counted() {
        let c = PipelineConfig::parse(MIN, "t.toml").unwrap();
        assert_eq!(
            c.camera.max_frame_bytes(),
            shm_types::DEFAULT_MAX_FRAME_BYTES as u64
        );
        let text = format!("[camera]\nmax_width = 1920\nmax_height = 1080\n{MIN}");
        let c = PipelineConfig::parse(&text, "t.toml").unwrap();
        assert_eq!(
            c.sample_bytes(service_names::CAMERA_FRAMES),
            1920 * 1080 * 3
        );
        assert_eq!(
            c.sample_bytes(service_names::ADC),
            rcmot_ipc::sizing::nominal_sample_bytes(service_names::ADC)
        );
        let msg = PipelineConfig::parse(&format!("[camera]\nmax_width = 0\n{MIN}"), "t.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("camera.max_width"), "{msg}");
        // 8K RGB frames (192 MiB, 7 samples) are more /dev/shm than one service may take.
        let big = format!("[camera]\nmax_width = 8192\nmax_height = 8192\n{MIN}");
        let msg = PipelineConfig::parse(&big, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("ceiling"), "{msg}");
        let msg = PipelineConfig::parse(&format!("[camera]\nmax_pixels = 3\n{MIN}"), "t.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("max_pixels"), "{msg}");
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = format!("[run]\nduration_s = 3\ndurations = 4\n{MIN}");
        let e = PipelineConfig::parse(&text, "bad.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("durations"), "{msg}");
        assert!(msg.starts_with("bad.toml:3:"), "{msg}");
        let text = format!("{MIN}restart = \"sometimes\"\n");
        let msg = PipelineConfig::parse(&text, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("sometimes") && msg.starts_with("bad.toml:4:"),
            "{msg}"
        );
        let text = format!("{MIN}cores = 1\n");
        let msg = PipelineConfig::parse(&text, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("cores"), "{msg}");
    }

    #[test]
    fn semantic_errors_name_the_field() {
        let dup = format!("{MIN}{MIN}");
        let msg = PipelineConfig::parse(&dup, "d.toml")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("process[1].name") && msg.contains("duplicate"),
            "{msg}"
        );
        let neg = format!("[run]\nduration_s = -1\n{MIN}");
        let msg = PipelineConfig::parse(&neg, "n.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("run.duration_s"), "{msg}");
        let ph = format!("{MIN}args = [\"--x\", \"{{nope}}\"]\n");
        let msg = PipelineConfig::parse(&ph, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("process[0].args[1]") && msg.contains("nope"),
            "{msg}"
        );
        let prio = format!("{MIN}realtime_priority = 100\n");
        let msg = PipelineConfig::parse(&prio, "r.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("process[0].realtime_priority"), "{msg}");
        let ok = format!("{MIN}realtime_priority = 45\n");
        let c = PipelineConfig::parse(&ok, "r.toml").unwrap();
        assert_eq!(c.process[0].realtime_priority, Some(45));
        let svc = format!("{MIN}[services.radd]\nhistory_size = 1\n");
        let msg = PipelineConfig::parse(&svc, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("services.radd"), "{msg}");
        let msg = PipelineConfig::parse("[run]\n", "e.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("no [[process]]"), "{msg}");
    }

    #[test]
    fn durations_sizes_and_stall_settings_are_bounded() {
        for (text, field) in [
            (
                format!("[run]\nsim_start_delay_ms = 18446744073709551615\n{MIN}"),
                "run.sim_start_delay_ms",
            ),
            (
                format!("[run]\nduration_s = 1e300\n{MIN}"),
                "run.duration_s",
            ),
            (
                format!("[run]\nstall_timeout_ms = 86400001\n{MIN}"),
                "run.stall_timeout_ms",
            ),
            (
                format!("{MIN}restart_delay_ms = 99999999999\n"),
                "process[0].restart_delay_ms",
            ),
            (
                format!("{MIN}restart_window_s = 1e20\n"),
                "process[0].restart_window_s",
            ),
            (
                format!("{MIN}stall_timeout_ms = 86400001\n"),
                "process[0].stall_timeout_ms",
            ),
            (
                format!("{MIN}upstream = [\"nope\"]\n"),
                "process[0].upstream[0]",
            ),
            (
                format!("{MIN}[services.rad]\nsubscriber_max_buffer_size = 100000\n"),
                "services.rad.subscriber_max_buffer_size",
            ),
            (
                format!("{MIN}[services.rad]\nsubscriber_max_buffer_size = 40\n"),
                "services.rad",
            ),
            (
                format!("{MIN}[services.telemetry]\nmax_nodes = 100000\n"),
                "services.telemetry.max_nodes",
            ),
        ] {
            let msg = PipelineConfig::parse(&text, "b.toml")
                .unwrap_err()
                .to_string();
            assert!(msg.contains(field), "{field}: {msg}");
        }
        let ok = format!(
            "[run]\nstall_timeout_ms = 0\non_stall = \"report\"\n{MIN}stall_timeout_ms = 500\n\
             on_stall = \"restart\"\n"
        );
        let c = PipelineConfig::parse(&ok, "s.toml").unwrap();
        let p = &c.process[0];
        assert_eq!(
            p.stall_timeout(&c.run),
            Some(std::time::Duration::from_millis(500))
        );
        assert_eq!(p.stall_policy(&c.run), StallPolicy::Restart);
        let c = PipelineConfig::parse(MIN, "d.toml").unwrap();
        assert_eq!(
            c.process[0].stall_timeout(&c.run),
            Some(std::time::Duration::from_millis(3000))
        );
        assert_eq!(c.process[0].stall_policy(&c.run), StallPolicy::Restart);
    }

    #[test]
    fn sizing_overrides_apply_and_export() {
        let text = format!("{MIN}[services.rad]\nsubscriber_max_buffer_size = 2\n");
        let c = PipelineConfig::parse(&text, "s.toml").unwrap();
        assert_eq!(c.sizing("rad").subscriber_max_buffer_size, 2);
        assert_eq!(
            c.sizing("rad").max_loaned_samples,
            ServiceSizing::RAD.max_loaned_samples
        );
        assert_eq!(c.sizing("adc"), ServiceSizing::ADC);
        assert_eq!(c.sizing_env(), "rad:subscriber_max_buffer_size=2");
    }

    #[test]
    fn children_read_back_the_pipeline_sizing() {
        // What a child parses from RCMOT_SERVICE_SIZING equals the supervisor's view, for every
        // field and service.
        let text = format!(
            "{MIN}[services.rad]\nsubscriber_max_buffer_size = 2\nmax_loaned_samples = 2\n\
             [services.\"tracks/fusion\"]\nmax_subscribers = 6\nhistory_size = 3\n\
             [services.telemetry]\nmax_publishers = 20\nmax_nodes = 30\n\
             subscriber_max_borrowed_samples = 3\n"
        );
        let c = PipelineConfig::parse(&text, "s.toml").unwrap();
        let child = rcmot_ipc::SizingOverrides::parse(&c.sizing_env()).unwrap();
        assert_eq!(child, c.sizing_overrides());
        for name in service_names::ALL {
            assert_eq!(
                child.apply(name, ServiceSizing::for_service(name)),
                c.sizing(name),
                "{name}"
            );
        }
        assert_eq!(c.sizing("tracks/fusion").max_subscribers, 6);
        assert_eq!(c.sizing("telemetry").max_nodes, 30);
    }

    #[test]
    fn record_section_adds_the_recorder_first() {
        let text = format!(
            "{MIN}[record]\nenabled = true\nchannels = [\"tracks/fusion\", \"adc\"]\ncompress_images = true\n"
        );
        let c = PipelineConfig::parse(&text, "r.toml").unwrap();
        let p = &c.process[0];
        assert_eq!(p.name, RECORDER_PROCESS);
        assert_eq!(p.binary, "rcmot-recorder");
        let args = p.args.join(" ");
        assert!(
            args.contains("--output {output_dir}/recording.mcap"),
            "{args}"
        );
        assert!(args.contains("--channels tracks/fusion,adc"), "{args}");
        assert!(args.contains("--compress-images"), "{args}");
        assert!(!args.contains("meta.json"), "no recording: {args}");
        // On a recording directory its meta.json and ground truth go into the file.
        let text = format!(
            "[run]\nrecording = \"rec\"\n{MIN}[record]\nenabled = true\n\
             camera_intrinsics = [545, 545, 315, 250]\n"
        );
        let c = PipelineConfig::parse(&text, "r.toml").unwrap();
        let args = c.process[0].args.join(" ");
        assert!(
            args.contains("--attach meta.json={recording}/meta.json")
                && args.contains("--attach gt.csv={recording}/gt.csv")
                && args.contains("--camera-intrinsics 545,545,315,250"),
            "{args}"
        );
        // Off (the default): nothing added.
        let c = PipelineConfig::parse(MIN, "r.toml").unwrap();
        assert!(c.process.iter().all(|p| p.name != RECORDER_PROCESS));
        for (extra, field) in [
            ("channels = [\"nope\"]", "record.channels[0]"),
            ("queue_frames = 0", "record.queue_frames"),
            ("jpeg_quality = 101", "record.jpeg_quality"),
            ("path = \"{bogus}/r.mcap\"", "record.path"),
            (
                "camera_intrinsics = [545, 0, 315, 250]",
                "record.camera_intrinsics[1]",
            ),
        ] {
            let text = format!("{MIN}[record]\nenabled = true\n{extra}\n");
            let e = PipelineConfig::parse(&text, "r.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{extra}: {e}");
        }
        let e = PipelineConfig::parse(&format!("{MIN}[record]\nenable = true\n"), "r.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("enable"), "{e}");
    }

    #[test]
    fn placeholders_substitute() {
        let mut v = BTreeMap::new();
        v.insert("namespace", "t1".to_string());
        assert_eq!(substitute("a/{namespace}/b{x}", &v), "a/t1/b{x}");
        assert_eq!(substitute("{namespace", &v), "{namespace");
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("ab", 0), (1, 1));
    }
}
