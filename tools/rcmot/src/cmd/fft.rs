//! `rcmot fft`.

/// Arguments of `rcmot fft`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot fft` is not available in this build yet")
}
