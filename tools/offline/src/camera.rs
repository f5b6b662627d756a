//! The camera chain of the offline pipeline: `camera.csv` through the live `camera_detect
//! --source csv` source ([`CsvSource`]: row order, duplicate and capacity handling, the
//! built-in 128-d feature of every detection), numbered as the process numbers what it
//! publishes (`seq` gap-free from 0). Only the clock differs from live: a frame is stamped with
//! its recording time `t_ns` (live: `epoch + t_ns`).

use crate::OfflineError;
use crate::pixel_camera::PixelFrames;
use rcmot_camera_detect::pixels::PixelDetectorConfig;
use rcmot_camera_detect::{CameraSource, CsvSource, CsvStats, Pacing};
use rcmot_recording::{Meta, Recording};
use shm_types::CameraDetections;
use std::path::PathBuf;

/// `camera.csv` → `CameraDetections`, one frame at a time, with one frame of look-ahead so the
/// pipeline can merge camera and radar frames in time order.
#[derive(Debug)]
pub struct CameraStage {
    source: Source,
    path: PathBuf,
    out: Box<CameraDetections>,
    /// `out` holds a frame not yet taken.
    loaded: bool,
    finished: bool,
    seq: u64,
}

/// Where the frames come from.
#[derive(Debug)]
enum Source {
    Csv(CsvSource),
    Pixels(Box<PixelFrames>),
}

impl CameraStage {
    /// The pixel camera instead of `camera.csv`: every frame rendered and detected with
    /// `detector` ([`PixelFrames`]), its detections with the features `camera_detect --source
    /// frames` publishes.
    pub fn open_pixels(
        rec: &Recording,
        detector: &PixelDetectorConfig,
    ) -> Result<Self, OfflineError> {
        Ok(Self {
            source: Source::Pixels(Box::new(PixelFrames::open(rec, detector)?)),
            path: rec.dir.clone(),
            out: Box::new(CameraDetections::EMPTY),
            loaded: false,
            finished: false,
            seq: 0,
        })
    }

    /// The pixels of the frame [`take`](Self::take) returned last (pixel camera only).
    pub fn pixels(&self) -> Option<(&[u8], u32, u32)> {
        match &self.source {
            Source::Pixels(p) => Some(p.pixels()),
            Source::Csv(_) => None,
        }
    }

    /// Opens `camera.csv` of `rec`; the image size comes from `meta`.
    pub fn open(rec: &Recording, meta: &Meta) -> Result<Self, OfflineError> {
        let source = CsvSource::from_csv(
            &rec.camera_csv,
            (meta.image_width, meta.image_height),
            meta.camera_period_ns,
            Pacing::AsFastAsPossible,
        )
        .map_err(|source| OfflineError::Camera {
            path: rec.camera_csv.clone(),
            source,
        })?;
        Ok(Self {
            source: Source::Csv(source),
            path: rec.camera_csv.clone(),
            out: Box::new(CameraDetections::EMPTY),
            loaded: false,
            finished: false,
            seq: 0,
        })
    }

    /// Recording time of the next frame, loading it; `None` at the end.
    pub fn peek_t_ns(&mut self) -> Result<Option<u64>, OfflineError> {
        if !self.loaded && !self.finished {
            let t = match &mut self.source {
                Source::Csv(src) => src
                    .next(&mut self.out)
                    .map_err(|source| OfflineError::Camera {
                        path: self.path.clone(),
                        source,
                    })?
                    .map(|info| info.t_sensor_ns),
                Source::Pixels(p) => p
                    .next(&self.path, &mut self.out)?
                    .map(|_| self.out.frame.t_capture_ns),
            };
            match t {
                Some(t) => {
                    // As `camera_detect` stamps what it publishes, on the recording clock.
                    let f = &mut self.out.frame;
                    f.seq = self.seq;
                    f.t_capture_ns = t;
                    f.t_sensor_wall_ns = t;
                    self.seq += 1;
                    self.loaded = true;
                }
                None => self.finished = true,
            }
        }
        Ok(self.loaded.then_some(self.out.frame.t_capture_ns))
    }

    /// Takes the frame [`peek_t_ns`](Self::peek_t_ns) loaded.
    pub fn take(&mut self) -> Option<&CameraDetections> {
        if !self.loaded {
            return None;
        }
        self.loaded = false;
        Some(&self.out)
    }

    /// The frame [`take`](Self::take) returned last.
    pub fn last(&self) -> &CameraDetections {
        &self.out
    }

    /// What the source did to the file's rows (sorted, duplicates, truncated).
    pub fn stats(&self) -> CsvStats {
        match &self.source {
            Source::Csv(s) => s.stats(),
            Source::Pixels(_) => CsvStats::default(),
        }
    }
}
