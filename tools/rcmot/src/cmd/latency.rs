//! `rcmot latency <run-dir>`: prints the latency and frame-accounting report of a finished run
//! again, rebuilt from its `latency.hlog` and `run.json`.

use anyhow::Context as _;
use std::path::PathBuf;

/// Arguments of `rcmot latency`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run directory written by `rcmot run`.
    pub run_dir: PathBuf,
    /// Markdown instead of plain text.
    #[arg(long)]
    pub markdown: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    use rcmot_supervisor::report;
    let (summary, latency) = report::load_run_dir(&args.run_dir)
        .with_context(|| format!("reading run directory {}", args.run_dir.display()))?;
    if args.markdown {
        let pipeline =
            std::fs::read_to_string(args.run_dir.join(report::files::PIPELINE)).unwrap_or_default();
        print!("{}", report::format_markdown(&summary, &latency, &pipeline));
    } else {
        print!("{}", report::format_text(&summary, &latency));
    }
    Ok(())
}
