//! `rcmot render-camera`: the simulator's camera images of a recording (or a scenario) as PNGs
//! with their ground-truth boxes ([`rcmot_render::export`]).
//!
//! ```text
//! rcmot render-camera --recording rec/c1 [--frames 0..90] [--weather night]
//! rcmot render-camera --scenario urban-intersection --seed 3 --out /tmp/ui [--frames 0..30]
//! ```
//!
//! With `--recording` the scenario (its `scenario.toml` copy, with the recording's duration) and
//! seed come from the recording and the files go next to it: `camera/000123.png`, `camera_gt.csv` (frame,t_ns,id,class,u0,v0,u1,v1,visible).

use anyhow::{Context, Result};
use rcmot_render::export::{ExportSummary, write_frames};
use rcmot_render::{RenderOptions, Weather};
use rcmot_sim::Scenario;
use std::path::PathBuf;

/// Arguments of `rcmot render-camera`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (simulated): scenario and seed from its meta.json, output next to it.
    #[arg(long, conflicts_with_all = ["scenario", "seed"])]
    pub recording: Option<PathBuf>,
    /// Scenario preset or TOML path (without --recording).
    #[arg(long, requires = "out")]
    pub scenario: Option<String>,
    /// Seed (without --recording; default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (default: the recording).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Camera frames `A..B` (half-open; default: all).
    #[arg(long)]
    pub frames: Option<String>,
    /// clear, rain or night (default: the scenario's, rain for urban-intersection).
    #[arg(long)]
    pub weather: Option<String>,
}

/// The report printed.
#[derive(Debug, serde::Serialize)]
pub struct Report {
    /// Output directory.
    pub out: PathBuf,
    /// Scenario.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Weather rendered.
    pub weather: &'static str,
    /// Images written.
    pub images: u64,
    /// Frames without an image (camera outage).
    pub outage_frames: u64,
    /// Rows of camera_gt.csv.
    pub labels: u64,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} images ({} outage frames skipped), {} labels of {} seed {} ({}) in {}",
            self.images,
            self.outage_frames,
            self.labels,
            self.scenario,
            self.seed,
            self.weather,
            self.out.display()
        )
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let (name, scenario, seed, out) = match (&args.recording, &args.scenario) {
        (Some(dir), _) => {
            let rec = rcmot_recording::Recording::open(dir)
                .with_context(|| format!("opening recording {}", dir.display()))?;
            let meta = rec.read_meta()?;
            // The recording's own scenario (its duration: the scene loops over it).
            let scenario = rcmot_offline::pixel_camera::recording_scenario(&rec, &meta)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("loading the scenario of {}", dir.display()))?;
            (
                meta.scenario,
                scenario,
                Some(meta.seed),
                args.out.clone().unwrap_or_else(|| dir.clone()),
            )
        }
        (None, Some(s)) => (
            s.clone(),
            Scenario::load(s).with_context(|| format!("loading scenario {s:?}"))?,
            args.seed,
            args.out
                .clone()
                .context("--out is required with --scenario")?,
        ),
        (None, None) => anyhow::bail!("give --recording DIR or --scenario NAME --out DIR"),
    };
    let seed = seed.unwrap_or(scenario.seed);
    let weather = match args.weather.as_deref() {
        None => None,
        Some(w) => Some(
            Weather::from_name(w)
                .with_context(|| format!("--weather {w:?}: expected one of clear, rain, night"))?,
        ),
    };
    let frames = match args.frames.as_deref() {
        Some(f) => super::detect::parse_frames(f)?,
        None => (0, u64::MAX),
    };
    let opts = RenderOptions {
        weather,
        noiseless: false,
    };
    let ExportSummary {
        images,
        outage_frames,
        labels,
    } = write_frames(&scenario, seed, opts, frames, &out)
        .with_context(|| format!("rendering {name} into {}", out.display()))?;
    let report = Report {
        out,
        scenario: name,
        seed,
        weather: weather
            .unwrap_or_else(|| Weather::for_scenario(&scenario.name))
            .name(),
        images,
        outage_frames,
        labels,
    };
    println!("{report}");
    Ok(())
}
