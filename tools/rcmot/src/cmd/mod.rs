//! One module per subcommand: each has `Args` and `run(Args) -> anyhow::Result<()>`.
pub mod run;
pub mod validate;
pub mod latency;
pub mod bench;
pub mod sim;
pub mod fft;
pub mod dca1000_replay;
pub mod detect;
pub mod render;
pub mod calibrate;
pub mod replay;
pub mod eval;
