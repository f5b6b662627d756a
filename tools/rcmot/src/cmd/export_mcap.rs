//! `rcmot export-mcap <recording dir> <out.mcap>`: a simulator (or any) recording directory
//! as an MCAP file (`rcmot_offline::mcap::export`): `adc` and `camera_detections` channels as
//! the live sources publish them, the other files as attachments.

use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `rcmot export-mcap`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (radar.cfg, adc.bin, camera.csv, meta.json).
    pub recording: PathBuf,
    /// The MCAP file to write.
    pub out: PathBuf,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let s = rcmot_offline::mcap::export(&args.recording, &args.out)?;
    println!(
        "{}: {} radar frames, {} camera frames, {:.1} MB",
        args.out.display(),
        s.radar_frames,
        s.camera_frames,
        s.bytes as f64 / 1e6
    );
    Ok(())
}
