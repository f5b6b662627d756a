//! `rcmot latency`.

/// Arguments of `rcmot latency`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot latency` is not available in this build yet")
}
