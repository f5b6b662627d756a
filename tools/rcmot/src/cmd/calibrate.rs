//! `rcmot calibrate`: fit radar–camera homographies from a pairs CSV, or run the online
//! calibration over a recording and print a Table VI style report (RadToCam px, CamToRad m and
//! RA bins; both target planes, with and without Up/Down).
//!
//! `--recording` runs the offline pipeline and prints the typed report of
//! `rcmot_offline::calib_report` (the evaluation lives there, not in the CLI). Its scoring is
//! evaluator-side: it reads `gt.csv` and `scenario.toml` (true camera pose, via `rcmot_sim`) only
//! to decide which ground-truth object a camera detection shows; the calibrators never see truth.

use anyhow::{Context, bail};
use rcmot_calibrate::{CalibConfig, OnlineCalibrator, TargetPlane};
use rcmot_offline::calib_report::{CalibrationSummary, ReportOptions, evaluate};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// CSV of point pairs `u,v,x,y` (or `u,v,range_m,azimuth_rad` in polar mode); a header line
    /// naming the columns is optional.
    #[arg(long, conflicts_with = "recording")]
    pub pairs: Option<PathBuf>,
    /// Recording directory: run the whole online calibration offline and report its errors.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Target plane for `--pairs` (`--recording` always reports both).
    #[arg(long, value_enum, default_value = "cartesian")]
    pub mode: Mode,
    /// Fit a single matrix instead of the Up/Down pair (`--pairs`).
    #[arg(long)]
    pub no_updown: bool,
    /// Use every pair, no block sampling (`--pairs`).
    #[arg(long)]
    pub no_sampling: bool,
    /// Image height in pixels (`--pairs`; default: the config's `image_height_px`, else from the
    /// data, max v + 1 ≤ 16384). Pairs outside the image are refused with their line.
    #[arg(long)]
    pub image_height: Option<u32>,
    /// Image width in pixels (`--pairs`; default: the config's `image_width_px`, else from the
    /// data, max u + 1 ≤ 16384).
    #[arg(long)]
    pub image_width: Option<u32>,
    /// Calibration config TOML (`CalibConfig`); command-line flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With `--recording`: radar detector TOML (`radar_detect --config`, e.g.
    /// `configs/radar_detect_tdm.toml`; default: built-in CFAR settings).
    #[arg(long)]
    pub detector_config: Option<PathBuf>,
    /// RANSAC threshold in pixels (overrides the config).
    #[arg(long)]
    pub threshold_px: Option<f64>,
    /// Write the final calibration of the default setup (cartesian, Up/Down) to this file
    /// (`--recording`), or the fit (`--pairs`).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Print the report as JSON (`--recording`; `--pairs` always prints JSON).
    #[arg(long)]
    pub json: bool,
    /// Also write every radar detection of the run to this CSV (`--recording`, for analysis), in
    /// the `rcmot detect` format (`frame,t_ns,range_m,azimuth_rad,x,y,...`, docs/detection.md).
    #[arg(long)]
    pub dump_radar: Option<PathBuf>,
}

/// Target plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Image → radar ground (x, y) m.
    Cartesian,
    /// Image → (range m, azimuth rad).
    Polar,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut base = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            CalibConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => CalibConfig::default(),
    };
    if let Some(t) = args.threshold_px {
        base.ransac.threshold = t;
    }
    match (&args.pairs, &args.recording) {
        (Some(p), None) => run_pairs(&args, base, p),
        (None, Some(d)) => run_rec(&args, base, d),
        _ => bail!("give --pairs <pairs.csv> or --recording <dir>"),
    }
}

fn parse_pairs(
    path: &Path,
    polar: bool,
    width: Option<u32>,
    height: Option<u32>,
) -> anyhow::Result<rcmot_calibrate::pairs::Pairs> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(rcmot_calibrate::pairs::parse_pairs_sized(
        &text,
        &path.display().to_string(),
        polar,
        width,
        height,
    )?)
}

fn run_pairs(args: &Args, mut cfg: CalibConfig, path: &Path) -> anyhow::Result<()> {
    let polar = args.mode == Mode::Polar;
    // The image size: command line, then the calibration config; an unknown edge is bounded by
    // the largest supported image and taken from the data. Pairs outside it are refused (line).
    let nonzero = |v: u32| (v > 0).then_some(v);
    let parsed = parse_pairs(
        path,
        polar,
        args.image_width.or(nonzero(cfg.image_width_px)),
        args.image_height.or(nonzero(cfg.image_height_px)),
    )?;
    let pairs = parsed.pairs;
    let (w, h) = parsed.image_size;
    cfg.mode = if polar {
        TargetPlane::Polar
    } else {
        TargetPlane::Cartesian
    };
    if args.no_updown {
        cfg.sampling.updown = false;
    }
    if args.no_sampling {
        cfg.sampling.block_px = 1;
        cfg.sampling.stride = 1;
    }
    cfg.min_spread_fraction = 0.0;
    let mut cal = OnlineCalibrator::new(cfg).context("calibration config")?;
    let fit = cal
        .fit_pairs(&pairs, w, h)
        .with_context(|| format!("fitting {} pairs from {}", pairs.len(), path.display()))?;
    let mut c = fit.calibration;
    c.epoch = 1;
    if let Some(p) = &args.save {
        rcmot_calibrate::save(p, &c).with_context(|| format!("saving {}", p.display()))?;
    }
    let mut v = serde_json::to_value(CalibrationSummary::from(&c))?;
    v["pairs"] = json!(pairs.len());
    v["sampled_upper"] = json!(fit.sampled.0);
    v["sampled_lower"] = json!(fit.sampled.1);
    v["image_width_px"] = json!(w);
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

fn run_rec(args: &Args, base: CalibConfig, dir: &Path) -> anyhow::Result<()> {
    let mut dump = args.dump_radar.as_ref().map(|_| {
        let mut d = String::from(rcmot_offline::CSV_HEADER);
        d.push('\n');
        d
    });
    let detector = crate::cmd::detect::load_config(args.detector_config.as_ref())?;
    let report = evaluate(dir, &ReportOptions { base, detector }, |f| {
        if let Some(d) = dump.as_mut() {
            rcmot_offline::write_csv_rows(f.index, f.t_ns, f.detections, d);
        }
    })
    .with_context(|| format!("running the online calibration on {}", dir.display()))?;
    if let (Some(p), Some(d)) = (&args.dump_radar, &dump) {
        std::fs::write(p, d).with_context(|| format!("writing {}", p.display()))?;
    }
    if let (Some(p), Some(c)) = (&args.save, &report.default_calibration) {
        rcmot_calibrate::save(p, c).with_context(|| format!("saving {}", p.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}
