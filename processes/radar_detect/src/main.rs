//! `rcmot-radar-detect`: subscribes RAD cubes (and the FFT's RA power maps), detects objects
//! straight into a loaned `RadarDetections` sample and publishes it
//! ([`rcmot_radar_detect::node`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{StageArgs, run_stage};
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_detect::node::DetectStage;

/// Radar detection process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-detect", version)]
struct Args {
    /// Detector TOML (backend, cfar, grouping, yolo); default: built-in CFAR settings.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    stage: StageArgs,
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
    run_stage::<DetectStage>(cfg, &args.common, &args.stage)?;
    Ok(())
}
