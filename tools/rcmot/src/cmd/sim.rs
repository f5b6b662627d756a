//! `rcmot sim`: simulate a scenario (preset or TOML file) into a recording directory.
//!
//! ```text
//! rcmot sim --scenario controlled-1 --out rec/c1 [--seconds 10] [--seed 7]
//! rcmot sim --list
//! rcmot sim --site site-intersection --rigs w,e --out rec/site [--seconds 20]
//! ```
//!
//! `--site` writes one recording per rig under `<out>/<rig>/` plus the site ground truth
//! `<out>/site_gt.csv` and `<out>/site.toml` (rcmot_sim::site).

use anyhow::Context;
use rcmot_sim::{PRESETS, RecordOptions, Scenario, write_recording};
use std::path::PathBuf;

/// Arguments of `rcmot sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Preset name (see --list) or path of a scenario TOML file.
    #[arg(long, required_unless_present_any = ["list", "site"], conflicts_with = "site")]
    pub scenario: Option<String>,
    /// A multi-rig site (preset name, e.g. `site-intersection`, or a `.site.toml` path): one
    /// recording per rig plus the site ground truth.
    #[arg(long)]
    pub site: Option<String>,
    /// With --site: the rigs to record, comma separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub rigs: Vec<String>,
    /// Output recording directory (created; existing files are overwritten).
    #[arg(long, required_unless_present = "list")]
    pub out: Option<PathBuf>,
    /// Seconds to simulate (default: the scenario's duration_s).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Random seed (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// List the presets and exit.
    #[arg(long)]
    pub list: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.list {
        for (name, text) in PRESETS {
            let s = Scenario::parse(text, name).with_context(|| format!("preset {name}"))?;
            println!(
                "{name:28} {:5.1} s  {:2} objects  {}",
                s.duration_s,
                s.objects.len(),
                s.description
            );
        }
        return Ok(());
    }
    if let Some(site) = &args.site {
        let Some(out) = &args.out else {
            anyhow::bail!("--out is required");
        };
        let site =
            rcmot_sim::site::Site::load(site).with_context(|| format!("loading site {site:?}"))?;
        let rigs: Vec<&str> = args.rigs.iter().map(String::as_str).collect();
        let s = rcmot_sim::site::write_site_recording(&site, &rigs, out, args.seconds, args.seed)?;
        for (rig, r) in &s.rigs {
            println!(
                "{}/{rig}: {} radar frames, {} camera rows, {} ground-truth rows (seed {})",
                out.display(),
                r.radar_frames,
                r.camera_rows,
                r.gt_rows,
                r.seed
            );
        }
        println!("{}/site_gt.csv: {} rows", out.display(), s.site_gt_rows);
        return Ok(());
    }
    let (Some(name), Some(out)) = (args.scenario, args.out) else {
        anyhow::bail!("--scenario and --out are required");
    };
    if let Some(s) = args.seconds
        && !(s.is_finite() && s > 0.0)
    {
        anyhow::bail!("--seconds must be a positive number, got {s}");
    }
    let scenario = Scenario::load(&name).with_context(|| format!("loading scenario {name:?}"))?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b =
            indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} frames ({per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(format!("sim {name}"));
        b
    };
    let opts = RecordOptions {
        seconds: args.seconds,
        seed: args.seed,
    };
    let summary = write_recording(&scenario, &out, &opts, &mut |done, total| {
        if bar.length() != Some(total) {
            bar.set_length(total);
        }
        bar.set_position(done);
    })
    .with_context(|| format!("simulating {name:?} into {}", out.display()))?;
    bar.finish_and_clear();
    println!(
        "{}: {} radar frames ({} in outage), {} camera frames ({} in outage, {} detections), {} ground-truth rows, seed {}{}",
        out.display(),
        summary.radar_frames,
        summary.radar_outage_frames,
        summary.camera_frames,
        summary.camera_outage_frames,
        summary.camera_rows,
        summary.gt_rows,
        summary.seed,
        if summary.saturated_values > 0 {
            format!(", {} ADC values saturated", summary.saturated_values)
        } else {
            String::new()
        }
    );
    Ok(())
}
