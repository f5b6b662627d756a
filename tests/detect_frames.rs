//! Camera detection on pixels over real shared memory: this test publishes camera frames into
//! the real `camera_frames` service (`[u8]` + `CameraFrameHeader`, in RGB8, BGR8, GRAY8, NV12 and
//! YUYV, and one frame with a lying header), the real `rcmot-camera-detect --source frames`
//! binary runs the fixture model `yolo_e2e_mean.onnx` on them, and the test receives its
//! `CameraDetections`.
//!
//! The model's one box has score = mean of the R plane of its input, so each score checks what
//! the letterbox wrote from the shared-memory pixels (scale, padding 114, colour conversion);
//! the box checks the letterbox undo, the class the model's `names` metadata; seq, capture
//! time and the ingest stamp must come through from the frame. The bad frame is counted as
//! `rejected` in the final telemetry and produces nothing. Nothing is left in /dev/shm.
//!
//! Needs ONNX Runtime (skipped with a note without it, unless `RCMOT_REQUIRE_ORT=1`) and the
//! binary: `cargo build --release -p rcmot-camera-detect`.

use std::time::Duration;

use rcmot_ipc::{Inbox, IpcNode, SlicePublisher, TelemetrySubscriber, ValueSubscriber};
use shm_types::{
    CameraDetections, CameraFrameHeader, FrameHeader, ObjectClass, PixelFormat, ServiceSizing,
    Stage, monotonic_ns, service_names as names,
};

mod common;
mod ort_support;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

const W: u32 = 128;
const H: u32 = 96;

/// Mean of the R plane after letterboxing a uniform `W × H` frame of red `r` into 64 × 64:
/// scale 0.5, 48 image rows and 16 padding rows of 114.
fn expected_score(r: f32) -> f32 {
    (r * 48.0 + 114.0 * 16.0) / (64.0 * 255.0)
}

/// A uniform frame: (format, bytes, stride, red value the model should see).
fn frames() -> Vec<(PixelFormat, Vec<u8>, u32, f32)> {
    let n = (W * H) as usize;
    let rgb: Vec<u8> = (0..n).flat_map(|_| [200u8, 10, 20]).collect();
    let bgr: Vec<u8> = (0..n).flat_map(|_| [20u8, 10, 200]).collect();
    // Gray with a padded stride: rows of W + 16 bytes.
    let gstride = W + 16;
    let gray = vec![150u8; (gstride * H) as usize];
    // NV12 / YUYV white: Y = 235, U = V = 128 → RGB 255 (BT.601 limited range).
    let mut nv12 = vec![235u8; n];
    nv12.extend(std::iter::repeat_n(128u8, n / 2));
    let yuyv: Vec<u8> = (0..n / 2).flat_map(|_| [235u8, 128, 235, 128]).collect();
    vec![
        (PixelFormat::Rgb8, rgb, 3 * W, 200.0),
        (PixelFormat::Bgr8, bgr, 3 * W, 200.0),
        (PixelFormat::Gray8, gray, gstride, 150.0),
        (PixelFormat::Nv12, nv12, W, 255.0),
        (PixelFormat::Yuyv, yuyv, 2 * W, 255.0),
    ]
}

#[test]
fn camera_detect_runs_the_model_on_shared_memory_frames() {
    if !ort_support::ort_available() {
        return;
    }
    let ns = namespace("detframes");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let model = common::repo_root().join("fixtures/models/yolo_e2e_mean.onnx");
    let model = model.to_str().expect("utf-8 path").to_owned();
    let max_len = (3 * W * H) as usize;
    {
        let node = IpcNode::new("detect_frames_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let frames_out: SlicePublisher<u8, CameraFrameHeader> = SlicePublisher::open(
            &node,
            names::CAMERA_FRAMES,
            &ServiceSizing::CAMERA_FRAMES,
            max_len,
        )
        .expect("camera_frames publisher");
        let dets: ValueSubscriber<CameraDetections> =
            ValueSubscriber::open(&node, names::CAMERA_DETECTIONS, &ServiceSizing::DETECTIONS)
                .expect("detections subscriber");
        let inbox = Inbox::open(&node, &[names::CAMERA_DETECTIONS]).expect("inbox");

        let mut detect = Proc::spawn(
            "rcmot-camera-detect",
            &ns,
            &[
                "--source",
                "frames",
                "--model",
                &model,
                "--conf-threshold",
                "0.1",
                "--telemetry-ms",
                "50",
            ],
        );
        wait_until(Duration::from_secs(60), "camera_detect telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            assert!(detect.try_exit().is_none(), "camera_detect exited early");
            std::iter::from_fn(|| tel.receive().ok().flatten())
                .find(|r| r.process == "camera_detect")
        });

        let send = |seq: u64, format: PixelFormat, bytes: &[u8], stride: u32, lie: bool| {
            let mut loan = frames_out.loan(max_len).expect("loan");
            let mut frame = FrameHeader {
                seq,
                t_capture_ns: monotonic_ns(),
                ..FrameHeader::default()
            };
            frame.stamp(Stage::CameraIngest, monotonic_ns());
            let mut h = CameraFrameHeader::packed(frame, W, H, format);
            h.stride = stride;
            h.payload_bytes = format.image_bytes(stride, H);
            if lie {
                // More bytes than the sample holds: must be refused, never read.
                h.payload_bytes = max_len as u64 + 4096;
            }
            *loan.header_mut() = h;
            loan.payload_mut()[..bytes.len()].copy_from_slice(bytes);
            loan.send().expect("send frame");
            frame
        };

        let mut seq = 0u64;
        for (format, bytes, stride, red) in frames() {
            // One frame at a time: the detector's buffer holds one (newest wins).
            if format == PixelFormat::Gray8 {
                send(seq, format, &bytes, stride, true);
                seq += 1;
                // Refused before the next frame goes out: sent back to back, the next one
                // would replace it in the one-sample buffer on a loaded machine (counted as an
                // overflow, not a rejection).
                wait_until(Duration::from_secs(30), "the lying frame refused", || {
                    let _ = tel.inbox().wait(Duration::from_millis(50));
                    assert!(detect.try_exit().is_none(), "camera_detect exited");
                    std::iter::from_fn(|| tel.receive().ok().flatten())
                        .find(|r| r.process == "camera_detect" && r.counters.rejected >= 1)
                });
            }
            let sent = send(seq, format, &bytes, stride, false);
            let got = wait_until(
                Duration::from_secs(30),
                &format!("detections of the {} frame", format.name()),
                || {
                    let _ = inbox.wait(Duration::from_millis(50));
                    assert!(detect.try_exit().is_none(), "camera_detect exited");
                    dets.receive()
                        .expect("receive")
                        .filter(|d| d.frame.seq == sent.seq)
                        .map(|d| *d)
                },
            );
            let name = format.name();
            assert_eq!(got.frame.t_capture_ns, sent.t_capture_ns, "{name}");
            assert_eq!(
                got.frame.stamp_of(Stage::CameraIngest),
                sent.stamp_of(Stage::CameraIngest),
                "{name}: the ingest stamp comes through"
            );
            assert!(got.frame.stamp_of(Stage::CameraDetect).is_some(), "{name}");
            assert_eq!((got.image_width, got.image_height), (W, H), "{name}");
            assert_eq!(got.count, 1, "{name}: {:?}", got.as_slice());
            let d = got.as_slice()[0];
            assert_eq!(d.class, ObjectClass::Car as u8, "{name}: names metadata");
            // Model box (8, 8, 24, 40) in the 64×64 input: ×2, minus pad_y = 8 → source.
            assert_eq!([d.u0, d.v0, d.u1, d.v1], [16.0, 0.0, 48.0, 64.0], "{name}");
            let want = expected_score(red);
            assert!(
                (d.confidence - want).abs() < 2e-3,
                "{name}: score {} = mean R of the model input, want {want}",
                d.confidence
            );
            seq += 1;
        }

        assert!(
            detect.interrupt_and_wait(Duration::from_secs(30)).success(),
            "camera_detect exit status"
        );
        let fin = wait_until(Duration::from_secs(10), "final telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            std::iter::from_fn(|| tel.receive().ok().flatten())
                .find(|r| r.is_final() && r.process == "camera_detect")
        });
        let c = fin.counters;
        assert_eq!((c.received, c.processed, c.rejected), (6, 5, 1), "{c:?}");
        assert_eq!(c.errors, 0, "{c:?}");
    }
    assert_no_leftovers(&ns);
}
