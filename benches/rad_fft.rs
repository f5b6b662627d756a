//! RAD FFT of the default profile (256×192×4 complex int16 → 256×256×64 complex64) on one core:
//! criterion median, our own p50/p99 timing loop, a 32 MiB memset floor and the NumPy reference
//! of the same definition (`benches/rad_fft_numpy.py`, run when `.venv/bin/python` exists).
//!
//! `taskset -c 1 cargo bench --bench rad_fft`

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::C32;
use std::hint::black_box;
use std::mem::MaybeUninit;
use std::time::Instant;

const CFG: &str = include_str!("../configs/radar/awr1843_rad256.cfg");

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn timing_loop(name: &str, iters: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..5 {
        f();
    }
    let mut t: Vec<f64> = (0..iters)
        .map(|_| {
            let a = Instant::now();
            f();
            a.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let (p50, p99) = (percentile(&t, 0.5), percentile(&t, 0.99));
    println!(
        "{name}: p50 {p50:.3} ms, p99 {p99:.3} ms, max {:.3} ms ({iters} frames)",
        t[t.len() - 1]
    );
    (p50, p99)
}

fn numpy_reference_ms() -> Option<f64> {
    let root = env!("CARGO_MANIFEST_DIR");
    let py = format!("{root}/.venv/bin/python");
    if !std::path::Path::new(&py).exists() {
        println!("numpy reference: skipped ({py} missing; run tools/setup-python.sh)");
        return None;
    }
    let out = std::process::Command::new(&py)
        .arg(format!("{root}/benches/rad_fft_numpy.py"))
        .arg("--frames")
        .arg("10")
        .env("OMP_NUM_THREADS", "1")
        .env("OPENBLAS_NUM_THREADS", "1")
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    print!("{text}");
    text.lines()
        .find_map(|l| l.strip_prefix("numpy_median_ms "))
        .and_then(|v| v.trim().parse().ok())
}

fn bench(c: &mut Criterion) {
    let cfg = RadarConfig::parse(CFG, "awr1843_rad256.cfg").expect("shipped cfg parses");
    let input = rcmot_radar_fft::test_frame(cfg.adc_frame_len());
    let mut fft = RadFft::new(&cfg, FftOptions::default()).expect("default options");
    let len = fft.output_len();
    let mut out: Vec<MaybeUninit<C32>> = Vec::with_capacity(len);
    out.resize_with(len, MaybeUninit::uninit);
    let mut floor = vec![0u8; len * 8];

    println!("kernel: {}", fft.kernel_name());
    let mut st = [0u64; 3];
    for _ in 0..50 {
        let t = fft.process_profiled(&input, &mut out).expect("sizes match");
        for (a, b) in st.iter_mut().zip(t) {
            *a += b;
        }
    }
    println!(
        "stages (mean of 50): range {:.3} ms, doppler {:.3} ms, azimuth {:.3} ms",
        st[0] as f64 / 50e6,
        st[1] as f64 / 50e6,
        st[2] as f64 / 50e6
    );
    let (fft_p50, fft_p99) = timing_loop("rad_fft", 300, || {
        fft.process(black_box(&input), black_box(&mut out))
            .expect("sizes match");
    });
    let mut portable = RadFft::new(&cfg, FftOptions::default()).expect("default options");
    portable.use_portable_kernel();
    let (port_p50, _) = timing_loop("rad_fft (portable kernel)", 100, || {
        portable
            .process(black_box(&input), black_box(&mut out))
            .expect("sizes match");
    });
    let mut comp = RadFft::new(
        &cfg,
        FftOptions {
            doppler_compensation: true,
            ..FftOptions::default()
        },
    )
    .expect("compensated options");
    let (comp_p50, _) = timing_loop("rad_fft (doppler_compensation)", 300, || {
        comp.process(black_box(&input), black_box(&mut out))
            .expect("sizes match");
    });
    let (memset_p50, _) = timing_loop("memset 32 MiB", 300, || {
        black_box(&mut floor).fill(black_box(1));
    });
    println!("ratio rad_fft / memset floor: {:.2}", fft_p50 / memset_p50);
    println!(
        "ratio portable / {}: {:.2}",
        fft.kernel_name(),
        port_p50 / fft_p50
    );
    println!(
        "ratio doppler_compensation / default: {:.3}",
        comp_p50 / fft_p50
    );
    if let Some(np) = numpy_reference_ms() {
        println!(
            "ratio numpy / rad_fft: {:.1}x faster than NumPy",
            np / fft_p50
        );
    }
    println!("budget: median {fft_p50:.3} ms (≤ 6 ms), p99 {fft_p99:.3} ms");

    let mut g = c.benchmark_group("rad_fft");
    g.sample_size(50);
    g.bench_function("default_profile", |b| {
        b.iter(|| {
            fft.process(black_box(&input), black_box(&mut out))
                .expect("sizes match")
        })
    });
    g.bench_function("memset_32MiB", |b| {
        b.iter(|| black_box(&mut floor).fill(black_box(1)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
