//! The run report: latency interval log (`latency.hlog`), readable report (`latency.txt`,
//! `report.md`), machine-readable summary (`run.json`).
//!
//! `rcmot latency <run-dir>` rebuilds the same text from `latency.hlog` + `run.json` with
//! [`load_run_dir`] and [`format_text`].
//!
//! ```
//! use rcmot_supervisor::report::{Intervals, LatencyTable};
//! let mut iv = Intervals::new();
//! let mut h = LatencyTable::new_histogram();
//! h.record(2_000_000).unwrap();
//! iv.push("radar_fft/proc", 0.0, 1.0, h);
//! let mut log = Vec::new();
//! iv.write_hlog(&mut log, std::time::SystemTime::UNIX_EPOCH).unwrap();
//! let back = Intervals::read_hlog(&log).unwrap();
//! assert_eq!(back.totals().get("radar_fft/proc").unwrap().len(), 1);
//! ```

use hdrhistogram::Histogram;
use hdrhistogram::serialization::interval_log::{
    IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, Tag,
};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Highest value the supervisor's histograms track: 10 s in ns (same as `rcmot_ipc`).
pub const HIST_MAX_NS: u64 = 10_000_000_000;

/// Error of reading or writing a report file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File I/O.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// A malformed line of `latency.hlog` (1-based line number where known).
    #[error("{path}: entry {entry}: {message}")]
    Hlog {
        /// The file.
        path: String,
        /// Entry index (1-based, comments excluded).
        entry: usize,
        /// What is wrong.
        message: String,
    },
    /// `run.json` did not parse.
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// serde_json's message (names line and column).
        message: String,
    },
}

/// Aggregated histograms by tag (`<process>/<histogram>`).
#[derive(Debug, Clone, Default)]
pub struct LatencyTable {
    /// Histograms by tag.
    pub by_tag: BTreeMap<String, Histogram<u64>>,
}

impl LatencyTable {
    /// A histogram with the supervisor's bounds (1 ns .. 10 s, 3 digits).
    pub fn new_histogram() -> Histogram<u64> {
        #[allow(clippy::expect_used)]
        Histogram::new_with_bounds(1, HIST_MAX_NS, 3).expect("constant, valid bounds")
    }

    /// Adds `h` into the histogram of `tag`.
    pub fn add(&mut self, tag: &str, h: &Histogram<u64>) {
        let e = self
            .by_tag
            .entry(tag.to_owned())
            .or_insert_with(Self::new_histogram);
        if e.add(h).is_err() {
            // Values beyond the bounds: record saturated so nothing is silently lost.
            for v in h.iter_recorded() {
                e.saturating_record_n(v.value_iterated_to().min(HIST_MAX_NS), v.count_at_value());
            }
        }
    }

    /// The histogram of `tag`.
    pub fn get(&self, tag: &str) -> Option<&Histogram<u64>> {
        self.by_tag.get(tag)
    }
}

/// One interval histogram of the log.
#[derive(Debug, Clone)]
pub struct Interval {
    /// Tag `<process>/<histogram>`.
    pub tag: String,
    /// Start, seconds since the run start.
    pub start_s: f64,
    /// Duration, seconds.
    pub duration_s: f64,
    /// Values in ns.
    pub hist: Histogram<u64>,
}

/// The interval log of a run.
#[derive(Debug, Clone, Default)]
pub struct Intervals {
    /// Entries in time order.
    pub entries: Vec<Interval>,
}

impl Intervals {
    /// An empty log.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends an interval.
    pub fn push(&mut self, tag: &str, start_s: f64, duration_s: f64, hist: Histogram<u64>) {
        self.entries.push(Interval {
            tag: tag.to_owned(),
            start_s,
            duration_s,
            hist,
        });
    }

    /// Sum over all intervals per tag.
    pub fn totals(&self) -> LatencyTable {
        let mut t = LatencyTable::default();
        for e in &self.entries {
            t.add(&e.tag, &e.hist);
        }
        t
    }

    /// Writes an HdrHistogram interval log (V2 deflate, base64), values in ns; the `StartTime`
    /// and `BaseTime` headers are `run_start`, interval timestamps are seconds since it.
    pub fn write_hlog<W: std::io::Write>(
        &self,
        out: &mut W,
        run_start: SystemTime,
    ) -> std::io::Result<()> {
        let mut serializer = V2DeflateSerializer::new();
        let mut builder = IntervalLogWriterBuilder::new();
        builder
            .add_comment(
                "rcmot latency interval log; values in nanoseconds; tag = <process>/<histogram>",
            )
            .with_start_time(run_start)
            .with_base_time(run_start)
            .with_max_value_divisor(1e6);
        let mut w = builder.begin_log_with(out, &mut serializer)?;
        for e in &self.entries {
            let tag = Tag::new(&e.tag);
            w.write_histogram(
                &e.hist,
                Duration::from_secs_f64(e.start_s.max(0.0)),
                Duration::from_secs_f64(e.duration_s.max(0.0)),
                tag,
            )
            .map_err(|e| std::io::Error::other(format!("{e}")))?;
        }
        Ok(())
    }

    /// Parses an interval log written by [`Intervals::write_hlog`] (or any V2 interval log).
    pub fn read_hlog(bytes: &[u8]) -> Result<Self, String> {
        use base64::Engine as _;
        let mut out = Self::new();
        let mut de = Deserializer::new();
        for (i, entry) in IntervalLogIterator::new(bytes).enumerate() {
            let entry = entry.map_err(|e| format!("entry {}: {e:?}", i + 1))?;
            if let LogEntry::Interval(h) = entry {
                let raw = base64::engine::general_purpose::STANDARD
                    .decode(h.encoded_histogram())
                    .map_err(|e| format!("entry {}: base64: {e}", i + 1))?;
                let hist: Histogram<u64> = de
                    .deserialize(&mut std::io::Cursor::new(raw))
                    .map_err(|e| format!("entry {}: histogram: {e:?}", i + 1))?;
                out.push(
                    h.tag().map_or("untagged", |t| t.as_str()),
                    h.start_timestamp().as_secs_f64(),
                    h.duration().as_secs_f64(),
                    hist,
                );
            }
        }
        Ok(out)
    }
}

/// Frame accounting of one process (cumulative over restarts).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Accounting {
    /// Input frames received.
    pub received: u64,
    /// Frames processed.
    pub processed: u64,
    /// Frames lost to queue overflow / sequence gaps.
    pub dropped_overflow: u64,
    /// Frames discarded as late.
    pub dropped_late: u64,
    /// Frames that failed processing.
    pub errors: u64,
    /// Frames produced by a source.
    pub produced: u64,
    /// Frames published with missing (zero-filled) data.
    #[serde(default)]
    pub incomplete: u64,
    /// Bytes of sensor data missing from published frames.
    #[serde(default)]
    pub missing_bytes: u64,
    /// Input units (packets, rows) rejected before they became frames.
    #[serde(default)]
    pub rejected: u64,
}

impl Accounting {
    /// Field-wise sum.
    pub fn plus(self, o: Self) -> Self {
        Self {
            received: self.received + o.received,
            processed: self.processed + o.processed,
            dropped_overflow: self.dropped_overflow + o.dropped_overflow,
            dropped_late: self.dropped_late + o.dropped_late,
            errors: self.errors + o.errors,
            produced: self.produced + o.produced,
            incomplete: self.incomplete + o.incomplete,
            missing_bytes: self.missing_bytes + o.missing_bytes,
            rejected: self.rejected + o.rejected,
        }
    }

    /// Total dropped.
    pub fn dropped(&self) -> u64 {
        self.dropped_overflow + self.dropped_late
    }
}

/// One process in `run.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    /// Pipeline name.
    pub name: String,
    /// Resolved executable.
    pub binary: String,
    /// Final state word (`stopped`, `exited`, `failed`, `gave-up` ...).
    pub state: String,
    /// How it last ended.
    pub exit: String,
    /// Restarts done.
    pub restarts: u32,
    /// True when the supervisor stopped restarting it (max_restarts reached).
    pub gave_up: bool,
    /// Times it was found stalled (no heartbeat, or no progress while its input had frames,
    /// for longer than its stall timeout).
    #[serde(default)]
    pub stalls: u32,
    /// Frame accounting from telemetry.
    pub accounting: Accounting,
    /// Telemetry samples received.
    pub telemetry_samples: u64,
    /// Peak resident set size seen, KiB.
    pub peak_rss_kib: u64,
    /// CPU time (user + system) of all its instances, seconds, sampled from `/proc/<pid>/stat`
    /// with the status lines and at shutdown (the last instant before SIGTERM; 0 for external
    /// processes).
    #[serde(default)]
    pub cpu_s: f64,
    /// Warnings (pinning, real-time fallback).
    pub warnings: Vec<String>,
}

/// `run.json`: everything in the report except the histograms.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Pipeline file.
    pub pipeline: String,
    /// Namespace.
    pub namespace: String,
    /// Wall-clock start, ns since the Unix epoch.
    pub start_wall_ns: u64,
    /// Scenario epoch given to the simulated sources (`{sim_epoch_ns}`, CLOCK_MONOTONIC ns):
    /// scenario time of a track row = `t_ns − sim_epoch_ns` (modulo the scenario duration).
    #[serde(default)]
    pub sim_epoch_ns: u64,
    /// Run length, seconds.
    pub duration_s: f64,
    /// Why the run ended (`duration reached`, `SIGINT`, `all processes ended`).
    pub end_reason: String,
    /// Processes in pipeline order.
    pub processes: Vec<ProcessSummary>,
    /// Fused track lists received (TRACKS_FUSION samples).
    pub tracks_frames: u64,
    /// Rows written to tracks_fusion.csv.
    pub tracks_rows: u64,
    /// Distinct fused track ids seen.
    pub track_ids: Vec<u64>,
    /// Peak /dev/shm bytes of the namespace (allocated blocks).
    pub shm_peak_bytes: u64,
    /// Peak /dev/shm bytes of the namespace (file sizes, i.e. mapped).
    pub shm_peak_size_bytes: u64,
    /// Files of the namespace left in /dev/shm after shutdown (should be empty).
    pub shm_leftovers: Vec<String>,
    /// Run-wide warnings.
    pub warnings: Vec<String>,
}

impl RunSummary {
    /// What makes the run a failure, one sentence per process: it failed and was not
    /// restarted, the supervisor gave up restarting it, or it stalled. Empty for a good run.
    pub fn failures(&self) -> Vec<String> {
        let mut out = Vec::new();
        for p in &self.processes {
            if p.gave_up {
                out.push(format!(
                    "{} gave up after {} restarts (last: {})",
                    p.name, p.restarts, p.exit
                ));
            } else if p.state == "failed" {
                out.push(format!("{} failed: {}", p.name, p.exit));
            }
            if p.stalls > 0 {
                out.push(format!("{} stalled {} time(s)", p.name, p.stalls));
            }
        }
        out
    }

    /// Reads `run.json`.
    pub fn load(path: &Path) -> Result<Self, ReportError> {
        let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| ReportError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// Percentiles of one histogram in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    /// Samples.
    pub count: u64,
    /// Median, ms.
    pub p50: f64,
    /// 90th, ms.
    pub p90: f64,
    /// 99th, ms.
    pub p99: f64,
    /// 99.9th, ms.
    pub p999: f64,
    /// Maximum, ms.
    pub max: f64,
}

impl Percentiles {
    /// From a histogram of ns values.
    pub fn of(h: &Histogram<u64>) -> Self {
        let ms = |v: u64| v as f64 / 1e6;
        Self {
            count: h.len(),
            p50: ms(h.value_at_quantile(0.5)),
            p90: ms(h.value_at_quantile(0.9)),
            p99: ms(h.value_at_quantile(0.99)),
            p999: ms(h.value_at_quantile(0.999)),
            max: ms(h.max()),
        }
    }
}

/// True for the end-to-end histograms (`*/e2e*`).
pub fn is_end_to_end(tag: &str) -> bool {
    tag.rsplit('/').next().is_some_and(|h| h.starts_with("e2e"))
}

/// The readable report (`latency.txt`, `rcmot latency`).
pub fn format_text(summary: &RunSummary, latency: &LatencyTable) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "rcmot run report — pipeline {}, namespace {}, {:.1} s ({})",
        summary.pipeline, summary.namespace, summary.duration_s, summary.end_reason
    );
    s.push('\n');
    let _ = writeln!(s, "latency (ms)");
    let _ = writeln!(
        s,
        "  {:<34} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "stage/histogram", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    let mut rows: Vec<(&String, &Histogram<u64>)> = latency.by_tag.iter().collect();
    // End-to-end first, then the stages in tag order.
    rows.sort_by_key(|(t, _)| (!is_end_to_end(t), (*t).clone()));
    if rows.is_empty() {
        let _ = writeln!(s, "  (no latency telemetry received)");
    }
    for (tag, h) in rows {
        let p = Percentiles::of(h);
        let _ = writeln!(
            s,
            "  {:<34} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            tag, p.count, p.p50, p.p90, p.p99, p.p999, p.max
        );
    }
    s.push('\n');
    let _ = writeln!(s, "frame accounting");
    let _ = writeln!(
        s,
        "  {:<16} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>10} {:>12} {:>9}  {:<10} {:>8} {:>6} {:>9} {:>7}",
        "process",
        "produced",
        "received",
        "processed",
        "dropped",
        "late",
        "errors",
        "incomplete",
        "missing B",
        "rejected",
        "state",
        "restarts",
        "stalls",
        "rss MiB",
        "cpu %"
    );
    for p in &summary.processes {
        let a = &p.accounting;
        let _ = writeln!(
            s,
            "  {:<16} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>10} {:>12} {:>9}  {:<10} {:>8} {:>6} {:>9.1} {:>7.1}",
            p.name,
            a.produced,
            a.received,
            a.processed,
            a.dropped_overflow,
            a.dropped_late,
            a.errors,
            a.incomplete,
            a.missing_bytes,
            a.rejected,
            p.state,
            p.restarts,
            p.stalls,
            p.peak_rss_kib as f64 / 1024.0,
            cpu_percent(p, summary.duration_s)
        );
    }
    for p in summary.processes.iter().filter(|p| p.stalls > 0) {
        let _ = writeln!(
            s,
            "  ! {} stalled {} time(s) (no heartbeat or no progress for longer than its stall timeout)",
            p.name, p.stalls
        );
    }
    for p in summary.processes.iter().filter(|p| p.gave_up) {
        let _ = writeln!(
            s,
            "  ! {} was restarted {} times and then given up (max_restarts reached); last: {}",
            p.name, p.restarts, p.exit
        );
    }
    for p in summary
        .processes
        .iter()
        .filter(|p| !p.gave_up && p.state == "failed")
    {
        let _ = writeln!(s, "  ! {} failed and was not restarted: {}", p.name, p.exit);
    }
    s.push('\n');
    let _ = writeln!(
        s,
        "fused tracks: {} lists, {} rows, {} distinct ids",
        summary.tracks_frames,
        summary.tracks_rows,
        summary.track_ids.len()
    );
    let _ = writeln!(
        s,
        "/dev/shm: peak {:.1} MiB allocated ({:.1} MiB mapped); left after shutdown: {}",
        summary.shm_peak_bytes as f64 / 1048576.0,
        summary.shm_peak_size_bytes as f64 / 1048576.0,
        if summary.shm_leftovers.is_empty() {
            "nothing".to_owned()
        } else {
            summary.shm_leftovers.join(", ")
        }
    );
    for w in summary
        .warnings
        .iter()
        .chain(summary.processes.iter().flat_map(|p| p.warnings.iter()))
    {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}

/// CPU use of a process over the run, % of one core.
fn cpu_percent(p: &ProcessSummary, duration_s: f64) -> f64 {
    if duration_s > 0.0 {
        100.0 * p.cpu_s / duration_s
    } else {
        0.0
    }
}

/// The Markdown report (`report.md`): the same content as [`format_text`] in tables.
pub fn format_markdown(
    summary: &RunSummary,
    latency: &LatencyTable,
    pipeline_text: &str,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# rcmot run report\n");
    let _ = writeln!(
        s,
        "Pipeline `{}`, namespace `{}`, {:.1} s, ended: {}.\n",
        summary.pipeline, summary.namespace, summary.duration_s, summary.end_reason
    );
    let _ = writeln!(s, "## Latency (ms)\n");
    let _ = writeln!(
        s,
        "| stage/histogram | count | p50 | p90 | p99 | p99.9 | max |"
    );
    let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    let mut rows: Vec<(&String, &Histogram<u64>)> = latency.by_tag.iter().collect();
    rows.sort_by_key(|(t, _)| (!is_end_to_end(t), (*t).clone()));
    for (tag, h) in rows {
        let p = Percentiles::of(h);
        let _ = writeln!(
            s,
            "| {tag} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            p.count, p.p50, p.p90, p.p99, p.p999, p.max
        );
    }
    let _ = writeln!(s, "\n## Frame accounting\n");
    let _ = writeln!(
        s,
        "| process | produced | received | processed | dropped | late | errors | incomplete | missing bytes | rejected | state | restarts | stalls | last exit | peak RSS MiB | CPU s | CPU % |"
    );
    let _ = writeln!(
        s,
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: |"
    );
    for p in &summary.processes {
        let a = &p.accounting;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {}{} | {} | {} | {} | {:.1} | {:.2} | {:.1} |",
            p.name,
            a.produced,
            a.received,
            a.processed,
            a.dropped_overflow,
            a.dropped_late,
            a.errors,
            a.incomplete,
            a.missing_bytes,
            a.rejected,
            p.state,
            if p.gave_up {
                " (max_restarts reached)"
            } else {
                ""
            },
            p.restarts,
            p.stalls,
            p.exit,
            p.peak_rss_kib as f64 / 1024.0,
            p.cpu_s,
            cpu_percent(p, summary.duration_s)
        );
    }
    let _ = writeln!(
        s,
        "\nFused tracks: {} lists, {} rows, {} distinct ids (`tracks_fusion.csv`).\n",
        summary.tracks_frames,
        summary.tracks_rows,
        summary.track_ids.len()
    );
    let _ = writeln!(
        s,
        "/dev/shm peak: {:.1} MiB allocated, {:.1} MiB mapped; left after shutdown: {}.\n",
        summary.shm_peak_bytes as f64 / 1048576.0,
        summary.shm_peak_size_bytes as f64 / 1048576.0,
        if summary.shm_leftovers.is_empty() {
            "nothing".to_owned()
        } else {
            summary.shm_leftovers.join(", ")
        }
    );
    let warnings: Vec<&String> = summary
        .warnings
        .iter()
        .chain(summary.processes.iter().flat_map(|p| p.warnings.iter()))
        .collect();
    if !warnings.is_empty() {
        let _ = writeln!(s, "## Warnings\n");
        for w in warnings {
            let _ = writeln!(s, "- {w}");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "## Pipeline used\n\n```toml\n{}\n```",
        pipeline_text.trim_end()
    );
    s
}

/// Names of the report files in a run directory.
pub mod files {
    /// HdrHistogram interval log.
    pub const HLOG: &str = "latency.hlog";
    /// Readable report.
    pub const TEXT: &str = "latency.txt";
    /// Markdown report.
    pub const MARKDOWN: &str = "report.md";
    /// Machine-readable summary.
    pub const SUMMARY: &str = "run.json";
    /// Fused tracks CSV.
    pub const TRACKS: &str = "tracks_fusion.csv";
    /// Copy of the pipeline file.
    pub const PIPELINE: &str = "pipeline.toml";
    /// Child logs directory.
    pub const LOGS: &str = "logs";
}

/// Reads `run.json` and `latency.hlog` of a run directory.
pub fn load_run_dir(dir: &Path) -> Result<(RunSummary, LatencyTable), ReportError> {
    let summary = RunSummary::load(&dir.join(files::SUMMARY))?;
    let hlog_path = dir.join(files::HLOG);
    let bytes = std::fs::read(&hlog_path).map_err(|source| ReportError::Io {
        path: hlog_path.clone(),
        source,
    })?;
    let iv = Intervals::read_hlog(&bytes).map_err(|m| ReportError::Hlog {
        path: hlog_path.display().to_string(),
        entry: 0,
        message: m,
    })?;
    Ok((summary, iv.totals()))
}

/// Writes a file, naming it in the error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    std::fs::write(path, bytes).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(values: &[u64]) -> Histogram<u64> {
        let mut h = LatencyTable::new_histogram();
        for v in values {
            h.record(*v).unwrap();
        }
        h
    }

    #[test]
    fn hlog_round_trip_keeps_counts_and_tags() {
        let mut iv = Intervals::new();
        iv.push("track/e2e.radar", 0.0, 1.0, hist(&[5_000_000, 6_000_000]));
        iv.push("radar_fft/proc", 0.0, 1.0, hist(&[3_000_000]));
        iv.push("track/e2e.radar", 1.0, 1.0, hist(&[7_000_000]));
        let mut buf = Vec::new();
        iv.write_hlog(&mut buf, SystemTime::now()).unwrap();
        let text = String::from_utf8(buf.clone()).unwrap();
        assert!(text.contains("Tag=track/e2e.radar"), "{text}");
        let back = Intervals::read_hlog(&buf).unwrap();
        assert_eq!(back.entries.len(), 3);
        let t = back.totals();
        let e2e = t.get("track/e2e.radar").unwrap();
        assert_eq!(e2e.len(), 3);
        assert!(
            (6_990_000..=7_010_000).contains(&e2e.max()),
            "{}",
            e2e.max()
        );
        assert!((back.entries[2].start_s - 1.0).abs() < 1e-3);
        assert!(Intervals::read_hlog(b"garbage,1,2\n").is_err());
    }

    #[test]
    fn report_lists_stages_accounting_and_give_up() {
        let mut lt = LatencyTable::default();
        lt.add("track/e2e.radar", &hist(&[10_000_000; 10]));
        lt.add("radar_fft/proc", &hist(&[4_000_000]));
        let summary = RunSummary {
            pipeline: "p.toml".into(),
            namespace: "ns".into(),
            duration_s: 2.0,
            end_reason: "duration reached".into(),
            processes: vec![ProcessSummary {
                name: "crashy".into(),
                state: "gave-up".into(),
                restarts: 3,
                gave_up: true,
                exit: "signal 6 (SIGABRT)".into(),
                stalls: 2,
                accounting: Accounting {
                    received: 10,
                    dropped_overflow: 2,
                    incomplete: 7,
                    missing_bytes: 123_456,
                    rejected: 9,
                    ..Default::default()
                },
                ..Default::default()
            }],
            ..Default::default()
        };
        let t = format_text(&summary, &lt);
        let e2e_line = t
            .lines()
            .position(|l| l.contains("track/e2e.radar"))
            .unwrap();
        let fft_line = t
            .lines()
            .position(|l| l.contains("radar_fft/proc"))
            .unwrap();
        assert!(e2e_line < fft_line, "end to end first:\n{t}");
        assert!(t.contains("10.0"), "{t}");
        assert!(t.contains("max_restarts reached"), "{t}");
        let row = t
            .lines()
            .find(|l| l.trim_start().starts_with("crashy"))
            .unwrap();
        let cols: Vec<&str> = row.split_whitespace().collect();
        // produced received processed dropped late errors incomplete missing rejected state
        // restarts stalls
        assert_eq!(
            &cols[7..13],
            ["7", "123456", "9", "gave-up", "3", "2"],
            "{row}"
        );
        assert!(t.contains("crashy stalled 2 time(s)"), "{t}");
        let md = format_markdown(&summary, &lt, "[run]\n");
        assert!(md.contains("| crashy |") && md.contains("```toml"), "{md}");
        assert!(
            md.contains("| 7 | 123456 | 9 | gave-up (max_restarts reached) | 3 | 2 |"),
            "{md}"
        );
        let json = serde_json::to_string(&summary).unwrap();
        let back: RunSummary = serde_json::from_str(&json).unwrap();
        assert_eq!(back, summary);
    }
}
