//! Ports a stage opens through [`Setup`](super::Setup): inputs that do the per-sample
//! bookkeeping ([`InputPort`]: counters, sequence gaps, hop histogram) on every receive, and the
//! [`Framed`] access to the [`FrameHeader`] of every message, so the runner can stamp and
//! account frames of any type.

use shm_types::{
    AdcHeader, Calibration, CameraDetections, CameraFrameHeader, FrameHeader, RadCubeHeader,
    RadarDetections, Stage, Tracks, monotonic_ns,
};

use crate::service::{
    Pod, PublishError, ReceiveError, SliceLoan, SlicePublisher, SliceSample, SliceSubscriber,
    ValueLoan, ValuePublisher, ValueSample, ValueSubscriber,
};
use crate::stats::InputPort;
use crate::telemetry::TelemetryPublisher;

/// A message (or slice user header) that carries the pipeline's [`FrameHeader`].
pub trait Framed {
    /// The frame header.
    fn frame(&self) -> &FrameHeader;
    /// The frame header, to stamp.
    fn frame_mut(&mut self) -> &mut FrameHeader;
}

macro_rules! framed {
    ($($t:ty),*) => {$(
        impl Framed for $t {
            fn frame(&self) -> &FrameHeader {
                &self.frame
            }
            fn frame_mut(&mut self) -> &mut FrameHeader {
                &mut self.frame
            }
        }
    )*};
}
framed!(
    AdcHeader,
    RadCubeHeader,
    RadarDetections,
    CameraDetections,
    CameraFrameHeader,
    Calibration,
    Tracks,
    shm_types::SiteTracks
);

impl Framed for FrameHeader {
    fn frame(&self) -> &FrameHeader {
        self
    }
    fn frame_mut(&mut self) -> &mut FrameHeader {
        self
    }
}

/// A received sample with its receive time (monotonic ns), or nothing queued.
pub type Received<S> = Result<Option<(S, u64)>, ReceiveError>;

/// A fixed-size value input with its bookkeeping (see [`InputPort`]).
#[derive(Debug)]
pub struct ValueInput<T: Pod + Framed> {
    subscriber: ValueSubscriber<T>,
    port: InputPort,
}

/// A `[T]` + header input with its bookkeeping (see [`InputPort`]).
#[derive(Debug)]
pub struct SliceInput<T: Pod, H: Pod + Framed> {
    subscriber: SliceSubscriber<T, H>,
    port: InputPort,
}

impl<T: Pod + Framed> ValueInput<T> {
    pub(crate) fn new(subscriber: ValueSubscriber<T>, port: InputPort) -> Self {
        Self { subscriber, port }
    }

    /// Takes the oldest queued sample and accounts for it (`received`, sequence gap, hop
    /// latency); returns it with its receive time (monotonic ns). Never allocates.
    pub fn receive(&mut self, tel: &mut TelemetryPublisher) -> Received<ValueSample<T>> {
        let Some(sample) = self.subscriber.receive()? else {
            return Ok(None);
        };
        let t_rx = monotonic_ns();
        self.port.on_receive(tel, sample.frame(), t_rx);
        Ok(Some((sample, t_rx)))
    }

    /// The bookkeeping of this input.
    pub fn port(&self) -> &InputPort {
        &self.port
    }
}

impl<T: Pod, H: Pod + Framed> SliceInput<T, H> {
    pub(crate) fn new(subscriber: SliceSubscriber<T, H>, port: InputPort) -> Self {
        Self { subscriber, port }
    }

    /// Takes the oldest queued sample and accounts for it (see [`ValueInput::receive`]).
    pub fn receive(&mut self, tel: &mut TelemetryPublisher) -> Received<SliceSample<T, H>> {
        let Some(sample) = self.subscriber.receive()? else {
            return Ok(None);
        };
        let t_rx = monotonic_ns();
        self.port.on_receive(tel, sample.header().frame(), t_rx);
        Ok(Some((sample, t_rx)))
    }

    /// The bookkeeping of this input.
    pub fn port(&self) -> &InputPort {
        &self.port
    }
}

/// An output a [`Source`](super::Source) writes its frames into, in place: the runner loans a
/// sample, the source fills it, the runner stamps its [`FrameHeader`] and sends it.
pub trait SourceOutput {
    /// A loaned sample.
    type Loan<'a>
    where
        Self: 'a;
    /// Loans one sample (a full frame for slices; zero-filled for values).
    fn loan(&self) -> Result<Self::Loan<'_>, PublishError>;
    /// The loaned sample's frame header.
    fn frame_mut<'l>(loan: &'l mut Self::Loan<'_>) -> &'l mut FrameHeader;
    /// Sends the sample and wakes the consumers.
    fn send(loan: Self::Loan<'_>) -> Result<usize, PublishError>;
    /// Called once before the first frame (slices pre-fault their shared memory).
    fn prepare(&self) {}
}

impl<T: Pod, H: Pod + Framed> SourceOutput for SlicePublisher<T, H> {
    type Loan<'a> = SliceLoan<'a, T, H>;
    fn loan(&self) -> Result<SliceLoan<'_, T, H>, PublishError> {
        SlicePublisher::loan(self, self.max_len())
    }
    fn frame_mut<'l>(loan: &'l mut SliceLoan<'_, T, H>) -> &'l mut FrameHeader {
        loan.header_mut().frame_mut()
    }
    fn send(loan: SliceLoan<'_, T, H>) -> Result<usize, PublishError> {
        loan.send()
    }
    fn prepare(&self) {
        self.prefault_or_warn();
    }
}

impl<T: Pod + Framed> SourceOutput for ValuePublisher<T> {
    type Loan<'a> = ValueLoan<'a, T>;
    fn loan(&self) -> Result<ValueLoan<'_, T>, PublishError> {
        ValuePublisher::loan(self)
    }
    fn frame_mut<'l>(loan: &'l mut ValueLoan<'_, T>) -> &'l mut FrameHeader {
        loan.payload_mut().frame_mut()
    }
    fn send(loan: ValueLoan<'_, T>) -> Result<usize, PublishError> {
        loan.send()
    }
}

/// Stamps `stage` at the current time into a loaned value and sends it; returns the publish
/// time. On failure the error is counted (`errors`) and logged once here.
pub fn stamp_and_send<T: Pod + Framed>(
    mut loan: ValueLoan<'_, T>,
    stage: Stage,
    tel: &mut TelemetryPublisher,
) -> Option<u64> {
    let t_pub = monotonic_ns();
    let seq = {
        let f = loan.payload_mut().frame_mut();
        f.stamp(stage, t_pub);
        f.seq
    };
    match loan.send() {
        Ok(_) => Some(t_pub),
        Err(e) => {
            tel.counters.errors += 1;
            tracing::warn!(error = %e, seq, "publish failed");
            None
        }
    }
}

/// Counts a failed loan as an error and logs it (the frame is not processed).
pub fn loan_failed(tel: &mut TelemetryPublisher, e: &PublishError, seq: u64) {
    tel.counters.errors += 1;
    tracing::warn!(error = %e, seq, "no sample to loan");
}
