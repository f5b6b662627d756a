//! Radar formats shared by the ingest, FFT and simulator crates: the TI mmWave CLI configuration
//! ([`config`]), DCA1000 raw `.bin` captures ([`dca1000`]) and DCA1000 UDP packets ([`udp`]).

#![warn(missing_docs)]

pub mod config;
pub mod dca1000;
pub mod udp;

pub use config::{RadarConfig, RadarConfigError};
