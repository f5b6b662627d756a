//! `rcmot dca1000-replay`: streams a `.bin` capture as DCA1000 UDP data packets, one frame per
//! frame period (absolute schedule, no drift), packets spread over the frame's chirp time like
//! the real board so a receiver's socket buffer is not flooded.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use rcmot_ipc::runtime::sleep_until_ns;
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::BinReader;
use rcmot_radar::udp::{MAX_PACKET_BYTES, MAX_PAYLOAD_BYTES, Packetizer, encode_packet};
use shm_types::monotonic_ns;

/// Arguments of `rcmot dca1000-replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// TI mmWave CLI profile of the capture.
    #[arg(long)]
    pub cfg: PathBuf,
    /// DCA1000 raw capture.
    #[arg(long)]
    pub adc: PathBuf,
    /// Receiver address.
    #[arg(long, default_value = "127.0.0.1:4098")]
    pub to: SocketAddr,
    /// Start again at the end of the file (the byte counter keeps counting up).
    #[arg(long = "loop")]
    pub looping: bool,
    /// Frames per second (default: the profile's frame rate).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Payload bytes per packet (≤ 1456).
    #[arg(long, default_value_t = MAX_PAYLOAD_BYTES)]
    pub packet_bytes: usize,
    /// Stop after this many frames.
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Packets sent back to back before waiting for their scheduled time.
    #[arg(long, default_value_t = 16)]
    pub burst_packets: usize,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let cfg = RadarConfig::from_file(&args.cfg)?;
    let mut reader = BinReader::open(&args.adc, cfg.adc_frame_bytes)?;
    if reader.file_bytes() == 0 {
        bail!("{}: capture is empty", args.adc.display());
    }
    let period_ns = match args.rate_hz {
        Some(r) if r > 0.0 && r.is_finite() => (1e9 / r).round() as u64,
        Some(r) => bail!("--rate-hz {r}: must be a positive number"),
        None => cfg.frame_period_ns(),
    }
    .max(1);
    if args.packet_bytes == 0 || args.packet_bytes > MAX_PAYLOAD_BYTES {
        bail!(
            "--packet-bytes {}: must be 1..={MAX_PAYLOAD_BYTES}",
            args.packet_bytes
        );
    }
    // Chirps of one frame take this long on the board; spread packets over it.
    let active_ns = ((cfg.chirps_per_frame as f64 * cfg.chirp_slot_s * 1e9) as u64).min(period_ns);
    let socket = UdpSocket::bind(if args.to.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    })
    .context("binding the sending socket")?;
    let mut packets = Packetizer::new(args.packet_bytes);
    let mut raw = vec![0u8; cfg.adc_frame_bytes];
    let mut pkt = [0u8; MAX_PACKET_BYTES];
    let start = monotonic_ns();
    let mut sent_frames = 0u64;
    let mut late_frames = 0u64;
    tracing::info!(
        "replaying {} ({} frames) to {} every {:.3} ms",
        args.adc.display(),
        reader.complete_frames(),
        args.to,
        period_ns as f64 / 1e6
    );
    loop {
        if args.max_frames.is_some_and(|m| sent_frames >= m) {
            break;
        }
        let mut n = reader.read_raw(&mut raw)?;
        if n == 0 {
            if !args.looping || sent_frames == 0 {
                break;
            }
            reader.seek_frame(0)?;
            n = reader.read_raw(&mut raw)?;
            if n == 0 {
                break;
            }
        }
        let frame_start = start + sent_frames * period_ns;
        if monotonic_ns() > frame_start + period_ns {
            late_frames += 1;
        }
        sleep_until_ns(frame_start);
        let data = raw.get(..n).unwrap_or(&raw);
        let total = data.len().max(1) as u64;
        let mut in_burst = 0;
        let mut sent_bytes = 0u64;
        for (seq, offset, payload) in packets.packets(data) {
            let len = encode_packet(seq, offset, payload, &mut pkt)?;
            socket
                .send_to(&pkt[..len], args.to)
                .with_context(|| format!("sending to {}", args.to))?;
            sent_bytes += payload.len() as u64;
            in_burst += 1;
            if in_burst >= args.burst_packets.max(1) {
                in_burst = 0;
                sleep_until_ns(frame_start + active_ns * sent_bytes / total);
            }
        }
        sent_frames += 1;
        tracing::trace!(frame = sent_frames - 1, "frame sent");
    }
    eprintln!(
        "sent {sent_frames} frames ({} bytes) to {}; {late_frames} frames started late",
        packets.byte_offset(),
        args.to
    );
    Ok(())
}
