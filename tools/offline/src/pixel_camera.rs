//! The pixel camera offline: the camera half of `configs/demo.toml` (`camera_ingest --source
//! sim` → `camera_detect --source frames`) run on a simulated recording, frame by frame, into a
//! `camera.csv` that the offline pipeline then replays in place of the box simulator's.
//!
//! Frame `j` of the recording is rendered exactly as `camera_ingest` renders it live
//! ([`rcmot_render::Renderer`]: the recording's scenario — its `scenario.toml` copy, with the
//! recording's duration, over which the scene loops ([`recording_scenario`]) — and seed, the
//! preset's weather), put in
//! a [`CameraFrameHeader`] like the live sample, and detected by the same
//! [`PixelDetector`] as `camera_detect` (letterbox from the frame's bytes, the model, decode,
//! class mapping). Rows carry the box simulator's times (`offset + j · period`, the recording's
//! `camera.csv` time base), so both camera CSVs of a recording are interchangeable; a frame of a
//! camera outage is not rendered and has no rows, as in the box simulator's file.
//!
//! What the CSV cannot carry: the crop descriptor (feature slots 72..128) — replaying the CSV
//! recomputes the geometric feature from the boxes; neither the built-in CFD nor the tracker
//! reads the crop slots.

use crate::OfflineError;
use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use rcmot_recording::{CameraRow, Recording};
use rcmot_render::{RenderOptions, Renderer};
use shm_types::{CameraDetections, CameraFrameHeader, FrameHeader, ObjectClass, PixelFormat};
use std::path::Path;

/// What [`detect_rendered`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PixelCameraSummary {
    /// Camera frames of the recording.
    pub frames: u64,
    /// Frames rendered and detected.
    pub detected: u64,
    /// Frames of a camera outage (not rendered).
    pub outage: u64,
    /// Rows written (boxes).
    pub rows: u64,
    /// Boxes of a class that is not an rcmot class (dropped), from the detector's counters.
    pub unknown_class: u64,
}

/// The scenario a simulated recording was made from: its `scenario.toml` copy (which has the
/// recording's duration: `rcmot sim --seconds` changes it, and the scene loops over it), else
/// the preset named in `meta.json` with the recording's duration.
pub fn recording_scenario(
    rec: &Recording,
    meta: &rcmot_recording::Meta,
) -> Result<rcmot_sim::Scenario, String> {
    if rec.scenario.is_file() {
        let p = rec.scenario.display().to_string();
        return rcmot_sim::Scenario::load(&p).map_err(|e| format!("{p}: {e}"));
    }
    let mut s = rcmot_sim::Scenario::load(&meta.scenario).map_err(|e| {
        format!(
            "scenario {:?} of meta.json (producer {:?}): {e}; the pixel camera renders the \
                 simulated scene, so it needs a simulated recording (`rcmot sim`)",
            meta.scenario, meta.producer
        )
    })?;
    if meta.duration_s > 0.0 {
        s.duration_s = meta.duration_s;
    }
    Ok(s)
}

/// The pixel camera as a frame source: renders frame `j` of the recording and detects it, one
/// frame at a time (what [`detect_rendered`] writes to a file, and what the offline pipeline's
/// camera stage runs in place of `camera.csv` when it is given a detector: then the
/// detections carry the crop descriptor or the CFD image branch's embedding, which a CSV cannot).
pub struct PixelFrames {
    renderer: Renderer,
    det: PixelDetector,
    size: (u32, u32),
    offset: i64,
    period: f64,
    rgb: Vec<u8>,
    next: u64,
    summary: PixelCameraSummary,
}

impl std::fmt::Debug for PixelFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PixelFrames")
            .field("size", &self.size)
            .field("next", &self.next)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

impl PixelFrames {
    /// Opens the renderer of the simulated recording `rec` and loads `detector`.
    pub fn open(rec: &Recording, detector: &PixelDetectorConfig) -> Result<Self, OfflineError> {
        let meta = rec.read_meta()?;
        let pixel_err = |reason: String| OfflineError::PixelCamera {
            recording: rec.dir.clone(),
            reason,
        };
        let scenario = recording_scenario(rec, &meta).map_err(pixel_err)?;
        let det = PixelDetector::load(detector).map_err(|source| OfflineError::Camera {
            path: detector.model.clone(),
            source,
        })?;
        let renderer = Renderer::new(&scenario, meta.seed, RenderOptions::default());
        let (w, h) = renderer.image_size();
        if (w, h) != (meta.image_width, meta.image_height) {
            return Err(pixel_err(format!(
                "the renderer draws {w}×{h} but meta.json says {}×{}",
                meta.image_width, meta.image_height
            )));
        }
        // Frame times as the box simulator stamps them (they do not depend on the duration).
        let scenario_ref = if rec.scenario.is_file() {
            rec.scenario.display().to_string()
        } else {
            meta.scenario.clone()
        };
        let times = rcmot_sim::live::LiveCamera::new(&scenario_ref, meta.seed)
            .map_err(|e| pixel_err(format!("camera timing: {e}")))?;
        Ok(Self {
            renderer,
            det,
            size: (w, h),
            offset: times.offset_ns(),
            period: times.period_ns() as f64,
            rgb: vec![0u8; 3 * w as usize * h as usize],
            next: 0,
            summary: PixelCameraSummary {
                frames: meta.camera_frames,
                ..PixelCameraSummary::default()
            },
        })
    }

    /// Renders and detects the next frame that is not in a camera outage into `out` (its
    /// `frame.seq` is the frame index, `t_capture_ns` its recording time); `Ok(None)` after
    /// the last frame.
    pub fn next(
        &mut self,
        rec_dir: &Path,
        out: &mut CameraDetections,
    ) -> Result<Option<u64>, OfflineError> {
        let pixel_err = |reason: String| OfflineError::PixelCamera {
            recording: rec_dir.to_path_buf(),
            reason,
        };
        let (w, h) = self.size;
        while self.next < self.summary.frames {
            let j = self.next;
            self.next += 1;
            if self.renderer.in_outage(j) {
                self.summary.outage += 1;
                continue;
            }
            let stride = 3 * w as usize;
            self.renderer
                .render(j, &mut self.rgb, stride)
                .map_err(|e| pixel_err(format!("rendering camera frame {j}: {e}")))?;
            let t_ns = (self.offset as f64 + j as f64 * self.period)
                .max(0.0)
                .round() as u64;
            let hdr = CameraFrameHeader::packed(
                FrameHeader {
                    seq: j,
                    t_capture_ns: t_ns,
                    ..FrameHeader::default()
                },
                w,
                h,
                PixelFormat::Rgb8,
            );
            self.det
                .detect(&hdr, &self.rgb, out)
                .map_err(|e| pixel_err(format!("detecting camera frame {j}: {e}")))?;
            self.summary.detected += 1;
            self.summary.rows += out.as_slice().len() as u64;
            return Ok(Some(j));
        }
        Ok(None)
    }

    /// The RGB8 pixels of the last rendered frame (`width × height × 3`, packed).
    pub fn pixels(&self) -> (&[u8], u32, u32) {
        (&self.rgb, self.size.0, self.size.1)
    }

    /// Frames of the recording.
    pub fn frames(&self) -> u64 {
        self.summary.frames
    }

    /// What it did so far.
    pub fn summary(&self) -> PixelCameraSummary {
        PixelCameraSummary {
            unknown_class: self.det.stats().unknown_class,
            ..self.summary
        }
    }
}

/// Renders and detects every camera frame of the simulated recording `rec` with `detector`
/// (see the module docs) and writes the boxes to `out_csv` (`camera.csv` format).
/// `progress(done, total)` is called after each frame.
pub fn detect_rendered(
    rec: &Recording,
    detector: &PixelDetectorConfig,
    out_csv: &Path,
    mut progress: impl FnMut(u64, u64),
) -> Result<PixelCameraSummary, OfflineError> {
    let mut frames = PixelFrames::open(rec, detector)?;
    let total = frames.frames();
    let mut out = Box::new(CameraDetections::EMPTY);
    let mut rows: Vec<CameraRow> = Vec::new();
    progress(0, total);
    while let Some(j) = frames.next(&rec.dir, &mut out)? {
        progress(j, total);
        let t_ns = out.frame.t_capture_ns;
        for d in out.as_slice() {
            rows.push(CameraRow {
                frame: j,
                t_ns,
                class: ObjectClass::from_u8(d.class),
                conf: d.confidence,
                u0: d.u0,
                v0: d.v0,
                u1: d.u1,
                v1: d.v1,
            });
        }
    }
    progress(total, total);
    rcmot_recording::write_camera_csv(out_csv, &rows)?;
    Ok(frames.summary())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording shorter than its preset loops the scene over the recording's duration: the
    /// renderer must see that duration, not the preset's (else every frame after the preset's
    /// duration showed the scene from one preset-duration earlier).
    #[test]
    fn the_recording_scenario_has_the_recording_duration() {
        let dir = tempfile::tempdir().unwrap();
        let preset = rcmot_sim::Scenario::load("controlled-1").unwrap();
        assert!(preset.duration_s > 1.0);
        rcmot_sim::write_recording(
            &preset,
            dir.path(),
            &rcmot_sim::RecordOptions {
                seconds: Some(0.5),
                seed: Some(3),
            },
            &mut |_, _| {},
        )
        .unwrap();
        let rec = Recording::open(dir.path()).unwrap();
        let meta = rec.read_meta().unwrap();
        let s = recording_scenario(&rec, &meta).unwrap();
        assert_eq!(s.duration_s, 0.5);
        // Without the scenario.toml copy, the preset with the recording's duration.
        std::fs::remove_file(&rec.scenario).unwrap();
        let s = recording_scenario(&rec, &meta).unwrap();
        assert_eq!((s.name.as_str(), s.duration_s), ("controlled-1", 0.5));
    }
}
