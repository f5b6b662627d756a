//! The supervised run: start the children, watch them, collect telemetry and fused tracks, stop
//! them, clean up, write the report.
//!
//! ```no_run
//! use rcmot_supervisor::config::PipelineConfig;
//! use rcmot_supervisor::runtime::{RunOptions, StatusMode, run};
//! let path = std::path::Path::new("configs/demo.toml");
//! let cfg = PipelineConfig::load(path).unwrap();
//! let outcome = run(&cfg, &RunOptions::new(path, StatusMode::Auto)).unwrap();
//! println!("report in {}", outcome.output_dir.display());
//! ```

use crate::child::{self, Child, ChildState, Launch, PollEvent, SpawnError};
use crate::config::{PipelineConfig, ProcessConfig, RestartPolicy, StallPolicy, substitute};
use crate::locate::{LocateError, find_binary};
use crate::notify::SdNotify;
use crate::report::{
    self, Accounting, Intervals, LatencyTable, Percentiles, ProcessSummary, ReportError,
    RunSummary, files,
};
use hdrhistogram::Histogram;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use rcmot_ipc::{IpcNode, TelemetryReport, TelemetrySubscriber, ValueSubscriber};
use rcmot_recording::{FrameClock, TrackListFrames};
use shm_types::{ObjectClass, Tracks, monotonic_ns, service_names, wall_ns};
use std::collections::{BTreeMap, BTreeSet};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// How the live status is shown on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusMode {
    /// Redraw in place on a terminal, plain blocks otherwise.
    Auto,
    /// Plain blocks of lines.
    Plain,
    /// Nothing (report only).
    Off,
}

/// Options of [`run`] beyond the pipeline file.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The pipeline file (its directory resolves relative paths; it is copied into the report).
    pub pipeline_path: PathBuf,
    /// Directories searched for binaries before the default ones.
    pub bin_dirs: Vec<PathBuf>,
    /// Live status display.
    pub status: StatusMode,
    /// Output directory (overrides `[run] output_dir`).
    pub output_dir: Option<PathBuf>,
    /// Stop early once this many fused track lists were received (0 = no limit; tests, benches).
    pub stop_after_tracks: u64,
    /// Print the report on stderr at the end.
    pub print_report: bool,
}

impl RunOptions {
    /// Defaults for `pipeline_path`.
    pub fn new(pipeline_path: &Path, status: StatusMode) -> Self {
        Self {
            pipeline_path: pipeline_path.to_path_buf(),
            bin_dirs: Vec::new(),
            status,
            output_dir: None,
            stop_after_tracks: 0,
            print_report: true,
        }
    }
}

/// Error of [`run`].
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A binary of the pipeline was not found (nothing was started).
    #[error("process {process:?}: {source}")]
    Binary {
        /// Pipeline process name.
        process: String,
        /// Lookup error naming the binary.
        source: LocateError,
    },
    /// The output directory could not be created.
    #[error("cannot create output directory {path}: {source}")]
    OutputDir {
        /// The directory.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Live processes already use the namespace.
    #[error(
        "namespace {namespace:?} is in use by running process(es) {who}; stop them or choose another \
         namespace (--namespace)"
    )]
    NamespaceInUse {
        /// Namespace.
        namespace: String,
        /// `executable (pid)` list.
        who: String,
    },
    /// iceoryx2 set-up of the supervisor failed.
    #[error("supervisor iceoryx2 set-up: {0}")]
    Ipc(String),
    /// A child could not be started at launch.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// Writing the report failed.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// What [`run`] returns.
#[derive(Debug)]
pub struct RunOutcome {
    /// Where the report was written.
    pub output_dir: PathBuf,
    /// The summary (also in `run.json`).
    pub summary: RunSummary,
    /// Whole-run latency per tag (also in `latency.hlog`).
    pub latency: LatencyTable,
}

/// Per-process bookkeeping next to the [`Child`].
#[derive(Debug, Default)]
struct Slot {
    name: String,
    binary: String,
    log: Option<PathBuf>,
    base: Accounting,
    current: Accounting,
    current_pid: u32,
    telemetry_samples: u64,
    peak_rss_kib: u64,
    /// CPU seconds of earlier instances (restarts) and of the current one (pid `cpu_pid`), as
    /// last sampled.
    cpu_base_s: f64,
    cpu_current_s: f64,
    cpu_pid: u32,
    /// Histograms since the last status line, by histogram name.
    recent: BTreeMap<String, Histogram<u64>>,
    processed_at_last_status: u64,
    fps: f64,
}

impl Slot {
    fn total(&self) -> Accounting {
        self.base.plus(self.current)
    }

    fn absorb(&mut self, r: &TelemetryReport) {
        if r.pid != self.current_pid {
            self.base = self.total();
            self.current = Accounting::default();
            self.current_pid = r.pid;
        }
        let c = &r.counters;
        self.current = Accounting {
            received: c.received,
            processed: c.processed,
            dropped_overflow: c.dropped_overflow,
            dropped_late: c.dropped_late,
            errors: c.errors,
            produced: c.produced,
            incomplete: c.incomplete,
            missing_bytes: c.missing_bytes,
            rejected: c.rejected,
        };
        self.telemetry_samples += 1;
        for (name, h) in &r.histograms {
            let e = self
                .recent
                .entry(name.clone())
                .or_insert_with(LatencyTable::new_histogram);
            let _ = e.add(h);
        }
    }
}

/// The run's fixed values that fill the placeholders.
fn placeholder_values(
    cfg: &PipelineConfig,
    config_dir: &Path,
    output_dir: &Path,
    epoch_ns: u64,
) -> BTreeMap<&'static str, String> {
    let resolve = |p: &str| -> String {
        if p.is_empty() {
            String::new()
        } else {
            let path = Path::new(p);
            if path.is_absolute() {
                p.to_owned()
            } else {
                config_dir.join(path).display().to_string()
            }
        }
    };
    // A scenario that names a file is resolved like the other paths; a preset name stays as is.
    let scenario = if cfg.run.scenario.ends_with(".toml") {
        resolve(&cfg.run.scenario)
    } else {
        cfg.run.scenario.clone()
    };
    let mut v = BTreeMap::new();
    v.insert("namespace", cfg.run.namespace.clone());
    v.insert("sim_epoch_ns", epoch_ns.to_string());
    v.insert("sim_seed", cfg.run.sim_seed.to_string());
    v.insert("scenario", scenario);
    v.insert("radar_cfg", resolve(&cfg.run.radar_cfg));
    v.insert("recording", resolve(&cfg.run.recording));
    v.insert("output_dir", output_dir.display().to_string());
    v.insert("config_dir", config_dir.display().to_string());
    v.insert(
        "camera_max_frame_bytes",
        cfg.camera.max_frame_bytes().to_string(),
    );
    v
}

/// UTC `YYYYmmdd-HHMMSS` of a wall-clock time in ns.
pub fn timestamp_utc(wall_ns: u64) -> String {
    let secs = wall_ns / 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// Files of namespace `ns` in `/dev/shm` with (allocated bytes, size bytes).
pub fn shm_files(ns: &str) -> Vec<(String, u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    let prefix = rcmot_ipc::file_prefix(ns);
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    rd.filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with(&prefix) {
                return None;
            }
            let m = e.metadata().ok()?;
            Some((name, m.blocks() * 512, m.size()))
        })
        .collect()
}

/// Removes the resources of every dead iceoryx2 node of namespace `ns` (see
/// [`rcmot_ipc::stale`]); returns how many.
pub fn cleanup_dead_nodes(ns: &str) -> usize {
    let Ok(config) = rcmot_ipc::iceoryx_config(ns) else {
        return 0;
    };
    rcmot_ipc::cleanup_dead_nodes(&config).cleaned as usize
}

/// When no node of namespace `ns` is alive or dead any more, removes iceoryx2's per-domain
/// global management segment (`<prefix>…node.<version>.global_mgmt`), which iceoryx2 keeps on
/// purpose; with it gone nothing of the run is left in /dev/shm. Also removes the service
/// configs a process killed while creating a service left unfinalised (nobody is creating one
/// now). Returns whether the segment was removed.
pub fn remove_namespace_segment(ns: &str) -> bool {
    let Ok(config) = rcmot_ipc::iceoryx_config(ns) else {
        return false;
    };
    let mut any = false;
    let listed = Node::<ipc::Service>::list(&config, |_| {
        any = true;
        CallbackProgression::Stop
    });
    // A listing that failed (e.g. interrupted) says nothing: keep everything.
    if any || listed.is_err() {
        return false;
    }
    rcmot_ipc::remove_stale_service_configs(&config, None);
    // SAFETY: the node list of the namespace is empty, so no process of this namespace uses the
    // segment; namespaces are private to one run (`rcmot run` refuses a namespace in use).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .unwrap_or(false)
}

/// `executable (pid)` of every live node of namespace `ns` except this process.
fn live_nodes(ns: &str) -> Vec<String> {
    let Ok(config) = rcmot_ipc::iceoryx_config(ns) else {
        return Vec::new();
    };
    let me = std::process::id();
    let mut out = Vec::new();
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(d) = view.details()
        {
            let pid = d.process_id().value() as u32;
            if pid != me {
                out.push(format!("{} (pid {pid})", d.executable()));
            }
        }
        CallbackProgression::Continue
    });
    out
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// How long a freshly started process may take to send its first telemetry sample on top of
/// its stall timeout (binaries load models, prefault shared memory, wait for the machine).
pub const STARTUP_ALLOWANCE: Duration = Duration::from_secs(10);

/// The supervisor's own iceoryx2 endpoints, dropped together (subscribers before the node)
/// before the namespace is cleaned up.
struct Endpoints {
    telemetry: TelemetrySubscriber,
    tracks: ValueSubscriber<Tracks>,
    node: IpcNode,
}

/// `tracks_fusion.csv` and what the run saw of the fused tracks.
struct TrackLog {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    frames: u64,
    rows: u64,
    ids: BTreeSet<u64>,
    last: Option<Tracks>,
    /// The `frame` column: on a recording in lockstep by `meta.json`'s frame clock, exactly
    /// as `rcmot replay` writes it; otherwise the `seq` of the frame that drove each list.
    frames_of: TrackListFrames,
}

impl TrackLog {
    /// Writes one list's rows under `frame`.
    fn write(&mut self, frame: u64, t: &Tracks) {
        for tr in t.as_slice() {
            self.ids.insert(tr.id);
            self.rows += 1;
            let _ = writeln!(
                self.out,
                "{},{},{},{},{:.4},{:.4},{:.4},{:.4}",
                frame,
                t.t_update_ns,
                tr.id,
                ObjectClass::from_u8(tr.class).name(),
                tr.x_m,
                tr.y_m,
                tr.vx_mps,
                tr.vy_mps
            );
        }
    }

    /// One received list.
    fn push(&mut self, t: &Tracks) {
        self.frames += 1;
        self.last = Some(*t);
        if let Some((f, l)) = self.frames_of.push(t) {
            self.write(f, &l);
        }
    }

    /// Writes the held list (end of the run).
    fn finish(&mut self) {
        if let Some((f, t)) = self.frames_of.finish() {
            self.write(f, &t);
        }
    }
}

/// `meta.json`'s frame clock of the recording a lockstep run replays (see [`TrackLog`]).
fn lockstep_frame_clock(cfg: &PipelineConfig, config_dir: &Path) -> Option<FrameClock> {
    if !cfg.run.lockstep || cfg.run.recording.is_empty() {
        return None;
    }
    let rec = config_dir.join(&cfg.run.recording);
    // An MCAP recording (`rcmot play --lockstep` in the pipeline) carries the directory's
    // meta.json as an attachment (`[record]` on a recording directory, `rcmot export-mcap`).
    let meta = if rcmot_mcap::is_mcap(&rec) {
        match rcmot_mcap::read::read_attachment(&rec, "meta.json") {
            Ok(Some(bytes)) => rcmot_recording::parse_meta(&String::from_utf8_lossy(&bytes), &rec)
                .map_err(|e| e.to_string()),
            Ok(None) => Err(format!("{}: no meta.json attachment", rec.display())),
            Err(e) => Err(e.to_string()),
        }
    } else {
        rcmot_recording::read_meta(&rec.join("meta.json")).map_err(|e| e.to_string())
    };
    match meta {
        Ok(m) => Some(FrameClock::of(&m)),
        Err(e) => {
            tracing::warn!(error = %e, "lockstep: no recording clock; the tracks CSV frame column is the step's seq");
            None
        }
    }
}

/// Stall detection of one child: telemetry is its heartbeat; its counters are its progress.
#[derive(Debug)]
struct StallWatch {
    timeout: Option<Duration>,
    policy: StallPolicy,
    /// Indices (into the children) of the processes it consumes from.
    upstream: Vec<usize>,
    started_at: Instant,
    last_heartbeat: Option<Instant>,
    last_progress: Instant,
    progress: u64,
    upstream_at_progress: u64,
    stalled: bool,
    stalls: u32,
}

impl StallWatch {
    fn new(p: &ProcessConfig, run: &crate::config::RunConfig, upstream: Vec<usize>) -> Self {
        let now = Instant::now();
        Self {
            timeout: p.stall_timeout(run),
            policy: p.stall_policy(run),
            upstream,
            started_at: now,
            last_heartbeat: None,
            last_progress: now,
            progress: 0,
            upstream_at_progress: 0,
            stalled: false,
            stalls: 0,
        }
    }

    /// A new instance of the process started: it gets the startup allowance again.
    fn restarted(&mut self, now: Instant, upstream_produced: u64) {
        self.started_at = now;
        self.last_heartbeat = None;
        self.last_progress = now;
        self.upstream_at_progress = upstream_produced;
        self.stalled = false;
    }

    /// Why the process counts as stalled at `now` (`None` = it does not).
    fn check(&mut self, now: Instant, progress: u64, upstream_produced: u64) -> Option<String> {
        let timeout = self.timeout?;
        if progress != self.progress {
            self.progress = progress;
            self.last_progress = now;
            self.upstream_at_progress = upstream_produced;
        }
        let heartbeat = match self.last_heartbeat {
            Some(t) => now.saturating_duration_since(t) > timeout,
            None => now.saturating_duration_since(self.started_at) > timeout + STARTUP_ALLOWANCE,
        };
        if heartbeat {
            return Some(format!(
                "no telemetry (heartbeat) for more than {} ms",
                timeout.as_millis()
            ));
        }
        let waiting = upstream_produced.saturating_sub(self.upstream_at_progress);
        if self.last_heartbeat.is_some()
            && !self.upstream.is_empty()
            && waiting > 0
            && now.saturating_duration_since(self.last_progress) > timeout
        {
            return Some(format!(
                "no progress for more than {} ms while its upstream produced {waiting} frame(s)",
                timeout.as_millis()
            ));
        }
        None
    }
}

/// One supervised run, in named phases: [`Supervisor::launch`] (check, prepare, start every
/// child), [`Supervisor::tick`] (one pass of watching: reap and restart, telemetry, tracks,
/// stalls, status, watchdog), [`Supervisor::shutdown`] (SIGTERM, grace, SIGKILL, iceoryx2
/// clean-up) and [`Supervisor::report`]. Dropping it at any point (an early return, a panic)
/// kills and reaps every child still alive and removes the namespace's files from /dev/shm.
pub struct Supervisor<'a> {
    cfg: &'a PipelineConfig,
    opts: &'a RunOptions,
    ns: String,
    output_dir: PathBuf,
    ipc: Option<Endpoints>,
    tracks: TrackLog,
    children: Vec<Child>,
    slots: Vec<Slot>,
    watches: Vec<StallWatch>,
    warnings: Vec<String>,
    start_wall: u64,
    run_start: Instant,
    epoch_ns: u64,
    deadline: Option<Instant>,
    intervals: Intervals,
    pending: BTreeMap<String, Histogram<u64>>,
    interval_start: Instant,
    last_status: Instant,
    shm_peak: (u64, u64),
    telemetry_errors: u64,
    display: Display,
    notify: SdNotify,
    ended_at: Option<Instant>,
    leftovers: Vec<String>,
    cleaned_up: bool,
}

impl std::fmt::Debug for Supervisor<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor")
            .field("namespace", &self.ns)
            .field("output_dir", &self.output_dir)
            .field("children", &self.children)
            .finish_non_exhaustive()
    }
}

/// The directory of the pipeline file, absolute.
fn config_dir_of(pipeline: &Path) -> PathBuf {
    let dir = pipeline
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    std::path::absolute(&dir).unwrap_or(dir)
}

/// Sets the process umask so that everything the supervisor and its children create (run
/// directory, logs, tracks, calibration) is private to the user (0700 / 0600), or to the
/// user's group with `group_access`.
fn restrict_umask(group_access: bool) {
    let mask = if group_access { 0o007 } else { 0o077 };
    // SAFETY: umask has no preconditions; it only changes this process's file creation mask.
    unsafe {
        libc::umask(mask);
    }
}

/// Runs the pipeline until its duration passes, SIGINT/SIGTERM arrives, or every process ended.
pub fn run(cfg: &PipelineConfig, opts: &RunOptions) -> Result<RunOutcome, RunError> {
    let mut sup = Supervisor::launch(cfg, opts)?;
    let end_reason = loop {
        if let Some(reason) = sup.tick(Instant::now()) {
            break reason;
        }
        std::thread::sleep(TICK);
    };
    sup.shutdown(&end_reason);
    sup.report(end_reason)
}

/// Period of [`Supervisor::tick`] in [`run`].
pub const TICK: Duration = Duration::from_millis(20);

impl<'a> Supervisor<'a> {
    /// Checks every binary, creates the (private) output directory, makes sure the namespace
    /// is free (removing what a dead run left), opens the supervisor's node and starts every
    /// child; tells systemd READY=1 when `NOTIFY_SOCKET` is set.
    pub fn launch(cfg: &'a PipelineConfig, opts: &'a RunOptions) -> Result<Self, RunError> {
        let ns = cfg.run.namespace.clone();
        let config_dir = config_dir_of(&opts.pipeline_path);
        restrict_umask(cfg.run.group_access);
        rcmot_ipc::set_group_access(cfg.run.group_access);

        // Every binary must exist before anything starts.
        let mut programs = Vec::new();
        for p in cfg.enabled() {
            let path =
                find_binary(&p.binary, &opts.bin_dirs).map_err(|source| RunError::Binary {
                    process: p.name.clone(),
                    source,
                })?;
            programs.push((p, path));
        }

        let start_wall = wall_ns();
        let output_dir = match &opts.output_dir {
            Some(d) => d.clone(),
            None => {
                let mut v = placeholder_values(cfg, &config_dir, Path::new(""), 0);
                v.insert("timestamp", timestamp_utc(start_wall));
                PathBuf::from(substitute(&cfg.run.output_dir, &v))
            }
        };
        let logs_dir = output_dir.join(files::LOGS);
        {
            use std::os::unix::fs::DirBuilderExt;
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(if cfg.run.group_access { 0o770 } else { 0o700 })
                .create(&logs_dir)
                .map_err(|source| RunError::OutputDir {
                    path: logs_dir.clone(),
                    source,
                })?;
        }
        let output_dir = std::path::absolute(&output_dir).unwrap_or(output_dir);

        Self::claim_namespace(&ns)?;

        let mut warnings = Vec::new();
        if cfg.run.realtime
            && let Some(w) = child::lock_memory()
        {
            tracing::warn!("{w}");
            warnings.push(w);
        }
        let ipc = Self::open_endpoints(cfg, &ns)?;
        let tracks_path = output_dir.join(files::TRACKS);
        let tracks_file = std::fs::File::create(&tracks_path).map_err(io_err(&tracks_path))?;
        let mut out = std::io::BufWriter::new(tracks_file);
        writeln!(out, "frame,t_ns,id,class,x,y,vx,vy").map_err(io_err(&tracks_path))?;

        let run_start = Instant::now();
        let delay = Duration::from_millis(cfg.run.sim_start_delay_ms);
        let epoch_ns =
            monotonic_ns().saturating_add(cfg.run.sim_start_delay_ms.saturating_mul(1_000_000));
        let deadline = (cfg.run.duration_s > 0.0).then(|| {
            let run_for = Duration::try_from_secs_f64(cfg.run.duration_s).unwrap_or(Duration::MAX);
            run_start
                .checked_add(delay.saturating_add(run_for))
                .unwrap_or(run_start + Duration::from_secs(u64::from(u32::MAX)))
        });
        let names: Vec<&str> = programs.iter().map(|(p, _)| p.name.as_str()).collect();
        let watches = programs
            .iter()
            .map(|(p, _)| {
                let up = p
                    .upstream
                    .iter()
                    .filter_map(|u| names.iter().position(|n| n == u))
                    .collect();
                StallWatch::new(p, &cfg.run, up)
            })
            .collect();
        let mut sup = Self {
            cfg,
            opts,
            ns,
            output_dir,
            ipc: Some(ipc),
            tracks: TrackLog {
                path: tracks_path,
                out,
                frames: 0,
                rows: 0,
                ids: BTreeSet::new(),
                last: None,
                frames_of: TrackListFrames::new(lockstep_frame_clock(cfg, &config_dir)),
            },
            children: Vec::new(),
            slots: Vec::new(),
            watches,
            warnings,
            start_wall,
            run_start,
            epoch_ns,
            deadline,
            intervals: Intervals::new(),
            pending: BTreeMap::new(),
            interval_start: run_start,
            last_status: run_start,
            shm_peak: (0, 0),
            telemetry_errors: 0,
            display: Display::new(opts.status),
            notify: SdNotify::from_env(),
            ended_at: None,
            leftovers: Vec::new(),
            cleaned_up: false,
        };
        sup.start_children(&config_dir, &logs_dir, &programs)?;
        sup.notify.ready();
        Ok(sup)
    }

    /// The namespace must be free: dead nodes of an earlier run (a supervisor killed with
    /// SIGKILL, whose children then stopped) are removed, live ones refuse the run.
    fn claim_namespace(ns: &str) -> Result<(), RunError> {
        let cleaned = cleanup_dead_nodes(ns);
        if cleaned > 0 {
            tracing::info!(
                "removed {cleaned} dead iceoryx2 node(s) of namespace {ns:?} from an earlier run"
            );
        }
        let live = live_nodes(ns);
        if !live.is_empty() {
            return Err(RunError::NamespaceInUse {
                namespace: ns.to_owned(),
                who: live.join(", "),
            });
        }
        // The node counter an earlier run left (and anyone may hold open) goes too.
        if remove_namespace_segment(ns) {
            tracing::info!("removed the node counter segment an earlier run of {ns:?} left");
        }
        Ok(())
    }

    /// The supervisor's own node: telemetry in, fused tracks in, opened with the pipeline's
    /// sizing like every child (which gets it as `RCMOT_SERVICE_SIZING`).
    fn open_endpoints(cfg: &PipelineConfig, ns: &str) -> Result<Endpoints, RunError> {
        // iceoryx2 warnings (e.g. "no config file") only at IOX2_LOG_LEVEL.
        set_log_level_from_env_or(LogLevel::Error);
        let node = IpcNode::with_sizing("supervisor", ns, cfg.sizing_overrides())
            .map_err(|e| RunError::Ipc(e.to_string()))?;
        let telemetry =
            TelemetrySubscriber::open(&node).map_err(|e| RunError::Ipc(e.to_string()))?;
        let tracks = ValueSubscriber::<Tracks>::open(
            &node,
            service_names::TRACKS_FUSION,
            &cfg.sizing(service_names::TRACKS_FUSION),
        )
        .map_err(|e| RunError::Ipc(e.to_string()))?;
        Ok(Endpoints {
            telemetry,
            tracks,
            node,
        })
    }

    /// The [`Launch`] of one process: placeholders filled, the run's environment, pinning.
    fn launch_of(
        &mut self,
        p: &ProcessConfig,
        program: &Path,
        values: &BTreeMap<&'static str, String>,
        log: PathBuf,
    ) -> Launch {
        let cfg = self.cfg;
        let mut env: Vec<(String, String)> = vec![
            ("RCMOT_NAMESPACE".into(), self.ns.clone()),
            ("RCMOT_SIM_EPOCH_NS".into(), self.epoch_ns.to_string()),
            ("RCMOT_PROCESS_NAME".into(), p.name.clone()),
            (
                "RCMOT_OUTPUT_DIR".into(),
                self.output_dir.display().to_string(),
            ),
        ];
        // Always set (possibly empty / "0"), so a value in the supervisor's own environment
        // never leaks into a run whose pipeline says otherwise.
        env.push((rcmot_ipc::SERVICE_SIZING_ENV.into(), cfg.sizing_env()));
        env.push((
            rcmot_ipc::MLOCKALL_ENV.into(),
            if cfg.run.realtime { "1" } else { "0" }.into(),
        ));
        env.push((
            rcmot_ipc::GROUP_ACCESS_ENV.into(),
            if cfg.run.group_access { "1" } else { "0" }.into(),
        ));
        env.push((
            rcmot_ipc::runtime::LOCKSTEP_ENV.into(),
            if cfg.run.lockstep { "1" } else { "0" }.into(),
        ));
        env.extend(
            p.env
                .iter()
                .map(|(k, v)| (k.clone(), substitute(v, values))),
        );
        let cores = child::available_cores();
        let mut core = p.core;
        if let Some(c) = core
            && c >= cores
        {
            let w = format!(
                "{}: core {c} does not exist (this machine has {cores}); not pinned",
                p.name
            );
            tracing::warn!("{w}");
            self.warnings.push(w);
            core = None;
        }
        Launch {
            name: p.name.clone(),
            program: program.to_path_buf(),
            args: p.args.iter().map(|a| substitute(a, values)).collect(),
            env,
            core,
            realtime_priority: cfg
                .run
                .realtime
                .then_some(p.realtime_priority.unwrap_or(cfg.run.realtime_priority)),
            restart: p.restart,
            max_restarts: if p.restart == RestartPolicy::Never {
                0
            } else {
                p.max_restarts
            },
            restart_delay: Duration::from_millis(p.restart_delay_ms),
            restart_window: Duration::try_from_secs_f64(p.restart_window_s.max(0.001))
                .unwrap_or(Duration::MAX),
            log_path: Some(log),
        }
    }

    /// Starts every child with the shared scenario epoch; on a failure stops those already
    /// started (SIGTERM, grace, SIGKILL) and returns the error.
    fn start_children(
        &mut self,
        config_dir: &Path,
        logs_dir: &Path,
        programs: &[(&ProcessConfig, PathBuf)],
    ) -> Result<(), RunError> {
        let values = placeholder_values(self.cfg, config_dir, &self.output_dir, self.epoch_ns);
        for (p, program) in programs {
            let log = logs_dir.join(format!("{}.log", p.name));
            let launch = self.launch_of(p, program, &values, log.clone());
            tracing::debug!(name = %p.name, args = ?launch.args, "launch");
            let mut c = Child::new(launch);
            if let Err(e) = c.start() {
                for other in self.children.iter_mut().rev() {
                    other.request_stop();
                }
                stop_all(
                    &mut self.children,
                    Duration::from_millis(self.cfg.run.shutdown_grace_ms),
                );
                return Err(e.into());
            }
            if let Some(w) = self.watches.get_mut(self.children.len()) {
                w.restarted(Instant::now(), 0);
            }
            self.slots.push(Slot {
                name: p.name.clone(),
                binary: program.display().to_string(),
                log: Some(log),
                ..Default::default()
            });
            self.children.push(c);
        }
        Ok(())
    }

    /// One pass of watching at `now`: returns why the run ends, or `None` to go on.
    pub fn tick(&mut self, now: Instant) -> Option<String> {
        if self
            .ipc
            .as_ref()
            .is_none_or(|i| i.node.shutdown_requested())
        {
            return Some("interrupted (SIGINT/SIGTERM)".to_owned());
        }
        if self.deadline.is_some_and(|d| now >= d) {
            return Some(format!("duration reached ({} s)", self.cfg.run.duration_s));
        }
        if self.opts.stop_after_tracks > 0 && self.tracks.frames >= self.opts.stop_after_tracks {
            return Some(format!("{} fused track lists received", self.tracks.frames));
        }
        self.poll_children(now);
        // The recorder ([record]) only records what the others produce and never ends by
        // itself: once every other process ended (a lockstep run through its recording, file
        // sources without looping), the run ends and the shutdown stops it last.
        let ended = |c: &Child| {
            matches!(
                c.state,
                ChildState::Exited | ChildState::Failed { .. } | ChildState::Stopped { .. }
            )
        };
        let recorder = |c: &Child| c.launch.name == crate::config::RECORDER_PROCESS;
        let producers_ended = self.children.iter().any(|c| !recorder(c))
            && self.children.iter().all(|c| recorder(c) || ended(c));
        if producers_ended || self.children.iter().all(ended) {
            return Some("every process ended".to_owned());
        }
        self.drain(now);
        self.check_stalls(now);
        if now.duration_since(self.interval_start)
            >= Duration::from_millis(self.cfg.run.hlog_interval_ms)
        {
            flush_interval(
                &mut self.intervals,
                &mut self.pending,
                self.run_start,
                self.interval_start,
                now,
            );
            self.interval_start = now;
        }
        if now.duration_since(self.last_status)
            >= Duration::from_millis(self.cfg.run.status_period_ms)
        {
            self.show_status(now);
        }
        self.notify.watchdog_if_due(now);
        None
    }

    /// Reaps ended children, logs how they ended, restarts those whose restart is due.
    fn poll_children(&mut self, now: Instant) {
        for i in 0..self.children.len() {
            let (Some(c), Some(slot)) = (self.children.get_mut(i), self.slots.get(i)) else {
                continue;
            };
            match c.poll(now) {
                PollEvent::None => {}
                PollEvent::Ended {
                    pid,
                    exit,
                    will_restart,
                } => {
                    let n = self
                        .ipc
                        .as_ref()
                        .map_or(0, |i| i.node.cleanup_dead_nodes().0);
                    let tail = slot
                        .log
                        .as_deref()
                        .map(|p| child::tail_lines(p, 3))
                        .unwrap_or_default();
                    tracing::warn!(
                        "{} (pid {pid}) ended: {exit}{}; cleaned {n} dead node(s){}",
                        slot.name,
                        if will_restart { ", restarting" } else { "" },
                        if tail.is_empty() {
                            String::new()
                        } else {
                            format!("; last log lines: {}", tail.join(" | "))
                        }
                    );
                }
                PollEvent::RestartDue => {
                    if let Some(ipc) = &self.ipc {
                        ipc.node.cleanup_dead_nodes();
                    }
                    cleanup_dead_nodes(&self.ns);
                    if let Some(log) = &slot.log
                        && let Ok(mut f) = std::fs::OpenOptions::new().append(true).open(log)
                    {
                        let _ = writeln!(f, "---- rcmot supervisor: restart {} ----", c.restarts);
                    }
                    if let Err(e) = c.start() {
                        tracing::error!("{e}");
                        c.state = ChildState::Failed {
                            exit: e.to_string(),
                            gave_up: true,
                        };
                    }
                    let up = self.upstream_produced(i);
                    if let Some(w) = self.watches.get_mut(i) {
                        w.restarted(now, up);
                    }
                }
            }
        }
    }

    /// Telemetry (counters, histograms, heartbeats) and fused tracks received since the last
    /// call.
    fn drain(&mut self, now: Instant) {
        let Some(ipc) = &self.ipc else {
            return;
        };
        let heard = drain_telemetry(
            &ipc.telemetry,
            &self.children,
            &mut self.slots,
            &mut self.pending,
            &mut self.telemetry_errors,
        );
        for i in heard {
            if let Some(w) = self.watches.get_mut(i) {
                w.last_heartbeat = Some(now);
            }
        }
        drain_tracks(&ipc.tracks, &mut self.tracks);
    }

    /// Frames produced so far by the upstream processes of child `i`.
    fn upstream_produced(&self, i: usize) -> u64 {
        self.watches.get(i).map_or(0, |w| {
            w.upstream
                .iter()
                .filter_map(|&j| self.slots.get(j))
                .map(|s| s.total().produced)
                .fold(0u64, u64::saturating_add)
        })
    }

    /// Applies the stall rules to every running child: log and count each new stall, SIGKILL
    /// the process under policy `restart` (its restart policy then applies).
    fn check_stalls(&mut self, now: Instant) {
        for i in 0..self.children.len() {
            let running = self
                .children
                .get(i)
                .is_some_and(|c| matches!(c.state, ChildState::Running(_)));
            if !running {
                continue;
            }
            let up = self.upstream_produced(i);
            let progress = self.slots.get(i).map_or(0, |s| {
                let t = s.total();
                [
                    t.received,
                    t.processed,
                    t.produced,
                    t.dropped_overflow,
                    t.dropped_late,
                    t.errors,
                ]
                .into_iter()
                .fold(0u64, u64::saturating_add)
            });
            let (Some(w), Some(c), Some(s)) = (
                self.watches.get_mut(i),
                self.children.get(i),
                self.slots.get(i),
            ) else {
                continue;
            };
            match w.check(now, progress, up) {
                Some(why) if !w.stalled => {
                    w.stalled = true;
                    w.stalls += 1;
                    let action = match w.policy {
                        StallPolicy::Restart => {
                            c.signal(libc::SIGKILL);
                            "killed (on_stall = \"restart\")"
                        }
                        StallPolicy::Report => "left running (on_stall = \"report\")",
                    };
                    let msg = format!(
                        "{} (pid {}) stalled: {why}; {action}",
                        s.name,
                        c.pid().unwrap_or(0)
                    );
                    tracing::warn!("{msg}");
                    self.warnings.push(msg);
                }
                Some(_) => {}
                None => w.stalled = false,
            }
        }
    }

    /// Samples RSS and /dev/shm, updates the frame rates, prints the status block.
    fn show_status(&mut self, now: Instant) {
        let dt = now.duration_since(self.last_status).as_secs_f64();
        self.last_status = now;
        sample_resources(
            &self.ns,
            &self.children,
            &mut self.slots,
            &mut self.shm_peak,
        );
        let _ = self.tracks.out.flush();
        for s in &mut self.slots {
            let t = s.total();
            let count = t.processed.max(t.produced);
            s.fps = (count.saturating_sub(s.processed_at_last_status)) as f64 / dt.max(1e-9);
            s.processed_at_last_status = count;
        }
        let stalled: Vec<bool> = self.watches.iter().map(|w| w.stalled).collect();
        self.display.show(&status_lines(
            &self.children,
            &self.slots,
            &stalled,
            self.tracks.last.as_ref(),
            self.run_start.elapsed(),
            self.deadline
                .map(|d| d.saturating_duration_since(self.run_start)),
        ));
        for s in &mut self.slots {
            s.recent.clear();
        }
    }

    /// Stops the run: STOPPING=1 to systemd, SIGTERM in reverse start order, bounded grace,
    /// SIGKILL for the rest, last telemetry and tracks, then iceoryx2 clean-up (dead nodes of
    /// killed children, the supervisor's own node, the namespace's node counter).
    pub fn shutdown(&mut self, end_reason: &str) {
        self.display.finish();
        tracing::info!("stopping: {end_reason}");
        self.notify.stopping();
        sample_resources(
            &self.ns,
            &self.children,
            &mut self.slots,
            &mut self.shm_peak,
        );
        for c in self.children.iter_mut().rev() {
            c.request_stop();
        }
        let grace_ms = self.cfg.run.shutdown_grace_ms;
        let grace_end = Instant::now() + Duration::from_millis(grace_ms);
        while self.children.iter().any(Child::is_alive) && Instant::now() < grace_end {
            for c in &mut self.children {
                let _ = c.poll(Instant::now());
            }
            self.drain(Instant::now());
            std::thread::sleep(Duration::from_millis(10));
        }
        for (c, s) in self.children.iter_mut().zip(&self.slots) {
            if c.is_alive() {
                let w = format!(
                    "{} did not exit within {grace_ms} ms of SIGTERM: killed",
                    s.name
                );
                tracing::warn!("{w}");
                self.warnings.push(w);
                c.kill_and_reap(&format!("SIGKILL after {grace_ms} ms grace"));
            }
        }
        self.drain(Instant::now());
        self.tracks.finish();
        let end = Instant::now();
        self.ended_at = Some(end);
        flush_interval(
            &mut self.intervals,
            &mut self.pending,
            self.run_start,
            self.interval_start,
            end,
        );
        if let Err(e) = self.tracks.out.flush() {
            let w = format!("{}: {e}", self.tracks.path.display());
            tracing::warn!("{w}");
            self.warnings.push(w);
        }
        if self.telemetry_errors > 0 {
            self.warnings.push(format!(
                "{} telemetry samples did not decode (see log)",
                self.telemetry_errors
            ));
        }
        self.clean_namespace();
        self.leftovers = shm_files(&self.ns).into_iter().map(|(n, _, _)| n).collect();
        if !self.leftovers.is_empty() {
            let w = format!(
                "left in /dev/shm after shutdown: {}",
                self.leftovers.join(", ")
            );
            tracing::warn!("{w}");
            self.warnings.push(w);
        }
    }

    /// Removes every iceoryx2 resource of the namespace: dead nodes of killed children, the
    /// supervisor's own node, then the node counter. Children must be reaped.
    fn clean_namespace(&mut self) {
        if let Some(ipc) = self.ipc.take() {
            ipc.node.cleanup_dead_nodes();
            drop(ipc);
        }
        cleanup_dead_nodes(&self.ns);
        remove_namespace_segment(&self.ns);
        self.cleaned_up = true;
    }

    /// The per-process summaries.
    fn process_summaries(&self) -> Vec<ProcessSummary> {
        self.children
            .iter()
            .zip(&self.slots)
            .enumerate()
            .map(|(i, (c, s))| {
                let (exit, gave_up) = match &c.state {
                    ChildState::Failed { exit, gave_up } => (exit.clone(), *gave_up),
                    ChildState::Stopped { exit } | ChildState::Restarting { exit } => {
                        (exit.clone(), false)
                    }
                    ChildState::Exited => ("exit 0".to_owned(), false),
                    ChildState::Running(_) | ChildState::Pending => (String::new(), false),
                };
                ProcessSummary {
                    name: s.name.clone(),
                    binary: s.binary.clone(),
                    state: c.state.word().to_owned(),
                    exit,
                    restarts: c.restarts,
                    gave_up,
                    stalls: self.watches.get(i).map_or(0, |w| w.stalls),
                    accounting: s.total(),
                    telemetry_samples: s.telemetry_samples,
                    peak_rss_kib: s.peak_rss_kib,
                    cpu_s: s.cpu_base_s + s.cpu_current_s,
                    warnings: c.warnings.clone(),
                }
            })
            .chain(
                self.slots
                    .iter()
                    .skip(self.children.len())
                    .map(|s| ProcessSummary {
                        name: s.name.clone(),
                        binary: s.binary.clone(),
                        state: "external".to_owned(),
                        accounting: s.total(),
                        telemetry_samples: s.telemetry_samples,
                        peak_rss_kib: s.peak_rss_kib,
                        ..Default::default()
                    }),
            )
            .collect()
    }

    /// Writes the report files (`latency.hlog`, `latency.txt`, `report.md`, `run.json`,
    /// `pipeline.toml`) into the output directory. Call after [`Supervisor::shutdown`].
    pub fn report(&mut self, end_reason: String) -> Result<RunOutcome, RunError> {
        let cfg = self.cfg;
        let end = self.ended_at.unwrap_or_else(Instant::now);
        let summary = RunSummary {
            pipeline: self.opts.pipeline_path.display().to_string(),
            namespace: self.ns.clone(),
            start_wall_ns: self.start_wall,
            sim_epoch_ns: self.epoch_ns,
            duration_s: end.duration_since(self.run_start).as_secs_f64(),
            end_reason,
            processes: self.process_summaries(),
            tracks_frames: self.tracks.frames,
            tracks_rows: self.tracks.rows,
            track_ids: self.tracks.ids.iter().copied().collect(),
            shm_peak_bytes: self.shm_peak.0,
            shm_peak_size_bytes: self.shm_peak.1,
            shm_leftovers: self.leftovers.clone(),
            warnings: self.warnings.clone(),
        };
        let latency = self.intervals.totals();
        let output_dir = self.output_dir.clone();
        let hlog_path = output_dir.join(files::HLOG);
        let mut hlog = Vec::new();
        let start_time = SystemTime::UNIX_EPOCH + Duration::from_nanos(self.start_wall);
        self.intervals
            .write_hlog(&mut hlog, start_time)
            .map_err(io_err(&hlog_path))?;
        report::write_file(&hlog_path, &hlog)?;
        let text = report::format_text(&summary, &latency);
        report::write_file(&output_dir.join(files::TEXT), text.as_bytes())?;
        let pipeline_text = std::fs::read_to_string(&self.opts.pipeline_path)
            .unwrap_or_else(|_| toml::to_string(cfg).unwrap_or_default());
        report::write_file(&output_dir.join(files::PIPELINE), pipeline_text.as_bytes())?;
        report::write_file(
            &output_dir.join(files::MARKDOWN),
            report::format_markdown(&summary, &latency, &pipeline_text).as_bytes(),
        )?;
        let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
        report::write_file(&output_dir.join(files::SUMMARY), json.as_bytes())?;
        if self.opts.print_report {
            eprintln!("\n{text}\nreport written to {}", output_dir.display());
        }
        Ok(RunOutcome {
            output_dir,
            summary,
            latency,
        })
    }
}

impl Drop for Supervisor<'_> {
    /// The clean-up guard: whatever ended the run (an error, a panic), no child outlives the
    /// supervisor and nothing of the namespace stays in /dev/shm.
    fn drop(&mut self) {
        for c in &mut self.children {
            if c.is_alive() {
                c.kill_and_reap("supervisor ended");
            }
        }
        if !self.cleaned_up {
            self.clean_namespace();
        }
    }
}

/// SIGTERM was sent already: waits up to `grace`, then SIGKILLs and reaps the rest.
fn stop_all(children: &mut [Child], grace: Duration) {
    let end = Instant::now() + grace;
    while children.iter().any(Child::is_alive) && Instant::now() < end {
        for c in children.iter_mut() {
            let _ = c.poll(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for c in children.iter_mut() {
        if c.is_alive() {
            c.kill_and_reap("SIGKILL after grace");
        }
    }
}

/// Absorbs every telemetry sample waiting; returns the indices of the children heard from.
fn drain_telemetry(
    sub: &TelemetrySubscriber,
    children: &[Child],
    slots: &mut Vec<Slot>,
    pending: &mut BTreeMap<String, Histogram<u64>>,
    errors: &mut u64,
) -> Vec<usize> {
    let mut heard = Vec::new();
    loop {
        let r = match sub.receive() {
            Ok(Some(r)) => r,
            Ok(None) => return heard,
            Err(e) => {
                *errors += 1;
                tracing::warn!("{e}");
                continue;
            }
        };
        // Match by pid (the child we started), else by name (the pid changed after a restart we
        // have not seen yet, or an external process).
        let idx = children
            .iter()
            .position(|c| c.pid() == Some(r.pid))
            .or_else(|| slots.iter().position(|s| s.name == r.process));
        let idx = match idx {
            Some(i) => i,
            None => {
                slots.push(Slot {
                    name: r.process.clone(),
                    binary: "(not started by the supervisor)".into(),
                    ..Default::default()
                });
                slots.len() - 1
            }
        };
        let Some(slot) = slots.get_mut(idx) else {
            continue;
        };
        // A heartbeat only from the running instance (not the final sample of a killed one).
        if children.get(idx).and_then(Child::pid) == Some(r.pid) {
            heard.push(idx);
        }
        slot.absorb(&r);
        for (name, h) in &r.histograms {
            let tag = format!("{}/{name}", slot.name);
            let e = pending
                .entry(tag)
                .or_insert_with(LatencyTable::new_histogram);
            let _ = e.add(h);
        }
    }
}

fn drain_tracks(sub: &ValueSubscriber<Tracks>, log: &mut TrackLog) {
    loop {
        let sample = match sub.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!("{e}");
                return;
            }
        };
        log.push(&sample);
    }
}

fn flush_interval(
    intervals: &mut Intervals,
    pending: &mut BTreeMap<String, Histogram<u64>>,
    run_start: Instant,
    from: Instant,
    to: Instant,
) {
    let start_s = from.duration_since(run_start).as_secs_f64();
    let dur_s = to.duration_since(from).as_secs_f64();
    for (tag, h) in std::mem::take(pending) {
        if !h.is_empty() {
            intervals.push(&tag, start_s, dur_s, h);
        }
    }
}

fn sample_resources(ns: &str, children: &[Child], slots: &mut [Slot], shm_peak: &mut (u64, u64)) {
    for (c, s) in children.iter().zip(slots.iter_mut()) {
        if let Some(kib) = c.pid().and_then(child::rss_kib) {
            s.peak_rss_kib = s.peak_rss_kib.max(kib);
        }
        if let Some(pid) = c.pid() {
            if pid != s.cpu_pid {
                s.cpu_base_s += s.cpu_current_s;
                s.cpu_current_s = 0.0;
                s.cpu_pid = pid;
            }
            if let Some(cpu) = child::cpu_seconds(pid) {
                s.cpu_current_s = cpu;
            }
        }
    }
    let files = shm_files(ns);
    let used: u64 = files.iter().map(|f| f.1).sum();
    let size: u64 = files.iter().map(|f| f.2).sum();
    shm_peak.0 = shm_peak.0.max(used);
    shm_peak.1 = shm_peak.1.max(size);
}

/// The histogram a status line shows for a process: end to end if it has one, else `proc`.
fn headline(recent: &BTreeMap<String, Histogram<u64>>) -> Option<(String, Percentiles)> {
    let pick = recent
        .iter()
        .find(|(n, _)| n.as_str() == "e2e.radar")
        .or_else(|| recent.iter().find(|(n, _)| n.starts_with("e2e")))
        .or_else(|| recent.iter().find(|(n, _)| n.as_str() == "proc"))
        .or_else(|| recent.iter().next())?;
    (!pick.1.is_empty()).then(|| (pick.0.clone(), Percentiles::of(pick.1)))
}

fn status_lines(
    children: &[Child],
    slots: &[Slot],
    stalled: &[bool],
    tracks: Option<&Tracks>,
    elapsed: Duration,
    total: Option<Duration>,
) -> Vec<String> {
    let mut lines = Vec::with_capacity(slots.len() + 3);
    lines.push(match total {
        Some(t) => format!(
            "rcmot run  t = {:.0} / {:.0} s   (Ctrl-C stops and writes the report)",
            elapsed.as_secs_f64(),
            t.as_secs_f64()
        ),
        None => format!(
            "rcmot run  t = {:.0} s   (Ctrl-C stops and writes the report)",
            elapsed.as_secs_f64()
        ),
    });
    for (i, s) in slots.iter().enumerate() {
        let (mut state, restarts) = children
            .get(i)
            .map_or(("external", 0), |c| (c.state.word(), c.restarts));
        if stalled.get(i).copied().unwrap_or(false) && state == "running" {
            state = "stalled";
        }
        let a = s.total();
        let lat = headline(&s.recent).map_or(String::from("-"), |(n, p)| {
            format!("p99 {n} {:.2} ms", p.p99)
        });
        lines.push(format!(
            "  {:<14} {:<10} restarts {:<2} {:>6.1} fps  drops {:<5} {}",
            s.name,
            state,
            restarts,
            s.fps,
            a.dropped(),
            lat
        ));
    }
    match tracks {
        Some(t) => {
            let mut l = format!("  fused tracks (frame {}): {}", t.frame.seq, t.count);
            for tr in t.as_slice().iter().take(6) {
                l.push_str(&format!(
                    "  #{} {} ({:.1}, {:.1}) m",
                    tr.id,
                    ObjectClass::from_u8(tr.class).name(),
                    tr.x_m,
                    tr.y_m
                ));
            }
            if t.count > 6 {
                l.push_str(" …");
            }
            lines.push(l);
        }
        None => lines.push("  fused tracks: none yet".to_owned()),
    }
    lines
}

/// Status output: in place on a terminal, blocks otherwise.
#[derive(Debug)]
struct Display {
    mode: StatusMode,
    tty: bool,
    drawn: usize,
}

impl Display {
    fn new(mode: StatusMode) -> Self {
        Self {
            mode,
            tty: mode == StatusMode::Auto && std::io::stderr().is_terminal(),
            drawn: 0,
        }
    }

    fn show(&mut self, lines: &[String]) {
        if self.mode == StatusMode::Off {
            return;
        }
        let mut err = std::io::stderr().lock();
        if self.tty {
            if self.drawn > 0 {
                let _ = write!(err, "\x1b[{}F\x1b[J", self.drawn);
            }
            for l in lines {
                let _ = writeln!(err, "{l}");
            }
            self.drawn = lines.len();
        } else {
            for l in lines {
                let _ = writeln!(err, "{l}");
            }
        }
        let _ = err.flush();
    }

    fn finish(&mut self) {
        self.drawn = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch(timeout_ms: u64, upstream: Vec<usize>) -> StallWatch {
        let text = format!(
            "[run]\nstall_timeout_ms = {timeout_ms}\n[[process]]\nname = \"a\"\nbinary = \"x\"\n"
        );
        let cfg = PipelineConfig::parse(&text, "t.toml").unwrap();
        StallWatch::new(&cfg.process[0], &cfg.run, upstream)
    }

    #[test]
    fn no_heartbeat_is_a_stall_after_the_timeout_and_the_startup_allowance() {
        let mut w = watch(1000, vec![]);
        let t0 = w.started_at;
        let ms = |n| t0 + Duration::from_millis(n);
        // Before the first sample the start-up allowance applies.
        assert!(w.check(ms(5000), 0, 0).is_none());
        assert!(w.check(ms(11_001), 0, 0).unwrap().contains("no telemetry"));
        w.last_heartbeat = Some(ms(11_500));
        assert!(w.check(ms(12_400), 0, 0).is_none());
        assert!(w.check(ms(12_501), 0, 0).is_some());
        // Off: never.
        let mut off = watch(0, vec![]);
        assert!(off.check(ms(1_000_000), 0, 0).is_none());
    }

    #[test]
    fn frozen_counters_are_a_stall_only_while_upstream_produces() {
        let mut w = watch(1000, vec![1]);
        let t0 = w.started_at;
        let ms = |n| t0 + Duration::from_millis(n);
        w.last_heartbeat = Some(ms(100));
        assert!(w.check(ms(100), 5, 10).is_none());
        // Upstream idle: no stall however long.
        w.last_heartbeat = Some(ms(3000));
        assert!(w.check(ms(3000), 5, 10).is_none());
        // Upstream produced two more frames, this process did not move for > 1 s.
        w.last_heartbeat = Some(ms(3100));
        let why = w.check(ms(3100), 5, 12).unwrap();
        assert!(
            why.contains("no progress") && why.contains("2 frame"),
            "{why}"
        );
        // Progress clears it.
        assert!(w.check(ms(3150), 6, 12).is_none());
        // No upstream configured: the progress rule is off.
        let mut solo = watch(1000, vec![]);
        solo.last_heartbeat = Some(ms(9000));
        assert!(solo.check(ms(9000), 0, 100).is_none());
    }

    #[test]
    fn timestamps_are_utc_civil_dates() {
        assert_eq!(timestamp_utc(0), "19700101-000000");
        // 2026-12-14 17:37:25 UTC
        assert_eq!(
            timestamp_utc(1_797_269_845 * 1_000_000_000),
            "20261214-173725"
        );
        assert_eq!(
            timestamp_utc(951_782_400 * 1_000_000_000),
            "20000229-000000"
        );
    }
}
