//! `rcmot-recorder`: records rcmot services into one MCAP file ([`rcmot_recorder`]). Started
//! by the supervisor for a pipeline file's `[record]` section, or by hand:
//! `rcmot-recorder --namespace demo --output run.mcap --channels tracks/fusion,adc`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::{CommonArgs, ProcessContext};
use rcmot_recorder::node::RecorderNode;
use rcmot_recorder::{Recorder, RecorderConfig, ensure_parent, parse_channels};

/// MCAP recorder process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-recorder", version)]
struct Args {
    /// The MCAP file to write.
    #[arg(long)]
    output: PathBuf,
    /// Services to record, comma separated (`adc,camera_frames,radar_detections,
    /// camera_detections,calibration,tracks/fusion,tracks/radar,tracks/camera,telemetry,
    /// ra_power,rad`; `all` = everything but `rad`).
    #[arg(long, value_delimiter = ',', default_value = "all")]
    channels: Vec<String>,
    /// Samples in flight between the receive loop and the writer thread; more are dropped
    /// (counted), never waited for.
    #[arg(long, default_value_t = 16)]
    queue_frames: usize,
    /// Camera frames as JPEG (Foxglove CompressedImage) instead of raw bytes.
    #[arg(long)]
    compress_images: bool,
    /// JPEG quality (1..=100).
    #[arg(long, default_value_t = 80)]
    jpeg_quality: u8,
    /// Write only the rcmot channels, no Foxglove views.
    #[arg(long)]
    no_foxglove: bool,
    /// Camera intrinsics FX,FY,CX,CY (px): each calibration also becomes a
    /// `foxglove.FrameTransform` on /foxglove/tf, the camera pose in the radar frame it implies.
    #[arg(long, value_delimiter = ',', value_name = "FX,FY,CX,CY")]
    camera_intrinsics: Option<Vec<f64>>,
    /// Store a file as an attachment: NAME=PATH (e.g. radar.cfg=configs/radar/x.cfg).
    #[arg(long)]
    attach: Vec<String>,
    /// Extra recording metadata: KEY=VALUE.
    #[arg(long)]
    meta: Vec<String>,
    #[command(flatten)]
    common: CommonArgs,
}

fn pair(s: &str, what: &str) -> Result<(String, String)> {
    s.split_once('=')
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .with_context(|| format!("--{what} {s:?}: expected NAME=VALUE"))
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let channels = parse_channels(&args.channels).context("--channels")?;
    let mut cfg = RecorderConfig {
        path: args.output.clone(),
        channels,
        queue_frames: args.queue_frames,
        compress_images: args.compress_images,
        jpeg_quality: args.jpeg_quality,
        foxglove: !args.no_foxglove,
        camera_intrinsics: match args.camera_intrinsics.as_deref() {
            None => None,
            Some(&[fx, fy, cx, cy])
                if [fx, fy, cx, cy].iter().all(|v| v.is_finite() && *v > 0.0) =>
            {
                Some([fx, fy, cx, cy])
            }
            Some(v) => anyhow::bail!(
                "--camera-intrinsics {v:?}: expected four finite positive pixel values FX,FY,CX,CY"
            ),
        },
        ..Default::default()
    };
    for a in &args.attach {
        let (name, path) = pair(a, "attach")?;
        cfg.attachments.push((name, PathBuf::from(path)));
    }
    for m in &args.meta {
        let (k, v) = pair(m, "meta")?;
        cfg.metadata.insert(k, v);
    }
    cfg.metadata
        .insert("namespace".into(), args.common.namespace());
    ensure_parent(&cfg.path)
        .with_context(|| format!("creating the directory of {}", cfg.path.display()))?;

    let mut ctx = ProcessContext::start("recorder", &args.common)?;
    let started = std::time::Instant::now();
    let offset = shm_types::wall_ns() as i64 - shm_types::monotonic_ns() as i64;
    let mut rec = Recorder::start(&cfg, offset)
        .with_context(|| format!("starting the recording {}", cfg.path.display()))?;
    let mut node = RecorderNode::open(&ctx.node, &cfg.channels, offset)
        .context("subscribing the recorded services")?;
    tracing::info!(path = %cfg.path.display(), channels = ?cfg.channels, "recording");
    while ctx.running() {
        let timeout = ctx.wait_timeout();
        node.step(&mut ctx, &mut rec, timeout);
    }
    // What arrived between the last wait and the shutdown request.
    node.drain(&mut ctx, &mut rec);
    let dropped = rec.dropped();
    let wall_s = started.elapsed().as_secs_f64();
    let cpu_s = cpu_seconds();
    let mut extra = std::collections::BTreeMap::new();
    extra.insert("wall_s".to_string(), format!("{wall_s:.3}"));
    extra.insert("cpu_s".to_string(), format!("{cpu_s:.3}"));
    let summary = rec.finish(extra);
    let result = match summary {
        Ok(s) => {
            tracing::info!(
                path = %cfg.path.display(),
                messages = s.messages,
                bytes = s.bytes,
                dropped,
                missed_upstream = node.missed(),
                wall_s,
                cpu_s,
                mb_per_s = s.bytes as f64 / 1e6 / wall_s.max(1e-9),
                cpu_percent = 100.0 * cpu_s / wall_s.max(1e-9),
                "recording written"
            );
            Ok(())
        }
        Err(e) => {
            ctx.telemetry.counters.errors += 1;
            Err(anyhow::Error::new(e).context(format!("writing {}", cfg.path.display())))
        }
    };
    ctx.finish();
    result
}

/// User + system CPU time of this process (all threads) so far, seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: `rusage` is plain data, zero-initialised; getrusage only writes into it.
    let ru = unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut ru);
        ru
    };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}
