//! RadarYOLO-lite (`models/radar_yolo.onnx` through `configs/radar_yolo.toml`) against CA-CFAR,
//! the whole `RadarDetector::detect_with_power` per 256×256×64 frame on one core (RadarYOLO
//! budget ≤ 3 ms median): dB map, per-frame normalisation into the model input, ONNX Runtime
//! (one intra-op thread), decode + NMS, and the per-detection measurements and features from
//! the RAD crops — what `radar_detect` runs with `backend = "yolo"` — next to the default CFAR
//! path on the same frames, timed alternately (A, B, A, B, …) so machine load hits both alike.
//!
//! Frames: simulated `urban-intersection` and `campus-street` ADC frames (seed 121) through the
//! real FFT with the fused RA power map.
//!
//! `ORT_DYLIB_PATH=… taskset -c 1 cargo bench --bench radar_yolo`

use rcmot_radar::RadarConfig;
use rcmot_radar_detect::{DetectorConfig, RadarDetector};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveRadar};
use shm_types::{C32, CI16, RadarDetections};
use std::hint::black_box;
use std::time::Instant;

fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid, exclusively borrowed `ts`.
    unsafe {
        libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts);
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 / 1e6
}

fn q(sorted: &[f64], p: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * p).round() as usize]
}

fn summary(name: &str, t: &mut [f64], cpu: &mut [f64]) -> f64 {
    t.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    println!(
        "{name}: p50 {:.3} ms  p90 {:.3} ms  p99 {:.3} ms  max {:.3} ms  | on-CPU p50 {:.3} ms  p99 {:.3} ms  ({} iters)",
        q(t, 0.5),
        q(t, 0.9),
        q(t, 0.99),
        t[t.len() - 1],
        q(cpu, 0.5),
        q(cpu, 0.99),
        t.len()
    );
    q(t, 0.5)
}

fn main() {
    if let Err(e) = rcmot_onnx::find_onnxruntime(None) {
        println!("skipping radar_yolo bench: {e}");
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let ycfg = DetectorConfig::from_file(root.join("configs/radar_yolo.toml"))
        .expect("configs/radar_yolo.toml");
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
    let mut cfar = RadarDetector::new(DetectorConfig::default(), &h).expect("cfar");
    let mut yolo = RadarDetector::new(ycfg, &h).expect("radar yolo");
    let mut out = Box::new(RadarDetections::EMPTY);
    for (i, (cube, power)) in frames.iter().enumerate() {
        cfar.detect_with_power(&h, cube, power, &mut out).unwrap();
        let nc = out.count;
        yolo.detect_with_power(&h, cube, power, &mut out).unwrap();
        println!("frame {i}: CFAR {nc} detections, RadarYOLO {}", out.count);
    }
    let iters = 400;
    let (mut ta, mut tb, mut ca, mut cb) = (vec![], vec![], vec![], vec![]);
    for k in 0..iters + 8 {
        let (cube, power) = &frames[k % frames.len()];
        for (det, t, c) in [(&mut cfar, &mut ta, &mut ca), (&mut yolo, &mut tb, &mut cb)] {
            let c0 = thread_cpu_ms();
            let s = Instant::now();
            det.detect_with_power(&h, black_box(cube), black_box(power), &mut out)
                .unwrap();
            if k >= 8 {
                t.push(s.elapsed().as_secs_f64() * 1e3);
                c.push(thread_cpu_ms() - c0);
            }
        }
    }
    let a = summary("detect_with_power cfar (CA)", &mut ta, &mut ca);
    let b = summary("detect_with_power radar_yolo", &mut tb, &mut cb);
    println!("  ratio radar_yolo / cfar = {:.3}", b / a.max(1e-9));
}
