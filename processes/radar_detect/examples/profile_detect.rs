//! Profiling loop for `perf record`: `RadarDetector::detect_with_power` (the pipeline path) on
//! a synthetic 256×256×64 cube (unit noise + 8 targets), `ITERS` times (default 2000).
//!
//! `cargo build --release -p rcmot-radar-detect --example profile_detect &&
//!  taskset -c 1 perf record -g target/release/examples/profile_detect`

#[path = "../../../tests/detect_common/mod.rs"]
mod detect_common;

use rcmot_radar_detect::{DetectorConfig, RadarDetector, heatmap};
use shm_types::RadarDetections;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let iters: usize = std::env::var("ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let h = detect_common::header(256, 256, 64);
    let mut cube = detect_common::noise_cube(&h, 42);
    for (i, (r, a)) in [
        (20.0, 100.0),
        (40.0, 140.0),
        (60.0, 60.0),
        (80.0, 200.0),
        (100.0, 128.0),
        (130.0, 90.0),
        (160.0, 170.0),
        (200.0, 128.0),
    ]
    .into_iter()
    .enumerate()
    {
        detect_common::add_target(&h, &mut cube, r, a, 10.0 + 5.0 * i as f64, 60.0);
    }
    let mut power = vec![0f32; h.range_bins as usize * h.azimuth_bins as usize];
    if heatmap::ra_power(&cube, h.doppler_bins as usize, &mut power).is_some() {
        return Err("non-finite synthetic cube".into());
    }
    let mut det = RadarDetector::new(DetectorConfig::default(), &h)?;
    let mut out = Box::new(RadarDetections::EMPTY);
    let cpu0 = thread_cpu_ns();
    let t = std::time::Instant::now();
    for _ in 0..iters {
        det.detect_with_power(&h, &cube, &power, &mut out)?;
    }
    if std::env::var_os("DUMP").is_some() {
        for d in out.as_slice() {
            let fsum: f64 = d.feature.iter().map(|&x| x as f64).sum();
            println!(
                "{:.6} {:.6} {:.6} {:.4} {:.4} {:.6} {:.6} {} {} {} {} {} fsum {:.6}",
                d.range_m,
                d.azimuth_rad,
                d.velocity_mps,
                d.snr_db,
                d.peak_power_db,
                d.doppler_spread_mps,
                d.extent_cross_m,
                d.range_bin_lo,
                d.range_bin_hi,
                d.azimuth_bin_lo,
                d.azimuth_bin_hi,
                d.num_cells,
                fsum
            );
        }
    }
    let cpu_ms = thread_cpu_ns().saturating_sub(cpu0) as f64 / 1e6 / iters as f64;
    eprintln!(
        "{iters} frames, {:.3} ms/frame wall, {cpu_ms:.3} ms/frame on-CPU, {} detections, {:?}",
        t.elapsed().as_secs_f64() * 1e3 / iters as f64,
        out.count,
        det.last_stats()
    );
    Ok(())
}

/// Time this thread spent on a CPU (ns), from `/proc/thread-self/schedstat`; 0 if unreadable.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}
