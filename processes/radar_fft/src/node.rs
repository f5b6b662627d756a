//! [`FftStage`]: the process `radar_fft` as a [`rcmot_ipc::runtime::Stage`].
//!
//! Per ADC frame: the RAD cube is computed straight into the loaned `rad` sample and, while each
//! output row is in L1, its Doppler power is summed into the RA power map (`Σ_d |RAD|²`, R×A
//! f32), published on `ra_power` just before the cube with the cube's header, so the detector
//! never streams the 32 MiB cube back for it. Histograms: `hop.adc`, `proc` (received →
//! published), `age` (capture → published).

use rcmot_ipc::runtime::{BoxError, Io, Setup, SliceInput, Stage, Work, loan_failed};
use rcmot_ipc::{LatencyId, SlicePublisher};
use rcmot_radar::RadarConfig;
use shm_types::{
    AdcHeader, C32, CI16, RadCubeHeader, ServiceSizing, Stage as StageId, monotonic_ns,
    service_names as names,
};

use crate::{FftOptions, RadFft};

/// Configuration of [`FftStage`].
#[derive(Debug, Clone)]
pub struct FftStageConfig {
    /// The radar profile.
    pub radar: RadarConfig,
    /// FFT options.
    pub options: FftOptions,
}

/// The `radar_fft` process: ADC in, RAD cube and RA power map out.
#[derive(Debug)]
pub struct FftStage {
    fft: RadFft,
    template: RadCubeHeader,
    input: SliceInput<CI16, AdcHeader>,
    output: SlicePublisher<C32, RadCubeHeader>,
    power_out: Option<SlicePublisher<f32, RadCubeHeader>>,
    h_proc: LatencyId,
    h_age: LatencyId,
}

impl Stage for FftStage {
    type Config = FftStageConfig;
    const ID: StageId = StageId::RadarFft;
    const WAKE: &'static [&'static str] = &[names::ADC];

    fn new(cfg: FftStageConfig, setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let fft = RadFft::new(&cfg.radar, cfg.options)?;
        let template = fft.header_template();
        let input = setup.slice_input(
            names::ADC,
            &ServiceSizing::ADC,
            "hop.adc",
            StageId::RadarIngest,
        )?;
        let output = SlicePublisher::open(
            setup.node(),
            names::RAD,
            &ServiceSizing::RAD,
            fft.output_len(),
        )?;
        // The map is an optimisation for the detector: without its service the cube still flows.
        let power_out = match SlicePublisher::open(
            setup.node(),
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
        let h_proc = setup.histogram("proc")?;
        let h_age = setup.histogram("age")?;
        tracing::info!(
            kernel = fft.kernel_name(),
            range_bins = template.range_bins,
            azimuth_bins = template.azimuth_bins,
            doppler_bins = template.doppler_bins,
            "radar_fft ready"
        );
        Ok(Self {
            fft,
            template,
            input,
            output,
            power_out,
            h_proc,
            h_age,
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        let Some((adc, t_rx)) = self.input.receive(io.telemetry())? else {
            return Ok(Work::Idle);
        };
        let frame = adc.header().frame;
        let mut loan = match self.output.loan(self.fft.output_len()) {
            Ok(l) => l,
            Err(e) => {
                loan_failed(io.telemetry(), &e, frame.seq);
                return Ok(Work::Done);
            }
        };
        // The RA power map rides along when its sample can be loaned; without it the detector
        // computes the map from the cube (slower, same detections up to rounding).
        let mut power_loan = match self
            .power_out
            .as_ref()
            .map(|p| p.loan(self.fft.power_len()))
        {
            Some(Ok(l)) => Some(l),
            Some(Err(e)) => {
                tracing::debug!(error = %e, seq = frame.seq, "no RA power sample to loan");
                None
            }
            None => None,
        };
        let done = match power_loan.as_mut() {
            Some(p) => self.fft.process_with_power(
                adc.payload(),
                loan.payload_uninit_mut(),
                p.payload_mut(),
            ),
            None => self.fft.process(adc.payload(), loan.payload_uninit_mut()),
        };
        if let Err(e) = done {
            io.counters().errors += 1;
            tracing::warn!(error = %e, seq = frame.seq, "ADC frame rejected");
            return Ok(Work::Done);
        }
        drop(adc); // release the ADC sample before publishing
        let t_pub = monotonic_ns();
        let h = loan.header_mut();
        *h = self.template;
        h.frame = frame;
        h.frame.stamp(StageId::RadarFft, t_pub);
        // The map goes first, so it is queued when the detector wakes up for the cube.
        if let Some(mut p) = power_loan {
            *p.header_mut() = *h;
            if let Err(e) = p.send() {
                tracing::debug!(error = %e, seq = frame.seq, "RA power publish failed");
            }
        }
        if let Err(e) = loan.send() {
            io.counters().errors += 1;
            tracing::warn!(error = %e, seq = frame.seq, "RAD publish failed");
            return Ok(Work::Done);
        }
        io.counters().processed += 1;
        io.record(self.h_proc, t_pub.saturating_sub(t_rx));
        io.record(self.h_age, frame.age_ns(t_pub));
        tracing::trace!(seq = frame.seq, proc_ns = t_pub - t_rx, "RAD published");
        Ok(Work::Done)
    }
}
