//! `rcmot bench e2e` / `rcmot bench shm`: the whole supervised pipeline (default
//! `configs/demo.toml`) for a fixed time, then end-to-end latency (ADC frame complete → fused
//! tracks published, `track/e2e.radar`), per-stage latency, frame drops, /dev/shm and RSS per
//! process, checked against the DESIGN.md budgets (p99 ≤ 20 ms, p99.9 ≤ 33 ms, zero drops,
//! /dev/shm ≤ 256 MiB).
//!
//! With `--compare B`, one invocation alternates the pipeline and `B` for `--rounds` rounds
//! (A B A B …, each run `--seconds` long, on the same machine in the same window) and reports
//! each run's steady-state end to end and the B/A ratio of p50, p99 and p99.9 per round: what a
//! change costs (the bridge on against off, a learned model against the built-in one) measured
//! against run-to-run spread instead of across two separate sessions.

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
    /// A second pipeline to alternate with the first (A B A B …): prints each run and the
    /// B/A ratios per round.
    #[arg(long, value_name = "PIPELINE")]
    pub compare: Option<PathBuf>,
    /// Rounds of A then B with `--compare` (each run `--seconds` long).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub rounds: u32,
}

/// DESIGN.md budgets.
const P99_BUDGET_MS: f64 = 20.0;
const P999_BUDGET_MS: f64 = 33.0;
const SHM_BUDGET_MIB: f64 = 256.0;
/// The end-to-end histogram (tag in the run report).
pub const E2E_TAG: &str = "track/e2e.radar";

/// One measured run: the run's outcome and its steady-state latency table.
struct Measured {
    cfg: PipelineConfig,
    outcome: runtime::RunOutcome,
    steady: LatencyTable,
}

impl Measured {
    fn e2e(&self) -> Option<Percentiles> {
        self.steady.get(E2E_TAG).map(Percentiles::of)
    }

    fn drops(&self) -> u64 {
        self.outcome
            .summary
            .processes
            .iter()
            .map(|p| p.accounting.dropped())
            .sum()
    }
}

/// Runs `path` once under `args` (its own namespace and run directory `dir`).
fn measure(path: &std::path::Path, dir: PathBuf, args: &Args) -> anyhow::Result<Measured> {
    let mut cfg = PipelineConfig::load(path)?;
    cfg.run.duration_s = args.seconds;
    cfg.run.namespace = format!("bench-e2e-{}", std::process::id());
    cfg.run.realtime |= args.realtime;
    let mut opts = RunOptions::new(path, StatusMode::Plain);
    opts.bin_dirs = args.bin_dir.clone();
    opts.output_dir = Some(dir);
    opts.print_report = false;
    let outcome = runtime::run(&cfg, &opts)
        .with_context(|| format!("running the pipeline {}", path.display()))?;
    let hlog_path = outcome.output_dir.join(report::files::HLOG);
    let hlog =
        std::fs::read(&hlog_path).with_context(|| format!("reading {}", hlog_path.display()))?;
    let intervals =
        Intervals::read_hlog(&hlog).map_err(|e| anyhow::anyhow!("{}: {e}", hlog_path.display()))?;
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
    Ok(Measured {
        cfg,
        outcome,
        steady,
    })
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args
        .pipeline
        .clone()
        .unwrap_or_else(crate::cmd::run::default_pipeline);
    let dir = args.output_dir.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/bench-e2e-{}",
            runtime::timestamp_utc(shm_types::wall_ns())
        ))
    });
    let md = match &args.compare {
        None => {
            let m = measure(&path, dir.clone(), &args)?;
            let md = format_result(
                &m.cfg,
                &m.outcome.summary,
                &m.outcome.latency,
                &m.steady,
                &args,
            );
            println!("{md}");
            println!("run directory: {}", m.outcome.output_dir.display());
            md
        }
        Some(b) => {
            let mut rows = Vec::new();
            for round in 1..=args.rounds {
                for (label, p) in [("A", &path), ("B", b)] {
                    eprintln!(
                        "bench e2e: round {round}/{}, {label} = {} ({} s)",
                        args.rounds,
                        p.display(),
                        args.seconds
                    );
                    let m = measure(p, dir.join(format!("round{round}-{label}")), &args)?;
                    rows.push(AbRun {
                        round,
                        label,
                        e2e: m.e2e(),
                        drops: m.drops(),
                        processes: m.outcome.summary.processes.len(),
                    });
                }
            }
            let md = format_ab(&path, b, &rows, &args);
            println!("{md}");
            println!("run directories: {}/round*-{{A,B}}", dir.display());
            md
        }
    };
    if let Some(p) = &args.markdown {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// One run of an A/B comparison.
#[derive(Debug, Clone)]
struct AbRun {
    round: u32,
    label: &'static str,
    e2e: Option<Percentiles>,
    drops: u64,
    processes: usize,
}

/// Median of `v` (NaN when empty).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The Markdown result of an A/B comparison: every run, then per round the B/A ratios, then
/// their median and range.
fn format_ab(a: &std::path::Path, b: &std::path::Path, rows: &[AbRun], args: &Args) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## End to end, A against B: {} rounds of {} s each, alternated\n\nA = `{}`, B = `{}`. \
         End to end = fused tracks published − t_capture of the radar frame (`{E2E_TAG}`), \
         after {} s warm-up.\n",
        args.rounds,
        args.seconds,
        a.display(),
        b.display(),
        args.warmup_s
    );
    let _ = writeln!(
        s,
        "| round | run | processes | frames | p50 ms | p99 ms | p99.9 ms | max ms | dropped |"
    );
    let _ = writeln!(
        s,
        "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    );
    for r in rows {
        match &r.e2e {
            Some(p) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
                    r.round, r.label, r.processes, p.count, p.p50, p.p99, p.p999, p.max, r.drops
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | 0 | – | – | – | – | {} |",
                    r.round, r.label, r.processes, r.drops
                );
            }
        }
    }
    let pairs: Vec<(&Percentiles, &Percentiles)> = (1..=args.rounds)
        .filter_map(|k| {
            let find = |l: &str| {
                rows.iter()
                    .find(|r| r.round == k && r.label == l)
                    .and_then(|r| r.e2e.as_ref())
            };
            Some((find("A")?, find("B")?))
        })
        .collect();
    let _ = writeln!(s, "\nB / A per round:\n");
    let _ = writeln!(s, "| round | p50 | p99 | p99.9 |");
    let _ = writeln!(s, "| ---: | ---: | ---: | ---: |");
    let ratio = |f: fn(&Percentiles) -> f64| -> Vec<f64> {
        pairs.iter().map(|(a, b)| f(b) / f(a)).collect()
    };
    let (r50, r99, r999) = (ratio(|p| p.p50), ratio(|p| p.p99), ratio(|p| p.p999));
    for (k, ((x, y), z)) in r50.iter().zip(&r99).zip(&r999).enumerate() {
        let _ = writeln!(s, "| {} | {x:.3} | {y:.3} | {z:.3} |", k + 1);
    }
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{:.3} ({lo:.3}–{hi:.3})", median(v.to_vec()))
    };
    if pairs.is_empty() {
        let _ = writeln!(s, "\nNo round has end-to-end samples in both runs.");
    } else {
        let _ = writeln!(
            s,
            "\nMedian B/A ratio over {} rounds (min–max): p50 {}, p99 {}, p99.9 {}.",
            pairs.len(),
            range(&r50),
            range(&r99),
            range(&r999)
        );
    }
    let (da, db): (u64, u64) = (
        rows.iter()
            .filter(|r| r.label == "A")
            .map(|r| r.drops)
            .sum(),
        rows.iter()
            .filter(|r| r.label == "B")
            .map(|r| r.drops)
            .sum(),
    );
    let _ = writeln!(
        s,
        "Frames dropped in all runs: A {da}, B {db}.\n\nCommand: `rcmot bench e2e --seconds {} \
         --pipeline {} --compare {} --rounds {}{}`. Load average at the end: {}.",
        args.seconds,
        a.display(),
        b.display(),
        args.rounds,
        if args.realtime { " --realtime" } else { "" },
        load_average()
    );
    s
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

#[cfg(test)]
mod tests {
    use super::*;

    fn p(p50: f64, p99: f64) -> Percentiles {
        Percentiles {
            count: 100,
            p50,
            p90: p50,
            p99,
            p999: p99 * 1.5,
            max: p99 * 2.0,
        }
    }

    fn args(rounds: u32) -> Args {
        Args {
            seconds: 5.0,
            warmup_s: 1.0,
            pipeline: None,
            output_dir: None,
            markdown: None,
            bin_dir: Vec::new(),
            realtime: false,
            compare: Some("b.toml".into()),
            rounds,
        }
    }

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn ab_table_gives_ratios_per_round_and_their_median() {
        let run = |round, label, e2e, drops| AbRun {
            round,
            label,
            e2e,
            drops,
            processes: 6,
        };
        let rows = vec![
            run(1, "A", Some(p(10.0, 12.0)), 0),
            run(1, "B", Some(p(11.0, 13.2)), 1),
            run(2, "A", Some(p(10.0, 10.0)), 0),
            run(2, "B", Some(p(10.0, 12.0)), 0),
            // A round without samples in B is listed and left out of the ratios.
            run(3, "A", Some(p(10.0, 10.0)), 0),
            run(3, "B", None, 2),
        ];
        let md = format_ab("a.toml".as_ref(), "b.toml".as_ref(), &rows, &args(3));
        assert!(md.contains("| 1 | 1.100 | 1.100 | 1.100 |"), "{md}");
        assert!(md.contains("| 2 | 1.000 | 1.200 | 1.200 |"), "{md}");
        assert!(md.contains("| 3 | B | 6 | 0 | – |"), "{md}");
        assert!(
            md.contains(
                "over 2 rounds (min–max): p50 1.050 (1.000–1.100), p99 1.150 (1.100–1.200)"
            ),
            "{md}"
        );
        assert!(md.contains("Frames dropped in all runs: A 0, B 3."), "{md}");
        assert!(md.contains("--compare b.toml --rounds 3"), "{md}");
    }

    #[test]
    fn ab_without_any_pair_says_so() {
        let rows = vec![AbRun {
            round: 1,
            label: "A",
            e2e: None,
            drops: 0,
            processes: 1,
        }];
        let md = format_ab("a.toml".as_ref(), "b.toml".as_ref(), &rows, &args(1));
        assert!(
            md.contains("No round has end-to-end samples in both runs."),
            "{md}"
        );
    }
}
