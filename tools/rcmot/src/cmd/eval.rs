//! `rcmot eval`.

/// Arguments of `rcmot eval`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot eval` is not available in this build yet")
}
