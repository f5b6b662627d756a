//! `rcmot bench`.

/// Arguments of `rcmot bench`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot bench` is not available in this build yet")
}
