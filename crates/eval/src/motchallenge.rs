//! MOTChallenge-style export of ground truth and tracks, laid out so that TrackEval's
//! `MotChallenge2DBox` runner (`scripts/run_mot_challenge.py`) reads it as it is.
//!
//! Convention: every ground-plane point `(x, y)` (metres, the recording's frame: x right, y
//! forward) becomes a 1 m × 1 m box centred on it, `bb_left = x − 0.5`, `bb_top = y − 0.5`,
//! `bb_width = bb_height = 1`, so the box centre is the position; frames are 1-based
//! (`frame + 1`), ids are kept. Rows:
//! - ground truth `gt/<seq>/gt/gt.txt`: `frame,id,bb_left,bb_top,1,1,1,1,1` (MOT16+ ground truth:
//!   consider = 1, class = 1 "pedestrian", visibility = 1 — whatever the rcmot class, as TrackEval's
//!   MOT runner evaluates only that class);
//! - tracks `trackers/<tracker>/data/<seq>.txt`: `frame,id,bb_left,bb_top,1,1,1,-1,-1,-1`
//!   (confidence 1; the world `x,y,z` columns are −1 as in MOTChallenge submissions, because
//!   TrackEval reads column 8 as a class and refuses any value above 1 — the position is the box
//!   centre);
//! - `gt/<seq>/seqinfo.ini` (`seqLength` = last frame seen in the ground truth or any exported
//!   tracker) and `gt/seqmaps/rcmot.txt` listing every sequence under `gt/`.
//!
//! Run TrackEval on it with `--GT_FOLDER <dir>/gt --TRACKERS_FOLDER <dir>/trackers
//! --SKIP_SPLIT_FOL True --SEQMAP_FILE <dir>/gt/seqmaps/rcmot.txt`; its box metrics use IoU of
//! these 1 m boxes, not the distance similarity of [`crate::hota`].

use crate::clear_mot::Object;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors of [`export`].
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A sequence or tracker name that is not a plain file name.
    #[error(
        "{what} name {name:?} must be a non-empty file name of letters, digits, '-', '_' or '.'"
    )]
    BadName {
        /// "sequence" or "tracker".
        what: &'static str,
        /// The name given.
        name: String,
    },
    /// Creating, reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn check_name(what: &'static str, name: &str) -> Result<(), ExportError> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ExportError::BadName {
            what,
            name: name.to_string(),
        })
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write(path: &Path, text: &str) -> Result<(), ExportError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    std::fs::write(path, text).map_err(io(path))
}

/// Rows sorted by (frame, id), each formatted by `line`.
fn rows(objects: &[Object], line: impl Fn(&Object, f64, f64) -> String) -> String {
    let mut sorted: Vec<&Object> = objects.iter().collect();
    sorted.sort_by_key(|o| (o.frame, o.id));
    sorted
        .into_iter()
        .map(|o| line(o, o.x - 0.5, o.y - 0.5))
        .collect()
}

/// Writes (or overwrites) sequence `seq` of `dir` with the ground truth `gt` and the tracks
/// `tracks` of `tracker`. Exporting several trackers of one sequence one after the other adds
/// each beside the others; returns the tracks file written.
pub fn export(
    dir: &Path,
    seq: &str,
    gt: &[Object],
    tracker: &str,
    tracks: &[Object],
) -> Result<PathBuf, ExportError> {
    check_name("sequence", seq)?;
    check_name("tracker", tracker)?;
    let gt_dir = dir.join("gt");
    write(
        &gt_dir.join(seq).join("gt/gt.txt"),
        &rows(gt, |o, l, t| {
            format!("{},{},{l},{t},1,1,1,1,1\n", o.frame + 1, o.id)
        }),
    )?;
    let tracks_path = dir
        .join("trackers")
        .join(tracker)
        .join("data")
        .join(format!("{seq}.txt"));
    write(
        &tracks_path,
        &rows(tracks, |o, l, t| {
            format!("{},{},{l},{t},1,1,1,-1,-1,-1\n", o.frame + 1, o.id)
        }),
    )?;

    // seqLength covers every frame exported so far for this sequence.
    let ini = gt_dir.join(seq).join("seqinfo.ini");
    let last = gt
        .iter()
        .chain(tracks)
        .map(|o| o.frame + 1)
        .max()
        .unwrap_or(0);
    let before = std::fs::read_to_string(&ini)
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("seqLength=")?.trim().parse::<u64>().ok())
        })
        .unwrap_or(0);
    write(
        &ini,
        &format!("[Sequence]\nname={seq}\nseqLength={}\n", last.max(before)),
    )?;

    // The seqmap lists every exported sequence.
    let mut seqs: Vec<String> = Vec::new();
    for e in std::fs::read_dir(&gt_dir).map_err(io(&gt_dir))? {
        let e = e.map_err(io(&gt_dir))?;
        if e.path().join("seqinfo.ini").is_file() {
            seqs.push(e.file_name().to_string_lossy().into_owned());
        }
    }
    seqs.sort();
    let mut map = String::from("name\n");
    for s in &seqs {
        let _ = writeln!(map, "{s}");
    }
    write(&gt_dir.join("seqmaps/rcmot.txt"), &map)?;
    Ok(tracks_path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::ObjectClass::{Car, Unknown};

    fn o(frame: u64, id: u64, x: f64, y: f64) -> Object {
        Object {
            frame,
            id,
            class: Car,
            x,
            y,
        }
    }

    #[test]
    fn writes_the_trackeval_layout_and_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let gt = [o(1, 2, 3.25, 10.0), o(0, 2, 3.0, 9.5)];
        let tracks = [Object {
            class: Unknown,
            ..o(1, 7, 3.5, 10.25)
        }];
        let p = export(dir.path(), "c1-101", &gt, "fusion", &tracks).unwrap();
        let gt_txt = std::fs::read_to_string(dir.path().join("gt/c1-101/gt/gt.txt")).unwrap();
        assert_eq!(gt_txt, "1,2,2.5,9,1,1,1,1,1\n2,2,2.75,9.5,1,1,1,1,1\n");
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "2,7,3,9.75,1,1,1,-1,-1,-1\n"
        );
        // A second tracker with a longer span extends seqLength; a second sequence joins the map.
        export(dir.path(), "c1-101", &gt, "radar", &[o(4, 1, 0.0, 0.0)]).unwrap();
        export(dir.path(), "c1-102", &gt, "radar", &[]).unwrap();
        let ini = std::fs::read_to_string(dir.path().join("gt/c1-101/seqinfo.ini")).unwrap();
        assert!(ini.contains("seqLength=5"), "{ini}");
        let map = std::fs::read_to_string(dir.path().join("gt/seqmaps/rcmot.txt")).unwrap();
        assert_eq!(map, "name\nc1-101\nc1-102\n");
        assert!(dir.path().join("trackers/fusion/data/c1-101.txt").is_file());
        assert!(dir.path().join("trackers/radar/data/c1-102.txt").is_file());
    }

    #[test]
    fn names_must_be_plain() {
        let dir = tempfile::tempdir().unwrap();
        for bad in ["", "..", "a/b", "x y"] {
            let e = export(dir.path(), bad, &[], "t", &[]).unwrap_err();
            assert!(e.to_string().contains("sequence name"), "{e}");
        }
        assert!(export(dir.path(), "s", &[], "../t", &[]).is_err());
    }
}
