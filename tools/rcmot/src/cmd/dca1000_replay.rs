//! `rcmot dca1000-replay`.

/// Arguments of `rcmot dca1000-replay`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot dca1000-replay` is not available in this build yet")
}
