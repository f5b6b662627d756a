//! The rcmot recording directory (what `rcmot sim` writes and `rcmot replay` reads).
//!
//! ```text
//! <dir>/radar.cfg       TI mmWave CLI profile the capture was made with
//! <dir>/adc.bin         DCA1000 raw capture (see rcmot_radar::dca1000)
//! <dir>/camera.csv      frame,t_ns,class,conf,u0,v0,u1,v1
//! <dir>/gt.csv          frame,t_ns,id,class,x,y,vx,vy        (simulator / evaluator only)
//! <dir>/scenario.toml   resolved scenario                     (simulator / evaluator only)
//! <dir>/meta.json       Meta
//! ```
//!
//! Tracks files use the ground-truth columns: `frame,t_ns,id,class,x,y,vx,vy`.
//! Every reader error names the file and the 1-based line.
//!
//! ```
//! use rcmot_recording::{TrackRow, write_tracks_csv, read_tracks_csv};
//! let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("t.csv");
//! let rows = vec![TrackRow { frame: 0, t_ns: 5, id: 1, class: shm_types::ObjectClass::Car,
//!                            x: 1.0, y: 2.0, vx: 0.0, vy: -1.0 }];
//! write_tracks_csv(&p, &rows).unwrap();
//! assert_eq!(read_tracks_csv(&p).unwrap(), rows);
//! ```

#![warn(missing_docs)]

use shm_types::ObjectClass;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Header line of `camera.csv`.
pub const CAMERA_HEADER: &str = "frame,t_ns,class,conf,u0,v0,u1,v1";
/// Header line of `gt.csv` and of tracks CSV files.
pub const GT_HEADER: &str = "frame,t_ns,id,class,x,y,vx,vy";

/// Errors reading or writing recording files.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A required file is missing from a recording directory.
    #[error("recording {dir}: missing {file}")]
    Missing {
        /// The recording directory.
        dir: PathBuf,
        /// The missing file name.
        file: &'static str,
    },
    /// The header line is not the expected one.
    #[error("{path}:1: expected header `{expected}`, found `{found}`")]
    Header {
        /// The file.
        path: PathBuf,
        /// The header expected.
        expected: &'static str,
        /// The header found.
        found: String,
    },
    /// A data line is malformed.
    #[error("{path}:{line}: column `{column}`: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Column name.
        column: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// `meta.json` is not valid.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser error.
        source: serde_json::Error,
    },
}

/// One camera detection row of `camera.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraRow {
    /// Camera frame index.
    pub frame: u64,
    /// Capture time of the camera frame, ns (recording time base: wall clock in real recordings,
    /// scenario time in simulated ones).
    pub t_ns: u64,
    /// Detected class.
    pub class: ObjectClass,
    /// Confidence in [0, 1].
    pub conf: f32,
    /// Box left (px).
    pub u0: f32,
    /// Box top (px).
    pub v0: f32,
    /// Box right (px).
    pub u1: f32,
    /// Box bottom (px).
    pub v1: f32,
}

/// One row of `gt.csv` or of a tracks CSV: an object state in the radar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtRow {
    /// Radar frame index.
    pub frame: u64,
    /// Time of the radar frame, ns.
    pub t_ns: u64,
    /// Object or track id.
    pub id: u64,
    /// Class (`Unknown` allowed for tracks).
    pub class: ObjectClass,
    /// x (right), m.
    pub x: f32,
    /// y (forward), m.
    pub y: f32,
    /// vx, m/s.
    pub vx: f32,
    /// vy, m/s.
    pub vy: f32,
}

/// A tracks CSV row has the ground-truth columns.
pub type TrackRow = GtRow;

/// `meta.json`: what produced the recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Producer, e.g. `rcmot sim 0.1.0`.
    pub producer: String,
    /// Scenario name (preset or file).
    pub scenario: String,
    /// Random seed.
    pub seed: u64,
    /// Radar frames in adc.bin.
    pub radar_frames: u64,
    /// Radar frame period, ns.
    pub radar_period_ns: u64,
    /// Camera frames in the time span (including outage frames with no rows).
    pub camera_frames: u64,
    /// Camera frame period, ns.
    pub camera_period_ns: u64,
    /// Image width, px.
    pub image_width: u32,
    /// Image height, px.
    pub image_height: u32,
    /// Wall-clock time of radar frame 0, ns (0 for simulated recordings).
    #[serde(default)]
    pub t0_wall_ns: u64,
    /// Seconds simulated / recorded.
    pub duration_s: f64,
    /// Radar frames of a simulated recording that fall in a scenario radar outage: all zeros
    /// in adc.bin (like a capture whose packets were all lost), ground truth still present.
    /// Absent (empty) for real recordings and recordings made before the field existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub radar_outage_frames: Vec<u64>,
}

/// Paths of a recording directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recording {
    /// The directory.
    pub dir: PathBuf,
    /// `radar.cfg`.
    pub radar_cfg: PathBuf,
    /// `adc.bin`.
    pub adc: PathBuf,
    /// `camera.csv`.
    pub camera_csv: PathBuf,
    /// `gt.csv` (may not exist for real recordings).
    pub gt_csv: PathBuf,
    /// `scenario.toml` (may not exist for real recordings).
    pub scenario: PathBuf,
    /// `meta.json`.
    pub meta: PathBuf,
}

impl Recording {
    /// The paths of a recording in `dir`, without checking them.
    pub fn at(dir: impl AsRef<Path>) -> Self {
        let dir = dir.as_ref().to_path_buf();
        Self {
            radar_cfg: dir.join("radar.cfg"),
            adc: dir.join("adc.bin"),
            camera_csv: dir.join("camera.csv"),
            gt_csv: dir.join("gt.csv"),
            scenario: dir.join("scenario.toml"),
            meta: dir.join("meta.json"),
            dir,
        }
    }

    /// Opens an existing recording: `radar.cfg`, `adc.bin` and `camera.csv` must exist.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let r = Self::at(dir);
        if !r.dir.is_dir() {
            return Err(RecordingError::Io {
                path: r.dir.clone(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "not a directory"),
            });
        }
        for (p, name) in [
            (&r.radar_cfg, "radar.cfg"),
            (&r.adc, "adc.bin"),
            (&r.camera_csv, "camera.csv"),
        ] {
            if !p.is_file() {
                return Err(RecordingError::Missing {
                    dir: r.dir.clone(),
                    file: name,
                });
            }
        }
        Ok(r)
    }

    /// True when the recording has ground truth.
    pub fn has_gt(&self) -> bool {
        self.gt_csv.is_file()
    }

    /// Reads `meta.json`.
    pub fn read_meta(&self) -> Result<Meta, RecordingError> {
        read_meta(&self.meta)
    }
}

/// Reads a `meta.json`.
pub fn read_meta(path: &Path) -> Result<Meta, RecordingError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|source| RecordingError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a `meta.json` (pretty-printed).
pub fn write_meta(path: &Path, meta: &Meta) -> Result<(), RecordingError> {
    let text = serde_json::to_string_pretty(meta).map_err(|source| RecordingError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_text(path, &(text + "\n"))
}

fn read_text(path: &Path) -> Result<String, RecordingError> {
    std::fs::read_to_string(path).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write_text(path: &Path, text: &str) -> Result<(), RecordingError> {
    std::fs::write(path, text).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })
}

struct Rows<'a> {
    path: &'a Path,
    line: usize,
    fields: Vec<&'a str>,
    columns: &'static [&'static str],
}

impl Rows<'_> {
    fn err(&self, col: usize, reason: String) -> RecordingError {
        RecordingError::Field {
            path: self.path.to_path_buf(),
            line: self.line,
            column: self.columns[col],
            reason,
        }
    }

    fn u64(&self, col: usize) -> Result<u64, RecordingError> {
        let s = self.fields[col].trim();
        s.parse()
            .map_err(|_| self.err(col, format!("{s:?} is not a non-negative integer")))
    }

    fn f32(&self, col: usize) -> Result<f32, RecordingError> {
        let s = self.fields[col].trim();
        match s.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.err(col, format!("{s:?} is not a finite number"))),
        }
    }

    fn class(&self, col: usize) -> Result<ObjectClass, RecordingError> {
        let s = self.fields[col].trim();
        ObjectClass::from_name(s).ok_or_else(|| {
            self.err(
                col,
                format!(
                    "unknown class {s:?} (person, bicycle, car, motorcycle, bus, truck, unknown)"
                ),
            )
        })
    }
}

fn parse_csv<T>(
    path: &Path,
    header: &'static str,
    mut row: impl FnMut(&Rows<'_>) -> Result<T, RecordingError>,
) -> Result<Vec<T>, RecordingError> {
    let text = read_text(path)?;
    let columns: &'static [&'static str] = if header == CAMERA_HEADER {
        &["frame", "t_ns", "class", "conf", "u0", "v0", "u1", "v1"]
    } else {
        &["frame", "t_ns", "id", "class", "x", "y", "vx", "vy"]
    };
    let mut lines = text.lines().enumerate();
    let found = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if found.replace(' ', "") != header {
        return Err(RecordingError::Header {
            path: path.to_path_buf(),
            expected: header,
            found: found.to_string(),
        });
    }
    let mut out = Vec::new();
    for (i, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split(',').collect();
        let rows = Rows {
            path,
            line: i + 1,
            fields,
            columns,
        };
        if rows.fields.len() != columns.len() {
            return Err(RecordingError::Field {
                path: path.to_path_buf(),
                line: i + 1,
                column: columns[columns.len().min(rows.fields.len()).saturating_sub(1)],
                reason: format!(
                    "expected {} columns, found {}",
                    columns.len(),
                    rows.fields.len()
                ),
            });
        }
        out.push(row(&rows)?);
    }
    Ok(out)
}

/// Reads `camera.csv`.
pub fn read_camera_csv(path: &Path) -> Result<Vec<CameraRow>, RecordingError> {
    parse_csv(path, CAMERA_HEADER, |r| {
        Ok(CameraRow {
            frame: r.u64(0)?,
            t_ns: r.u64(1)?,
            class: r.class(2)?,
            conf: r.f32(3)?,
            u0: r.f32(4)?,
            v0: r.f32(5)?,
            u1: r.f32(6)?,
            v1: r.f32(7)?,
        })
    })
}

/// Writes `camera.csv` (header + rows; floats with 3 decimals, conf with 4).
pub fn write_camera_csv(path: &Path, rows: &[CameraRow]) -> Result<(), RecordingError> {
    let mut s = String::with_capacity(64 * rows.len() + 64);
    s.push_str(CAMERA_HEADER);
    s.push('\n');
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{:.4},{:.3},{:.3},{:.3},{:.3}",
            r.frame,
            r.t_ns,
            r.class.name(),
            r.conf,
            r.u0,
            r.v0,
            r.u1,
            r.v1
        );
    }
    write_text(path, &s)
}

/// Reads `gt.csv`.
pub fn read_gt_csv(path: &Path) -> Result<Vec<GtRow>, RecordingError> {
    parse_csv(path, GT_HEADER, |r| {
        Ok(GtRow {
            frame: r.u64(0)?,
            t_ns: r.u64(1)?,
            id: r.u64(2)?,
            class: r.class(3)?,
            x: r.f32(4)?,
            y: r.f32(5)?,
            vx: r.f32(6)?,
            vy: r.f32(7)?,
        })
    })
}

/// Writes `gt.csv` (header + rows; metres and m/s with 4 decimals).
pub fn write_gt_csv(path: &Path, rows: &[GtRow]) -> Result<(), RecordingError> {
    write_text(path, &format_gt_rows(rows))
}

/// Formats rows in the `gt.csv` / tracks CSV format (header included). Deterministic.
pub fn format_gt_rows(rows: &[GtRow]) -> String {
    let mut s = String::with_capacity(56 * rows.len() + 64);
    s.push_str(GT_HEADER);
    s.push('\n');
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{:.4},{:.4},{:.4},{:.4}",
            r.frame,
            r.t_ns,
            r.id,
            r.class.name(),
            r.x,
            r.y,
            r.vx,
            r.vy
        );
    }
    s
}

/// Reads a tracks CSV (`frame,t_ns,id,class,x,y,vx,vy`).
pub fn read_tracks_csv(path: &Path) -> Result<Vec<TrackRow>, RecordingError> {
    read_gt_csv(path)
}

/// Writes a tracks CSV (same format as `gt.csv`).
pub fn write_tracks_csv(path: &Path, rows: &[TrackRow]) -> Result<(), RecordingError> {
    write_gt_csv(path, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("camera.csv");
        let rows = vec![
            CameraRow {
                frame: 3,
                t_ns: 100_000_000,
                class: ObjectClass::Person,
                conf: 0.875,
                u0: 10.5,
                v0: 20.25,
                u1: 30.0,
                v1: 90.125,
            },
            CameraRow {
                frame: 4,
                t_ns: 133_333_333,
                class: ObjectClass::Truck,
                conf: 0.5,
                u0: 0.0,
                v0: 0.0,
                u1: 639.0,
                v1: 479.0,
            },
        ];
        write_camera_csv(&p, &rows).unwrap();
        assert_eq!(read_camera_csv(&p).unwrap(), rows);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("gt.csv");
        std::fs::write(
            &p,
            format!("{GT_HEADER}\n0,0,1,car,1,2,3,4\n1,5,2,dog,1,2,3,4\n"),
        )
        .unwrap();
        let e = read_gt_csv(&p).unwrap_err().to_string();
        assert!(
            e.contains("gt.csv:3") && e.contains("class") && e.contains("dog"),
            "{e}"
        );

        std::fs::write(&p, format!("{GT_HEADER}\n0,0,1,car,NaN,2,3,4\n")).unwrap();
        let e = read_gt_csv(&p).unwrap_err().to_string();
        assert!(e.contains(":2") && e.contains("`x`"), "{e}");

        std::fs::write(&p, format!("{GT_HEADER}\n0,0,1,car\n")).unwrap();
        let e = read_gt_csv(&p).unwrap_err().to_string();
        assert!(e.contains("expected 8 columns, found 4"), "{e}");

        std::fs::write(&p, "a,b\n").unwrap();
        assert!(matches!(
            read_gt_csv(&p),
            Err(RecordingError::Header { .. })
        ));
        std::fs::write(&p, "").unwrap();
        assert!(matches!(
            read_gt_csv(&p),
            Err(RecordingError::Header { .. })
        ));
        assert!(matches!(
            read_gt_csv(&d.path().join("none.csv")),
            Err(RecordingError::Io { .. })
        ));
    }

    #[test]
    fn open_checks_required_files() {
        let d = tempfile::tempdir().unwrap();
        let e = Recording::open(d.path()).unwrap_err().to_string();
        assert!(e.contains("radar.cfg"), "{e}");
        for f in ["radar.cfg", "adc.bin", "camera.csv"] {
            std::fs::write(d.path().join(f), "").unwrap();
        }
        let r = Recording::open(d.path()).unwrap();
        assert!(!r.has_gt());
        assert!(Recording::open(d.path().join("nope")).is_err());
    }

    #[test]
    fn meta_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("meta.json");
        let m = Meta {
            producer: "test".into(),
            scenario: "controlled-1".into(),
            seed: 7,
            radar_frames: 300,
            radar_period_ns: 33_333_000,
            camera_frames: 300,
            camera_period_ns: 33_333_333,
            image_width: 640,
            image_height: 480,
            t0_wall_ns: 0,
            duration_s: 10.0,
            radar_outage_frames: vec![],
        };
        write_meta(&p, &m).unwrap();
        assert_eq!(read_meta(&p).unwrap(), m);
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            !text.contains("radar_outage_frames"),
            "empty list left out: {text}"
        );
        let with = Meta {
            radar_outage_frames: vec![90, 91, 92],
            ..m.clone()
        };
        write_meta(&p, &with).unwrap();
        assert_eq!(read_meta(&p).unwrap(), with);
        std::fs::write(&p, "{").unwrap();
        assert!(read_meta(&p).unwrap_err().to_string().contains("meta.json"));
    }

    proptest::proptest! {
        #[test]
        fn reader_never_panics(body in "[0-9a-z,.\\-\n]{0,300}") {
            let d = tempfile::tempdir().unwrap();
            let p = d.path().join("c.csv");
            std::fs::write(&p, format!("{CAMERA_HEADER}\n{body}")).unwrap();
            let _ = read_camera_csv(&p);
            std::fs::write(&p, format!("{GT_HEADER}\n{body}")).unwrap();
            let _ = read_gt_csv(&p);
        }
    }
}
