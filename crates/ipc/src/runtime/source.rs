//! [`Source`]: a process that produces frames, and its runner.

use shm_types::{FrameHeader, Stage as StageId, monotonic_ns, wall_ns};

use super::pacing::{DEFAULT_MAX_GAP_MS, Due, Pacer, Slept, sleep_until};
use super::ports::SourceOutput;
use super::{BoxError, Lockstep, RunError, Setup};
use crate::latency::LatencyId;
use crate::process::{CommonArgs, ProcessContext};

/// What a source reports about the frame it wrote into the loaned sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameInfo {
    /// Frame sequence number (gap-free per run unless frames were skipped).
    pub seq: u64,
    /// Monotonic time the frame was complete; 0 = the publish time.
    pub t_capture_ns: u64,
    /// Wall-clock (sensor/recording) time of the frame; 0 = the wall clock at publish.
    pub t_wall_ns: u64,
    /// Lockstep on a recording: the frame's recorded time (`meta.json`'s `t0_wall_ns +
    /// k·period` for radar, `camera.csv`'s `t_ns`), which may be 0. It orders the sources'
    /// turns and becomes `t_capture_ns` and `t_sensor_wall_ns`, as in `rcmot replay`. `None`:
    /// not a recording in lockstep (the turn key is `t_wall_ns`, else `due_ns`).
    pub t_recorded_ns: Option<u64>,
    /// `FrameHeader::FLAG_*` bits to add (incomplete, simulated, replayed).
    pub flags: u32,
    /// Monotonic time the frame is due (paced *ahead*: the runner waits until then); 0 = now.
    pub due_ns: u64,
    /// Frames skipped before this one (outage, lost in the network): counted as
    /// `dropped_overflow`, so a downstream stage's own loss is its count minus this one.
    pub skipped_frames: u64,
    /// Frames skipped because the source fell behind its schedule: counted as `dropped_late`.
    pub late_frames: u64,
    /// Bytes of this frame that are missing (zero-filled): `missing_bytes`, and the frame
    /// counts as `incomplete` when > 0 or flagged `FLAG_INCOMPLETE`.
    pub missing_bytes: u64,
}

/// Result of [`Source::produce`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Produced {
    /// A frame was written into the loan: publish it.
    Frame(FrameInfo),
    /// Nothing now (receive timeout, sensor outage): the loan is returned unsent.
    Nothing,
    /// End of input: the process ends.
    End,
}

/// A process that produces frames (radar ingest, camera). The source writes each frame straight
/// into the loaned shared-memory sample; the runner paces, stamps, sends and accounts.
pub trait Source: Sized {
    /// Configuration given to [`Source::new`].
    type Config;
    /// The output the frames are written into.
    type Output: SourceOutput;
    /// The stage (node name, stamp, telemetry name).
    const ID: StageId;

    /// Builds the source and opens its output on `setup.node()`.
    fn new(cfg: Self::Config, setup: &mut Setup<'_>) -> Result<(Self, Self::Output), BoxError>;

    /// Monotonic time before which the next frame need not be produced (0 = at once): the
    /// simulator renders as late as its render times allow. The runner sleeps until then.
    fn next_start_ns(&self) -> u64 {
        0
    }

    /// Writes the next frame into `loan` (payload and the type's own header fields; the runner
    /// sets `seq`, the stamps and the times of its [`FrameHeader`] from the returned
    /// [`FrameInfo`]). Must not allocate on the frame path.
    fn produce(
        &mut self,
        loan: &mut <Self::Output as SourceOutput>::Loan<'_>,
    ) -> Result<Produced, BoxError>;

    /// Called after a frame was sent, with its final header.
    fn published(&mut self, _frame: &FrameHeader) {}

    /// Input units the source itself refused so far (cumulative: forged or stray packets, bad
    /// rows); the runner reports them in `rejected` next to the frames its pacer refused.
    fn rejected(&self) -> u64 {
        0
    }

    /// Called once when the run ends.
    fn shutdown(&mut self) {}
}

/// Runner options of a source process (flatten into its clap struct).
#[derive(Debug, Clone, clap::Args)]
pub struct SourceArgs {
    /// Exit after this many published frames.
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Refuse (count as `rejected`, warn) a frame due more than this many milliseconds after
    /// the previous one, instead of sleeping until then (0 = no limit).
    #[arg(long, default_value_t = DEFAULT_MAX_GAP_MS)]
    pub max_gap_ms: u64,
}

impl Default for SourceArgs {
    fn default() -> Self {
        Self {
            max_frames: None,
            max_gap_ms: DEFAULT_MAX_GAP_MS,
        }
    }
}

/// Runs one [`Source`]: see the [module docs](super).
#[derive(Debug)]
pub struct SourceRunner<S: Source> {
    ctx: ProcessContext,
    source: S,
    output: S::Output,
    pacer: Pacer,
    /// Frames the pacer refused (`rejected` = this + [`Source::rejected`]).
    pacer_rejected: u64,
    max_frames: Option<u64>,
    lockstep: Option<Lockstep>,
    h_produce: LatencyId,
    h_age: LatencyId,
    h_late: LatencyId,
}

impl<S: Source> SourceRunner<S> {
    /// Starts the process, builds the source, registers `produce`, `age`, `late` and prepares
    /// (pre-faults) the output.
    pub fn start(cfg: S::Config, common: &CommonArgs, args: &SourceArgs) -> Result<Self, RunError> {
        let mut ctx = ProcessContext::start(S::ID.name(), common)?;
        let (source, output) =
            S::new(cfg, &mut Setup::new(&mut ctx)).map_err(|source| RunError::Setup {
                process: S::ID.name(),
                source,
            })?;
        output.prepare();
        let setup_err = |e: crate::latency::RegisterError| RunError::Setup {
            process: S::ID.name(),
            source: Box::new(e),
        };
        let lat = &mut ctx.telemetry.latency;
        let h_produce = lat.register("produce").map_err(setup_err)?;
        let h_age = lat.register("age").map_err(setup_err)?;
        let h_late = lat.register("late").map_err(setup_err)?;
        let lockstep = if super::lockstep_requested(ctx.lockstep) {
            Some(Lockstep::source(&ctx.node, S::ID)?)
        } else {
            None
        };
        tracing::info!(
            source = S::ID.name(),
            lockstep = lockstep.is_some(),
            max_gap_ms = args.max_gap_ms,
            "ready"
        );
        Ok(Self {
            ctx,
            source,
            output,
            pacer: Pacer::new(args.max_gap_ms.saturating_mul(1_000_000)),
            pacer_rejected: 0,
            max_frames: args.max_frames,
            lockstep,
            h_produce,
            h_age,
            h_late,
        })
    }

    /// Produces and publishes (at most) one frame. Returns false when the process should end.
    pub fn step(&mut self) -> Result<bool, RunError> {
        if !self.ctx.running() {
            return Ok(false);
        }
        let start_at = self.source.next_start_ns();
        if start_at > 0
            && self.lockstep.is_none()
            && sleep_until(&mut self.ctx, start_at) == Slept::Shutdown
        {
            return Ok(false);
        }
        let mut loan = match self.output.loan() {
            Ok(l) => l,
            Err(e) => {
                super::loan_failed(&mut self.ctx.telemetry, &e, 0);
                let retry_at = monotonic_ns() + 10_000_000;
                return Ok(sleep_until(&mut self.ctx, retry_at) == Slept::Due);
            }
        };
        let t0 = monotonic_ns();
        let produced = self.source.produce(&mut loan);
        self.ctx.telemetry.counters.rejected = self.pacer_rejected + self.source.rejected();
        let frame = match produced {
            Ok(Produced::Frame(f)) => f,
            Ok(Produced::Nothing) => return Ok(true),
            Ok(Produced::End) => {
                tracing::info!("end of input");
                return Ok(false);
            }
            Err(source) => {
                return Err(RunError::Process {
                    process: S::ID.name(),
                    source,
                });
            }
        };
        let counters = &mut self.ctx.telemetry.counters;
        counters.dropped_overflow += frame.skipped_frames;
        counters.dropped_late += frame.late_frames;
        let now = monotonic_ns();
        self.ctx
            .telemetry
            .latency
            .record(self.h_produce, now.saturating_sub(t0));
        match self.pacer.check(frame.due_ns, now) {
            Due::TooFar { gap_ns } => {
                self.pacer_rejected += 1;
                self.ctx.telemetry.counters.rejected += 1;
                tracing::warn!(
                    seq = frame.seq,
                    gap_s = gap_ns as f64 * 1e-9,
                    max_gap_s = self.pacer.max_gap_ns() as f64 * 1e-9,
                    "frame due too long after the previous one: refused (counted as rejected)"
                );
                return Ok(true);
            }
            Due::At(t) if self.lockstep.is_none() => {
                if t > now + self.pacer.max_gap_ns().max(1_000_000_000) {
                    tracing::warn!(
                        seq = frame.seq,
                        wait_s = (t - now) as f64 * 1e-9,
                        "first frame lies far in the future: waiting (heartbeat continues)"
                    );
                }
                if sleep_until(&mut self.ctx, t) == Slept::Shutdown {
                    return Ok(false);
                }
            }
            Due::At(_) | Due::Now => {}
        }
        if let Some(l) = self.lockstep.as_mut() {
            let key = match frame.t_recorded_ns {
                Some(t) => t,
                None if frame.t_wall_ns > 0 => frame.t_wall_ns,
                None => frame.due_ns,
            };
            if l.wait_turn(&mut self.ctx, key)? == Slept::Shutdown {
                return Ok(false);
            }
        }
        let t_pub = monotonic_ns();
        let h = S::Output::frame_mut(&mut loan);
        h.seq = frame.seq;
        let recorded = frame.t_recorded_ns.filter(|_| self.lockstep.is_some());
        h.t_capture_ns = match (recorded, frame.t_capture_ns) {
            // Lockstep: frames carry their recorded time, as in `rcmot replay`.
            (Some(t), _) => t,
            (None, 0) => t_pub,
            (None, t) => t,
        };
        h.t_sensor_wall_ns = match recorded {
            Some(t) => t,
            None if frame.t_wall_ns > 0 => frame.t_wall_ns,
            None => wall_ns(),
        };
        h.flags |= frame.flags;
        h.stamp(S::ID, t_pub);
        let header = *h;
        if let Err(e) = S::Output::send(loan) {
            self.ctx.telemetry.counters.errors += 1;
            tracing::warn!(error = %e, seq = frame.seq, "publish failed");
            return Ok(true);
        }
        let tel = &mut self.ctx.telemetry;
        tel.counters.produced += 1;
        tel.counters.processed += 1;
        if frame.missing_bytes > 0 || header.flags & FrameHeader::FLAG_INCOMPLETE != 0 {
            tel.counters.incomplete += 1;
            tel.counters.missing_bytes += frame.missing_bytes;
        }
        tel.latency.record(self.h_age, header.age_ns(t_pub));
        if frame.due_ns > 0 && self.lockstep.is_none() {
            tel.latency
                .record(self.h_late, t_pub.saturating_sub(frame.due_ns));
        }
        tracing::trace!(seq = frame.seq, "frame published");
        self.source.published(&header);
        if let Some(l) = self.lockstep.as_mut() {
            l.published(&header);
        }
        if self.max_frames.is_some_and(|m| tel.counters.produced >= m) {
            self.ctx.node.request_shutdown();
            return Ok(false);
        }
        Ok(true)
    }

    /// Runs until shutdown or end of input, then [`SourceRunner::finish`].
    pub fn run(mut self) -> Result<(), RunError> {
        let result = super::until_done(|| self.step());
        self.finish();
        result
    }

    /// Calls [`Source::shutdown`], tells lockstep peers this source is done and sends the final
    /// telemetry.
    pub fn finish(mut self) {
        self.source.shutdown();
        if let Some(l) = self.lockstep.as_mut() {
            l.finished();
        }
        drop(self.output);
        self.ctx.finish();
    }

    /// The source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The process context (node, telemetry).
    pub fn context(&self) -> &ProcessContext {
        &self.ctx
    }
}

/// Starts and runs the source `S` until shutdown or end of input: what a source process's
/// `main` calls.
pub fn run_source<S: Source>(
    cfg: S::Config,
    common: &CommonArgs,
    args: &SourceArgs,
) -> Result<(), RunError> {
    SourceRunner::<S>::start(cfg, common, args)?.run()
}
