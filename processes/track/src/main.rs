//! `rcmot-track`: subscribes radar detections, camera detections and the calibration (one wake
//! inbox for all three), feeds the [`TrackNode`] and publishes the radar, camera and fusion track
//! lists on `tracks/radar`, `tracks/camera`, `tracks/fusion`.
//!
//! Latency histograms:
//! - `e2e.radar`: fused tracks published − `t_capture_ns` of the radar frame that drove the
//!   step (the pipeline's end-to-end latency); `e2e.camera`: the same for camera-driven steps
//!   (radar down);
//! - `age.camera`: camera frame received here − its capture time (the camera path up to fusion);
//! - `hop.radar`, `hop.camera`, `hop.calibration`: producer publish → received here;
//! - `proc`: one tracking step (poll) including the three publishes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::{CommonArgs, Inbox, InputPort, ProcessContext, ValuePublisher, ValueSubscriber};
use rcmot_track::{TrackConfig, TrackNode};
use shm_types::{
    Calibration, CameraDetections, FrameHeader, RadarDetections, ServiceSizing, Stage, TrackerKind,
    Tracks, monotonic_ns, service_names as names,
};

/// Tracking and fusion process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-track", version)]
struct Args {
    /// Tracker TOML (gates, noise, pairing, timeouts).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Debug: sleep this long in every tracking step (simulates a slow consumer).
    #[arg(long)]
    debug_delay_ms: Option<f32>,
    /// Discard (and count as late) inputs older than this at arrival; 0 = keep everything.
    #[arg(long, default_value_t = 0)]
    max_age_ms: u64,
    #[command(flatten)]
    common: CommonArgs,
}

fn load_config(args: &Args) -> Result<TrackConfig> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading tracker config {}", p.display()))?;
            TrackConfig::parse(&text)
                .with_context(|| format!("parsing tracker config {}", p.display()))?
        }
        None => TrackConfig::default(),
    };
    if let Some(d) = args.debug_delay_ms {
        cfg.debug_delay_ms = d;
        cfg.validate().context("--debug-delay-ms")?;
    }
    Ok(cfg)
}

fn is_late(frame: &FrameHeader, now: u64, max_age_ns: u64) -> bool {
    max_age_ns > 0 && frame.age_ns(now) > max_age_ns
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = load_config(&args)?;
    let mut tracker = TrackNode::new(cfg).context("setting up the tracker")?;
    let max_age_ns = args.max_age_ms.saturating_mul(1_000_000);

    let mut ctx = ProcessContext::start(Stage::Track.name(), &args.common)?;
    let node = &ctx.node;
    let radar: ValueSubscriber<RadarDetections> =
        ValueSubscriber::open(node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)?;
    let camera: ValueSubscriber<CameraDetections> =
        ValueSubscriber::open(node, names::CAMERA_DETECTIONS, &ServiceSizing::DETECTIONS)?;
    let calibration: ValueSubscriber<Calibration> =
        ValueSubscriber::open(node, names::CALIBRATION, &ServiceSizing::CALIBRATION)?;
    let inbox = Inbox::open(
        node,
        &[
            names::RADAR_DETECTIONS,
            names::CAMERA_DETECTIONS,
            names::CALIBRATION,
        ],
    )?;
    // Indexed by `TrackerKind as usize`, like `TrackNode::poll`'s output.
    let outputs: [ValuePublisher<Tracks>; 3] = [
        ValuePublisher::open(node, names::TRACKS_RADAR, &ServiceSizing::TRACKS)?,
        ValuePublisher::open(node, names::TRACKS_CAMERA, &ServiceSizing::TRACKS)?,
        ValuePublisher::open(node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)?,
    ];
    let lat = &mut ctx.telemetry.latency;
    let h_e2e_r = lat.register("e2e.radar")?;
    let h_e2e_c = lat.register("e2e.camera")?;
    let h_age_c = lat.register("age.camera")?;
    let mut radar_in = InputPort::register(lat, "hop.radar", Stage::RadarDetect)?;
    let mut camera_in = InputPort::register(lat, "hop.camera", Stage::CameraDetect)?;
    let h_hop_k = lat.register("hop.calibration")?;
    let h_proc = lat.register("proc")?;

    let mut out = Box::new([Tracks::EMPTY; 3]);
    // A deadline that already passed and did not produce a step must not make the loop spin:
    // it is waited for only once.
    let mut spent_deadline: Option<u64> = None;
    while ctx.running() {
        let now = monotonic_ns();
        let mut timeout = ctx.wait_timeout();
        if let Some(deadline) = tracker.next_deadline_ns() {
            if deadline > now || spent_deadline != Some(deadline) {
                timeout = timeout.min(Duration::from_nanos(deadline.saturating_sub(now)));
            }
            if deadline <= now {
                spent_deadline = Some(deadline);
            }
        }
        inbox.wait(timeout.max(Duration::from_micros(50)))?;

        loop {
            // Input faster than the tracker keeps this loop busy: telemetry (the supervisor's
            // heartbeat and counters) still goes out on time.
            if let Err(e) = ctx.telemetry.maybe_publish(monotonic_ns()) {
                tracing::warn!(error = %e, "telemetry publish failed");
            }
            let mut any = false;
            if let Some(c) = calibration.receive()? {
                any = true;
                let t_rx = monotonic_ns();
                if let Some(t) = c.frame.stamp_of(Stage::Calibrate) {
                    ctx.telemetry
                        .latency
                        .record(h_hop_k, t_rx.saturating_sub(t));
                }
                tracing::info!(epoch = c.epoch, "calibration received");
                tracker.on_calibration(&c);
            }
            if let Some(d) = radar.receive()? {
                any = true;
                let t_rx = monotonic_ns();
                let tel = &mut ctx.telemetry;
                radar_in.on_receive(tel, &d.frame, t_rx);
                if is_late(&d.frame, t_rx, max_age_ns) {
                    tel.counters.dropped_late += 1;
                } else {
                    tracker.on_radar(&d, t_rx);
                    tel.counters.processed += 1;
                }
            }
            if let Some(d) = camera.receive()? {
                any = true;
                let t_rx = monotonic_ns();
                let tel = &mut ctx.telemetry;
                camera_in.on_receive(tel, &d.frame, t_rx);
                tel.latency.record(h_age_c, d.frame.age_ns(t_rx));
                if is_late(&d.frame, t_rx, max_age_ns) {
                    tel.counters.dropped_late += 1;
                } else {
                    tracker.on_camera(&d, t_rx);
                    tel.counters.processed += 1;
                }
            }
            // Steps due now (after every input, and at the tracker's deadlines).
            loop {
                let t0 = monotonic_ns();
                if !tracker.poll(t0, &mut out) {
                    break;
                }
                let t_pub = monotonic_ns();
                for kind in TrackerKind::ALL {
                    let k = kind as usize;
                    let (Some(publisher), Some(tracks)) = (outputs.get(k), out.get_mut(k)) else {
                        continue;
                    };
                    tracks.frame.stamp(Stage::Track, t_pub);
                    if let Err(e) = publisher.publish_copy(tracks) {
                        ctx.telemetry.counters.errors += 1;
                        tracing::warn!(error = %e, tracker = kind.name(), "tracks publish failed");
                    }
                }
                let tel = &mut ctx.telemetry;
                let fusion = &out[TrackerKind::Fusion as usize];
                let driver = fusion.frame;
                if driver.stamp_of(Stage::RadarDetect).is_some() {
                    tel.latency.record(h_e2e_r, driver.age_ns(t_pub));
                } else if driver.stamp_of(Stage::CameraDetect).is_some() {
                    tel.latency.record(h_e2e_c, driver.age_ns(t_pub));
                }
                tel.latency
                    .record(h_proc, monotonic_ns().saturating_sub(t0));
                tracing::trace!(
                    seq = driver.seq,
                    fusion_tracks = fusion.count,
                    flags = fusion.flags,
                    "tracks published"
                );
            }
            if !any {
                break;
            }
        }
    }
    tracing::info!(stats = ?tracker.stats(), "tracker statistics");
    ctx.finish();
    Ok(())
}
