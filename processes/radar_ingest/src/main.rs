//! `rcmot-radar-ingest`: publishes ADC frames (`[CI16]` + `AdcHeader`) from the simulator, a
//! DCA1000 `.bin` capture or the live DCA1000 UDP stream. Every source writes straight into the
//! loaned shared-memory sample; the header carries `seq` (gap-free per run unless frames were
//! lost), `t_capture_ns` (frame complete), the wall clock and the `radar_ingest` stamp.
//!
//! - `--source sim`: frame `k` shows the scenario at `k·period` and is due at
//!   `sim_epoch + k·period` (CLOCK_MONOTONIC; the supervisor passes the same epoch to the
//!   camera, whose frame `j` is due at `sim_epoch + offset + j·period`). It is rendered into the
//!   loan ahead of time — starting only 1.5 × the recent render time before it is due, so the
//!   synthesis does not overlap the previous frame's way through the pipeline — and sent at that
//!   instant with `t_capture_ns` = the due time (or the moment it was ready, if the render
//!   finished late). A radar outage of the scenario publishes nothing; a simulator more than a
//!   period behind skips ahead (counted as `late`).
//! - `--source file`: paced at the frame period (`--pace realtime`) or as fast as possible;
//!   `--loop` restarts at the end; a truncated last frame is zero-filled and flagged.
//! - `--source udp`: DCA1000 packets reassembled by byte counter; lost packets are zero-filled,
//!   counted and flagged, never shift later data.
//!
//! Latency histograms: `produce` (render / read / reassemble into the loan), `age` (capture →
//! published), `late` (published − scheduled time, sim and realtime file).
//!
//! The sources are `rcmot_radar_ingest`'s, used with `Pacing::Ahead` (sim, realtime file): the
//! frame is produced into the loan first, then this loop waits (interruptibly) until it is due
//! and publishes. Frames a source skipped (scenario outage, frames lost on the network) are
//! counted as this stage's `dropped_overflow`, so a downstream stage's own loss is its count
//! minus this one; frames the simulator skipped to catch up with its schedule as `dropped_late`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use rcmot_ipc::{CommonArgs, IpcNode, ProcessContext, SlicePublisher};
use rcmot_radar::RadarConfig;
use rcmot_radar_ingest::{
    AdcSource, FileSource, Pacing, SimSource, SourceFilter, UdpSource, UdpSourceConfig,
};
use shm_types::{
    AdcHeader, CI16, ServiceSizing, Stage, monotonic_ns, service_names as names, wall_ns,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SourceKind {
    /// Built-in simulator (live, truth-free).
    Sim,
    /// DCA1000 `.bin` capture.
    File,
    /// Live DCA1000 UDP data packets.
    Udp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Pace {
    /// One frame per frame period.
    Realtime,
    /// As fast as possible.
    Fast,
}

/// Radar ingest process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-ingest", version)]
struct Args {
    /// Where frames come from.
    #[arg(long, value_enum, default_value = "sim")]
    source: SourceKind,
    /// TI mmWave CLI profile of the radar.
    #[arg(long, default_value = "configs/radar/awr1843_rad256.cfg")]
    cfg: PathBuf,
    /// sim: scenario preset name or TOML path.
    #[arg(long, default_value = "campus-street")]
    scenario: String,
    /// sim: seed (same seed → same data as `rcmot sim`).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// sim: scenario time 0; file with `--pace realtime`: time of frame 0 (CLOCK_MONOTONIC ns,
    /// default: now). Give the camera the same epoch to replay a recording in sync.
    #[arg(long)]
    sim_epoch_ns: Option<u64>,
    /// sim: render each frame right after the previous one was published instead of just
    /// before it is due (then the synthesis overlaps the previous frame's processing).
    #[arg(long)]
    render_asap: bool,
    /// file: the `.bin` capture.
    #[arg(long)]
    adc: Option<PathBuf>,
    /// file: pacing.
    #[arg(long, value_enum, default_value = "realtime")]
    pace: Pace,
    /// file: start again at the end.
    #[arg(long = "loop")]
    looping: bool,
    /// udp: address to bind (the host interface the DCA1000 sends to; TI: 192.168.33.30).
    #[arg(long, default_value = "192.168.33.30:4098")]
    udp_bind: SocketAddr,
    /// udp: the only sender accepted, IP or IP:PORT (the DCA1000 FPGA; TI: 192.168.33.180).
    #[arg(long, default_value = "192.168.33.180")]
    udp_source: SourceFilter,
    /// udp: kernel receive buffer to ask for.
    #[arg(long, default_value_t = 16 * 1024 * 1024)]
    udp_rcvbuf_bytes: usize,
    /// Exit after this many published frames.
    #[arg(long)]
    max_frames: Option<u64>,
    #[command(flatten)]
    common: CommonArgs,
}

fn make_source(args: &Args, cfg: &RadarConfig) -> Result<Box<dyn AdcSource>> {
    Ok(match args.source {
        SourceKind::Sim => {
            let epoch_ns = args.sim_epoch_ns.unwrap_or_else(monotonic_ns);
            let src = SimSource::new(&args.scenario, cfg, args.seed, epoch_ns)
                .with_context(|| format!("loading scenario {:?}", args.scenario))?;
            Box::new(src.with_pacing(Pacing::Ahead).render_asap(args.render_asap))
        }
        SourceKind::File => {
            let Some(path) = args.adc.clone() else {
                bail!("--source file needs --adc <capture.bin>");
            };
            let pacing = match args.pace {
                Pace::Realtime => Pacing::Ahead,
                Pace::Fast => Pacing::Fast,
            };
            let mut src = FileSource::open(&path, cfg, pacing, args.looping)
                .with_context(|| format!("opening ADC capture {}", path.display()))?;
            if let Some(epoch) = args.sim_epoch_ns {
                src = src.with_start_ns(epoch);
            }
            Box::new(src)
        }
        SourceKind::Udp => {
            let src = UdpSource::bind(
                cfg,
                UdpSourceConfig {
                    bind: args.udp_bind,
                    source: args.udp_source,
                    rcvbuf_bytes: args.udp_rcvbuf_bytes,
                    ..UdpSourceConfig::default()
                },
            )
            .with_context(|| format!("binding UDP {}", args.udp_bind))?;
            tracing::info!(addr = %src.local_addr(), source = %args.udp_source, "listening for DCA1000 packets");
            Box::new(src)
        }
    })
}

/// Sleeps until `t_ns` (monotonic), waking for shutdown; true if shutdown was requested.
fn sleep_until(node: &IpcNode, t_ns: u64) -> bool {
    loop {
        let now = monotonic_ns();
        if now >= t_ns {
            return node.shutdown_requested();
        }
        if node.shutdown_requested() {
            return true;
        }
        let left = t_ns - now;
        std::thread::sleep(Duration::from_nanos(left.min(50_000_000)));
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = RadarConfig::from_file(&args.cfg)
        .with_context(|| format!("loading radar config {}", args.cfg.display()))?;
    let mut source = make_source(&args, &cfg)?;
    let template = AdcHeader {
        num_chirps: cfg.chirps_per_frame as u32,
        num_rx: cfg.num_rx() as u32,
        num_samples: cfg.num_samples as u32,
        ..Default::default()
    };
    let len = cfg.adc_frame_len();
    if template.len() != len {
        bail!(
            "radar config {}: ADC frame of {len} samples is not chirps × rx × samples",
            args.cfg.display()
        );
    }

    let mut ctx = ProcessContext::start(Stage::RadarIngest.name(), &args.common)?;
    let output: SlicePublisher<CI16, AdcHeader> =
        SlicePublisher::open(&ctx.node, names::ADC, &ServiceSizing::ADC, len)?;
    output.prefault_or_warn();
    let lat = &mut ctx.telemetry.latency;
    let h_produce = lat.register("produce")?;
    let h_age = lat.register("age")?;
    let h_late = lat.register("late")?;
    tracing::info!(source = ?args.source, samples = len, period_ms = cfg.frame_period_ms, "radar_ingest ready");

    while ctx.running() {
        let start_at = source.next_start_ns();
        if start_at > 0 && sleep_until(&ctx.node, start_at) {
            break;
        }
        let mut loan = match output.loan(len) {
            Ok(l) => l,
            Err(e) => {
                ctx.telemetry.counters.errors += 1;
                tracing::warn!(error = %e, "no ADC sample to loan");
                if ctx.node.sleep_interruptible(Duration::from_millis(10)) {
                    break;
                }
                continue;
            }
        };
        let t0 = monotonic_ns();
        let next = source.next_frame(loan.payload_mut());
        ctx.telemetry.counters.rejected = source.rejected();
        let frame = match next {
            Ok(Some(f)) => f,
            Ok(None) if source.finished() => {
                tracing::info!("end of input");
                break;
            }
            Ok(None) => continue, // receive timeout or simulated outage: nothing to publish
            Err(e) => {
                // A source error (bad capture, socket failure) ends the process with the reason;
                // the supervisor decides about a restart.
                return Err(e).context("radar source");
            }
        };
        let tel = &mut ctx.telemetry;
        tel.counters.dropped_overflow += frame.skipped_frames;
        tel.counters.dropped_late += frame.late_frames;
        tel.latency
            .record(h_produce, monotonic_ns().saturating_sub(t0));
        if frame.due_ns > 0 && sleep_until(&ctx.node, frame.due_ns) {
            break;
        }
        let t_pub = monotonic_ns();
        let h = loan.header_mut();
        *h = template;
        h.lost_packets = frame.lost_packets;
        h.zero_filled_bytes = frame.zero_filled_bytes;
        h.frame.seq = frame.seq;
        h.frame.t_capture_ns = if frame.t_capture_ns > 0 {
            frame.t_capture_ns
        } else {
            t_pub
        };
        h.frame.t_sensor_wall_ns = if frame.t_wall_ns > 0 {
            frame.t_wall_ns
        } else {
            wall_ns()
        };
        h.frame.flags = frame.flags;
        h.frame.stamp(Stage::RadarIngest, t_pub);
        let age = h.frame.age_ns(t_pub);
        if let Err(e) = loan.send() {
            ctx.telemetry.counters.errors += 1;
            tracing::warn!(error = %e, seq = frame.seq, "ADC publish failed");
            continue;
        }
        let tel = &mut ctx.telemetry;
        tel.counters.produced += 1;
        tel.counters.processed += 1;
        if frame.is_incomplete() {
            tel.counters.incomplete += 1;
            tel.counters.missing_bytes += frame.zero_filled_bytes;
        }
        tel.latency.record(h_age, age);
        if frame.due_ns > 0 {
            tel.latency
                .record(h_late, t_pub.saturating_sub(frame.due_ns));
        }
        tracing::trace!(seq = frame.seq, "ADC frame published");
        if args.max_frames.is_some_and(|m| tel.counters.produced >= m) {
            break;
        }
    }
    source.log_summary();
    ctx.finish();
    Ok(())
}
