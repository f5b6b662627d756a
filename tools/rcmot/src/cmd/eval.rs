//! `rcmot eval`: CLEAR MOT, HOTA and IDF1 of a tracks CSV against a ground-truth CSV.
//!
//! Definitions in `rcmot_eval::clear_mot` (they match py-motmetrics 1.4): per frame the previous
//! correspondences are kept while within `--max-dist`, the rest optimally assigned; IDSW when a
//! ground-truth object's matched track id changes; MOTA = 1 − FNR − FPR − IDSWR; MOTP = mean
//! match distance in metres. HOTA (DetA, AssA, LocA, mean over α 0.05..0.95) and IDF1 / IDP /
//! IDR in `rcmot_eval::hota` (they match TrackEval 1.3), with the similarity
//! `max(0, 1 − d / max_dist)`. Rows are matched by the `frame` column. `--export-mot DIR` also
//! writes both files in the MOTChallenge layout TrackEval reads (`rcmot_eval::motchallenge`).

use anyhow::{Context, Result};
use rcmot_eval::{Counts, EvalConfig, Metrics, Object, evaluate, motchallenge};
use rcmot_recording::{GtRow, read_gt_csv, read_tracks_csv};
use std::path::{Path, PathBuf};

/// Arguments of `rcmot eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Ground truth (`frame,t_ns,id,class,x,y,vx,vy`), e.g. a recording's gt.csv; or an MCAP
    /// recording holding one (its `gt.csv` attachment: `[record]` on a recording directory,
    /// `rcmot export-mcap`).
    #[arg(long)]
    pub gt: PathBuf,
    /// Tracks CSV of the same format (e.g. tracks_fusion.csv from `rcmot replay`); or an MCAP
    /// recording, whose `--channel` track lists are read (frame column as the run wrote it).
    #[arg(long)]
    pub tracks: PathBuf,
    /// With an MCAP `--tracks`: the track service to read (`tracks/fusion`, `tracks/radar`,
    /// `tracks/camera`).
    #[arg(long, default_value = "tracks/fusion")]
    pub channel: String,
    /// Matching threshold in metres.
    #[arg(long, default_value_t = 2.0)]
    pub max_dist: f64,
    /// Also report per class (GT-side counts by the object's class, FP by the track's class).
    #[arg(long)]
    pub per_class: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write the ground truth and the tracks in the MOTChallenge layout TrackEval's
    /// `run_mot_challenge.py` reads (1 m boxes centred on the positions; see docs/tracking.md):
    /// `DIR/gt/<seq>/gt/gt.txt`, `DIR/trackers/<tracker>/data/<seq>.txt`.
    #[arg(long, value_name = "DIR")]
    pub export_mot: Option<PathBuf>,
    /// Sequence name of the export (default: the name of the ground truth's directory).
    #[arg(long, requires = "export_mot")]
    pub seq: Option<String>,
    /// Tracker name of the export (default: the tracks file name without `tracks_` and `.csv`).
    #[arg(long, requires = "export_mot")]
    pub tracker_name: Option<String>,
}

/// `rcmot_mcap::is_mcap` (here also without the `mcap` feature, to say it is needed).
fn is_mcap(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Reads both files as objects (CSV, or MCAP recordings: see [`Args`]).
fn read_files(gt: &Path, tracks: &Path, channel: &str) -> Result<(Vec<Object>, Vec<Object>)> {
    let gt_rows = if is_mcap(gt) {
        mcap_gt(gt)?
    } else {
        read_gt_csv(gt).with_context(|| format!("reading {}", gt.display()))?
    };
    let tr_rows = if is_mcap(tracks) {
        mcap_tracks(tracks, channel)?
    } else {
        read_tracks_csv(tracks).with_context(|| format!("reading {}", tracks.display()))?
    };
    Ok((Object::from_rows(&gt_rows), Object::from_rows(&tr_rows)))
}

#[cfg(feature = "mcap")]
fn mcap_gt(path: &Path) -> Result<Vec<GtRow>> {
    Ok(rcmot_offline::mcap::gt_rows(path)?)
}

#[cfg(feature = "mcap")]
fn mcap_tracks(path: &Path, channel: &str) -> Result<Vec<GtRow>> {
    use rcmot_mcap::RcmotChannel as C;
    let ch = match C::from_service(channel) {
        Some(c @ (C::TracksFusion | C::TracksRadar | C::TracksCamera)) => c,
        _ => anyhow::bail!(
            "--channel {channel:?}: not a track service (tracks/fusion, tracks/radar, tracks/camera)"
        ),
    };
    Ok(rcmot_offline::mcap::track_rows(path, ch)?)
}

#[cfg(not(feature = "mcap"))]
fn mcap_gt(path: &Path) -> Result<Vec<GtRow>> {
    anyhow::bail!("{}: MCAP input needs the `mcap` feature", path.display())
}

#[cfg(not(feature = "mcap"))]
fn mcap_tracks(path: &Path, _channel: &str) -> Result<Vec<GtRow>> {
    mcap_gt(path)
}

fn evaluate_objects(
    gt: &[Object],
    hyp: &[Object],
    gt_path: &Path,
    tracks_path: &Path,
    max_dist_m: f64,
) -> Result<Metrics> {
    evaluate(gt, hyp, &EvalConfig { max_dist_m }).with_context(|| {
        format!(
            "evaluating {} against {}",
            tracks_path.display(),
            gt_path.display()
        )
    })
}

/// The default export names: the ground truth's directory and the tracks file stem.
fn export_names(args: &Args) -> (String, String) {
    let seq = args.seq.clone().unwrap_or_else(|| {
        args.gt
            .canonicalize()
            .ok()
            .and_then(|p| Some(p.parent()?.file_name()?.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "seq".into())
    });
    let tracker = args.tracker_name.clone().unwrap_or_else(|| {
        let stem = args
            .tracks
            .file_stem()
            .map_or_else(|| "tracker".into(), |s| s.to_string_lossy().into_owned());
        stem.strip_prefix("tracks_").unwrap_or(&stem).to_string()
    });
    (seq, tracker)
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
        "hota": f(c.hota()), "deta": f(c.det_a()), "assa": f(c.ass_a()), "loca": f(c.loc_a()),
        "idf1": f(c.idf1()), "idp": f(c.idp()), "idr": f(c.idr()),
        "idtp": c.idtp, "idfp": c.idfp, "idfn": c.idfn,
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

fn id_row(name: &str, c: &Counts) -> String {
    format!(
        "{name:<9} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4}",
        c.hota(),
        c.det_a(),
        c.ass_a(),
        c.loc_a(),
        c.idf1(),
        c.idp(),
        c.idr()
    )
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
    let (gt, hyp) = read_files(&args.gt, &args.tracks, &args.channel)?;
    let m = evaluate_objects(&gt, &hyp, &args.gt, &args.tracks, args.max_dist)?;
    if let Some(dir) = &args.export_mot {
        let (seq, tracker) = export_names(&args);
        let written = motchallenge::export(dir, &seq, &gt, &tracker, &hyp)
            .with_context(|| format!("exporting to {}", dir.display()))?;
        tracing::info!(
            "exported sequence {seq}, tracker {tracker} to {}",
            written.display()
        );
    }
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
    out += &format!(
        "\nHOTA (mean over α 0.05..0.95) and IDF1, similarity max(0, 1 - d / {} m)\n",
        args.max_dist
    );
    out += &format!(
        "{:<9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}\n",
        "class", "HOTA", "DetA", "AssA", "LocA", "IDF1", "IDP", "IDR"
    );
    out += &(id_row("all", &m.total) + "\n");
    if args.per_class {
        for (k, c) in &m.per_class {
            out += &(id_row(k.name(), c) + "\n");
        }
    }
    emit(&out)
}
