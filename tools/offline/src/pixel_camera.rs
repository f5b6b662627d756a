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

/// Renders and detects every camera frame of the simulated recording `rec` with `detector`
/// (see the module docs) and writes the boxes to `out_csv` (`camera.csv` format).
/// `progress(done, total)` is called after each frame.
pub fn detect_rendered(
    rec: &Recording,
    detector: &PixelDetectorConfig,
    out_csv: &Path,
    mut progress: impl FnMut(u64, u64),
) -> Result<PixelCameraSummary, OfflineError> {
    let meta = rec.read_meta()?;
    let pixel_err = |reason: String| OfflineError::PixelCamera {
        recording: rec.dir.clone(),
        reason,
    };
    let scenario = recording_scenario(rec, &meta).map_err(pixel_err)?;
    let mut det = PixelDetector::load(detector).map_err(|source| OfflineError::Camera {
        path: detector.model.clone(),
        source,
    })?;
    let mut r = Renderer::new(&scenario, meta.seed, RenderOptions::default());
    let (w, h) = r.image_size();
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
    let (offset, period) = (times.offset_ns(), times.period_ns());
    let stride = 3 * w as usize;
    let mut rgb = vec![0u8; stride * h as usize];
    let mut out = Box::new(CameraDetections::EMPTY);
    let mut rows: Vec<CameraRow> = Vec::new();
    let mut s = PixelCameraSummary {
        frames: meta.camera_frames,
        ..PixelCameraSummary::default()
    };
    for j in 0..meta.camera_frames {
        progress(j, meta.camera_frames);
        if r.in_outage(j) {
            s.outage += 1;
            continue;
        }
        r.render(j, &mut rgb, stride)
            .map_err(|e| pixel_err(format!("rendering camera frame {j}: {e}")))?;
        let t_ns = (offset as f64 + j as f64 * period as f64).max(0.0).round() as u64;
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
        det.detect(&hdr, &rgb, &mut out)
            .map_err(|e| pixel_err(format!("detecting camera frame {j}: {e}")))?;
        s.detected += 1;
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
    progress(meta.camera_frames, meta.camera_frames);
    s.rows = rows.len() as u64;
    s.unknown_class = det.stats().unknown_class;
    rcmot_recording::write_camera_csv(out_csv, &rows)?;
    Ok(s)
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
