//! `rcmot-radar-fft`: subscribes ADC frames, computes the RAD cube straight into the loaned
//! shared-memory sample (no tensor-sized allocation or copy per frame) and publishes it.
//! While each output row is in L1 it also sums its Doppler power into the RA power map
//! (`Σ_d |RAD|²`, R×A f32), published on `ra_power` just before the cube with the cube's
//! header, so the detector never streams the 32 MiB cube back for it.
//!
//! Latency histograms: `hop.adc` (ingest publish → received here), `proc` (received →
//! published), `age` (capture → published).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use rcmot_ipc::{CommonArgs, Inbox, InputPort, ProcessContext, SlicePublisher, SliceSubscriber};
use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::{
    AdcHeader, C32, CI16, RadCubeHeader, ServiceSizing, Stage, monotonic_ns, service_names as names,
};

/// Range–azimuth–Doppler FFT process.
#[derive(Debug, Parser)]
#[command(name = "rcmot-radar-fft", version)]
struct Args {
    /// TI mmWave CLI profile of the radar.
    #[arg(long, default_value = "configs/radar/awr1843_rad256.cfg")]
    cfg: PathBuf,
    /// TOML with FFT options (azimuth_bins, range_window, doppler_window, clutter_removal).
    #[arg(long)]
    fft_config: Option<PathBuf>,
    /// Exit after this many processed frames (tests).
    #[arg(long)]
    max_frames: Option<u64>,
    #[command(flatten)]
    common: CommonArgs,
}

fn load_options(path: Option<&PathBuf>) -> Result<FftOptions> {
    let Some(path) = path else {
        return Ok(FftOptions::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading FFT config {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("parsing FFT config {}", path.display()))
}

fn main() -> Result<()> {
    let args = Args::parse();
    rcmot_ipc::init_tracing(&args.common);
    let cfg = RadarConfig::from_file(&args.cfg)
        .with_context(|| format!("loading radar config {}", args.cfg.display()))?;
    let opts = load_options(args.fft_config.as_ref())?;
    let mut fft = RadFft::new(&cfg, opts).context("setting up the RAD FFT")?;
    let template = fft.header_template();

    let mut ctx = ProcessContext::start(Stage::RadarFft.name(), &args.common)?;
    let input: SliceSubscriber<CI16, AdcHeader> =
        SliceSubscriber::open(&ctx.node, names::ADC, &ServiceSizing::ADC)?;
    let inbox = Inbox::open(&ctx.node, &[names::ADC])?;
    let output: SlicePublisher<C32, RadCubeHeader> =
        SlicePublisher::open(&ctx.node, names::RAD, &ServiceSizing::RAD, fft.output_len())?;
    // The map is an optimisation for the detector: without its service the cube still flows.
    let power_out: Option<SlicePublisher<f32, RadCubeHeader>> = match SlicePublisher::open(
        &ctx.node,
        names::RA_POWER,
        &ServiceSizing::RA_POWER,
        fft.power_len(),
    ) {
        Ok(p) => Some(p),
        Err(e) => {
            tracing::warn!(error = %e, "no RA power map service: publishing cubes only");
            None
        }
    };
    // Every sample slot resident before the first frame (first-touch faults cost a frame).
    output.prefault_or_warn();
    if let Some(p) = &power_out {
        p.prefault_or_warn();
    }
    let lat = &mut ctx.telemetry.latency;
    let mut adc_in = InputPort::register(lat, "hop.adc", Stage::RadarIngest)?;
    let h_proc = lat.register("proc")?;
    let h_age = lat.register("age")?;
    tracing::info!(
        kernel = fft.kernel_name(),
        range_bins = template.range_bins,
        azimuth_bins = template.azimuth_bins,
        doppler_bins = template.doppler_bins,
        "radar_fft ready"
    );

    'outer: while ctx.running() {
        ctx.wait(&inbox)?;
        while let Some(adc) = input.receive()? {
            let t_rx = monotonic_ns();
            let frame = adc.header().frame;
            let tel = &mut ctx.telemetry;
            adc_in.on_receive(tel, &frame, t_rx);
            let mut loan = match output.loan(fft.output_len()) {
                Ok(l) => l,
                Err(e) => {
                    tel.counters.errors += 1;
                    tracing::warn!(error = %e, seq = frame.seq, "no RAD sample to loan");
                    continue;
                }
            };
            // The RA power map rides along when its sample can be loaned; without it the
            // detector computes the map from the cube (slower, same detections up to rounding).
            let mut power_loan = match power_out.as_ref().map(|p| p.loan(fft.power_len())) {
                Some(Ok(l)) => Some(l),
                Some(Err(e)) => {
                    tracing::debug!(error = %e, seq = frame.seq, "no RA power sample to loan");
                    None
                }
                None => None,
            };
            let done = match power_loan.as_mut() {
                Some(p) => fft.process_with_power(
                    adc.payload(),
                    loan.payload_uninit_mut(),
                    p.payload_mut(),
                ),
                None => fft.process(adc.payload(), loan.payload_uninit_mut()),
            };
            if let Err(e) = done {
                tel.counters.errors += 1;
                tracing::warn!(error = %e, seq = frame.seq, "ADC frame rejected");
                continue;
            }
            drop(adc); // release the ADC sample before publishing
            let t_pub = monotonic_ns();
            let h = loan.header_mut();
            *h = template;
            h.frame = frame;
            h.frame.stamp(Stage::RadarFft, t_pub);
            // The map goes first, so it is queued when the detector wakes up for the cube.
            if let Some(mut p) = power_loan {
                *p.header_mut() = *h;
                if let Err(e) = p.send() {
                    tracing::debug!(error = %e, seq = frame.seq, "RA power publish failed");
                }
            }
            if let Err(e) = loan.send() {
                tel.counters.errors += 1;
                tracing::warn!(error = %e, seq = frame.seq, "RAD publish failed");
                continue;
            }
            tel.counters.processed += 1;
            tel.latency.record(h_proc, t_pub.saturating_sub(t_rx));
            tel.latency.record(h_age, frame.age_ns(t_pub));
            tracing::trace!(seq = frame.seq, proc_ns = t_pub - t_rx, "RAD published");
            if args.max_frames.is_some_and(|m| tel.counters.processed >= m) {
                ctx.node.request_shutdown();
                break 'outer;
            }
        }
    }
    ctx.finish();
    Ok(())
}
