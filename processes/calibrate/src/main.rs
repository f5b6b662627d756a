//! `rcmot-calibrate`: subscribes radar and camera detections (one wake inbox for both), feeds the
//! [`OnlineCalibrator`], publishes every new `Calibration` (history 1, so a late `track` gets the
//! current one at once) and persists it to `--state-file`. At start a persisted calibration is
//! loaded and republished.
//!
//! Latency histograms: `hop.radar`, `hop.camera` (producer publish → received here), `proc.radar`,
//! `proc.camera` (time spent in the calibrator per input).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_calibrate::{CalibConfig, OnlineCalibrator};
use rcmot_ipc::{CommonArgs, Inbox, InputPort, ProcessContext, ValuePublisher, ValueSubscriber};
use shm_types::{
    Calibration, CameraDetections, RadarDetections, ServiceSizing, Stage, monotonic_ns,
    service_names as names,
};

/// Online calibration process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-calibrate", version)]
struct Args {
    /// Calibration TOML (window, sampling, RANSAC, CFD, decalibration settings).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Where the current calibration is persisted (loaded and republished at start).
    #[arg(long)]
    state_file: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
}

fn load_config(path: Option<&PathBuf>) -> Result<CalibConfig> {
    let Some(path) = path else {
        return Ok(CalibConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading calibration config {}", path.display()))?;
    CalibConfig::from_toml(&text)
        .with_context(|| format!("parsing calibration config {}", path.display()))
}

fn publish(
    out: &ValuePublisher<Calibration>,
    c: &Calibration,
    state_file: Option<&PathBuf>,
) -> Result<()> {
    let mut loan = out.loan()?;
    let p = loan.payload_mut();
    *p = *c;
    p.frame.stamp(Stage::Calibrate, monotonic_ns());
    loan.send()?;
    tracing::info!(
        epoch = c.epoch,
        inliers_upper = c.inliers_upper,
        inliers_lower = c.inliers_lower,
        reproj_error_px = c.reproj_error_px,
        reproj_error_m = c.reproj_error_m,
        "calibration published"
    );
    if let Some(path) = state_file {
        // Persisting is not on the frame path (one write per new estimate); a failure leaves
        // the pipeline running on the published estimate.
        if let Err(e) = rcmot_calibrate::save(path, c) {
            tracing::warn!(error = %e, path = %path.display(), "could not persist calibration");
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = load_config(args.config.as_ref())?;
    let mut calibrator = OnlineCalibrator::new(cfg).context("setting up the calibrator")?;

    let mut ctx = ProcessContext::start(Stage::Calibrate.name(), &args.common)?;
    let radar: ValueSubscriber<RadarDetections> = ValueSubscriber::open(
        &ctx.node,
        names::RADAR_DETECTIONS,
        &ServiceSizing::DETECTIONS,
    )?;
    let camera: ValueSubscriber<CameraDetections> = ValueSubscriber::open(
        &ctx.node,
        names::CAMERA_DETECTIONS,
        &ServiceSizing::DETECTIONS,
    )?;
    let inbox = Inbox::open(
        &ctx.node,
        &[names::RADAR_DETECTIONS, names::CAMERA_DETECTIONS],
    )?;
    let output: ValuePublisher<Calibration> =
        ValuePublisher::open(&ctx.node, names::CALIBRATION, &ServiceSizing::CALIBRATION)?;
    let lat = &mut ctx.telemetry.latency;
    let mut radar_in = InputPort::register(lat, "hop.radar", Stage::RadarDetect)?;
    let mut camera_in = InputPort::register(lat, "hop.camera", Stage::CameraDetect)?;
    let h_proc_r = lat.register("proc.radar")?;
    let h_proc_c = lat.register("proc.camera")?;

    if let Some(path) = &args.state_file {
        match rcmot_calibrate::load_if_exists(path) {
            Ok(Some(c)) => {
                tracing::info!(path = %path.display(), epoch = c.epoch, "loaded persisted calibration");
                calibrator.set_initial(c);
                publish(&output, &c, None)?;
            }
            Ok(None) => tracing::info!(path = %path.display(), "no persisted calibration yet"),
            // A corrupt state file must not stop the pipeline: start uncalibrated, say why.
            Err(e) => tracing::warn!(error = %e, "ignoring unreadable calibration state file"),
        }
    }

    while ctx.running() {
        ctx.wait(&inbox)?;
        output.update_connections();
        loop {
            let mut any = false;
            if let Some(d) = radar.receive()? {
                any = true;
                let t_rx = monotonic_ns();
                let tel = &mut ctx.telemetry;
                radar_in.on_receive(tel, &d.frame, t_rx);
                let new = calibrator.on_radar(&d);
                drop(d);
                tel.latency
                    .record(h_proc_r, monotonic_ns().saturating_sub(t_rx));
                tel.counters.processed += 1;
                if let Some(c) = new {
                    publish(&output, &c, args.state_file.as_ref())?;
                }
            }
            if let Some(d) = camera.receive()? {
                any = true;
                let t_rx = monotonic_ns();
                let tel = &mut ctx.telemetry;
                camera_in.on_receive(tel, &d.frame, t_rx);
                let new = calibrator.on_camera(&d);
                drop(d);
                tel.latency
                    .record(h_proc_c, monotonic_ns().saturating_sub(t_rx));
                tel.counters.processed += 1;
                if let Some(c) = new {
                    publish(&output, &c, args.state_file.as_ref())?;
                }
            }
            if !any {
                break;
            }
        }
    }
    let s = calibrator.stats();
    tracing::info!(stats = ?s, "calibrator statistics");
    ctx.finish();
    Ok(())
}
