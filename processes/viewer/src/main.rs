//! `rcmot-viewer`: live view of a running pipeline in the browser and in the Foxglove app
//! ([`rcmot_viewer::node`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use rcmot_ipc::CommonArgs;
use rcmot_viewer::ViewerConfig;

/// Live viewer: serves the Foxglove WebSocket protocol and a web page on one local port.
#[derive(Debug, Parser)]
#[command(name = "rcmot-viewer", version)]
struct Args {
    /// Listen address; the default binds loopback only (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:8765")]
    listen: String,
    /// Most images per second on each image channel (camera, RA heatmap).
    #[arg(long, default_value_t = 10.0)]
    image_fps: f32,
    /// Camera images are decimated to at most this width (pixels).
    #[arg(long, default_value_t = 640)]
    image_max_width: u32,
    /// JPEG quality of the camera images (1..=100).
    #[arg(long, default_value_t = 75)]
    jpeg_quality: u8,
    /// Dynamic range of the RA heatmap below its peak (dB).
    #[arg(long, default_value_t = 40.0)]
    ra_dynamic_range_db: f32,
    /// Positions kept per track trail.
    #[arg(long, default_value_t = 40)]
    trail_len: usize,
    /// Messages queued per client before they are dropped.
    #[arg(long, default_value_t = 64)]
    queue_len: usize,
    /// Field of view drawn in the bird's-eye view (degrees, full angle).
    #[arg(long, default_value_t = 120.0)]
    fov_deg: f32,
    /// Range shown in the bird's-eye view (metres).
    #[arg(long, default_value_t = 50.0)]
    max_range_m: f32,
    /// Write the bound address (host:port) to this file once listening.
    #[arg(long)]
    addr_file: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = ViewerConfig {
        listen: args.listen,
        image_fps: args.image_fps,
        image_max_width: args.image_max_width,
        jpeg_quality: args.jpeg_quality,
        ra_dynamic_range_db: args.ra_dynamic_range_db,
        trail_len: args.trail_len,
        queue_len: args.queue_len,
        fov_deg: args.fov_deg,
        max_range_m: args.max_range_m,
        addr_file: args.addr_file,
    };
    rcmot_viewer::node::run(cfg, &args.common)?;
    Ok(())
}
