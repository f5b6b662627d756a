//! What every process binary shares: common command-line flags, tracing set-up, core pinning,
//! and [`ProcessContext`] (node + telemetry + the wait/shutdown loop).
//!
//! ```no_run
//! use clap::Parser;
//! use rcmot_ipc::{CommonArgs, ProcessContext};
//!
//! #[derive(Parser)]
//! struct Args {
//!     #[command(flatten)]
//!     common: CommonArgs,
//! }
//!
//! let args = Args::parse();
//! rcmot_ipc::init_tracing(&args.common);
//! let mut ctx = ProcessContext::start("radar_fft", &args.common).unwrap();
//! while ctx.running() {
//!     // wait on an Inbox with ctx.wait_timeout(), drain subscribers, publish ...
//!     # break;
//! }
//! ctx.finish();
//! ```

use std::time::Duration;

use iceoryx2::prelude::{LogLevel, set_log_level_from_env_or};
use shm_types::service_names;

use crate::node::{IpcNode, NodeError};
use crate::service::{Inbox, OpenError, WaitError, Woken};
use crate::sizing::{lock_memory, mlockall_requested};
use crate::telemetry::{FLAG_FINAL, TelemetryPublisher};

/// Flags every rcmot process accepts (flatten into the process's clap struct).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CommonArgs {
    /// iceoryx2 namespace of the run (services `rcmot/<ns>/...`, files `rcmot_<ns>_*`);
    /// default: env RCMOT_NAMESPACE, else "default".
    #[arg(long)]
    pub namespace: Option<String>,
    /// Telemetry period in milliseconds (0 = only a final report at exit).
    #[arg(long, default_value_t = 500)]
    pub telemetry_ms: u64,
    /// Pin the process to this CPU core.
    #[arg(long)]
    pub core: Option<usize>,
    /// tracing filter (e.g. "info", "rcmot=debug"); default: env RUST_LOG, else "info".
    #[arg(long)]
    pub log: Option<String>,
    /// Instance name used as node and telemetry name (default: the process's stage name).
    #[arg(long)]
    pub name: Option<String>,
    /// Lock all memory (mlockall; also env RCMOT_MLOCKALL=1, set by `rcmot run` in real-time
    /// mode). Warns and continues when not permitted.
    #[arg(long)]
    pub mlockall: bool,
    /// Lockstep mode on a recording (also env RCMOT_LOCKSTEP=1, set by `rcmot run` for
    /// `[run] lockstep = true`): see `rcmot_ipc::runtime::lockstep`.
    #[arg(long)]
    pub lockstep: bool,
}

impl CommonArgs {
    /// The namespace: `--namespace`, else env `RCMOT_NAMESPACE`, else `default`.
    pub fn namespace(&self) -> String {
        self.namespace
            .clone()
            .or_else(|| {
                std::env::var("RCMOT_NAMESPACE")
                    .ok()
                    .filter(|s| !s.is_empty())
            })
            .unwrap_or_else(|| service_names::DEFAULT_NAMESPACE.to_owned())
    }
}

/// `e` and its causes joined by `": "`, as anyhow's `{:#}` prints them, but without a cause
/// whose message the one before already ends with: an error type that prints its source in its
/// own message (`#[error("{path}: {source}")]`) *and* returns it from `source()` is said once.
///
/// ```
/// #[derive(Debug, thiserror::Error)]
/// #[error("camera.csv: {source}")]
/// struct Outer { source: std::io::Error }
/// let e = Outer { source: std::io::Error::other("rows out of order") };
/// assert_eq!(rcmot_ipc::error_chain(&e), "camera.csv: rows out of order");
/// // A cause its parent does not print is kept.
/// #[derive(Debug, thiserror::Error)]
/// #[error("reading camera.csv")]
/// struct Reading { source: std::io::Error }
/// let e = Reading { source: std::io::Error::other("permission denied") };
/// assert_eq!(rcmot_ipc::error_chain(&e), "reading camera.csv: permission denied");
/// ```
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut prev = out.clone();
    let mut cause = e.source();
    while let Some(c) = cause {
        let msg = c.to_string();
        if !prev.ends_with(&msg) {
            out.push_str(": ");
            out.push_str(&msg);
        }
        prev = msg;
        cause = c.source();
    }
    out
}

/// Installs a `tracing` subscriber writing to stderr with the `--log` / `RUST_LOG` filter, and
/// sets iceoryx2's own log level (`IOX2_LOG_LEVEL`, default warn); iceoryx2 messages arrive in
/// the same `tracing` stream (its `tracing` logger feature). Safe to call twice.
pub fn init_tracing(args: &CommonArgs) {
    use tracing_subscriber::EnvFilter;
    let filter = args
        .log
        .clone()
        .or_else(|| std::env::var("RUST_LOG").ok())
        .unwrap_or_else(|| "info".to_owned());
    let filter = EnvFilter::try_new(&filter).unwrap_or_else(|e| {
        eprintln!("invalid log filter {filter:?} ({e}); using \"info\"");
        EnvFilter::new("info")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    set_log_level_from_env_or(LogLevel::Warn);
}

/// Errors of [`pin_to_core`].
#[derive(Debug, thiserror::Error)]
pub enum PinError {
    /// The core does not exist.
    #[error("--core {core}: this machine has cores 0..{available}")]
    NoSuchCore {
        /// Requested core.
        core: usize,
        /// Number of cores.
        available: usize,
    },
    /// The OS refused.
    #[error("pinning to core {0} failed")]
    Refused(usize),
}

/// Pins the calling thread (the process's main thread) to `core`. Uses `sched_setaffinity`
/// directly (not the inherited affinity mask), so a child of a pinned parent can move to
/// another online core.
pub fn pin_to_core(core: usize) -> Result<(), PinError> {
    // SAFETY: sysconf has no memory effects.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    let available = usize::try_from(online).unwrap_or(1).max(1);
    if core >= available || core >= libc::CPU_SETSIZE as usize {
        return Err(PinError::NoSuchCore { core, available });
    }
    // SAFETY: `set` is a plain bit set, zero-initialised and then modified by the libc macros
    // within its size (`core < CPU_SETSIZE`); sched_setaffinity reads `size_of::<cpu_set_t>()`
    // bytes of it for the calling thread (pid 0).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(PinError::Refused(core))
    }
}

/// Errors of [`ProcessContext::start`].
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// Node creation failed.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// Telemetry service could not be opened.
    #[error(transparent)]
    Telemetry(#[from] OpenError),
    /// Pinning failed.
    #[error(transparent)]
    Pin(#[from] PinError),
}

/// Longest single wait, so that shutdown and telemetry are handled promptly even without input.
pub const MAX_WAIT: Duration = Duration::from_millis(100);

/// Node + telemetry + loop helpers of one process.
#[derive(Debug)]
pub struct ProcessContext {
    /// The iceoryx2 node.
    pub node: IpcNode,
    /// Counters and histograms, sent periodically.
    pub telemetry: TelemetryPublisher,
    /// `--lockstep` was given (see [`crate::runtime::lockstep_requested`] for the env too).
    pub lockstep: bool,
}

impl ProcessContext {
    /// Pins (if `--core`), locks memory (if `--mlockall` or `RCMOT_MLOCKALL=1`: see
    /// [`lock_memory`]; a refusal is a warning, not an error), creates the node `args.name` or
    /// `default_name` in the namespace with the run's `RCMOT_SERVICE_SIZING` overrides, cleans
    /// up dead nodes of the namespace (a crashed predecessor) and opens telemetry.
    pub fn start(default_name: &str, args: &CommonArgs) -> Result<Self, StartError> {
        if let Some(core) = args.core {
            pin_to_core(core)?;
        }
        if args.mlockall || mlockall_requested() {
            // Before the node opens its services: with MCL_FUTURE their shared memory is
            // locked (and populated) when mapped, not faulted in on the first frames.
            match lock_memory() {
                Ok(()) => tracing::info!("memory locked (mlockall MCL_CURRENT | MCL_FUTURE)"),
                Err(warning) => tracing::warn!("{warning}"),
            }
        }
        let name = args.name.clone().unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace();
        let node = IpcNode::new(&name, &namespace)?;
        // A clean-up can fail while another process of the namespace touches the dead node's
        // services at the same moment (seen when a predecessor was SIGKILLed right after its
        // start): retried a few times, 10 ms apart, before the remainder is left to the
        // supervisor's clean-up.
        let (mut cleaned, mut failed) = node.cleanup_dead_nodes();
        for _ in 0..5 {
            if failed == 0 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
            let (c, f) = node.cleanup_dead_nodes();
            cleaned += c;
            failed = f;
        }
        if cleaned + failed > 0 {
            tracing::info!(cleaned, failed, "cleaned up dead iceoryx2 nodes");
        }
        let telemetry = TelemetryPublisher::open(&node, args.telemetry_ms)?;
        tracing::info!(%name, %namespace, pid = std::process::id(), "started");
        Ok(Self {
            node,
            telemetry,
            lockstep: args.lockstep,
        })
    }

    /// Once per loop iteration: false when shutdown was requested; sends telemetry when due
    /// (a failure is logged and counted, not fatal).
    pub fn running(&mut self) -> bool {
        if self.node.shutdown_requested() {
            return false;
        }
        let now = shm_types::monotonic_ns();
        if let Err(e) = self.telemetry.maybe_publish(now) {
            tracing::warn!(error = %e, "telemetry publish failed");
        }
        true
    }

    /// How long the next inbox wait may block: until telemetry is due, at most [`MAX_WAIT`].
    pub fn wait_timeout(&self) -> Duration {
        let due = self.telemetry.due_in_ns(shm_types::monotonic_ns());
        Duration::from_nanos(due.min(MAX_WAIT.as_nanos() as u64)).max(Duration::from_micros(100))
    }

    /// Waits on `inbox` for at most [`ProcessContext::wait_timeout`].
    pub fn wait(&self, inbox: &Inbox) -> Result<Woken, WaitError> {
        inbox.wait(self.wait_timeout())
    }

    /// Sends the final telemetry sample; the node is dropped afterwards, removing its
    /// resources.
    pub fn finish(mut self) {
        // Dead nodes of the namespace whose clean-up at start failed or raced (a predecessor
        // killed while this one started) are tried once more, so a clean stop leaves nothing.
        let (cleaned, failed) = self.node.cleanup_dead_nodes();
        if cleaned + failed > 0 {
            tracing::info!(
                cleaned,
                failed,
                "cleaned up dead iceoryx2 nodes at shutdown"
            );
        }
        let now = shm_types::monotonic_ns();
        if let Err(e) = self.telemetry.publish(now, FLAG_FINAL) {
            tracing::warn!(error = %e, "final telemetry publish failed");
        }
        let c = self.telemetry.counters;
        tracing::info!(
            received = c.received,
            processed = c.processed,
            dropped_overflow = c.dropped_overflow,
            dropped_late = c.dropped_late,
            errors = c.errors,
            produced = c.produced,
            "stopped"
        );
    }
}

/// Environment variable the supervisor sets for every child it starts: how many times this
/// process (by its name in the pipeline) was started before in this run, 0 for the first start.
pub const START_GENERATION_ENV: &str = "RCMOT_START_GENERATION";

/// This process's start generation ([`START_GENERATION_ENV`]); 0 when unset or malformed (a
/// process started by hand). Stateful stages use it to keep what must be unique within a run
/// (track ids) unique across their own restarts.
pub fn start_generation() -> u64 {
    std::env::var(START_GENERATION_ENV)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0)
}
