//! `rcmot-radar-detect`: subscribes RAD cubes, detects objects on the RA map straight into a
//! loaned `RadarDetections` sample (built in place, never on the stack) and publishes it.
//!
//! The RA power map of each cube comes from `radar_fft` on `ra_power` (same `frame.seq` and
//! capture time, sent just before the cube); the detector then reads only the map and the RAD
//! crops of its detections ([`RadarDetector::detect_with_power`]). A cube without its map (an
//! FFT that does not publish one, a lost map) is detected from the cube itself
//! ([`RadarDetector::detect`]), counted in the shutdown log.
//!
//! The detector is created when the first cube arrives (its dims come from the cube header) and
//! re-created if the dims change. Latency histograms: `hop.rad` (FFT publish → received here),
//! `proc` (received → published), `age` (capture → published).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::{
    CommonArgs, Inbox, InputPort, ProcessContext, SliceSample, SliceSubscriber, ValuePublisher,
};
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
    // Without the map service every cube is detected from itself (slower, same detections).
    let power_in: Option<SliceSubscriber<f32, RadCubeHeader>> =
        match SliceSubscriber::open(&ctx.node, names::RA_POWER, &ServiceSizing::RA_POWER) {
            Ok(s) => Some(s),
            Err(e) => {
                tracing::warn!(error = %e, "no RA power map service: detecting from the cubes");
                None
            }
        };
    let inbox = Inbox::open(&ctx.node, &[names::RAD])?;
    let output: ValuePublisher<RadarDetections> = ValuePublisher::open(
        &ctx.node,
        names::RADAR_DETECTIONS,
        &ServiceSizing::DETECTIONS,
    )?;
    let lat = &mut ctx.telemetry.latency;
    let mut rad_in = InputPort::register(lat, "hop.rad", Stage::RadarFft)?;
    let h_proc = lat.register("proc")?;
    let h_age = lat.register("age")?;

    let mut detector: Option<(RadarDetector, (u32, u32, u32))> = None;
    let mut pending: Option<SliceSample<f32, RadCubeHeader>> = None;
    let (mut fused, mut from_cube) = (0u64, 0u64);
    'outer: while ctx.running() {
        ctx.wait(&inbox)?;
        while let Some(cube) = input.receive()? {
            let t_rx = monotonic_ns();
            let h = *cube.header();
            let tel = &mut ctx.telemetry;
            rad_in.on_receive(tel, &h.frame, t_rx);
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
            let map = power_in
                .as_ref()
                .and_then(|sub| matching_power(sub, &mut pending, &h));
            let r = match map {
                Some(p) => {
                    fused += 1;
                    det.detect_with_power(&h, cube.payload(), p.payload(), loan.payload_mut())
                }
                None => {
                    if from_cube == 0 {
                        tracing::info!(
                            seq = h.frame.seq,
                            "no RA power map with this cube: computing it from the cube"
                        );
                    }
                    from_cube += 1;
                    det.detect(&h, cube.payload(), loan.payload_mut())
                }
            };
            if let Err(e) = r {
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
    tracing::info!(
        fused,
        from_cube,
        "frames detected from the FFT's RA power map / from the cube"
    );
    drop(pending);
    ctx.finish();
    Ok(())
}

/// The queued RA power map of the cube with header `h` (same seq, capture time and dims), if
/// any. Older maps are dropped; a newer one (its cube was lost) stays in `pending` for later.
fn matching_power<'a>(
    sub: &SliceSubscriber<f32, RadCubeHeader>,
    pending: &'a mut Option<SliceSample<f32, RadCubeHeader>>,
    h: &RadCubeHeader,
) -> Option<&'a SliceSample<f32, RadCubeHeader>> {
    let key = (h.frame.t_capture_ns, h.frame.seq);
    loop {
        if let Some(p) = pending.as_ref() {
            let ph = p.header();
            let pkey = (ph.frame.t_capture_ns, ph.frame.seq);
            if pkey == key {
                let dims_match = (ph.range_bins, ph.azimuth_bins, ph.doppler_bins)
                    == (h.range_bins, h.azimuth_bins, h.doppler_bins);
                return if dims_match { pending.as_ref() } else { None };
            }
            if pkey > key {
                return None;
            }
        }
        *pending = None; // older than this cube: never needed again
        match sub.receive() {
            Ok(Some(s)) => *pending = Some(s),
            Ok(None) => return None,
            Err(e) => {
                tracing::debug!(error = %e, "RA power receive failed");
                return None;
            }
        }
    }
}
