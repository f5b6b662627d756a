//! `rcmot-radar-ingest`: publishes ADC frames (`[CI16]` + `AdcHeader`) from the simulator, a
//! DCA1000 `.bin` capture or the live DCA1000 UDP stream. Every source writes straight into the
//! loaned shared-memory sample; the header carries `seq` (gap-free per run unless frames were
//! lost), `t_capture_ns` (frame complete), the wall clock and the `radar_ingest` stamp.
//!
//! - `--source sim`: frame `k` is complete at `sim_epoch + k·period` (CLOCK_MONOTONIC; the
//!   supervisor passes the same epoch to the camera), rendered into the loan ahead of time and
//!   sent at that instant; a radar outage of the scenario publishes nothing.
//! - `--source file`: paced at the frame period (`--pace realtime`) or as fast as possible;
//!   `--loop` restarts at the end; a truncated last frame is zero-filled and flagged.
//! - `--source udp`: DCA1000 packets reassembled by byte counter; lost packets are zero-filled,
//!   counted and flagged, never shift later data.
//!
//! Latency histograms: `produce` (render / read / reassemble into the loan), `age` (capture →
//! published), `late` (published − scheduled time, sim and realtime file).
//!
//! The sources are local to this binary until `rcmot_radar_ingest` provides them (same shape:
//! `next_frame(&mut self, out) -> Result<Option<SourceFrame>>`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use rcmot_ipc::{CommonArgs, IpcNode, ProcessContext, SlicePublisher};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReader, FrameRead};
use rcmot_radar::udp::{Reassembler, ReassemblerConfig, UdpReceiver};
use rcmot_sim::live::LiveRadar;
use shm_types::{
    AdcHeader, CI16, FrameHeader, ServiceSizing, Stage, monotonic_ns, service_names as names,
    wall_ns,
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
    /// file: the `.bin` capture.
    #[arg(long)]
    adc: Option<PathBuf>,
    /// file: pacing.
    #[arg(long, value_enum, default_value = "realtime")]
    pace: Pace,
    /// file: start again at the end.
    #[arg(long = "loop")]
    looping: bool,
    /// udp: address to bind.
    #[arg(long, default_value = "0.0.0.0:4098")]
    udp_bind: SocketAddr,
    /// udp: kernel receive buffer to ask for.
    #[arg(long, default_value_t = 16 * 1024 * 1024)]
    udp_rcvbuf_bytes: usize,
    /// Exit after this many published frames.
    #[arg(long)]
    max_frames: Option<u64>,
    #[command(flatten)]
    common: CommonArgs,
}

/// What a source reports about the frame it wrote.
#[derive(Debug, Clone, Copy, Default)]
struct SourceFrame {
    seq: u64,
    t_capture_ns: u64,
    t_wall_ns: u64,
    lost_packets: u32,
    zero_filled_bytes: u64,
    flags: u32,
    /// When the frame should be published (0 = at once).
    publish_at_ns: u64,
    /// Frames the source skipped because it fell behind.
    skipped: u64,
}

/// An ADC frame source writing into caller memory (the loaned sample).
trait AdcSource {
    /// Writes the next frame into `out`; `Ok(None)` = nothing right now (timeout, outage) or
    /// end of input (see [`AdcSource::finished`]).
    fn next_frame(&mut self, node: &IpcNode, out: &mut [CI16]) -> Result<Option<SourceFrame>>;
    /// True when no frame will ever come again.
    fn finished(&self) -> bool {
        false
    }
}

struct SimSource {
    radar: LiveRadar,
    epoch_ns: u64,
    period_ns: u64,
    next_index: u64,
    published: u64,
}

impl AdcSource for SimSource {
    fn next_frame(&mut self, _node: &IpcNode, out: &mut [CI16]) -> Result<Option<SourceFrame>> {
        let now = monotonic_ns();
        // Frame k is complete at epoch + k·period; never publish one that is more than a period
        // in the past (the renderer fell behind): skip to the current frame and count it.
        let current = now.saturating_sub(self.epoch_ns) / self.period_ns;
        let mut skipped = 0;
        if now > self.epoch_ns && current > self.next_index + 1 {
            skipped = current - self.next_index - 1;
            self.next_index = current - 1;
        }
        let k = self.next_index;
        self.next_index += 1;
        let due = self.epoch_ns + k * self.period_ns;
        if !self
            .radar
            .try_frame(k, out)
            .context("rendering the simulated ADC frame")?
        {
            return Ok(Some(SourceFrame {
                skipped,
                publish_at_ns: u64::MAX, // outage: nothing to publish
                ..Default::default()
            }));
        }
        let seq = self.published;
        self.published += 1;
        Ok(Some(SourceFrame {
            seq,
            t_capture_ns: due,
            flags: FrameHeader::FLAG_SIMULATED,
            publish_at_ns: due,
            skipped,
            ..Default::default()
        }))
    }
}

struct FileSource {
    reader: BinReader,
    path: PathBuf,
    pace: Pace,
    looping: bool,
    period_ns: u64,
    start_ns: u64,
    seq: u64,
    done: bool,
}

impl AdcSource for FileSource {
    fn next_frame(&mut self, _node: &IpcNode, out: &mut [CI16]) -> Result<Option<SourceFrame>> {
        if self.done {
            return Ok(None);
        }
        let mut read = self
            .reader
            .read_frame(out)
            .with_context(|| format!("reading {}", self.path.display()))?;
        if matches!(read, FrameRead::End) && self.looping && self.seq > 0 {
            self.reader
                .seek_frame(0)
                .with_context(|| format!("rewinding {}", self.path.display()))?;
            read = self
                .reader
                .read_frame(out)
                .with_context(|| format!("reading {}", self.path.display()))?;
        }
        let (flags, zero_filled) = match read {
            FrameRead::End => {
                self.done = true;
                return Ok(None);
            }
            FrameRead::Truncated {
                bytes_missing,
                index,
                ..
            } => {
                tracing::warn!(index, bytes_missing, file = %self.path.display(), "truncated last frame zero-filled");
                (
                    FrameHeader::FLAG_REPLAYED | FrameHeader::FLAG_INCOMPLETE,
                    bytes_missing as u64,
                )
            }
            _ => (FrameHeader::FLAG_REPLAYED, 0),
        };
        let seq = self.seq;
        self.seq += 1;
        let due = match self.pace {
            Pace::Realtime => self.start_ns + seq * self.period_ns,
            Pace::Fast => 0,
        };
        Ok(Some(SourceFrame {
            seq,
            t_capture_ns: due,
            zero_filled_bytes: zero_filled,
            flags,
            publish_at_ns: due,
            ..Default::default()
        }))
    }

    fn finished(&self) -> bool {
        self.done
    }
}

struct UdpSource {
    receiver: UdpReceiver,
    reassembler: Reassembler,
    last_lost: u64,
}

impl AdcSource for UdpSource {
    fn next_frame(&mut self, node: &IpcNode, out: &mut [CI16]) -> Result<Option<SourceFrame>> {
        loop {
            if let Some(r) = self.reassembler.pop_frame(out) {
                let info = r.context("decoding a reassembled DCA1000 frame")?;
                let mut flags = 0;
                if info.zero_filled_bytes > 0 {
                    flags |= FrameHeader::FLAG_INCOMPLETE;
                }
                let missing = self.reassembler.stats().missing_frames;
                let skipped = missing.saturating_sub(self.last_lost);
                self.last_lost = missing;
                return Ok(Some(SourceFrame {
                    seq: info.index,
                    t_capture_ns: info.t_complete_ns,
                    t_wall_ns: wall_ns(),
                    lost_packets: info.lost_packets,
                    zero_filled_bytes: info.zero_filled_bytes,
                    flags,
                    publish_at_ns: 0,
                    skipped,
                }));
            }
            if node.shutdown_requested() {
                return Ok(None);
            }
            match self.receiver.recv().context("receiving DCA1000 packets")? {
                Some(packet) => {
                    if let Err(e) = self.reassembler.push(packet, monotonic_ns()) {
                        tracing::debug!(error = %e, "malformed UDP packet ignored");
                    }
                }
                None => {
                    // Receive timeout: give incomplete frames up after the stream paused.
                    self.reassembler.flush(monotonic_ns());
                    if self.reassembler.ready_frames() == 0 {
                        return Ok(None);
                    }
                }
            }
        }
    }
}

fn make_source(args: &Args, cfg: &RadarConfig) -> Result<Box<dyn AdcSource>> {
    let period_ns = cfg.frame_period_ns().max(1);
    Ok(match args.source {
        SourceKind::Sim => {
            let radar = LiveRadar::new(&args.scenario, cfg, args.seed)
                .with_context(|| format!("loading scenario {:?}", args.scenario))?;
            let now = monotonic_ns();
            let epoch_ns = args.sim_epoch_ns.unwrap_or(now);
            // Start at the first frame not yet in the past.
            let first = now.saturating_sub(epoch_ns).div_ceil(period_ns);
            Box::new(SimSource {
                period_ns: radar.period_ns().max(1),
                radar,
                epoch_ns,
                next_index: first,
                published: 0,
            })
        }
        SourceKind::File => {
            let Some(path) = args.adc.clone() else {
                bail!("--source file needs --adc <capture.bin>");
            };
            let reader = BinReader::open(&path, cfg.adc_frame_bytes)
                .with_context(|| format!("opening ADC capture {}", path.display()))?;
            if reader.complete_frames() == 0 && reader.trailing_bytes() == 0 {
                bail!("ADC capture {} holds no frame", path.display());
            }
            Box::new(FileSource {
                reader,
                path,
                pace: args.pace,
                looping: args.looping,
                period_ns,
                start_ns: args.sim_epoch_ns.unwrap_or_else(monotonic_ns),
                seq: 0,
                done: false,
            })
        }
        SourceKind::Udp => {
            let receiver = UdpReceiver::bind(
                args.udp_bind,
                args.udp_rcvbuf_bytes,
                Duration::from_millis(50),
            )
            .with_context(|| format!("binding UDP {}", args.udp_bind))?;
            tracing::info!(addr = %receiver.local_addr(), rcvbuf = receiver.rcvbuf_bytes(), "listening for DCA1000 packets");
            let reassembler = Reassembler::new(ReassemblerConfig {
                frame_bytes: cfg.adc_frame_bytes,
                ..ReassemblerConfig::default()
            });
            Box::new(UdpSource {
                receiver,
                reassembler,
                last_lost: 0,
            })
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
    let lat = &mut ctx.telemetry.latency;
    let h_produce = lat.register("produce")?;
    let h_age = lat.register("age")?;
    let h_late = lat.register("late")?;
    tracing::info!(source = ?args.source, samples = len, period_ms = cfg.frame_period_ms, "radar_ingest ready");

    while ctx.running() {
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
        let frame = match source.next_frame(&ctx.node, loan.payload_mut()) {
            Ok(Some(f)) => f,
            Ok(None) if source.finished() => {
                tracing::info!("end of input");
                break;
            }
            Ok(None) => continue,
            Err(e) => {
                // A source error (bad capture, socket failure) ends the process with the reason;
                // the supervisor decides about a restart.
                return Err(e);
            }
        };
        let tel = &mut ctx.telemetry;
        tel.counters.dropped_late += frame.skipped;
        if frame.publish_at_ns == u64::MAX {
            // simulated outage: the loan goes back unsent; wait for the next frame slot
            drop(loan);
            continue;
        }
        tel.latency
            .record(h_produce, monotonic_ns().saturating_sub(t0));
        if frame.publish_at_ns > 0 && sleep_until(&ctx.node, frame.publish_at_ns) {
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
        tel.latency.record(h_age, age);
        if frame.publish_at_ns > 0 {
            tel.latency
                .record(h_late, t_pub.saturating_sub(frame.publish_at_ns));
        }
        tracing::trace!(seq = frame.seq, "ADC frame published");
        if args.max_frames.is_some_and(|m| tel.counters.produced >= m) {
            break;
        }
    }
    ctx.finish();
    Ok(())
}
