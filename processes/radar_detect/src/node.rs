//! [`DetectStage`]: the process `radar_detect` as a [`rcmot_ipc::runtime::Stage`].
//!
//! Subscribes RAD cubes and detects objects on the RA map straight into a loaned
//! `RadarDetections` sample (built in place, never on the stack). The RA power map of each cube
//! comes from `radar_fft` on `ra_power` (same `frame.seq` and capture time, sent just before the
//! cube); the detector then reads only the map and the RAD crops of its detections
//! ([`RadarDetector::detect_with_power`]). A cube without its map is detected from the cube
//! itself ([`RadarDetector::detect`]), counted in the shutdown log. The detector is created when
//! the first cube arrives (its dims come from the cube header) and re-created if the dims
//! change; a RadarYOLO model is loaded at start and handed to the first detector. Histograms: `hop.rad`, `proc` (received → published), `age` (capture → published).

use rcmot_ipc::runtime::{
    BoxError, Io, Setup, SliceInput, Stage, Work, loan_failed, stamp_and_send,
};
use rcmot_ipc::{LatencyId, SliceSample, SliceSubscriber, ValuePublisher};
use shm_types::{
    C32, RadCubeHeader, RadarDetections, ServiceSizing, Stage as StageId, service_names as names,
};

use crate::{DetectorConfig, RadarDetector};

type PowerSample = SliceSample<f32, RadCubeHeader>;

/// The `radar_detect` process: RAD cube (+ RA power map) in, radar detections out.
#[derive(Debug)]
pub struct DetectStage {
    cfg: DetectorConfig,
    input: SliceInput<C32, RadCubeHeader>,
    power_in: Option<SliceSubscriber<f32, RadCubeHeader>>,
    output: ValuePublisher<RadarDetections>,
    detector: Option<(RadarDetector, (u32, u32, u32))>,
    /// RadarYOLO loaded at start (`backend = "yolo"`), handed to the first detector.
    preloaded: Option<crate::yolo::RadarYolo>,
    preloaded_cfd: Option<crate::cfd_branch::RadarBranch>,
    pending: Option<PowerSample>,
    fused: u64,
    from_cube: u64,
    h_proc: LatencyId,
    h_age: LatencyId,
}

impl Stage for DetectStage {
    type Config = DetectorConfig;
    const ID: StageId = StageId::RadarDetect;
    const WAKE: &'static [&'static str] = &[names::RAD];

    fn new(cfg: DetectorConfig, setup: &mut Setup<'_>) -> Result<Self, BoxError> {
        let input = setup.slice_input(
            names::RAD,
            &ServiceSizing::RAD,
            "hop.rad",
            StageId::RadarFft,
        )?;
        // Without the map service every cube is detected from itself (slower, same detections).
        let power_in =
            match SliceSubscriber::open(setup.node(), names::RA_POWER, &ServiceSizing::RA_POWER) {
                Ok(s) => Some(s),
                Err(e) => {
                    tracing::warn!(error = %e, "no RA power map service: detecting from the cubes");
                    None
                }
            };
        let output = ValuePublisher::open(
            setup.node(),
            names::RADAR_DETECTIONS,
            &ServiceSizing::DETECTIONS,
        )?;
        let h_proc = setup.histogram("proc")?;
        let h_age = setup.histogram("age")?;
        // The model (ONNX Runtime, session, a warm-up run) loads now, not on the first cube:
        // that took 70-100 ms of the first frame's latency. A bad model fails the start.
        let preloaded = match (&cfg.backend, &cfg.yolo) {
            (crate::Backend::Yolo, Some(y)) => Some(crate::yolo::RadarYolo::new(y, 256, 256)?),
            _ => None,
        };
        let preloaded_cfd = match &cfg.cfd {
            Some(c) => Some(crate::cfd_branch::RadarBranch::load(c)?),
            None => None,
        };
        Ok(Self {
            cfg,
            input,
            power_in,
            output,
            detector: None,
            preloaded,
            preloaded_cfd,
            pending: None,
            fused: 0,
            from_cube: 0,
            h_proc,
            h_age,
        })
    }

    fn process(&mut self, io: &mut Io<'_>) -> Result<Work, BoxError> {
        let Some((cube, t_rx)) = self.input.receive(io.telemetry())? else {
            return Ok(Work::Idle);
        };
        let h = *cube.header();
        let dims = (h.range_bins, h.azimuth_bins, h.doppler_bins);
        if self.detector.as_ref().is_none_or(|(_, d)| *d != dims) {
            match RadarDetector::with_models(
                self.cfg.clone(),
                &h,
                self.preloaded.take(),
                self.preloaded_cfd.take(),
            ) {
                Ok(d) => {
                    tracing::info!(?dims, "detector ready");
                    self.detector = Some((d, dims));
                }
                Err(e) => {
                    io.counters().errors += 1;
                    tracing::warn!(error = %e, ?dims, "cannot build a detector for this cube");
                    return Ok(Work::Done);
                }
            }
        }
        let Some((det, _)) = self.detector.as_mut() else {
            return Ok(Work::Done);
        };
        let mut loan = match self.output.loan() {
            Ok(l) => l,
            Err(e) => {
                loan_failed(io.telemetry(), &e, h.frame.seq);
                return Ok(Work::Done);
            }
        };
        let map = self
            .power_in
            .as_ref()
            .and_then(|sub| matching_power(sub, &mut self.pending, &h));
        let r = match map {
            Some(p) => {
                self.fused += 1;
                det.detect_with_power(&h, cube.payload(), p.payload(), loan.payload_mut())
            }
            None => {
                if self.from_cube == 0 {
                    tracing::info!(
                        seq = h.frame.seq,
                        "no RA power map with this cube: computing it from the cube"
                    );
                }
                self.from_cube += 1;
                det.detect(&h, cube.payload(), loan.payload_mut())
            }
        };
        if let Err(e) = r {
            io.counters().errors += 1;
            tracing::warn!(error = %e, seq = h.frame.seq, "RAD cube rejected");
            return Ok(Work::Done);
        }
        drop(cube);
        let count = loan.payload_mut().count;
        let Some(t_pub) = stamp_and_send(loan, StageId::RadarDetect, io.telemetry()) else {
            return Ok(Work::Done);
        };
        io.counters().processed += 1;
        io.record(self.h_proc, t_pub.saturating_sub(t_rx));
        io.record(self.h_age, h.frame.age_ns(t_pub));
        tracing::trace!(seq = h.frame.seq, count, "radar detections published");
        Ok(Work::Done)
    }

    fn shutdown(&mut self, _io: &mut Io<'_>) {
        tracing::info!(
            fused = self.fused,
            from_cube = self.from_cube,
            "frames detected from the FFT's RA power map / from the cube"
        );
        self.pending = None;
    }
}

/// The queued RA power map of the cube with header `h` (same seq, capture time and dims), if
/// any. Older maps are dropped; a newer one (its cube was lost) stays in `pending` for later.
fn matching_power<'a>(
    sub: &SliceSubscriber<f32, RadCubeHeader>,
    pending: &'a mut Option<PowerSample>,
    h: &RadCubeHeader,
) -> Option<&'a PowerSample> {
    let key = (h.frame.t_capture_ns, h.frame.seq);
    loop {
        if let Some(p) = pending.as_ref() {
            let ph = p.header();
            let pkey = (ph.frame.t_capture_ns, ph.frame.seq);
            if pkey == key {
                let dims_match = (ph.range_bins, ph.azimuth_bins, ph.doppler_bins)
                    == (h.range_bins, h.azimuth_bins, h.doppler_bins);
                return if dims_match { pending.as_ref() } else { None };
            }
            if pkey > key {
                return None;
            }
        }
        *pending = None; // older than this cube: never needed again
        match sub.receive() {
            Ok(Some(s)) => *pending = Some(s),
            Ok(None) => return None,
            Err(e) => {
                tracing::debug!(error = %e, "RA power receive failed");
                return None;
            }
        }
    }
}
