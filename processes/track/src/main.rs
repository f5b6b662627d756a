//! `rcmot-track`: tracking and fusion of radar and camera detections with the current
//! calibration; publishes radar, camera and fusion track lists ([`rcmot_track::stage`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{StageArgs, run_stage};
use rcmot_track::TrackConfig;
use rcmot_track::stage::{TrackStage, TrackStageConfig};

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
    /// Fusion stage 1 with the learned CFD head (e.g. models/cfd_head.onnx) instead of the
    /// built-in CFD; the detectors must then publish the CFD embeddings (radar_detect `[cfd]`,
    /// camera_detect --cfd-image-model).
    #[arg(long)]
    cfd_model: Option<PathBuf>,
    #[command(flatten)]
    stage: StageArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let mut track = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading tracker config {}", p.display()))?;
            TrackConfig::parse(&text)
                .with_context(|| format!("parsing tracker config {}", p.display()))?
        }
        None => TrackConfig::default(),
    };
    if let Some(d) = args.debug_delay_ms {
        track.debug_delay_ms = d;
        track.validate().context("--debug-delay-ms")?;
    }
    let max_age_ns = args.max_age_ms.saturating_mul(1_000_000);
    run_stage::<TrackStage>(
        TrackStageConfig {
            track,
            max_age_ns,
            cfd_model: args.cfd_model,
        },
        &args.common,
        &args.stage,
    )?;
    Ok(())
}
