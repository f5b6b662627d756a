//! Radar formats shared by the ingest, FFT and simulator crates: the TI mmWave CLI configuration
//! ([`config`]), DCA1000 raw `.bin` captures ([`dca1000`]) and DCA1000 UDP packets ([`udp`]).

#![warn(missing_docs)]

pub mod config;
pub mod dca1000;
pub mod udp;

pub use config::{RadarConfig, RadarConfigError};

/// Settings shared by the property tests ("fuzzing" without nightly).
#[cfg(test)]
pub(crate) mod fuzz {
    /// `default_cases` cases, or `PROPTEST_CASES` when set (e.g. 100000 for a long run); no
    /// failure files are written.
    pub fn config(default_cases: u32) -> proptest::test_runner::Config {
        let cases = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default_cases);
        proptest::test_runner::Config {
            cases,
            failure_persistence: None,
            ..proptest::test_runner::Config::default()
        }
    }
}
