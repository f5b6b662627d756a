//! `rcmot sim`.

/// Arguments of `rcmot sim`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot sim` is not available in this build yet")
}
