//! `rcmot detect`.

/// Arguments of `rcmot detect`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot detect` is not available in this build yet")
}
