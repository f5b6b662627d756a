//! `rcmot calibrate`.

/// Arguments of `rcmot calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot calibrate` is not available in this build yet")
}
