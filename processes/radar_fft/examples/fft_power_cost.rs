//! Added cost of the fused RA power map: `process` and `process_with_power` alternately on the
//! default profile, medians of wall and on-CPU time (from `/proc/thread-self/schedstat`, so
//! preemption on a shared core does not count).
//!
//! `taskset -c 1 cargo run --release -p rcmot-radar-fft --example fft_power_cost`

use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft};
use shm_types::C32;

fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = RadarConfig::parse(
        include_str!("../../../configs/radar/awr1843_rad256.cfg"),
        "awr1843_rad256.cfg",
    )?;
    let adc = rcmot_radar_fft::test_frame(cfg.adc_frame_len());
    let mut fft = RadFft::new(&cfg, FftOptions::default())?;
    let mut cube = vec![C32::default(); fft.output_len()];
    let mut power = vec![0f32; fft.power_len()];
    let iters: usize = std::env::var("ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let (mut w0, mut w1, mut c0, mut c1) = (vec![], vec![], vec![], vec![]);
    for i in 0..iters + 5 {
        let (t, c) = (std::time::Instant::now(), cpu_ns());
        fft.process_into(&adc, &mut cube)?;
        let (a, ac) = (t.elapsed().as_secs_f64() * 1e3, (cpu_ns() - c) as f64 / 1e6);
        let (t, c) = (std::time::Instant::now(), cpu_ns());
        fft.process_with_power_into(&adc, &mut cube, &mut power)?;
        let (b, bc) = (t.elapsed().as_secs_f64() * 1e3, (cpu_ns() - c) as f64 / 1e6);
        if i >= 5 {
            w0.push(a);
            c0.push(ac);
            w1.push(b);
            c1.push(bc);
        }
    }
    let (m0, m1, mc0, mc1) = (
        median(&mut w0),
        median(&mut w1),
        median(&mut c0),
        median(&mut c1),
    );
    println!(
        "process: {m0:.3} ms wall, {mc0:.3} ms on-CPU; process_with_power: {m1:.3} ms wall, \
         {mc1:.3} ms on-CPU; added {:.3} ms wall ({:+.1} %), {:.3} ms on-CPU ({:+.1} %) [{iters} pairs]",
        m1 - m0,
        100.0 * (m1 / m0 - 1.0),
        mc1 - mc0,
        100.0 * (mc1 / mc0 - 1.0)
    );
    Ok(())
}
