//! [`CalibrateStage`]: the process `calibrate` as a [`rcmot_ipc::runtime::Stage`].
//!
//! Subscribes radar and camera detections (one wake inbox for both), feeds the
//! [`OnlineCalibrator`], publishes every new `Calibration` (history 1, so a late `track` gets
//! the current one at once) and persists it to the state file. At start a persisted calibration
//! is loaded and republished. Histograms: `hop.radar`, `hop.camera`, `proc.radar`,
//! `proc.camera` (time spent in the calibrator per input). In lockstep runs every consumed
//! frame is acknowledged after the calibration it produced (if any) was published.

use std::path::PathBuf;

use rcmot_ipc::runtime::{BoxError, Io, Setup, Stage, ValueInput, Work};
use rcmot_ipc::{LatencyId, PublishError, ValuePublisher};
use shm_types::{
    Calibration, CameraDetections, FrameHeader, RadarDetections, ServiceSizing, Stage as StageId,
    monotonic_ns, service_names as names,
};

use crate::{CalibConfig, OnlineCalibrator};

/// Configuration of [`CalibrateStage`].
#[derive(Debug, Clone, Default)]
pub struct CalibrateStageConfig {
    /// Calibrator settings.
    pub calib: CalibConfig,
    /// Where the current calibration is persisted (loaded and republished at start).
    pub state_file: Option<PathBuf>,
}

/// The `calibrate` process.
#[derive(Debug)]
pub struct CalibrateStage {
    calibrator: OnlineCalibrator,
    radar: ValueInput<RadarDetections>,
    camera: ValueInput<CameraDetections>,
    output: ValuePublisher<Calibration>,
    state_file: Option<PathBuf>,
    h_proc_r: LatencyId,
    h_proc_c: LatencyId,
}

fn publish(out: &ValuePublisher<Calibration>, c: &Calibration) -> Result<(), PublishError> {
    let mut loan = out.loan()?;
    let p = loan.payload_mut();
    *p = *c;
    p.frame.stamp(StageId::Calibrate, monotonic_ns());
    loan.send()?;
    tracing::info!(
        epoch = c.epoch,
        inliers_upper = c.inliers_upper,
        inliers_lower = c.inliers_lower,
        reproj_error_px = c.reproj_error_px,
        reproj_error_m = c.reproj_error_m,
        "calibration published"
    );
    Ok(())
}

impl CalibrateStage {
    fn publish_new(&self, c: &Calibration) -> Result<(), PublishError> {
        publish(&self.output, c)?;
        if let Some(path) = &self.state_file {
            // Persisting is not on the frame path (one write per new estimate); a failure
            // leaves the pipeline running on the published estimate.
            if let Err(e) = crate::save(path, c) {
                tracing::warn!(error = %e, path = %path.display(), "could not persist calibration");
            }
        }
        Ok(())
    }
}

impl CalibrateStage {
    /// After one input `frame` (received at `t_rx`) went into the calibrator: its processing
    /// time into `hist`, the new estimate (if any) out, then the lockstep acknowledgement.
    fn handled(
        &self,
        io: &mut Io<'_>,
        frame: &FrameHeader,
        t_rx: u64,
        hist: LatencyId,
        new: Option<Calibration>,
    ) -> Result<(), BoxError> {
        io.record(hist, monotonic_ns().saturating_sub(t_rx));
        io.counters().processed += 1;
        if let Some(c) = new {
            self.publish_new(&c)?;
        }
        io.consumed(frame);
        Ok(())
    }
}

impl Stage for CalibrateStage {
    type Config = CalibrateStageConfig;
    const ID: StageId = StageId::Calibrate;
    const WAKE: &'static [&'static str] = &[names::RADAR_DETECTIONS, names::CAMERA_DETECTIONS];

    fn new(cfg: CalibrateStageConfig, setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let mut calibrator = OnlineCalibrator::new(cfg.calib)?;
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
        let output = ValuePublisher::open(
            setup.node(),
            names::CALIBRATION,
            &ServiceSizing::CALIBRATION,
        )?;
        let h_proc_r = setup.histogram("proc.radar")?;
        let h_proc_c = setup.histogram("proc.camera")?;
        if let Some(path) = &cfg.state_file {
            match crate::load_if_exists(path) {
                Ok(Some(c)) => {
                    tracing::info!(path = %path.display(), epoch = c.epoch, "loaded persisted calibration");
                    calibrator.set_initial(c);
                    publish(&output, &c)?;
                }
                Ok(None) => tracing::info!(path = %path.display(), "no persisted calibration yet"),
                // A corrupt state file must not stop the pipeline: start uncalibrated, say why.
                Err(e) => tracing::warn!(error = %e, "ignoring unreadable calibration state file"),
            }
        }
        Ok(Self {
            calibrator,
            radar,
            camera,
            output,
            state_file: cfg.state_file,
            h_proc_r,
            h_proc_c,
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        self.output.update_connections();
        let mut work = Work::Idle;
        if let Some((d, t_rx)) = self.radar.receive(io.telemetry())? {
            work = Work::Done;
            let new = self.calibrator.on_radar(&d);
            let frame = d.frame;
            drop(d);
            self.handled(io, &frame, t_rx, self.h_proc_r, new)?;
        }
        if let Some((d, t_rx)) = self.camera.receive(io.telemetry())? {
            work = Work::Done;
            let new = self.calibrator.on_camera(&d);
            let frame = d.frame;
            drop(d);
            self.handled(io, &frame, t_rx, self.h_proc_c, new)?;
        }
        Ok(work)
    }

    fn shutdown(&mut self, io: &mut Io<'_>) {
        // Lockstep: what `rcmot replay` does at the end of the recording (track applies it
        // before its last steps).
        if io.lockstep()
            && let Some(c) = self.calibrator.flush()
            && let Err(e) = self.publish_new(&c)
        {
            tracing::warn!(error = %e, "publishing the last calibration failed");
        }
        tracing::info!(stats = ?self.calibrator.stats(), "calibrator statistics");
    }
}
