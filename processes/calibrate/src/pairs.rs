//! The point-pairs CSV of `rcmot calibrate --pairs`: `u,v,x,y` (image px ↔ radar ground m) or
//! `u,v,range_m,azimuth_rad` (polar), an optional header naming the columns, `#` comments.
//!
//! Every pair is checked before any fit: finite values, the image point inside the image
//! (`0 ≤ u < width`, `0 ≤ v < height`; without a known image size inside the largest image rcmot
//! supports, [`MAX_IMAGE_PX`]), the radar point within [`MAX_RADAR_M`]. An error names the file
//! and the 1-based line.
//!
//! ```
//! use rcmot_calibrate::pairs::{parse_pairs, PairsError};
//! let text = "u,v,x,y\n100,400,-1.0,8.0\n300,300,0.5,12.0\n";
//! let p = parse_pairs(text, "pairs.csv", false, Some((640, 480))).unwrap();
//! assert_eq!(p.pairs.len(), 2);
//! assert!(!p.polar);
//! let e = parse_pairs("1e7,1e7,1,2\n", "pairs.csv", false, Some((640, 480))).unwrap_err();
//! assert!(matches!(e, PairsError::OutsideImage { line: 1, .. }));
//! ```

use crate::PairSample;

/// Largest image edge (px) rcmot accepts anywhere (the simulator's camera has the same limit).
pub const MAX_IMAGE_PX: u32 = 16_384;
/// Largest radar coordinate or range (m) a pair may have.
pub const MAX_RADAR_M: f64 = 10_000.0;

/// Errors of [`parse_pairs`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PairsError {
    /// A line has fewer than four columns.
    #[error("{origin}:{line}: expected 4 columns u,v,x,y, got {found}")]
    Columns {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A value is not a number (only the first data line may be a header).
    #[error("{origin}:{line}: column {column}: `{text}` is not a number")]
    NotANumber {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The text found.
        text: String,
    },
    /// A value is NaN or infinite.
    #[error("{origin}:{line}: column {column}: non-finite value {value}")]
    NonFinite {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The value.
        value: f64,
    },
    /// The image point lies outside the image.
    #[error("{origin}:{line}: image point (u {u}, v {v}) outside the {width}×{height} px image")]
    OutsideImage {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// u (px).
        u: f64,
        /// v (px).
        v: f64,
        /// Image width (px): the given one, or [`MAX_IMAGE_PX`] when none was given.
        width: u32,
        /// Image height (px).
        height: u32,
    },
    /// The radar point is implausible (beyond [`MAX_RADAR_M`], or a negative range).
    #[error("{origin}:{line}: radar point {what}")]
    RadarPoint {
        /// The file.
        origin: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// The image size given is zero or beyond [`MAX_IMAGE_PX`].
    #[error("{origin}: image size {width}×{height} px: each edge must be in 1..={MAX_IMAGE_PX}")]
    ImageSize {
        /// The file.
        origin: String,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
    },
    /// No data line.
    #[error("{origin}: no pairs")]
    Empty {
        /// The file.
        origin: String,
    },
}

/// A parsed pairs file.
#[derive(Debug, Clone, PartialEq)]
pub struct Pairs {
    /// The pairs (both planes filled in).
    pub pairs: Vec<PairSample>,
    /// True when the file is polar (`range…` header, or asked for without a header).
    pub polar: bool,
    /// The image size: the one given, else from the data (max u + 1, max v + 1), never beyond
    /// [`MAX_IMAGE_PX`].
    pub image_size: (u32, u32),
}

/// Parses a pairs CSV. `polar` is the plane when the file has no header; `image` the image size
/// when known (command line or calibration config; see [`parse_pairs_sized`] to give one edge).
/// See the module docs for the checks.
pub fn parse_pairs(
    text: &str,
    origin: &str,
    polar: bool,
    image: Option<(u32, u32)>,
) -> Result<Pairs, PairsError> {
    let (w, h) = image.unzip();
    parse_pairs_sized(text, origin, polar, w, h)
}

/// [`parse_pairs`] with the image width and height each known or not; an unknown edge is
/// bounded by [`MAX_IMAGE_PX`] and taken from the data.
pub fn parse_pairs_sized(
    text: &str,
    origin: &str,
    polar: bool,
    width: Option<u32>,
    height: Option<u32>,
) -> Result<Pairs, PairsError> {
    let (w, h) = (
        width.unwrap_or(MAX_IMAGE_PX),
        height.unwrap_or(MAX_IMAGE_PX),
    );
    if w == 0 || h == 0 || w > MAX_IMAGE_PX || h > MAX_IMAGE_PX {
        return Err(PairsError::ImageSize {
            origin: origin.to_owned(),
            width: w,
            height: h,
        });
    }
    let mut out = Vec::new();
    let mut polar = polar;
    let mut seen_line = false;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first = !seen_line;
        seen_line = true;
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() < 4 {
            return Err(PairsError::Columns {
                origin: origin.to_owned(),
                line: line_no,
                found: f.len(),
            });
        }
        let mut n = [0f64; 4];
        let mut bad = None;
        for (k, s) in f[..4].iter().enumerate() {
            match s.parse::<f64>() {
                Ok(v) => n[k] = v,
                Err(_) => {
                    bad = Some(k);
                    break;
                }
            }
        }
        if let Some(k) = bad {
            if first {
                // Header: column names decide the plane.
                if f.iter().any(|c| c.starts_with("range")) {
                    polar = true;
                } else if f.contains(&"x") {
                    polar = false;
                }
                continue;
            }
            return Err(PairsError::NotANumber {
                origin: origin.to_owned(),
                line: line_no,
                column: k + 1,
                text: f[k].chars().take(40).collect(),
            });
        }
        if let Some(k) = n.iter().position(|x| !x.is_finite()) {
            return Err(PairsError::NonFinite {
                origin: origin.to_owned(),
                line: line_no,
                column: k + 1,
                value: n[k],
            });
        }
        let (u, v) = (n[0], n[1]);
        if !(u >= 0.0 && v >= 0.0 && u < f64::from(w) && v < f64::from(h)) {
            return Err(PairsError::OutsideImage {
                origin: origin.to_owned(),
                line: line_no,
                u,
                v,
                width: w,
                height: h,
            });
        }
        let radar_err = |what: String| PairsError::RadarPoint {
            origin: origin.to_owned(),
            line: line_no,
            what,
        };
        let (x, y, r, az) = if polar {
            if !(0.0..=MAX_RADAR_M).contains(&n[2]) {
                return Err(radar_err(format!(
                    "range {} m outside [0, {MAX_RADAR_M}]",
                    n[2]
                )));
            }
            if n[3].abs() > std::f64::consts::PI {
                return Err(radar_err(format!("azimuth {} rad outside [-π, π]", n[3])));
            }
            (n[2] * n[3].sin(), n[2] * n[3].cos(), n[2], n[3])
        } else {
            if n[2].abs() > MAX_RADAR_M || n[3].abs() > MAX_RADAR_M {
                return Err(radar_err(format!(
                    "(x {}, y {}) m beyond ±{MAX_RADAR_M} m",
                    n[2], n[3]
                )));
            }
            (n[2], n[3], n[2].hypot(n[3]), n[2].atan2(n[3]))
        };
        out.push(PairSample {
            t_ns: 0,
            u: u as f32,
            v: v as f32,
            x_m: x as f32,
            y_m: y as f32,
            range_m: r as f32,
            azimuth_rad: az as f32,
            score: 1.0,
            class: 0,
        });
    }
    if out.is_empty() {
        return Err(PairsError::Empty {
            origin: origin.to_owned(),
        });
    }
    // Every u, v is below its bound (checked above), so the casts cannot saturate.
    let image_size = (
        width.unwrap_or_else(|| {
            let max_u = out.iter().map(|p| p.u).fold(0.0f32, f32::max);
            (max_u.ceil() as u32 + 1).min(MAX_IMAGE_PX)
        }),
        height.unwrap_or_else(|| {
            let max_v = out.iter().map(|p| p.v).fold(0.0f32, f32::max);
            (max_v.ceil() as u32 + 1).min(MAX_IMAGE_PX)
        }),
    );
    Ok(Pairs {
        pairs: out,
        polar,
        image_size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(n: usize) -> String {
        let mut s = String::from("u,v,x,y\n");
        for i in 0..n {
            let (x, y) = (-3.0 + 0.1 * i as f64, 6.0 + (i % 10) as f64);
            let (u, v) = (320.0 + 400.0 * x / y, 180.0 + 800.0 / y);
            s.push_str(&format!("{u:.3},{v:.3},{x:.3},{y:.3}\n"));
        }
        s
    }

    #[test]
    fn a_pair_outside_the_image_is_refused_with_its_line() {
        // Issue 14: 60 good pairs and one at u = v = 1e7 aborted `rcmot calibrate --pairs`.
        let mut text = good(60);
        text.push_str("1e7,1e7,1.0,10.0\n");
        let e = parse_pairs(&text, "p.csv", false, Some((640, 480))).unwrap_err();
        assert_eq!(
            e.to_string(),
            "p.csv:62: image point (u 10000000, v 10000000) outside the 640×480 px image"
        );
        // Without an image size the bound is the largest supported image.
        let e = parse_pairs(&text, "p.csv", false, None).unwrap_err();
        assert!(
            matches!(
                e,
                PairsError::OutsideImage {
                    line: 62,
                    width: MAX_IMAGE_PX,
                    ..
                }
            ),
            "{e}"
        );
        let p = parse_pairs(&good(60), "p.csv", false, None).unwrap();
        assert_eq!(p.pairs.len(), 60);
        assert!(
            p.image_size.0 <= 640 && p.image_size.1 <= 480,
            "{:?}",
            p.image_size
        );
    }

    #[test]
    fn non_finite_and_malformed_values_name_line_and_column() {
        for (text, want) in [
            ("1,2,NaN,4\n", "p.csv:1: column 3: non-finite value NaN"),
            ("1,2,3,inf\n", "p.csv:1: column 4: non-finite value inf"),
            (
                "u,v,x,y\n1,2,3,4\n1,zz,3,4\n",
                "p.csv:3: column 2: `zz` is not a number",
            ),
            ("1,2,3\n", "p.csv:1: expected 4 columns u,v,x,y, got 3"),
            (
                "-1,2,3,4\n",
                "p.csv:1: image point (u -1, v 2) outside the 640×480 px image",
            ),
            (
                "1,2,3,1e9\n",
                "p.csv:1: radar point (x 3, y 1000000000) m beyond ±10000 m",
            ),
            (
                "u,v,range_m,azimuth_rad\n1,2,-3,0\n",
                "p.csv:2: radar point range -3 m outside [0, 10000]",
            ),
            ("# only a comment\n", "p.csv: no pairs"),
        ] {
            let e = parse_pairs(text, "p.csv", false, Some((640, 480))).unwrap_err();
            assert_eq!(e.to_string(), want);
        }
        let e = parse_pairs("1,2,3,4\n", "p.csv", false, Some((0, 480))).unwrap_err();
        assert!(matches!(e, PairsError::ImageSize { .. }), "{e}");
    }

    #[test]
    fn the_fit_never_sizes_memory_from_data_values() {
        // The abort of issue 14 came from the block sampler sizing a per-block table from the
        // image size, which the CLI derived from the data (max u + 1 = 10^7 + 1).
        let mut pairs = parse_pairs(&good(60), "p.csv", false, None).unwrap().pairs;
        pairs.push(PairSample {
            u: 1e7,
            v: 1e7,
            x_m: 1.0,
            y_m: 10.0,
            range_m: 10.0499,
            azimuth_rad: 0.0997,
            ..Default::default()
        });
        let cfg = crate::CalibConfig {
            min_spread_fraction: 0.0,
            ..Default::default()
        };
        let mut cal = crate::OnlineCalibrator::new(cfg).unwrap();
        // Any result is fine; it must return.
        let _ = cal.fit_pairs(&pairs, 10_000_001, 10_000_001);
        let _ = cal.fit_pairs(&pairs, u32::MAX, u32::MAX);
    }

    #[test]
    fn header_picks_the_plane() {
        let p = parse_pairs("u,v,range_m,azimuth_rad\n10,20,5,0.1\n", "p", false, None).unwrap();
        assert!(p.polar);
        assert!((p.pairs[0].x_m - 5.0 * 0.1f32.sin()).abs() < 1e-6);
        let p = parse_pairs("u,v,x,y\n10,20,5,0.1\n", "p", true, None).unwrap();
        assert!(!p.polar);
        assert_eq!(p.image_size, (11, 21));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000),
        ))]
        /// Arbitrary bytes: a clear error or pairs that satisfy every documented check.
        #[test]
        fn arbitrary_text_gives_an_error_or_checked_pairs(
            text in "[0-9eE.,+\\-a-z# \n]{0,400}",
            polar in proptest::bool::ANY,
        ) {
            if let Ok(p) = parse_pairs(&text, "p.csv", polar, Some((640, 480))) {
                for q in &p.pairs {
                    proptest::prop_assert!(q.u >= 0.0 && q.u < 640.0 && q.v >= 0.0 && q.v < 480.0);
                    proptest::prop_assert!(q.x_m.is_finite() && q.y_m.is_finite());
                }
            }
        }

        /// A valid file with one value replaced by an arbitrary number: never a panic, and a
        /// pair outside the image is always refused.
        #[test]
        fn mutated_pairs_are_checked(
            line in 1usize..20,
            col in 0usize..4,
            value in proptest::num::f64::ANY,
        ) {
            let text = good(20);
            let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
            let mut f: Vec<String> = lines[line].split(',').map(str::to_owned).collect();
            f[col] = format!("{value}");
            lines[line] = f.join(",");
            let r = parse_pairs(&lines.join("\n"), "p.csv", false, Some((640, 480)));
            let outside = col < 2 && !(value >= 0.0 && value < if col == 0 { 640.0 } else { 480.0 });
            if outside || !value.is_finite() {
                proptest::prop_assert!(r.is_err());
            }
        }
    }
}
