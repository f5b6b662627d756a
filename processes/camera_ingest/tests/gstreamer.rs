//! `--source gstreamer` end to end (feature `gstreamer`): the real `rcmot-camera-ingest` binary
//! runs a real GStreamer pipeline and publishes over real iceoryx2 shared memory; this test's
//! subscriber reads the frames in place.
//!
//! - a live `videotestsrc` at 30 fps: count, size, format, pixels, and monotonic stamps that are
//!   the source's buffer timestamps (spaced exactly one period per sequence step), between the
//!   test's start and the moment each frame is read;
//! - a video file this test encodes (MJPEG in AVI, `jpegenc ! avimux`) from frames rendered by
//!   rcmot's renderer, played back through `filesrc ! decodebin ! videoconvert ! appsink`: each
//!   frame's pixels are close to the rendered frame of its sequence number, and closer to it
//!   than to any other rendered frame;
//! - bad pipelines (missing element, failed caps negotiation): a clear error naming the
//!   element, a nonzero exit, no panic.
//!
//! Every test has its own iceoryx2 namespace, waits are bounded, nothing is left in /dev/shm.
//! The binary is the one cargo builds for this test, with the same features.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use rcmot_camera_ingest::gst_source::gst;
use rcmot_camera_ingest::gst_source::gst::prelude::*;
use rcmot_ipc::{Inbox, IpcNode, SliceSubscriber, TelemetryReport, TelemetrySubscriber};
use rcmot_render::live::LiveImages;
use shm_types::{
    CameraFrameHeader, PixelFormat, ServiceSizing, Stage, monotonic_ns, service_names as names,
};

#[path = "../../../tests/common/mod.rs"]
mod common;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

/// The newest final telemetry report of `process` in the queue.
fn final_report(tel: &TelemetrySubscriber, process: &str) -> Option<TelemetryReport> {
    let mut last = None;
    while let Ok(Some(r)) = tel.receive() {
        if r.process == process && r.is_final() {
            last = Some(r);
        }
    }
    last
}

/// One received frame: its header, its payload bytes and the monotonic time it was read.
type Received = (CameraFrameHeader, Vec<u8>, u64);

/// Runs `rcmot-camera-ingest --source gstreamer --pipeline <pipeline>` in namespace `ns` until
/// it exits (end of stream), collecting every frame the subscriber sees and the final report.
fn run_pipeline(
    ns: &str,
    pipeline: &str,
    max_frame_bytes: usize,
) -> (Vec<Received>, TelemetryReport) {
    let node = IpcNode::new("camera_gst_test", ns).expect("node");
    let tel = TelemetrySubscriber::open(&node).expect("telemetry");
    let sub: SliceSubscriber<u8, CameraFrameHeader> =
        SliceSubscriber::open(&node, names::CAMERA_FRAMES, &ServiceSizing::CAMERA_FRAMES)
            .expect("camera subscriber");
    let inbox = Inbox::open(&node, &[names::CAMERA_FRAMES]).expect("inbox");
    let mut ingest = Proc::spawn(
        "rcmot-camera-ingest",
        ns,
        &[
            "--source",
            "gstreamer",
            "--pipeline",
            pipeline,
            "--max-frame-bytes",
            &max_frame_bytes.to_string(),
            "--telemetry-ms",
            "50",
        ],
    );
    let mut seen = Vec::new();
    let mut fin = None;
    let status = wait_until(Duration::from_secs(120), "end of the stream", || {
        let _ = inbox.wait(Duration::from_millis(20));
        fin = final_report(&tel, "camera_ingest").or(fin.take());
        while let Some(s) = sub.receive().expect("receive") {
            let read_at = monotonic_ns();
            let hd = *s.header();
            assert!(hd.validate(s.payload().len()).is_ok(), "{hd:?}");
            seen.push((
                hd,
                s.payload()[..hd.payload_bytes as usize].to_vec(),
                read_at,
            ));
        }
        ingest.try_exit()
    });
    assert!(status.success(), "rcmot-camera-ingest failed: {status:?}");
    // Frames published just before the exit.
    while let Some(s) = sub.receive().expect("receive") {
        let hd = *s.header();
        seen.push((
            hd,
            s.payload()[..hd.payload_bytes as usize].to_vec(),
            monotonic_ns(),
        ));
    }
    let report = wait_until(Duration::from_secs(10), "final telemetry", || {
        let _ = tel.inbox().wait(Duration::from_millis(50));
        final_report(&tel, "camera_ingest").or(fin.take())
    });
    (seen, report)
}

#[test]
fn live_test_source_frames_arrive_with_their_capture_stamps() {
    const FRAMES: u64 = 20;
    const PERIOD_NS: u64 = 33_333_333; // 30 fps
    let ns = namespace("gstlive");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let start = monotonic_ns();
    let (seen, report) = run_pipeline(
        &ns,
        &format!(
            "videotestsrc is-live=true num-buffers={FRAMES} pattern=solid-color foreground-color=0xff204060 \
             ! video/x-raw,width=320,height=240,format=RGB,framerate=30/1 ! appsink name=sink"
        ),
        320 * 240 * 3,
    );
    assert_no_leftovers(&ns);
    assert_eq!(report.counters.produced, FRAMES, "{:?}", report.counters);
    assert_eq!(report.counters.rejected, 0, "{:?}", report.counters);
    assert_eq!(report.counters.errors, 0, "{:?}", report.counters);
    // The subscriber keeps the newest frame (buffer 1): under load it may miss some, never
    // the last.
    assert!(seen.len() >= 2, "{} frames seen", seen.len());
    assert_eq!(seen.last().map(|s| s.0.frame.seq), Some(FRAMES - 1));
    for (hd, px, read_at) in &seen {
        assert_eq!((hd.width, hd.height, hd.stride), (320, 240, 960), "{hd:?}");
        assert_eq!(hd.format, PixelFormat::Rgb8 as u32);
        assert!(
            px.chunks(3).all(|c| c == [0x20, 0x40, 0x60]),
            "seq {}",
            hd.frame.seq
        );
        let t = hd.frame.t_capture_ns;
        let stamp = hd
            .frame
            .stamp_of(Stage::CameraIngest)
            .expect("ingest stamp");
        assert!(
            start <= t && t <= stamp && stamp <= *read_at,
            "{start} {t} {stamp} {read_at}"
        );
    }
    for w in seen.windows(2) {
        let (a, b) = (&w[0].0.frame, &w[1].0.frame);
        assert!(b.seq > a.seq, "in order");
        let expected = (b.seq - a.seq) * PERIOD_NS;
        let dt = b.t_capture_ns - a.t_capture_ns;
        // videotestsrc stamps frame n at n/30 s (rounded to ns): the buffer PTS, not the
        // time the frame was pulled.
        assert!(
            dt.abs_diff(expected) <= b.seq - a.seq,
            "seq {}→{}: {dt} ns",
            a.seq,
            b.seq
        );
    }
}

/// Writes `frames` rendered images as PNG files `dir/000.png`… and encodes them into
/// `dir/render.avi` (MJPEG, `fps` frames/s) with GStreamer; returns the RGB images.
fn render_and_encode(dir: &Path, indices: &[u64], fps: u32) -> (u32, u32, Vec<Vec<u8>>) {
    let mut live = LiveImages::new("urban-intersection", 7, None).expect("renderer");
    let (w, h) = live.image_size();
    let mut images = Vec::new();
    for (k, &i) in indices.iter().enumerate() {
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        assert!(
            live.frame(i, &mut rgb, 3 * w as usize).expect("render"),
            "frame {i} in an outage"
        );
        image::RgbImage::from_raw(w, h, rgb.clone())
            .expect("image")
            .save(dir.join(format!("{k:03}.png")))
            .expect("save png");
        images.push(rgb);
    }
    gst::init().expect("gstreamer init");
    let encode = format!(
        "multifilesrc location={}/%03d.png index=0 stop-index={} caps=image/png,framerate={fps}/1 \
         ! pngdec ! videoconvert ! jpegenc quality=95 ! avimux ! filesink location={}/render.avi",
        dir.display(),
        indices.len() - 1,
        dir.display()
    );
    let pipeline = gst::parse::launch(&encode).expect("encoder pipeline");
    pipeline.set_state(gst::State::Playing).expect("encoding");
    let bus = pipeline.bus().expect("bus");
    let msg = bus
        .timed_pop_filtered(
            gst::ClockTime::from_seconds(60),
            &[gst::MessageType::Eos, gst::MessageType::Error],
        )
        .expect("encoding finished within 60 s");
    if let gst::MessageView::Error(e) = msg.view() {
        panic!("encoding: {} ({:?})", e.error(), e.debug());
    }
    pipeline.set_state(gst::State::Null).expect("stop encoder");
    (w, h, images)
}

fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| u64::from(x.abs_diff(*y)))
        .sum::<u64>() as f64
        / a.len() as f64
}

#[test]
fn a_video_file_of_rendered_frames_plays_back_close_to_the_renders() {
    // Two seconds apart: the scene (objects, light) differs between any two of them.
    let indices: Vec<u64> = (0..6).map(|k| k * 60).collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let (w, h, rendered) = render_and_encode(dir.path(), &indices, 10);
    let avi = dir.path().join("render.avi");
    assert!(std::fs::metadata(&avi).expect("encoded file").len() > 0);

    let ns = namespace("gstfile");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    // sync=true (the appsink's default): the file plays at its own 10 frames/s.
    let (seen, report) = run_pipeline(
        &ns,
        &format!(
            "filesrc location={} ! decodebin ! videoconvert ! video/x-raw,format=RGB ! appsink name=sink",
            avi.display()
        ),
        (w * h * 3) as usize,
    );
    assert_no_leftovers(&ns);
    assert_eq!(
        report.counters.produced,
        indices.len() as u64,
        "{:?}",
        report.counters
    );
    assert_eq!(report.counters.rejected, 0, "{:?}", report.counters);
    assert!(seen.len() >= 2, "{} frames seen", seen.len());
    assert_eq!(
        seen.last().map(|s| s.0.frame.seq),
        Some(indices.len() as u64 - 1)
    );
    for w2 in seen.windows(2) {
        assert!(w2[1].0.frame.seq > w2[0].0.frame.seq);
        assert!(w2[1].0.frame.t_capture_ns > w2[0].0.frame.t_capture_ns);
    }
    for (hd, px, _) in &seen {
        assert_eq!(
            (hd.width, hd.height, hd.format),
            (w, h, PixelFormat::Rgb8 as u32)
        );
        // Packed rows: the decoder's RGB rows need no padding at this width.
        assert_eq!(hd.stride, 3 * w);
        let k = hd.frame.seq as usize;
        let diffs: Vec<f64> = rendered.iter().map(|r| mean_abs_diff(px, r)).collect();
        eprintln!("frame {k}: mean |Δ| to each rendered frame {diffs:.2?}");
        // JPEG at quality 95 with 4:2:0 chroma, and the renderer's per-pixel sensor noise:
        // a few levels on average.
        assert!(
            diffs[k] < 6.0,
            "frame {k}: mean |Δ| {:.2} vs rendered",
            diffs[k]
        );
        for (j, d) in diffs.iter().enumerate() {
            assert!(
                j == k || *d > diffs[k],
                "frame {k} is closer to rendered frame {j}: {diffs:?}"
            );
        }
    }
}

/// Runs the binary with `pipeline`, expecting a failure; returns its stderr.
fn failing_run(ns: &str, pipeline: &str) -> String {
    let mut child = Command::new(common::bin("rcmot-camera-ingest"))
        .args([
            "--source",
            "gstreamer",
            "--pipeline",
            pipeline,
            "--namespace",
            ns,
        ])
        .env("RUST_BACKTRACE", "0")
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rcmot-camera-ingest");
    let status = wait_until(
        Duration::from_secs(60),
        "rcmot-camera-ingest to fail",
        || child.try_wait().expect("try_wait"),
    );
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut stderr)
        .expect("read stderr");
    assert!(
        !status.success(),
        "{pipeline}: exited successfully\n{stderr}"
    );
    assert_eq!(
        status.code(),
        Some(1),
        "{pipeline}: not an error exit\n{stderr}"
    );
    assert!(
        !stderr.contains("panicked"),
        "{pipeline}: panicked\n{stderr}"
    );
    stderr
}

#[test]
fn bad_pipelines_exit_with_an_error_naming_the_element() {
    let ns = namespace("gstbad");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let e = failing_run(&ns, "videotestsrc ! rcmotnosuchelement ! appsink");
    assert!(e.contains("no element \"rcmotnosuchelement\""), "{e}");
    let e = failing_run(
        &ns,
        "videotestsrc ! video/x-raw,format=I420 ! appsink name=sink",
    );
    assert!(
        e.contains("GstVideoTestSrc:videotestsrc0") && e.contains("not-negotiated"),
        "{e}"
    );
    assert!(e.contains("videoconvert"), "the error says what to do: {e}");
    let e = failing_run(
        &ns,
        "filesrc location=/nonexistent/rcmot.avi ! decodebin ! appsink",
    );
    assert!(
        e.contains("GstFileSrc") && e.contains("/nonexistent/rcmot.avi"),
        "{e}"
    );
    assert_no_leftovers(&ns);
}
