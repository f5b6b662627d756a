//! `rcmot-calibrate`: online calibration from radar and camera detections, publishing and
//! persisting every new `Calibration` ([`rcmot_calibrate::node`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_calibrate::CalibConfig;
use rcmot_calibrate::node::{CalibrateStage, CalibrateStageConfig};
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{StageArgs, run_stage};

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
    stage: StageArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    // `load` names the file in its errors and resolves `cfd_model` relative to it.
    let calib = match &args.config {
        Some(path) => CalibConfig::load(path)
            .with_context(|| format!("calibration config {}", path.display()))?,
        None => CalibConfig::default(),
    };
    let cfg = CalibrateStageConfig {
        calib,
        state_file: args.state_file,
    };
    run_stage::<CalibrateStage>(cfg, &args.common, &args.stage)?;
    Ok(())
}
