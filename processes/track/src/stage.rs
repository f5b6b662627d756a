//! [`TrackStage`]: the process `track` as a [`rcmot_ipc::runtime::Stage`].
//!
//! Subscribes radar detections, camera detections and the calibration (one wake inbox for all
//! three), feeds the [`TrackNode`] and publishes the radar, camera and fusion track lists on
//! `tracks/radar`, `tracks/camera`, `tracks/fusion`. Histograms (in this order):
//! - `e2e.radar`: fused tracks published − `t_capture_ns` of the radar frame that drove the
//!   step (the pipeline's end-to-end latency); `e2e.camera`: the same for camera-driven steps;
//! - `age.camera`: camera frame received here − its capture time;
//! - `hop.radar`, `hop.camera`, `hop.calibration`: producer publish → received here;
//! - `proc`: one tracking step (poll) including the three publishes.
//!
//! Lockstep (`rcmot_ipc::runtime::lockstep`): the node is driven by the frames' recorded times
//! instead of arrival times, exactly as `rcmot replay` drives it (`on_*` then `poll(t)` per
//! input, a final `poll(u64::MAX)`); after each input the stage waits for `calibrate` to have
//! consumed the same frame and then applies the calibration that produced (if any), the order
//! of replay, before acknowledging the frame to the sources.

use rcmot_ipc::runtime::{BoxError, Io, Setup, Stage, ValueInput, Work};
use rcmot_ipc::{LatencyId, ValuePublisher, ValueSubscriber};
use shm_types::{
    Calibration, CameraDetections, FrameHeader, RadarDetections, ServiceSizing, Stage as StageId,
    TrackerKind, Tracks, monotonic_ns, service_names as names,
};

use crate::{TrackConfig, TrackNode};

/// Configuration of [`TrackStage`].
#[derive(Debug, Clone, Default)]
pub struct TrackStageConfig {
    /// Tracker settings.
    pub track: TrackConfig,
    /// Discard (and count as late) inputs older than this at arrival; 0 = keep everything.
    pub max_age_ns: u64,
    /// Fusion stage 1 with the learned CFD head at this path instead of the built-in CFD.
    pub cfd_model: Option<std::path::PathBuf>,
}

/// The `track` process.
#[derive(Debug)]
pub struct TrackStage {
    node: TrackNode,
    max_age_ns: u64,
    radar: ValueInput<RadarDetections>,
    camera: ValueInput<CameraDetections>,
    calibration: ValueSubscriber<Calibration>,
    /// Indexed by `TrackerKind as usize`, like `TrackNode::poll`'s output.
    outputs: [ValuePublisher<Tracks>; 3],
    out: Box<[Tracks; 3]>,
    lockstep: bool,
    h_e2e_r: LatencyId,
    h_e2e_c: LatencyId,
    h_age_c: LatencyId,
    h_hop_k: LatencyId,
    h_proc: LatencyId,
}

fn is_late(frame: &FrameHeader, now: u64, max_age_ns: u64) -> bool {
    max_age_ns > 0 && frame.age_ns(now) > max_age_ns
}

impl TrackStage {
    /// Applies every queued calibration.
    fn drain_calibration(&mut self, io: &mut Io<'_>) -> Result<bool, BoxError> {
        let mut any = false;
        while let Some(c) = self.calibration.receive()? {
            any = true;
            if let Some(t) = c.frame.stamp_of(StageId::Calibrate) {
                io.record(self.h_hop_k, monotonic_ns().saturating_sub(t));
            }
            tracing::info!(epoch = c.epoch, "calibration received");
            self.node.on_calibration(&c);
            if !self.lockstep {
                break; // one per call, as the inputs
            }
        }
        Ok(any)
    }

    /// Runs and publishes every step due at `now`.
    fn poll(&mut self, io: &mut Io<'_>, now: u64) {
        loop {
            let t0 = monotonic_ns();
            if !self.node.poll(now, &mut self.out) {
                break;
            }
            let t_pub = monotonic_ns();
            for kind in TrackerKind::ALL {
                let k = kind as usize;
                let (Some(publisher), Some(tracks)) = (self.outputs.get(k), self.out.get_mut(k))
                else {
                    continue;
                };
                tracks.frame.stamp(StageId::Track, t_pub);
                if let Err(e) = publisher.publish_copy(tracks) {
                    io.counters().errors += 1;
                    tracing::warn!(error = %e, tracker = kind.name(), "tracks publish failed");
                }
            }
            let driver = self.out[TrackerKind::Fusion as usize].frame;
            if driver.stamp_of(StageId::RadarDetect).is_some() {
                io.record(self.h_e2e_r, driver.age_ns(t_pub));
            } else if driver.stamp_of(StageId::CameraDetect).is_some() {
                io.record(self.h_e2e_c, driver.age_ns(t_pub));
            }
            io.record(self.h_proc, monotonic_ns().saturating_sub(t0));
            tracing::trace!(
                seq = driver.seq,
                fusion_tracks = self.out[TrackerKind::Fusion as usize].count,
                "tracks published"
            );
        }
    }

    /// One received input (radar or camera `frame`, received at `t_rx`): `feed` hands it to the
    /// node (and releases its sample) unless it arrived too late; in lockstep the steps it makes
    /// due follow at once and then [`TrackStage::settle`].
    fn input(
        &mut self,
        io: &mut Io<'_>,
        frame: &FrameHeader,
        t_rx: u64,
        feed: impl FnOnce(&mut TrackNode, u64),
    ) -> Result<(), BoxError> {
        // Lockstep: the recorded time drives the tracker, as in replay.
        let now = if self.lockstep {
            frame.t_capture_ns
        } else {
            t_rx
        };
        if is_late(frame, t_rx, self.max_age_ns) {
            io.counters().dropped_late += 1;
            drop(feed);
        } else {
            feed(&mut self.node, now);
            io.counters().processed += 1;
        }
        if self.lockstep {
            self.poll(io, now);
        }
        self.settle(io, frame)
    }

    /// Lockstep, after the input `frame` was handled: calibrate's estimate from it, then the
    /// acknowledgement.
    fn settle(&mut self, io: &mut Io<'_>, frame: &FrameHeader) -> Result<(), BoxError> {
        if self.lockstep {
            io.await_consumed_by(StageId::Calibrate, frame);
            self.drain_calibration(io)?;
            io.consumed(frame);
        }
        Ok(())
    }
}

impl Stage for TrackStage {
    type Config = TrackStageConfig;
    const ID: StageId = StageId::Track;
    const WAKE: &'static [&'static str] = &[
        names::RADAR_DETECTIONS,
        names::CAMERA_DETECTIONS,
        names::CALIBRATION,
    ];

    fn new(cfg: TrackStageConfig, setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let mut node = TrackNode::new(cfg.track)?;
        if let Some(p) = &cfg.cfd_model {
            node.set_cfd(crate::load_onnx_cfd(p)?);
        }
        let h_e2e_r = setup.histogram("e2e.radar")?;
        let h_e2e_c = setup.histogram("e2e.camera")?;
        let h_age_c = setup.histogram("age.camera")?;
        let d = &ServiceSizing::DETECTIONS;
        let radar = setup.value_input(
            names::RADAR_DETECTIONS,
            d,
            "hop.radar",
            StageId::RadarDetect,
        )?;
        let camera = setup.value_input(
            names::CAMERA_DETECTIONS,
            d,
            "hop.camera",
            StageId::CameraDetect,
        )?;
        let h_hop_k = setup.histogram("hop.calibration")?;
        let h_proc = setup.histogram("proc")?;
        let n = setup.node();
        let calibration =
            ValueSubscriber::open(n, names::CALIBRATION, &ServiceSizing::CALIBRATION)?;
        let t = &ServiceSizing::TRACKS;
        let outputs = [
            ValuePublisher::open(n, names::TRACKS_RADAR, t)?,
            ValuePublisher::open(n, names::TRACKS_CAMERA, t)?,
            ValuePublisher::open(n, names::TRACKS_FUSION, t)?,
        ];
        let lockstep = setup.lockstep();
        Ok(Self {
            node,
            max_age_ns: cfg.max_age_ns,
            radar,
            camera,
            calibration,
            outputs,
            out: Box::new([Tracks::EMPTY; 3]),
            lockstep,
            h_e2e_r,
            h_e2e_c,
            h_age_c,
            h_hop_k,
            h_proc,
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        let mut any = !self.lockstep && self.drain_calibration(io)?;
        if let Some((d, t_rx)) = self.radar.receive(io.telemetry())? {
            any = true;
            let frame = d.frame;
            self.input(io, &frame, t_rx, move |node, now| node.on_radar(&d, now))?;
        }
        if let Some((d, t_rx)) = self.camera.receive(io.telemetry())? {
            any = true;
            let frame = d.frame;
            io.record(self.h_age_c, frame.age_ns(t_rx));
            self.input(io, &frame, t_rx, move |node, now| node.on_camera(&d, now))?;
        }
        // Steps due now (after every input, and at the tracker's deadlines).
        if !self.lockstep {
            self.poll(io, monotonic_ns());
        }
        Ok(if any { Work::Done } else { Work::Idle })
    }

    fn next_deadline_ns(&self) -> Option<u64> {
        // Lockstep: time is the recording's, advanced by the inputs only.
        if self.lockstep {
            None
        } else {
            self.node.next_deadline_ns()
        }
    }

    fn shutdown(&mut self, io: &mut Io<'_>) {
        if self.lockstep {
            // What replay does at the end of the recording: calibrate's last estimate (its
            // `flush`), then every step still waiting.
            io.await_finished_by(StageId::Calibrate);
            if let Err(e) = self.drain_calibration(io) {
                tracing::warn!(error = %e, "receiving the last calibration failed");
            }
            self.poll(io, u64::MAX);
        }
        tracing::info!(stats = ?self.node.stats(), "tracker statistics");
    }
}
