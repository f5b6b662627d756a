//! The node runtime: one runner for every rcmot process.
//!
//! A process is either a [`Source`] (produces frames: radar ingest, camera) or a [`Stage`]
//! (inputs → outputs: FFT, detection, calibration, tracking). Both follow the same lifecycle,
//! `new(cfg)` → `process`/`produce` per frame → `shutdown`, and the runner owns everything
//! around it:
//!
//! - start-up: pinning, `mlockall`, the node, cleanup of dead nodes, telemetry
//!   ([`ProcessContext::start`]);
//! - waiting: one [`Inbox`] on the stage's wake service, bounded by the telemetry deadline and
//!   the stage's own [`Stage::next_deadline_ns`]; telemetry (the heartbeat the supervisor's
//!   stall detection reads) is sent at its period whatever the process is doing, also while a
//!   source sleeps until a far frame time ([`sleep_until`]);
//! - input bookkeeping: [`ValueInput`] / [`SliceInput`] count every receive, sequence gaps and
//!   hop latency ([`crate::InputPort`]);
//! - for sources: loan → `produce` in place → pacing (one [`sleep_until`], a [`Pacer`] that
//!   refuses a jump of more than `--max-gap-ms`) → stamp → send, with the `produce`, `age` and
//!   `late` histograms and the `produced`, `dropped_*`, `incomplete`, `missing_bytes`,
//!   `rejected` counters;
//! - lockstep on recordings ([`lockstep`]): a source publishes its next frame only after the
//!   last stages consumed the previous one, in sensor-time order across sources;
//! - termination: SIGINT/SIGTERM, `--max-frames`, end of input; the final telemetry sample.
//!
//! The zero-copy paths stay zero-copy: a stage gets `&` of the received sample and writes into
//! loaned outputs; a source writes straight into the loaned sample. The runner's per-frame work
//! allocates nothing (`tests/runtime_alloc.rs`).
//!
//! ```no_run
//! use rcmot_ipc::runtime::{self, BoxError, Io, Setup, Stage, StageArgs, ValueInput, Work};
//! use rcmot_ipc::CommonArgs;
//! use shm_types::{RadarDetections, ServiceSizing, Stage as Id, service_names as names};
//!
//! /// Counts radar detections.
//! struct Count { input: ValueInput<RadarDetections>, seen: u64 }
//!
//! impl Stage for Count {
//!     type Config = ();
//!     const ID: Id = Id::Track;
//!     const WAKE: &'static [&'static str] = &[names::RADAR_DETECTIONS];
//!     fn new(_: (), setup: &mut Setup<'_>) -> Result<Self, BoxError> {
//!         let input = setup.value_input(names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS,
//!                                       "hop.radar", Id::RadarDetect)?;
//!         Ok(Self { input, seen: 0 })
//!     }
//!     fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
//!         let Some((dets, _t_rx)) = self.input.receive(io.telemetry())? else {
//!             return Ok(Work::Idle);
//!         };
//!         self.seen += u64::from(dets.count);
//!         io.counters().processed += 1;
//!         Ok(Work::Done)
//!     }
//! }
//!
//! runtime::run_stage::<Count>((), &CommonArgs::default(), &StageArgs::default()).unwrap();
//! ```

pub mod lockstep;
pub mod pacing;
pub mod ports;
mod source;
mod stage;

pub use lockstep::{LOCKSTEP_ENV, Lockstep, LockstepError, lockstep_requested};
pub use pacing::{DEFAULT_MAX_GAP_MS, Due, Pacer, Slept, sleep_until, sleep_until_ns};
pub use ports::{
    Framed, Received, SliceInput, SourceOutput, ValueInput, loan_failed, stamp_and_send,
};
pub use source::{FrameInfo, Produced, Source, SourceArgs, SourceRunner, run_source};
pub use stage::Stage;
pub use stage::{StageArgs, StageRunner, Work, run_stage};

use shm_types::{ServiceSizing, Stage as StageId};

use crate::latency::{LatencyId, LatencySet, RegisterError};
use crate::node::IpcNode;
use crate::process::{ProcessContext, StartError};
use crate::service::{OpenError, Pod, SliceSubscriber, ValueSubscriber, WaitError};
use crate::stats::{InputPort, StageCounters};
use crate::telemetry::TelemetryPublisher;

/// Calls `step` until it returns false (the process should end) or fails: the loop of both
/// runners' `run`.
fn until_done(mut step: impl FnMut() -> Result<bool, RunError>) -> Result<(), RunError> {
    while step()? {}
    Ok(())
}

/// The error type of the trait methods a process implements ([`Stage`], [`Source`]): any error
/// converts into it with `?` (an `anyhow::Error` too).
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Errors of running a process ([`run_stage`], [`run_source`]).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Node, telemetry or pinning set-up failed.
    #[error(transparent)]
    Start(#[from] StartError),
    /// The inbox or another runtime-owned service could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Waiting on the inbox failed.
    #[error(transparent)]
    Wait(#[from] WaitError),
    /// The lockstep services failed.
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
    /// The process's `new` failed (configuration, model, ports).
    #[error("{process}: setting up: {source}")]
    Setup {
        /// Process (stage) name.
        process: &'static str,
        /// The cause.
        source: BoxError,
    },
    /// The process's `process`/`produce` failed; the process ends with this reason and the
    /// supervisor decides about a restart.
    #[error("{process}: {source}")]
    Process {
        /// Process (stage) name.
        process: &'static str,
        /// The cause.
        source: BoxError,
    },
}

/// What a [`Stage`] or [`Source`] gets in `new`: the node to open its ports on, and the latency
/// histograms (registered in the order the supervisor report lists them).
#[derive(Debug)]
pub struct Setup<'a> {
    ctx: &'a mut ProcessContext,
}

impl<'a> Setup<'a> {
    pub(crate) fn new(ctx: &'a mut ProcessContext) -> Self {
        Self { ctx }
    }

    /// The process's node.
    pub fn node(&self) -> &IpcNode {
        &self.ctx.node
    }

    /// The latency histograms.
    pub fn latency(&mut self) -> &mut LatencySet {
        &mut self.ctx.telemetry.latency
    }

    /// Registers the histogram `name`.
    pub fn histogram(&mut self, name: &'static str) -> Result<LatencyId, RegisterError> {
        self.ctx.telemetry.latency.register(name)
    }

    /// Opens a value input on `service` whose hop latency (`upstream`'s publish stamp →
    /// received) goes into the histogram `hop` (registered now).
    pub fn value_input<T: Pod + Framed>(
        &mut self,
        service: &str,
        sizing: &ServiceSizing,
        hop: &'static str,
        upstream: StageId,
    ) -> Result<ValueInput<T>, BoxError> {
        let subscriber = ValueSubscriber::open(&self.ctx.node, service, sizing)?;
        let port = InputPort::register(&mut self.ctx.telemetry.latency, hop, upstream)?;
        Ok(ValueInput::new(subscriber, port))
    }

    /// Opens a slice input (see [`Setup::value_input`]).
    pub fn slice_input<T: Pod, H: Pod + Framed>(
        &mut self,
        service: &str,
        sizing: &ServiceSizing,
        hop: &'static str,
        upstream: StageId,
    ) -> Result<SliceInput<T, H>, BoxError> {
        let subscriber = SliceSubscriber::open(&self.ctx.node, service, sizing)?;
        let port = InputPort::register(&mut self.ctx.telemetry.latency, hop, upstream)?;
        Ok(SliceInput::new(subscriber, port))
    }

    /// Whether the run is in lockstep mode (see [`lockstep`]).
    pub fn lockstep(&self) -> bool {
        lockstep_requested(self.ctx.lockstep)
    }
}

/// What [`Stage::process`] gets: the telemetry (counters, histograms) and the node.
#[derive(Debug)]
pub struct Io<'a> {
    ctx: &'a mut ProcessContext,
    lockstep: Option<&'a mut Lockstep>,
}

impl<'a> Io<'a> {
    /// Counters and histograms.
    pub fn telemetry(&mut self) -> &mut TelemetryPublisher {
        &mut self.ctx.telemetry
    }

    /// The cumulative frame counters.
    pub fn counters(&mut self) -> &mut StageCounters {
        &mut self.ctx.telemetry.counters
    }

    /// Records `ns` into histogram `id`.
    pub fn record(&mut self, id: LatencyId, ns: u64) {
        self.ctx.telemetry.latency.record(id, ns);
    }

    /// The process's node.
    pub fn node(&self) -> &IpcNode {
        &self.ctx.node
    }

    /// In lockstep mode, tells the sources that the input frame `frame` was consumed (a last
    /// stage calls it after handling each radar and camera frame); no-op otherwise.
    pub fn consumed(&mut self, frame: &shm_types::FrameHeader) {
        if let Some(l) = self.lockstep.as_deref() {
            l.ack(frame);
        }
    }

    /// In lockstep mode, waits (bounded, shutdown-aware, heartbeat flowing) until the consumer
    /// `peer` (listed before this one in [`lockstep::CONSUMERS`]) acknowledged `frame`; no-op
    /// otherwise.
    pub fn await_consumed_by(&mut self, peer: StageId, frame: &shm_types::FrameHeader) {
        if let Some(Err(e)) = self
            .lockstep
            .as_deref_mut()
            .map(|l| l.await_peer(self.ctx, peer, frame))
        {
            tracing::warn!(error = %e, "lockstep: waiting for {} failed", peer.name());
        }
    }

    /// In lockstep mode, from a consumer's [`Stage::shutdown`]: waits (bounded, shutdown-aware)
    /// until the consumer `peer` (listed before this one in [`lockstep::CONSUMERS`]) finished
    /// its own shutdown, so what it published last can be received; no-op otherwise.
    pub fn await_finished_by(&mut self, peer: StageId) {
        if let Some(Err(e)) = self
            .lockstep
            .as_deref_mut()
            .map(|l| l.await_finished(self.ctx, peer))
        {
            tracing::warn!(error = %e, "lockstep: waiting for {} to finish failed", peer.name());
        }
    }

    /// True in lockstep mode.
    pub fn lockstep(&self) -> bool {
        self.lockstep.is_some()
    }
}
