//! `rcmot cfd-eval`: one CFD (built-in or learned) on a simulated recording — pair precision
//! and recall, calibration error after 30 s and 120 s, decalibration recovery, fusion MOTA
//! (`rcmot_offline::cfd_eval`; docs/calibration.md has the comparison and the script that
//! regenerates it).
//!
//! ```text
//! rcmot cfd-eval --recording rec/ [--cfd builtin|onnx] [--models models/] [--json]
//! ```

use anyhow::{Context, Result};
use rcmot_offline::cfd_eval::{CfdEvalOptions, LearnedCfd, evaluate};
use std::path::PathBuf;

/// Arguments of `rcmot cfd-eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Simulated recording directory (`rcmot sim`).
    #[arg(long)]
    pub recording: PathBuf,
    /// `builtin` (the default CFD) or `onnx` (the learned one: the radar branch in the radar
    /// detector, the image branch in the camera detector, the head in calibrator and tracker).
    #[arg(long, default_value = "builtin")]
    pub cfd: rcmot_assoc::cfd::CfdKind,
    /// Directory of the learned CFD (`cfd_radar.onnx`, `cfd_image.onnx`, `cfd_head.onnx`).
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// The camera detector run on the rendered frames.
    #[arg(long, default_value = "models/camera_detector.onnx")]
    pub camera_model: PathBuf,
    /// Calibration TOML (default: the built-in defaults; its `cfd` is overridden by --cfd).
    #[arg(long)]
    pub calib_config: Option<PathBuf>,
    /// Radar detector TOML (default: CFAR; the learned CFD's `[cfd]` radar branch is added).
    #[arg(long)]
    pub detector_config: Option<PathBuf>,
    /// Print JSON instead of a summary line.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let learned = match args.cfd {
        rcmot_assoc::cfd::CfdKind::Builtin => None,
        rcmot_assoc::cfd::CfdKind::Onnx => {
            let l = LearnedCfd::in_dir(&args.models);
            for p in [&l.radar, &l.image, &l.head] {
                anyhow::ensure!(
                    p.is_file(),
                    "--cfd onnx: {} is missing (tools/train/cfd.py makes it)",
                    p.display()
                );
            }
            Some(l)
        }
    };
    let calib = match &args.calib_config {
        Some(p) => rcmot_calibrate::CalibConfig::load(p)
            .with_context(|| format!("calibration config {}", p.display()))?,
        None => Default::default(),
    };
    let opts = CfdEvalOptions {
        camera_model: args.camera_model.clone(),
        learned,
        detector: match &args.detector_config {
            Some(p) => rcmot_radar_detect::DetectorConfig::from_file(p)
                .with_context(|| format!("detector config {}", p.display()))?,
            None => Default::default(),
        },
        calib,
        track: Default::default(),
    };
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(0)
    };
    let r = evaluate(&args.recording, &opts, &mut |d, t| {
        bar.set_length(t);
        bar.set_position(d);
    })
    .with_context(|| format!("cfd-eval on {}", args.recording.display()))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let f = |x: Option<f32>| x.map_or("-".to_string(), |v| format!("{v:.2} m"));
        println!(
            "{} cfd {}: pairs {} (precision {:.3}, recall {:.3} of {} pairable), first estimate {}, \
             CamToRad 30 s {} / 120 s {}, decalibration recovery {:?}, fusion MOTA {:.1} FPR {:.1}",
            r.recording,
            r.cfd,
            r.pairs,
            r.pair_precision,
            r.pair_recall,
            r.pairable,
            r.first_estimate_s
                .map_or("-".to_string(), |s| format!("{s:.1} s")),
            f(r.cam_to_rad_30s_m),
            f(r.cam_to_rad_120s_m),
            r.decalibration
                .iter()
                .map(|d| d.reconverged_after_s)
                .collect::<Vec<_>>(),
            r.fusion_mota,
            r.fusion_fpr
        );
    }
    Ok(())
}
