//! What the learned CFD costs where it runs (issue 17), each next to the built-in path it adds
//! to or replaces, timed alternately (A, B, A, B, …) on one core so machine load hits both:
//!
//! 1. `radar_detect`: `detect_with_power` with the default CFAR detector, without and with the
//!    radar branch (`[cfd]`, `models/cfd_radar.onnx`: a RAD crop per detection, one batched run);
//! 2. `camera_detect --source frames`: `PixelDetector::detect` without and with the image
//!    branch (`models/cfd_image.onnx`);
//! 3. `calibrate` / `track`: scoring every camera × radar pair of a frame with the built-in CFD
//!    and with the learned head (`models/cfd_head.onnx`).
//!
//! Frames: simulated `campus-street` and `urban-intersection` (seed 121) through the real FFT
//! and the real renderer.
//!
//! `ORT_DYLIB_PATH=… taskset -c 1 cargo bench --bench cfd`

use rcmot_assoc::cfd::{BuiltinCfd, CommonFeatureDiscriminator, FrameView, ScoreMatrix};
use rcmot_camera_detect::pixels::{PixelDetector, PixelDetectorConfig};
use rcmot_radar::RadarConfig;
use rcmot_radar_detect::cfd_branch::RadarBranchConfig;
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_render::{RenderOptions, Renderer};
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveRadar};
use shm_types::{
    C32, CI16, CameraDetections, CameraFrameHeader, FrameHeader, PixelFormat, RadarDetections,
};
use std::hint::black_box;
use std::time::Instant;

fn q(sorted: &[f64], p: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * p).round() as usize]
}

fn summary(name: &str, t: &mut [f64]) -> f64 {
    t.sort_by(f64::total_cmp);
    println!(
        "{name}: p50 {:.3} ms  p90 {:.3} ms  p99 {:.3} ms  max {:.3} ms  ({} iters)",
        q(t, 0.5),
        q(t, 0.9),
        q(t, 0.99),
        t[t.len() - 1],
        t.len()
    );
    q(t, 0.5)
}

/// Times `a` and `b` alternately `iters` times after a warm-up; prints both and `b − a`.
fn ab(label: (&str, &str), iters: usize, mut a: impl FnMut(usize), mut b: impl FnMut(usize)) {
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for k in 0..iters + 5 {
        let s = Instant::now();
        a(k);
        let ea = s.elapsed().as_secs_f64() * 1e3;
        let s = Instant::now();
        b(k);
        let eb = s.elapsed().as_secs_f64() * 1e3;
        if k >= 5 {
            ta.push(ea);
            tb.push(eb);
        }
    }
    let ma = summary(label.0, &mut ta);
    let mb = summary(label.1, &mut tb);
    println!(
        "  added by the learned CFD: {:.3} ms per frame (median), ratio {:.2}",
        mb - ma,
        mb / ma.max(1e-9)
    );
}

fn main() {
    if let Err(e) = rcmot_onnx::find_onnxruntime(None) {
        println!("skipping cfd bench: {e}");
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let models = root.join("models");
    // Radar frames.
    let rcfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").expect("default radar cfg");
    let mut fft = RadFft::new(&rcfg, FftOptions::default()).expect("fft");
    let h = fft.header_template();
    let mut frames = Vec::new();
    for (preset, k) in [
        ("urban-intersection", 45),
        ("urban-intersection", 300),
        ("campus-street", 60),
        ("campus-street", 500),
    ] {
        let mut sim = LiveRadar::new(preset, &rcfg, 121).expect("scenario");
        let mut adc = vec![CI16::default(); rcfg.adc_frame_len()];
        sim.frame(k, &mut adc);
        let mut cube = vec![C32::default(); fft.output_len()];
        let mut power = vec![0f32; fft.power_len()];
        fft.process_with_power_into(&adc, &mut cube, &mut power)
            .expect("fft");
        frames.push((cube, power));
    }
    let mut plain = RadarDetector::new(DetectorConfig::default(), &h).expect("cfar");
    let mut learned = RadarDetector::new(
        DetectorConfig {
            cfd: Some(RadarBranchConfig {
                model: models.join("cfd_radar.onnx"),
                onnxruntime: None,
                intra_threads: 1,
            }),
            ..DetectorConfig::default()
        },
        &h,
    )
    .expect("cfar + radar branch");
    let mut out = Box::new(RadarDetections::EMPTY);
    for (i, (cube, power)) in frames.iter().enumerate() {
        plain.detect_with_power(&h, cube, power, &mut out).unwrap();
        println!("radar frame {i}: {} detections", out.count);
    }
    println!("1. radar_detect, 256×256×64 cube, CFAR");
    let mut out_b = Box::new(RadarDetections::EMPTY);
    ab(
        ("detect_with_power", "detect_with_power + radar branch"),
        200,
        |k| {
            let (cube, power) = &frames[k % frames.len()];
            plain
                .detect_with_power(&h, black_box(cube), black_box(power), &mut out)
                .unwrap();
        },
        |k| {
            let (cube, power) = &frames[k % frames.len()];
            learned
                .detect_with_power(&h, black_box(cube), black_box(power), &mut out_b)
                .unwrap();
        },
    );
    let mut radar_out = Box::new(RadarDetections::EMPTY);
    let (cube, power) = &frames[2];
    learned
        .detect_with_power(&h, cube, power, &mut radar_out)
        .unwrap();

    // Camera frames.
    let sc = rcmot_sim::Scenario::load("campus-street").expect("campus-street");
    let mut r = Renderer::new(&sc, 121, RenderOptions::default());
    let (w, hh) = r.image_size();
    let mut imgs = Vec::new();
    for k in [60u64, 300, 500, 800] {
        let mut rgb = vec![0u8; 3 * (w * hh) as usize];
        r.render(k, &mut rgb, 3 * w as usize).expect("render");
        imgs.push(rgb);
    }
    let hdr = CameraFrameHeader::packed(FrameHeader::default(), w, hh, PixelFormat::Rgb8);
    let cfg = PixelDetectorConfig {
        conf_threshold: 0.45,
        ..PixelDetectorConfig::for_model(models.join("camera_detector.onnx"))
    };
    let mut det = PixelDetector::load(&cfg).expect("camera detector");
    let mut det_l = PixelDetector::load(&PixelDetectorConfig {
        cfd_model: Some(models.join("cfd_image.onnx")),
        ..cfg.clone()
    })
    .expect("camera detector + image branch");
    let mut cam = Box::new(CameraDetections::EMPTY);
    for (i, img) in imgs.iter().enumerate() {
        det.detect(&hdr, img, &mut cam).unwrap();
        println!("camera frame {i}: {} boxes", cam.count);
    }
    println!("2. camera_detect --source frames, 640×480 RGB8");
    let mut cam_b = Box::new(CameraDetections::EMPTY);
    ab(
        (
            "PixelDetector::detect",
            "PixelDetector::detect + image branch",
        ),
        200,
        |k| det.detect(&hdr, black_box(&imgs[k % 4]), &mut cam).unwrap(),
        |k| {
            det_l
                .detect(&hdr, black_box(&imgs[k % 4]), &mut cam_b)
                .unwrap()
        },
    );
    let mut cam_out = Box::new(CameraDetections::EMPTY);
    det_l.detect(&hdr, &imgs[0], &mut cam_out).unwrap();

    // Scoring the pairs of one frame.
    let view = FrameView {
        t_radar_ns: 0,
        t_camera_ns: 0,
        radar: radar_out.as_slice(),
        camera: cam_out.as_slice(),
        image_width: w,
        image_height: hh,
    };
    println!(
        "3. CFD on one frame: {} camera × {} radar detections",
        view.camera.len(),
        view.radar.len()
    );
    let mut builtin = BuiltinCfd::default();
    let mut head =
        rcmot_assoc::onnx_cfd::load_head(&models.join("cfd_head.onnx")).expect("cfd head");
    let (mut scores, mut scores_b) = (ScoreMatrix::new(), ScoreMatrix::new());
    ab(
        ("BuiltinCfd::score_frame", "OnnxCfd::score_frame"),
        400,
        |_| builtin.score_frame(black_box(&view), &mut scores),
        |_| head.score_frame(black_box(&view), &mut scores_b),
    );
}
