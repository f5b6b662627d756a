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
use crate::config::{PipelineConfig, RestartPolicy, substitute};
use crate::locate::{LocateError, find_binary};
use crate::report::{
    self, Accounting, Intervals, LatencyTable, Percentiles, ProcessSummary, ReportError,
    RunSummary, files,
};
use hdrhistogram::Histogram;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use rcmot_ipc::{IpcNode, TelemetryReport, TelemetrySubscriber, ValueSubscriber};
use shm_types::{ObjectClass, ServiceSizing, Tracks, monotonic_ns, service_names, wall_ns};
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

/// Removes the resources of every dead iceoryx2 node of namespace `ns`; returns how many.
pub fn cleanup_dead_nodes(ns: &str) -> usize {
    let Ok(config) = rcmot_ipc::iceoryx_config(ns) else {
        return 0;
    };
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let mut n = 0;
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => n += 1,
            Err(e) => tracing::debug!("removing stale node resources: {e:?}"),
        }
    }
    n
}

/// When no node of namespace `ns` is alive or dead any more, removes iceoryx2's per-domain
/// global management segment (`<prefix>…node.<version>.global_mgmt`), which iceoryx2 keeps on
/// purpose; with it gone nothing of the run is left in /dev/shm. Returns whether it was removed.
pub fn remove_namespace_segment(ns: &str) -> bool {
    let Ok(config) = rcmot_ipc::iceoryx_config(ns) else {
        return false;
    };
    let mut any = false;
    let _ = Node::<ipc::Service>::list(&config, |_| {
        any = true;
        CallbackProgression::Stop
    });
    if any {
        return false;
    }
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

/// Runs the pipeline until its duration passes, SIGINT/SIGTERM arrives, or every process ended.
pub fn run(cfg: &PipelineConfig, opts: &RunOptions) -> Result<RunOutcome, RunError> {
    let ns = cfg.run.namespace.clone();
    let config_dir = opts
        .pipeline_path
        .parent()
        .map(|p| {
            if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            }
        })
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let config_dir = std::path::absolute(&config_dir).unwrap_or(config_dir);

    // 1. Every binary must exist before anything starts.
    let mut programs = Vec::new();
    for p in cfg.enabled() {
        let path = find_binary(&p.binary, &opts.bin_dirs).map_err(|source| RunError::Binary {
            process: p.name.clone(),
            source,
        })?;
        programs.push((p, path));
    }

    // 2. Output directory.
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
    std::fs::create_dir_all(&logs_dir).map_err(|source| RunError::OutputDir {
        path: logs_dir.clone(),
        source,
    })?;
    let output_dir = std::path::absolute(&output_dir).unwrap_or(output_dir);

    // 3. The namespace must be free; remnants of a crashed run are cleaned up.
    let cleaned = cleanup_dead_nodes(&ns);
    if cleaned > 0 {
        tracing::info!(
            "removed {cleaned} dead iceoryx2 node(s) of namespace {ns:?} from an earlier run"
        );
    }
    let live = live_nodes(&ns);
    if !live.is_empty() {
        return Err(RunError::NamespaceInUse {
            namespace: ns,
            who: live.join(", "),
        });
    }

    let mut warnings = Vec::new();
    if cfg.run.realtime
        && let Some(w) = child::lock_memory()
    {
        tracing::warn!("{w}");
        warnings.push(w);
    }

    // 4. The supervisor's own node: telemetry in, fused tracks in. iceoryx2 warnings (e.g. "no
    // config file") only at IOX2_LOG_LEVEL.
    set_log_level_from_env_or(LogLevel::Error);
    // The supervisor opens its services with the pipeline's sizing, like every child (which
    // gets it as RCMOT_SERVICE_SIZING below), whatever its own environment says.
    let node = IpcNode::with_sizing("supervisor", &ns, cfg.sizing_overrides())
        .map_err(|e| RunError::Ipc(e.to_string()))?;
    let telemetry = TelemetrySubscriber::open(&node).map_err(|e| RunError::Ipc(e.to_string()))?;
    let tracks_sub = ValueSubscriber::<Tracks>::open(
        &node,
        service_names::TRACKS_FUSION,
        &ServiceSizing::TRACKS,
    )
    .map_err(|e| RunError::Ipc(e.to_string()))?;
    let tracks_path = output_dir.join(files::TRACKS);
    let tracks_file = std::fs::File::create(&tracks_path).map_err(io_err(&tracks_path))?;
    let mut tracks_out = std::io::BufWriter::new(tracks_file);
    writeln!(tracks_out, "frame,t_ns,id,class,x,y,vx,vy").map_err(io_err(&tracks_path))?;

    // 5. Start every child with the shared scenario epoch.
    let run_start = Instant::now();
    let run_start_mono = monotonic_ns();
    let epoch_ns = run_start_mono + cfg.run.sim_start_delay_ms * 1_000_000;
    let values = placeholder_values(cfg, &config_dir, &output_dir, epoch_ns);
    let cores = child::available_cores();
    let sizing_env = cfg.sizing_env();
    let mut children = Vec::new();
    let mut slots = Vec::new();
    for (p, program) in &programs {
        let log = logs_dir.join(format!("{}.log", p.name));
        let mut env: Vec<(String, String)> = vec![
            ("RCMOT_NAMESPACE".into(), ns.clone()),
            ("RCMOT_SIM_EPOCH_NS".into(), epoch_ns.to_string()),
            ("RCMOT_PROCESS_NAME".into(), p.name.clone()),
            ("RCMOT_OUTPUT_DIR".into(), output_dir.display().to_string()),
        ];
        // Always set (possibly empty / "0"), so a value in the supervisor's own environment
        // never leaks into a run whose pipeline says otherwise.
        env.push((rcmot_ipc::SERVICE_SIZING_ENV.into(), sizing_env.clone()));
        env.push((
            rcmot_ipc::MLOCKALL_ENV.into(),
            if cfg.run.realtime { "1" } else { "0" }.into(),
        ));
        env.push((
            rcmot_ipc::runtime::LOCKSTEP_ENV.into(),
            if cfg.run.lockstep { "1" } else { "0" }.into(),
        ));
        env.extend(
            p.env
                .iter()
                .map(|(k, v)| (k.clone(), substitute(v, &values))),
        );
        let mut core = p.core;
        if let Some(c) = core
            && c >= cores
        {
            let w = format!(
                "{}: core {c} does not exist (this machine has {cores}); not pinned",
                p.name
            );
            tracing::warn!("{w}");
            warnings.push(w);
            core = None;
        }
        let launch = Launch {
            name: p.name.clone(),
            program: program.clone(),
            args: p.args.iter().map(|a| substitute(a, &values)).collect(),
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
            restart_window: Duration::from_secs_f64(p.restart_window_s.max(0.001)),
            log_path: Some(log.clone()),
        };
        tracing::debug!(name = %p.name, args = ?launch.args, "launch");
        let mut c = Child::new(launch);
        if let Err(e) = c.start() {
            // Stop what already runs before reporting the failure.
            for other in children.iter_mut().rev() {
                Child::request_stop(other);
            }
            stop_all(
                &mut children,
                Duration::from_millis(cfg.run.shutdown_grace_ms),
            );
            drop(tracks_sub);
            drop(telemetry);
            drop(node);
            cleanup_dead_nodes(&ns);
            remove_namespace_segment(&ns);
            return Err(e.into());
        }
        slots.push(Slot {
            name: p.name.clone(),
            binary: program.display().to_string(),
            log: Some(log),
            ..Default::default()
        });
        children.push(c);
    }

    // 6. Main loop.
    let deadline = (cfg.run.duration_s > 0.0).then(|| {
        run_start
            + Duration::from_millis(cfg.run.sim_start_delay_ms)
            + Duration::from_secs_f64(cfg.run.duration_s)
    });
    let status_period = Duration::from_millis(cfg.run.status_period_ms);
    let hlog_period = Duration::from_millis(cfg.run.hlog_interval_ms);
    let tick = Duration::from_millis(20);
    let mut display = Display::new(opts.status);
    let mut intervals = Intervals::new();
    let mut pending: BTreeMap<String, Histogram<u64>> = BTreeMap::new();
    let mut interval_start = run_start;
    let mut last_status = run_start;
    let mut tracks_frames = 0u64;
    let mut tracks_rows = 0u64;
    let mut track_ids = BTreeSet::new();
    let mut last_tracks: Option<Tracks> = None;
    let mut shm_peak = (0u64, 0u64);
    let mut telemetry_errors = 0u64;
    let end_reason;
    loop {
        let now = Instant::now();
        if node.shutdown_requested() {
            end_reason = "interrupted (SIGINT/SIGTERM)".to_owned();
            break;
        }
        if deadline.is_some_and(|d| now >= d) {
            end_reason = format!("duration reached ({} s)", cfg.run.duration_s);
            break;
        }
        if opts.stop_after_tracks > 0 && tracks_frames >= opts.stop_after_tracks {
            end_reason = format!("{} fused track lists received", tracks_frames);
            break;
        }
        for (c, slot) in children.iter_mut().zip(slots.iter_mut()) {
            match c.poll(now) {
                PollEvent::None => {}
                PollEvent::Ended {
                    pid,
                    exit,
                    will_restart,
                } => {
                    let n = node.cleanup_dead_nodes().0;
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
                    node.cleanup_dead_nodes();
                    cleanup_dead_nodes(&ns);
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
                }
            }
        }
        if children.iter().all(|c| {
            matches!(
                c.state,
                ChildState::Exited | ChildState::Failed { .. } | ChildState::Stopped { .. }
            )
        }) {
            end_reason = "every process ended".to_owned();
            break;
        }
        drain_telemetry(
            &telemetry,
            &children,
            &mut slots,
            &mut pending,
            &mut telemetry_errors,
        );
        drain_tracks(
            &tracks_sub,
            &mut tracks_out,
            &mut tracks_frames,
            &mut tracks_rows,
            &mut track_ids,
            &mut last_tracks,
        );
        if now.duration_since(interval_start) >= hlog_period {
            flush_interval(&mut intervals, &mut pending, run_start, interval_start, now);
            interval_start = now;
        }
        if now.duration_since(last_status) >= status_period {
            let dt = now.duration_since(last_status).as_secs_f64();
            last_status = now;
            sample_resources(&ns, &children, &mut slots, &mut shm_peak);
            let _ = tracks_out.flush();
            for s in &mut slots {
                let t = s.total();
                let count = t.processed.max(t.produced);
                s.fps = (count.saturating_sub(s.processed_at_last_status)) as f64 / dt;
                s.processed_at_last_status = count;
            }
            display.show(&status_lines(
                &children,
                &slots,
                last_tracks.as_ref(),
                run_start.elapsed(),
                deadline.map(|d| d.saturating_duration_since(run_start)),
            ));
            for s in &mut slots {
                s.recent.clear();
            }
        }
        std::thread::sleep(tick);
    }
    display.finish();
    tracing::info!("stopping: {end_reason}");

    // 7. Shutdown: SIGTERM in reverse start order, bounded grace, then SIGKILL.
    sample_resources(&ns, &children, &mut slots, &mut shm_peak);
    for c in children.iter_mut().rev() {
        c.request_stop();
    }
    let grace = Duration::from_millis(cfg.run.shutdown_grace_ms);
    let grace_end = Instant::now() + grace;
    while children.iter().any(Child::is_alive) && Instant::now() < grace_end {
        for c in &mut children {
            let _ = c.poll(Instant::now());
        }
        drain_telemetry(
            &telemetry,
            &children,
            &mut slots,
            &mut pending,
            &mut telemetry_errors,
        );
        drain_tracks(
            &tracks_sub,
            &mut tracks_out,
            &mut tracks_frames,
            &mut tracks_rows,
            &mut track_ids,
            &mut last_tracks,
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    for (c, s) in children.iter_mut().zip(&slots) {
        if c.is_alive() {
            let w = format!(
                "{} did not exit within {} ms of SIGTERM: killed",
                s.name, cfg.run.shutdown_grace_ms
            );
            tracing::warn!("{w}");
            warnings.push(w);
            c.kill_and_reap(&format!(
                "SIGKILL after {} ms grace",
                cfg.run.shutdown_grace_ms
            ));
        }
    }
    drain_telemetry(
        &telemetry,
        &children,
        &mut slots,
        &mut pending,
        &mut telemetry_errors,
    );
    drain_tracks(
        &tracks_sub,
        &mut tracks_out,
        &mut tracks_frames,
        &mut tracks_rows,
        &mut track_ids,
        &mut last_tracks,
    );
    let end = Instant::now();
    flush_interval(&mut intervals, &mut pending, run_start, interval_start, end);
    tracks_out.flush().map_err(io_err(&tracks_path))?;
    drop(tracks_out);
    if telemetry_errors > 0 {
        warnings.push(format!(
            "{telemetry_errors} telemetry samples did not decode (see log)"
        ));
    }

    // 8. iceoryx2 clean-up: dead nodes of killed children, then our own node.
    node.cleanup_dead_nodes();
    drop(tracks_sub);
    drop(telemetry);
    drop(node);
    cleanup_dead_nodes(&ns);
    remove_namespace_segment(&ns);
    let leftovers: Vec<String> = shm_files(&ns).into_iter().map(|(n, _, _)| n).collect();
    if !leftovers.is_empty() {
        let w = format!("left in /dev/shm after shutdown: {}", leftovers.join(", "));
        tracing::warn!("{w}");
        warnings.push(w);
    }

    // 9. Report.
    let processes = children
        .iter()
        .zip(&slots)
        .map(|(c, s)| {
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
                accounting: s.total(),
                telemetry_samples: s.telemetry_samples,
                peak_rss_kib: s.peak_rss_kib,
                warnings: c.warnings.clone(),
            }
        })
        .collect();
    let summary = RunSummary {
        pipeline: opts.pipeline_path.display().to_string(),
        namespace: ns,
        start_wall_ns: start_wall,
        sim_epoch_ns: epoch_ns,
        duration_s: end.duration_since(run_start).as_secs_f64(),
        end_reason,
        processes,
        tracks_frames,
        tracks_rows,
        track_ids: track_ids.into_iter().collect(),
        shm_peak_bytes: shm_peak.0,
        shm_peak_size_bytes: shm_peak.1,
        shm_leftovers: leftovers,
        warnings,
    };
    let latency = intervals.totals();
    let hlog_path = output_dir.join(files::HLOG);
    let mut hlog = Vec::new();
    let start_time = SystemTime::UNIX_EPOCH + Duration::from_nanos(start_wall);
    intervals
        .write_hlog(&mut hlog, start_time)
        .map_err(io_err(&hlog_path))?;
    report::write_file(&hlog_path, &hlog)?;
    let text = report::format_text(&summary, &latency);
    report::write_file(&output_dir.join(files::TEXT), text.as_bytes())?;
    let pipeline_text = std::fs::read_to_string(&opts.pipeline_path)
        .unwrap_or_else(|_| toml::to_string(cfg).unwrap_or_default());
    report::write_file(&output_dir.join(files::PIPELINE), pipeline_text.as_bytes())?;
    report::write_file(
        &output_dir.join(files::MARKDOWN),
        report::format_markdown(&summary, &latency, &pipeline_text).as_bytes(),
    )?;
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
    report::write_file(&output_dir.join(files::SUMMARY), json.as_bytes())?;
    if opts.print_report {
        eprintln!("\n{text}\nreport written to {}", output_dir.display());
    }
    Ok(RunOutcome {
        output_dir,
        summary,
        latency,
    })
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

fn drain_telemetry(
    sub: &TelemetrySubscriber,
    children: &[Child],
    slots: &mut Vec<Slot>,
    pending: &mut BTreeMap<String, Histogram<u64>>,
    errors: &mut u64,
) {
    loop {
        let r = match sub.receive() {
            Ok(Some(r)) => r,
            Ok(None) => return,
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

fn drain_tracks(
    sub: &ValueSubscriber<Tracks>,
    out: &mut impl Write,
    frames: &mut u64,
    rows: &mut u64,
    ids: &mut BTreeSet<u64>,
    last: &mut Option<Tracks>,
) {
    loop {
        let sample = match sub.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return,
            Err(e) => {
                tracing::warn!("{e}");
                return;
            }
        };
        let t: &Tracks = &sample;
        *frames += 1;
        for tr in t.as_slice() {
            ids.insert(tr.id);
            *rows += 1;
            let _ = writeln!(
                out,
                "{},{},{},{},{:.4},{:.4},{:.4},{:.4}",
                t.frame.seq,
                t.t_update_ns,
                tr.id,
                ObjectClass::from_u8(tr.class).name(),
                tr.x_m,
                tr.y_m,
                tr.vx_mps,
                tr.vy_mps
            );
        }
        *last = Some(*t);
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
        let (state, restarts) = children
            .get(i)
            .map_or(("external", 0), |c| (c.state.word(), c.restarts));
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
