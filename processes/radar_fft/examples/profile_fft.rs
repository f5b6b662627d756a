//! Per-stage timing of the RAD FFT for the default profile (no criterion; quick profiling).
//!
//! `taskset -c 1 cargo run --release -p rcmot-radar-fft --example profile_fft`

use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::C32;
use std::mem::MaybeUninit;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = RadarConfig::parse(
        include_str!("../../../configs/radar/awr1843_rad256.cfg"),
        "awr1843_rad256.cfg",
    )?;
    let adc = rcmot_radar_fft::test_frame(cfg.adc_frame_len());
    let mut floor = vec![0u8; 32 << 20];
    let t = std::time::Instant::now();
    for _ in 0..50 {
        std::hint::black_box(&mut floor).fill(std::hint::black_box(3));
    }
    println!(
        "memset 32 MiB: {:.3} ms (mean)",
        t.elapsed().as_secs_f64() * 1e3 / 50.0
    );
    for kernel in 0..3 {
        let mut fft = RadFft::new(&cfg, FftOptions::default())?;
        match kernel {
            1 => fft.use_avx2_kernel(),
            2 => fft.use_portable_kernel(),
            _ => {}
        }
        let mut out: Vec<MaybeUninit<C32>> = Vec::with_capacity(fft.output_len());
        out.resize_with(fft.output_len(), MaybeUninit::uninit);
        let mut totals = Vec::new();
        let mut st = [0u64; 3];
        let n = 100;
        for i in 0..n + 5 {
            let t = fft.process_profiled(&adc, &mut out)?;
            if i >= 5 {
                for (a, b) in st.iter_mut().zip(t) {
                    *a += b;
                }
                totals.push(t.iter().sum::<u64>() as f64 / 1e6);
            }
        }
        totals.sort_by(f64::total_cmp);
        println!(
            "{:8}: p50 {:.3} ms p99 {:.3} ms | range {:.3} doppler {:.3} azimuth {:.3} ms (mean)",
            fft.kernel_name(),
            totals[n / 2],
            totals[n * 99 / 100],
            st[0] as f64 / n as f64 / 1e6,
            st[1] as f64 / n as f64 / 1e6,
            st[2] as f64 / n as f64 / 1e6
        );
    }
    Ok(())
}
