//! `rcmot render`.

/// Arguments of `rcmot render`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot render` is not available in this build yet")
}
