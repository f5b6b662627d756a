//! The viewer process: opens the subscribers, starts the [`Server`] and the image encoder, and
//! runs the receive loop.
//!
//! The loop waits on the tracks' wake service (tracks go out as soon as they arrive) for at most
//! [`MAX_IDLE_WAIT`], then drains every input. Each sample is converted and handed to the
//! [`Hub`] only if a client subscribed to its channel; a sample is never held past its
//! conversion. Images are rate-limited (`image_fps`), decimated into an owned buffer in the
//! loop and JPEG/PNG-encoded on the encoder thread; while the encoder is busy a frame is
//! skipped (counted), so encoding never delays the loop.

use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Sender, TrySendError};
use rcmot_ipc::{
    CommonArgs, Inbox, OpenError, ProcessContext, SeqTracker, SliceSubscriber, StageCounters,
    StartError, ValueSubscriber, WaitError,
};
use shm_types::{
    Calibration, CameraDetections, CameraFrameHeader, RadCubeHeader, RadarDetections,
    ServiceSizing, Tracks, service_names as names, wall_ns,
};

use crate::foxglove::Channel;
use crate::picture::{self, Rgb};
use crate::scene::{self, CompressedImage, Time, Trails};
use crate::server::{Hub, HubStats, Server, ServerError, ServerInfo};

/// Longest wait before every input is drained again (inputs other than the tracks have no
/// wake-up of their own here).
pub const MAX_IDLE_WAIT: Duration = Duration::from_millis(20);

/// Viewer settings (command line of `rcmot-viewer`).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewerConfig {
    /// Listen address (`127.0.0.1:8765`; port 0 picks a free one).
    pub listen: String,
    /// Most images per second per image channel.
    pub image_fps: f32,
    /// Camera images are decimated to at most this width.
    pub image_max_width: u32,
    /// JPEG quality of camera images (1..=100).
    pub jpeg_quality: u8,
    /// Dynamic range of the RA heatmap below its peak (dB).
    pub ra_dynamic_range_db: f32,
    /// Positions kept per track trail.
    pub trail_len: usize,
    /// Messages queued per client before drops.
    pub queue_len: usize,
    /// Field of view drawn in the bird's-eye view (degrees, full angle).
    pub fov_deg: f32,
    /// Range drawn in the bird's-eye view (metres).
    pub max_range_m: f32,
    /// Write the bound address (`host:port`) to this file once listening.
    pub addr_file: Option<std::path::PathBuf>,
}

impl Default for ViewerConfig {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:8765".into(),
            image_fps: 10.0,
            image_max_width: 640,
            jpeg_quality: 75,
            ra_dynamic_range_db: 40.0,
            trail_len: 40,
            queue_len: 64,
            fov_deg: 120.0,
            max_range_m: 50.0,
            addr_file: None,
        }
    }
}

impl ViewerConfig {
    /// Checks the ranges of the settings.
    pub fn validate(&self) -> Result<(), ViewerError> {
        let bad = |field: &'static str, msg: &str| {
            Err(ViewerError::Config {
                field,
                message: msg.to_owned(),
            })
        };
        if !(self.image_fps > 0.0 && self.image_fps <= 60.0) {
            return bad("image_fps", "must be in (0, 60]");
        }
        if !(16..=4096).contains(&self.image_max_width) {
            return bad("image_max_width", "must be in 16..=4096");
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return bad("jpeg_quality", "must be in 1..=100");
        }
        if !(self.ra_dynamic_range_db >= 1.0 && self.ra_dynamic_range_db <= 200.0) {
            return bad("ra_dynamic_range_db", "must be in [1, 200]");
        }
        if !(1..=10_000).contains(&self.trail_len) {
            return bad("trail_len", "must be in 1..=10000");
        }
        if !(1..=100_000).contains(&self.queue_len) {
            return bad("queue_len", "must be in 1..=100000");
        }
        if !(self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return bad("fov_deg", "must be in (0, 360]");
        }
        if !(self.max_range_m > 0.0 && self.max_range_m.is_finite()) {
            return bad("max_range_m", "must be positive");
        }
        Ok(())
    }
}

/// Errors of running the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// A setting is out of range.
    #[error("{field}: {message}")]
    Config {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Node or telemetry start-up failed.
    #[error(transparent)]
    Start(#[from] StartError),
    /// The tracks' wake service could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Waiting failed.
    #[error(transparent)]
    Wait(#[from] WaitError),
    /// The server could not start.
    #[error(transparent)]
    Server(#[from] ServerError),
    /// Writing the address file failed.
    #[error("writing {path}: {source}")]
    AddrFile {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The encoder thread could not start.
    #[error("starting the image encoder thread: {0}")]
    Thread(std::io::Error),
}

/// Opens an input, or logs why not and goes on without it (a view of the other inputs is
/// still useful; e.g. the RA power service allows one spare subscriber only).
fn optional<T>(what: &str, r: Result<T, OpenError>) -> Option<T> {
    match r {
        Ok(s) => Some(s),
        Err(e) => {
            tracing::warn!(input = what, error = %e, "input not available to the viewer");
            None
        }
    }
}

struct Job {
    channel: Channel,
    time: Time,
    log_time_ns: u64,
    rgb: Rgb,
    quality: u8,
}

/// Counters of the viewer, cumulative (logged at exit, also the telemetry counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ViewerStats {
    /// Samples taken from shared memory.
    pub received: u64,
    /// Samples converted and handed to the hub.
    pub published: u64,
    /// Gaps in the inputs' sequence numbers (iceoryx2 overflow of the viewer's queues).
    pub input_gaps: u64,
    /// Images skipped because the encoder was still busy.
    pub images_skipped: u64,
    /// Samples refused as malformed (bad camera header, RA size mismatch).
    pub rejected: u64,
    /// Hub counters (clients, queue drops).
    pub hub: HubStats,
}

/// The receive side: inputs, per-input state, rate limits.
pub struct Viewer {
    cfg: ViewerConfig,
    hub: Arc<Hub>,
    tracks: Vec<(Channel, ValueSubscriber<Tracks>, Trails, SeqTracker)>,
    radar: Option<ValueSubscriber<RadarDetections>>,
    camera: Option<ValueSubscriber<CameraDetections>>,
    calibration: Option<ValueSubscriber<Calibration>>,
    ra_power: Option<SliceSubscriber<f32, RadCubeHeader>>,
    frames: Option<SliceSubscriber<u8, CameraFrameHeader>>,
    last_calibration: Calibration,
    encoder: Option<Sender<Job>>,
    encoder_thread: Option<std::thread::JoinHandle<()>>,
    image_period_ns: u64,
    last_ra_ns: u64,
    last_frame_ns: u64,
    stats: ViewerStats,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer")
            .field("stats", &self.stats)
            .finish()
    }
}

impl Viewer {
    /// Opens every input on `node` (those that fail are left out with a warning) and starts the
    /// encoder thread.
    pub fn open(
        node: &rcmot_ipc::IpcNode,
        cfg: ViewerConfig,
        hub: Arc<Hub>,
    ) -> Result<Self, ViewerError> {
        let mut tracks = Vec::new();
        for (channel, name) in [
            (Channel::TracksFusion, names::TRACKS_FUSION),
            (Channel::TracksRadar, names::TRACKS_RADAR),
            (Channel::TracksCamera, names::TRACKS_CAMERA),
        ] {
            if let Some(s) = optional(
                name,
                ValueSubscriber::open(node, name, &ServiceSizing::TRACKS),
            ) {
                tracks.push((channel, s, Trails::new(cfg.trail_len), SeqTracker::new()));
            }
        }
        let radar = optional(
            names::RADAR_DETECTIONS,
            ValueSubscriber::open(node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS),
        );
        let camera = optional(
            names::CAMERA_DETECTIONS,
            ValueSubscriber::open(node, names::CAMERA_DETECTIONS, &ServiceSizing::DETECTIONS),
        );
        let calibration = optional(
            names::CALIBRATION,
            ValueSubscriber::open(node, names::CALIBRATION, &ServiceSizing::CALIBRATION),
        );
        let ra_power = optional(
            names::RA_POWER,
            SliceSubscriber::open(node, names::RA_POWER, &ServiceSizing::RA_POWER),
        );
        let frames = optional(
            names::CAMERA_FRAMES,
            SliceSubscriber::open(node, names::CAMERA_FRAMES, &ServiceSizing::CAMERA_FRAMES),
        );
        let (tx, rx) = crossbeam_channel::bounded::<Job>(1);
        let enc_hub = Arc::clone(&hub);
        let encoder_thread = std::thread::Builder::new()
            .name("viewer-encode".into())
            .spawn(move || {
                let mut buf = Vec::new();
                for job in rx {
                    match picture::encode(&job.rgb, job.quality, &mut buf) {
                        Ok(format) => {
                            let frame_id = if job.channel == Channel::RaHeatmap {
                                "radar_ra"
                            } else {
                                scene::CAMERA_FRAME
                            };
                            let msg = CompressedImage::new(job.time, frame_id, format, &buf);
                            if let Ok(json) = serde_json::to_vec(&msg) {
                                enc_hub.publish(job.channel, job.log_time_ns, json);
                            }
                        }
                        Err(e) => tracing::warn!(error = %e, "image encoding failed"),
                    }
                }
            })
            .map_err(ViewerError::Thread)?;
        let image_period_ns = (1e9 / f64::from(cfg.image_fps)) as u64;
        Ok(Self {
            cfg,
            hub,
            tracks,
            radar,
            camera,
            calibration,
            ra_power,
            frames,
            last_calibration: Calibration::default(),
            encoder: Some(tx),
            encoder_thread: Some(encoder_thread),
            image_period_ns,
            last_ra_ns: 0,
            last_frame_ns: 0,
            stats: ViewerStats::default(),
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> ViewerStats {
        ViewerStats {
            hub: self.hub.stats(),
            ..self.stats
        }
    }

    fn publish<M: serde::Serialize>(&mut self, channel: Channel, t: Time, msg: &M) {
        match serde_json::to_vec(msg) {
            Ok(json) => {
                self.hub
                    .publish(channel, t.sec * 1_000_000_000 + u64::from(t.nsec), json);
                self.stats.published += 1;
            }
            Err(e) => tracing::warn!(error = %e, topic = channel.topic(), "serialising failed"),
        }
    }

    /// Takes everything pending from every input and forwards it.
    pub fn drain(&mut self) {
        let now = wall_ns();
        self.drain_calibration(now);
        self.drain_tracks(now);
        self.drain_detections(now);
        self.drain_ra_power(now);
        self.drain_frames(now);
    }

    fn drain_calibration(&mut self, now: u64) {
        let Some(sub) = &self.calibration else { return };
        let mut latest = None;
        while let Ok(Some(s)) = sub.receive() {
            self.stats.received += 1;
            latest = Some(*s);
        }
        if let Some(c) = latest {
            self.last_calibration = c;
            if self.hub.wants(Channel::Calibration) {
                let t = scene::frame_time(c.frame.t_sensor_wall_ns, now);
                self.publish(Channel::Calibration, t, &scene::CalibrationMsg::new(&c, t));
            }
        }
    }

    fn drain_tracks(&mut self, now: u64) {
        let mut out = Vec::new();
        for (channel, sub, trails, seq) in &mut self.tracks {
            while let Ok(Some(s)) = sub.receive() {
                self.stats.received += 1;
                self.stats.input_gaps += seq.observe(s.frame.seq);
                trails.update(s.as_slice());
                if self.hub.wants(*channel) {
                    let t = scene::frame_time(s.frame.t_sensor_wall_ns, now);
                    out.push((*channel, t, scene::tracks_scene(&s, trails, t)));
                }
            }
        }
        for (channel, t, msg) in out {
            self.publish(channel, t, &msg);
        }
    }

    fn drain_detections(&mut self, now: u64) {
        if let Some(sub) = &self.radar {
            let mut out = Vec::new();
            while let Ok(Some(s)) = sub.receive() {
                self.stats.received += 1;
                if self.hub.wants(Channel::RadarDetections) {
                    let t = scene::frame_time(s.frame.t_sensor_wall_ns, now);
                    out.push((t, scene::radar_detections_scene(&s, t)));
                }
            }
            for (t, msg) in out {
                self.publish(Channel::RadarDetections, t, &msg);
            }
        }
        if let Some(sub) = &self.camera {
            let mut ground = Vec::new();
            let mut boxes = Vec::new();
            while let Ok(Some(s)) = sub.receive() {
                self.stats.received += 1;
                let t = scene::frame_time(s.frame.t_sensor_wall_ns, now);
                if self.hub.wants(Channel::CameraDetections) {
                    ground.push((
                        t,
                        scene::camera_detections_scene(&s, &self.last_calibration, t),
                    ));
                }
                if self.hub.wants(Channel::CameraBoxes) && s.image_width > 0 {
                    let (_, w, _) = picture::scaled_size(
                        s.image_width,
                        s.image_height,
                        self.cfg.image_max_width,
                    );
                    let scale = f64::from(w) / f64::from(s.image_width);
                    boxes.push((t, scene::camera_boxes(&s, scale, t)));
                }
            }
            for (t, msg) in ground {
                self.publish(Channel::CameraDetections, t, &msg);
            }
            for (t, msg) in boxes {
                self.publish(Channel::CameraBoxes, t, &msg);
            }
        }
    }

    /// True (and the rate limit restarted) when an image of this channel may go out now.
    fn image_due(last_ns: &mut u64, period_ns: u64, now: u64) -> bool {
        if now.saturating_sub(*last_ns) < period_ns {
            return false;
        }
        *last_ns = now;
        true
    }

    fn send_job(&mut self, job: Job) {
        let Some(tx) = &self.encoder else { return };
        match tx.try_send(job) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.stats.images_skipped += 1,
            Err(TrySendError::Disconnected(_)) => self.encoder = None,
        }
    }

    fn drain_ra_power(&mut self, now: u64) {
        let Some(sub) = &self.ra_power else { return };
        let mut job = None;
        while let Ok(Some(s)) = sub.receive() {
            self.stats.received += 1;
            if !self.hub.wants(Channel::RaHeatmap)
                || !Self::image_due(&mut self.last_ra_ns, self.image_period_ns, now)
            {
                continue;
            }
            let mut rgb = Rgb::default();
            match picture::ra_heatmap(
                s.header(),
                s.payload(),
                self.cfg.ra_dynamic_range_db,
                256,
                &mut rgb,
            ) {
                Ok(()) => {
                    let t = scene::frame_time(s.header().frame.t_sensor_wall_ns, now);
                    job = Some(Job {
                        channel: Channel::RaHeatmap,
                        time: t,
                        log_time_ns: t.sec * 1_000_000_000 + u64::from(t.nsec),
                        rgb,
                        quality: 0,
                    });
                }
                Err(e) => {
                    self.stats.rejected += 1;
                    tracing::trace!(error = %e, "RA map refused");
                }
            }
        }
        if let Some(j) = job {
            self.send_job(j);
        }
    }

    fn drain_frames(&mut self, now: u64) {
        let Some(sub) = &self.frames else { return };
        let mut job = None;
        while let Ok(Some(s)) = sub.receive() {
            self.stats.received += 1;
            if !self.hub.wants(Channel::CameraImage)
                || !Self::image_due(&mut self.last_frame_ns, self.image_period_ns, now)
            {
                continue;
            }
            let header = *s.header();
            match header.validate(s.payload().len()) {
                Ok(format) => {
                    let mut rgb = Rgb::default();
                    picture::downscale_frame(
                        &header,
                        format,
                        s.payload(),
                        self.cfg.image_max_width,
                        &mut rgb,
                    );
                    let t = scene::frame_time(header.frame.t_sensor_wall_ns, now);
                    job = Some(Job {
                        channel: Channel::CameraImage,
                        time: t,
                        log_time_ns: t.sec * 1_000_000_000 + u64::from(t.nsec),
                        rgb,
                        quality: self.cfg.jpeg_quality,
                    });
                }
                Err(e) => {
                    self.stats.rejected += 1;
                    tracing::trace!(error = %e, "camera frame refused");
                }
            }
        }
        if let Some(j) = job {
            self.send_job(j);
        }
    }

    /// Mirrors the counters into the telemetry counters the supervisor reads.
    pub fn fill_counters(&self, c: &mut StageCounters) {
        c.received = self.stats.received;
        c.processed = self.stats.published;
        c.dropped_overflow = self.stats.input_gaps;
        c.rejected = self.stats.rejected;
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        self.encoder = None;
        if let Some(t) = self.encoder_thread.take() {
            let _ = t.join();
        }
    }
}

/// Runs the viewer process until SIGINT/SIGTERM.
pub fn run(cfg: ViewerConfig, common: &CommonArgs) -> Result<(), ViewerError> {
    cfg.validate()?;
    let mut ctx = ProcessContext::start("viewer", common)?;
    let hub = Arc::new(Hub::new(cfg.queue_len));
    let info = ServerInfo {
        name: "rcmot-viewer".into(),
        metadata: vec![
            ("fov_deg", cfg.fov_deg.to_string()),
            ("max_range_m", cfg.max_range_m.to_string()),
            ("namespace", ctx.node.namespace().to_owned()),
        ],
    };
    let server = Server::start(&cfg.listen, Arc::clone(&hub), info)?;
    let addr = server.local_addr();
    if let Some(path) = &cfg.addr_file {
        std::fs::write(path, addr.to_string()).map_err(|source| ViewerError::AddrFile {
            path: path.display().to_string(),
            source,
        })?;
    }
    tracing::info!(
        url = %format!("http://{addr}/"),
        foxglove = %format!("ws://{addr}"),
        "viewer serving"
    );
    let inbox = Inbox::open(&ctx.node, &[names::TRACKS_FUSION])?;
    let mut viewer = Viewer::open(&ctx.node, cfg, Arc::clone(&hub))?;
    loop {
        viewer.fill_counters(&mut ctx.telemetry.counters);
        if !ctx.running() {
            break;
        }
        inbox.wait(ctx.wait_timeout().min(MAX_IDLE_WAIT))?;
        viewer.drain();
    }
    let stats = viewer.stats();
    drop(viewer);
    server.stop();
    tracing::info!(
        received = stats.received,
        published = stats.published,
        input_gaps = stats.input_gaps,
        images_skipped = stats.images_skipped,
        rejected = stats.rejected,
        connections = stats.hub.connections,
        client_drops = stats.hub.dropped,
        "viewer stopped"
    );
    ctx.finish();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_bad_values_name_the_field() {
        ViewerConfig::default().validate().unwrap();
        let e = ViewerConfig {
            image_fps: 0.0,
            ..ViewerConfig::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("image_fps:"), "{e}");
        let e = ViewerConfig {
            jpeg_quality: 0,
            ..ViewerConfig::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("jpeg_quality:"), "{e}");
    }

    #[test]
    fn images_are_rate_limited() {
        let mut last = 0;
        let p = 100_000_000;
        assert!(Viewer::image_due(&mut last, p, 1_000_000_000));
        assert!(!Viewer::image_due(&mut last, p, 1_050_000_000));
        assert!(Viewer::image_due(&mut last, p, 1_100_000_000));
    }
}
