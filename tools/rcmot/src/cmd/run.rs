//! `rcmot run [pipeline.toml]`: the supervised pipeline (default `configs/demo.toml`).

use anyhow::Context as _;
use rcmot_supervisor::config::{PipelineConfig, ProcessConfig, RestartPolicy};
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
    /// Also start the live viewer (`rcmot-viewer`: its web page and the Foxglove WebSocket
    /// protocol on one port) as a supervised process, and print its URL.
    #[arg(long)]
    pub view: bool,
    /// Listen address of the viewer started by `--view` (loopback by default: anyone who can
    /// reach the port sees the live data).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub view_listen: String,
}

/// Name of the viewer process `--view` adds to the pipeline.
pub const VIEWER_PROCESS: &str = "viewer";

/// The `[[process]]` entry `--view` adds: the viewer on the run's namespace, restarted on
/// failure, checked by its heartbeat only (it consumes whatever is published).
pub fn viewer_process(listen: &str) -> ProcessConfig {
    ProcessConfig {
        name: VIEWER_PROCESS.to_owned(),
        binary: "rcmot-viewer".to_owned(),
        args: vec![
            "--namespace".into(),
            "{namespace}".into(),
            "--listen".into(),
            listen.to_owned(),
        ],
        env: Default::default(),
        core: None,
        realtime_priority: None,
        restart: RestartPolicy::OnFailure,
        max_restarts: 5,
        restart_delay_ms: 200,
        restart_window_s: 60.0,
        enabled: true,
        stall_timeout_ms: None,
        on_stall: None,
        upstream: Vec::new(),
    }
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
    if args.view {
        if cfg.process.iter().any(|p| p.name == VIEWER_PROCESS) {
            anyhow::bail!(
                "--view: {} already has a process named {VIEWER_PROCESS:?}",
                path.display()
            );
        }
        let addr: std::net::SocketAddr = args.view_listen.parse().with_context(|| {
            format!(
                "--view-listen {:?}: not an address host:port",
                args.view_listen
            )
        })?;
        if addr.port() == 0 {
            anyhow::bail!(
                "--view-listen needs a fixed port: its URL is printed before the viewer starts"
            );
        }
        cfg.process.push(viewer_process(&args.view_listen));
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
    if args.view {
        println!(
            "live view: http://{0}/  (Foxglove app: open connection → Foxglove WebSocket → ws://{0})",
            args.view_listen
        );
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_viewer_entry_is_a_valid_process_of_the_demo_pipeline() {
        let mut cfg = PipelineConfig::load(&default_pipeline()).unwrap();
        cfg.process.push(viewer_process("127.0.0.1:0"));
        cfg.validate("test").unwrap();
        let v = cfg.process.last().unwrap();
        assert_eq!(v.binary, "rcmot-viewer");
        assert!(v.args.windows(2).any(|w| w == ["--listen", "127.0.0.1:0"]));
        assert!(v.upstream.is_empty(), "heartbeat stall rule only");
    }
}
