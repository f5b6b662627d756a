//! [`GstSource`] (feature `gstreamer`): any GStreamer pipeline that ends in an `appsink` as a
//! camera — `v4l2src` (USB), `nvarguscamerasrc ! nvvidconv` (Jetson CSI), `filesrc ! decodebin`
//! (video files), `rtspsrc` (IP cameras). See `docs/camera.md` for pipeline strings.
//!
//! - **The appsink.** The pipeline's only `appsink` (or the one named `sink` when there are
//!   several) is read; a pipeline without one gets `! videoconvert ! appsink` appended. Its caps
//!   are restricted to what `camera_frames` carries: `video/x-raw` in system memory as RGB,
//!   GRAY8, NV12, YUY2 or BGR (intersected with caps the pipeline gave it). An unlimited queue
//!   (`max-buffers=0`, the default) is bounded to [`APPSINK_MAX_BUFFERS`], so a stalled consumer
//!   back-pressures the pipeline instead of growing memory.
//! - **One copy.** Each sample's buffer is mapped (`gst_video_frame_map`, honouring a
//!   `GstVideoMeta`'s per-plane offsets and strides) and its planes are copied once into the
//!   caller's buffer, the loaned shared-memory sample: in one `memcpy` per plane when the
//!   source's stride is kept, row by row otherwise. The published stride is the source's when
//!   every plane has the same one and the padded frame fits, else the packed row size.
//! - **Time.** The pipeline runs on GStreamer's system clock set to `CLOCK_MONOTONIC` (the
//!   clock `shm_types::monotonic_ns` reads), so for a **live** pipeline (camera, RTSP)
//!   `t_capture_ns = base_time + running_time(PTS)`: the instant the source element stamped the
//!   frame (v4l2src: the driver's capture time), never later than the pull. A **non-live**
//!   pipeline (a file, `videotestsrc` without `is-live`) has no capture instant: its PTS is a
//!   position in the stream, and the frame is stamped when it is pulled — with `sync=true` (the
//!   appsink's default) GStreamer releases it at `base_time + running_time(PTS)`, so the file
//!   plays at its own rate; with `sync=false` as fast as it decodes. `t_sensor_wall_ns` is the
//!   wall clock of the same instant.
//! - **End and errors.** EOS ends the source ([`Next::End`]). An error posted on the bus
//!   (element missing, device missing, caps negotiation failed, stream error) becomes
//!   [`IngestError::GstStream`] naming the element and the pipeline; a pipeline that does not
//!   parse or start is [`IngestError::GstPipeline`]. Never a panic.

use std::time::Duration;

pub use gstreamer as gst;
use gstreamer::prelude::*;
use gstreamer_app::AppSink;
use gstreamer_video::{VideoFormat, VideoFrameExt, VideoFrameRef, VideoInfo};

use shm_types::{PixelFormat, monotonic_ns, wall_ns};

use crate::{FrameSource, IngestError, Next, SourceFrame};

/// Caps the appsink is restricted to: the formats `camera_frames` carries, in system memory.
pub const APPSINK_CAPS: &str = "video/x-raw,format=(string){RGB,GRAY8,NV12,YUY2,BGR}";
/// Queue bound put on an appsink left unlimited (`max-buffers=0`).
pub const APPSINK_MAX_BUFFERS: u32 = 4;
/// How long one call waits for a sample before returning [`Next::Nothing`] (so the process
/// sees a termination request and sends telemetry while a camera is silent).
const PULL_TIMEOUT: Duration = Duration::from_millis(100);
/// Name of the appsink appended to a pipeline that has none.
const OWN_SINK: &str = "rcmot_sink";

/// The `camera_frames` format of a GStreamer video format, if it carries it.
pub fn pixel_format(format: VideoFormat) -> Option<PixelFormat> {
    Some(match format {
        VideoFormat::Rgb => PixelFormat::Rgb8,
        VideoFormat::Gray8 => PixelFormat::Gray8,
        VideoFormat::Nv12 => PixelFormat::Nv12,
        VideoFormat::Yuy2 => PixelFormat::Yuyv,
        VideoFormat::Bgr => PixelFormat::Bgr8,
        _ => return None,
    })
}

/// Per-frame copy time (ns) since the start, for the summary and benchmarks.
#[derive(Debug, Default, Clone, Copy)]
pub struct CopyStats {
    /// Frames copied.
    pub frames: u64,
    /// Sum of their copy times (map + copy + unmap).
    pub total_ns: u64,
    /// The longest.
    pub max_ns: u64,
}

/// A GStreamer pipeline as a camera (see the [module docs](self)).
#[derive(Debug)]
pub struct GstSource {
    description: String,
    pipeline: gst::Pipeline,
    sink: AppSink,
    bus: gst::Bus,
    live: bool,
    /// The caps of the last sample and their video info (caps change rarely: parsed once).
    info: Option<(gst::Caps, VideoInfo)>,
    /// Caps whose frames were refused (warned once per caps).
    refused_caps: Option<gst::Caps>,
    seq: u64,
    rejected: u64,
    copy: CopyStats,
}

impl GstSource {
    /// Parses `description` (gst-launch syntax), finds or appends its appsink, restricts its
    /// caps and starts the pipeline on the monotonic system clock.
    pub fn new(description: &str) -> Result<Self, IngestError> {
        let fail = |reason: String| IngestError::GstPipeline {
            pipeline: description.to_string(),
            reason,
        };
        gst::init().map_err(|e| fail(format!("initialising GStreamer: {e}")))?;
        let (pipeline, sink) = Self::parse(description)?;
        Self::restrict_sink(&sink).map_err(fail)?;

        // GStreamer's system clock on CLOCK_MONOTONIC is the clock of every rcmot stamp.
        let clock = gst::SystemClock::obtain();
        clock.set_property("clock-type", gst::ClockType::Monotonic);
        pipeline.use_clock(Some(&clock));

        let bus = pipeline
            .bus()
            .ok_or_else(|| fail("the pipeline has no bus".into()))?;
        let mut src = Self {
            description: description.to_string(),
            pipeline,
            sink,
            bus,
            live: false,
            info: None,
            refused_caps: None,
            seq: 0,
            rejected: 0,
            copy: CopyStats::default(),
        };
        src.start()?;
        Ok(src)
    }

    /// The pipeline and its appsink.
    fn parse(description: &str) -> Result<(gst::Pipeline, AppSink), IngestError> {
        let fail = |reason: String| IngestError::GstPipeline {
            pipeline: description.to_string(),
            reason,
        };
        let launch = |desc: &str| -> Result<gst::Pipeline, IngestError> {
            let element = gst::parse::launch_full(desc, None, gst::ParseFlags::FATAL_ERRORS)
                .map_err(|e| fail(e.to_string()))?;
            element.downcast::<gst::Pipeline>().map_err(|e| {
                fail(format!(
                    "a single element ({}), not a pipeline ending in an appsink",
                    e.name()
                ))
            })
        };
        let sinks = |p: &gst::Pipeline| -> Vec<AppSink> {
            // (iterate_all_by_element_factory_name needs GStreamer 1.18; JetPack 5 has 1.16.)
            p.iterate_recurse()
                .into_iter()
                .filter_map(Result::ok)
                .filter_map(|e| e.downcast::<AppSink>().ok())
                .collect()
        };
        // A description ending in caps (`... ! video/x-raw,format=RGB`) parses only with the
        // appsink appended: try as given, then appended; report the error of the first.
        let (pipeline, mut found) = match launch(description) {
            Ok(p) if !sinks(&p).is_empty() => {
                let found = sinks(&p);
                (p, found)
            }
            first => {
                match launch(&format!(
                    "{description} ! videoconvert ! appsink name={OWN_SINK}"
                )) {
                    Ok(p) => {
                        let found = sinks(&p);
                        (p, found)
                    }
                    Err(appended) => return Err(first.err().unwrap_or(appended)),
                }
            }
        };
        let sink = match found.len() {
            0 => return Err(fail("no appsink in the pipeline".into())),
            1 => found.remove(0),
            n => found
                .into_iter()
                .find(|s| s.name() == "sink")
                .ok_or_else(|| {
                    fail(format!(
                        "{n} appsinks: name the one to read `sink` (appsink name=sink)"
                    ))
                })?,
        };
        Ok((pipeline, sink))
    }

    /// Caps restricted to [`APPSINK_CAPS`], queue bounded.
    fn restrict_sink(sink: &AppSink) -> Result<(), String> {
        let ours: gst::Caps = APPSINK_CAPS
            .parse()
            .map_err(|e| format!("caps {APPSINK_CAPS}: {e}"))?;
        let caps = match sink.caps() {
            Some(theirs) => {
                let both = theirs.intersect(&ours);
                if both.is_empty() {
                    return Err(format!(
                        "appsink {} has caps {theirs} and takes none of {APPSINK_CAPS}",
                        sink.name()
                    ));
                }
                both
            }
            None => ours,
        };
        sink.set_caps(Some(&caps));
        if sink.max_buffers() == 0 {
            sink.set_max_buffers(APPSINK_MAX_BUFFERS);
        }
        Ok(())
    }

    /// To PLAYING; a failure carries the error the bus got.
    fn start(&mut self) -> Result<(), IngestError> {
        let paused = self.pipeline.set_state(gst::State::Paused);
        self.live = paused == Ok(gst::StateChangeSuccess::NoPreroll);
        if self.live && self.sink.name() == OWN_SINK {
            // A live source is stamped at capture: waiting for the clock only adds latency.
            self.sink.set_sync(false);
        }
        let playing = paused.and_then(|_| self.pipeline.set_state(gst::State::Playing));
        if playing.is_err() {
            self.drain_bus()?;
            return Err(IngestError::GstPipeline {
                pipeline: self.description.clone(),
                reason: "the pipeline failed to start (no error message on its bus)".into(),
            });
        }
        tracing::info!(pipeline = %self.description, live = self.live, sink = %self.sink.name(), sync = self.sink.is_sync(), "gstreamer pipeline playing");
        Ok(())
    }

    /// Whether the pipeline is live (frames stamped at capture, see the [module docs](self)).
    pub fn is_live(&self) -> bool {
        self.live
    }

    /// Copy-time statistics so far.
    pub fn copy_stats(&self) -> CopyStats {
        self.copy
    }

    /// Handles what the bus holds (never lets it grow): an error ends the source.
    fn drain_bus(&mut self) -> Result<(), IngestError> {
        while let Some(msg) = self.bus.pop() {
            match msg.view() {
                gst::MessageView::Error(e) => {
                    let debug = e.debug().map(|d| d.to_string()).unwrap_or_default();
                    let hint = if debug.contains("not-negotiated") {
                        format!(
                            " — caps negotiation failed: the appsink takes {APPSINK_CAPS} (system memory); put `videoconvert !` (Jetson: `nvvidconv !`) before it"
                        )
                    } else {
                        String::new()
                    };
                    return Err(IngestError::GstStream {
                        pipeline: self.description.clone(),
                        element: msg
                            .src()
                            .map_or_else(|| "?".into(), |s| s.path_string().to_string()),
                        message: format!("{}{hint}", e.error()),
                        debug,
                    });
                }
                gst::MessageView::Warning(w) => {
                    tracing::warn!(
                        element = %msg.src().map_or_else(|| "?".into(), |s| s.path_string().to_string()),
                        warning = %w.error(),
                        debug = %w.debug().map(|d| d.to_string()).unwrap_or_default(),
                        "gstreamer warning"
                    );
                }
                gst::MessageView::Latency(_) => {
                    if let Err(e) = self.pipeline.recalculate_latency() {
                        tracing::debug!(error = %e, "gstreamer latency recalculation failed");
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The video info of `caps` (cached while the caps stay the same).
    fn video_info(&mut self, caps: &gst::CapsRef) -> Result<VideoInfo, IngestError> {
        if let Some((c, info)) = &self.info
            && (c.as_ptr() == caps.as_ptr() || c.as_ref() == caps)
        {
            return Ok(info.clone());
        }
        let info = VideoInfo::from_caps(caps).map_err(|e| IngestError::GstPipeline {
            pipeline: self.description.clone(),
            reason: format!("appsink caps {caps}: {e}"),
        })?;
        self.info = Some((caps.to_owned(), info.clone()));
        Ok(info)
    }

    /// Monotonic and wall time of a sample (see the [module docs](self)).
    fn stamp(&self, sample: &gst::Sample, now: u64) -> u64 {
        if !self.live {
            return now;
        }
        let pts = sample.buffer().and_then(|b| b.pts());
        let segment = sample
            .segment()
            .and_then(|s| s.downcast_ref::<gst::ClockTime>());
        let (Some(pts), Some(segment), Some(base)) = (pts, segment, self.pipeline.base_time())
        else {
            return now;
        };
        // checked: a stream's PTS is input (an absurd one must not overflow into a panic).
        match segment
            .to_running_time(pts)
            .and_then(|running| base.checked_add(running))
        {
            Some(t) => t.nseconds().min(now),
            None => now,
        }
    }

    fn refuse(&mut self, caps: &gst::CapsRef, why: &str, max_bytes: usize) -> Next {
        self.rejected += 1;
        if self
            .refused_caps
            .as_ref()
            .is_none_or(|c| c.as_ref() != caps)
        {
            self.refused_caps = Some(caps.to_owned());
            tracing::warn!(caps = %caps, max_bytes, "gstreamer frame {why}: refused (counted as rejected)");
        }
        Next::Nothing
    }
}

/// Where the frame goes in the caller's buffer: the published stride and total bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layout {
    stride: usize,
    bytes: usize,
}

/// The stride to publish for planes of `strides` (the source's), `None` if even packed rows
/// do not fit `max_bytes`.
fn layout(
    format: PixelFormat,
    width: u32,
    height: u32,
    strides: &[usize],
    max_bytes: usize,
) -> Option<Layout> {
    let packed = format.min_stride(width);
    let bytes = |stride: u64| -> Option<usize> {
        usize::try_from(format.image_bytes(u32::try_from(stride).ok()?, height)).ok()
    };
    let same = strides
        .first()
        .copied()
        .filter(|s| strides.iter().all(|t| t == s) && *s as u64 >= packed);
    [same.map(|s| s as u64), Some(packed)]
        .into_iter()
        .flatten()
        .filter_map(|stride| Some((stride as usize, bytes(stride)?)))
        .find(|(_, b)| *b <= max_bytes)
        .map(|(stride, bytes)| Layout { stride, bytes })
}

/// Copies `rows` rows of `row_bytes` from `src` (`src_stride` apart) to `dst` (`dst_stride`
/// apart): one copy when the strides agree. `None` if a slice is too short.
fn copy_plane(
    src: &[u8],
    src_stride: usize,
    dst: &mut [u8],
    dst_stride: usize,
    row_bytes: usize,
    rows: usize,
) -> Option<()> {
    if rows == 0 {
        return Some(());
    }
    if src_stride == dst_stride {
        let n = (rows - 1) * src_stride + row_bytes;
        dst.get_mut(..n)?.copy_from_slice(src.get(..n)?);
        return Some(());
    }
    for r in 0..rows {
        let s = src.get(r * src_stride..r * src_stride + row_bytes)?;
        dst.get_mut(r * dst_stride..r * dst_stride + row_bytes)?
            .copy_from_slice(s);
    }
    Some(())
}

impl FrameSource for GstSource {
    fn next_frame(&mut self, out: &mut [u8]) -> Result<Next, IngestError> {
        // Every call: the bus never grows while frames flow, and an error ends the source.
        self.drain_bus()?;
        let Some(sample) = self
            .sink
            .try_pull_sample(gst::ClockTime::from_nseconds(PULL_TIMEOUT.as_nanos() as u64))
        else {
            self.drain_bus()?;
            return Ok(if self.sink.is_eos() {
                Next::End
            } else {
                Next::Nothing
            });
        };
        let pulled = monotonic_ns();
        let (Some(caps), Some(buffer)) = (sample.caps(), sample.buffer()) else {
            self.rejected += 1;
            tracing::warn!(
                "gstreamer sample without caps or buffer: refused (counted as rejected)"
            );
            return Ok(Next::Nothing);
        };
        let info = self.video_info(caps)?;
        let (width, height) = (info.width(), info.height());
        let Some(format) = pixel_format(info.format()) else {
            return Ok(self.refuse(caps, "in a format camera_frames does not carry", out.len()));
        };
        let even_w = matches!(format, PixelFormat::Nv12 | PixelFormat::Yuyv);
        let even_h = format == PixelFormat::Nv12;
        if width == 0 || height == 0 || (even_w && width % 2 == 1) || (even_h && height % 2 == 1) {
            return Ok(self.refuse(caps, "of a size its format cannot carry", out.len()));
        }

        let t0 = monotonic_ns();
        let Ok(frame) = VideoFrameRef::from_buffer_ref_readable(buffer, &info) else {
            return Ok(self.refuse(caps, "whose buffer cannot be mapped", out.len()));
        };
        let n_planes = frame.n_planes() as usize;
        let mut src_strides = [0usize; 2];
        for (p, s) in src_strides.iter_mut().enumerate().take(n_planes) {
            *s = usize::try_from(frame.plane_stride()[p]).unwrap_or(0);
        }
        let Some(lay) = layout(format, width, height, &src_strides[..n_planes], out.len()) else {
            return Ok(self.refuse(caps, "larger than --max-frame-bytes", out.len()));
        };
        let row_bytes = format.min_stride(width) as usize;
        let mut offset = 0;
        for (p, &src_stride) in src_strides.iter().enumerate().take(n_planes) {
            let rows = frame.plane_height(p as u32) as usize;
            let copied = frame.plane_data(p as u32).ok().and_then(|src| {
                copy_plane(
                    src,
                    src_stride,
                    out.get_mut(offset..)?,
                    lay.stride,
                    row_bytes,
                    rows,
                )
            });
            if copied.is_none() {
                return Ok(self.refuse(
                    caps,
                    "whose planes are shorter than their caps say",
                    out.len(),
                ));
            }
            offset += rows * lay.stride;
        }
        drop(frame);
        let copy_ns = monotonic_ns().saturating_sub(t0);
        self.copy.frames += 1;
        self.copy.total_ns += copy_ns;
        self.copy.max_ns = self.copy.max_ns.max(copy_ns);

        let t_capture_ns = self.stamp(&sample, pulled);
        let wall = wall_ns().saturating_sub(monotonic_ns().saturating_sub(t_capture_ns));
        let seq = self.seq;
        self.seq += 1;
        tracing::trace!(seq, copy_ns, "gstreamer frame");
        Ok(Next::Frame(SourceFrame {
            seq,
            t_capture_ns,
            t_wall_ns: wall,
            width,
            height,
            stride: lay.stride as u32,
            format,
            ..SourceFrame::default()
        }))
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }

    fn log_summary(&self) {
        let c = self.copy;
        tracing::info!(
            pipeline = %self.description,
            published = self.seq,
            rejected = self.rejected,
            copy_mean_us = if c.frames > 0 { c.total_ns as f64 / c.frames as f64 * 1e-3 } else { 0.0 },
            copy_max_us = c.max_ns as f64 * 1e-3,
            "gstreamer source done"
        );
    }
}

impl Drop for GstSource {
    fn drop(&mut self) {
        if let Err(e) = self.pipeline.set_state(gst::State::Null) {
            tracing::debug!(error = %e, "stopping the gstreamer pipeline");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames of `description` until the end (at most `limit` calls), with copies of their
    /// payloads.
    fn frames(
        description: &str,
        max_bytes: usize,
        limit: usize,
    ) -> (GstSource, Vec<(SourceFrame, Vec<u8>)>) {
        let mut src = GstSource::new(description).expect("pipeline");
        let mut buf = vec![0u8; max_bytes];
        let mut got = Vec::new();
        for _ in 0..limit {
            match src.next_frame(&mut buf).expect("frame") {
                Next::Frame(f) => {
                    let n = f.format.image_bytes(f.stride, f.height) as usize;
                    got.push((f, buf[..n].to_vec()));
                }
                Next::Nothing => {}
                Next::End => return (src, got),
            }
        }
        panic!("no end of stream after {limit} calls");
    }

    #[test]
    fn the_pipeline_clock_is_clock_monotonic() {
        let _src = GstSource::new("videotestsrc num-buffers=1 ! appsink").expect("pipeline");
        let clock = gst::SystemClock::obtain();
        let before = monotonic_ns();
        let t = clock.time().nseconds();
        let after = monotonic_ns();
        assert!(before <= t && t <= after, "{before} <= {t} <= {after}");
    }

    #[test]
    fn padded_rows_keep_the_source_stride_or_are_packed_when_that_does_not_fit() {
        // RGB rows of 322 px are 966 bytes; GStreamer pads them to 968.
        let p = "videotestsrc num-buffers=2 pattern=solid-color foreground-color=0xff102030 ! video/x-raw,format=RGB,width=322,height=4 ! appsink sync=false";
        for (max, stride) in [(968 * 4, 968), (966 * 4, 966)] {
            let (src, got) = frames(p, max, 100);
            assert_eq!(got.len(), 2, "max {max}");
            assert_eq!(src.rejected(), 0);
            for (f, px) in &got {
                assert_eq!(
                    (f.width, f.height, f.stride, f.format),
                    (322, 4, stride, PixelFormat::Rgb8)
                );
                for row in px.chunks(stride as usize) {
                    assert!(
                        row[..966].chunks(3).all(|c| c == [0x10, 0x20, 0x30]),
                        "max {max}"
                    );
                }
            }
        }
        // Not even packed rows fit: refused and counted, the stream goes on to its end.
        let (src, got) = frames(p, 966 * 4 - 1, 100);
        assert!(got.is_empty());
        assert_eq!(src.rejected(), 2);
    }

    #[test]
    fn every_carried_format_is_published_with_its_layout() {
        for (caps, format, w, h) in [
            ("BGR", PixelFormat::Bgr8, 6, 4),
            ("GRAY8", PixelFormat::Gray8, 6, 4),
            ("NV12", PixelFormat::Nv12, 6, 4),
            ("YUY2", PixelFormat::Yuyv, 6, 4),
            ("RGB", PixelFormat::Rgb8, 8, 2),
        ] {
            let p = format!(
                "videotestsrc num-buffers=1 pattern=solid-color foreground-color=0xff102030 ! video/x-raw,format={caps},width={w},height={h} ! appsink sync=false"
            );
            let (_, got) = frames(&p, 1024, 100);
            assert_eq!(got.len(), 1, "{caps}");
            let (f, px) = &got[0];
            assert_eq!((f.format, f.width, f.height), (format, w, h), "{caps}");
            assert!(u64::from(f.stride) >= format.min_stride(w), "{caps}");
            assert_eq!(px.len() as u64, format.image_bytes(f.stride, h), "{caps}");
            if format == PixelFormat::Bgr8 {
                assert!(
                    px[..18].chunks(3).all(|c| c == [0x30, 0x20, 0x10]),
                    "{px:?}"
                );
            }
            if format == PixelFormat::Nv12 {
                // Y rows then interleaved U, V rows at half height, all `stride` apart: a
                // uniform colour gives one Y value and one (U, V) pair everywhere.
                let s = f.stride as usize;
                let (y, uv) = px.split_at(s * h as usize);
                assert!(y.chunks(s).all(|r| r[..6].iter().all(|v| *v == y[0])));
                assert!(
                    uv.chunks(s)
                        .all(|r| r[..6].chunks(2).all(|c| c == &uv[..2]))
                );
                assert_ne!(uv[0], uv[1], "U and V of this colour differ");
            }
        }
    }

    #[test]
    fn a_live_source_is_stamped_at_capture_a_file_like_one_when_pulled() {
        let (src, got) = frames(
            "videotestsrc is-live=true num-buffers=4 ! video/x-raw,format=GRAY8,width=16,height=16,framerate=50/1 ! appsink",
            256,
            100,
        );
        assert!(src.is_live());
        let now = monotonic_ns();
        let t: Vec<u64> = got.iter().map(|(f, _)| f.t_capture_ns).collect();
        assert_eq!(t.len(), 4);
        // PTS spacing exactly: the stamps are the source's, not the pull times.
        for d in t.windows(2).map(|w| w[1] - w[0]) {
            assert!(d.abs_diff(20_000_000) <= 1, "{t:?}");
        }
        assert!(
            t[3] <= now && now - t[3] < 10_000_000_000,
            "{t:?} vs now {now}"
        );
        assert_eq!(
            got.iter().map(|(f, _)| f.seq).collect::<Vec<_>>(),
            [0, 1, 2, 3]
        );

        let before = monotonic_ns();
        let (src, got) = frames(
            "videotestsrc num-buffers=3 ! video/x-raw,format=GRAY8,width=16,height=16 ! appsink sync=false",
            256,
            100,
        );
        assert!(!src.is_live());
        let after = monotonic_ns();
        assert!(
            got.iter()
                .all(|(f, _)| before <= f.t_capture_ns && f.t_capture_ns <= after)
        );
        let wall = wall_ns();
        assert!(
            got.iter()
                .all(|(f, _)| f.t_wall_ns <= wall && wall - f.t_wall_ns < 10_000_000_000)
        );
    }

    #[test]
    fn a_pipeline_without_appsink_gets_one_appended() {
        // Ends in caps, in a format camera_frames does not carry: the appended videoconvert
        // converts it.
        let (_, got) = frames(
            "videotestsrc num-buffers=2 ! video/x-raw,format=I420,width=8,height=8",
            1024,
            100,
        );
        assert_eq!(got.len(), 2);
        assert!(got.iter().all(|(f, _)| (f.width, f.height) == (8, 8)));
        let (_, got) = frames("videotestsrc num-buffers=1", 320 * 240 * 3, 100);
        assert_eq!(got.len(), 1);
    }

    fn error_of(description: &str) -> String {
        let mut buf = vec![0u8; 1 << 16];
        let mut src = match GstSource::new(description) {
            Ok(s) => s,
            Err(e) => return e.to_string(),
        };
        for _ in 0..100 {
            match src.next_frame(&mut buf) {
                Err(e) => return e.to_string(),
                Ok(Next::End) => panic!("{description}: ended without an error"),
                Ok(_) => {}
            }
        }
        panic!("{description}: no error");
    }

    #[test]
    fn bad_pipelines_are_errors_naming_the_element() {
        let e = error_of("videotestsrc ! rcmotnosuchelement ! appsink");
        assert!(e.contains("rcmotnosuchelement"), "{e}");
        let e = error_of("videotestsrc ! video/x-raw,format=I420 ! appsink name=sink");
        assert!(e.contains("negotiat") && e.contains("videoconvert"), "{e}");
        let e = error_of("v4l2src device=/dev/rcmot-no-such-camera ! appsink");
        assert!(
            e.contains("v4l2src") && e.contains("/dev/rcmot-no-such-camera"),
            "{e}"
        );
        let e = error_of("videotestsrc ! appsink caps=video/x-raw,format=I420");
        assert!(e.contains("takes none of"), "{e}");
        let e = error_of("videotestsrc ! tee name=t ! queue ! appsink t. ! queue ! appsink");
        assert!(e.contains("2 appsinks"), "{e}");
        let e = error_of("videotestsrc ! ! appsink");
        assert!(e.contains("videotestsrc ! ! appsink"), "{e}");
    }

    #[test]
    fn copy_plane_copies_rows_between_strides() {
        let src: Vec<u8> = (0..12).collect(); // 3 rows of 3 bytes, stride 4
        let mut dst = [0u8; 9];
        copy_plane(&src, 4, &mut dst, 3, 3, 3).unwrap();
        assert_eq!(dst, [0, 1, 2, 4, 5, 6, 8, 9, 10]);
        let mut same = [0u8; 11];
        copy_plane(&src, 4, &mut same, 4, 3, 3).unwrap();
        assert_eq!(same, src[..11]);
        assert!(copy_plane(&src, 4, &mut [0u8; 8], 3, 3, 3).is_none());
        assert!(copy_plane(&src[..10], 4, &mut dst, 3, 3, 3).is_none());
    }

    #[test]
    fn layout_keeps_a_common_stride_that_fits() {
        let l = |s: &[usize], max| layout(PixelFormat::Nv12, 6, 4, s, max);
        assert_eq!(
            l(&[8, 8], 48),
            Some(Layout {
                stride: 8,
                bytes: 48
            })
        );
        assert_eq!(
            l(&[8, 8], 47),
            Some(Layout {
                stride: 6,
                bytes: 36
            })
        );
        assert_eq!(
            l(&[8, 12], 100),
            Some(Layout {
                stride: 6,
                bytes: 36
            })
        );
        assert_eq!(l(&[8, 8], 35), None);
        assert_eq!(
            l(&[4, 4], 100),
            Some(Layout {
                stride: 6,
                bytes: 36
            })
        );
    }
}
