//! `rcmot validate <file>...`: checks pipeline TOML, scenario TOML and radar `.cfg` files and
//! names the file, line and key of the first error. A pipeline's binaries are also looked up
//! (warning only: they may not be built yet).

use anyhow::Context as _;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot validate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Files to check: `*.cfg` = radar profile; `*.toml` with `[run]`/`[[process]]` = pipeline,
    /// other `*.toml` = scenario.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Treat binaries a pipeline names but that are not built as errors.
    #[arg(long)]
    pub check_binaries: bool,
}

/// What kind of file `path` is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// TI mmWave CLI profile.
    RadarCfg,
    /// Pipeline TOML.
    Pipeline,
    /// Scenario TOML.
    Scenario,
}

/// Classifies a file by extension and, for TOML, by its top-level tables.
pub fn classify(path: &Path, text: &str) -> Kind {
    if path.extension().is_some_and(|e| e == "cfg") {
        return Kind::RadarCfg;
    }
    let pipeline = text.lines().any(|l| {
        let l = l.trim();
        l == "[run]" || l == "[[process]]" || l.starts_with("[services.")
    });
    if pipeline {
        Kind::Pipeline
    } else {
        Kind::Scenario
    }
}

/// Validates one file; returns a one-line description of what it is.
pub fn validate_file(path: &Path, check_binaries: bool) -> anyhow::Result<String> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match classify(path, &text) {
        Kind::RadarCfg => {
            let cfg = rcmot_radar::RadarConfig::parse(&text, &path.display().to_string())?;
            Ok(format!(
                "radar profile: {} samples × {} loops, {} TX, {} RX, Δr {:.3} m, Δv {:.3} m/s, {:.1} fps",
                cfg.num_samples,
                cfg.num_loops,
                cfg.tx_order.len(),
                cfg.num_rx(),
                cfg.range_resolution_m,
                cfg.velocity_resolution_mps,
                1e9 / cfg.frame_period_ns() as f64
            ))
        }
        Kind::Pipeline => {
            let cfg = rcmot_supervisor::config::PipelineConfig::parse(
                &text,
                &path.display().to_string(),
            )?;
            let mut missing = Vec::new();
            for p in cfg.enabled() {
                if let Err(e) = rcmot_supervisor::locate::find_binary(&p.binary, &[]) {
                    missing.push(format!("process {:?}: {e}", p.name));
                }
            }
            if !missing.is_empty() {
                if check_binaries {
                    anyhow::bail!("{}: {}", path.display(), missing.join("; "));
                }
                for m in &missing {
                    eprintln!("warning: {}: {m}", path.display());
                }
            }
            let dir = path.parent().unwrap_or(Path::new("."));
            if !cfg.run.radar_cfg.is_empty() {
                let radar = dir.join(&cfg.run.radar_cfg);
                rcmot_radar::RadarConfig::from_file(&radar)
                    .with_context(|| format!("{}: run.radar_cfg", path.display()))?;
            }
            if !cfg.run.scenario.is_empty() {
                let sc = if cfg.run.scenario.ends_with(".toml") {
                    dir.join(&cfg.run.scenario).display().to_string()
                } else {
                    cfg.run.scenario.clone()
                };
                rcmot_sim::Scenario::load(&sc)
                    .with_context(|| format!("{}: run.scenario", path.display()))?;
            }
            Ok(format!(
                "pipeline: {} process(es), duration {} s, namespace {:?}",
                cfg.enabled().count(),
                cfg.run.duration_s,
                cfg.run.namespace
            ))
        }
        Kind::Scenario => {
            let s = rcmot_sim::Scenario::parse(&text, &path.display().to_string())?;
            s.validate()?;
            Ok("scenario".to_owned())
        }
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut first_err = None;
    for f in &args.files {
        match validate_file(f, args.check_binaries) {
            Ok(what) => println!("ok  {}  ({what})", f.display()),
            Err(e) => {
                println!("ERR {}: {e:#}", f.display());
                first_err.get_or_insert(e);
            }
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
