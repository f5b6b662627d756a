//! `rcmot-radar-ingest`: publishes ADC frames (`[CI16]` + `AdcHeader`) from the simulator, a
//! DCA1000 `.bin` capture or the live DCA1000 UDP stream, written straight into the loaned
//! shared-memory sample ([`rcmot_radar_ingest::node`]; the runner paces, stamps and sends).

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{SourceArgs, run_source};
use rcmot_radar::RadarConfig;
use rcmot_radar_ingest::node::{IngestArgs, IngestConfig, IngestSource};

/// Radar ingest process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-ingest", version)]
struct Args {
    #[command(flatten)]
    ingest: IngestArgs,
    #[command(flatten)]
    run: SourceArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let radar = RadarConfig::from_file(&args.ingest.cfg)
        .with_context(|| format!("loading radar config {}", args.ingest.cfg.display()))?;
    let cfg = IngestConfig {
        args: args.ingest,
        radar,
    };
    run_source::<IngestSource>(cfg, &args.common, &args.run)?;
    Ok(())
}
