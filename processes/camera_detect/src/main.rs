//! `rcmot-camera-detect`: publishes one `CameraDetections` per camera frame (simulator, a
//! recording's camera.csv, or images through a YOLO model), built in place in the loaned sample
//! ([`rcmot_camera_detect::node`]; the runner paces, stamps and sends).

use anyhow::Result;
use clap::Parser;
use rcmot_camera_detect::node::{CameraArgs, CameraNode};
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{SourceArgs, run_source};

/// Camera detection process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-camera-detect", version)]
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
    run_source::<CameraNode>(args.camera, &args.common, &args.run)?;
    Ok(())
}
