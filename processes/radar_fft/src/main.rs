//! `rcmot-radar-fft`: subscribes ADC frames, computes the RAD cube straight into the loaned
//! shared-memory sample and publishes it with the RA power map ([`rcmot_radar_fft::node`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{StageArgs, run_stage};
use rcmot_radar::RadarConfig;
use rcmot_radar_fft::FftOptions;
use rcmot_radar_fft::node::{FftStage, FftStageConfig};

/// Range–azimuth–Doppler FFT process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-fft", version)]
struct Args {
    /// TI mmWave CLI profile of the radar.
    #[arg(long, default_value = "configs/radar/awr1843_rad256.cfg")]
    cfg: PathBuf,
    /// TOML with FFT options (azimuth_bins, range_window, doppler_window, clutter_removal).
    #[arg(long)]
    fft_config: Option<PathBuf>,
    #[command(flatten)]
    stage: StageArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let radar = RadarConfig::from_file(&args.cfg)
        .with_context(|| format!("loading radar config {}", args.cfg.display()))?;
    let options = FftOptions::load_or_default(args.fft_config.as_deref()).context("FFT config")?;
    run_stage::<FftStage>(FftStageConfig { radar, options }, &args.common, &args.stage)?;
    Ok(())
}
