//! The iceoryx2 side of an exporting bridge: one subscriber per channel, each sample encoded
//! into a pooled buffer and queued for the Zenoh side, or dropped and counted when the pool is
//! empty. Never blocks, never allocates per sample.
//!
//! The services belong to several wake groups ([`InboxSet`]), so (as the recorder does) the
//! loop waits on the first group's inbox for at most [`POLL`] and then drains every subscriber.

use std::time::Duration;

use hdrhistogram::Histogram;
use rcmot_ipc::{InboxSet, IpcNode, OpenError, SeqTracker, ValueSubscriber};
use rcmot_net::Channel;
use rcmot_net::health::{ChannelCounts, HEALTH_SCHEMA, RigHealth};
use rcmot_net::wire::{self, Envelope, WireType};
use shm_types::{
    Calibration, CameraDetections, RadarDetections, ServiceSizing, Stage, Tracks, monotonic_ns,
    wall_ns,
};

use crate::{Message, Pool};

/// Longest wait between two drains of every subscriber.
pub const POLL: Duration = Duration::from_millis(2);

/// The clock offset the bridge stamps: this host's wall − monotonic clock plus the configured
/// offset (ns).
pub fn clock_offset_ns(extra_ms: i64) -> i64 {
    wall_ns() as i64 - monotonic_ns() as i64 + extra_ms.saturating_mul(1_000_000)
}

trait Tap {
    fn channel(&self) -> Channel;
    /// Takes every queued sample into `pool`.
    fn drain(
        &mut self,
        pool: &Pool,
        offset_ns: i64,
        counts: &mut ChannelCounts,
        e2e: &mut Histogram<u64>,
    );
}

struct ValueTap<T: WireType> {
    channel: Channel,
    sub: ValueSubscriber<T>,
    seq: SeqTracker,
    sent: u64,
}

impl<T: WireType> Tap for ValueTap<T> {
    fn channel(&self) -> Channel {
        self.channel
    }

    fn drain(
        &mut self,
        pool: &Pool,
        offset_ns: i64,
        counts: &mut ChannelCounts,
        e2e: &mut Histogram<u64>,
    ) {
        loop {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::debug!(error = %e, channel = self.channel.name(), "receive failed");
                    break;
                }
            };
            counts.received += 1;
            let f = *sample.frame();
            counts.missed_upstream += self.seq.observe(f.seq);
            if self.channel == Channel::TracksFusion
                && let Some(t) = f.stamp_of(Stage::Track)
                && f.t_capture_ns > 0
            {
                let _ = e2e.record(t.saturating_sub(f.t_capture_ns).max(1));
            }
            let Some(mut buf) = pool.take() else {
                counts.dropped_queue += 1;
                tracing::trace!(channel = self.channel.name(), "queue full: sample dropped");
                continue;
            };
            let env = Envelope {
                seq: self.sent,
                t_sent_ns: 0, // set by the Zenoh side when it publishes
                clock_offset_ns: offset_ns,
            };
            wire::encode(&*sample, &env, &mut buf);
            self.sent += 1;
            pool.send(Message {
                channel: self.channel,
                bytes: buf,
            });
        }
    }
}

fn tap<T: WireType>(
    node: &IpcNode,
    channel: Channel,
    sizing: &ServiceSizing,
) -> Result<Box<dyn Tap>, OpenError> {
    Ok(Box::new(ValueTap::<T> {
        channel,
        sub: ValueSubscriber::open(node, channel.name(), sizing)?,
        seq: SeqTracker::new(),
        sent: 0,
    }))
}

fn open_tap(node: &IpcNode, ch: Channel) -> Result<Option<Box<dyn Tap>>, OpenError> {
    let sizing = ServiceSizing::for_service(ch.name());
    Ok(Some(match ch {
        Channel::TracksFusion | Channel::TracksRadar | Channel::TracksCamera => {
            tap::<Tracks>(node, ch, &sizing)?
        }
        Channel::RadarDetections => tap::<RadarDetections>(node, ch, &sizing)?,
        Channel::CameraDetections => tap::<CameraDetections>(node, ch, &sizing)?,
        Channel::Calibration => tap::<Calibration>(node, ch, &sizing)?,
        Channel::Health => return Ok(None),
    }))
}

/// The iceoryx2 side of an exporting bridge.
pub struct ExportSide {
    site: String,
    rig: String,
    taps: Vec<Box<dyn Tap>>,
    counts: Vec<ChannelCounts>,
    inboxes: InboxSet,
    pool: Pool,
    offset_ms: i64,
    health: bool,
    started_wall_ns: u64,
    e2e: Histogram<u64>,
}

impl std::fmt::Debug for ExportSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExportSide")
            .field("rig", &self.rig)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl ExportSide {
    /// Subscribes to every channel (but `health`, which the bridge makes itself).
    pub fn open(
        node: &IpcNode,
        site: &str,
        rig: &str,
        channels: &[Channel],
        pool: Pool,
        offset_ms: i64,
    ) -> Result<Self, OpenError> {
        let mut taps = Vec::new();
        for &ch in channels {
            let Some(t) = open_tap(node, ch)? else {
                continue;
            };
            taps.push(t);
        }
        let inboxes = InboxSet::open(node, taps.iter().map(|t| t.channel().name()))?;
        let counts = taps
            .iter()
            .map(|t| ChannelCounts {
                channel: t.channel().name().to_owned(),
                ..Default::default()
            })
            .collect();
        Ok(Self {
            site: site.to_owned(),
            rig: rig.to_owned(),
            taps,
            counts,
            inboxes,
            pool,
            offset_ms,
            health: channels.contains(&Channel::Health),
            started_wall_ns: wall_ns().saturating_add_signed(offset_ms.saturating_mul(1_000_000)),
            e2e: Histogram::new_with_bounds(1, rcmot_ipc::HIST_MAX_NS, 2)
                .expect("static histogram bounds are valid"),
        })
    }

    /// One wait (at most [`POLL`] or `timeout`) and a drain of every subscriber.
    pub fn step(&mut self, timeout: Duration) {
        self.inboxes.wait(timeout, POLL);
        self.drain();
    }

    /// Takes every queued sample of every subscriber.
    pub fn drain(&mut self) {
        let offset = clock_offset_ns(self.offset_ms);
        for (tap, counts) in self.taps.iter_mut().zip(&mut self.counts) {
            tap.drain(&self.pool, offset, counts, &mut self.e2e);
        }
    }

    /// Cumulative counters: (received, dropped in the queue, missed upstream).
    pub fn totals(&self) -> (u64, u64, u64) {
        self.counts.iter().fold((0, 0, 0), |(r, d, m), c| {
            (r + c.received, d + c.dropped_queue, m + c.missed_upstream)
        })
    }

    /// Per-channel counters.
    pub fn counts(&self) -> &[ChannelCounts] {
        &self.counts
    }

    /// Queues the `health` summary (if configured) with `published` per channel (from the
    /// Zenoh side) and `bridge` (its hop histogram); resets the period's histograms.
    pub fn queue_health(&mut self, published: &[u64], bridge: &mut Histogram<u64>) {
        if !self.health {
            return;
        }
        let mut channels = self.counts.clone();
        for (c, p) in channels.iter_mut().zip(published) {
            c.published = *p;
        }
        let h = RigHealth {
            schema: HEALTH_SCHEMA.to_owned(),
            site: self.site.clone(),
            rig: self.rig.clone(),
            t_wall_ns: wall_ns().saturating_add_signed(self.offset_ms.saturating_mul(1_000_000)),
            started_wall_ns: self.started_wall_ns,
            channels,
            tracks_e2e_ms: crate::summary_ms(&self.e2e),
            bridge_ms: crate::summary_ms(bridge),
        };
        self.e2e.reset();
        bridge.reset();
        let Some(mut buf) = self.pool.take() else {
            return;
        };
        if serde_json::to_writer(&mut buf, &h).is_ok() {
            self.pool.send(Message {
                channel: Channel::Health,
                bytes: buf,
            });
        } else {
            self.pool.give_back(buf);
        }
    }

    /// The channels with an iceoryx2 subscriber, in [`ExportSide::counts`] order.
    pub fn channels(&self) -> Vec<Channel> {
        self.taps.iter().map(|t| t.channel()).collect()
    }
}
