//! `rcmot bench ipc` (H6a): publish→receive latency of a full RadCube over iceoryx2 vs a Unix
//! domain socket copy.

/// Arguments of `rcmot bench ipc`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the benchmark.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`rcmot bench ipc` is not available in this build yet")
}
