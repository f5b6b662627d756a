//! `rcmot-camera-ingest`: publishes camera frames (`[u8]` + `CameraFrameHeader`) from the
//! simulator's renderer or an image directory, written straight into the loaned shared-memory
//! sample ([`rcmot_camera_ingest::node`]; the runner paces, stamps and sends).

use anyhow::Result;
use clap::Parser;
use rcmot_camera_ingest::node::{CameraArgs, CameraIngest};
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{SourceArgs, run_source};

/// Camera ingest process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-camera-ingest", version)]
struct Args {
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    run: SourceArgs,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    run_source::<CameraIngest>(args.camera, &args.common, &args.run)?;
    Ok(())
}
