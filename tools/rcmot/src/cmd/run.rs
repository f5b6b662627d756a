//! `rcmot run`.

/// Arguments of `rcmot run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot run` is not available in this build yet")
}
