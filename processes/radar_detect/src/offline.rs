//! Offline detection on a recording directory (feature `offline`): `adc.bin` through the DCA1000
//! reader, [`rcmot_radar_fft::RadFft`] and the same [`RadarDetector`] the process runs, on the
//! same path as the pipeline: the FFT's fused RA power map (`process_with_power`) into
//! [`RadarDetector::detect_with_power`], so `rcmot detect` gives the detections the
//! `radar_fft` → `radar_detect` processes publish. Used by `rcmot detect`, `rcmot render` and
//! the recall/precision tests.

use crate::{DetectorConfig, RadarDetector};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReader, FrameRead};
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::{C32, CI16, RadCubeHeader, RadarDetections};
use std::path::Path;

/// Errors of [`detect_recording`].
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The recording layout or meta.json.
    #[error(transparent)]
    Recording(#[from] rcmot_recording::RecordingError),
    /// radar.cfg.
    #[error(transparent)]
    RadarConfig(#[from] rcmot_radar::RadarConfigError),
    /// adc.bin.
    #[error(transparent)]
    Bin(#[from] rcmot_radar::dca1000::BinReadError),
    /// The FFT.
    #[error("RAD FFT: {0}")]
    Fft(#[from] rcmot_radar_fft::RadFftError),
    /// Detector construction.
    #[error(transparent)]
    Init(#[from] crate::DetectorInitError),
    /// Detection of a frame.
    #[error("frame {frame}: {source}")]
    Detect {
        /// Frame index.
        frame: u64,
        /// Cause.
        source: crate::DetectError,
    },
}

/// One processed frame, handed to the callback.
#[derive(Debug)]
pub struct OfflineFrame<'a> {
    /// Frame index in adc.bin.
    pub index: u64,
    /// Recording time of the frame: `meta.t0_wall_ns + index · radar_period_ns`.
    pub t_ns: u64,
    /// The cube header.
    pub header: &'a RadCubeHeader,
    /// The cube.
    pub cube: &'a [C32],
    /// Its RA power map `Σ_d |RAD|²` (R×A, from the FFT).
    pub power: &'a [f32],
    /// Detections.
    pub detections: &'a RadarDetections,
    /// The detector (heatmap, stats).
    pub detector: &'a RadarDetector,
}

/// Runs detection over frames `[first, last)` of the recording in `dir` (all when `None`);
/// all-zero frames (radar outages in simulated recordings) are skipped. Returns frames processed.
pub fn detect_recording(
    dir: &Path,
    cfg: &DetectorConfig,
    fft_opts: FftOptions,
    range: Option<(u64, u64)>,
    mut on_frame: impl FnMut(&OfflineFrame<'_>) -> bool,
) -> Result<u64, OfflineError> {
    let rec = rcmot_recording::Recording::open(dir)?;
    let meta = rec.read_meta()?;
    let rcfg = RadarConfig::from_file(&rec.radar_cfg)?;
    let mut fft = RadFft::new(&rcfg, fft_opts)?;
    let mut header = fft.header_template();
    let mut reader = BinReader::open(&rec.adc, rcfg.adc_frame_len() * 4)?;
    let mut adc = vec![CI16::default(); reader.frame_samples()];
    let mut cube = vec![C32::default(); fft.output_len()];
    let mut power = vec![0f32; fft.power_len()];
    let mut det = RadarDetector::new(cfg.clone(), &header)?;
    let mut out = Box::new(RadarDetections::EMPTY);
    let (first, last) = range.unwrap_or((0, u64::MAX));
    if first > 0 {
        reader.seek_frame(first)?;
    }
    let mut n = 0;
    let mut index = first;
    while index < last {
        match reader.read_frame(&mut adc)? {
            FrameRead::End => break,
            FrameRead::Complete { .. } | FrameRead::Truncated { .. } => {}
        }
        if adc.iter().all(|s| s.re == 0 && s.im == 0) {
            index += 1;
            continue;
        }
        fft.process_with_power_into(&adc, &mut cube, &mut power)?;
        let t_ns = meta.t0_wall_ns + index * meta.radar_period_ns;
        header.frame.seq = index;
        header.frame.t_sensor_wall_ns = t_ns;
        det.detect_with_power(&header, &cube, &power, &mut out)
            .map_err(|source| OfflineError::Detect {
                frame: index,
                source,
            })?;
        n += 1;
        let keep_going = on_frame(&OfflineFrame {
            index,
            t_ns,
            header: &header,
            cube: &cube,
            power: &power,
            detections: &out,
            detector: &det,
        });
        index += 1;
        if !keep_going {
            break;
        }
    }
    Ok(n)
}

/// The CSV header of `rcmot detect`.
pub const CSV_HEADER: &str = "frame,t_ns,range_m,azimuth_rad,x,y,velocity_mps,snr_db,peak_power_db,doppler_spread_mps,extent_range_m,extent_cross_m,score,class,range_bin_lo,range_bin_hi,azimuth_bin_lo,azimuth_bin_hi,num_cells";

/// Appends the CSV rows of one frame to `out`.
pub fn write_csv_rows(frame: u64, t_ns: u64, dets: &RadarDetections, out: &mut String) {
    use std::fmt::Write;
    for d in dets.as_slice() {
        let _ = writeln!(
            out,
            "{frame},{t_ns},{:.4},{:.5},{:.4},{:.4},{:.4},{:.2},{:.2},{:.4},{:.3},{:.3},{:.3},{},{},{},{},{},{}",
            d.range_m,
            d.azimuth_rad,
            d.x_m,
            d.y_m,
            d.velocity_mps,
            d.snr_db,
            d.peak_power_db,
            d.doppler_spread_mps,
            d.extent_range_m,
            d.extent_cross_m,
            d.score,
            shm_types::ObjectClass::from_u8(d.class).name(),
            d.range_bin_lo,
            d.range_bin_hi,
            d.azimuth_bin_lo,
            d.azimuth_bin_hi,
            d.num_cells
        );
    }
}
