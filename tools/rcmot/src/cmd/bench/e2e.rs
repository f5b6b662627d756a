//! `rcmot bench e2e` / `rcmot bench shm`: the whole supervised pipeline (default
//! `configs/demo.toml`) for a fixed time, then end-to-end latency (ADC frame complete → fused
//! tracks published, `track/e2e.radar`), per-stage latency, frame drops, /dev/shm and RSS per
//! process, checked against the DESIGN.md budgets (p99 ≤ 20 ms, p99.9 ≤ 33 ms, zero drops,
//! /dev/shm ≤ 256 MiB).

use anyhow::Context as _;
use rcmot_supervisor::config::PipelineConfig;
use rcmot_supervisor::report::{self, Intervals, LatencyTable, Percentiles, RunSummary};
use rcmot_supervisor::runtime::{self, RunOptions, StatusMode};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `rcmot bench e2e`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Measured run time in seconds (after the simulator start delay).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Seconds at the start left out of the "steady state" numbers (first touch of shared
    /// memory, FFT plans, calibration convergence).
    #[arg(long, default_value_t = 2.0)]
    pub warmup_s: f64,
    /// Pipeline (default configs/demo.toml).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Run directory (default runs/bench-e2e-<timestamp>).
    #[arg(long)]
    pub output_dir: Option<PathBuf>,
    /// Also write the Markdown result to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Extra directory searched for the process binaries.
    #[arg(long)]
    pub bin_dir: Vec<PathBuf>,
    /// Real-time mode (SCHED_FIFO per process + mlockall), whatever the pipeline file says;
    /// warns and runs normally where not permitted.
    #[arg(long)]
    pub realtime: bool,
}

/// DESIGN.md budgets.
const P99_BUDGET_MS: f64 = 20.0;
const P999_BUDGET_MS: f64 = 33.0;
const SHM_BUDGET_MIB: f64 = 256.0;
/// The end-to-end histogram (tag in the run report).
pub const E2E_TAG: &str = "track/e2e.radar";

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args
        .pipeline
        .clone()
        .unwrap_or_else(crate::cmd::run::default_pipeline);
    let mut cfg = PipelineConfig::load(&path)?;
    cfg.run.duration_s = args.seconds;
    cfg.run.namespace = format!("bench-e2e-{}", std::process::id());
    cfg.run.realtime |= args.realtime;
    let mut opts = RunOptions::new(&path, StatusMode::Plain);
    opts.bin_dirs = args.bin_dir.clone();
    opts.output_dir = Some(args.output_dir.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/bench-e2e-{}",
            runtime::timestamp_utc(shm_types::wall_ns())
        ))
    }));
    opts.print_report = false;
    let outcome = runtime::run(&cfg, &opts).context("running the pipeline")?;
    let hlog = std::fs::read(outcome.output_dir.join(report::files::HLOG))?;
    let intervals = Intervals::read_hlog(&hlog).map_err(anyhow::Error::msg)?;
    let warm_from = cfg.run.sim_start_delay_ms as f64 / 1000.0 + args.warmup_s;
    let steady = Intervals {
        entries: intervals
            .entries
            .iter()
            .filter(|e| e.start_s >= warm_from)
            .cloned()
            .collect(),
    }
    .totals();
    let md = format_result(&cfg, &outcome.summary, &outcome.latency, &steady, &args);
    println!("{md}");
    println!("run directory: {}", outcome.output_dir.display());
    if let Some(p) = &args.markdown {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// `/proc/loadavg`'s three load averages ("?" where unreadable): benchmark numbers on a shared
/// machine mean little without them.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "?".to_owned())
}

fn verdict(ok: bool) -> &'static str {
    if ok { "PASS" } else { "FAIL" }
}

/// The camera path's histogram in pixel pipelines: the detector's output age.
const CAMERA_TAG: &str = "camera_detect/age";

/// The Markdown result of one benchmark run.
pub fn format_result(
    cfg: &PipelineConfig,
    summary: &RunSummary,
    all: &LatencyTable,
    steady: &LatencyTable,
    args: &Args,
) -> String {
    let mut s = String::new();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let _ = writeln!(
        s,
        "## End to end, {} s, scenario `{}`, {} processes on {} cores\n",
        args.seconds,
        cfg.run.scenario,
        summary.processes.len(),
        cores
    );
    let _ = writeln!(
        s,
        "End to end = fused tracks published − t_capture of the radar frame (`{E2E_TAG}`).\n"
    );
    let _ = writeln!(
        s,
        "| window | frames | p50 ms | p90 ms | p99 ms | p99.9 ms | max ms |"
    );
    let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    let mut p_steady = None;
    for (label, table) in [
        ("whole run", all),
        (
            &format!("after {} s warm-up", args.warmup_s) as &str,
            steady,
        ),
    ] {
        match table.get(E2E_TAG) {
            Some(h) => {
                let p = Percentiles::of(h);
                let _ = writeln!(
                    s,
                    "| {label} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
                    p.count, p.p50, p.p90, p.p99, p.p999, p.max
                );
                p_steady = Some(p);
            }
            None => {
                let _ = writeln!(s, "| {label} | 0 | – | – | – | – | – |");
            }
        }
    }
    let _ = writeln!(s, "\nPer stage (whole run):\n");
    let _ = writeln!(s, "| histogram | count | p50 ms | p99 ms | max ms |");
    let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: |");
    for (tag, h) in &all.by_tag {
        let p = Percentiles::of(h);
        let _ = writeln!(
            s,
            "| {tag} | {} | {:.3} | {:.3} | {:.3} |",
            p.count, p.p50, p.p99, p.max
        );
    }
    let _ = writeln!(s, "\nFrame accounting and memory:\n");
    let _ = writeln!(
        s,
        "| process | produced | received | processed | dropped | late | errors | restarts | peak RSS MiB | CPU % of a core |"
    );
    let _ = writeln!(
        s,
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    );
    let mut drops = 0;
    for p in &summary.processes {
        let a = &p.accounting;
        drops += a.dropped();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {:.1} |",
            p.name,
            a.produced,
            a.received,
            a.processed,
            a.dropped_overflow,
            a.dropped_late,
            a.errors,
            p.restarts,
            p.peak_rss_kib as f64 / 1024.0,
            if summary.duration_s > 0.0 {
                100.0 * p.cpu_s / summary.duration_s
            } else {
                0.0
            }
        );
    }
    let cpu: f64 = summary.processes.iter().map(|p| p.cpu_s).sum();
    if summary.duration_s > 0.0 {
        let _ = writeln!(
            s,
            "\nCPU of all processes: {:.1} % of one core ({:.2} of the {cores} cores), user + \
             system from /proc, over the whole run including start-up.",
            100.0 * cpu / summary.duration_s,
            cpu / summary.duration_s
        );
    }
    if let Some(h) = steady.get(CAMERA_TAG) {
        let p = Percentiles::of(h);
        let _ = writeln!(
            s,
            "\nCamera path (camera frame complete → camera detections published, `{CAMERA_TAG}`, \
             after warm-up): p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms over {} frames.",
            p.p50, p.p99, p.p999, p.count
        );
    }
    let shm_mib = summary.shm_peak_size_bytes as f64 / 1048576.0;
    let _ = writeln!(
        s,
        "\n/dev/shm of the run's namespace: peak {:.1} MiB mapped (file sizes), {:.1} MiB \
         allocated (touched pages); left after shutdown: {}.\n",
        shm_mib,
        summary.shm_peak_bytes as f64 / 1048576.0,
        if summary.shm_leftovers.is_empty() {
            "nothing"
        } else {
            "SEE run.json"
        }
    );
    let _ = writeln!(s, "Budgets (steady state):\n");
    match p_steady {
        Some(p) => {
            let _ = writeln!(
                s,
                "- {} e2e p99 {:.2} ms ≤ {P99_BUDGET_MS} ms",
                verdict(p.p99 <= P99_BUDGET_MS),
                p.p99
            );
            let _ = writeln!(
                s,
                "- {} e2e p99.9 {:.2} ms ≤ {P999_BUDGET_MS} ms",
                verdict(p.p999 <= P999_BUDGET_MS),
                p.p999
            );
        }
        None => {
            let _ = writeln!(s, "- FAIL no end-to-end samples (is `track` running?)");
        }
    }
    let _ = writeln!(
        s,
        "- {} frames dropped: {drops} (whole run)",
        verdict(drops == 0)
    );
    let _ = writeln!(
        s,
        "- {} /dev/shm {shm_mib:.1} MiB ≤ {SHM_BUDGET_MIB} MiB",
        verdict(shm_mib <= SHM_BUDGET_MIB)
    );
    let _ = writeln!(
        s,
        "\nCommand: `rcmot bench e2e --seconds {}{}` (pipeline {}; real-time mode {}). Load \
         average at the end: {}.",
        args.seconds,
        if args.realtime { " --realtime" } else { "" },
        summary.pipeline,
        if cfg.run.realtime { "on" } else { "off" },
        load_average()
    );
    s
}
