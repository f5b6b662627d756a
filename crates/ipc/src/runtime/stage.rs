//! [`Stage`]: a process that turns inputs into outputs, and its runner.

use std::time::Duration;

use shm_types::{Stage as StageId, monotonic_ns};

use super::{BoxError, Io, Lockstep, RunError, Setup};
use crate::process::{CommonArgs, ProcessContext};
use crate::service::Inbox;

/// What one [`Stage::process`] call did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Work {
    /// Nothing was pending: the runner waits for the next wake-up.
    Idle,
    /// Something was handled: the runner calls `process` again (after checking shutdown and
    /// `--max-frames`), until it returns [`Work::Idle`].
    Done,
}

/// A process that consumes inputs and publishes outputs (FFT, detection, calibration,
/// tracking). The algorithm stays a plain struct in the process's `lib.rs`; the implementor is
/// a thin adapter that owns it and its ports.
pub trait Stage: Sized {
    /// Configuration given to [`Stage::new`].
    type Config;
    /// The stage (node name, stamp, telemetry name).
    const ID: StageId;
    /// The data services whose wake service the runner waits on (one wake group, see
    /// [`crate::wake_service`]).
    const WAKE: &'static [&'static str];

    /// Builds the stage: loads what it needs, opens its ports on `setup.node()` and registers
    /// its histograms (in report order).
    fn new(cfg: Self::Config, setup: &mut Setup<'_>) -> Result<Self, BoxError>;

    /// Handles at most one unit of pending input (one received sample, one step) and publishes
    /// what results. Called after every wake-up until it returns [`Work::Idle`]. Must not
    /// allocate on the frame path.
    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError>;

    /// Monotonic time at which the stage wants `process` called even without input (the
    /// tracker's pairing and timeout deadlines); `None`: only on input.
    fn next_deadline_ns(&self) -> Option<u64> {
        None
    }

    /// Called once when the run ends (shutdown request, `--max-frames`), before the final
    /// telemetry: log statistics, flush.
    fn shutdown(&mut self, _io: &mut Io<'_>) {}
}

/// Runner options of a stage process (flatten into its clap struct).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct StageArgs {
    /// Exit after this many processed frames (tests).
    #[arg(long)]
    pub max_frames: Option<u64>,
}

/// Runs one [`Stage`]: see the [module docs](super).
#[derive(Debug)]
pub struct StageRunner<S: Stage> {
    ctx: ProcessContext,
    inbox: Inbox,
    stage: S,
    max_frames: Option<u64>,
    lockstep: Option<Lockstep>,
    /// A deadline that already passed without producing work is waited for only once, so a
    /// stale deadline does not make the loop spin.
    spent_deadline: Option<u64>,
}

impl<S: Stage> StageRunner<S> {
    /// Starts the process (see [`ProcessContext::start`]), builds the stage and opens its inbox.
    pub fn start(cfg: S::Config, common: &CommonArgs, args: &StageArgs) -> Result<Self, RunError> {
        let mut ctx = ProcessContext::start(S::ID.name(), common)?;
        // The inbox (an iceoryx2 Listener) is opened before the stage, which may publish at
        // once (the calibrator republishes its persisted calibration): once anything of this
        // process is visible, every port it owns exists, so a kill after that leaves nothing
        // a successor's dead-node clean-up cannot find (a SIGKILL while the listener was being
        // created left its `.event_mgmt` segment unowned: calib_restart, 1 of 60 runs).
        let inbox = Inbox::open(&ctx.node, S::WAKE)?;
        let stage = S::new(cfg, &mut Setup::new(&mut ctx)).map_err(|source| RunError::Setup {
            process: S::ID.name(),
            source,
        })?;
        let lockstep = if super::lockstep_requested(ctx.lockstep) {
            Some(Lockstep::stage(&ctx.node, S::ID)?)
        } else {
            None
        };
        tracing::info!(stage = S::ID.name(), lockstep = lockstep.is_some(), "ready");
        Ok(Self {
            ctx,
            inbox,
            stage,
            max_frames: args.max_frames,
            lockstep,
            spent_deadline: None,
        })
    }

    /// One wait (until input, the telemetry deadline or the stage's deadline) and everything
    /// then pending. Returns false when the process should end.
    pub fn step(&mut self) -> Result<bool, RunError> {
        if !self.ctx.running() {
            return Ok(false);
        }
        let now = monotonic_ns();
        let mut timeout = self.ctx.wait_timeout();
        if let Some(deadline) = self.stage.next_deadline_ns() {
            if deadline > now || self.spent_deadline != Some(deadline) {
                timeout = timeout.min(Duration::from_nanos(deadline.saturating_sub(now)));
            }
            if deadline <= now {
                self.spent_deadline = Some(deadline);
            }
        }
        self.inbox.wait(timeout.max(Duration::from_micros(50)))?;
        loop {
            // Input faster than the stage keeps this loop busy: telemetry (the supervisor's
            // heartbeat and counters) still goes out on time.
            if let Err(e) = self.ctx.telemetry.maybe_publish(monotonic_ns()) {
                tracing::warn!(error = %e, "telemetry publish failed");
            }
            let mut io = Io {
                ctx: &mut self.ctx,
                lockstep: self.lockstep.as_mut(),
            };
            let work = self
                .stage
                .process(&mut io)
                .map_err(|source| RunError::Process {
                    process: S::ID.name(),
                    source,
                })?;
            let processed = self.ctx.telemetry.counters.processed;
            if self.max_frames.is_some_and(|m| processed >= m) {
                self.ctx.node.request_shutdown();
                return Ok(false);
            }
            if work == Work::Idle {
                // Lockstep: the sources ended and every frame went through: done.
                if let Some(l) = self.lockstep.as_mut()
                    && l.pipeline_done()?
                {
                    tracing::info!("lockstep: all sources ended and the pipeline is empty");
                    return Ok(false);
                }
                return Ok(true);
            }
            if self.ctx.node.shutdown_requested() {
                return Ok(false);
            }
        }
    }

    /// Runs until shutdown, then [`StageRunner::finish`].
    pub fn run(mut self) -> Result<(), RunError> {
        let result = super::until_done(|| self.step());
        self.finish();
        result
    }

    /// Calls [`Stage::shutdown`] and sends the final telemetry sample.
    pub fn finish(mut self) {
        let mut io = Io {
            ctx: &mut self.ctx,
            lockstep: self.lockstep.as_mut(),
        };
        self.stage.shutdown(&mut io);
        if let Some(l) = self.lockstep.as_ref() {
            l.stage_finished();
        }
        drop(self.stage);
        self.ctx.finish();
    }

    /// The stage.
    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// The process context (node, telemetry).
    pub fn context(&self) -> &ProcessContext {
        &self.ctx
    }
}

/// Starts and runs the stage `S` until shutdown: what a stage process's `main` calls.
pub fn run_stage<S: Stage>(
    cfg: S::Config,
    common: &CommonArgs,
    args: &StageArgs,
) -> Result<(), RunError> {
    StageRunner::<S>::start(cfg, common, args)?.run()
}
