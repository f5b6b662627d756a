//! Simulator ADC synthesis speed: one frame of the default radar profile (192 chirps × 4 RX ×
//! 256 samples) with 10 moving objects (4 persons, 2 bicycles, 3 cars, 1 truck) and 10 clutter
//! reflectors, thermal noise on. Live use needs ≥ 30 frames/s on one core.
//!
//! `cargo bench --bench sim_synthesis` (optionally `taskset -c 1`); prints frames/s.

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_radar::RadarConfig;
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveCamera, LiveRadar};
use shm_types::{CI16, CameraDetections};
use std::hint::black_box;
use std::time::Duration;

const TEN_OBJECTS: &str = r#"
name = "bench-10-objects"
duration_s = 60.0
[clutter]
random_count = 10
[[objects]]
class = "person"
path_m = [[-4.0, 6.0], [4.0, 6.0], [4.0, 12.0], [-4.0, 12.0]]
closed = true
speed_mps = 1.4
[[objects]]
class = "person"
waypoints = [[0.0, 3.0, 15.0], [60.0, -3.0, 5.0]]
[[objects]]
class = "person"
path_m = [[-2.0, 9.0], [2.0, 18.0]]
closed = true
speed_mps = 1.2
[[objects]]
class = "person"
waypoints = [[0.0, 5.0, 8.0], [60.0, -5.0, 9.0]]
[[objects]]
class = "bicycle"
path_m = [[-6.0, 14.0], [6.0, 14.0]]
closed = true
speed_mps = 4.0
[[objects]]
class = "bicycle"
path_m = [[6.0, 10.0], [-6.0, 20.0]]
closed = true
speed_mps = 3.5
[[objects]]
class = "car"
path_m = [[-8.0, 18.0], [8.0, 18.0]]
closed = true
speed_mps = 6.0
[[objects]]
class = "car"
waypoints = [[0.0, -1.0, 25.0], [60.0, -1.0, 4.0]]
[[objects]]
class = "car"
waypoints = [[0.0, 7.0, 12.0]]
heading_deg = 0.0
[[objects]]
class = "truck"
path_m = [[10.0, 30.0], [-10.0, 30.0]]
closed = true
speed_mps = 5.0
"#;

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("rcmot-sim-bench-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("ten.toml");
    if let Err(e) = std::fs::write(&path, TEN_OBJECTS) {
        eprintln!("cannot write {}: {e}", path.display());
        return;
    }
    let path_str = path.display().to_string();
    let cfg = match RadarConfig::parse(DEFAULT_RADAR_CFG, "default") {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let mut radar = match LiveRadar::new(&path_str, &cfg, 1) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut k = 0u64;
    let mut g = c.benchmark_group("sim_synthesis");
    g.measurement_time(Duration::from_secs(10));
    g.bench_function("adc_frame_default_profile_10_objects", |b| {
        b.iter(|| {
            k += 1;
            black_box(radar.frame(black_box(k), &mut adc));
        })
    });
    let mut cam = match LiveCamera::new(&path_str, 1) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let mut dets = Box::new(CameraDetections::EMPTY);
    let mut j = 0u64;
    g.bench_function("camera_frame_10_objects", |b| {
        b.iter(|| {
            j += 1;
            black_box(cam.frame(black_box(j), &mut dets));
        })
    });
    g.finish();
    // Per-frame times of a plain loop over 300 consecutive frames (what the live source does):
    // median and tails, and the frame rate they allow (≥ 30 needed for live use).
    let mut times_ms: Vec<f64> = (0..300u64)
        .map(|i| {
            let t0 = std::time::Instant::now();
            black_box(radar.frame(10_000 + i, &mut adc));
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times_ms.sort_by(f64::total_cmp);
    let q = |p: f64| times_ms[((times_ms.len() - 1) as f64 * p).round() as usize];
    println!(
        "sim_synthesis: ADC frame (default profile, 10 objects) median {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms \
         -> {:.0} frames/s at the median, {:.0} at p99 (>= 30 needed for live use)",
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0),
        1e3 / q(0.5),
        1e3 / q(0.99)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
