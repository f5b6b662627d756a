//! Lockstep: the live pipeline on a recording, frame by frame, in sensor-time order, nothing
//! dropped or reordered (what makes "live equals replay" testable).
//!
//! Enabled by `--lockstep` or env [`LOCKSTEP_ENV`]`=1` (the supervisor sets it for every child
//! when the pipeline file says `[run] lockstep = true`). Two small value services carry
//! [`FrameHeader`]s:
//!
//! - [`service_names::LOCKSTEP_ACK`]: each *consumer* ([`CONSUMERS`]: calibrate and track, the
//!   last stages) publishes the header of every radar/camera input it has fully handled,
//!   stamped with its own stage.
//! - [`service_names::LOCKSTEP_TURN`]: each *source* ([`SOURCES`]) announces its next frame: `seq`
//!   = 1 + the seq of its last published frame (0 = none yet), `t_capture_ns` = the sensor time
//!   of the next frame (`u64::MAX` once it has ended).
//!
//! Every stage ([`STAGES`]) says hello on the ack service (an ack of no frame) once its inputs
//! are open; a source's first frame waits for all of them ([`JOIN_TIMEOUT`]), so no frame is
//! published before its consumers subscribed, and every stage hears every turn, the last included.
//!
//! A source publishes its next frame only when every consumer has acknowledged every frame
//! published so far by every source (the pipeline is empty) and its next frame is the earliest
//! of all sources' next frames (ties: camera first, as in replay). So exactly one frame is in flight, in the
//! order `rcmot replay` feeds its stages. Every wait is bounded ([`LOCKSTEP_TIMEOUT`]: then a
//! warning and the frame goes anyway) and shutdown-aware, and telemetry keeps flowing.
//! In lockstep the sources do not sleep until frame times, and frames carry their recorded
//! time as `t_capture_ns` (as in replay): latencies measured in lockstep are meaningless.

use std::time::{Duration, Instant};

use shm_types::{FrameHeader, ServiceSizing, Stage, service_names};

use super::pacing::Slept;
use crate::node::IpcNode;
use crate::process::ProcessContext;
use crate::service::{
    Inbox, OpenError, PublishError, ReceiveError, ValuePublisher, ValueSubscriber, WaitError,
};

/// Environment variable that turns lockstep on (`1`, `true`).
pub const LOCKSTEP_ENV: &str = "RCMOT_LOCKSTEP";
/// The stages that acknowledge consumed frames.
pub const CONSUMERS: [Stage; 2] = [Stage::Calibrate, Stage::Track];
/// Every stage of the lockstep pipeline: each says hello on the ack service once its inputs
/// are open, and a source publishes its first frame only after all of them did (or
/// [`JOIN_TIMEOUT`] passed), so no frame goes out before its consumers subscribed.
pub const STAGES: [Stage; 4] = [
    Stage::RadarFft,
    Stage::RadarDetect,
    Stage::Calibrate,
    Stage::Track,
];
/// The sources that take turns.
/// Order breaks ties of equal sensor time: camera first, as `rcmot replay` feeds camera frames
/// up to and including a radar frame's time before it.
pub const SOURCES: [Stage; 2] = [Stage::CameraDetect, Stage::RadarIngest];
/// Longest wait for a turn (or a peer's acknowledgement) before going on anyway, with a
/// warning: a bound against a dead peer, never a pacing element — a peer that is merely slow
/// (a loaded machine: a calibration estimate took seconds under CI load) must not be passed, or
/// the run stops being the recording's exact replay.
pub const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a source waits, before its first frame, for every stage ([`STAGES`]) and the other
/// sources to appear (the supervisor starts the processes one after another; `radar_fft`
/// pre-faults 160 MiB before it subscribes, which takes seconds on a loaded machine).
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(30);

/// Sizing of the two lockstep services (tiny values; every peer may have a few queued).
/// Publishers: the four stages (acks, hellos), the two sources (turns).
/// Subscribers: both sources and the four stages watch acks and turns.
pub const LOCKSTEP_SIZING: ServiceSizing = ServiceSizing {
    max_publishers: 6,
    max_subscribers: 8,
    subscriber_max_buffer_size: 16,
    subscriber_max_borrowed_samples: 1,
    history_size: 1,
    max_loaned_samples: 1,
    max_nodes: 12,
};

/// True when lockstep is requested by the flag or by [`LOCKSTEP_ENV`].
pub fn lockstep_requested(flag: bool) -> bool {
    flag || std::env::var(LOCKSTEP_ENV)
        .map(|v| matches!(v.trim(), "1" | "true" | "yes"))
        .unwrap_or(false)
}

/// Errors of the lockstep services.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// A lockstep service could not be opened.
    #[error("lockstep: {0}")]
    Open(#[from] OpenError),
    /// Publishing an ack or a turn failed.
    #[error("lockstep: {0}")]
    Publish(#[from] PublishError),
    /// Receiving failed.
    #[error("lockstep: {0}")]
    Receive(#[from] ReceiveError),
    /// Waiting failed.
    #[error("lockstep: {0}")]
    Wait(#[from] WaitError),
}

/// `t_capture_ns` of a consumer's *finished* marker (an ack of no frame, sent after its
/// `shutdown`: e.g. calibrate's last estimate from `flush` is out).
const FINISHED: u64 = u64::MAX;

fn source_index(frame: &FrameHeader) -> Option<usize> {
    SOURCES.iter().position(|s| frame.stamp_of(*s).is_some())
}

/// The stage ([`STAGES`] index) that published the ack or hello `a`: the only stage stamp on
/// it (an ack of a frame also carries the stamps of the stages before it).
fn acking_stage(a: &FrameHeader) -> Option<usize> {
    STAGES.iter().rposition(|s| a.stamp_of(*s).is_some())
}

/// Counts one ack in `acked[consumer][source]` (1 + highest seq); returns the index in
/// [`STAGES`] of the stage it came from (also for a hello, an ack of no frame).
fn record_ack(
    acked: &mut [[u64; SOURCES.len()]; CONSUMERS.len()],
    a: &FrameHeader,
) -> Option<usize> {
    let stage = acking_stage(a)?;
    if let (Some(c), Some(src)) = (
        CONSUMERS.iter().position(|c| *c == STAGES[stage]),
        source_index(a),
    ) {
        let v = &mut acked[c][src];
        *v = (*v).max(a.seq + 1);
    }
    Some(stage)
}

/// One process's side of lockstep: a consumer's ack publisher, or a source's turn taking.
#[derive(Debug)]
pub struct Lockstep {
    me: Stage,
    /// A stage's hello (and, for a consumer, ack) publisher; kept for the whole run so its
    /// history (the hello) reaches a source that subscribes later.
    ack_out: Option<ValuePublisher<FrameHeader>>,
    /// `me` is one of [`CONSUMERS`].
    consumer: bool,
    peer: Option<PeerSide>,
    source: Option<SourceSide>,
}

/// A stage's view of the acks and turns: a consumer waits for the consumers listed before it
/// (track waits for calibrate, so a calibration estimated from frame k is applied after frame
/// k, as in replay), and every stage ends once the sources ended and the pipeline is empty.
#[derive(Debug)]
struct PeerSide {
    ack_in: ValueSubscriber<FrameHeader>,
    turn_in: ValueSubscriber<FrameHeader>,
    inbox: Inbox,
    /// `acked[consumer][source]`: 1 + highest acknowledged seq.
    acked: [[u64; SOURCES.len()]; CONSUMERS.len()],
    /// Every source's latest announcement: (1 + last published seq, next sensor time).
    turns: [Option<(u64, u64)>; SOURCES.len()],
    /// Which consumers sent their finished marker.
    finished: [bool; CONSUMERS.len()],
}

impl PeerSide {
    fn open(node: &IpcNode) -> Result<Self, LockstepError> {
        Ok(Self {
            ack_in: ValueSubscriber::open(node, service_names::LOCKSTEP_ACK, &LOCKSTEP_SIZING)?,
            turn_in: ValueSubscriber::open(node, service_names::LOCKSTEP_TURN, &LOCKSTEP_SIZING)?,
            inbox: Inbox::open(node, &[service_names::LOCKSTEP_ACK])?,
            acked: [[0; SOURCES.len()]; CONSUMERS.len()],
            turns: [None; SOURCES.len()],
            finished: [false; CONSUMERS.len()],
        })
    }

    fn drain(&mut self) -> Result<(), LockstepError> {
        while let Some(a) = self.ack_in.receive()? {
            let stage = record_ack(&mut self.acked, &a);
            if source_index(&a).is_none() && a.t_capture_ns == FINISHED {
                let consumer = stage.and_then(|s| CONSUMERS.iter().position(|c| *c == STAGES[s]));
                if let Some(c) = consumer {
                    self.finished[c] = true;
                }
            }
        }
        while let Some(t) = self.turn_in.receive()? {
            if let Some(i) = source_index(&t) {
                self.turns[i] = Some((t.seq, t.t_capture_ns));
            }
        }
        Ok(())
    }
}

#[derive(Debug)]
struct SourceSide {
    index: usize,
    turn_out: ValuePublisher<FrameHeader>,
    turn_in: ValueSubscriber<FrameHeader>,
    ack_in: ValueSubscriber<FrameHeader>,
    inbox: Inbox,
    /// `acked[consumer][source]`: 1 + highest acknowledged seq.
    acked: [[u64; SOURCES.len()]; CONSUMERS.len()],
    /// Every source's latest announcement: (1 + last published seq, next sensor time).
    turns: [Option<(u64, u64)>; SOURCES.len()],
    /// Which stages ([`STAGES`]) were heard of (hello or ack).
    stages_seen: [bool; STAGES.len()],
    started: Instant,
    first_turn_done: bool,
}

impl Lockstep {
    /// The stage side of `me` (call it once the stage's inputs are open): every stage says
    /// hello and watches for the end of the run; a consumer ([`CONSUMERS`]: calibrate, track)
    /// also acknowledges frames.
    pub fn stage(node: &IpcNode, me: Stage) -> Result<Self, LockstepError> {
        let peer = Some(PeerSide::open(node)?);
        let out = ValuePublisher::open(node, service_names::LOCKSTEP_ACK, &LOCKSTEP_SIZING)?;
        // Hello: an ack of no frame tells the sources this stage is up (history 1 delivers
        // it, or a later ack, to a source that starts after it).
        let mut hello = FrameHeader::default();
        hello.stamp(me, 1);
        out.publish_copy(&hello)?;
        Ok(Self {
            me,
            ack_out: Some(out),
            consumer: CONSUMERS.contains(&me),
            peer,
            source: None,
        })
    }

    /// Stage: true once every source announced its end and every frame any source published
    /// was acknowledged by every consumer: nothing is left in the pipeline, the stage ends.
    pub fn pipeline_done(&mut self) -> Result<bool, LockstepError> {
        let Some(p) = self.peer.as_mut() else {
            return Ok(false);
        };
        // iceoryx2 hands a publisher's history (the hello) to a subscriber that appeared
        // after it only when the publisher looks for new connections: a source that started
        // late still hears every stage (a stage that publishes nothing else, e.g. the FFT).
        if let Some(out) = &self.ack_out {
            out.update_connections();
        }
        p.drain()?;
        let done = p.turns.iter().enumerate().all(|(i, t)| {
            t.is_some_and(|(published, next)| {
                next == u64::MAX && p.acked.iter().all(|per_source| per_source[i] >= published)
            })
        });
        Ok(done)
    }

    /// The source side of `me` (radar ingest, camera).
    pub fn source(node: &IpcNode, me: Stage) -> Result<Self, LockstepError> {
        let index = SOURCES.iter().position(|s| *s == me).unwrap_or(0);
        let turn_out = ValuePublisher::open(node, service_names::LOCKSTEP_TURN, &LOCKSTEP_SIZING)?;
        let turn_in = ValueSubscriber::open(node, service_names::LOCKSTEP_TURN, &LOCKSTEP_SIZING)?;
        let ack_in = ValueSubscriber::open(node, service_names::LOCKSTEP_ACK, &LOCKSTEP_SIZING)?;
        let inbox = Inbox::open(
            node,
            &[service_names::LOCKSTEP_ACK, service_names::LOCKSTEP_TURN],
        )?;
        Ok(Self {
            me,
            ack_out: None,
            consumer: false,
            peer: None,
            source: Some(SourceSide {
                index,
                turn_out,
                turn_in,
                ack_in,
                inbox,
                acked: [[0; SOURCES.len()]; CONSUMERS.len()],
                turns: [None; SOURCES.len()],
                stages_seen: [false; STAGES.len()],
                started: Instant::now(),
                first_turn_done: false,
            }),
        })
    }

    /// Consumer: acknowledges the input frame `frame` (a failure is logged: the source's
    /// bounded wait covers it).
    pub fn ack(&self, frame: &FrameHeader) {
        let Some(out) = self.ack_out.as_ref().filter(|_| self.consumer) else {
            return;
        };
        let mut h = *frame;
        h.stamp(self.me, 1);
        if let Err(e) = out.publish_copy(&h) {
            tracing::warn!(error = %e, seq = frame.seq, "lockstep ack failed");
        }
    }

    /// Consumer: waits until the consumer `peer` acknowledged `frame` (bounded by
    /// [`LOCKSTEP_TIMEOUT`], shutdown-aware, heartbeat flowing).
    pub fn await_peer(
        &mut self,
        ctx: &mut ProcessContext,
        peer: Stage,
        frame: &FrameHeader,
    ) -> Result<Slept, LockstepError> {
        let (Some(p), Some(c), Some(src)) = (
            self.peer.as_mut(),
            CONSUMERS.iter().position(|c| *c == peer),
            source_index(frame),
        ) else {
            return Ok(Slept::Due);
        };
        let start = Instant::now();
        loop {
            p.drain()?;
            if p.acked[c][src] > frame.seq {
                return Ok(Slept::Due);
            }
            if !ctx.running() {
                return Ok(Slept::Shutdown);
            }
            if start.elapsed() >= LOCKSTEP_TIMEOUT {
                tracing::warn!(
                    seq = frame.seq,
                    peer = peer.name(),
                    "lockstep: no ack from the peer within the timeout"
                );
                return Ok(Slept::Due);
            }
            p.inbox
                .wait(ctx.wait_timeout().min(Duration::from_millis(20)))?;
        }
    }

    /// Consumer: its `shutdown` is done (what it publishes last is out): tells the consumers
    /// after it ([`Lockstep::await_finished`]).
    pub fn stage_finished(&self) {
        let Some(out) = self.ack_out.as_ref().filter(|_| self.consumer) else {
            return;
        };
        let mut h = FrameHeader {
            t_capture_ns: FINISHED,
            ..FrameHeader::default()
        };
        h.stamp(self.me, 1);
        if let Err(e) = out.publish_copy(&h) {
            tracing::warn!(error = %e, "lockstep: announcing the finish failed");
        }
    }

    /// Consumer: waits until the consumer `peer` finished its shutdown (bounded by
    /// [`LOCKSTEP_TIMEOUT`], shutdown-aware, heartbeat flowing): track applies calibrate's last
    /// estimate before its last steps, as `rcmot replay` does after `flush`.
    pub fn await_finished(
        &mut self,
        ctx: &mut ProcessContext,
        peer: Stage,
    ) -> Result<Slept, LockstepError> {
        let (Some(p), Some(c)) = (
            self.peer.as_mut(),
            CONSUMERS.iter().position(|c| *c == peer),
        ) else {
            return Ok(Slept::Due);
        };
        let start = Instant::now();
        loop {
            p.drain()?;
            if p.finished[c] {
                return Ok(Slept::Due);
            }
            if !ctx.running() {
                return Ok(Slept::Shutdown);
            }
            if start.elapsed() >= LOCKSTEP_TIMEOUT {
                tracing::warn!(
                    peer = peer.name(),
                    "lockstep: the peer did not finish within the timeout"
                );
                return Ok(Slept::Due);
            }
            p.inbox
                .wait(ctx.wait_timeout().min(Duration::from_millis(20)))?;
        }
    }

    /// Source: waits until it is this source's turn to publish a frame with sensor time `key`
    /// (see the module docs). Bounded by [`LOCKSTEP_TIMEOUT`]; heartbeat continues.
    pub fn wait_turn(
        &mut self,
        ctx: &mut ProcessContext,
        key: u64,
    ) -> Result<Slept, LockstepError> {
        let Some(s) = self.source.as_mut() else {
            return Ok(Slept::Due);
        };
        let mine = s.turns[s.index].map_or(0, |t| t.0);
        s.announce(mine, key)?;
        let start = Instant::now();
        loop {
            if !ctx.running() {
                return Ok(Slept::Shutdown);
            }
            s.drain()?;
            if s.my_turn(key) {
                s.first_turn_done = true;
                return Ok(Slept::Due);
            }
            if start.elapsed() >= LOCKSTEP_TIMEOUT {
                // Published anyway: the join is over (a missing stage is not waited for again).
                s.first_turn_done = true;
                tracing::warn!(
                    source = self.me.name(),
                    key,
                    acked = ?s.acked,
                    turns = ?s.turns,
                    "lockstep: no turn within the timeout; publishing anyway"
                );
                return Ok(Slept::Due);
            }
            s.inbox
                .wait(ctx.wait_timeout().min(Duration::from_millis(20)))?;
        }
    }

    /// Source: the frame with header `frame` was published.
    pub fn published(&mut self, frame: &FrameHeader) {
        if let Some(s) = self.source.as_mut() {
            let next = s.turns[s.index].map_or(u64::MAX, |t| t.1);
            s.turns[s.index] = Some((frame.seq + 1, next));
        }
    }

    /// Source: no frame will come again.
    pub fn finished(&mut self) {
        if let Some(s) = self.source.as_mut() {
            let mine = s.turns[s.index].map_or(0, |t| t.0);
            if let Err(e) = s.announce(mine, u64::MAX) {
                tracing::warn!(error = %e, "lockstep: announcing the end failed");
            }
        }
    }
}

impl SourceSide {
    fn announce(&mut self, published: u64, key: u64) -> Result<(), LockstepError> {
        self.turns[self.index] = Some((published, key));
        let mut h = FrameHeader {
            seq: published,
            t_capture_ns: key,
            ..FrameHeader::default()
        };
        h.stamp(SOURCES[self.index], 1);
        self.turn_out.publish_copy(&h)?;
        Ok(())
    }

    fn drain(&mut self) -> Result<(), LockstepError> {
        while let Some(t) = self.turn_in.receive()? {
            if let Some(i) = source_index(&t).filter(|i| *i != self.index) {
                self.turns[i] = Some((t.seq, t.t_capture_ns));
            }
        }
        while let Some(a) = self.ack_in.receive()? {
            if let Some(stage) = record_ack(&mut self.acked, &a) {
                self.stages_seen[stage] = true;
            }
        }
        Ok(())
    }

    fn my_turn(&self, key: u64) -> bool {
        let joining = !self.first_turn_done && self.started.elapsed() < JOIN_TIMEOUT;
        if joining && self.stages_seen.iter().any(|seen| !seen) {
            return false;
        }
        // Every published frame of every source consumed by every consumer.
        for (i, turn) in self.turns.iter().enumerate() {
            let Some((published, _)) = turn else { continue };
            if self
                .acked
                .iter()
                .any(|per_source| per_source[i] < *published)
            {
                return false;
            }
        }
        // The earliest next frame of all sources (ties: the lower index, camera first); a
        // source not heard of yet is waited for (up to JOIN_TIMEOUT) before the first frame.
        for (i, turn) in self.turns.iter().enumerate() {
            if i == self.index {
                continue;
            }
            match turn {
                Some((_, other)) => {
                    if *other < key || (*other == key && i < self.index) {
                        return false;
                    }
                }
                None => {
                    if joining {
                        return false;
                    }
                }
            }
        }
        true
    }
}
