//! `rcmot eval`: CLEAR MOT metrics of a tracks CSV against a ground-truth CSV.
//!
//! Definitions in `rcmot_eval::clear_mot` (they match py-motmetrics 1.4): per frame the previous
//! correspondences are kept while within `--max-dist`, the rest optimally assigned; IDSW when a
//! ground-truth object's matched track id changes; MOTA = 1 − FNR − FPR − IDSWR; MOTP = mean
//! match distance in metres. Rows are matched by the `frame` column.

use anyhow::{Context, Result};
use rcmot_eval::{Counts, EvalConfig, Metrics, Object, evaluate};
use rcmot_recording::{GtRow, read_gt_csv, read_tracks_csv};
use std::path::PathBuf;

/// Arguments of `rcmot eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Ground truth (`frame,t_ns,id,class,x,y,vx,vy`), e.g. a recording's gt.csv.
    #[arg(long)]
    pub gt: PathBuf,
    /// Tracks CSV of the same format (e.g. tracks_fusion.csv from `rcmot replay`).
    #[arg(long)]
    pub tracks: PathBuf,
    /// Matching threshold in metres.
    #[arg(long, default_value_t = 2.0)]
    pub max_dist: f64,
    /// Also report per class (GT-side counts by the object's class, FP by the track's class).
    #[arg(long)]
    pub per_class: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn objects(rows: &[GtRow]) -> Vec<Object> {
    rows.iter()
        .map(|r| Object {
            frame: r.frame,
            id: r.id,
            class: r.class,
            x: r.x as f64,
            y: r.y as f64,
        })
        .collect()
}

/// Reads both files and evaluates them.
pub fn evaluate_files(
    gt: &std::path::Path,
    tracks: &std::path::Path,
    max_dist_m: f64,
) -> Result<Metrics> {
    let gt_rows = read_gt_csv(gt).with_context(|| format!("reading {}", gt.display()))?;
    let tr_rows =
        read_tracks_csv(tracks).with_context(|| format!("reading {}", tracks.display()))?;
    evaluate(
        &objects(&gt_rows),
        &objects(&tr_rows),
        &EvalConfig { max_dist_m },
    )
    .with_context(|| format!("evaluating {} against {}", tracks.display(), gt.display()))
}

/// JSON object of one set of counts with the derived rates (NaN → null).
pub fn counts_json(c: &Counts) -> serde_json::Value {
    let f = |v: f64| {
        if v.is_finite() {
            serde_json::json!(v)
        } else {
            serde_json::Value::Null
        }
    };
    serde_json::json!({
        "gt": c.gt, "matches": c.matches, "fp": c.fp, "fn": c.fn_, "idsw": c.idsw,
        "fpr": f(c.fpr()), "fnr": f(c.fnr()), "idswr": f(c.idswr()), "mota": f(c.mota()),
        "motp_m": f(c.motp_m()), "class_accuracy": f(c.class_accuracy()),
    })
}

/// JSON of a whole evaluation.
pub fn metrics_json(m: &Metrics, max_dist_m: f64) -> serde_json::Value {
    let per: serde_json::Map<String, serde_json::Value> = m
        .per_class
        .iter()
        .map(|(k, c)| (k.name().to_string(), counts_json(c)))
        .collect();
    serde_json::json!({
        "frames": m.frames, "max_dist_m": max_dist_m,
        "total": counts_json(&m.total), "per_class": per,
    })
}

fn row(name: &str, c: &Counts) -> String {
    format!(
        "{name:<9} {:>7} {:>7} {:>6} {:>6} {:>5} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.3} {:>6.3}",
        c.gt,
        c.matches,
        c.fp,
        c.fn_,
        c.idsw,
        c.fpr(),
        c.fnr(),
        c.idswr(),
        c.mota(),
        c.motp_m(),
        c.class_accuracy()
    )
}

/// Writes `text` to stdout; a closed pipe (`rcmot eval ... | head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to stdout"),
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let m = evaluate_files(&args.gt, &args.tracks, args.max_dist)?;
    if args.json {
        let mut v = metrics_json(&m, args.max_dist);
        if !args.per_class
            && let Some(o) = v.as_object_mut()
        {
            o.remove("per_class");
        }
        return emit(&(serde_json::to_string_pretty(&v)? + "\n"));
    }
    let mut out = format!(
        "CLEAR MOT, {} frames, max distance {} m\n",
        m.frames, args.max_dist
    );
    out += &format!(
        "{:<9} {:>7} {:>7} {:>6} {:>6} {:>5} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6}\n",
        "class",
        "GT",
        "matches",
        "FP",
        "FN",
        "IDSW",
        "FPR",
        "FNR",
        "IDSWR",
        "MOTA",
        "MOTP_m",
        "cls_ok"
    );
    out += &(row("all", &m.total) + "\n");
    if args.per_class {
        for (k, c) in &m.per_class {
            out += &(row(k.name(), c) + "\n");
        }
    }
    emit(&out)
}
