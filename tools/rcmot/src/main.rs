//! `rcmot`: the user-facing command line of the rcmot radar–camera tracker.
//!
//! Each subcommand lives in its own module under `cmd/` with an `Args` (clap) and a `run`.

use clap::{Parser, Subcommand};

mod cmd;

/// Real-time radar–camera fused multi-object tracker (Cheng & Cao method) on iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(name = "rcmot", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the supervised pipeline (default: configs/demo.toml, the simulated scenario).
    Run(cmd::run::Args),
    /// Check a pipeline TOML, scenario TOML or radar .cfg file and report the first error.
    Validate(cmd::validate::Args),
    /// Print the latency and frame-accounting report of a finished run directory.
    Latency(cmd::latency::Args),
    /// Benchmarks that need real processes (IPC hop, end to end, capacity).
    Bench(cmd::bench::Args),
    /// Simulate a scenario into a recording directory (radar.cfg, adc.bin, camera.csv, gt.csv, ...).
    Sim(cmd::sim::Args),
    /// Compute RAD tensors of a capture and write them as RADDet-style .npy files.
    Fft(cmd::fft::Args),
    /// Stream a .bin capture as DCA1000 UDP packets at the frame rate.
    #[command(name = "dca1000-replay")]
    Dca1000Replay(cmd::dca1000_replay::Args),
    /// Run radar detection on a recording and write one CSV row per detection.
    Detect(cmd::detect::Args),
    /// Export what the radar chain produces on a recording (RA dB maps, CFAR detections) for training.
    #[command(name = "export-dataset")]
    ExportDataset(cmd::export_dataset::Args),
    /// Export RAD crops and image crops of paired radar and camera detections, with truth
    /// labels, for training the learned CFD (tools/train/cfd.py).
    #[command(name = "export-cfd")]
    ExportCfd(cmd::export_cfd::Args),
    /// Judge a CFD (built-in or learned) on a simulated recording: pair precision and recall,
    /// calibration error after 30 s and 120 s, decalibration recovery, fusion MOTA.
    #[command(name = "cfd-eval")]
    CfdEval(cmd::cfd_eval::Args),
    /// Render RA heatmaps with detections (and ground truth) as PNG images.
    Render(cmd::render::Args),
    /// Render the simulator's camera images (PNG) and their ground-truth boxes for a recording.
    #[command(name = "render-camera")]
    RenderCamera(cmd::render_camera::Args),
    /// Fit radar–camera homographies from pairs, or run the online calibration on a recording.
    Calibrate(cmd::calibrate::Args),
    /// Run the whole pipeline offline on a recording, deterministically.
    Replay(cmd::replay::Args),
    /// CLEAR MOT, HOTA and IDF1 of a tracks CSV against ground truth (and a MOTChallenge export).
    Eval(cmd::eval::Args),
    /// Republish an MCAP recording into iceoryx2 (recorded timing, faster, or lockstep).
    #[cfg(feature = "mcap")]
    Play(cmd::play::Args),
    /// Convert a recording directory into an MCAP file.
    #[cfg(feature = "mcap")]
    #[command(name = "export-mcap")]
    ExportMcap(cmd::export_mcap::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    init_tracing();
    let result = match cli.command {
        Command::Run(a) => cmd::run::run(a),
        Command::Validate(a) => cmd::validate::run(a),
        Command::Latency(a) => cmd::latency::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Sim(a) => cmd::sim::run(a),
        Command::Fft(a) => cmd::fft::run(a),
        Command::Dca1000Replay(a) => cmd::dca1000_replay::run(a),
        Command::Detect(a) => cmd::detect::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::ExportDataset(a) => cmd::export_dataset::run(a),
        Command::ExportCfd(a) => cmd::export_cfd::run(a),
        Command::CfdEval(a) => cmd::cfd_eval::run(a),
        Command::RenderCamera(a) => cmd::render_camera::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        #[cfg(feature = "mcap")]
        Command::Play(a) => cmd::play::run(a),
        #[cfg(feature = "mcap")]
        Command::ExportMcap(a) => cmd::export_mcap::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Each cause once, though some error types also print their source.
            eprintln!("error: {}", rcmot_ipc::error_chain(e.as_ref()));
            std::process::ExitCode::FAILURE
        }
    }
}

fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_env("RUST_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}
