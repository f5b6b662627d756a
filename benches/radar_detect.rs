//! Radar detection per 256×256×64 RAD frame on one core (budget ≤ 2 ms median): the full
//! `RadarDetector::detect` (streaming RA map + dB map, CA-CFAR with a summed-area table,
//! grouping, features) on noise + 8 targets, its parts (RA power pass alone vs a plain 32 MiB
//! read), OS-CFAR for comparison, with criterion medians and an own p50/p99 loop.
//!
//! `taskset -c 1 cargo bench --bench radar_detect`

#[path = "../tests/detect_common/mod.rs"]
mod detect_common;

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_radar_detect::{CfarKind, DetectorConfig, RadarDetector, heatmap};
use shm_types::RadarDetections;
use std::hint::black_box;
use std::time::Instant;

fn p(sorted: &[f64], q: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * q).round() as usize]
}

fn timing(name: &str, iters: usize, mut f: impl FnMut()) {
    for _ in 0..5 {
        f();
    }
    let mut t: Vec<f64> = (0..iters)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    println!(
        "{name}: p50 {:.3} ms  p99 {:.3} ms  max {:.3} ms  ({iters} iters)",
        p(&t, 0.5),
        p(&t, 0.99),
        t[t.len() - 1]
    );
}

fn bench(c: &mut Criterion) {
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
    let mut det = RadarDetector::new(DetectorConfig::default(), &h).unwrap();
    let mut out = Box::new(RadarDetections::EMPTY);
    det.detect(&h, &cube, &mut out).unwrap();
    println!("CA: {} detections, stats {:?}", out.count, det.last_stats());
    let mut os_cfg = DetectorConfig::default();
    os_cfg.cfar.kind = CfarKind::Os;
    let mut os = RadarDetector::new(os_cfg, &h).unwrap();
    os.detect(&h, &cube, &mut out).unwrap();
    println!("OS: {} detections, stats {:?}", out.count, os.last_stats());

    let mut power = vec![0f32; 256 * 256];
    timing("detect_ca_256x256x64", 200, || {
        det.detect(&h, black_box(&cube), &mut out).unwrap();
    });
    timing("ra_power_pass", 200, || {
        black_box(heatmap::ra_power(black_box(&cube), 64, &mut power));
    });
    let floats = heatmap::as_f32(&cube);
    timing("read_32MiB_sum_squares_floor", 200, || {
        black_box(heatmap::sum_squares(black_box(floats)));
    });
    timing("detect_os_256x256x64", 30, || {
        os.detect(&h, black_box(&cube), &mut out).unwrap();
    });

    let mut g = c.benchmark_group("radar_detect");
    g.sample_size(50);
    g.bench_function("detect_ca_256x256x64", |b| {
        b.iter(|| det.detect(&h, black_box(&cube), &mut out).unwrap())
    });
    g.bench_function("ra_power_pass", |b| {
        b.iter(|| black_box(heatmap::ra_power(black_box(&cube), 64, &mut power)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
