//! Camera ingest: the frame sources of the `camera_ingest` process as plain structs, each
//! writing one image straight into the caller's buffer (the loaned shared-memory sample).
//!
//! - [`SimSource`] (feature `sim`): the simulator's rendered camera ([`rcmot_render::live`]);
//!   frame `j` shows scenario time `offset + j·period` and is due at
//!   `epoch + offset + j·period` (CLOCK_MONOTONIC), the same schedule as the detection-model
//!   camera of `camera_detect`, so both agree with the radar started on the same epoch.
//! - [`ImageDirSource`]: a directory of PNG/JPEG files read in name order as they appear (a
//!   camera writing files; hidden names, a writer's temporaries, are ignored); no new file is a stalled camera (an outage: nothing published,
//!   warned once), never a crash. Each image is decoded (the `image` crate) and copied once
//!   into the buffer.
//! - [`GstSource`] (feature `gstreamer`): any GStreamer pipeline ending in an `appsink`
//!   (USB `v4l2src`, Jetson `nvarguscamerasrc`, video files, RTSP); buffer timestamps mapped to
//!   CLOCK_MONOTONIC, each sample copied once out of the mapped buffer into the caller's
//!   ([`gst_source`]).
//!
//! A frame larger than the buffer (the pipeline's `[camera]` maximum) is refused with a warning
//! naming it and counted ([`FrameSource::rejected`]).
//!
//! ```
//! use rcmot_camera_ingest::{FrameSource, ImageDirSource, Next};
//! let dir = tempfile::tempdir().unwrap();
//! image::RgbImage::from_pixel(4, 2, image::Rgb([1, 2, 3])).save(dir.path().join("0001.png")).unwrap();
//! let mut src = ImageDirSource::new(dir.path(), 0.0).unwrap();
//! let mut buf = vec![0u8; 64];
//! let Next::Frame(f) = src.next_frame(&mut buf).unwrap() else { panic!() };
//! assert_eq!((f.width, f.height, f.stride), (4, 2, 12));
//! assert_eq!(&buf[..3], &[1, 2, 3]);
//! ```

#[cfg(feature = "gstreamer")]
pub mod gst_source;
pub mod node;

#[cfg(feature = "gstreamer")]
pub use gst_source::GstSource;

use std::path::{Path, PathBuf};

use shm_types::{FrameHeader, PixelFormat, monotonic_ns, wall_ns};

/// Errors of the sources.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The image directory cannot be read.
    #[error("reading image directory {path}: {source}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The simulator could not be set up or render.
    #[error("simulated camera: {0}")]
    Sim(String),
    /// A GStreamer pipeline does not parse, has no usable appsink or does not start.
    #[error("gstreamer pipeline {pipeline:?}: {reason}")]
    GstPipeline {
        /// The pipeline description (`--pipeline`).
        pipeline: String,
        /// What is wrong (GStreamer's parse error names a missing element).
        reason: String,
    },
    /// An element of a running GStreamer pipeline posted an error (device missing, caps
    /// negotiation failed, stream error).
    #[error("gstreamer element {element}: {message} (pipeline {pipeline:?}; {debug})")]
    GstStream {
        /// The pipeline description (`--pipeline`).
        pipeline: String,
        /// The element's path in the pipeline (`/GstPipeline:pipeline0/GstV4l2Src:v4l2src0`).
        element: String,
        /// GStreamer's error message.
        message: String,
        /// GStreamer's debug detail (source location, reason such as `not-negotiated`).
        debug: String,
    },
}

/// One frame a source wrote into the buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceFrame {
    /// Frame sequence number.
    pub seq: u64,
    /// Monotonic end of exposure (0 = publish time).
    pub t_capture_ns: u64,
    /// Wall clock of the same instant.
    pub t_wall_ns: u64,
    /// Monotonic time the frame is due (0 = now).
    pub due_ns: u64,
    /// Frames the camera skipped before this one (outage).
    pub skipped_frames: u64,
    /// Frames skipped because the source fell behind.
    pub late_frames: u64,
    /// `FrameHeader::FLAG_*`.
    pub flags: u32,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// Pixel layout.
    pub format: PixelFormat,
}

impl Default for SourceFrame {
    fn default() -> Self {
        Self {
            seq: 0,
            t_capture_ns: 0,
            t_wall_ns: 0,
            due_ns: 0,
            skipped_frames: 0,
            late_frames: 0,
            flags: 0,
            width: 0,
            height: 0,
            stride: 0,
            format: PixelFormat::Rgb8,
        }
    }
}

/// What a source produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// A frame is in the buffer.
    Frame(SourceFrame),
    /// Nothing now (outage, no new file, a refused frame).
    Nothing,
    /// No frame will come.
    End,
}

/// A camera frame source writing into the caller's buffer.
pub trait FrameSource {
    /// Writes the next frame into `out` (at most `out.len()` bytes).
    fn next_frame(&mut self, out: &mut [u8]) -> Result<Next, IngestError>;
    /// Monotonic time before which the next call need not happen (0 = at once).
    fn next_start_ns(&self) -> u64 {
        0
    }
    /// Frames refused so far (too large for the buffer, undecodable files).
    fn rejected(&self) -> u64 {
        0
    }
    /// Logs what the source counted, once at the end.
    fn log_summary(&self) {}
}

/// Bytes of a `width × height` RGB8 image, and whether it fits `len`.
fn fits(width: u32, height: u32, format: PixelFormat, len: usize) -> bool {
    format.image_bytes(format.min_stride(width) as u32, height) <= len as u64
}

// ---------------------------------------------------------------------------------------------
// Sim

/// The simulator's rendered camera (see the [crate docs](crate)).
#[cfg(feature = "sim")]
#[derive(Debug)]
pub struct SimSource {
    images: rcmot_render::live::LiveImages,
    epoch_ns: u64,
    next_index: Option<u64>,
    paced: bool,
    skipped: u64,
    late: u64,
    rejected: u64,
    /// Recent maximum render time (decays by 1/16 per frame).
    render_hi_ns: u64,
}

/// Safety margin of [`SimSource`]'s start time on top of 1.5 × the recent render time.
#[cfg(feature = "sim")]
const RENDER_MARGIN_NS: u64 = 2_000_000;

#[cfg(feature = "sim")]
impl SimSource {
    /// The rendered camera of `scenario` (preset or TOML path) with `seed`, paced from
    /// `epoch_ns`; `weather` `None` = the scenario's.
    pub fn new(
        scenario: &str,
        seed: u64,
        epoch_ns: u64,
        weather: Option<rcmot_render::Weather>,
    ) -> Result<Self, IngestError> {
        let images = rcmot_render::live::LiveImages::new(scenario, seed, weather)
            .map_err(|e| IngestError::Sim(format!("scenario {scenario:?}: {e}")))?;
        Ok(Self {
            images,
            epoch_ns,
            next_index: None,
            paced: true,
            skipped: 0,
            late: 0,
            rejected: 0,
            render_hi_ns: 0,
        })
    }

    /// Frames as fast as asked from frame 0 (tests, offline use).
    pub fn unpaced(mut self) -> Self {
        self.paced = false;
        self
    }

    /// Image size.
    pub fn image_size(&self) -> (u32, u32) {
        self.images.image_size()
    }

    /// Frame period (ns).
    pub fn period_ns(&self) -> u64 {
        self.images.period_ns()
    }

    fn due_ns(&self, i: u64) -> u64 {
        let t = self.images.offset_ns() + (i * self.images.period_ns()) as i64;
        (self.epoch_ns as i64 + t).max(0) as u64
    }

    fn first_index(&self) -> u64 {
        if !self.paced {
            return 0;
        }
        let since = monotonic_ns() as i64 - self.epoch_ns as i64 - self.images.offset_ns();
        if since <= 0 {
            0
        } else {
            (since as u64).div_ceil(self.images.period_ns().max(1))
        }
    }
}

#[cfg(feature = "sim")]
impl FrameSource for SimSource {
    fn next_frame(&mut self, out: &mut [u8]) -> Result<Next, IngestError> {
        let mut i = match self.next_index {
            Some(i) => i,
            None => self.first_index(),
        };
        if self.paced {
            // More than a frame behind: skip to the oldest frame less than a period overdue.
            let now = monotonic_ns();
            while self.due_ns(i + 1) < now {
                i += 1;
                self.late += 1;
            }
        }
        self.next_index = Some(i + 1);
        let (w, h) = self.images.image_size();
        if !fits(w, h, PixelFormat::Rgb8, out.len()) {
            self.rejected += 1;
            if self.rejected == 1 {
                tracing::warn!(
                    width = w,
                    height = h,
                    max_bytes = out.len(),
                    "rendered frame larger than the pipeline's [camera] maximum: refused (counted as rejected)"
                );
            }
            return Ok(Next::Nothing);
        }
        let t0 = monotonic_ns();
        let up = self
            .images
            .frame(i, out, 3 * w as usize)
            .map_err(|e| IngestError::Sim(e.to_string()))?;
        let ready = monotonic_ns();
        self.render_hi_ns = ready
            .saturating_sub(t0)
            .max(self.render_hi_ns - self.render_hi_ns / 16);
        if !up {
            self.skipped += 1;
            tracing::trace!(frame = i, "camera outage: frame skipped");
            return Ok(Next::Nothing);
        }
        let due = if self.paced { self.due_ns(i) } else { 0 };
        Ok(Next::Frame(SourceFrame {
            seq: i,
            t_capture_ns: if self.paced { due.max(ready) } else { ready },
            t_wall_ns: wall_ns(),
            due_ns: due,
            skipped_frames: std::mem::take(&mut self.skipped),
            late_frames: std::mem::take(&mut self.late),
            flags: FrameHeader::FLAG_SIMULATED,
            width: w,
            height: h,
            stride: 3 * w,
            format: PixelFormat::Rgb8,
        }))
    }

    /// The next frame's due time minus 1.5 × the recent render time minus 2 ms.
    fn next_start_ns(&self) -> u64 {
        if !self.paced {
            return 0;
        }
        let Some(i) = self.next_index else { return 0 };
        let period = self.images.period_ns();
        let lead = (self.render_hi_ns + self.render_hi_ns / 2 + RENDER_MARGIN_NS).min(period);
        self.due_ns(i).saturating_sub(lead)
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}

// ---------------------------------------------------------------------------------------------
// Image directory

/// How long without a new file makes the camera "stalled" (warned once per stall).
pub const STALL_WARN_NS: u64 = 2_000_000_000;
/// Poll period of an image directory while no new file is there.
pub const POLL_NS: u64 = 5_000_000;
/// Attempts to decode a file before it is refused (a file still being written fails first).
const DECODE_ATTEMPTS: u32 = 3;

/// A directory of images read in name order as they appear (see the [crate docs](crate)).
#[derive(Debug)]
pub struct ImageDirSource {
    dir: PathBuf,
    /// Name of the last file taken (published or refused); later names are new.
    last: Option<std::ffi::OsString>,
    seq: u64,
    /// Frame period when paced (`fps` > 0), else 0 (as the files arrive).
    period_ns: u64,
    start_ns: u64,
    next_poll_ns: u64,
    last_frame_ns: u64,
    stalled: bool,
    failed_attempts: u32,
    rejected: u64,
    published: u64,
}

impl ImageDirSource {
    /// Reads `dir`; `fps` > 0 paces the files at that rate (a directory recorded earlier),
    /// 0 publishes each file as soon as it appears.
    pub fn new(dir: &Path, fps: f64) -> Result<Self, IngestError> {
        std::fs::read_dir(dir).map_err(|source| IngestError::Dir {
            path: dir.to_path_buf(),
            source,
        })?;
        let now = monotonic_ns();
        Ok(Self {
            dir: dir.to_path_buf(),
            last: None,
            seq: 0,
            period_ns: if fps > 0.0 {
                (1e9 / fps).round() as u64
            } else {
                0
            },
            start_ns: now,
            next_poll_ns: 0,
            last_frame_ns: now,
            stalled: false,
            failed_attempts: 0,
            rejected: 0,
            published: 0,
        })
    }

    /// The smallest name after the last one taken, if a file has it.
    fn next_name(&mut self) -> Result<Option<std::ffi::OsString>, IngestError> {
        let rd = std::fs::read_dir(&self.dir).map_err(|source| IngestError::Dir {
            path: self.dir.clone(),
            source,
        })?;
        let mut best: Option<std::ffi::OsString> = None;
        for e in rd.flatten() {
            let name = e.file_name();
            let lower = name.to_string_lossy().to_ascii_lowercase();
            // Hidden files are a writer's temporaries (write `.x.png`, rename to `x.png`).
            if lower.starts_with('.') {
                continue;
            }
            if !(lower.ends_with(".png") || lower.ends_with(".jpg") || lower.ends_with(".jpeg")) {
                continue;
            }
            if self.last.as_ref().is_some_and(|l| name <= *l) {
                continue;
            }
            if best.as_ref().is_none_or(|b| name < *b) {
                best = Some(name);
            }
        }
        Ok(best)
    }

    fn idle(&mut self, now: u64) -> Next {
        self.next_poll_ns = now + POLL_NS;
        if !self.stalled && now.saturating_sub(self.last_frame_ns) > STALL_WARN_NS {
            self.stalled = true;
            tracing::warn!(
                dir = %self.dir.display(),
                after_frames = self.published,
                "camera stalled: no new image (outage; waiting)"
            );
        }
        Next::Nothing
    }

    /// Copies `img` into `out`; `None` if it does not fit.
    fn copy_in(img: image::DynamicImage, out: &mut [u8]) -> Option<(u32, u32, PixelFormat)> {
        let (w, h) = (img.width(), img.height());
        match img {
            image::DynamicImage::ImageLuma8(g) => {
                if !fits(w, h, PixelFormat::Gray8, out.len()) {
                    return None;
                }
                let raw = g.as_raw();
                out.get_mut(..raw.len())?.copy_from_slice(raw);
                Some((w, h, PixelFormat::Gray8))
            }
            other => {
                if !fits(w, h, PixelFormat::Rgb8, out.len()) {
                    return None;
                }
                let rgb = other.into_rgb8();
                let raw = rgb.as_raw();
                out.get_mut(..raw.len())?.copy_from_slice(raw);
                Some((w, h, PixelFormat::Rgb8))
            }
        }
    }
}

impl FrameSource for ImageDirSource {
    fn next_frame(&mut self, out: &mut [u8]) -> Result<Next, IngestError> {
        let now = monotonic_ns();
        let Some(name) = self.next_name()? else {
            return Ok(self.idle(now));
        };
        let path = self.dir.join(&name);
        let img = match image::ImageReader::open(&path)
            .and_then(|r| r.with_guessed_format())
            .map_err(image::ImageError::IoError)
            .and_then(|r| r.decode())
        {
            Ok(img) => img,
            Err(e) => {
                self.failed_attempts += 1;
                if self.failed_attempts < DECODE_ATTEMPTS {
                    // Possibly still being written: try again at the next poll.
                    self.next_poll_ns = now + POLL_NS;
                    return Ok(Next::Nothing);
                }
                self.failed_attempts = 0;
                self.rejected += 1;
                self.last = Some(name);
                tracing::warn!(file = %path.display(), error = %e, "image cannot be decoded: refused (counted as rejected)");
                return Ok(Next::Nothing);
            }
        };
        self.failed_attempts = 0;
        self.last = Some(name);
        let (w, h) = (img.width(), img.height());
        let Some((width, height, format)) = Self::copy_in(img, out) else {
            self.rejected += 1;
            tracing::warn!(
                file = %path.display(),
                width = w,
                height = h,
                max_bytes = out.len(),
                "image larger than the pipeline's [camera] maximum frame: refused (counted as rejected)"
            );
            return Ok(Next::Nothing);
        };
        let ready = monotonic_ns();
        if self.stalled {
            self.stalled = false;
            tracing::info!(dir = %self.dir.display(), "camera resumed");
        }
        self.last_frame_ns = ready;
        let seq = self.seq;
        self.seq += 1;
        self.published += 1;
        let due = if self.period_ns > 0 {
            self.start_ns + seq * self.period_ns
        } else {
            0
        };
        Ok(Next::Frame(SourceFrame {
            seq,
            t_capture_ns: due.max(ready),
            t_wall_ns: wall_ns(),
            due_ns: due,
            width,
            height,
            stride: format.min_stride(width) as u32,
            format,
            ..SourceFrame::default()
        }))
    }

    fn next_start_ns(&self) -> u64 {
        self.next_poll_ns
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }

    fn log_summary(&self) {
        tracing::info!(dir = %self.dir.display(), published = self.published, rejected = self.rejected, "image directory source done");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn save(dir: &Path, name: &str, w: u32, h: u32, v: u8) {
        image::RgbImage::from_pixel(w, h, image::Rgb([v, v, v]))
            .save(dir.join(name))
            .unwrap();
    }

    #[test]
    fn images_in_name_order_as_they_appear() {
        let dir = tempfile::tempdir().unwrap();
        save(dir.path(), "b.png", 4, 4, 2);
        save(dir.path(), "a.png", 4, 4, 1);
        let mut src = ImageDirSource::new(dir.path(), 0.0).unwrap();
        let mut buf = vec![0u8; 4 * 4 * 3];
        let mut got = Vec::new();
        for _ in 0..3 {
            if let Next::Frame(f) = src.next_frame(&mut buf).unwrap() {
                got.push((f.seq, buf[0]));
            }
        }
        assert_eq!(got, vec![(0, 1), (1, 2)]);
        // Nothing new: an outage, and the next poll is in the future.
        assert_eq!(src.next_frame(&mut buf).unwrap(), Next::Nothing);
        assert!(src.next_start_ns() > 0);
        save(dir.path(), "c.png", 4, 4, 3);
        assert!(matches!(src.next_frame(&mut buf).unwrap(), Next::Frame(f) if f.seq == 2));
        assert_eq!(buf[0], 3);
    }

    #[test]
    fn too_large_and_broken_files_are_refused_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        save(dir.path(), "1.png", 8, 8, 1);
        std::fs::write(dir.path().join("2.png"), b"not a png").unwrap();
        save(dir.path(), "3.png", 2, 2, 3);
        let mut src = ImageDirSource::new(dir.path(), 0.0).unwrap();
        let mut buf = vec![0u8; 4 * 4 * 3];
        let mut frames = 0;
        for _ in 0..10 {
            if let Next::Frame(f) = src.next_frame(&mut buf).unwrap() {
                assert_eq!((f.width, f.height), (2, 2));
                frames += 1;
            }
        }
        assert_eq!(frames, 1);
        assert_eq!(src.rejected(), 2);
    }

    #[test]
    fn missing_directory_is_an_error() {
        let e = ImageDirSource::new(Path::new("/nonexistent/rcmot-camera"), 0.0).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/rcmot-camera"), "{e}");
    }
}
