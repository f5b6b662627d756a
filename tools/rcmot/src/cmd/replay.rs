//! `rcmot replay`.

/// Arguments of `rcmot replay`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot replay` is not available in this build yet")
}
