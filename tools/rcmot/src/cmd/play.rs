//! `rcmot play`: republishes an MCAP recording's rcmot channels into iceoryx2.
//!
//! ```text
//! rcmot play rec.mcap --namespace N [--speed X | --as-fast-as-possible | --lockstep]
//!            [--channels radar_detections,camera_detections]
//! ```
//!
//! The recording is checked first (truncation, corruption, schema versions: see
//! `rcmot_mcap::read`); playback itself is `rcmot_mcap::play::play`.

use anyhow::{Context, Result};
use rcmot_ipc::{CommonArgs, ProcessContext};
use rcmot_mcap::play::{Pacing, play};
use rcmot_mcap::{RcmotChannel, Recording};
use std::path::PathBuf;

/// Arguments of `rcmot play`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP recording.
    pub recording: PathBuf,
    /// iceoryx2 namespace to publish into.
    #[arg(long)]
    pub namespace: String,
    /// Playback speed relative to the recorded timing (with --lockstep: a frame goes out
    /// after its acknowledgements and not before its sensor time / speed; default there: as
    /// fast as the consumers acknowledge).
    #[arg(long, conflicts_with = "as_fast_as_possible")]
    pub speed: Option<f64>,
    /// Publish without waiting.
    #[arg(long, conflicts_with = "lockstep")]
    pub as_fast_as_possible: bool,
    /// Lockstep with the consumers (calibrate, track started with --lockstep): each detection
    /// frame only after the previous one was consumed, in sensor-time order.
    #[arg(long)]
    pub lockstep: bool,
    /// Services to republish (default: every recorded one; in lockstep,
    /// radar_detections,camera_detections).
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    if let Some(speed) = args.speed
        && !(speed.is_finite() && speed > 0.0)
    {
        anyhow::bail!("--speed {speed}: must be > 0");
    }
    let rec = Recording::open(&args.recording)?;
    let mut channels = Vec::new();
    for c in &args.channels {
        channels.push(
            RcmotChannel::from_service(c.trim())
                .with_context(|| format!("--channels: unknown service {c:?}"))?,
        );
    }
    let pacing = if args.lockstep {
        if channels.is_empty() {
            channels = vec![
                RcmotChannel::RadarDetections,
                RcmotChannel::CameraDetections,
            ];
        }
        Pacing::Lockstep { speed: args.speed }
    } else if args.as_fast_as_possible {
        Pacing::AsFastAsPossible
    } else {
        Pacing::Recorded {
            speed: args.speed.unwrap_or(1.0),
        }
    };
    let common = CommonArgs {
        namespace: Some(args.namespace.clone()),
        telemetry_ms: 0,
        name: Some("play".into()),
        ..Default::default()
    };
    let mut ctx = ProcessContext::start("play", &common).context("opening the node")?;
    let summary = play(&mut ctx, &rec, &channels, pacing)
        .with_context(|| format!("playing {}", args.recording.display()))?;
    drop(ctx);
    let total: u64 = summary.published.values().sum();
    println!(
        "{}: {total} messages published into namespace {} ({} skipped)",
        args.recording.display(),
        args.namespace,
        summary.skipped
    );
    for (service, n) in &summary.published {
        println!("  {service:<20} {n}");
    }
    Ok(())
}
