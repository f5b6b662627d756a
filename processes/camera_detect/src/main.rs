//! `rcmot-camera-detect`: publishes one `CameraDetections` per camera frame (simulator boxes, a
//! recording's camera.csv, images, or camera frames from shared memory through a YOLO model), built in place in the loaned sample
//! ([`rcmot_camera_detect::node`]; the runner paces, stamps and sends).

use anyhow::Result;
use clap::Parser;
use rcmot_camera_detect::frames_node::FramesStage;
use rcmot_camera_detect::node::{CameraArgs, CameraNode, SourceKind};
use rcmot_ipc::CommonArgs;
use rcmot_ipc::runtime::{SourceArgs, StageArgs, run_source, run_stage};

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
    if args.camera.source == SourceKind::Frames {
        // Pixels from camera_ingest: a stage on the camera_frames service.
        let cfg = args.camera.frames_config()?;
        let stage = StageArgs {
            max_frames: args.run.max_frames,
        };
        run_stage::<FramesStage>(cfg, &args.common, &stage)?;
        return Ok(());
    }
    let argv: Vec<String> = std::env::args().collect();
    if argv.windows(2).any(|w| w[0] == "--source" && w[1] == "sim")
        || argv.iter().any(|a| a == "--source=sim")
    {
        tracing::warn!("--source sim is deprecated: use --source sim-boxes");
    }
    run_source::<CameraNode>(args.camera, &args.common, &args.run)?;
    Ok(())
}
