//! Offline replay of a recording (feature `offline`): the whole pipeline in one process with
//! the same stage code — `rcmot_calibrate::offline::run_recording` (adc.bin → `RadFft` →
//! `RadarDetector`, camera.csv → `CameraDetections`, `OnlineCalibrator`) feeding a
//! [`TrackNode`] in time order; each input is followed by `poll` with `now` = the frame's
//! timestamp, so pairing and timeouts behave as live. Deterministic: same input → same output.
//! `rcmot replay` writes the result to files.
//!
//! ```no_run
//! use rcmot_track::offline::replay;
//! let r = replay("rec/".as_ref(), Default::default(), Default::default(), true, None, &mut |_, _| {}).unwrap();
//! println!("{} fusion track rows", r.tracks[2].len());
//! ```

use crate::{NoCfd, TrackConfig, TrackNode};
use anyhow::{Context, Result};
use rcmot_calibrate::CalibConfig;
use rcmot_calibrate::offline::{Event, run_recording};
use rcmot_recording::{Recording, TrackRow};
use shm_types::{ObjectClass, TrackerKind, Tracks};
use std::fmt::Write as _;
use std::path::Path;

/// Everything a replay produced, in memory.
#[derive(Debug, Default)]
pub struct ReplayOutput {
    /// Track rows per tracker (indexed by `TrackerKind as usize`).
    pub tracks: [Vec<TrackRow>; 3],
    /// `detections_radar.csv` text.
    pub detections_csv: String,
    /// Final calibration.
    pub calibration: Option<shm_types::Calibration>,
    /// Node counters.
    pub stats: crate::TrackNodeStats,
    /// Radar frames processed / camera frames processed.
    pub frames: (u64, u64),
}

/// Collects the rows of one tracker: one row per track per radar frame index; a later update
/// that maps to the same frame replaces the earlier one (camera-driven steps can be denser).
#[derive(Debug, Default)]
struct Collector {
    rows: Vec<TrackRow>,
    cur_frame: Option<u64>,
    cur_start: usize,
}

impl Collector {
    fn push(&mut self, frame: u64, t: &Tracks) {
        if self.cur_frame == Some(frame) {
            self.rows.truncate(self.cur_start);
        } else {
            self.cur_frame = Some(frame);
            self.cur_start = self.rows.len();
        }
        for tr in t.as_slice() {
            self.rows.push(TrackRow {
                frame,
                t_ns: t.t_update_ns,
                id: tr.id,
                class: ObjectClass::from_u8(tr.class),
                x: tr.x_m,
                y: tr.y_m,
                vx: tr.vx_mps,
                vy: tr.vy_mps,
            });
        }
    }
}

/// Runs the pipeline on `dir` and returns the outputs (no files written). `progress(done, total)`
/// is called after every radar frame.
pub fn replay(
    dir: &Path,
    track_cfg: TrackConfig,
    calib_cfg: CalibConfig,
    use_cfd: bool,
    initial: Option<shm_types::Calibration>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ReplayOutput> {
    let rec =
        Recording::open(dir).with_context(|| format!("opening recording {}", dir.display()))?;
    let meta = rec
        .read_meta()
        .with_context(|| format!("reading {}", rec.meta.display()))?;
    let period = meta.radar_period_ns.max(1);
    let t0 = meta.t0_wall_ns;
    let total = meta.radar_frames;
    let mut done = 0u64;
    let frame_of = |t: u64| -> u64 { (t.saturating_sub(t0) + period / 2) / period };

    let mut node = TrackNode::new(track_cfg).context("tracker configuration")?;
    if !use_cfd {
        node.set_cfd(Box::new(NoCfd));
    }
    if let Some(c) = &initial {
        node.on_calibration(c);
    }
    let mut out = Box::new([Tracks::EMPTY; 3]);
    let mut collectors: [Collector; 3] = Default::default();
    let mut detections_csv = String::from(
        "frame,t_ns,range_m,azimuth_rad,x_m,y_m,velocity_mps,snr_db,extent_range_m,extent_cross_m,class\n",
    );
    let mut poll = |node: &mut TrackNode, now: u64, out: &mut [Tracks; 3]| {
        while node.poll(now, out) {
            let frame = frame_of(out[TrackerKind::Fusion as usize].t_update_ns);
            for (c, t) in collectors.iter_mut().zip(out.iter()) {
                c.push(frame, t);
            }
        }
    };
    let summary = run_recording(dir, &Default::default(), &[calib_cfg], |ev| match ev {
        Event::Radar(d) => {
            let t = d.frame.t_capture_ns;
            for r in d.as_slice() {
                let _ = writeln!(
                    detections_csv,
                    "{},{},{:.4},{:.5},{:.4},{:.4},{:.4},{:.2},{:.3},{:.3},{}",
                    d.frame.seq,
                    t,
                    r.range_m,
                    r.azimuth_rad,
                    r.x_m,
                    r.y_m,
                    r.velocity_mps,
                    r.snr_db,
                    r.extent_range_m,
                    r.extent_cross_m,
                    ObjectClass::from_u8(r.class).name()
                );
            }
            node.on_radar(d, t);
            poll(&mut node, t, &mut out);
            done += 1;
            progress(done, total);
        }
        Event::Camera { detections, .. } => {
            let t = detections.frame.t_capture_ns;
            node.on_camera(detections, t);
            poll(&mut node, t, &mut out);
        }
        Event::Estimate { calibration, .. } => node.on_calibration(calibration),
    })
    .with_context(|| format!("replaying {}", dir.display()))?;
    poll(&mut node, u64::MAX, &mut out);
    let calibration = summary
        .final_calibrations
        .first()
        .copied()
        .flatten()
        .or(initial);
    Ok(ReplayOutput {
        tracks: collectors.map(|c| c.rows),
        detections_csv,
        calibration,
        stats: node.stats(),
        frames: (summary.radar_frames, summary.camera_frames),
    })
}
