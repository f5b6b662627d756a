//! `rcmot-radar-detect`: subscribes RAD cubes, detects objects on the RA map straight into a
//! loaned `RadarDetections` sample (built in place, never on the stack) and publishes it.
//!
//! The detector is created when the first cube arrives (its dims come from the cube header) and
//! re-created if the dims change. Latency histograms: `hop.rad` (FFT publish → received here),
//! `proc` (received → published), `age` (capture → published).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::{CommonArgs, Inbox, ProcessContext, SeqTracker, SliceSubscriber, ValuePublisher};
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use shm_types::{
    C32, RadCubeHeader, RadarDetections, ServiceSizing, Stage, monotonic_ns, service_names as names,
};

/// Radar detection process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-detect", version)]
struct Args {
    /// Detector TOML (backend, cfar, grouping, yolo); default: built-in CFAR settings.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Exit after this many processed frames (tests).
    #[arg(long)]
    max_frames: Option<u64>,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = match &args.config {
        Some(p) => DetectorConfig::from_file(p)
            .with_context(|| format!("loading detector config {}", p.display()))?,
        None => DetectorConfig::default(),
    };

    let mut ctx = ProcessContext::start(Stage::RadarDetect.name(), &args.common)?;
    let input: SliceSubscriber<C32, RadCubeHeader> =
        SliceSubscriber::open(&ctx.node, names::RAD, &ServiceSizing::RAD)?;
    let inbox = Inbox::open(&ctx.node, &[names::RAD])?;
    let output: ValuePublisher<RadarDetections> = ValuePublisher::open(
        &ctx.node,
        names::RADAR_DETECTIONS,
        &ServiceSizing::DETECTIONS,
    )?;
    let lat = &mut ctx.telemetry.latency;
    let h_hop = lat.register("hop.rad")?;
    let h_proc = lat.register("proc")?;
    let h_age = lat.register("age")?;

    let mut detector: Option<(RadarDetector, (u32, u32, u32))> = None;
    let mut seq = SeqTracker::new();
    'outer: while ctx.running() {
        ctx.wait(&inbox)?;
        while let Some(cube) = input.receive()? {
            let t_rx = monotonic_ns();
            let h = *cube.header();
            let tel = &mut ctx.telemetry;
            tel.counters.received += 1;
            tel.counters.dropped_overflow += seq.observe(h.frame.seq);
            if let Some(t) = h.frame.stamp_of(Stage::RadarFft) {
                tel.latency.record(h_hop, t_rx.saturating_sub(t));
            }
            let dims = (h.range_bins, h.azimuth_bins, h.doppler_bins);
            if detector.as_ref().is_none_or(|(_, d)| *d != dims) {
                match RadarDetector::new(cfg.clone(), &h) {
                    Ok(d) => {
                        tracing::info!(?dims, "detector ready");
                        detector = Some((d, dims));
                    }
                    Err(e) => {
                        tel.counters.errors += 1;
                        tracing::warn!(error = %e, ?dims, "cannot build a detector for this cube");
                        continue;
                    }
                }
            }
            let Some((det, _)) = detector.as_mut() else {
                continue;
            };
            let mut loan = match output.loan() {
                Ok(l) => l,
                Err(e) => {
                    tel.counters.errors += 1;
                    tracing::warn!(error = %e, seq = h.frame.seq, "no detections sample to loan");
                    continue;
                }
            };
            if let Err(e) = det.detect(&h, cube.payload(), loan.payload_mut()) {
                tel.counters.errors += 1;
                tracing::warn!(error = %e, seq = h.frame.seq, "RAD cube rejected");
                continue;
            }
            drop(cube);
            let t_pub = monotonic_ns();
            let out = loan.payload_mut();
            out.frame.stamp(Stage::RadarDetect, t_pub);
            let count = out.count;
            if let Err(e) = loan.send() {
                tel.counters.errors += 1;
                tracing::warn!(error = %e, seq = h.frame.seq, "detections publish failed");
                continue;
            }
            tel.counters.processed += 1;
            tel.latency.record(h_proc, t_pub.saturating_sub(t_rx));
            tel.latency.record(h_age, h.frame.age_ns(t_pub));
            tracing::trace!(seq = h.frame.seq, count, "radar detections published");
            if args.max_frames.is_some_and(|m| tel.counters.processed >= m) {
                ctx.node.request_shutdown();
                break 'outer;
            }
        }
    }
    ctx.finish();
    Ok(())
}
