//! `rcmot bench capacity`: the highest radar frame rate the whole pipeline sustains with zero
//! dropped frames. The demo pipeline runs once per rate with the radar profile's `frameCfg`
//! periodicity set to `1000 / rate` ms (everything else of the profile unchanged, so the chirps
//! still fit: the default profile's chirps take ~8 ms, i.e. ≤ ~120 fps); the simulated radar
//! source renders at that rate. A rate passes when no stage dropped or failed a frame and the
//! FFT processed ≥ 98 % of the frames ingest produced.

use anyhow::Context as _;
use rcmot_supervisor::config::PipelineConfig;
use rcmot_supervisor::report::Percentiles;
use rcmot_supervisor::runtime::{self, RunOptions, StatusMode};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `rcmot bench capacity`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frame rates to try, ascending (frames/s).
    #[arg(long, value_delimiter = ',', default_values_t = [30.0, 45.0, 60.0, 75.0, 90.0, 110.0])]
    pub rates: Vec<f64>,
    /// Seconds per rate.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Pipeline (default configs/demo.toml).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Directory for the per-rate runs (default runs/bench-capacity-<timestamp>).
    #[arg(long)]
    pub output_dir: Option<PathBuf>,
    /// Also write the Markdown result to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Stop at the first failing rate.
    #[arg(long)]
    pub stop_at_first_fail: bool,
    /// Extra directory searched for the process binaries.
    #[arg(long)]
    pub bin_dir: Vec<PathBuf>,
    /// Real-time mode (SCHED_FIFO per process + mlockall), whatever the pipeline file says;
    /// warns and runs normally where not permitted.
    #[arg(long)]
    pub realtime: bool,
}

/// `cfg_text` with the frameCfg periodicity (6th field) replaced by `period_ms`.
pub fn with_frame_period(cfg_text: &str, period_ms: f64) -> anyhow::Result<String> {
    let mut found = false;
    let out: Vec<String> = cfg_text
        .lines()
        .map(|l| {
            let mut f: Vec<String> = l.split_whitespace().map(str::to_owned).collect();
            let is_frame = f.first().map(String::as_str) == Some("frameCfg");
            match f.get_mut(5) {
                Some(slot) if is_frame => {
                    found = true;
                    *slot = format!("{period_ms:.3}");
                    f.join(" ")
                }
                _ => l.to_owned(),
            }
        })
        .collect();
    anyhow::ensure!(found, "the radar profile has no frameCfg line");
    Ok(out.join("\n") + "\n")
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args
        .pipeline
        .clone()
        .unwrap_or_else(crate::cmd::run::default_pipeline);
    let base = PipelineConfig::load(&path)?;
    let out = args.output_dir.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/bench-capacity-{}",
            runtime::timestamp_utc(shm_types::wall_ns())
        ))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = std::path::absolute(&out)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let radar_path = dir.join(&base.run.radar_cfg);
    let radar_text = std::fs::read_to_string(&radar_path)
        .with_context(|| format!("reading {}", radar_path.display()))?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Capacity: frame rate sweep, {} s per rate, scenario `{}`\n",
        args.seconds, base.run.scenario
    );
    let _ = writeln!(
        md,
        "| rate fps | produced | fft processed | track processed | dropped (all stages) | errors | e2e p50 ms | e2e p99 ms | e2e p99.9 ms | verdict |"
    );
    let _ = writeln!(
        md,
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
    );
    let mut best = None;
    for &rate in &args.rates {
        let period_ms = 1000.0 / rate;
        let cfg_file = out.join(format!("radar-{rate}fps.cfg"));
        std::fs::write(&cfg_file, with_frame_period(&radar_text, period_ms)?)?;
        rcmot_radar::RadarConfig::from_file(&cfg_file)
            .with_context(|| format!("{rate} fps does not fit the profile's chirps"))?;
        let mut cfg = base.clone();
        cfg.run.duration_s = args.seconds;
        cfg.run.realtime |= args.realtime;
        cfg.run.radar_cfg = cfg_file.display().to_string();
        cfg.run.namespace = format!("bench-cap-{}-{}", std::process::id(), rate as u32);
        let mut opts = RunOptions::new(&path, StatusMode::Off);
        opts.bin_dirs = args.bin_dir.clone();
        opts.output_dir = Some(out.join(format!("{rate}fps")));
        opts.print_report = false;
        eprintln!("capacity: {rate} fps for {} s ...", args.seconds);
        let o = runtime::run(&cfg, &opts)?;
        let acc = |n: &str| {
            o.summary
                .processes
                .iter()
                .find(|p| p.name == n)
                .map(|p| p.accounting)
                .unwrap_or_default()
        };
        let produced = acc("radar_ingest").produced;
        let fft = acc("radar_fft").processed;
        let track = acc("track").processed;
        let dropped: u64 = o
            .summary
            .processes
            .iter()
            .map(|p| p.accounting.dropped())
            .sum();
        let errors: u64 = o
            .summary
            .processes
            .iter()
            .map(|p| p.accounting.errors)
            .sum();
        let failed = o
            .summary
            .processes
            .iter()
            .any(|p| p.restarts > 0 || p.gave_up);
        let expected = (args.seconds * rate * 0.9) as u64;
        let ok = dropped == 0
            && errors == 0
            && !failed
            && produced >= expected
            && fft as f64 >= 0.98 * produced as f64;
        let e2e = o.latency.get(super::e2e::E2E_TAG).map(Percentiles::of);
        let f = |v: Option<f64>| v.map_or("–".to_owned(), |v| format!("{v:.2}"));
        let _ = writeln!(
            md,
            "| {rate} | {produced} | {fft} | {track} | {dropped} | {errors} | {} | {} | {} | {} |",
            f(e2e.map(|p| p.p50)),
            f(e2e.map(|p| p.p99)),
            f(e2e.map(|p| p.p999)),
            if ok { "PASS" } else { "FAIL" }
        );
        if ok {
            best = Some(rate);
        } else if args.stop_at_first_fail {
            break;
        }
    }
    let _ = writeln!(
        md,
        "\nCapacity (highest passing rate): {}. Command: `rcmot bench capacity --seconds {} --rates {}{}`. \
         Load average at the end: {}.",
        best.map_or("none".to_owned(), |r| format!("{r} fps")),
        args.seconds,
        args.rates
            .iter()
            .map(|r| r.to_string())
            .collect::<Vec<_>>()
            .join(","),
        if args.realtime { " --realtime" } else { "" },
        super::e2e::load_average()
    );
    println!("{md}");
    if let Some(p) = &args.markdown {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_period_is_replaced_and_parses() {
        let text = include_str!("../../../../../configs/radar/awr1843_rad256.cfg");
        let t = with_frame_period(text, 16.667).unwrap();
        assert!(t.contains("frameCfg 0 2 64 0 16.667 1 0"), "{t}");
        let cfg = rcmot_radar::RadarConfig::parse(&t, "t").unwrap();
        assert_eq!(cfg.frame_period_ns(), 16_667_000);
        assert!(with_frame_period("sensorStop\n", 10.0).is_err());
    }
}
