//! `rcmot validate`.

/// Arguments of `rcmot validate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot validate` is not available in this build yet")
}
