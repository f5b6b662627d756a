//! `rcmot bench <which>`: benchmarks that need real processes. One module per benchmark under
//! `bench/`: `ipc` (shared-memory hop vs socket copy), `e2e` (whole pipeline latency, drops,
//! /dev/shm, RSS), `capacity` (frame-rate sweep).

pub mod capacity;
pub mod e2e;
pub mod ipc;

/// Arguments of `rcmot bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
}

#[derive(Debug, clap::Subcommand)]
enum Which {
    /// One shared-memory hop of a full RadCube between two pinned processes vs a Unix socket copy.
    Ipc(ipc::Args),
    /// The whole pipeline at the sensor rate: end-to-end and per-stage latency, drops, /dev/shm, RSS.
    E2e(e2e::Args),
    /// Highest radar frame rate the whole pipeline sustains with zero drops.
    Capacity(capacity::Args),
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.which {
        Which::Ipc(a) => ipc::run(a),
        Which::E2e(a) => e2e::run(a),
        Which::Capacity(a) => capacity::run(a),
    }
}
