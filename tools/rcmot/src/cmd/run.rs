//! `rcmot run [pipeline.toml]`: the supervised pipeline (default `configs/demo.toml`).

use anyhow::Context as _;
use rcmot_supervisor::config::PipelineConfig;
use rcmot_supervisor::runtime::{self, RunOptions, StatusMode};
use std::path::{Path, PathBuf};

/// Arguments of `rcmot run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Pipeline file (default: configs/demo.toml, looked up in the current directory and next to
    /// the repository the executable was built in).
    pub pipeline: Option<PathBuf>,
    /// Run time in seconds (0 = until Ctrl-C); overrides `[run] duration_s`.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Output directory of the run report; overrides `[run] output_dir`.
    #[arg(long, short)]
    pub output_dir: Option<PathBuf>,
    /// iceoryx2 namespace; overrides `[run] namespace`.
    #[arg(long)]
    pub namespace: Option<String>,
    /// Simulated scenario (preset name or TOML path); overrides `[run] scenario`.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Simulation seed; overrides `[run] sim_seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Real-time mode (SCHED_FIFO + mlockall, falls back with a warning); overrides `[run] realtime`.
    #[arg(long)]
    pub realtime: bool,
    /// Extra directory searched for the process binaries (before the executable's own directory).
    #[arg(long)]
    pub bin_dir: Vec<PathBuf>,
    /// Live status: auto (in place on a terminal), plain, off.
    #[arg(long, default_value = "auto", value_parser = ["auto", "plain", "off"])]
    pub status: String,
    /// Stop after this many fused track lists (0 = no limit).
    #[arg(long, default_value_t = 0)]
    pub stop_after_tracks: u64,
}

/// The default pipeline: `configs/demo.toml` in the current directory, else in the source tree
/// this binary was built from.
pub fn default_pipeline() -> PathBuf {
    let local = PathBuf::from("configs/demo.toml");
    if local.exists() {
        return local;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/demo.toml");
    if built.exists() { built } else { local }
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args.pipeline.clone().unwrap_or_else(default_pipeline);
    let mut cfg = PipelineConfig::load(&path)?;
    if let Some(d) = args.duration_s {
        cfg.run.duration_s = d;
    }
    if let Some(ns) = &args.namespace {
        cfg.run.namespace = ns.clone();
    }
    if let Some(s) = &args.scenario {
        cfg.run.scenario = s.clone();
    }
    if let Some(s) = args.seed {
        cfg.run.sim_seed = s;
    }
    if args.realtime {
        cfg.run.realtime = true;
    }
    cfg.validate("command line overrides")?;
    let status = match args.status.as_str() {
        "plain" => StatusMode::Plain,
        "off" => StatusMode::Off,
        _ => StatusMode::Auto,
    };
    let mut opts = RunOptions::new(&path, status);
    opts.bin_dirs = args.bin_dir;
    opts.output_dir = args.output_dir;
    opts.stop_after_tracks = args.stop_after_tracks;
    let outcome =
        runtime::run(&cfg, &opts).with_context(|| format!("running {}", path.display()))?;
    let failures = outcome.summary.failures();
    if !failures.is_empty() {
        anyhow::bail!(
            "the run had failures: {} (see {}/latency.txt and {}/logs)",
            failures.join("; "),
            outcome.output_dir.display(),
            outcome.output_dir.display()
        );
    }
    Ok(())
}
