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

/// Largest CSV or `meta.json` file the readers accept (bytes; an hour of 30 fps camera
/// detections with 20 boxes a frame is about 110 MB).
pub const MAX_FILE_BYTES: u64 = 1 << 30;
/// Largest box coordinate magnitude in `camera.csv` (px; images are at most 16384 px a side,
/// boxes may reach somewhat beyond the image).
pub const MAX_BOX_PX: f32 = 65_536.0;
/// Largest step of `t_ns` from one camera frame to the next in `camera.csv` (ns, 60 s): a longer
/// gap is a broken timestamp (e.g. `t_ns = 1e18` among scenario times), not an outage.
pub const MAX_T_JUMP_NS: u64 = 60_000_000_000;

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
    /// A `meta.json` value makes no sense.
    #[error("{path}: {field}: {reason}")]
    Meta {
        /// The file.
        path: PathBuf,
        /// The field.
        field: &'static str,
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

/// The rows of one published track list under `frame` (its time = the list's update time).
pub fn track_rows(frame: u64, tracks: &shm_types::Tracks) -> impl Iterator<Item = TrackRow> + '_ {
    tracks.as_slice().iter().map(move |tr| TrackRow {
        frame,
        t_ns: tracks.t_update_ns,
        id: tr.id,
        class: ObjectClass::from_u8(tr.class),
        x: tr.x_m,
        y: tr.y_m,
        vx: tr.vx_mps,
        vy: tr.vy_mps,
    })
}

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

/// The radar frame clock of a recording: radar frame `i` is at `t0_ns + i·period_ns`. A track
/// list's `frame` column is the radar frame nearest its time, as `rcmot replay` writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameClock {
    /// Time of radar frame 0 (`meta.json`'s `t0_wall_ns`), ns.
    pub t0_ns: u64,
    /// Radar frame period, ns (≥ 1).
    pub period_ns: u64,
}

impl FrameClock {
    /// The clock of a recording's `meta.json`.
    pub fn of(meta: &Meta) -> Self {
        Self {
            t0_ns: meta.t0_wall_ns,
            period_ns: meta.radar_period_ns.max(1),
        }
    }

    /// The radar frame nearest `t_ns` (frame 0 for times before it).
    pub fn frame_of(&self, t_ns: u64) -> u64 {
        let p = self.period_ns.max(1);
        (t_ns.saturating_sub(self.t0_ns) + p / 2) / p
    }
}

/// Keeps the last item of each frame of a time-ordered stream: [`push`](Self::push) returns
/// the previous frame's last item once a later frame begins, [`finish`](Self::finish) the
/// held one. How a tracks CSV gets one list per radar frame when a tracker also publishes on
/// camera-only steps ([`TrackListFrames`]).
#[derive(Debug, Clone, Default)]
pub struct LastPerFrame<T> {
    held: Option<(u64, T)>,
}

impl<T> LastPerFrame<T> {
    /// An empty holder.
    pub fn new() -> Self {
        Self { held: None }
    }

    /// `item` of `frame`; returns the finished frame it closes, if any.
    pub fn push(&mut self, frame: u64, item: T) -> Option<(u64, T)> {
        match self.held.replace((frame, item)) {
            Some((f, prev)) if f != frame => Some((f, prev)),
            _ => None,
        }
    }

    /// The held frame (end of the stream).
    pub fn finish(&mut self) -> Option<(u64, T)> {
        self.held.take()
    }
}

/// How a run numbers the track lists of its tracks CSV (the supervisor's lockstep log, `rcmot
/// eval` on an MCAP file): with the recording's [`FrameClock`] the `frame` column is the radar
/// frame nearest each list's time and a frame's last list stands for it (as `rcmot replay`
/// writes it); without one every list is written under the `seq` of the frame that drove it
/// (a real-time run).
#[derive(Debug, Clone, Default)]
pub struct TrackListFrames {
    clock: Option<FrameClock>,
    held: LastPerFrame<shm_types::Tracks>,
}

impl TrackListFrames {
    /// Numbering by `clock`, or by each list's driving frame without one.
    pub fn new(clock: Option<FrameClock>) -> Self {
        Self {
            clock,
            held: LastPerFrame::new(),
        }
    }

    /// The next list `t`; returns the list to write now with its frame, if any.
    pub fn push(&mut self, t: &shm_types::Tracks) -> Option<(u64, shm_types::Tracks)> {
        match self.clock {
            Some(c) => self.held.push(c.frame_of(t.t_update_ns), *t),
            None => Some((t.frame.seq, *t)),
        }
    }

    /// The held list (end of the stream).
    pub fn finish(&mut self) -> Option<(u64, shm_types::Tracks)> {
        self.held.finish()
    }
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

/// Reads a `meta.json` ([`parse_meta`]).
pub fn read_meta(path: &Path) -> Result<Meta, RecordingError> {
    parse_meta(&read_text(path)?, path)
}

/// Parses the text of a `meta.json` (`path` names it in errors).
/// Besides the JSON shape: `duration_s` finite and ≥ 0, image edges ≤ 16384 px, no more outage
/// frames than radar frames.
pub fn parse_meta(text: &str, path: &Path) -> Result<Meta, RecordingError> {
    let m: Meta = serde_json::from_str(text).map_err(|source| RecordingError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |field, reason: String| RecordingError::Meta {
        path: path.to_path_buf(),
        field,
        reason,
    };
    if !(m.duration_s.is_finite() && m.duration_s >= 0.0) {
        return Err(bad(
            "duration_s",
            format!("{} is not a finite number ≥ 0", m.duration_s),
        ));
    }
    for (field, v) in [
        ("image_width", m.image_width),
        ("image_height", m.image_height),
    ] {
        if v > 16_384 {
            return Err(bad(field, format!("{v} px is more than 16384")));
        }
    }
    if m.radar_outage_frames.len() as u64 > m.radar_frames {
        return Err(bad(
            "radar_outage_frames",
            format!(
                "{} outage frames but only {} radar frames",
                m.radar_outage_frames.len(),
                m.radar_frames
            ),
        ));
    }
    Ok(m)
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
    let io = |source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{len} bytes, more than the {MAX_FILE_BYTES} bytes a recording file may have"),
        )));
    }
    std::fs::read_to_string(path).map_err(io)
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
    text: &str,
    header: &'static str,
    mut row: impl FnMut(&Rows<'_>) -> Result<T, RecordingError>,
) -> Result<Vec<T>, RecordingError> {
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

/// Reads `camera.csv` ([`parse_camera_csv`]).
pub fn read_camera_csv(path: &Path) -> Result<Vec<CameraRow>, RecordingError> {
    parse_camera_csv(&read_text(path)?, path)
}

/// Parses the text of a `camera.csv` (`path` names it in errors). Besides the format, each row
/// is checked, and an error names its line: finite numbers, `conf` in [0, 1], a box with
/// `u0 ≤ u1`, `v0 ≤ v1` and every coordinate within ±[`MAX_BOX_PX`]; rows ordered by frame (the
/// rows of one frame together, one `t_ns` per frame), `t_ns` never going backwards and never
/// jumping more than [`MAX_T_JUMP_NS`] from one frame to the next. Replay and the live CSV
/// source read the same rows in the same order.
pub fn parse_camera_csv(text: &str, path: &Path) -> Result<Vec<CameraRow>, RecordingError> {
    let mut prev: Option<CameraRow> = None;
    parse_csv(path, text, CAMERA_HEADER, |r| {
        let row = CameraRow {
            frame: r.u64(0)?,
            t_ns: r.u64(1)?,
            class: r.class(2)?,
            conf: r.f32(3)?,
            u0: r.f32(4)?,
            v0: r.f32(5)?,
            u1: r.f32(6)?,
            v1: r.f32(7)?,
        };
        if !(0.0..=1.0).contains(&row.conf) {
            return Err(r.err(3, format!("{} is not in [0, 1]", row.conf)));
        }
        for (col, v) in [(4, row.u0), (5, row.v0), (6, row.u1), (7, row.v1)] {
            if v.abs() > MAX_BOX_PX {
                return Err(r.err(col, format!("{v} px is beyond ±{MAX_BOX_PX} px")));
            }
        }
        if row.u1 < row.u0 {
            return Err(r.err(6, format!("u1 {} is left of u0 {}", row.u1, row.u0)));
        }
        if row.v1 < row.v0 {
            return Err(r.err(7, format!("v1 {} is above v0 {}", row.v1, row.v0)));
        }
        if let Some(p) = prev {
            if row.frame < p.frame {
                return Err(r.err(
                    0,
                    format!(
                        "frame {} after frame {}: rows must be ordered by frame",
                        row.frame, p.frame
                    ),
                ));
            }
            if row.frame == p.frame && row.t_ns != p.t_ns {
                return Err(r.err(
                    1,
                    format!(
                        "{} differs from {} of the previous row of frame {}",
                        row.t_ns, p.t_ns, row.frame
                    ),
                ));
            }
            if row.t_ns < p.t_ns {
                return Err(r.err(
                    1,
                    format!("{} goes backwards (previous frame at {})", row.t_ns, p.t_ns),
                ));
            }
            if row.t_ns - p.t_ns > MAX_T_JUMP_NS {
                return Err(r.err(
                    1,
                    format!(
                        "{} jumps {:.1} s after the previous frame at {} (at most {} s)",
                        row.t_ns,
                        (row.t_ns - p.t_ns) as f64 * 1e-9,
                        p.t_ns,
                        MAX_T_JUMP_NS / 1_000_000_000
                    ),
                ));
            }
        }
        prev = Some(row);
        Ok(row)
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

/// Reads `gt.csv` ([`parse_gt_csv`]).
pub fn read_gt_csv(path: &Path) -> Result<Vec<GtRow>, RecordingError> {
    parse_gt_csv(&read_text(path)?, path)
}

/// Parses the text of a `gt.csv` or tracks CSV (`path` names it in errors).
pub fn parse_gt_csv(text: &str, path: &Path) -> Result<Vec<GtRow>, RecordingError> {
    parse_csv(path, text, GT_HEADER, |r| {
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
    fn frame_clock_and_last_per_frame() {
        let c = FrameClock {
            t0_ns: 1_000,
            period_ns: 100,
        };
        assert_eq!(
            [0, 1_000, 1_049, 1_050, 1_340].map(|t| c.frame_of(t)),
            [0, 0, 0, 1, 3]
        );
        let mut l = LastPerFrame::new();
        let mut out: Vec<_> = [(0, 'a'), (0, 'b'), (1, 'c'), (3, 'd'), (3, 'e')]
            .into_iter()
            .filter_map(|(f, x)| l.push(f, x))
            .collect();
        out.extend(l.finish());
        assert_eq!(out, [(0, 'b'), (1, 'c'), (3, 'e')]);
    }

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

    fn camera(body: &str) -> Result<Vec<CameraRow>, RecordingError> {
        parse_camera_csv(&format!("{CAMERA_HEADER}\n{body}"), Path::new("camera.csv"))
    }

    #[test]
    fn camera_rows_that_make_no_sense_are_refused_with_the_line() {
        // Issue 14: a camera.csv with one `t_ns = 1e18` was accepted; camera_detect then
        // published 3 frames and waited (forever, in realtime pacing) for the next one.
        let ok =
            "0,0,car,0.9,10,20,30,40\n0,0,person,0.8,50,60,70,80\n1,33333333,car,0.9,10,20,30,40\n";
        assert_eq!(camera(ok).unwrap().len(), 3);
        for (body, want) in [
            (
                "0,0,car,0.9,10,20,30,40\n1,1000000000000000000,car,0.9,10,20,30,40\n",
                "camera.csv:3: column `t_ns`: 1000000000000000000 jumps",
            ),
            (
                "1,33333333,car,0.9,10,20,30,40\n0,0,car,0.9,10,20,30,40\n",
                "camera.csv:3: column `frame`: frame 0 after frame 1: rows must be ordered by frame",
            ),
            (
                "0,50,car,0.9,10,20,30,40\n1,10,car,0.9,10,20,30,40\n",
                "camera.csv:3: column `t_ns`: 10 goes backwards",
            ),
            (
                "0,50,car,0.9,10,20,30,40\n0,60,car,0.9,10,20,30,40\n",
                "camera.csv:3: column `t_ns`: 60 differs from 50",
            ),
            (
                "0,0,car,inf,10,20,30,40\n",
                "camera.csv:2: column `conf`: \"inf\" is not a finite number",
            ),
            (
                "0,0,car,1.5,10,20,30,40\n",
                "camera.csv:2: column `conf`: 1.5 is not in [0, 1]",
            ),
            (
                "0,0,car,0.5,NaN,20,30,40\n",
                "camera.csv:2: column `u0`: \"NaN\" is not a finite number",
            ),
            (
                "0,0,car,0.5,10,20,1e7,40\n",
                "camera.csv:2: column `u1`: 10000000 px is beyond",
            ),
            (
                "0,0,car,0.5,30,20,10,40\n",
                "camera.csv:2: column `u1`: u1 10 is left of u0 30",
            ),
            (
                "0,0,car,0.5,10,40,30,20\n",
                "camera.csv:2: column `v1`: v1 20 is above v0 40",
            ),
        ] {
            let e = camera(body).unwrap_err().to_string();
            assert!(e.starts_with(want), "{body:?}: {e}");
        }
    }

    #[test]
    fn meta_values_that_make_no_sense_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("meta.json");
        let m = Meta {
            producer: "t".into(),
            scenario: "s".into(),
            seed: 1,
            radar_frames: 2,
            radar_period_ns: 1,
            camera_frames: 2,
            camera_period_ns: 1,
            image_width: 640,
            image_height: 480,
            t0_wall_ns: 0,
            duration_s: 1.0,
            radar_outage_frames: vec![0, 1, 2],
        };
        write_meta(&p, &m).unwrap();
        let e = read_meta(&p).unwrap_err().to_string();
        assert!(
            e.contains("radar_outage_frames: 3 outage frames but only 2"),
            "{e}"
        );
        write_meta(
            &p,
            &Meta {
                image_width: 100_000,
                radar_outage_frames: vec![],
                ..m
            },
        )
        .unwrap();
        assert!(
            read_meta(&p)
                .unwrap_err()
                .to_string()
                .contains("image_width")
        );
    }

    /// A valid camera.csv / gt.csv body of `n` frames.
    fn valid_bodies(n: u64) -> (String, String) {
        let mut cam = String::new();
        let mut gt = String::new();
        for k in 0..n {
            let t = k * 33_333_333;
            cam.push_str(&format!(
                "{k},{t},car,0.9,{}.5,20,{}.5,90\n",
                10 + k,
                40 + k
            ));
            gt.push_str(&format!("{k},{t},1,car,{}.25,10,0.5,-1\n", k as f32 * 0.1));
        }
        (cam, gt)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000),
        ))]
        /// Arbitrary text after the header: an error, or rows that pass every documented check.
        #[test]
        fn arbitrary_rows_give_an_error_or_checked_rows(body in "[0-9a-z,.\\-+\n]{0,300}") {
            if let Ok(rows) = camera(&body) {
                for w in rows.windows(2) {
                    proptest::prop_assert!(w[1].frame >= w[0].frame && w[1].t_ns >= w[0].t_ns);
                }
                for r in &rows {
                    proptest::prop_assert!((0.0..=1.0).contains(&r.conf) && r.u0 <= r.u1 && r.v0 <= r.v1);
                }
            }
            let _ = parse_gt_csv(&format!("{GT_HEADER}\n{body}"), Path::new("gt.csv"));
        }

        /// Arbitrary bytes, header included.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = parse_camera_csv(&text, Path::new("c.csv"));
            let _ = parse_gt_csv(&text, Path::new("g.csv"));
            let _ = parse_meta(&text, Path::new("m.json"));
        }

        /// A valid file with one field replaced by arbitrary text, or one byte changed.
        #[test]
        fn mutated_valid_files_never_panic(
            line in 0usize..10,
            col in 0usize..8,
            field in "[-+0-9a-zA-Z.eE]{0,22}",
            pos in 0usize..1000,
            byte in proptest::num::u8::ANY,
        ) {
            let (cam, gt) = valid_bodies(10);
            for (header, body) in [(CAMERA_HEADER, &cam), (GT_HEADER, &gt)] {
                let mut lines: Vec<String> = body.lines().map(str::to_owned).collect();
                let mut f: Vec<String> = lines[line].split(',').map(str::to_owned).collect();
                f[col] = field.clone();
                lines[line] = f.join(",");
                let text = format!("{header}\n{}\n", lines.join("\n"));
                let _ = parse_camera_csv(&text, Path::new("c.csv"));
                let _ = parse_gt_csv(&text, Path::new("g.csv"));
                let mut bytes = format!("{header}\n{body}").into_bytes();
                let k = pos % bytes.len();
                bytes[k] = byte;
                let text = String::from_utf8_lossy(&bytes);
                let _ = parse_camera_csv(&text, Path::new("c.csv"));
                let _ = parse_gt_csv(&text, Path::new("g.csv"));
            }
            let meta = serde_json::to_string(&Meta {
                producer: "p".into(), scenario: "s".into(), seed: 1, radar_frames: 9,
                radar_period_ns: 1, camera_frames: 9, camera_period_ns: 1, image_width: 640,
                image_height: 480, t0_wall_ns: 0, duration_s: 1.0, radar_outage_frames: vec![1],
            }).unwrap();
            let mut bytes = meta.into_bytes();
            let k = pos % bytes.len();
            bytes[k] = byte;
            let _ = parse_meta(&String::from_utf8_lossy(&bytes), Path::new("m.json"));
        }
    }
}
