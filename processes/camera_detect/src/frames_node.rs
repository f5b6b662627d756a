//! [`FramesStage`]: `camera_detect --source frames` as a [`rcmot_ipc::runtime::Stage`].
//!
//! Subscribes `camera_frames` (`[u8]` + [`CameraFrameHeader`], published by `camera_ingest`),
//! runs the [`PixelDetector`] on each frame straight from the received sample (no copy of the
//! pixels) and publishes `CameraDetections` built in place in the loaned sample, carrying the
//! frame's [`shm_types::FrameHeader`] (seq, capture time, the ingest stamp) plus the
//! `CameraDetect` stamp. A frame whose header is invalid is counted as `rejected` and skipped.
//! Histograms: `hop.frame` (ingest publish → received), `proc` (received → published), `age`
//! (capture → published).

use rcmot_ipc::runtime::{
    BoxError, Io, Setup, SliceInput, Stage, Work, loan_failed, stamp_and_send,
};
use rcmot_ipc::{LatencyId, ValuePublisher};
use shm_types::{
    CameraDetections, CameraFrameHeader, ServiceSizing, Stage as StageId, service_names as names,
};

use crate::pixels::{PixelDetector, PixelDetectorConfig, PixelError};

/// The `camera_detect` process on pixels: camera frames in, camera detections out.
#[derive(Debug)]
pub struct FramesStage {
    detector: PixelDetector,
    input: SliceInput<u8, CameraFrameHeader>,
    output: ValuePublisher<CameraDetections>,
    h_proc: LatencyId,
    h_age: LatencyId,
}

impl Stage for FramesStage {
    type Config = PixelDetectorConfig;
    const ID: StageId = StageId::CameraDetect;
    const WAKE: &'static [&'static str] = &[names::CAMERA_FRAMES];

    fn new(cfg: PixelDetectorConfig, setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let detector = PixelDetector::load(&cfg)?;
        let input = setup.slice_input(
            names::CAMERA_FRAMES,
            &ServiceSizing::CAMERA_FRAMES,
            "hop.frame",
            StageId::CameraIngest,
        )?;
        let output = ValuePublisher::open(
            setup.node(),
            names::CAMERA_DETECTIONS,
            &ServiceSizing::DETECTIONS,
        )?;
        let h_proc = setup.histogram("proc")?;
        let h_age = setup.histogram("age")?;
        Ok(Self {
            detector,
            input,
            output,
            h_proc,
            h_age,
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        let Some((frame, t_rx)) = self.input.receive(io.telemetry())? else {
            return Ok(Work::Idle);
        };
        let header = *frame.header();
        let mut loan = match self.output.loan() {
            Ok(l) => l,
            Err(e) => {
                loan_failed(io.telemetry(), &e, header.frame.seq);
                return Ok(Work::Done);
            }
        };
        match self
            .detector
            .detect(&header, frame.payload(), loan.payload_mut())
        {
            Ok(()) => {}
            Err(e @ PixelError::BadHeader { .. }) => {
                io.counters().rejected += 1;
                // Once at warn, then at debug: a misconfigured producer sends every frame so.
                if self.detector.stats().bad_headers == 1 {
                    tracing::warn!(error = %e, "camera frame refused (further ones at debug)");
                } else {
                    tracing::debug!(error = %e, "camera frame refused");
                }
                return Ok(Work::Done);
            }
            Err(e) => return Err(e.into()),
        }
        drop(frame);
        let count = loan.payload_mut().count;
        let Some(t_pub) = stamp_and_send(loan, StageId::CameraDetect, io.telemetry()) else {
            return Ok(Work::Done);
        };
        io.counters().processed += 1;
        io.record(self.h_proc, t_pub.saturating_sub(t_rx));
        io.record(self.h_age, header.frame.age_ns(t_pub));
        tracing::trace!(seq = header.frame.seq, count, "camera detections published");
        Ok(Work::Done)
    }

    fn shutdown(&mut self, _io: &mut Io<'_>) {
        let s = self.detector.stats();
        tracing::info!(
            frames = s.frames,
            bad_headers = s.bad_headers,
            unknown_class = s.unknown_class,
            overflow = s.overflow,
            "pixel detector statistics"
        );
    }
}
