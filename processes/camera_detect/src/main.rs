//! `rcmot-camera-detect`: publishes one `CameraDetections` per camera frame, built in place in
//! the loaned sample.
//!
//! - `--source sim`: camera frame `j` is captured at `sim_epoch + offset + j·period` of the
//!   scenario (the same epoch as the radar's `sim` source, so both see one world); a camera
//!   outage of the scenario publishes nothing.
//! - `--source csv`: replays a recording's `camera.csv` (`frame,t_ns,class,conf,u0,v0,u1,v1`),
//!   frame by frame at `sim_epoch + t_ns` (`--pace realtime`, default) or as fast as possible;
//!   the image size comes from the recording's `meta.json` next to the CSV, else
//!   `--image-width/--image-height`.
//! - `--source images`: a directory of image files through a YOLO ONNX model
//!   (`rcmot_camera_detect::ImageSource`; `--model`, `--onnxruntime`, `--timestamps`).
//!
//! Every detection gets the library's built-in 128-d camera feature
//! (`rcmot_camera_detect::builtin_feature`) unless the source computed one.
//!
//! Latency histograms: `produce` (generate / parse into the loan), `age` (capture → published),
//! `late` (published − scheduled time).
//!
//! The sources are `rcmot_camera_detect`'s: `sim` and `csv` paced *ahead* on the shared epoch
//! (they return at once with the due time; this loop waits interruptibly and publishes then),
//! `images` paced by itself. `seq` is gap-free per run (outage frames are not published).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use rcmot_camera_detect::{CameraSource, CsvSource, ImageSource, Pacing, SimSource};
use rcmot_ipc::{CommonArgs, IpcNode, ProcessContext, ValuePublisher};
use shm_types::{
    CameraDetections, ServiceSizing, Stage, monotonic_ns, service_names as names, wall_ns,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SourceKind {
    /// Built-in simulator (live, truth-free).
    Sim,
    /// A recording's camera.csv.
    Csv,
    /// Image files through a YOLO ONNX model.
    Images,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Pace {
    /// At the recorded capture times.
    Realtime,
    /// As fast as possible.
    Fast,
}

/// Camera detection process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-camera-detect", version)]
struct Args {
    /// Where detections come from.
    #[arg(long, value_enum, default_value = "sim")]
    source: SourceKind,
    /// sim: scenario preset name or TOML path.
    #[arg(long, default_value = "campus-street")]
    scenario: String,
    /// sim: seed (same seed → same data as `rcmot sim`).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// sim / csv: time 0 of the scenario / recording as CLOCK_MONOTONIC ns (default: now).
    #[arg(long)]
    sim_epoch_ns: Option<u64>,
    /// csv: the camera.csv of a recording.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// csv: pacing.
    #[arg(long, value_enum, default_value = "realtime")]
    pace: Pace,
    /// csv: image width when the recording has no meta.json.
    #[arg(long, default_value_t = 640)]
    image_width: u32,
    /// csv: image height when the recording has no meta.json.
    #[arg(long, default_value_t = 480)]
    image_height: u32,
    /// images: directory of image files.
    #[arg(long)]
    images: Option<PathBuf>,
    /// images: YOLO ONNX model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// images: `file,t_ns` timestamp list (default: files by name at 30 fps).
    #[arg(long)]
    timestamps: Option<PathBuf>,
    /// images: ONNX Runtime library (default: the usual search, see rcmot_onnx).
    #[arg(long)]
    onnxruntime: Option<PathBuf>,
    /// Exit after this many published frames.
    #[arg(long)]
    max_frames: Option<u64>,
    #[command(flatten)]
    common: CommonArgs,
}

fn make_source(args: &Args) -> Result<Box<dyn CameraSource>> {
    let epoch_ns = args.sim_epoch_ns.unwrap_or_else(monotonic_ns);
    let pacing = match args.pace {
        Pace::Realtime => Pacing::Realtime,
        Pace::Fast => Pacing::AsFastAsPossible,
    };
    Ok(match args.source {
        SourceKind::Sim => Box::new(
            SimSource::new(&args.scenario, args.seed, epoch_ns)
                .with_context(|| format!("loading scenario {:?}", args.scenario))?,
        ),
        SourceKind::Csv => {
            let Some(path) = args.csv.clone() else {
                bail!("--source csv needs --csv <camera.csv>");
            };
            let meta = path.parent().map(|d| d.join("meta.json"));
            let (size, period_ns) = match meta.filter(|m| m.exists()) {
                Some(m) => {
                    let meta = rcmot_recording::read_meta(&m)
                        .with_context(|| format!("reading {}", m.display()))?;
                    ((meta.image_width, meta.image_height), meta.camera_period_ns)
                }
                None => ((args.image_width, args.image_height), 0),
            };
            let src = CsvSource::from_csv(&path, size, period_ns, pacing)
                .with_context(|| format!("reading {}", path.display()))?;
            Box::new(src.with_epoch(epoch_ns))
        }
        SourceKind::Images => {
            let (Some(dir), Some(model)) = (args.images.clone(), args.model.clone()) else {
                bail!("--source images needs --images <dir> and --model <yolo.onnx>");
            };
            let cfg = rcmot_camera_detect::ImageSourceConfig {
                dir,
                timestamps: args.timestamps.clone(),
                period_ms: 1000.0 / 30.0,
                model,
                class_names: None,
                feature_model: None,
                onnxruntime: args.onnxruntime.clone(),
                provider: Default::default(),
                layout: Default::default(),
                conf_threshold: 0.25,
                iou_threshold: 0.45,
                pacing,
            };
            Box::new(ImageSource::open(&cfg).context("opening the image source")?)
        }
    })
}

/// Gives every detection without a feature the built-in one.
fn fill_features(d: &mut CameraDetections) {
    let (w, h) = (d.image_width, d.image_height);
    let n = d.as_slice().len();
    for det in d.detections.iter_mut().take(n) {
        if det.feature.iter().all(|&x| x == 0.0) {
            det.feature = rcmot_camera_detect::builtin_feature(det, w, h);
        }
    }
}

/// Sleeps until `t_ns` (monotonic), waking for shutdown; true if shutdown was requested.
fn sleep_until(node: &IpcNode, t_ns: u64) -> bool {
    loop {
        let now = monotonic_ns();
        if node.shutdown_requested() {
            return true;
        }
        if now >= t_ns {
            return false;
        }
        std::thread::sleep(Duration::from_nanos((t_ns - now).min(50_000_000)));
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let mut source = make_source(&args)?;

    let mut ctx = ProcessContext::start(Stage::CameraDetect.name(), &args.common)?;
    let output: ValuePublisher<CameraDetections> = ValuePublisher::open(
        &ctx.node,
        names::CAMERA_DETECTIONS,
        &ServiceSizing::DETECTIONS,
    )?;
    let lat = &mut ctx.telemetry.latency;
    let h_produce = lat.register("produce")?;
    let h_age = lat.register("age")?;
    let h_late = lat.register("late")?;
    tracing::info!(source = ?args.source, "camera_detect ready");

    let mut seq = 0u64;
    while ctx.running() {
        let mut loan = match output.loan() {
            Ok(l) => l,
            Err(e) => {
                ctx.telemetry.counters.errors += 1;
                tracing::warn!(error = %e, "no detections sample to loan");
                if ctx.node.sleep_interruptible(Duration::from_millis(10)) {
                    break;
                }
                continue;
            }
        };
        let t0 = monotonic_ns();
        let Some(frame) = source.next(loan.payload_mut())? else {
            tracing::info!("end of input");
            break;
        };
        ctx.telemetry.counters.dropped_late += frame.skipped;
        fill_features(loan.payload_mut());
        ctx.telemetry
            .latency
            .record(h_produce, monotonic_ns().saturating_sub(t0));
        if frame.due_ns > 0 && sleep_until(&ctx.node, frame.due_ns) {
            break;
        }
        let t_pub = monotonic_ns();
        let d = loan.payload_mut();
        d.frame.seq = seq;
        d.frame.t_capture_ns = frame.t_capture_ns;
        d.frame.t_sensor_wall_ns = wall_ns();
        d.frame.stamp(Stage::CameraDetect, t_pub);
        let (count, overflow, age) = (d.count, d.overflow, d.frame.age_ns(t_pub));
        if let Err(e) = loan.send() {
            ctx.telemetry.counters.errors += 1;
            tracing::warn!(error = %e, seq, "camera detections publish failed");
            continue;
        }
        if overflow > 0 {
            tracing::debug!(
                seq,
                overflow,
                "camera detections beyond capacity were counted"
            );
        }
        seq += 1;
        let tel = &mut ctx.telemetry;
        tel.counters.produced += 1;
        tel.counters.processed += 1;
        tel.latency.record(h_age, age);
        if frame.due_ns > 0 {
            tel.latency
                .record(h_late, t_pub.saturating_sub(frame.due_ns));
        }
        tracing::trace!(seq, count, "camera detections published");
        if args.max_frames.is_some_and(|m| tel.counters.produced >= m) {
            break;
        }
    }
    ctx.finish();
    Ok(())
}
