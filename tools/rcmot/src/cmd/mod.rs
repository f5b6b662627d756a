//! One module per subcommand: each has `Args` and `run(Args) -> anyhow::Result<()>`.
pub mod bench;
pub mod calibrate;
pub mod dca1000_replay;
pub mod detect;
pub mod eval;
#[cfg(feature = "mcap")]
pub mod export_mcap;
pub mod fft;
pub mod latency;
#[cfg(feature = "mcap")]
pub mod play;
pub mod render;
pub mod render_camera;
pub mod replay;
pub mod run;
pub mod sim;
pub mod validate;
