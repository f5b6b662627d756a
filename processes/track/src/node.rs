//! [`TrackNode`]: the logic of process `track` without IPC — three trackers (radar, camera,
//! fusion) driven by radar frames, each paired with the nearest camera frame in time.
//!
//! Scheduling (all times are the frames' `t_capture_ns`, or the arrival time `now_ns` when a
//! frame has none; `now_ns` is only used for timeouts):
//! - A radar frame is processed once its camera partner is decided: a camera frame at or after
//!   its time has arrived, or it has waited `pairing.wait_ms`, or the camera is down. It is paired
//!   with the nearest camera frame within `pairing.tolerance_ms` (if any).
//! - The radar tracker updates on every radar frame; the camera tracker on every paired camera
//!   frame (and with empty updates while the camera is down, so its tracks age out); the fusion
//!   tracker on every step with the fused measurements.
//! - The radar is *down* after `pairing.radar_timeout_ms` without a radar frame (counted from the first
//!   event when none ever came): then every camera frame drives a step on its own
//!   (`FLAG_RADAR_MISSING`; fusion continues on camera positions, the radar tracker gets empty
//!   updates). The camera being down is the mirror case (`FLAG_CAMERA_MISSING`).
//! - Before any calibration arrives, camera detections cannot be placed in the radar frame: the
//!   camera tracker stays empty, fusion runs on radar only, every output carries
//!   `FLAG_UNCALIBRATED`, and this is logged once at `info` (per frame at `trace`).
//!
//! Call [`TrackNode::poll`] after every input and at [`TrackNode::next_deadline_ns`]; it performs
//! at most one step per call, so loop until it returns false.
//!
//! ```
//! use rcmot_track::{TrackConfig, TrackNode};
//! use shm_types::{RadarDetection, RadarDetections, Tracks};
//! let mut node = TrackNode::new(TrackConfig::default()).unwrap();
//! let mut out = Box::new([Tracks::EMPTY; 3]);
//! let mut dets = Box::new(RadarDetections::EMPTY);
//! // Radar only: output once it has `lifecycle.radar_only_min_hits` (12) hits.
//! for i in 0..12u64 {
//!     let t = i * 33_333_333;
//!     dets.clear();
//!     dets.frame.seq = i;
//!     dets.frame.t_capture_ns = t + 1;
//!     // Moving away at 1 m/s (a static reflector would be held back until the clutter map
//!     // has learned the scene).
//!     dets.push(RadarDetection { x_m: 0.0, y_m: 10.0 + 0.033 * i as f32, range_m: 10.0, velocity_mps: 1.0, ..RadarDetection::ZERO });
//!     node.on_radar(&dets, t + 1);
//!     // No camera ever: after the camera timeout radar frames are processed at once.
//!     while node.poll(t + 200_000_000, &mut out) {}
//! }
//! assert_eq!(out[2].as_slice().len(), 1); // one fusion track
//! ```

use crate::config::{TrackConfig, TrackConfigError};
use crate::fusion::{Fuser, RadarClusterer, camera_measurement};
#[cfg(test)]
use crate::tracker::IDS_PER_GENERATION;
use crate::tracker::{MAX_MEASUREMENTS, Measurement, Tracker, id_base};
use crate::view::CameraView;
use rcmot_assoc::cfd::{BuiltinCfd, CommonFeatureDiscriminator, FrameView};
use rcmot_assoc::pairing::FrameRing;
use shm_types::{Calibration, CameraDetections, FrameHeader, RadarDetections, TrackerKind, Tracks};
use tracing::{info, trace};

const RADAR_QUEUE: usize = 4;
const CAMERA_RING: usize = 8;

/// Frame and step counters of a [`TrackNode`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackNodeStats {
    /// Radar frames received.
    pub radar_frames: u64,
    /// Camera frames received.
    pub camera_frames: u64,
    /// Steps driven by a radar frame.
    pub radar_steps: u64,
    /// Radar steps that had a camera partner.
    pub paired_steps: u64,
    /// Steps driven by a camera frame alone (radar down).
    pub camera_steps: u64,
    /// Radar frames dropped because the queue was full (poll not called often enough).
    pub radar_dropped: u64,
    /// Camera frames discarded without being used.
    pub camera_unused: u64,
    /// Steps without a calibration.
    pub uncalibrated_steps: u64,
}

#[derive(Debug, Clone)]
struct RadarSlot {
    dets: RadarDetections,
    arrival_ns: u64,
}

/// The tracking node: see the [module docs](self).
pub struct TrackNode {
    cfg: TrackConfig,
    trackers: [Tracker; 3],
    fuser: Fuser,
    /// The radar tracker's own clustering: anchored on its own tracks, so the radar-only
    /// baseline never sees what the camera taught the fusion tracker (a walker's class).
    radar_clusterer: RadarClusterer,
    /// Visibility under the current calibration and image size, and what it was made for.
    view: Option<CameraView>,
    view_key: (u64, u32, u32),
    cfd: Box<dyn CommonFeatureDiscriminator + Send>,
    calib: Option<Calibration>,
    radar_q: Box<[RadarSlot]>,
    radar_head: usize,
    radar_len: usize,
    /// Camera frames waiting for a radar partner (the shared pairer, each frame used once).
    camera: FrameRing<CameraDetections>,
    meas: Vec<Measurement>,
    first_event_ns: Option<u64>,
    last_radar_arrival_ns: Option<u64>,
    last_camera_arrival_ns: Option<u64>,
    last_step_ns: Option<u64>,
    stats: TrackNodeStats,
    uncalibrated_logged: bool,
}

impl std::fmt::Debug for TrackNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrackNode")
            .field("cfg", &self.cfg)
            .field("stats", &self.stats)
            .field("calibrated", &self.calib.is_some())
            .finish_non_exhaustive()
    }
}

fn frame_time(h: &FrameHeader, fallback_ns: u64) -> u64 {
    if h.t_capture_ns != 0 {
        h.t_capture_ns
    } else {
        fallback_ns
    }
}

fn ms_to_ns(ms: f32) -> u64 {
    (ms.max(0.0) as f64 * 1e6) as u64
}

impl TrackNode {
    /// A node with the given configuration (validated) and `rcmot_assoc`'s calibration-free
    /// `BuiltinCfd` for fusion stage 1 (replace it with [`TrackNode::set_cfd`]).
    ///
    /// Track ids start at [`id_base`]`(rcmot_ipc::start_generation())`: 1 for a first start (and
    /// wherever `RCMOT_START_GENERATION` is unset, e.g. the offline replay), above every id of
    /// the earlier starts when the supervisor restarted `track`, so that ids are never reused
    /// within a run.
    pub fn new(cfg: TrackConfig) -> Result<Self, TrackConfigError> {
        Self::with_start_generation(cfg, rcmot_ipc::start_generation())
    }

    /// [`TrackNode::new`] for an explicit start generation (ids from [`id_base`]`(generation)`).
    pub fn with_start_generation(
        cfg: TrackConfig,
        generation: u64,
    ) -> Result<Self, TrackConfigError> {
        cfg.validate()?;
        let base = id_base(generation);
        let mut trackers = TrackerKind::ALL.map(|k| Tracker::new(k, &cfg).with_id_base(base));
        trackers[TrackerKind::Fusion as usize]
            .set_hide_radar_only_after(cfg.fusion.hide_radar_only_after);
        let radar_slot = RadarSlot {
            dets: RadarDetections::EMPTY,
            arrival_ns: 0,
        };
        Ok(Self {
            cfg,
            trackers,
            fuser: Fuser::new(&cfg),
            radar_clusterer: RadarClusterer::new(&cfg),
            view: None,
            view_key: (0, 0, 0),
            cfd: Box::new(BuiltinCfd::default()),
            calib: None,
            radar_q: vec![radar_slot; RADAR_QUEUE].into_boxed_slice(),
            radar_head: 0,
            radar_len: 0,
            camera: FrameRing::new(CAMERA_RING, CameraDetections::EMPTY),
            meas: Vec::with_capacity(MAX_MEASUREMENTS),
            first_event_ns: None,
            last_radar_arrival_ns: None,
            last_camera_arrival_ns: None,
            last_step_ns: None,
            stats: TrackNodeStats::default(),
            uncalibrated_logged: false,
        })
    }

    /// Uses `cfd` for fusion stage 1 (`rcmot_track::fusion::NoCfd` turns stage 1 off).
    pub fn set_cfd(&mut self, cfd: Box<dyn CommonFeatureDiscriminator + Send>) {
        self.cfd = cfd;
    }

    /// The configuration.
    pub fn config(&self) -> &TrackConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> TrackNodeStats {
        self.stats
    }

    /// The tracker of `kind`.
    pub fn tracker(&self, kind: TrackerKind) -> &Tracker {
        &self.trackers[kind as usize]
    }

    /// The calibration in use, if any.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calib.as_ref()
    }

    /// Queues a radar frame that arrived at `now_ns`. If [`RADAR_QUEUE`](self) (4) frames are
    /// already waiting the oldest is dropped and counted.
    pub fn on_radar(&mut self, dets: &RadarDetections, now_ns: u64) {
        self.first_event_ns.get_or_insert(now_ns);
        self.last_radar_arrival_ns = Some(now_ns);
        self.stats.radar_frames += 1;
        if self.radar_len == RADAR_QUEUE {
            self.radar_head = (self.radar_head + 1) % RADAR_QUEUE;
            self.radar_len -= 1;
            self.stats.radar_dropped += 1;
        }
        let slot = &mut self.radar_q[(self.radar_head + self.radar_len) % RADAR_QUEUE];
        slot.dets.clone_from(dets);
        slot.arrival_ns = now_ns;
        self.radar_len += 1;
    }

    /// Stores a camera frame that arrived at `now_ns` (replacing the oldest of the 8 kept).
    pub fn on_camera(&mut self, dets: &CameraDetections, now_ns: u64) {
        self.first_event_ns.get_or_insert(now_ns);
        self.last_camera_arrival_ns = Some(now_ns);
        self.stats.camera_frames += 1;
        let t = frame_time(&dets.frame, now_ns);
        // Free slot, else the oldest.
        if self.camera.push(dets, t) {
            self.stats.camera_unused += 1;
        }
    }

    /// Uses `calib` from now on (ignored unless `calib.is_valid()`).
    pub fn on_calibration(&mut self, calib: &Calibration) {
        if calib.is_valid() {
            if self.calib.is_none() {
                info!(
                    epoch = calib.epoch,
                    "calibration received: camera detections are placed from now on"
                );
            }
            self.calib = Some(*calib);
        }
    }

    fn down(&self, last: Option<u64>, now_ns: u64, timeout_ms: f32) -> bool {
        let since = last.or(self.first_event_ns).unwrap_or(now_ns);
        now_ns.saturating_sub(since) > ms_to_ns(timeout_ms)
    }

    /// True when no radar frame came for `pairing.radar_timeout_ms`.
    pub fn radar_down(&self, now_ns: u64) -> bool {
        self.down(
            self.last_radar_arrival_ns,
            now_ns,
            self.cfg.pairing.radar_timeout_ms,
        )
    }

    /// True when no camera frame came for `pairing.camera_timeout_ms`.
    pub fn camera_down(&self, now_ns: u64) -> bool {
        self.down(
            self.last_camera_arrival_ns,
            now_ns,
            self.cfg.pairing.camera_timeout_ms,
        )
    }

    /// When [`TrackNode::poll`] should be called next at the latest if no input arrives.
    pub fn next_deadline_ns(&self) -> Option<u64> {
        let cam_down_at = self
            .last_camera_arrival_ns
            .or(self.first_event_ns)
            .map(|t| t + ms_to_ns(self.cfg.pairing.camera_timeout_ms) + 1);
        if self.radar_len > 0 {
            let r = &self.radar_q[self.radar_head];
            let wait = r.arrival_ns + ms_to_ns(self.cfg.pairing.wait_ms);
            return Some(cam_down_at.map_or(wait, |c| c.min(wait)));
        }
        if !self.camera.is_empty() {
            return self
                .last_radar_arrival_ns
                .or(self.first_event_ns)
                .map(|t| t + ms_to_ns(self.cfg.pairing.radar_timeout_ms) + 1);
        }
        None
    }

    /// Performs at most one tracking step that is due at `now_ns` and writes the three track
    /// lists into `out` (indexed by `TrackerKind as usize`: radar, camera, fusion). Returns
    /// true when `out` holds new tracks.
    pub fn poll(&mut self, now_ns: u64, out: &mut [Tracks; 3]) -> bool {
        if self.radar_len > 0 {
            let r = &self.radar_q[self.radar_head];
            let t_r = frame_time(&r.dets.frame, r.arrival_ns);
            let decided = self.camera_down(now_ns)
                || self.camera.any_at_or_after(t_r)
                || now_ns.saturating_sub(r.arrival_ns) >= ms_to_ns(self.cfg.pairing.wait_ms);
            if !decided {
                return false;
            }
            let tol = ms_to_ns(self.cfg.pairing.tolerance_ms);
            let best = self.camera.nearest(t_r, tol);
            let cam_down = self.camera_down(now_ns);
            self.step_radar(best, cam_down, out);
            self.radar_head = (self.radar_head + 1) % RADAR_QUEUE;
            self.radar_len -= 1;
            // Camera frames too old for any later radar frame are dropped.
            let stale = self.camera.retire(|t| t.saturating_add(tol) < t_r);
            self.stats.camera_unused += stale as u64;
            self.delay();
            return true;
        }
        if self.radar_down(now_ns) {
            let last = self.last_step_ns;
            // Frames not after the last step can no longer be stepped in order.
            let late = self.camera.retire(|t| last.is_some_and(|l| t <= l));
            self.stats.camera_unused += late as u64;
            if let Some(j) = self.camera.oldest() {
                self.step_camera(j, out);
                self.delay();
                return true;
            }
        }
        false
    }

    fn delay(&self) {
        if self.cfg.debug_delay_ms > 0.0 {
            std::thread::sleep(std::time::Duration::from_secs_f64(
                self.cfg.debug_delay_ms as f64 * 1e-3,
            ));
        }
    }

    fn note_calibration(&mut self) -> Option<Calibration> {
        let calib = self.calib.filter(|c| c.is_valid());
        if calib.is_none() {
            self.stats.uncalibrated_steps += 1;
            if !self.uncalibrated_logged {
                self.uncalibrated_logged = true;
                info!(
                    "no calibration yet: camera detections cannot be placed in the radar frame; \
                     the camera tracker stays empty and fusion runs on radar only until one arrives"
                );
            } else {
                trace!("step without calibration");
            }
        }
        calib
    }

    fn step_radar(&mut self, cam: Option<usize>, camera_down: bool, out: &mut [Tracks; 3]) {
        let calib = self.note_calibration();
        let cfg = self.cfg;
        let r = &self.radar_q[self.radar_head];
        let t_r = frame_time(&r.dets.frame, r.arrival_ns);
        let radar = r.dets.as_slice();

        // Camera tracker.
        let camera = cam.and_then(|j| self.camera.get(j));
        match (camera, calib.as_ref()) {
            (Some((c, t_c)), Some(cal)) => {
                self.meas.clear();
                self.meas.extend(
                    c.as_slice()
                        .iter()
                        .filter_map(|d| camera_measurement(d, cal, &cfg)),
                );
                self.trackers[TrackerKind::Camera as usize].update(t_c, &self.meas, &cfg);
            }
            (None, _) if camera_down => {
                self.trackers[TrackerKind::Camera as usize].update(t_r, &[], &cfg);
            }
            _ => {}
        }

        // Fusion.
        let view = match (camera, calib.as_ref()) {
            (Some((c, _)), Some(cal)) => {
                let (w, h) = (c.image_width, c.image_height);
                Self::update_view(&mut self.view, &mut self.view_key, cal, w, h)
            }
            _ => None,
        };
        self.trackers[TrackerKind::Fusion as usize].set_camera_view(view);
        self.trackers[TrackerKind::Fusion as usize].set_radar_up(true);
        let cam_dets = camera.map_or(&[][..], |(c, _)| c.as_slice());
        let view = FrameView {
            t_radar_ns: t_r,
            t_camera_ns: camera.map_or(t_r, |(_, t)| t),
            radar,
            camera: cam_dets,
            image_width: camera.map_or(0, |(c, _)| c.image_width),
            image_height: camera.map_or(0, |(c, _)| c.image_height),
        };
        if cfg.cluster.track_split_mps > 0.0 {
            self.trackers[TrackerKind::Fusion as usize].anchors(
                t_r,
                &cfg,
                self.fuser.track_anchors(),
            );
        }
        self.fuser.fuse(
            &view,
            calib.as_ref(),
            self.cfd.as_mut(),
            &cfg,
            &mut self.meas,
        );
        self.trackers[TrackerKind::Fusion as usize].update(t_r, &self.meas, &cfg);
        // Radar tracker, on radar objects clustered around its own tracks (without anchors the
        // fuser's clusters are the same).
        let radar_tracker = &mut self.trackers[TrackerKind::Radar as usize];
        let objects = if cfg.cluster.track_split_mps > 0.0 {
            radar_tracker.anchors(t_r, &cfg, &mut self.radar_clusterer.anchors);
            self.radar_clusterer
                .cluster_like(radar, self.fuser.clusterer(), &cfg);
            &self.radar_clusterer.clusters
        } else {
            self.fuser.radar_objects()
        };
        radar_tracker.update(t_r, objects, &cfg);

        let mut flags = 0;
        if camera.is_none() {
            flags |= Tracks::FLAG_CAMERA_MISSING;
        }
        if calib.is_none() {
            flags |= Tracks::FLAG_UNCALIBRATED;
        }
        trace!(
            seq = r.dets.frame.seq,
            radar = radar.len(),
            camera = cam_dets.len(),
            fused = self.meas.len(),
            "radar step"
        );
        let header = r.dets.frame;
        self.stats.radar_steps += 1;
        if let Some(j) = cam {
            self.stats.paired_steps += 1;
            self.camera.take(j);
        }
        self.last_step_ns = Some(self.last_step_ns.map_or(t_r, |l| l.max(t_r)));
        self.write(out, &header, t_r, flags);
    }

    fn step_camera(&mut self, j: usize, out: &mut [Tracks; 3]) {
        let calib = self.note_calibration();
        let cfg = self.cfg;
        let Some((c, t_c)) = self.camera.get(j) else {
            return;
        };
        self.trackers[TrackerKind::Radar as usize].update(t_c, &[], &cfg);
        self.meas.clear();
        if let Some(cal) = calib.as_ref() {
            self.meas.extend(
                c.as_slice()
                    .iter()
                    .filter_map(|d| camera_measurement(d, cal, &cfg)),
            );
            self.trackers[TrackerKind::Camera as usize].update(t_c, &self.meas, &cfg);
        }
        // Fusion without radar: unmatched camera detections at their calibrated positions.
        let view = match calib.as_ref() {
            Some(cal) => {
                let (w, h) = (c.image_width, c.image_height);
                Self::update_view(&mut self.view, &mut self.view_key, cal, w, h)
            }
            None => None,
        };
        self.trackers[TrackerKind::Fusion as usize].set_camera_view(view);
        self.trackers[TrackerKind::Fusion as usize].set_radar_up(false);
        self.trackers[TrackerKind::Fusion as usize].update(t_c, &self.meas, &cfg);
        let mut flags = Tracks::FLAG_RADAR_MISSING;
        if calib.is_none() {
            flags |= Tracks::FLAG_UNCALIBRATED;
        }
        trace!(seq = c.frame.seq, camera = self.meas.len(), "camera step");
        let header = c.frame;
        self.stats.camera_steps += 1;
        self.camera.take(j);
        self.last_step_ns = Some(self.last_step_ns.map_or(t_c, |l| l.max(t_c)));
        self.write(out, &header, t_c, flags);
    }

    /// The camera view of `calib` for a `w × h` image, recomputed only when either changed.
    fn update_view(
        view: &mut Option<CameraView>,
        key: &mut (u64, u32, u32),
        calib: &Calibration,
        w: u32,
        h: u32,
    ) -> Option<CameraView> {
        let k = (calib.epoch, w, h);
        if *key != k {
            *key = k;
            *view = CameraView::new(calib, w, h);
        }
        *view
    }

    fn write(&self, out: &mut [Tracks; 3], header: &FrameHeader, t_ns: u64, flags: u32) {
        for (k, o) in out.iter_mut().enumerate() {
            self.trackers[k].write(o, &self.cfg);
            o.frame = *header;
            o.t_update_ns = t_ns;
            o.flags = flags;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{RadarDetection, RadarDetections};

    /// Fused ids a node of `generation` confirms for one object moving away, radar only.
    fn fused_ids(generation: u64) -> Vec<u64> {
        let mut node = TrackNode::with_start_generation(TrackConfig::default(), generation)
            .expect("default config is valid");
        let mut out = Box::new([Tracks::EMPTY; 3]);
        let mut dets = Box::new(RadarDetections::EMPTY);
        let mut ids = Vec::new();
        // Radar only: output from `lifecycle.radar_only_min_hits` hits on.
        for i in 0..20u64 {
            let t = 1 + i * 33_333_333;
            dets.clear();
            dets.frame.seq = i;
            dets.frame.t_capture_ns = t;
            dets.push(RadarDetection {
                x_m: 0.0,
                y_m: 10.0 + 0.033 * i as f32,
                range_m: 10.0,
                velocity_mps: 1.0,
                ..RadarDetection::ZERO
            });
            node.on_radar(&dets, t);
            while node.poll(t + 200_000_000, &mut out) {}
            ids.extend(
                out[TrackerKind::Fusion as usize]
                    .as_slice()
                    .iter()
                    .map(|tr| tr.id),
            );
        }
        ids.dedup();
        ids
    }

    #[test]
    fn a_restarted_node_continues_above_the_ids_of_earlier_starts() {
        assert_eq!(fused_ids(0), vec![1]);
        assert_eq!(fused_ids(1), vec![IDS_PER_GENERATION + 1]);
        assert_eq!(fused_ids(3), vec![3 * IDS_PER_GENERATION + 1]);
    }
}
