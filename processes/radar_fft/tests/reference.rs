//! RAD FFT against a direct DFT of DESIGN.md's definition (small dims), and synthetic tones at
//! known (range, velocity, angle) in the default profile landing in the expected bins.

use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft, Window};
use shm_types::{C32, CI16};
use std::f64::consts::PI;

const DEFAULT_CFG: &str = include_str!("../../../configs/radar/awr1843_rad256.cfg");

/// 16 samples, 8 loops, TX0 → TX2 → TX1, 4 RX (8 azimuth antennas).
fn tiny_cfg(samples: usize, loops: usize, tx_mask: u32, chirps: &[(u32, u32)]) -> RadarConfig {
    let mut text = format!(
        "channelCfg 15 {tx_mask} 0\nadcCfg 2 1\nadcbufCfg -1 0 1 1 1\n\
         profileCfg 0 77 7 6 35 0 0 30 1 {samples} 10000 0 0 30\n"
    );
    for (i, (idx, tx)) in chirps.iter().enumerate() {
        text += &format!("chirpCfg {idx} {idx} 0 0 0 0 0 {tx}\n");
        let _ = i;
    }
    text += &format!("frameCfg 0 {} {loops} 0 33.333 1 0\n", chirps.len() - 1);
    RadarConfig::parse(&text, "tiny.cfg").unwrap()
}

fn pseudo_random_adc(cfg: &RadarConfig, seed: u64) -> Vec<CI16> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) as i64 % 4001 - 2000) as i16
    };
    (0..cfg.adc_frame_len())
        .map(|_| CI16 {
            re: next(),
            im: next(),
        })
        .collect()
}

/// The definition, literally, in f64.
fn reference(cfg: &RadarConfig, opts: &FftOptions, adc: &[CI16]) -> Vec<(f64, f64)> {
    let (n, l, a_bins) = (cfg.num_samples, cfg.num_loops, opts.azimuth_bins);
    let m = cfg.num_azimuth_antennas();
    let t = cfg.num_tx_slots();
    let hann = |len: usize, w: Window| -> Vec<f64> {
        (0..len)
            .map(|i| match w {
                Window::None => 1.0,
                Window::Hann if len == 1 => 1.0,
                Window::Hann => 0.5 - 0.5 * (2.0 * PI * i as f64 / (len - 1) as f64).cos(),
            })
            .collect()
    };
    let wn = hann(n, opts.range_window);
    let wl = hann(l, opts.doppler_window);
    // X1[c][a][k]
    let mut x1 = vec![(0.0, 0.0); l * m * n];
    for c in 0..l {
        for (ai, v) in cfg.virtual_azimuth.iter().enumerate() {
            let chirp = c * t + v.tx_slot;
            for k in 0..n {
                let (mut re, mut im) = (0.0, 0.0);
                for s in 0..n {
                    let x = adc[cfg.adc_index(chirp, v.rx_index, s)];
                    let ph = -2.0 * PI * (s * k) as f64 / n as f64;
                    let (xr, xi) = (x.re as f64 * wn[s], x.im as f64 * wn[s]);
                    re += xr * ph.cos() - xi * ph.sin();
                    im += xr * ph.sin() + xi * ph.cos();
                }
                x1[(c * m + ai) * n + k] = (re, im);
            }
        }
    }
    if opts.clutter_removal {
        for ai in 0..m {
            for k in 0..n {
                let (mut mr, mut mi) = (0.0, 0.0);
                for c in 0..l {
                    let v = x1[(c * m + ai) * n + k];
                    mr += v.0;
                    mi += v.1;
                }
                for c in 0..l {
                    let v = &mut x1[(c * m + ai) * n + k];
                    v.0 -= mr / l as f64;
                    v.1 -= mi / l as f64;
                }
            }
        }
    }
    // X2[d][a][k], fftshift over d: shifted d ↔ frequency d − L/2.
    let mut x2 = vec![(0.0, 0.0); l * m * n];
    for d in 0..l {
        let f = d as f64 - (l / 2) as f64;
        for ai in 0..m {
            for k in 0..n {
                let (mut re, mut im) = (0.0, 0.0);
                for c in 0..l {
                    let (xr, xi) = x1[(c * m + ai) * n + k];
                    let ph = -2.0 * PI * c as f64 * f / l as f64;
                    re += wl[c] * (xr * ph.cos() - xi * ph.sin());
                    im += wl[c] * (xr * ph.sin() + xi * ph.cos());
                }
                if opts.doppler_compensation {
                    // Antenna ai's chirps leave tx_slot slots into each loop of t slots.
                    let slot = cfg.virtual_azimuth[ai].tx_slot as f64;
                    let ph = -2.0 * PI * f / l as f64 * slot / t as f64;
                    (re, im) = (re * ph.cos() - im * ph.sin(), re * ph.sin() + im * ph.cos());
                }
                x2[(d * m + ai) * n + k] = (re, im);
            }
        }
    }
    // RAD[k][m][d], fftshift over m.
    let mut out = vec![(0.0, 0.0); n * a_bins * l];
    for k in 0..n {
        for mi in 0..a_bins {
            let f = mi as f64 - (a_bins / 2) as f64;
            for d in 0..l {
                let (mut re, mut im) = (0.0, 0.0);
                for ai in 0..m {
                    let (xr, xi) = x2[(d * m + ai) * n + k];
                    let ph = -2.0 * PI * ai as f64 * f / a_bins as f64;
                    re += xr * ph.cos() - xi * ph.sin();
                    im += xr * ph.sin() + xi * ph.cos();
                }
                out[(k * a_bins + mi) * l + d] = (re, im);
            }
        }
    }
    out
}

fn compare(cfg: &RadarConfig, opts: FftOptions, seed: u64) {
    let adc = pseudo_random_adc(cfg, seed);
    let mut fft = RadFft::new(cfg, opts).unwrap();
    let mut got = vec![C32::new(f32::NAN, f32::NAN); fft.output_len()];
    fft.process_into(&adc, &mut got).unwrap();
    let want = reference(cfg, &opts, &adc);
    let scale = want.iter().map(|v| v.0.hypot(v.1)).fold(0.0f64, f64::max);
    assert!(scale > 0.0);
    let mut worst = 0.0f64;
    for (g, w) in got.iter().zip(&want) {
        assert!(g.re.is_finite() && g.im.is_finite(), "unwritten element");
        let e = (g.re as f64 - w.0).hypot(g.im as f64 - w.1) / scale;
        worst = worst.max(e);
    }
    assert!(worst < 2e-6, "{opts:?}: worst relative error {worst:e}");
}

#[test]
fn matches_direct_dft_fast_path() {
    let cfg = tiny_cfg(16, 8, 7, &[(0, 1), (1, 4), (2, 2)]);
    assert_eq!(cfg.num_azimuth_antennas(), 8);
    for a in [8, 16, 32] {
        compare(
            &cfg,
            FftOptions {
                azimuth_bins: a,
                ..Default::default()
            },
            a as u64,
        );
    }
    compare(
        &cfg,
        FftOptions {
            azimuth_bins: 16,
            range_window: Window::None,
            doppler_window: Window::None,
            clutter_removal: true,
            doppler_compensation: false,
        },
        7,
    );
    compare(
        &cfg,
        FftOptions {
            azimuth_bins: 16,
            doppler_compensation: true,
            ..Default::default()
        },
        11,
    );
    compare(
        &cfg,
        FftOptions {
            azimuth_bins: 24,
            clutter_removal: true,
            ..Default::default()
        },
        9,
    );
}

#[test]
fn matches_direct_dft_generic_path() {
    // One TX: 4 azimuth antennas, odd Doppler and azimuth sizes, Doppler not a multiple of 8.
    let cfg = tiny_cfg(12, 6, 1, &[(0, 1)]);
    assert_eq!(cfg.num_azimuth_antennas(), 4);
    compare(
        &cfg,
        FftOptions {
            azimuth_bins: 12,
            ..Default::default()
        },
        3,
    );
    compare(
        &cfg,
        FftOptions {
            azimuth_bins: 7,
            ..Default::default()
        },
        4,
    );
    let cfg8 = tiny_cfg(16, 5, 5, &[(0, 1), (1, 4)]);
    compare(
        &cfg8,
        FftOptions {
            azimuth_bins: 12,
            ..Default::default()
        },
        5,
    );
    compare(
        &cfg8,
        FftOptions {
            azimuth_bins: 16,
            ..Default::default()
        },
        6,
    );
}

#[test]
fn portable_and_simd_kernels_agree() {
    let cfg = RadarConfig::parse(DEFAULT_CFG, "default").unwrap();
    let adc = pseudo_random_adc(&cfg, 11);
    let mut a = vec![C32::default(); 256 * 256 * 64];
    let mut b = a.clone();
    RadFft::new(&cfg, FftOptions::default())
        .unwrap()
        .process_into(&adc, &mut a)
        .unwrap();
    let mut p = RadFft::new(&cfg, FftOptions::default()).unwrap();
    p.use_portable_kernel();
    assert_eq!(p.kernel_name(), "portable");
    p.process_into(&adc, &mut b).unwrap();
    let scale = a.iter().map(|v| v.norm_sqr()).fold(0.0f32, f32::max).sqrt();
    for (x, y) in a.iter().zip(&b) {
        assert!(((x.re - y.re).hypot(x.im - y.im)) <= 1e-6 * scale);
    }
}

#[test]
fn wrong_lengths_are_errors() {
    let cfg = tiny_cfg(16, 8, 7, &[(0, 1), (1, 4), (2, 2)]);
    let mut fft = RadFft::new(
        &cfg,
        FftOptions {
            azimuth_bins: 16,
            ..Default::default()
        },
    )
    .unwrap();
    let adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut out = vec![C32::default(); fft.output_len()];
    assert!(fft.process_into(&adc[1..], &mut out).is_err());
    assert!(fft.process_into(&adc, &mut out[1..]).is_err());
    assert!(
        RadFft::new(
            &cfg,
            FftOptions {
                azimuth_bins: 4,
                ..Default::default()
            }
        )
        .is_err()
    );
}

/// The phase model the simulator must honour (docs/radar.md):
/// `adc[c·T + s, rx, n] = amp·exp(j[2π·(r/Δr)·n/N + 4π·v·t/λ + π·p·sinθ])`,
/// `t = (c·T + s)·T_slot`, `p` = virtual azimuth position in λ/2 units.
fn tone(cfg: &RadarConfig, r: f64, v: f64, sin_theta: f64, amp: f64, adc: &mut [CI16]) {
    let n_s = cfg.num_samples;
    let t = cfg.num_tx_slots();
    let x0 = cfg.virtual_azimuth[0].position.x;
    for c in 0..cfg.num_loops {
        for ant in &cfg.virtual_azimuth {
            let chirp = c * t + ant.tx_slot;
            let t_chirp = chirp as f64 * cfg.chirp_slot_s;
            let p = ant.position.x - x0;
            let ph0 = 4.0 * PI * v * t_chirp / cfg.wavelength_m + PI * p * sin_theta;
            for s in 0..n_s {
                let ph = 2.0 * PI * (r / cfg.range_resolution_m) * s as f64 / n_s as f64 + ph0;
                let i = cfg.adc_index(chirp, ant.rx_index, s);
                adc[i].re = adc[i].re.saturating_add((amp * ph.cos()).round() as i16);
                adc[i].im = adc[i].im.saturating_add((amp * ph.sin()).round() as i16);
            }
        }
    }
}

fn argmax(rad: &[C32]) -> usize {
    let mut best = (0, -1.0f32);
    for (i, v) in rad.iter().enumerate() {
        if v.norm_sqr() > best.1 {
            best = (i, v.norm_sqr());
        }
    }
    best.0
}

#[test]
fn tones_land_in_expected_bins_of_default_profile() {
    let cfg = RadarConfig::parse(DEFAULT_CFG, "default").unwrap();
    let mut fft = RadFft::new(&cfg, FftOptions::default()).unwrap();
    let h = fft.header_template();
    let (a_bins, l) = (h.azimuth_bins as usize, h.doppler_bins as usize);
    let mut rad = vec![C32::default(); fft.output_len()];
    // (range bin, Doppler bin, azimuth bin)
    for (k, d, m) in [
        (40usize, 32usize, 128usize),
        (100, 32, 192),
        (17, 32, 60),
        (200, 40, 160),
        (60, 20, 90),
    ] {
        let r = k as f64 * cfg.range_resolution_m;
        let v = (d as f64 - (l / 2) as f64) * cfg.velocity_resolution_mps;
        let sin_theta = 2.0 * (m as f64 - (a_bins / 2) as f64) / a_bins as f64;
        let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
        tone(&cfg, r, v, sin_theta, 3000.0, &mut adc);
        fft.process_into(&adc, &mut rad).unwrap();
        let i = argmax(&rad);
        let (pk, pm, pd) = (i / (a_bins * l), (i / l) % a_bins, i % l);
        assert_eq!((pk, pd), (k, d), "range/Doppler bin of tone {k},{d},{m}");
        // A moving target's TDM slot delay adds 4πv·T_slot/λ to the TX2 half of the array
        // (Doppler–angle coupling, not compensated by the definition): allow that shift.
        let slot_phase = 4.0 * PI * v.abs() * cfg.chirp_slot_s / cfg.wavelength_m;
        let tol = (a_bins as f64 * slot_phase / (8.0 * PI)).ceil() as usize + 1;
        let tol = if v == 0.0 { 0 } else { tol };
        assert!(
            pm.abs_diff(m) <= tol,
            "azimuth bin {pm} vs {m} (tol {tol}) of tone {k},{d},{m}"
        );
        // Bin meanings via the header helpers.
        assert!((h.range_m(pk as f32) as f64 - r).abs() < 1e-4);
        assert!((h.velocity_mps(pd as f32) as f64 - v).abs() < 1e-4);
        if m > a_bins / 2 {
            assert!(h.sin_azimuth(pm as f32) > 0.0, "x > 0 is above A/2");
        }
    }
}
