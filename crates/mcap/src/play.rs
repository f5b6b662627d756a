//! Playback: the rcmot channels of a [`Recording`] republished into iceoryx2 (`rcmot play`),
//! byte for byte, in log-time order, with the recorded timing ([`Pacing::Recorded`], scaled by
//! a speed), as fast as possible, or in lockstep ([`Pacing::Lockstep`]): playback then takes the
//! two source roles of `rcmot_ipc::runtime::lockstep` (camera detections as `camera_detect`,
//! radar detections as the radar chain) and publishes each detection frame only after the last
//! stages (`calibrate`, `track`) consumed the previous one, so those processes see exactly
//! the recorded inputs in sensor-time order, nothing dropped.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use rcmot_ipc::runtime::lockstep::{
    CONSUMERS, JOIN_TIMEOUT, LOCKSTEP_SIZING, LOCKSTEP_TIMEOUT, SOURCES,
};
use rcmot_ipc::{
    Inbox, IpcNode, OpenError, Pod, ProcessContext, SlicePublisher, ValuePublisher, ValueSubscriber,
};
use shm_types::{
    AdcHeader, C32, CI16, Calibration, CameraDetections, CameraFrameHeader, FrameHeader,
    RadCubeHeader, RadarDetections, ServiceSizing, Stage, TelemetryHeader, Tracks,
};

use crate::RcmotChannel;
use crate::channels::{copy_into_slice, copy_into_value, read_value};
use crate::read::Recording;

/// How playback is timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// The recorded log-time intervals divided by `speed`.
    Recorded {
        /// 1 = real time, 2 = twice as fast.
        speed: f64,
    },
    /// No waiting.
    AsFastAsPossible,
    /// Detection frames only after the consumers acknowledged the previous one; with a
    /// `speed`, also not before their recorded sensor time divided by it (so that observers
    /// of the consumers' output — the supervisor's tracks log, a recorder, the viewer, with
    /// their bounded queues — keep up; unpaced, a recording plays at thousands of frames per
    /// second).
    Lockstep {
        /// `None`: as fast as the consumers acknowledge.
        speed: Option<f64>,
    },
}

/// Errors of playback.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    /// A publisher could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The lockstep services failed.
    #[error("lockstep: {0}")]
    Lockstep(String),
    /// Publishing failed.
    #[error("publishing on {service}: {reason}")]
    Publish {
        /// The service.
        service: &'static str,
        /// The cause.
        reason: String,
    },
}

/// What playback published.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlaySummary {
    /// Messages per service.
    pub published: BTreeMap<&'static str, u64>,
    /// Messages not published (a payload larger than the service's slices, shutdown).
    pub skipped: u64,
}

trait Republish {
    fn publish(&self, data: &[u8]) -> Result<bool, String>;
}

struct ValuePub<T: Pod>(ValuePublisher<T>);
struct SlicePub<T: Pod, H: Pod>(SlicePublisher<T, H>);

impl<T: Pod> Republish for ValuePub<T> {
    fn publish(&self, data: &[u8]) -> Result<bool, String> {
        let mut loan = self.0.loan().map_err(|e| e.to_string())?;
        if !copy_into_value(loan.payload_mut(), data) {
            return Ok(false);
        }
        loan.send().map(|_| true).map_err(|e| e.to_string())
    }
}

impl<T: Pod, H: Pod> Republish for SlicePub<T, H> {
    fn publish(&self, data: &[u8]) -> Result<bool, String> {
        let hb = size_of::<H>();
        let (Some(header), Some(payload)) = (read_value::<H>(data), data.get(hb..)) else {
            return Ok(false);
        };
        let n = payload.len() / size_of::<T>().max(1);
        if n > self.0.max_len() {
            return Ok(false);
        }
        let mut loan = self.0.loan(n).map_err(|e| e.to_string())?;
        *loan.header_mut() = header;
        if copy_into_slice(loan.payload_mut(), payload).is_none() {
            return Ok(false);
        }
        loan.send().map(|_| true).map_err(|e| e.to_string())
    }
}

fn value_pub<T: Pod>(node: &IpcNode, ch: RcmotChannel) -> Result<Box<dyn Republish>, OpenError> {
    let sizing = ServiceSizing::for_service(ch.service());
    Ok(Box::new(ValuePub(ValuePublisher::<T>::open(
        node,
        ch.service(),
        &sizing,
    )?)))
}

fn slice_pub<T: Pod, H: Pod>(
    node: &IpcNode,
    ch: RcmotChannel,
    max_len: usize,
) -> Result<Box<dyn Republish>, OpenError> {
    let sizing = ServiceSizing::for_service(ch.service());
    Ok(Box::new(SlicePub(SlicePublisher::<T, H>::open(
        node,
        ch.service(),
        &sizing,
        max_len.max(1),
    )?)))
}

fn open_pub(
    node: &IpcNode,
    ch: RcmotChannel,
    max_bytes: usize,
) -> Result<Box<dyn Republish>, OpenError> {
    let l = ch.layout();
    let max_len = max_bytes.saturating_sub(l.header_bytes) / l.element_bytes.max(1);
    match ch {
        RcmotChannel::Adc => slice_pub::<CI16, AdcHeader>(node, ch, max_len),
        RcmotChannel::Rad => slice_pub::<C32, RadCubeHeader>(node, ch, max_len),
        RcmotChannel::RaPower => slice_pub::<f32, RadCubeHeader>(node, ch, max_len),
        RcmotChannel::RadarDetections => value_pub::<RadarDetections>(node, ch),
        RcmotChannel::CameraDetections => value_pub::<CameraDetections>(node, ch),
        RcmotChannel::Calibration => value_pub::<Calibration>(node, ch),
        RcmotChannel::TracksFusion | RcmotChannel::TracksRadar | RcmotChannel::TracksCamera => {
            value_pub::<Tracks>(node, ch)
        }
        RcmotChannel::Telemetry => slice_pub::<u8, TelemetryHeader>(node, ch, max_len),
        RcmotChannel::CameraFrames => slice_pub::<u8, CameraFrameHeader>(node, ch, max_len),
    }
}

/// The lockstep source role of a channel (`None`: not gated).
fn lockstep_role(ch: RcmotChannel) -> Option<Stage> {
    match ch {
        RcmotChannel::CameraDetections => Some(Stage::CameraDetect),
        RcmotChannel::RadarDetections => Some(Stage::RadarIngest),
        _ => None,
    }
}

/// Republishes the rcmot channels `channels` (all recorded ones when empty) of `rec` on
/// `ctx`'s node; stops early on a shutdown request (SIGINT/SIGTERM).
pub fn play(
    ctx: &mut ProcessContext,
    rec: &Recording,
    channels: &[RcmotChannel],
    pacing: Pacing,
) -> Result<PlaySummary, PlayError> {
    let wanted = |c: RcmotChannel| channels.is_empty() || channels.contains(&c);
    let mut pubs: BTreeMap<u16, (RcmotChannel, Box<dyn Republish>)> = BTreeMap::new();
    for info in rec.channels().values() {
        let Some(ch) = info.rcmot.filter(|c| wanted(*c)) else {
            continue;
        };
        let max = rec
            .messages()
            .iter()
            .filter(|m| m.channel == info.id)
            .map(|m| rec.data(m).len())
            .max()
            .unwrap_or(0);
        pubs.insert(info.id, (ch, open_pub(&ctx.node, ch, max)?));
    }
    let mut order: Vec<usize> = (0..rec.messages().len())
        .filter(|i| pubs.contains_key(&rec.messages()[*i].channel))
        .collect();
    // Log-time order; in lockstep the sensor-time order of the gated inputs.
    let key = |i: &usize| {
        let m = &rec.messages()[*i];
        let ch = pubs[&m.channel].0;
        match (pacing, lockstep_role(ch)) {
            (Pacing::Lockstep { .. }, Some(_)) => {
                read_value::<FrameHeader>(rec.data(m)).map_or(m.log_time, |f| f.t_capture_ns)
            }
            _ => m.log_time,
        }
    };
    order.sort_by_key(key);

    let mut feed = match pacing {
        Pacing::Lockstep { .. } => Some(Feed::open(ctx)?),
        _ => None,
    };
    let mut summary = PlaySummary::default();
    let t0 = order
        .first()
        .map(|i| rec.messages()[*i].log_time)
        .unwrap_or(0);
    let sensor_t0 = order.first().map(key).unwrap_or(0);
    let start = Instant::now();
    for i in order {
        if !ctx.running() {
            summary.skipped += 1;
            continue;
        }
        let m = &rec.messages()[i];
        let (ch, publisher) = &pubs[&m.channel];
        let data = rec.data(m);
        let frame = read_value::<FrameHeader>(data).unwrap_or_default();
        match pacing {
            Pacing::Recorded { speed } => {
                let due = Duration::from_secs_f64(
                    m.log_time.saturating_sub(t0) as f64 * 1e-9 / speed.max(1e-6),
                );
                sleep_until(start, due, ctx);
            }
            Pacing::AsFastAsPossible | Pacing::Lockstep { speed: None } => {}
            Pacing::Lockstep { speed: Some(speed) } => {
                let due = Duration::from_secs_f64(
                    key(&i).saturating_sub(sensor_t0) as f64 * 1e-9 / speed.max(1e-6),
                );
                sleep_until(start, due, ctx);
            }
        }
        let ok = publisher
            .publish(data)
            .map_err(|reason| PlayError::Publish {
                service: ch.service(),
                reason,
            })?;
        if ok {
            *summary.published.entry(ch.service()).or_default() += 1;
            if let (Some(f), Some(role)) = (feed.as_mut(), lockstep_role(*ch)) {
                f.consumed(ctx, role, &frame)?;
            }
        } else {
            summary.skipped += 1;
        }
    }
    if let Some(f) = feed.as_mut() {
        f.finish()?;
    }
    Ok(summary)
}

/// Sleeps until `due` after `start` (in steps of at most 50 ms, so a shutdown request is seen).
fn sleep_until(start: Instant, due: Duration, ctx: &mut ProcessContext) {
    while let Some(left) = due.checked_sub(start.elapsed()) {
        if left.is_zero() || !ctx.running() {
            break;
        }
        std::thread::sleep(left.min(Duration::from_millis(50)));
    }
}

/// Playback's side of lockstep: both source roles in one process, which already knows the
/// global sensor-time order, so it only waits after each detection frame until every consumer
/// (`calibrate` and `track`) acknowledged it (bounded by [`LOCKSTEP_TIMEOUT`], then a warning), and at
/// the end announces both roles finished (the consumers then exit).
struct Feed {
    turn_out: ValuePublisher<FrameHeader>,
    ack_in: ValueSubscriber<FrameHeader>,
    inbox: Inbox,
    /// `acked[consumer][source]`: 1 + highest acknowledged seq.
    acked: [[u64; SOURCES.len()]; CONSUMERS.len()],
    /// Consumers waited for (all of them; see `open`).
    seen: [bool; CONSUMERS.len()],
    /// 1 + the highest seq published per source.
    published: [u64; SOURCES.len()],
}

fn lockstep_err(e: impl std::fmt::Display) -> PlayError {
    PlayError::Lockstep(e.to_string())
}

impl Feed {
    fn open(ctx: &mut ProcessContext) -> Result<Self, PlayError> {
        let node = &ctx.node;
        let turn_out = ValuePublisher::open(
            node,
            shm_types::service_names::LOCKSTEP_TURN,
            &LOCKSTEP_SIZING,
        )?;
        let ack_in = ValueSubscriber::open(
            node,
            shm_types::service_names::LOCKSTEP_ACK,
            &LOCKSTEP_SIZING,
        )?;
        let inbox = Inbox::open(
            node,
            &[
                shm_types::service_names::LOCKSTEP_ACK,
                shm_types::service_names::LOCKSTEP_TURN,
            ],
        )?;
        let mut f = Self {
            turn_out,
            ack_in,
            inbox,
            acked: [[0; SOURCES.len()]; CONSUMERS.len()],
            seen: [false; CONSUMERS.len()],
            published: [0; SOURCES.len()],
        };
        // Before the first frame every consumer must have said hello (it does so once its
        // inputs are open; its hello reaches this later subscriber as the ack publisher's
        // history), else that frame would be published before it subscribed and be lost.
        // After JOIN_TIMEOUT playback goes on, waiting for every consumer's acks (bounded by
        // LOCKSTEP_TIMEOUT per frame).
        let start = Instant::now();
        while ctx.running() && start.elapsed() < JOIN_TIMEOUT {
            f.drain()?;
            if f.seen.iter().all(|s| *s) {
                break;
            }
            let _ = f.inbox.wait(Duration::from_millis(20));
        }
        if !f.seen.iter().all(|s| *s) {
            tracing::warn!(seen = ?f.seen, consumers = ?CONSUMERS, "lockstep: not every consumer said hello within the join timeout; playing anyway");
            f.seen = [true; CONSUMERS.len()];
        }
        Ok(f)
    }

    fn drain(&mut self) -> Result<(), PlayError> {
        while let Some(a) = self.ack_in.receive().map_err(lockstep_err)? {
            let Some(c) = CONSUMERS.iter().position(|c| a.stamp_of(*c).is_some()) else {
                continue;
            };
            self.seen[c] = true;
            if let Some(s) = SOURCES.iter().position(|s| a.stamp_of(*s).is_some()) {
                self.acked[c][s] = self.acked[c][s].max(a.seq + 1);
            }
        }
        Ok(())
    }

    fn consumed(
        &mut self,
        ctx: &mut ProcessContext,
        role: Stage,
        frame: &FrameHeader,
    ) -> Result<(), PlayError> {
        let Some(s) = SOURCES.iter().position(|r| *r == role) else {
            return Ok(());
        };
        self.published[s] = self.published[s].max(frame.seq + 1);
        let start = Instant::now();
        loop {
            self.drain()?;
            let done = (0..CONSUMERS.len())
                .filter(|c| self.seen[*c])
                .all(|c| self.acked[c][s] > frame.seq);
            if done || !ctx.running() {
                return Ok(());
            }
            if start.elapsed() >= LOCKSTEP_TIMEOUT {
                tracing::warn!(seq = frame.seq, source = role.name(), acked = ?self.acked, "lockstep: no ack within the timeout; going on");
                return Ok(());
            }
            let _ = self
                .inbox
                .wait(ctx.wait_timeout().min(Duration::from_millis(20)));
        }
    }

    fn finish(&mut self) -> Result<(), PlayError> {
        for (i, role) in SOURCES.iter().enumerate() {
            let mut h = FrameHeader {
                seq: self.published[i],
                t_capture_ns: u64::MAX,
                ..FrameHeader::default()
            };
            h.stamp(*role, 1);
            self.turn_out.publish_copy(&h).map_err(lockstep_err)?;
        }
        Ok(())
    }
}
