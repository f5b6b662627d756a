//! The recorder's receive loop: one subscriber per recorded service, every sample copied into
//! the [`Recorder`]'s queue, queue drops counted in telemetry (`dropped_overflow`). Sequence
//! gaps (samples the subscriber's queue overwrote, but also frames the pipeline itself dropped
//! upstream, which keep their ADC sequence number) are counted per channel in the file's
//! `rcmot.recorder` metadata and the shutdown log, not as recorder drops.
//!
//! The recorded services belong to several wake groups ([`rcmot_ipc::wake_service`],
//! [`InboxSet`]): the loop waits on the first group's inbox for at most
//! [`POLL`] and then drains every subscriber, so a service of another group waits at most that
//! long (its subscriber queue holds more than one poll period of samples at 30 fps).

use std::time::Duration;

use rcmot_ipc::{
    InboxSet, IpcNode, Pod, ProcessContext, SeqTracker, SliceSubscriber, ValueSubscriber,
};
use rcmot_mcap::RcmotChannel;
use rcmot_mcap::channels::{slice_bytes, value_bytes};
use shm_types::{
    AdcHeader, C32, CI16, Calibration, CameraDetections, CameraFrameHeader, FrameHeader,
    RadCubeHeader, RadarDetections, ServiceSizing, TelemetryHeader, Tracks, monotonic_ns,
};

use crate::Recorder;

/// Longest wait between two drains of every subscriber.
pub const POLL: Duration = Duration::from_millis(2);

/// A message with the pipeline's frame header.
pub trait HasFrame {
    /// The header.
    fn frame(&self) -> &FrameHeader;
}

macro_rules! has_frame {
    ($($t:ty),*) => {$(
        impl HasFrame for $t {
            fn frame(&self) -> &FrameHeader {
                &self.frame
            }
        }
    )*};
}
has_frame!(
    AdcHeader,
    RadCubeHeader,
    RadarDetections,
    CameraDetections,
    Calibration,
    Tracks,
    TelemetryHeader,
    CameraFrameHeader
);

/// Publish time of a message: its newest stage stamp, else `fallback`.
fn publish_ns(f: &FrameHeader, fallback: u64) -> u64 {
    match f.stage_publish_ns.iter().copied().max() {
        Some(t) if t > 0 => t,
        _ => fallback,
    }
}

fn wall(t: u64, offset: i64) -> u64 {
    t.saturating_add_signed(offset)
}

/// One recorded service.
trait Tap {
    fn channel(&self) -> RcmotChannel;
    /// Takes every queued sample into `rec`; returns (samples, missed upstream, dropped).
    fn drain(&mut self, rec: &mut Recorder, offset: i64) -> (u64, u64, u64);
}

struct ValueTap<T: Pod + HasFrame> {
    channel: RcmotChannel,
    sub: ValueSubscriber<T>,
    seq: SeqTracker,
}

struct SliceTap<T: Pod, H: Pod + HasFrame> {
    channel: RcmotChannel,
    sub: SliceSubscriber<T, H>,
    seq: SeqTracker,
    /// Telemetry comes from many publishers: no common sequence.
    track_seq: bool,
}

impl<T: Pod + HasFrame> Tap for ValueTap<T> {
    fn channel(&self) -> RcmotChannel {
        self.channel
    }
    fn drain(&mut self, rec: &mut Recorder, offset: i64) -> (u64, u64, u64) {
        let (mut n, mut missed, mut dropped) = (0, 0, 0);
        loop {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::debug!(error = %e, channel = self.channel.service(), "receive failed");
                    break;
                }
            };
            let f = *sample.frame();
            let gap = self.seq.observe(f.seq);
            let t_pub = publish_ns(&f, monotonic_ns());
            let t_cap = if f.t_capture_ns > 0 {
                f.t_capture_ns
            } else {
                t_pub
            };
            if !rec.offer(
                self.channel,
                wall(t_pub, offset),
                wall(t_cap, offset),
                &[value_bytes(&*sample)],
                gap,
            ) {
                dropped += 1;
            }
            n += 1;
            missed += gap;
        }
        (n, missed, dropped)
    }
}

impl<T: Pod, H: Pod + HasFrame> Tap for SliceTap<T, H> {
    fn channel(&self) -> RcmotChannel {
        self.channel
    }
    fn drain(&mut self, rec: &mut Recorder, offset: i64) -> (u64, u64, u64) {
        let (mut n, mut missed, mut dropped) = (0, 0, 0);
        loop {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::debug!(error = %e, channel = self.channel.service(), "receive failed");
                    break;
                }
            };
            let f = *sample.header().frame();
            let gap = if self.track_seq {
                self.seq.observe(f.seq)
            } else {
                0
            };
            let t_pub = publish_ns(&f, monotonic_ns());
            let t_cap = if f.t_capture_ns > 0 {
                f.t_capture_ns
            } else {
                t_pub
            };
            if !rec.offer(
                self.channel,
                wall(t_pub, offset),
                wall(t_cap, offset),
                &[value_bytes(sample.header()), slice_bytes(sample.payload())],
                gap,
            ) {
                dropped += 1;
            }
            n += 1;
            missed += gap;
        }
        (n, missed, dropped)
    }
}

fn value_tap<T: Pod + HasFrame>(
    node: &IpcNode,
    channel: RcmotChannel,
    sizing: &ServiceSizing,
) -> Result<Box<dyn Tap>, rcmot_ipc::OpenError> {
    Ok(Box::new(ValueTap::<T> {
        channel,
        sub: ValueSubscriber::open(node, channel.service(), sizing)?,
        seq: SeqTracker::new(),
    }))
}

fn slice_tap<T: Pod, H: Pod + HasFrame>(
    node: &IpcNode,
    channel: RcmotChannel,
    sizing: &ServiceSizing,
) -> Result<Box<dyn Tap>, rcmot_ipc::OpenError> {
    Ok(Box::new(SliceTap::<T, H> {
        channel,
        sub: SliceSubscriber::open(node, channel.service(), sizing)?,
        seq: SeqTracker::new(),
        track_seq: channel != RcmotChannel::Telemetry,
    }))
}

fn open_tap(node: &IpcNode, ch: RcmotChannel) -> Result<Box<dyn Tap>, rcmot_ipc::OpenError> {
    let sizing = ServiceSizing::for_service(ch.service());
    match ch {
        RcmotChannel::Adc => slice_tap::<CI16, AdcHeader>(node, ch, &sizing),
        RcmotChannel::Rad => slice_tap::<C32, RadCubeHeader>(node, ch, &sizing),
        RcmotChannel::RaPower => slice_tap::<f32, RadCubeHeader>(node, ch, &sizing),
        RcmotChannel::RadarDetections => value_tap::<RadarDetections>(node, ch, &sizing),
        RcmotChannel::CameraDetections => value_tap::<CameraDetections>(node, ch, &sizing),
        RcmotChannel::Calibration => value_tap::<Calibration>(node, ch, &sizing),
        RcmotChannel::TracksFusion | RcmotChannel::TracksRadar | RcmotChannel::TracksCamera => {
            value_tap::<Tracks>(node, ch, &sizing)
        }
        RcmotChannel::Telemetry => slice_tap::<u8, TelemetryHeader>(node, ch, &sizing),
        RcmotChannel::CameraFrames => slice_tap::<u8, CameraFrameHeader>(node, ch, &sizing),
    }
}

/// The receive loop of a running recorder.
pub struct RecorderNode {
    taps: Vec<Box<dyn Tap>>,
    inboxes: InboxSet,
    offset: i64,
    missed: u64,
}

impl std::fmt::Debug for RecorderNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderNode")
            .field(
                "channels",
                &self.taps.iter().map(|t| t.channel()).collect::<Vec<_>>(),
            )
            .finish_non_exhaustive()
    }
}

impl RecorderNode {
    /// Opens a subscriber on every channel and one inbox per wake group.
    pub fn open(
        node: &IpcNode,
        channels: &[RcmotChannel],
        offset: i64,
    ) -> Result<Self, rcmot_ipc::OpenError> {
        let mut taps = Vec::new();
        for &ch in channels {
            taps.push(open_tap(node, ch)?);
        }
        let inboxes = InboxSet::open(node, channels.iter().map(|ch| ch.service()))?;
        Ok(Self {
            taps,
            inboxes,
            offset,
            missed: 0,
        })
    }

    /// One wait (at most [`POLL`] or `timeout`) and a drain of every subscriber; counts go
    /// into the telemetry counters.
    pub fn step(&mut self, ctx: &mut ProcessContext, rec: &mut Recorder, timeout: Duration) {
        self.inboxes.wait(timeout, POLL);
        self.drain(ctx, rec);
    }

    /// Sequence numbers skipped so far, all channels (see the module docs).
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Takes every queued sample of every subscriber.
    pub fn drain(&mut self, ctx: &mut ProcessContext, rec: &mut Recorder) {
        for tap in &mut self.taps {
            let (n, missed, dropped) = tap.drain(rec, self.offset);
            let c = &mut ctx.telemetry.counters;
            c.received += n;
            c.processed += n - dropped;
            c.dropped_overflow += dropped;
            self.missed += missed;
        }
    }
}
