//! Radar detection per 256×256×64 RAD frame on one core (budget ≤ 2 ms median), measuring what
//! the pipeline does and the older from-cube path next to it, in the same run:
//!
//! - **pipeline path**: `radar_fft` computes the RA power map `Σ_d |RAD|²` while each output row
//!   is in L1 (`RadFft::process_with_power`, service `ra_power`), and `radar_detect` runs
//!   `RadarDetector::detect_with_power` (dB map, CA-CFAR, peaks, grouping, sidelobes, features
//!   from the RAD crops): it never streams the 32 MiB cube;
//! - **from-cube path**: `RadarDetector::detect` (one streaming pass over the cube for the map,
//!   then the same steps), what a RAD consumer without the map has to do.
//!
//! Timed pairs run alternately in one loop (A, B, A, B, …) so machine load hits both alike; the
//! ratio of their medians is printed. Inputs: a synthetic cube (unit noise + 8 point targets)
//! and a simulated `urban-intersection` ADC frame through the real FFT (FFT cost with and
//! without the fused map, and FFT + detection per frame, old vs new).
//!
//! The same frame with `[tdm] refine` on (the default) and off (the refiner's per-detection cost).
//!
//! `taskset -c 1 cargo bench --bench radar_detect`

#[path = "../tests/detect_common/mod.rs"]
mod detect_common;

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_radar::RadarConfig;
use rcmot_radar_detect::{CfarKind, DetectorConfig, RadarDetector, heatmap};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveRadar};
use shm_types::{C32, CI16, RadarDetections};
use std::hint::black_box;
use std::time::Instant;

/// CPU time of this thread (ms): with the other core busy (shared machine) wall time includes
/// time the thread was preempted; this does not (memory contention still shows).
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

fn p(sorted: &[f64], q: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * q).round() as usize]
}

fn summary(name: &str, t: &mut [f64], cpu: &mut [f64]) -> f64 {
    t.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let p50 = p(t, 0.5);
    println!(
        "{name}: p50 {p50:.3} ms  p99 {:.3} ms  max {:.3} ms  | on-CPU p50 {:.3} ms  p99 {:.3} ms  ({} iters)",
        p(t, 0.99),
        t[t.len() - 1],
        p(cpu, 0.5),
        p(cpu, 0.99),
        t.len()
    );
    p50
}

/// Wall and on-CPU time of one call (ms).
fn timed(f: &mut impl FnMut()) -> (f64, f64) {
    let c = thread_cpu_ms();
    let s = Instant::now();
    f();
    (s.elapsed().as_secs_f64() * 1e3, thread_cpu_ms() - c)
}

fn timing(name: &str, iters: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..5 {
        f();
    }
    let (mut t, mut cpu): (Vec<f64>, Vec<f64>) = (0..iters).map(|_| timed(&mut f)).unzip();
    summary(name, &mut t, &mut cpu)
}

/// Times `f(false)` (A) and `f(true)` (B) alternately; prints both and `B / A` of the medians.
fn paired(names: (&str, &str), iters: usize, mut f: impl FnMut(bool)) -> (f64, f64) {
    for _ in 0..5 {
        f(false);
        f(true);
    }
    let (mut ta, mut tb) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
    let (mut ca, mut cb) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
    for _ in 0..iters {
        let (w, c) = timed(&mut || f(false));
        ta.push(w);
        ca.push(c);
        let (w, c) = timed(&mut || f(true));
        tb.push(w);
        cb.push(c);
    }
    let ma = summary(names.0, &mut ta, &mut ca);
    let mb = summary(names.1, &mut tb, &mut cb);
    println!(
        "  ratio {} / {} = {:.3}",
        names.1,
        names.0,
        mb / ma.max(1e-9)
    );
    (ma, mb)
}

fn bench(c: &mut Criterion) {
    // Synthetic cube: unit noise + 8 targets.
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
    let mut power = vec![0f32; 256 * 256];
    assert_eq!(heatmap::ra_power(&cube, 64, &mut power), None);
    let mut det = RadarDetector::new(DetectorConfig::default(), &h).unwrap();
    let mut out = Box::new(RadarDetections::EMPTY);
    det.detect(&h, &cube, &mut out).unwrap();
    println!(
        "synthetic CA: {} detections, stats {:?}",
        out.count,
        det.last_stats()
    );
    let mut os_cfg = DetectorConfig::default();
    os_cfg.cfar.kind = CfarKind::Os;
    let mut os = RadarDetector::new(os_cfg, &h).unwrap();
    os.detect_with_power(&h, &cube, &power, &mut out).unwrap();
    println!(
        "synthetic OS: {} detections, stats {:?}",
        out.count,
        os.last_stats()
    );

    println!("--- detection, synthetic cube (noise + 8 targets) ---");
    paired(
        (
            "detect_from_cube_ca_256x256x64",
            "detect_with_power_ca_256x256x64",
        ),
        200,
        |fused| {
            if fused {
                det.detect_with_power(&h, black_box(&cube), black_box(&power), &mut out)
            } else {
                det.detect(&h, black_box(&cube), &mut out)
            }
            .unwrap()
        },
    );
    timing(
        "ra_power_pass (what the pipeline no longer does)",
        200,
        || {
            black_box(heatmap::ra_power(black_box(&cube), 64, &mut power));
        },
    );
    let floats = heatmap::as_f32(&cube);
    timing("read_32MiB_sum_squares_floor", 200, || {
        black_box(heatmap::sum_squares(black_box(floats)));
    });
    timing("detect_with_power_os_256x256x64", 30, || {
        os.detect_with_power(&h, black_box(&cube), &power, &mut out)
            .unwrap();
    });

    // A simulated frame through the real FFT.
    println!("--- FFT + detection, simulated urban-intersection frame ---");
    let rcfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut sim = LiveRadar::new("urban-intersection", &rcfg, 1).unwrap();
    let mut adc = vec![CI16::default(); rcfg.adc_frame_len()];
    sim.frame(45, &mut adc);
    let mut fft = RadFft::new(&rcfg, FftOptions::default()).unwrap();
    let fh = fft.header_template();
    let mut sim_cube = vec![C32::default(); fft.output_len()];
    let mut sim_power = vec![0f32; fft.power_len()];
    fft.process_with_power_into(&adc, &mut sim_cube, &mut sim_power)
        .unwrap();
    let mut sdet = RadarDetector::new(DetectorConfig::default(), &fh).unwrap();
    let mut sout = Box::new(RadarDetections::EMPTY);
    sdet.detect_with_power(&fh, &sim_cube, &sim_power, &mut sout)
        .unwrap();
    println!(
        "urban-intersection frame 45: {} detections, stats {:?}",
        sout.count,
        sdet.last_stats()
    );
    paired(("fft_process", "fft_process_with_power"), 100, |fused| {
        if fused {
            fft.process_with_power_into(black_box(&adc), &mut sim_cube, &mut sim_power)
        } else {
            fft.process_into(black_box(&adc), &mut sim_cube)
        }
        .unwrap()
    });
    paired(
        (
            "frame_old: fft_process + detect_from_cube",
            "frame_new: fft_process_with_power + detect_with_power",
        ),
        100,
        |fused| {
            if fused {
                fft.process_with_power_into(black_box(&adc), &mut sim_cube, &mut sim_power)
                    .unwrap();
                sdet.detect_with_power(&fh, &sim_cube, &sim_power, &mut sout)
                    .unwrap();
            } else {
                fft.process_into(black_box(&adc), &mut sim_cube).unwrap();
                sdet.detect(&fh, &sim_cube, &mut sout).unwrap();
            }
        },
    );
    fft.process_with_power_into(&adc, &mut sim_cube, &mut sim_power)
        .unwrap();
    paired(
        ("sim_detect_from_cube", "sim_detect_with_power"),
        200,
        |fused| {
            if fused {
                sdet.detect_with_power(&fh, black_box(&sim_cube), &sim_power, &mut sout)
            } else {
                sdet.detect(&fh, black_box(&sim_cube), &mut sout)
            }
            .unwrap()
        },
    );

    // `[tdm] refine` (per-detection TDM azimuth compensation and velocity de-aliasing, the
    // default since session 16) against `refine = false` on the same frame: its cost is per
    // detection, so this frame's count is printed with it.
    let mut ncfg = DetectorConfig::default();
    ncfg.tdm.refine = false;
    let mut ndet = RadarDetector::new(ncfg, &fh).unwrap();
    let mut nout = Box::new(RadarDetections::EMPTY);
    let mut tdet = RadarDetector::new(DetectorConfig::default(), &fh).unwrap();
    let mut tout = Box::new(RadarDetections::EMPTY);
    tdet.detect_with_power(&fh, &sim_cube, &sim_power, &mut tout)
        .unwrap();
    println!(
        "urban-intersection frame 45 with [tdm] refine: {} detections",
        tout.count
    );
    paired(
        (
            "sim_detect_with_power_no_tdm",
            "sim_detect_with_power_tdm_refine",
        ),
        200,
        |refine| {
            if refine {
                tdet.detect_with_power(&fh, black_box(&sim_cube), &sim_power, &mut tout)
            } else {
                ndet.detect_with_power(&fh, black_box(&sim_cube), &sim_power, &mut nout)
            }
            .unwrap()
        },
    );

    let mut g = c.benchmark_group("radar_detect");
    g.sample_size(50);
    g.bench_function("detect_with_power_ca_256x256x64", |b| {
        b.iter(|| {
            det.detect_with_power(&h, black_box(&cube), black_box(&power), &mut out)
                .unwrap()
        })
    });
    g.bench_function("detect_from_cube_ca_256x256x64", |b| {
        b.iter(|| det.detect(&h, black_box(&cube), &mut out).unwrap())
    });
    g.bench_function("ra_power_pass", |b| {
        b.iter(|| black_box(heatmap::ra_power(black_box(&cube), 64, &mut power)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
