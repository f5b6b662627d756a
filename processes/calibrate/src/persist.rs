//! `calibration.json`: persisting the current calibration so a restarted process republishes it
//! at once.
//!
//! ```
//! use rcmot_calibrate::persist::{load, save};
//! use shm_types::Calibration;
//! let dir = std::env::temp_dir().join(format!("rcmot-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("calibration.json");
//! let cal = Calibration { epoch: 3, upper: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], ..Default::default() };
//! save(&path, &cal).unwrap();
//! let back = load(&path).unwrap();
//! assert_eq!(back.upper, cal.upper);
//! assert!(back.flags & Calibration::FLAG_FROM_FILE != 0);
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use shm_types::{CalibMode, Calibration};
use std::path::{Path, PathBuf};

/// Version written into the file.
pub const FILE_VERSION: u32 = 1;

/// The JSON form of a [`Calibration`] (everything but the frame header).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// File format version ([`FILE_VERSION`]).
    pub version: u32,
    /// `cartesian` | `polar`.
    pub mode: String,
    /// Up/Down split active.
    pub split: bool,
    /// Split row (px).
    pub split_v_px: f32,
    /// Image height (px).
    pub image_height_px: f32,
    /// Target-from-image homography, upper part (or single), row-major.
    pub upper: [f64; 9],
    /// Target-from-image homography, lower part, row-major.
    pub lower: [f64; 9],
    /// Estimate counter.
    pub epoch: u64,
    /// RANSAC inliers of `upper`.
    pub inliers_upper: u32,
    /// RANSAC inliers of `lower`.
    pub inliers_lower: u32,
    /// Median RadToCam error (px); `null` when unknown (NaN: JSON has no NaN, and serde_json
    /// writes a non-finite float as `null`).
    #[serde(deserialize_with = "nan_if_null")]
    pub reproj_error_px: f32,
    /// Median CamToRad error (m); `null` when unknown.
    #[serde(deserialize_with = "nan_if_null")]
    pub reproj_error_m: f32,
    /// Pairs in the window at estimation time.
    pub window_pairs: u32,
    /// `Calibration::FLAG_*` bits at save time.
    pub flags: u32,
    /// Wall-clock time of saving (ns since the Unix epoch).
    pub saved_wall_ns: u64,
}

/// Reads a float that may be `null` (how serde_json writes NaN) as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    let v: Option<f32> = serde::Deserialize::deserialize(d)?;
    Ok(v.unwrap_or(f32::NAN))
}

/// Largest image height (px) a calibration file may name (the largest image rcmot supports).
pub const MAX_IMAGE_HEIGHT_PX: f32 = crate::pairs::MAX_IMAGE_PX as f32;

impl CalibrationFile {
    /// The file form of `c`.
    pub fn from_calibration(c: &Calibration) -> Self {
        Self {
            version: FILE_VERSION,
            mode: c.calib_mode().name().to_string(),
            split: c.split != 0,
            split_v_px: c.split_v_px,
            image_height_px: c.image_height_px,
            upper: c.upper,
            lower: c.lower,
            epoch: c.epoch,
            inliers_upper: c.inliers_upper,
            inliers_lower: c.inliers_lower,
            reproj_error_px: c.reproj_error_px,
            reproj_error_m: c.reproj_error_m,
            window_pairs: c.window_pairs,
            flags: c.flags & !Calibration::FLAG_FROM_FILE,
            saved_wall_ns: shm_types::wall_ns(),
        }
    }
}

/// Why saving failed.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    /// The calibration has no estimate (epoch 0) or a non-finite matrix.
    #[error("refusing to save an invalid calibration to {0}")]
    Invalid(PathBuf),
    /// Writing the temporary file or renaming it failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The target path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Serialisation failed (not expected).
    #[error("serialising calibration for {path}: {source}")]
    Json {
        /// The target path.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

/// Why loading failed.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// Reading the file failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid JSON of the expected shape (the message names line and column).
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause (with line/column).
        source: serde_json::Error,
    },
    /// A field has an invalid value.
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

fn valid_matrix(m: &[f64; 9]) -> bool {
    m.iter().all(|x| x.is_finite()) && m.iter().any(|x| *x != 0.0)
}

/// Writes `c` to `path` atomically (temporary file + rename).
pub fn save(path: &Path, c: &Calibration) -> Result<(), SaveError> {
    if !c.is_valid() || !valid_matrix(&c.upper) || (c.split != 0 && !valid_matrix(&c.lower)) {
        return Err(SaveError::Invalid(path.to_path_buf()));
    }
    let text =
        serde_json::to_string_pretty(&CalibrationFile::from_calibration(c)).map_err(|source| {
            SaveError::Json {
                path: path.to_path_buf(),
                source,
            }
        })?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let io = |source| SaveError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, text + "\n").map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        SaveError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Parses the JSON text of a calibration file (`path` is only used in errors).
pub fn parse(path: &Path, text: &str) -> Result<Calibration, LoadError> {
    let f: CalibrationFile = serde_json::from_str(text).map_err(|source| LoadError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    let field = |field, reason: String| LoadError::Field {
        path: path.to_path_buf(),
        field,
        reason,
    };
    if f.version != FILE_VERSION {
        return Err(field(
            "version",
            format!("{} is not supported (expected {FILE_VERSION})", f.version),
        ));
    }
    let mode = match f.mode.as_str() {
        "cartesian" => CalibMode::Cartesian,
        "polar" => CalibMode::Polar,
        other => {
            return Err(field(
                "mode",
                format!("`{other}` is not `cartesian` or `polar`"),
            ));
        }
    };
    if f.epoch == 0 {
        return Err(field("epoch", "0 means never estimated".into()));
    }
    if !valid_matrix(&f.upper) {
        return Err(field("upper", "matrix is zero or not finite".into()));
    }
    if f.split && !valid_matrix(&f.lower) {
        return Err(field("lower", "matrix is zero or not finite".into()));
    }
    if !(f.image_height_px.is_finite() && (0.0..=MAX_IMAGE_HEIGHT_PX).contains(&f.image_height_px))
    {
        return Err(field(
            "image_height_px",
            format!("{} is not in [0, {MAX_IMAGE_HEIGHT_PX}]", f.image_height_px),
        ));
    }
    if f.split && !(f.split_v_px.is_finite() && (0.0..=MAX_IMAGE_HEIGHT_PX).contains(&f.split_v_px))
    {
        return Err(field(
            "split_v_px",
            format!("{} is not a valid row", f.split_v_px),
        ));
    }
    for (name, v) in [
        ("reproj_error_px", f.reproj_error_px),
        ("reproj_error_m", f.reproj_error_m),
    ] {
        if v < 0.0 || v == f32::INFINITY {
            return Err(field(name, format!("{v} is not an error ≥ 0 (or null)")));
        }
    }
    Ok(Calibration {
        epoch: f.epoch,
        mode: mode as u32,
        split: f.split as u32,
        split_v_px: f.split_v_px,
        image_height_px: f.image_height_px,
        upper: f.upper,
        lower: if f.split { f.lower } else { f.upper },
        inliers_upper: f.inliers_upper,
        inliers_lower: f.inliers_lower,
        reproj_error_px: f.reproj_error_px,
        reproj_error_m: f.reproj_error_m,
        window_pairs: f.window_pairs,
        flags: f.flags | Calibration::FLAG_FROM_FILE,
        ..Default::default()
    })
}

/// Reads a calibration file; the result carries `FLAG_FROM_FILE`.
pub fn load(path: &Path) -> Result<Calibration, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(path, &text)
}

/// Like [`load`], but a missing file is `Ok(None)` (first start).
pub fn load_if_exists(path: &Path) -> Result<Option<Calibration>, LoadError> {
    match std::fs::read_to_string(path) {
        Ok(text) => parse(path, &text).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(LoadError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("calibration.json");
        let c = Calibration {
            epoch: 7,
            mode: CalibMode::Polar as u32,
            split: 1,
            split_v_px: 320.0,
            image_height_px: 480.0,
            upper: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 1.0],
            lower: [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0],
            inliers_upper: 40,
            inliers_lower: 30,
            reproj_error_px: 2.5,
            reproj_error_m: 0.3,
            window_pairs: 900,
            flags: Calibration::FLAG_REESTIMATED,
            ..Default::default()
        };
        save(&p, &c).unwrap();
        let b = load(&p).unwrap();
        assert_eq!(b.upper, c.upper);
        assert_eq!(b.lower, c.lower);
        assert_eq!(b.calib_mode(), CalibMode::Polar);
        assert_eq!(
            b.flags,
            Calibration::FLAG_REESTIMATED | Calibration::FLAG_FROM_FILE
        );
        assert_eq!(b.epoch, 7);
        assert!(
            load_if_exists(&dir.path().join("missing.json"))
                .unwrap()
                .is_none()
        );

        assert!(save(&p, &Calibration::default()).is_err());
        let text = std::fs::read_to_string(&p).unwrap();
        let bad = text.replace("\"polar\"", "\"spherical\"");
        let e = parse(&p, &bad).unwrap_err().to_string();
        assert!(e.contains("mode") && e.contains("calibration.json"), "{e}");
        let e = parse(&p, "{\"version\": 1,\n \"bogus\": 2}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line"), "{e}");
        let bad = text.replace("\"epoch\": 7", "\"epoch\": 0");
        assert!(parse(&p, &bad).unwrap_err().to_string().contains("epoch"));
        let bad = text.replace("\"image_height_px\": 480.0", "\"image_height_px\": -1.0");
        let e = parse(&p, &bad).unwrap_err().to_string();
        assert!(e.contains("field `image_height_px`"), "{e}");
        let bad = text.replace("\"split_v_px\": 320.0", "\"split_v_px\": 1e30");
        assert!(
            parse(&p, &bad)
                .unwrap_err()
                .to_string()
                .contains("split_v_px")
        );
    }

    /// Fuzz finding: a calibration whose median error is NaN (an estimate without an error
    /// sample) was saved with `"reproj_error_px": null` and then refused at load ("invalid
    /// type: null, expected f32"), so a restarted calibrator lost its calibration.
    #[test]
    fn a_saved_calibration_with_an_unknown_error_loads_again() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("calibration.json");
        let c = Calibration {
            epoch: 1,
            upper: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            image_height_px: 480.0,
            reproj_error_px: f32::NAN,
            reproj_error_m: f32::NAN,
            ..Default::default()
        };
        save(&p, &c).unwrap();
        let b = load(&p).unwrap();
        assert!(b.reproj_error_px.is_nan() && b.reproj_error_m.is_nan());
        assert_eq!(b.upper, c.upper);
    }

    fn valid_text() -> String {
        let c = Calibration {
            epoch: 2,
            split: 1,
            split_v_px: 320.0,
            image_height_px: 480.0,
            upper: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 1.0],
            lower: [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        serde_json::to_string_pretty(&CalibrationFile::from_calibration(&c)).unwrap()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000),
        ))]
        /// Arbitrary bytes, a valid file with one byte changed, or one value replaced: a clear
        /// error or a calibration that satisfies every documented check.
        #[test]
        fn parse_gives_an_error_or_a_checked_calibration(
            bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..300),
            pos in 0usize..2000,
            byte in proptest::num::u8::ANY,
            value in "[-+0-9.eE]{1,24}|null|true|\"[a-z]{0,8}\"",
        ) {
            let p = Path::new("calibration.json");
            let check = |r: Result<Calibration, LoadError>| {
                if let Ok(c) = r {
                    assert!(c.epoch > 0 && c.upper.iter().all(|x| x.is_finite()));
                    assert!(c.image_height_px.is_finite() && c.split_v_px.is_finite());
                }
            };
            check(parse(p, &String::from_utf8_lossy(&bytes)));
            let text = valid_text();
            let mut b = text.clone().into_bytes();
            let k = pos % b.len();
            b[k] = byte;
            check(parse(p, &String::from_utf8_lossy(&b)));
            let lines: Vec<&str> = text.lines().collect();
            let k = pos % lines.len();
            let mutated: Vec<String> = lines.iter().enumerate().map(|(i, l)| match l.split_once(": ") {
                Some((key, rest)) if i == k && !rest.ends_with('[') => {
                    let comma = if rest.ends_with(',') { "," } else { "" };
                    format!("{key}: {value}{comma}")
                }
                _ => (*l).to_owned(),
            }).collect();
            check(parse(p, &mutated.join("\n")));
        }
    }
}
