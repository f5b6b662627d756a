//! Real process over real iceoryx2: `rcmot-camera-ingest` publishes camera frames into shared
//! memory and this test's subscriber reads them in place.
//!
//! - `sim`: every frame's header validates and its pixels equal the renderer's output for that
//!   frame index (`rcmot_render::live::LiveImages`, same scenario and seed) run in-process.
//! - `images`: files written into the directory while the process runs are published in name
//!   order, pixel for pixel; a file larger than `--max-frame-bytes` is refused and counted as
//!   `rejected`, not a crash; a stalled directory publishes nothing.
//!
//! Needs the process binaries: `cargo build --workspace --bins` first (see tests/common).

use std::time::Duration;

use rcmot_ipc::{Inbox, IpcNode, SliceSubscriber, TelemetryReport, TelemetrySubscriber};
use rcmot_render::live::LiveImages;
use shm_types::{
    CameraFrameHeader, FrameHeader, PixelFormat, ServiceSizing, Stage, service_names as names,
};

mod common;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

fn final_report(tel: &TelemetrySubscriber, process: &str) -> Option<TelemetryReport> {
    let mut last = None;
    while let Ok(Some(r)) = tel.receive() {
        if r.process == process && r.is_final() {
            last = Some(r);
        }
    }
    last
}

fn wait_ready(tel: &TelemetrySubscriber) {
    wait_until(Duration::from_secs(60), "camera_ingest telemetry", || {
        let _ = tel.inbox().wait(Duration::from_millis(50));
        std::iter::from_fn(|| tel.receive().ok().flatten()).find(|r| r.process == "camera_ingest")
    });
}

#[test]
fn sim_frames_equal_the_renderer_output() {
    const FRAMES: u64 = 10;
    let ns = namespace("camsim");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    {
        let node = IpcNode::new("camera_ingest_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let sub: SliceSubscriber<u8, CameraFrameHeader> =
            SliceSubscriber::open(&node, names::CAMERA_FRAMES, &ServiceSizing::CAMERA_FRAMES)
                .expect("camera subscriber");
        let inbox = Inbox::open(&node, &[names::CAMERA_FRAMES]).expect("inbox");
        let mut ingest = Proc::spawn(
            "rcmot-camera-ingest",
            &ns,
            &[
                "--source",
                "sim",
                "--scenario",
                "controlled-3",
                "--seed",
                "4",
                "--max-frames",
                &FRAMES.to_string(),
                "--telemetry-ms",
                "50",
            ],
        );
        let mut reference = LiveImages::new("controlled-3", 4, None).expect("renderer");
        let (w, h) = reference.image_size();
        let mut expected = vec![0u8; (w * h * 3) as usize];
        let mut seen = Vec::new();
        // Telemetry is drained while the frames flow, so that its queue never holds stale
        // samples when the final report comes.
        let mut fin = None;
        wait_until(Duration::from_secs(120), "camera frames", || {
            let _ = inbox.wait(Duration::from_millis(100));
            fin = final_report(&tel, "camera_ingest").or(fin.take());
            while let Some(s) = sub.receive().expect("receive") {
                let hd = *s.header();
                let payload = s.payload();
                assert_eq!(hd.validate(payload.len()), Ok(PixelFormat::Rgb8), "{hd:?}");
                assert_eq!((hd.width, hd.height, hd.stride), (w, h, 3 * w));
                assert_ne!(hd.frame.flags & FrameHeader::FLAG_SIMULATED, 0);
                let stamp = hd
                    .frame
                    .stamp_of(Stage::CameraIngest)
                    .expect("ingest stamp");
                assert!(hd.frame.t_capture_ns <= stamp);
                assert!(
                    reference
                        .frame(hd.frame.seq, &mut expected, 3 * w as usize)
                        .expect("render")
                );
                assert!(
                    payload[..hd.payload_bytes as usize] == expected[..],
                    "frame {} differs from the renderer's",
                    hd.frame.seq
                );
                seen.push(hd.frame.seq);
            }
            (ingest.try_exit().is_some() && seen.len() >= 3).then_some(())
        });
        assert!(seen.windows(2).all(|p| p[0] < p[1]), "in order: {seen:?}");
        let report = wait_until(Duration::from_secs(10), "final telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            final_report(&tel, "camera_ingest").or(fin.take())
        });
        assert_eq!(report.counters.produced, FRAMES, "{:?}", report.counters);
        assert_eq!(report.counters.errors, 0, "{:?}", report.counters);
    }
    assert_no_leftovers(&ns);
}

fn save(dir: &std::path::Path, name: &str, w: u32, h: u32, seed: u8) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([seed, (x * 7) as u8, (y * 13) as u8])
    });
    let tmp = dir.join(format!(".{name}.tmp.png"));
    img.save(&tmp).expect("save png");
    // Appears atomically under its final name (as a camera writing files should do it).
    std::fs::rename(&tmp, dir.join(name)).expect("rename");
    img.into_raw()
}

#[test]
fn image_directory_frames_arrive_in_order_and_oversize_is_refused() {
    let ns = namespace("camimg");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().expect("tempdir");
    let max = (8 * 6 * 3).to_string();
    {
        let node = IpcNode::new("camera_ingest_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let sub: SliceSubscriber<u8, CameraFrameHeader> =
            SliceSubscriber::open(&node, names::CAMERA_FRAMES, &ServiceSizing::CAMERA_FRAMES)
                .expect("camera subscriber");
        let inbox = Inbox::open(&node, &[names::CAMERA_FRAMES]).expect("inbox");
        let mut ingest = Proc::spawn(
            "rcmot-camera-ingest",
            &ns,
            &[
                "--source",
                "images",
                "--images",
                dir.path().to_str().expect("utf-8"),
                "--max-frame-bytes",
                &max,
                "--max-frames",
                "3",
                "--telemetry-ms",
                "50",
            ],
        );
        wait_ready(&tel);
        let next = |what: &str| {
            wait_until(Duration::from_secs(30), what, || {
                let _ = inbox.wait(Duration::from_millis(50));
                sub.receive().expect("receive").map(|s| {
                    let hd = *s.header();
                    assert_eq!(hd.validate(s.payload().len()), Ok(PixelFormat::Rgb8));
                    (hd, s.payload()[..hd.payload_bytes as usize].to_vec())
                })
            })
        };
        let a = save(dir.path(), "000001.png", 8, 6, 1);
        let (h0, p0) = next("first image");
        assert_eq!((h0.frame.seq, h0.width, h0.height), (0, 8, 6));
        assert_eq!(p0, a);
        // Too large for the service's frames: refused, counted, the process goes on.
        save(dir.path(), "000002.png", 16, 16, 2);
        let c = save(dir.path(), "000003.png", 4, 4, 3);
        let (h1, p1) = next("third image");
        assert_eq!((h1.frame.seq, h1.width, h1.height), (1, 4, 4));
        assert_eq!(p1, c);
        assert!(
            ingest.try_exit().is_none(),
            "a stalled directory is no reason to exit"
        );
        let d = save(dir.path(), "000004.png", 8, 6, 4);
        let (h2, p2) = next("fourth image");
        assert_eq!(h2.frame.seq, 2);
        assert_eq!(p2, d);
        assert!(ingest.wait(Duration::from_secs(30)).success());
        let report = wait_until(Duration::from_secs(10), "final telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            final_report(&tel, "camera_ingest")
        });
        assert_eq!(report.counters.produced, 3, "{:?}", report.counters);
        assert_eq!(report.counters.rejected, 1, "{:?}", report.counters);
    }
    assert_no_leftovers(&ns);
}
