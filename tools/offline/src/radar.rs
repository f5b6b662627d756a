//! The radar chain of the offline pipeline, on the live data path: `adc.bin` through the live
//! file source ([`FileSource`], the `radar_ingest --source file` reader: zero-fill and flags of a
//! truncated frame), [`RadFft::process_with_power`] (the cube and the fused RA power map, as the
//! `radar_fft` process publishes them on `rad` and `ra_power`) and
//! [`RadarDetector::detect_with_power`] (what `radar_detect` runs when the map came with the
//! cube). Only the clock differs from live: frame `i` is stamped with its recording time
//! `meta.t0_wall_ns + i·radar_period_ns` instead of the monotonic time it was read.

use crate::OfflineError;
use rcmot_radar::RadarConfig;
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_radar_ingest::{AdcSource, FileSource, Pacing};
use rcmot_recording::{Meta, Recording};
use shm_types::{C32, CI16, FrameHeader, RadCubeHeader, RadarDetections};

/// One detected radar frame.
#[derive(Debug)]
pub struct RadarFrame<'a> {
    /// Frame index in `adc.bin` (the live file source's `seq`).
    pub index: u64,
    /// Recording time of the frame: `meta.t0_wall_ns + index · radar_period_ns`.
    pub t_ns: u64,
    /// The cube header (as `radar_fft` publishes it).
    pub header: &'a RadCubeHeader,
    /// The RAD cube.
    pub cube: &'a [C32],
    /// Its RA power map `Σ_d |RAD|²` (R×A, from the FFT).
    pub power: &'a [f32],
    /// The detections (as `radar_detect` publishes them).
    pub detections: &'a RadarDetections,
    /// The detector (heatmap, stats).
    pub detector: &'a RadarDetector,
}

/// `adc.bin` → FFT → detector, frame by frame.
#[derive(Debug)]
pub struct RadarStage {
    source: FileSource,
    fft: RadFft,
    detector: RadarDetector,
    template: RadCubeHeader,
    header: RadCubeHeader,
    adc: Vec<CI16>,
    cube: Vec<C32>,
    power: Vec<f32>,
    out: Box<RadarDetections>,
    t0_ns: u64,
    period_ns: u64,
    incomplete_frames: u64,
    /// File frame index of the source's `seq` 0 (after a seek).
    index_base: u64,
}

/// Complete frames `adc` must hold for `meta`; an error naming both files when it holds fewer.
fn check_capture(rec: &Recording, meta: &Meta, frame_bytes: u64) -> Result<(), OfflineError> {
    let bytes = std::fs::metadata(&rec.adc)
        .map_err(|source| OfflineError::Io {
            path: rec.adc.clone(),
            source,
        })?
        .len();
    let frames = bytes / frame_bytes.max(1);
    if frames < meta.radar_frames {
        return Err(OfflineError::ShortCapture {
            adc: rec.adc.clone(),
            meta: rec.meta.clone(),
            frames,
            bytes,
            expected: meta.radar_frames,
            frame_bytes,
        });
    }
    if frames > meta.radar_frames {
        tracing::warn!(
            adc = %rec.adc.display(),
            frames,
            meta_frames = meta.radar_frames,
            "adc.bin holds more frames than meta.json says: replaying all of them"
        );
    }
    Ok(())
}

impl RadarStage {
    /// Opens the radar chain of the recording `rec` (with its `meta.json` read into `meta`).
    /// Errors when `adc.bin` holds fewer complete frames than `meta.radar_frames`.
    pub fn open(
        rec: &Recording,
        meta: &Meta,
        detector: &DetectorConfig,
        fft: FftOptions,
    ) -> Result<Self, OfflineError> {
        let cfg =
            RadarConfig::from_file(&rec.radar_cfg).map_err(|source| OfflineError::RadarConfig {
                path: rec.radar_cfg.clone(),
                source: Box::new(source),
            })?;
        check_capture(rec, meta, cfg.adc_frame_bytes as u64)?;
        let source = FileSource::open(&rec.adc, &cfg, Pacing::Fast, false).map_err(|source| {
            OfflineError::Ingest {
                path: rec.adc.clone(),
                source,
            }
        })?;
        let fft = RadFft::new(&cfg, fft)?;
        let template = fft.header_template();
        let detector = RadarDetector::new(detector.clone(), &template)?;
        let period_ns = if meta.radar_period_ns > 0 {
            meta.radar_period_ns
        } else {
            cfg.frame_period_ns()
        };
        Ok(Self {
            source,
            adc: vec![CI16::default(); cfg.adc_frame_len()],
            cube: vec![C32::default(); fft.output_len()],
            power: vec![0f32; fft.power_len()],
            out: Box::new(RadarDetections::EMPTY),
            header: template,
            template,
            fft,
            detector,
            t0_ns: meta.t0_wall_ns,
            period_ns,
            incomplete_frames: 0,
            index_base: 0,
        })
    }

    /// The cube header template (dims, resolutions).
    pub fn template(&self) -> &RadCubeHeader {
        &self.template
    }

    /// Continues at frame `index` of the file.
    pub fn seek(&mut self, index: u64, path: &std::path::Path) -> Result<(), OfflineError> {
        // The file source numbers frames from where it starts reading.
        self.index_base = index;
        self.source
            .seek_frame(index)
            .map_err(|source| OfflineError::Ingest {
                path: path.to_path_buf(),
                source,
            })
    }

    /// All-zero frames passed over so far (a simulated radar outage: the sensor sent nothing;
    /// the live file source passes over them the same way).
    pub fn outage_frames(&self) -> u64 {
        self.source.outage_frames()
    }

    /// Frames zero-filled at the end (a truncated capture).
    pub fn incomplete_frames(&self) -> u64 {
        self.incomplete_frames
    }

    /// Reads, transforms and detects the next frame that is not an outage; `None` at the end.
    /// `until` stops before a frame index (exclusive).
    pub fn next(
        &mut self,
        path: &std::path::Path,
        until: u64,
    ) -> Result<Option<RadarFrame<'_>>, OfflineError> {
        let Some(frame) =
            self.source
                .next_frame(&mut self.adc)
                .map_err(|source| OfflineError::Ingest {
                    path: path.to_path_buf(),
                    source,
                })?
        else {
            return Ok(None);
        };
        let index = self.index_base + frame.seq;
        if index >= until {
            return Ok(None);
        }
        if frame.flags & FrameHeader::FLAG_INCOMPLETE != 0 {
            self.incomplete_frames += 1;
            tracing::warn!(
                frame = index,
                missing_bytes = frame.zero_filled_bytes,
                "adc.bin ends inside this frame: zero-filled"
            );
        }
        self.fft
            .process_with_power_into(&self.adc, &mut self.cube, &mut self.power)?;
        let t_ns = self.t0_ns + index * self.period_ns;
        self.header = self.template;
        self.header.frame = FrameHeader {
            seq: index,
            t_capture_ns: t_ns,
            t_sensor_wall_ns: t_ns,
            flags: frame.flags,
            ..Default::default()
        };
        self.detector
            .detect_with_power(&self.header, &self.cube, &self.power, &mut self.out)
            .map_err(|source| OfflineError::Detect {
                frame: index,
                source,
            })?;
        Ok(Some(RadarFrame {
            index,
            t_ns,
            header: &self.header,
            cube: &self.cube,
            power: &self.power,
            detections: &self.out,
            detector: &self.detector,
        }))
    }
}

/// Runs detection over frames `[first, last)` of the recording in `dir` (all when `None`) on
/// the live data path; all-zero frames (radar outages in simulated recordings) are skipped.
/// `on_frame` returns false to stop. Returns the frames processed.
pub fn detect_recording(
    dir: &std::path::Path,
    cfg: &DetectorConfig,
    fft_opts: FftOptions,
    range: Option<(u64, u64)>,
    mut on_frame: impl FnMut(&RadarFrame<'_>) -> bool,
) -> Result<u64, OfflineError> {
    let rec = Recording::open(dir)?;
    let meta = rec.read_meta()?;
    let mut stage = RadarStage::open(&rec, &meta, cfg, fft_opts)?;
    let (first, last) = range.unwrap_or((0, u64::MAX));
    if first > 0 {
        stage.seek(first, &rec.adc)?;
    }
    let mut n = 0;
    while let Some(f) = stage.next(&rec.adc, last)? {
        n += 1;
        if !on_frame(&f) {
            break;
        }
    }
    Ok(n)
}

/// The header of the one radar detections CSV (`rcmot detect`, `rcmot replay`'s
/// `detections_radar.csv`, `rcmot calibrate --dump-radar`), documented in docs/detection.md.
pub const CSV_HEADER: &str = "frame,t_ns,range_m,azimuth_rad,x,y,velocity_mps,snr_db,peak_power_db,doppler_spread_mps,extent_range_m,extent_cross_m,score,class,range_bin_lo,range_bin_hi,azimuth_bin_lo,azimuth_bin_hi,num_cells";

/// Appends the CSV rows ([`CSV_HEADER`]) of one frame to `out`.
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
