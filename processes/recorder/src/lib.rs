//! `rcmot-recorder`: records the services named in its config into one MCAP file
//! ([`rcmot_mcap`]), never slowing the pipeline down.
//!
//! The receive loop ([`node`]) is a plain subscriber on each service. It copies every sample
//! into a buffer from a fixed pool and hands it to the writer thread over a bounded queue
//! ([`Recorder::offer`]); when the pool is empty (the disk or the JPEG encoder is slower than
//! the pipeline) the sample is dropped and counted, the receive loop never waits. Buffers grow
//! to the largest sample once and are reused, so the steady state allocates nothing on the
//! receive side. The writer thread writes the rcmot channel (exact bytes) and, when asked, the
//! Foxglove views: JPEG `CompressedImage` (`compress_images`, encoded on the writer thread)
//! or `RawImage` for camera frames, the RA heatmap as a mono8 `RawImage`, `SceneUpdate`s for
//! fusion tracks and radar detections. With `compress_images` the raw camera frames are not
//! written (the JPEG replaces them; playback then has no camera frames to republish).
//!
//! At the end the writer adds a `rcmot.recorder` metadata record with, per channel, the
//! samples received, written, dropped at the queue and missed upstream (sequence gaps: the
//! subscriber's own queue overflowed), so a recording says what it lacks.

pub mod node;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, bounded};
use rcmot_mcap::channels::read_value;
use rcmot_mcap::foxglove::{self, topics};
use rcmot_mcap::pose;
use rcmot_mcap::{RcmotChannel, RecordingWriter, WriteError};
use shm_types::{
    CalibMode, Calibration, CameraFrameHeader, PixelFormat, RadCubeHeader, RadarDetections, Tracks,
};

/// What to record and how.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderConfig {
    /// The MCAP file to write.
    pub path: PathBuf,
    /// The services to record.
    pub channels: Vec<RcmotChannel>,
    /// Buffers between the receive loop and the writer thread (samples in flight).
    pub queue_frames: usize,
    /// Camera frames as JPEG (`foxglove.CompressedImage`) instead of raw.
    pub compress_images: bool,
    /// JPEG quality 1..=100.
    pub jpeg_quality: u8,
    /// Write the Foxglove views besides the rcmot channels.
    pub foxglove: bool,
    /// Camera intrinsics `[fx, fy, cx, cy]` (px): with the Foxglove views, each calibration
    /// also becomes a `foxglove.FrameTransform` (the camera pose it implies, `rcmot_mcap::pose`).
    pub camera_intrinsics: Option<[f64; 4]>,
    /// Files stored as attachments (name → path), e.g. `radar.cfg`.
    pub attachments: Vec<(String, PathBuf)>,
    /// Extra `rcmot.recording` metadata (e.g. the scenario).
    pub metadata: BTreeMap<String, String>,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("recording.mcap"),
            channels: DEFAULT_CHANNELS.to_vec(),
            queue_frames: 16,
            compress_images: false,
            jpeg_quality: 80,
            foxglove: true,
            camera_intrinsics: None,
            attachments: Vec::new(),
            metadata: BTreeMap::new(),
        }
    }
}

/// Recorded when the config names none: everything but the 32 MiB RAD cubes.
pub const DEFAULT_CHANNELS: [RcmotChannel; 10] = [
    RcmotChannel::Adc,
    RcmotChannel::RaPower,
    RcmotChannel::RadarDetections,
    RcmotChannel::CameraDetections,
    RcmotChannel::Calibration,
    RcmotChannel::TracksFusion,
    RcmotChannel::TracksRadar,
    RcmotChannel::TracksCamera,
    RcmotChannel::Telemetry,
    RcmotChannel::CameraFrames,
];

/// Errors of parsing a channel list.
#[derive(Debug, thiserror::Error)]
pub enum ChannelListError {
    /// A name that is no recordable service.
    #[error("unknown channel {name:?}; known: {known}")]
    Unknown {
        /// The name.
        name: String,
        /// The known names.
        known: String,
    },
}

/// Parses service names (`adc`, `tracks/fusion`, ...; `all` = [`DEFAULT_CHANNELS`]).
pub fn parse_channels<S: AsRef<str>>(names: &[S]) -> Result<Vec<RcmotChannel>, ChannelListError> {
    let mut out = Vec::new();
    for n in names {
        let n = n.as_ref().trim();
        if n == "all" {
            out.extend(DEFAULT_CHANNELS);
            continue;
        }
        match RcmotChannel::from_service(n) {
            Some(c) => out.push(c),
            None => {
                return Err(ChannelListError::Unknown {
                    name: n.into(),
                    known: RcmotChannel::ALL
                        .iter()
                        .map(|c| c.service())
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// Writing the MCAP file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An attachment could not be read.
    #[error("attachment {name}: {path}: {source}")]
    Attachment {
        /// Attachment name.
        name: String,
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The writer thread panicked.
    #[error("the MCAP writer thread panicked")]
    WriterPanicked,
}

/// Per-channel counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelStats {
    /// Samples received from iceoryx2.
    pub received: u64,
    /// Samples dropped because the queue to the writer was full.
    pub dropped: u64,
    /// Sequence numbers skipped upstream (the subscriber's queue overflowed).
    pub missed: u64,
    /// Messages written (rcmot channel).
    pub written: u64,
}

/// What the writer thread did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriterSummary {
    /// Messages written, all channels (Foxglove views included).
    pub messages: u64,
    /// Message bytes written.
    pub bytes: u64,
    /// Per rcmot channel.
    pub channels: BTreeMap<RcmotChannel, ChannelStats>,
    /// JPEG encodings that failed (frame skipped).
    pub encode_errors: u64,
}

struct Job {
    channel: RcmotChannel,
    log_time: u64,
    publish_time: u64,
    buf: Vec<u8>,
}

enum Msg {
    Job(Job),
    Finish(
        BTreeMap<RcmotChannel, ChannelStats>,
        BTreeMap<String, String>,
    ),
}

/// The receive side of the recorder: a buffer pool and the queue to the writer thread.
#[derive(Debug)]
pub struct Recorder {
    free: Receiver<Vec<u8>>,
    jobs: Sender<Msg>,
    writer: Option<JoinHandle<Result<WriterSummary, RecorderError>>>,
    stats: BTreeMap<RcmotChannel, ChannelStats>,
}

impl Recorder {
    /// Creates the file, writes the attachments and starts the writer thread.
    /// `clock_offset_ns`: wall − monotonic, added to every time stamp.
    pub fn start(cfg: &RecorderConfig, clock_offset_ns: i64) -> Result<Self, RecorderError> {
        let producer = format!("rcmot-recorder {}", env!("CARGO_PKG_VERSION"));
        let mut meta = cfg.metadata.clone();
        meta.insert(
            "channels".into(),
            cfg.channels
                .iter()
                .map(|c| c.service())
                .collect::<Vec<_>>()
                .join(","),
        );
        let mut w = RecordingWriter::create(&cfg.path, &producer, clock_offset_ns, &meta)?;
        let now = shm_types::wall_ns();
        for (name, path) in &cfg.attachments {
            let data = match std::fs::read(path) {
                Ok(d) => d,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    tracing::warn!(name, path = %path.display(), "attachment not found: not stored");
                    continue;
                }
                Err(source) => {
                    return Err(RecorderError::Attachment {
                        name: name.clone(),
                        path: path.clone(),
                        source,
                    });
                }
            };
            w.attach(name, "application/octet-stream", now, &data)?;
        }
        let n = cfg.queue_frames.max(1);
        let (free_tx, free) = bounded(n);
        for _ in 0..n {
            // Grown to the largest sample on first use, then reused.
            let _ = free_tx.send(Vec::new());
        }
        let (jobs, jobs_rx) = bounded(n + 1);
        let opts = WriterOptions {
            compress_images: cfg.compress_images,
            jpeg_quality: cfg.jpeg_quality.clamp(1, 100),
            foxglove: cfg.foxglove,
            camera_intrinsics: cfg.camera_intrinsics,
        };
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || write_loop(w, jobs_rx, free_tx, opts))
            .map_err(|e| {
                RecorderError::Write(WriteError::Create {
                    path: cfg.path.clone(),
                    source: e,
                })
            })?;
        Ok(Self {
            free,
            jobs,
            writer: Some(writer),
            stats: cfg
                .channels
                .iter()
                .map(|c| (*c, ChannelStats::default()))
                .collect(),
        })
    }

    /// Queues one sample (`parts` concatenated: header bytes, then payload bytes) for the
    /// writer; `missed` = sequence numbers skipped before it. Returns false when it was
    /// dropped because every buffer is in flight. Never blocks.
    pub fn offer(
        &mut self,
        channel: RcmotChannel,
        log_time: u64,
        publish_time: u64,
        parts: &[&[u8]],
        missed: u64,
    ) -> bool {
        let s = self.stats.entry(channel).or_default();
        s.received += 1;
        s.missed += missed;
        let Ok(mut buf) = self.free.try_recv() else {
            s.dropped += 1;
            return false;
        };
        buf.clear();
        for p in parts {
            buf.extend_from_slice(p);
        }
        let job = Job {
            channel,
            log_time,
            publish_time,
            buf,
        };
        // The queue holds one more than the pool: a job with a pool buffer always fits.
        if self.jobs.try_send(Msg::Job(job)).is_err() {
            s.dropped += 1;
            return false;
        }
        true
    }

    /// Per-channel receive-side counts so far.
    pub fn stats(&self) -> &BTreeMap<RcmotChannel, ChannelStats> {
        &self.stats
    }

    /// Samples dropped at the queue, all channels.
    pub fn dropped(&self) -> u64 {
        self.stats.values().map(|s| s.dropped).sum()
    }

    /// Waits for the writer to write everything queued, then writes the summary (plus
    /// `extra` entries) and closes the file.
    pub fn finish(
        mut self,
        extra: BTreeMap<String, String>,
    ) -> Result<WriterSummary, RecorderError> {
        let _ = self.jobs.send(Msg::Finish(self.stats.clone(), extra));
        match self.writer.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            _ => Err(RecorderError::WriterPanicked),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct WriterOptions {
    compress_images: bool,
    jpeg_quality: u8,
    foxglove: bool,
    camera_intrinsics: Option<[f64; 4]>,
}

fn write_loop(
    mut w: RecordingWriter,
    jobs: Receiver<Msg>,
    free: Sender<Vec<u8>>,
    opts: WriterOptions,
) -> Result<WriterSummary, RecorderError> {
    let mut summary = WriterSummary::default();
    let mut scratch = Vec::new();
    let mut first_error: Option<RecorderError> = None;
    let (stats, extra) = loop {
        let msg = match jobs.recv() {
            Ok(m) => m,
            Err(_) => break (BTreeMap::new(), BTreeMap::new()),
        };
        match msg {
            Msg::Job(job) => {
                if first_error.is_none()
                    && let Err(e) = write_job(&mut w, &job, opts, &mut scratch, &mut summary)
                {
                    tracing::error!(error = %e, "recording stops: writing failed");
                    first_error = Some(e);
                }
                let _ = free.send(job.buf);
            }
            Msg::Finish(stats, extra) => break (stats, extra),
        }
    };
    // Anything still queued after Finish cannot exist (Finish is sent last); drain anyway.
    while let Ok(m) = jobs.try_recv() {
        if let Msg::Job(job) = m
            && first_error.is_none()
        {
            let _ = write_job(&mut w, &job, opts, &mut scratch, &mut summary);
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    let mut merged = stats;
    for (c, s) in &summary.channels {
        merged.entry(*c).or_default().written = s.written;
    }
    summary.channels = merged;
    let mut md: BTreeMap<String, String> = summary
        .channels
        .iter()
        .map(|(c, s)| {
            (
                c.service().to_string(),
                format!(
                    "received={} written={} dropped={} missed={}",
                    s.received, s.written, s.dropped, s.missed
                ),
            )
        })
        .collect();
    md.extend(extra);
    md.insert("message_bytes".into(), w.bytes_written().to_string());
    md.insert("messages".into(), w.messages().to_string());
    w.write_metadata("rcmot.recorder", md)?;
    summary.messages = w.messages();
    summary.bytes = w.bytes_written();
    w.finish()?;
    Ok(summary)
}

fn write_job(
    w: &mut RecordingWriter,
    job: &Job,
    opts: WriterOptions,
    scratch: &mut Vec<u8>,
    summary: &mut WriterSummary,
) -> Result<(), RecorderError> {
    let (lt, pt, data) = (job.log_time, job.publish_time, job.buf.as_slice());
    let skip_raw = job.channel == RcmotChannel::CameraFrames && opts.compress_images;
    if !skip_raw {
        w.write_rcmot(job.channel, lt, pt, data)?;
        summary.channels.entry(job.channel).or_default().written += 1;
    }
    if !(opts.foxglove || skip_raw) {
        return Ok(());
    }
    match job.channel {
        RcmotChannel::TracksFusion => {
            if let Some(t) = read_value::<Tracks>(data) {
                let json = foxglove::tracks_scene(pt, &t);
                w.write_json(topics::TRACKS_FUSION, foxglove::SCENE_UPDATE, lt, pt, &json)?;
            }
        }
        RcmotChannel::RadarDetections => {
            if let Some(d) = read_value::<RadarDetections>(data) {
                let json = foxglove::detections_scene(pt, &d);
                w.write_json(
                    topics::RADAR_DETECTIONS,
                    foxglove::SCENE_UPDATE,
                    lt,
                    pt,
                    &json,
                )?;
            }
        }
        RcmotChannel::RaPower => {
            let hb = size_of::<RadCubeHeader>();
            if let Some(h) = read_value::<RadCubeHeader>(data) {
                let power: Vec<f32> = data[hb..]
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                foxglove::heatmap_mono8(&power, 40.0, scratch);
                let (wd, ht) = (h.azimuth_bins, h.range_bins);
                if (wd as usize * ht as usize) == scratch.len() {
                    let json = foxglove::raw_image(pt, "radar", (wd, ht, wd), "mono8", scratch);
                    w.write_json(topics::RA_HEATMAP, foxglove::RAW_IMAGE, lt, pt, &json)?;
                }
            }
        }
        RcmotChannel::CameraFrames => write_image(w, job, opts, scratch, summary)?,
        RcmotChannel::Calibration => {
            if let (Some(k), Some(c)) = (opts.camera_intrinsics, read_value::<Calibration>(data))
                && c.is_valid()
                && c.calib_mode() == CalibMode::Cartesian
                && let Some(pose) = pose::camera_pose(&c.upper, k, f64::from(c.image_height_px))
            {
                let json = foxglove::camera_transform(pt, &pose);
                w.write_json(
                    topics::CAMERA_POSE,
                    foxglove::FRAME_TRANSFORM,
                    lt,
                    pt,
                    &json,
                )?;
            }
        }
        _ => {}
    }
    Ok(())
}

fn write_image(
    w: &mut RecordingWriter,
    job: &Job,
    opts: WriterOptions,
    scratch: &mut Vec<u8>,
    summary: &mut WriterSummary,
) -> Result<(), RecorderError> {
    let hb = size_of::<CameraFrameHeader>();
    let data = job.buf.as_slice();
    let Some(h) = read_value::<CameraFrameHeader>(data) else {
        return Ok(());
    };
    let pixels = &data[hb..];
    let Ok(format) = h.validate(pixels.len()) else {
        summary.encode_errors += 1;
        return Ok(());
    };
    let (lt, pt) = (job.log_time, job.publish_time);
    if opts.compress_images {
        match jpeg(&h, format, pixels, opts.jpeg_quality, scratch) {
            Ok(()) => {
                let json = foxglove::compressed_image(pt, "camera", "jpeg", scratch);
                w.write_json(
                    topics::CAMERA_IMAGE,
                    foxglove::COMPRESSED_IMAGE,
                    lt,
                    pt,
                    &json,
                )?;
            }
            Err(e) => {
                summary.encode_errors += 1;
                tracing::debug!(error = %e, "JPEG encoding failed");
            }
        }
    } else {
        let enc = match format {
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Bgr8 => "bgr8",
            PixelFormat::Gray8 => "mono8",
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Nv12 => "nv12",
        };
        let n = (h.payload_bytes as usize).min(pixels.len());
        let json = foxglove::raw_image(
            pt,
            "camera",
            (h.width, h.height, h.stride),
            enc,
            &pixels[..n],
        );
        w.write_json(topics::CAMERA_IMAGE, foxglove::RAW_IMAGE, lt, pt, &json)?;
    }
    Ok(())
}

/// Encodes an RGB/BGR/grey frame as JPEG into `out` (other formats: an error).
fn jpeg(
    h: &CameraFrameHeader,
    format: PixelFormat,
    pixels: &[u8],
    quality: u8,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    let (w, ht, stride) = (h.width as usize, h.height as usize, h.stride as usize);
    let (channels, color) = match format {
        PixelFormat::Rgb8 | PixelFormat::Bgr8 => (3, image::ExtendedColorType::Rgb8),
        PixelFormat::Gray8 => (1, image::ExtendedColorType::L8),
        other => return Err(format!("no JPEG encoding for {}", other.name())),
    };
    let row = w * channels;
    let mut packed = Vec::with_capacity(row * ht);
    for y in 0..ht {
        let start = y * stride;
        let line = pixels
            .get(start..start + row)
            .ok_or_else(|| "frame shorter than its header says".to_string())?;
        packed.extend_from_slice(line);
    }
    if format == PixelFormat::Bgr8 {
        for px in packed.chunks_exact_mut(3) {
            px.swap(0, 2);
        }
    }
    out.clear();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut *out, quality);
    enc.encode(&packed, w as u32, ht as u32, color)
        .map_err(|e| e.to_string())
}

/// Opens `path`'s parent directory, creating it (the supervisor's run directory exists; a
/// path given by hand may not).
pub fn ensure_parent(path: &Path) -> std::io::Result<()> {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => std::fs::create_dir_all(p),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rcmot_mcap::Recording;
    use rcmot_mcap::channels::value_bytes;

    #[test]
    fn every_offered_sample_is_written_or_counted_as_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            path: dir.path().join("r.mcap"),
            channels: vec![RcmotChannel::TracksFusion, RcmotChannel::Adc],
            queue_frames: 2,
            ..Default::default()
        };
        let mut rec = Recorder::start(&cfg, 0).unwrap();
        let mut t = Tracks::EMPTY;
        let adc_header = shm_types::AdcHeader::default();
        let payload = vec![7u8; 1 << 20];
        let mut accepted = 0;
        for i in 0..200u64 {
            t.frame.seq = i;
            accepted +=
                u64::from(rec.offer(RcmotChannel::TracksFusion, i, i, &[value_bytes(&t)], 0));
            rec.offer(
                RcmotChannel::Adc,
                i,
                i,
                &[value_bytes(&adc_header), &payload],
                0,
            );
        }
        let s = rec.finish(BTreeMap::new()).unwrap();
        let f = s.channels[&RcmotChannel::TracksFusion];
        let a = s.channels[&RcmotChannel::Adc];
        assert_eq!(f.received, 200);
        assert_eq!(f.written, accepted);
        assert_eq!(f.written + f.dropped, 200);
        assert_eq!(a.written + a.dropped, 200);
        let r = Recording::open(&cfg.path).unwrap();
        assert_eq!(
            r.messages_of(RcmotChannel::TracksFusion).count() as u64,
            f.written
        );
        assert_eq!(r.messages_of(RcmotChannel::Adc).count() as u64, a.written);
        // The Foxglove view of every written track list.
        let id = r
            .channels()
            .values()
            .find(|c| c.topic == topics::TRACKS_FUSION)
            .unwrap()
            .id;
        assert_eq!(
            r.messages().iter().filter(|m| m.channel == id).count() as u64,
            f.written
        );
        let md = &r.metadata()["rcmot.recorder"];
        assert!(
            md["tracks/fusion"].contains(&format!("dropped={}", f.dropped)),
            "{md:?}"
        );
    }

    #[test]
    fn camera_frames_become_jpeg_when_asked() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            path: dir.path().join("c.mcap"),
            channels: vec![RcmotChannel::CameraFrames],
            compress_images: true,
            ..Default::default()
        };
        let mut rec = Recorder::start(&cfg, 0).unwrap();
        let h = CameraFrameHeader::packed(Default::default(), 64, 48, PixelFormat::Rgb8);
        let pixels: Vec<u8> = (0..64 * 48 * 3).map(|i| (i % 251) as u8).collect();
        assert!(rec.offer(
            RcmotChannel::CameraFrames,
            1,
            1,
            &[value_bytes(&h), &pixels],
            0
        ));
        let s = rec.finish(BTreeMap::new()).unwrap();
        assert_eq!(s.encode_errors, 0);
        let r = Recording::open(&cfg.path).unwrap();
        // No raw frame, one CompressedImage holding a JPEG.
        assert_eq!(r.messages_of(RcmotChannel::CameraFrames).count(), 0);
        let c = r
            .channels()
            .values()
            .find(|c| c.topic == topics::CAMERA_IMAGE)
            .unwrap();
        assert_eq!(c.schema, "foxglove.CompressedImage");
        let m = r.messages().iter().find(|m| m.channel == c.id).unwrap();
        let v: serde_json::Value = serde_json::from_slice(r.data(m)).unwrap();
        use base64::Engine as _;
        let jpeg = base64::engine::general_purpose::STANDARD
            .decode(v["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
    }

    #[test]
    fn a_calibration_becomes_the_camera_pose_when_intrinsics_are_known() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = RecorderConfig {
            path: dir.path().join("p.mcap"),
            channels: vec![RcmotChannel::Calibration],
            camera_intrinsics: Some([500.0, 500.0, 320.0, 240.0]),
            ..Default::default()
        };
        let mut rec = Recorder::start(&cfg, 0).unwrap();
        // A level camera 1.6 m above the radar looking along +y (image → ground homography).
        let c = Calibration {
            epoch: 1,
            image_height_px: 480.0,
            upper: [1.6, 0.0, -512.0, 0.0, 0.0, 800.0, 0.0, 1.0, -240.0],
            ..Default::default()
        };
        assert!(c.is_valid());
        let never = Calibration::default();
        for cal in [never, c] {
            assert!(rec.offer(RcmotChannel::Calibration, 5, 5, &[value_bytes(&cal)], 0));
        }
        rec.finish(BTreeMap::new()).unwrap();
        let r = Recording::open(&cfg.path).unwrap();
        assert_eq!(r.messages_of(RcmotChannel::Calibration).count(), 2);
        let ch = r
            .channels()
            .values()
            .find(|c| c.topic == topics::CAMERA_POSE)
            .expect("a /foxglove/tf channel");
        assert_eq!(ch.schema, "foxglove.FrameTransform");
        let msgs: Vec<_> = r.messages().iter().filter(|m| m.channel == ch.id).collect();
        assert_eq!(msgs.len(), 1, "only the valid calibration has a pose");
        let v: serde_json::Value = serde_json::from_slice(r.data(msgs[0])).unwrap();
        assert_eq!(v["parent_frame_id"], "radar");
        assert_eq!(v["child_frame_id"], "camera");
        let t = |k: &str| v["translation"][k].as_f64().unwrap();
        assert!(
            t("x").abs() < 1e-9 && t("y").abs() < 1e-9 && (t("z") - 1.6).abs() < 1e-9,
            "{v}"
        );
    }
}
