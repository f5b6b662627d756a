//! `rcmot validate <file>...`: recognises each file's kind explicitly (or takes `--kind`), checks
//! it with the same loader the command that uses it calls, and names the file, line and key of
//! the first error: `ok  configs/demo.toml  (pipeline: 6 process(es), ...)`.
//!
//! Kinds and how they are recognised (extension, then top-level keys and tables of a TOML file):
//!
//! | kind | recognised by |
//! | --- | --- |
//! | `radar-cfg` | `*.cfg` |
//! | `calibration` | `*.json` with `"upper"` (a saved `calibration.json`) |
//! | `meta` | `meta.json` / `*.json` with `"producer"` |
//! | `pipeline` | `[run]`, `[[process]]` or `[services.*]` |
//! | `scenario` | top-level `duration_s`, or `[[objects]]` / `[camera]` / `[noise]` / `[clutter]` |
//! | `detector` | `backend`, `[cfar]`, `[grouping]`, `[yolo]`, `[cfd]` or `[tdm]` |
//! | `fft` | `azimuth_bins`, `range_window`, `doppler_window`, `clutter_removal` or `doppler_compensation` |
//! | `camera-source` | top-level `kind` (`csv`, `sim-boxes` (alias `sim`), `images`, `frames`) |
//! | `calib-config` | `cfd_threshold`, `align_tolerance_ms`, `min_pairs`, `[sampling]`, `[ransac]`, `[builtin_cfd]` |
//! | `track` | `gate_m`, `[association]`, `[lifecycle]`, `[kalman]`, `[motion]`, `[fusion]`, `[category]` |
//!
//! Anything else is an error that lists the kinds; `--kind` overrides the guess.

use anyhow::Context as _;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot validate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Files to check (kind recognised from extension and top-level keys, see `--kind`).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Treat every file as this kind instead of recognising it.
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Treat binaries a pipeline names but that are not built as errors.
    #[arg(long)]
    pub check_binaries: bool,
}

/// What kind of file a path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// TI mmWave CLI profile (`*.cfg`).
    RadarCfg,
    /// Pipeline TOML (supervisor).
    Pipeline,
    /// Simulator scenario TOML.
    Scenario,
    /// Radar detector config TOML (`radar_detect --config`, `rcmot detect --config`).
    Detector,
    /// FFT options TOML (`radar_fft --fft-config`).
    Fft,
    /// Camera source config TOML (`kind = "csv" | "sim-boxes" | "images" | "frames"`).
    CameraSource,
    /// Online calibration config TOML (`rcmot calibrate --config`).
    CalibConfig,
    /// Tracker config TOML.
    Track,
    /// A saved `calibration.json`.
    Calibration,
    /// A recording's `meta.json`.
    Meta,
    /// A multi-rig site (`rcmot sim --site`: a world scenario and `[[rigs]]` with their poses).
    Site,
}

impl Kind {
    /// The name printed after `ok` (same as the `--kind` value).
    pub fn name(self) -> &'static str {
        match self {
            Self::RadarCfg => "radar-cfg",
            Self::Pipeline => "pipeline",
            Self::Scenario => "scenario",
            Self::Detector => "detector",
            Self::Fft => "fft",
            Self::CameraSource => "camera-source",
            Self::CalibConfig => "calib-config",
            Self::Track => "track",
            Self::Calibration => "calibration",
            Self::Meta => "meta",
            Self::Site => "site",
        }
    }
}

/// The names of the top-level keys and of the first segment of each table header of a TOML
/// text, found line by line (so a file with a syntax error still gets its kind, and then its
/// loader's error with the line).
fn top_level_names(text: &str) -> (Vec<String>, Vec<String>) {
    let mut keys = Vec::new();
    let mut tables = Vec::new();
    let mut in_table = false;
    for line in text.lines() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if let Some(h) = l.strip_prefix('[') {
            let h = h.trim_start_matches('[');
            let name: String = h
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
                .collect();
            tables.push(name);
            in_table = true;
        } else if !in_table && let Some((k, _)) = l.split_once('=') {
            let k = k.trim();
            let k = k.split('.').next().unwrap_or(k).trim_matches('"');
            keys.push(k.to_owned());
        }
    }
    (keys, tables)
}

/// Recognises a file's kind by extension and, for TOML and JSON, by its top-level keys; `Err`
/// says why none fits.
pub fn classify(path: &Path, text: &str) -> anyhow::Result<Kind> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "cfg" => return Ok(Kind::RadarCfg),
        "json" => {
            let v: serde_json::Value = serde_json::from_str(text)
                .with_context(|| format!("{}: not JSON", path.display()))?;
            return if v.get("upper").is_some() {
                Ok(Kind::Calibration)
            } else if v.get("producer").is_some()
                || path.file_name().is_some_and(|n| n == "meta.json")
            {
                Ok(Kind::Meta)
            } else {
                anyhow::bail!(
                    "{}: unknown kind of JSON file (neither a calibration.json with \"upper\" \
                     nor a meta.json with \"producer\"); pass --kind",
                    path.display()
                )
            };
        }
        "toml" => {}
        other => anyhow::bail!(
            "{}: unknown file kind (extension {:?}; expected .cfg, .toml or .json); pass --kind",
            path.display(),
            other
        ),
    }
    let (keys, tables) = top_level_names(text);
    let key = |names: &[&str]| keys.iter().any(|k| names.contains(&k.as_str()));
    let table = |names: &[&str]| tables.iter().any(|t| names.contains(&t.as_str()));
    let kind = if table(&["run", "process", "services"]) {
        Kind::Pipeline
    } else if table(&["rigs"]) && key(&["world"]) {
        Kind::Site
    } else if key(&["duration_s"]) || table(&["objects", "camera", "noise", "clutter"]) {
        Kind::Scenario
    } else if key(&["kind"]) {
        Kind::CameraSource
    } else if key(&["backend"]) || table(&["cfar", "grouping", "yolo", "cfd", "tdm"]) {
        Kind::Detector
    } else if key(&[
        "azimuth_bins",
        "range_window",
        "doppler_window",
        "clutter_removal",
        "doppler_compensation",
    ]) {
        Kind::Fft
    } else if key(&[
        "cfd_threshold",
        "align_tolerance_ms",
        "min_pairs",
        "window_s",
        "max_window_pairs",
        "decal_error_px",
        "cfd",
        "cfd_model",
    ]) || table(&["sampling", "ransac", "builtin_cfd"])
    {
        Kind::CalibConfig
    } else if key(&["gate_m"])
        || table(&[
            "association",
            "lifecycle",
            "kalman",
            "motion",
            "fusion",
            "category",
        ])
    {
        Kind::Track
    } else {
        anyhow::bail!(
            "{}: unknown kind of TOML file (top-level keys [{}], tables [{}]); expected a \
             pipeline, scenario, site, detector, fft, camera-source, calib-config or track config; \
             pass --kind",
            path.display(),
            keys.join(", "),
            tables.join(", ")
        );
    };
    Ok(kind)
}

/// Validates one file; returns the kind taken and a one-line description.
pub fn validate_file(
    path: &Path,
    kind: Option<Kind>,
    check_binaries: bool,
) -> anyhow::Result<(Kind, String)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let kind = match kind {
        Some(k) => k,
        None => classify(path, &text)?,
    };
    let origin = path.display().to_string();
    let what = match kind {
        Kind::RadarCfg => {
            let cfg = rcmot_radar::RadarConfig::parse(&text, &origin)?;
            format!(
                "{} samples × {} loops, {} TX, {} RX, Δr {:.3} m, Δv {:.3} m/s, {:.1} fps",
                cfg.num_samples,
                cfg.num_loops,
                cfg.tx_order.len(),
                cfg.num_rx(),
                cfg.range_resolution_m,
                cfg.velocity_resolution_mps,
                1e9 / cfg.frame_period_ns().max(1) as f64
            )
        }
        Kind::Pipeline => validate_pipeline(path, &text, check_binaries)?,
        Kind::Scenario => {
            let mut s = rcmot_sim::Scenario::parse(&text, &origin)?;
            s.base_dir = path.parent().map(Path::to_path_buf);
            let radar = s.radar_config()?;
            s.check_recording_size(&radar)?;
            format!("{} object(s), {} s", s.objects.len(), s.duration_s)
        }
        Kind::Detector => {
            let c = rcmot_radar_detect::DetectorConfig::parse(&text, &origin)?;
            format!("backend {:?}", c.backend).to_lowercase()
        }
        Kind::Fft => {
            let o = rcmot_radar_fft::FftOptions::parse(&text, &origin)?;
            format!("{} azimuth bins", o.azimuth_bins)
        }
        Kind::CameraSource => {
            let c = rcmot_camera_detect::SourceConfig::parse(&text, &origin)?;
            match c {
                rcmot_camera_detect::SourceConfig::Csv { .. } => "csv source".to_owned(),
                rcmot_camera_detect::SourceConfig::Sim { scenario, .. } => {
                    rcmot_sim::Scenario::load(&scenario)
                        .with_context(|| format!("{origin}: scenario"))?;
                    format!("sim-boxes source, scenario {scenario:?}")
                }
                rcmot_camera_detect::SourceConfig::Images(_) => "images source".to_owned(),
                rcmot_camera_detect::SourceConfig::Frames(f) => format!(
                    "frames source, model {}, {}",
                    f.model.display(),
                    f.execution_provider.ort_name()
                ),
            }
        }
        Kind::CalibConfig => {
            let c = rcmot_calibrate::CalibConfig::load(path).with_context(|| origin.clone())?;
            match (c.cfd, &c.cfd_model) {
                (rcmot_assoc::cfd::CfdKind::Builtin, _) => "cfd builtin".to_string(),
                (rcmot_assoc::cfd::CfdKind::Onnx, Some(m)) if m.is_file() => {
                    format!("cfd onnx, head {}", m.display())
                }
                (rcmot_assoc::cfd::CfdKind::Onnx, Some(m)) => anyhow::bail!(
                    "{origin}: cfd_model {} does not exist (relative paths are relative to the file)",
                    m.display()
                ),
                (rcmot_assoc::cfd::CfdKind::Onnx, None) => {
                    anyhow::bail!("{origin}: cfd = \"onnx\" needs cfd_model")
                }
            }
        }
        Kind::Track => {
            rcmot_track::TrackConfig::parse(&text).with_context(|| origin.clone())?;
            String::new()
        }
        Kind::Calibration => {
            let c = rcmot_calibrate::persist::parse(path, &text)?;
            format!("epoch {}, {}", c.epoch, c.calib_mode().name())
        }
        Kind::Site => {
            let site = rcmot_sim::site::Site::load(&origin)?;
            let world = site.world()?;
            format!(
                "{} rig(s) on world {:?} ({} s)",
                site.rigs.len(),
                world.name,
                world.duration_s
            )
        }
        Kind::Meta => {
            let m = rcmot_recording::parse_meta(&text, path)?;
            format!(
                "{} radar frames, {} camera frames",
                m.radar_frames, m.camera_frames
            )
        }
    };
    Ok((kind, what))
}

fn validate_pipeline(path: &Path, text: &str, check_binaries: bool) -> anyhow::Result<String> {
    let cfg = rcmot_supervisor::config::PipelineConfig::parse(text, &path.display().to_string())?;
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
        "{} process(es), duration {} s, namespace {:?}",
        cfg.enabled().count(),
        cfg.run.duration_s,
        cfg.run.namespace
    ))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut first_err = None;
    for f in &args.files {
        match validate_file(f, args.kind, args.check_binaries) {
            Ok((kind, what)) if what.is_empty() => {
                println!("ok  {}  ({})", f.display(), kind.name());
            }
            Ok((kind, what)) => println!("ok  {}  ({}: {what})", f.display(), kind.name()),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn repo(p: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
    }

    #[test]
    fn every_shipped_file_is_recognised_and_valid() {
        let mut seen = Vec::new();
        for dir in ["configs", "configs/radar", "configs/cfd", "scenarios"] {
            for e in std::fs::read_dir(repo(dir)).unwrap() {
                let p = e.unwrap().path();
                if p.is_file() {
                    let (kind, _) = validate_file(&p, None, false)
                        .unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
                    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    let want = match dir {
                        // The radar detector configs next to the pipelines that use them.
                        "configs"
                            if name == "radar_yolo.toml"
                                || name == "radar_detect_tdm.toml"
                                || name == "radar_detect_no_tdm.toml" =>
                        {
                            Kind::Detector
                        }
                        "configs" => Kind::Pipeline,
                        "configs/radar" => Kind::RadarCfg,
                        // The learned CFD's parts (configs/learned.toml, configs/demo.toml).
                        "configs/cfd" if name == "calibrate.toml" => Kind::CalibConfig,
                        "configs/cfd" => Kind::Detector,
                        _ if name.ends_with(".site.toml") => Kind::Site,
                        _ => Kind::Scenario,
                    };
                    assert_eq!(kind, want, "{}", p.display());
                    seen.push(kind);
                }
            }
        }
        assert!(seen.len() >= 13, "{seen:?}");
    }

    #[test]
    fn each_config_kind_is_recognised() {
        let d = tempfile::tempdir().unwrap();
        let cases: &[(&str, &str, Kind)] = &[
            (
                "det.toml",
                "backend = \"cfar\"\n[cfar]\npfa = 1e-5\n",
                Kind::Detector,
            ),
            (
                "det2.toml",
                "[grouping]\npeak_range_cells = 3\n",
                Kind::Detector,
            ),
            ("det3.toml", "[tdm]\nrefine = true\n", Kind::Detector),
            ("fft2.toml", "doppler_compensation = true\n", Kind::Fft),
            (
                "fft.toml",
                "azimuth_bins = 64\nclutter_removal = true\n",
                Kind::Fft,
            ),
            (
                "cam.toml",
                "kind = \"sim\"\nscenario = \"controlled-1\"\n",
                Kind::CameraSource,
            ),
            (
                "cam2.toml",
                "kind = \"sim-boxes\"\nscenario = \"controlled-1\"\n",
                Kind::CameraSource,
            ),
            (
                "cam3.toml",
                "kind = \"frames\"\nmodel = \"m.onnx\"\nexecution_provider = \"cuda\"\n",
                Kind::CameraSource,
            ),
            (
                "calib.toml",
                "cfd_threshold = 0.7\n[sampling]\nstride = 1\n",
                Kind::CalibConfig,
            ),
            (
                "sc.toml",
                "duration_s = 2.0\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 5.0]]\n",
                Kind::Scenario,
            ),
        ];
        for (name, text, want) in cases {
            let p = d.path().join(name);
            std::fs::write(&p, text).unwrap();
            let (kind, _) =
                validate_file(&p, None, false).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert_eq!(kind, *want, "{name}");
        }
        // A saved calibration.json and a meta.json.
        let cal = d.path().join("calibration.json");
        let c = shm_types::Calibration {
            epoch: 1,
            upper: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        rcmot_calibrate::save(&cal, &c).unwrap();
        assert_eq!(
            validate_file(&cal, None, false).unwrap().0,
            Kind::Calibration
        );
    }

    #[test]
    fn a_wrong_or_unknown_kind_is_a_clear_error() {
        let d = tempfile::tempdir().unwrap();
        // Issue 13: every unrecognised TOML was taken for a scenario.
        let p = d.path().join("other.toml");
        std::fs::write(&p, "foo = 1\n[bar]\nx = 2\n").unwrap();
        let e = validate_file(&p, None, false).unwrap_err().to_string();
        assert!(
            e.contains("unknown kind of TOML file") && e.contains("[foo]") && e.contains("--kind"),
            "{e}"
        );
        let p = d.path().join("notes.txt");
        std::fs::write(&p, "hello").unwrap();
        let e = validate_file(&p, None, false).unwrap_err().to_string();
        assert!(e.contains("unknown file kind"), "{e}");
        // A detector config validated as a scenario (forced kind) names the stray key.
        let p = d.path().join("det.toml");
        std::fs::write(&p, "[cfar]\npfa = 1e-5\n").unwrap();
        let e = validate_file(&p, Some(Kind::Scenario), false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("det.toml") && e.contains("cfar"), "{e}");
        // The recognised kind's own errors come through with file, line and field.
        std::fs::write(&p, "[cfar]\npfa = 0.9\n").unwrap();
        let e = format!("{:#}", validate_file(&p, None, false).unwrap_err());
        assert!(e.contains("cfar.pfa"), "{e}");
    }

    #[test]
    fn validate_refuses_what_sim_refuses() {
        // Issue 14: `duration_s = 1e12` passed validate; a 1-hour scenario is valid but its
        // recording (85 GB) is not, and `validate` says so as `rcmot sim` would.
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("long.toml");
        let obj = "[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 5.0]]\n";
        std::fs::write(&p, format!("duration_s = 1e12\n{obj}")).unwrap();
        let e = format!("{:#}", validate_file(&p, None, false).unwrap_err());
        assert!(e.contains("duration_s"), "{e}");
        std::fs::write(&p, format!("duration_s = 3600.0\n{obj}")).unwrap();
        let e = format!("{:#}", validate_file(&p, None, false).unwrap_err());
        assert!(e.contains("duration_s") && e.contains("GB"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(500),
        ))]
        /// The shipped pipelines with one line replaced or one value changed, and arbitrary
        /// text: the pipeline parser and kind recognition give an error or a result, never a
        /// panic.
        #[test]
        fn mutated_pipelines_never_panic(
            file in proptest::sample::select(vec!["configs/demo.toml", "configs/recording.toml", "configs/live-dca1000.toml"]),
            line in 0usize..200,
            value in "[-0-9a-z_.\"\\[\\] ]{0,24}",
            text in "(?s).{0,200}",
        ) {
            let orig = std::fs::read_to_string(repo(file)).unwrap();
            let lines: Vec<&str> = orig.lines().collect();
            let k = line % lines.len();
            let mutated: Vec<String> = lines.iter().enumerate().map(|(i, l)| {
                match l.split_once('=') {
                    Some((key, _)) if i == k => format!("{key}= {value}"),
                    _ if i == k => value.clone(),
                    _ => (*l).to_owned(),
                }
            }).collect();
            let mutated = mutated.join("\n");
            for t in [&mutated, &text] {
                let _ = rcmot_supervisor::config::PipelineConfig::parse(t, "fuzz.toml");
                let _ = classify(Path::new("fuzz.toml"), t);
            }
        }
    }
}
