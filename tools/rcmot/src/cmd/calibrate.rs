//! `rcmot calibrate`: fit radar–camera homographies from a pairs CSV, or run the online
//! calibration over a recording and print a Table VI style report (RadToCam px, CamToRad m and
//! RA bins; both target planes, with and without Up/Down).
//!
//! The scoring of `--recording` is evaluator-side: it reads `gt.csv` and `scenario.toml` (true
//! camera pose, via `rcmot_sim`) only to decide which ground-truth object a camera detection shows;
//! the calibrators themselves never see truth.

use anyhow::{Context, bail};
use rcmot_calibrate::offline::{Event, error_of, run_recording};
use rcmot_calibrate::{CalibConfig, OnlineCalibrator, TargetPlane};
use serde_json::json;
use shm_types::Calibration;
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
    /// Also write every radar detection of the run to this CSV (`--recording`, for analysis):
    /// `frame,t_ns,range_m,azimuth_rad,x_m,y_m,velocity_mps,snr_db,extent_range_m,extent_cross_m`.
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

fn cal_json(c: &Calibration) -> serde_json::Value {
    json!({
        "mode": c.calib_mode().name(),
        "split": c.split != 0,
        "split_v_px": c.split_v_px,
        "image_height_px": c.image_height_px,
        "upper": c.upper,
        "lower": c.lower,
        "inliers_upper": c.inliers_upper,
        "inliers_lower": c.inliers_lower,
        "reproj_error_px": c.reproj_error_px,
        "reproj_error_m": c.reproj_error_m,
        "window_pairs": c.window_pairs,
        "epoch": c.epoch,
        "flags": c.flags,
    })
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
    let mut v = cal_json(&c);
    v["pairs"] = json!(pairs.len());
    v["sampled_upper"] = json!(fit.sampled.0);
    v["sampled_lower"] = json!(fit.sampled.1);
    v["image_width_px"] = json!(w);
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

/// One scored camera detection.
type Scored = rcmot_sim::truth_score::ScoredDetection;

/// The four setups of the report.
const SETUPS: [(TargetPlane, bool, &str); 4] = [
    (TargetPlane::Cartesian, true, "cartesian + Up/Down"),
    (TargetPlane::Cartesian, false, "cartesian single"),
    (TargetPlane::Polar, true, "polar + Up/Down"),
    (TargetPlane::Polar, false, "polar single"),
];

fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        f32::NAN
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

/// Evaluator-side truth: which GT object each camera detection shows.
type Truth = rcmot_sim::truth_score::CameraTruth;

#[derive(Debug, Default, Clone)]
struct Series {
    /// (t_ns, CamToRad m) of each scored detection under the online calibration current then.
    online: Vec<(u64, f32)>,
    first_estimate_ns: Option<u64>,
    estimates: u32,
    reestimated: u32,
}

fn errors(
    c: &Calibration,
    scored: &[Scored],
    rres: f32,
    abins: u32,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (mut px, mut m, mut bins) = (Vec::new(), Vec::new(), Vec::new());
    for s in scored {
        if let Some(e) = error_of(c, s.u, s.v, s.x, s.y, rres, abins) {
            px.push(e.rad_to_cam_px);
            m.push(e.cam_to_rad_m);
            bins.push(e.cam_to_rad_bins);
        }
    }
    (px, m, bins)
}

/// Median CamToRad over 1 s bins of the online series.
fn per_second(series: &[(u64, f32)]) -> Vec<(f64, f32)> {
    let mut bins: std::collections::BTreeMap<u64, Vec<f32>> = Default::default();
    for (t, e) in series {
        bins.entry(t / 1_000_000_000).or_default().push(*e);
    }
    bins.into_iter()
        .map(|(s, mut v)| (s as f64, median(&mut v)))
        .collect()
}

/// Recovery after a decalibration at `t_e`: (pre-event median, peak, seconds until the 1 s
/// median is back within max(1.5 × pre, pre + 0.3 m) and stays there).
fn recovery(series: &[(u64, f32)], t_e: f64) -> Option<(f32, f32, Option<f64>)> {
    let secs = per_second(series);
    let mut pre: Vec<f32> = series
        .iter()
        .filter(|(t, _)| (*t as f64 * 1e-9) < t_e && (*t as f64 * 1e-9) >= t_e - 3.0)
        .map(|x| x.1)
        .collect();
    let pre = median(&mut pre);
    if !pre.is_finite() {
        return None;
    }
    let after: Vec<_> = secs.iter().filter(|(s, _)| *s >= t_e.floor()).collect();
    let peak = after.iter().map(|x| x.1).fold(0.0f32, f32::max);
    let ok = |e: f32| e <= (1.5 * pre).max(pre + 0.3);
    let mut rec = None;
    for (i, (s, _)) in after.iter().enumerate() {
        if *s > t_e && after[i..].iter().all(|x| ok(x.1)) {
            rec = Some(*s + 1.0 - t_e);
            break;
        }
    }
    Some((pre, peak, rec))
}

fn run_rec(args: &Args, base: CalibConfig, dir: &Path) -> anyhow::Result<()> {
    let cfgs: Vec<CalibConfig> = SETUPS
        .iter()
        .map(|(plane, updown, _)| {
            let mut c = base.clone();
            c.mode = *plane;
            c.sampling.updown = *updown;
            c
        })
        .collect();
    let mut truth = match Truth::load(dir) {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::warn!("no truth scoring: {e:#}");
            None
        }
    };
    let mut scored: Vec<Scored> = Vec::new();
    let mut series = vec![Series::default(); cfgs.len()];
    let mut frame_scored = Vec::new();
    let mut rres = 0.195f32;
    let mut abins = 256u32;
    let mut dump = String::from(
        "frame,t_ns,range_m,azimuth_rad,x_m,y_m,velocity_mps,snr_db,extent_range_m,extent_cross_m\n",
    );
    let summary = run_recording(dir, &Default::default(), &cfgs, |ev| match ev {
        Event::Camera {
            detections,
            calibrations,
        } => {
            if let Some(t) = truth.as_mut() {
                frame_scored.clear();
                t.score_frame(detections, &mut frame_scored);
                for (i, c) in calibrations.iter().enumerate() {
                    if let (Some(c), Some(s)) = (c, series.get_mut(i)) {
                        for f in &frame_scored {
                            if let Some(e) = error_of(c, f.u, f.v, f.x, f.y, rres, abins) {
                                s.online.push((f.t_ns, e.cam_to_rad_m));
                            }
                        }
                    }
                }
                scored.extend_from_slice(&frame_scored);
            }
        }
        Event::Estimate { index, calibration } => {
            if let Some(s) = series.get_mut(index) {
                s.estimates += 1;
                s.first_estimate_ns
                    .get_or_insert(calibration.frame.t_capture_ns);
                if calibration.flags & Calibration::FLAG_REESTIMATED != 0 {
                    s.reestimated += 1;
                }
            }
        }
        Event::Radar(r) => {
            if args.dump_radar.is_some() {
                use std::fmt::Write as _;
                for d in r.as_slice() {
                    let _ = writeln!(
                        dump,
                        "{},{},{:.3},{:.4},{:.3},{:.3},{:.3},{:.1},{:.2},{:.2}",
                        r.frame.seq,
                        r.frame.t_capture_ns,
                        d.range_m,
                        d.azimuth_rad,
                        d.x_m,
                        d.y_m,
                        d.velocity_mps,
                        d.snr_db,
                        d.extent_range_m,
                        d.extent_cross_m
                    );
                }
            }
        }
    })
    .with_context(|| format!("running the online calibration on {}", dir.display()))?;
    if let Some(p) = &args.dump_radar {
        std::fs::write(p, dump).with_context(|| format!("writing {}", p.display()))?;
    }
    rres = summary.range_resolution_m;
    abins = summary.azimuth_bins;

    let decal = truth
        .as_ref()
        .map(|t| t.decal_times_s())
        .unwrap_or_default();
    let mut rows = Vec::new();
    for (i, (_, _, name)) in SETUPS.iter().enumerate() {
        let st = summary.stats.get(i).copied().unwrap_or_default();
        let fin = summary.final_calibrations.get(i).copied().flatten();
        let s = &series[i];
        let mut row = json!({
            "setup": name,
            "pairs": st.pairs,
            "estimates": s.estimates,
            "decalibrations_detected": st.decalibrations,
            "first_estimate_s": s.first_estimate_ns.map(|t| t as f64 * 1e-9),
        });
        if let Some(c) = fin {
            row["calibration"] = cal_json(&c);
            if truth.is_some() {
                // Final calibration scored on the detections after the last decalibration
                // event (the pose it was estimated for).
                let t_last = decal.iter().copied().fold(0.0f64, f64::max);
                let sel: Vec<Scored> = scored
                    .iter()
                    .copied()
                    .filter(|s| s.t_ns as f64 * 1e-9 >= t_last)
                    .collect();
                let (mut px, mut m, mut bins) = errors(&c, &sel, rres, abins);
                row["final"] = json!({
                    "detections": px.len(),
                    "rad_to_cam_px_median": median(&mut px),
                    "rad_to_cam_px_mean": mean(&px),
                    "cam_to_rad_m_median": median(&mut m),
                    "cam_to_rad_m_mean": mean(&m),
                    "cam_to_rad_bins_median": median(&mut bins),
                });
            }
        }
        if truth.is_some() {
            let mut on: Vec<f32> = s.online.iter().map(|x| x.1).collect();
            let n_scored = scored.len();
            row["online"] = json!({
                "scored_detections": on.len(),
                "all_detections": n_scored,
                "cam_to_rad_m_median": median(&mut on),
            });
            let rec: Vec<_> = decal
                .iter()
                .map(|&t_e| match recovery(&s.online, t_e) {
                    Some((pre, peak, r)) => json!({"event_s": t_e, "pre_m": pre, "peak_m": peak, "reconverged_after_s": r}),
                    None => json!({"event_s": t_e, "pre_m": null}),
                })
                .collect();
            if !rec.is_empty() {
                row["decalibration"] = json!(rec);
                row["online_per_second_m"] = json!(per_second(&s.online));
            }
        }
        rows.push(row);
    }
    if let (Some(p), Some(Some(c))) = (&args.save, summary.final_calibrations.first()) {
        rcmot_calibrate::save(p, c).with_context(|| format!("saving {}", p.display()))?;
    }
    let report = json!({
        "recording": dir.display().to_string(),
        "radar_frames": summary.radar_frames,
        "camera_frames": summary.camera_frames,
        "radar_detections": summary.radar_detections,
        "image_size": [summary.image_size.0, summary.image_size.1],
        "setups": rows,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "online calibration of {}: {} radar frames ({} detections), {} camera frames",
        dir.display(),
        summary.radar_frames,
        summary.radar_detections,
        summary.camera_frames
    );
    println!(
        "{:<22} {:>7} {:>6} {:>9} {:>12} {:>12} {:>12} {:>12}",
        "setup",
        "pairs",
        "est.",
        "first s",
        "RadToCam px",
        "CamToRad m",
        "CamToRad bin",
        "online m"
    );
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.2}"));
    for r in &rows {
        println!(
            "{:<22} {:>7} {:>6} {:>9} {:>12} {:>12} {:>12} {:>12}",
            r["setup"].as_str().unwrap_or(""),
            r["pairs"].as_u64().unwrap_or(0),
            r["estimates"].as_u64().unwrap_or(0),
            f(&r["first_estimate_s"]),
            f(&r["final"]["rad_to_cam_px_median"]),
            f(&r["final"]["cam_to_rad_m_median"]),
            f(&r["final"]["cam_to_rad_bins_median"]),
            f(&r["online"]["cam_to_rad_m_median"]),
        );
        if let Some(d) = r["decalibration"].as_array() {
            for e in d {
                println!(
                    "    decalibration at {} s: error {} m before, peak {} m, re-converged after {} s",
                    f(&e["event_s"]),
                    f(&e["pre_m"]),
                    f(&e["peak_m"]),
                    f(&e["reconverged_after_s"])
                );
            }
        }
    }
    println!(
        "(medians; RadToCam/CamToRad of the final calibration vs ground truth, online = calibration current at each frame)"
    );
    Ok(())
}
