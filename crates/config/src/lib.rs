//! The one way rcmot loads a TOML config file.
//!
//! Every config type is a serde struct with `#[serde(deny_unknown_fields)]` and implements
//! [`Validate`] for the checks serde cannot express (ranges, consistency). [`load`] reads the
//! file, [`parse`] parses text; both give a [`ConfigError`] that names the file and, for syntax,
//! unknown keys and wrong types, the line and column; for a value that makes no sense, the dotted
//! field path.
//!
//! ```
//! use serde::Deserialize;
//! use rcmot_config::{Invalid, Validate};
//!
//! #[derive(Debug, Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Gate {
//!     gate_m: f64,
//! }
//! impl Validate for Gate {
//!     fn validate(&self) -> Result<(), Invalid> {
//!         if !(self.gate_m > 0.0) {
//!             return Err(Invalid::new("gate_m", format!("must be > 0, got {}", self.gate_m)));
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let g: Gate = rcmot_config::parse("gate_m = 3.0", "gate.toml").unwrap();
//! assert_eq!(g.gate_m, 3.0);
//! let e = rcmot_config::parse::<Gate>("gate_m = -1.0", "gate.toml").unwrap_err();
//! assert_eq!(e.to_string(), "gate.toml: gate_m: must be > 0, got -1");
//! let e = rcmot_config::parse::<Gate>("\ngate = 1.0", "gate.toml").unwrap_err();
//! assert!(e.to_string().starts_with("gate.toml:2:1: unknown field `gate`"), "{e}");
//! ```

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// Errors of [`load`] and [`parse`].
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key or wrong type.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file (or the origin given to [`parse`]).
        path: String,
        /// 1-based line of the offending key or value (0 when TOML gave no position).
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong (names the key for unknown or mistyped keys).
        message: String,
    },
    /// Well-formed TOML with a value that makes no sense.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// Dotted key path, e.g. `association.gate_m` or `process[2].restart_window_s`.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl ConfigError {
    /// The dotted field of an [`ConfigError::Invalid`] error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// A value that makes no sense, found by [`Validate::validate`]; [`load`] and [`parse`] add the
/// file name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    /// Dotted key path.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl Invalid {
    /// An error about `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The same error with `prefix.` in front of the field (for a nested section).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for Invalid {}

/// Semantic checks of a config after it parsed.
pub trait Validate {
    /// `Err` names the first field that makes no sense.
    fn validate(&self) -> Result<(), Invalid>;
}

/// Reads `path` and parses it as a `T` ([`parse`]).
pub fn load<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses `text` as a `T` and validates it; `origin` names the file in errors.
pub fn parse<T: DeserializeOwned + Validate>(text: &str, origin: &str) -> Result<T, ConfigError> {
    let value: T = parse_unvalidated(text, origin)?;
    value.validate().map_err(|e| ConfigError::Invalid {
        path: origin.to_owned(),
        field: e.field,
        message: e.message,
    })?;
    Ok(value)
}

/// Parses `text` as a `T` without [`Validate`] (for a type whose checks need more context).
pub fn parse_unvalidated<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
        ConfigError::Parse {
            path: origin.to_owned(),
            line,
            column,
            message: e.message().trim().to_owned(),
        }
    })
}

/// 1-based line and column of byte offset `pos` in `text` (clamped to its end).
pub fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let mut pos = pos.min(text.len());
    while !text.is_char_boundary(pos) {
        pos -= 1;
    }
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Checks for the common cases of [`Validate`] implementations.
pub mod check {
    use super::Invalid;

    /// `value` is finite and inside `[lo, hi]`.
    pub fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
        if value.is_finite() && (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(Invalid::new(
                field,
                format!("must be in [{lo}, {hi}], got {value}"),
            ))
        }
    }

    /// `value` is finite and > 0.
    pub fn positive(field: &str, value: f64) -> Result<(), Invalid> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(Invalid::new(field, format!("must be > 0, got {value}")))
        }
    }

    /// `value` is finite and ≥ 0.
    pub fn non_negative(field: &str, value: f64) -> Result<(), Invalid> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(Invalid::new(field, format!("must be ≥ 0, got {value}")))
        }
    }

    /// Integer `value` inside `[lo, hi]`.
    pub fn int_in_range(field: &str, value: u64, lo: u64, hi: u64) -> Result<(), Invalid> {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(Invalid::new(
                field,
                format!("must be in {lo}..={hi}, got {value}"),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        #[serde(default)]
        inner: Inner,
    }
    #[derive(Debug, Default, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        #[serde(default)]
        n: u32,
    }
    impl Validate for Outer {
        fn validate(&self) -> Result<(), Invalid> {
            check::int_in_range("n", u64::from(self.inner.n), 0, 10).map_err(|e| e.within("inner"))
        }
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let e = parse::<Outer>("[inner]\nn = 11\n", "a.toml").unwrap_err();
        assert_eq!(e.to_string(), "a.toml: inner.n: must be in 0..=10, got 11");
        assert_eq!(e.field(), Some("inner.n"));
        let e = parse::<Outer>("[inner]\nm = 1\n", "a.toml").unwrap_err();
        assert!(
            e.to_string().starts_with("a.toml:2:1: unknown field `m`"),
            "{e}"
        );
        let e = parse::<Outer>("[inner]\nn = \"x\"\n", "a.toml").unwrap_err();
        assert!(e.to_string().starts_with("a.toml:2:5:"), "{e}");
        let e = load::<Outer>(Path::new("/nonexistent/rcmot.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/rcmot.toml"), "{e}");
    }

    #[test]
    fn line_col_is_safe_everywhere() {
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("", 99), (1, 1));
        assert_eq!(line_col("é\né", 1), (1, 1));
    }
}
