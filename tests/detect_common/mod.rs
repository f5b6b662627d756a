//! Synthetic RAD cubes for the detection tests: i.i.d. complex Gaussian noise plus separable
//! point-target responses with the DESIGN.md conventions (Hann range window, 8-element azimuth
//! array zero-padded to A, Hann Doppler window).

#![allow(dead_code)]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use shm_types::{C32, RadCubeHeader};

pub fn header(r: u32, a: u32, d: u32) -> RadCubeHeader {
    RadCubeHeader {
        range_bins: r,
        azimuth_bins: a,
        doppler_bins: d,
        range_resolution_m: 0.195,
        velocity_resolution_mps: 0.24,
        wavelength_m: 0.0039,
        ..Default::default()
    }
}

/// Unit-power complex Gaussian noise (E|x|² = 1 per RAD cell).
pub fn noise_cube(h: &RadCubeHeader, seed: u64) -> Vec<C32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0f32, std::f32::consts::FRAC_1_SQRT_2).unwrap();
    (0..h.len())
        .map(|_| C32::new(n.sample(&mut rng), n.sample(&mut rng)))
        .collect()
}

fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos())
        .collect()
}

/// DFT response at every bin of a tone at fractional bin `f0`, window `w` (len `m`) zero-padded
/// to `bins`, optionally fft-shifted (bin bins/2 = 0).
fn response(w: &[f64], bins: usize, f0: f64, shifted: bool) -> Vec<(f64, f64)> {
    (0..bins)
        .map(|k| {
            let kk = if shifted {
                k as f64 - bins as f64 / 2.0
            } else {
                k as f64
            };
            let (mut re, mut im) = (0.0, 0.0);
            for (n, &wn) in w.iter().enumerate() {
                let ph = -2.0 * std::f64::consts::PI * n as f64 * (kk - f0) / bins as f64;
                re += wn * ph.cos();
                im += wn * ph.sin();
            }
            (re, im)
        })
        .collect()
}

/// A point target at fractional (range bin, azimuth bin, Doppler bin) with peak RAD magnitude
/// ≈ `amp` (responses normalised to 1 at the peak), added coherently.
pub fn add_target(h: &RadCubeHeader, cube: &mut [C32], r0: f64, a0: f64, d0: f64, amp: f64) {
    let (rb, ab, db) = (
        h.range_bins as usize,
        h.azimuth_bins as usize,
        h.doppler_bins as usize,
    );
    // The range FFT has N = R samples, no padding.
    let rr = response(&hann(rb), rb, r0, false);
    let ra = response(&[1.0; 8], ab, a0 - ab as f64 / 2.0, true);
    let rd = response(&hann(db), db, d0 - db as f64 / 2.0, true);
    let norm = |v: &[(f64, f64)]| {
        v.iter()
            .map(|c| (c.0 * c.0 + c.1 * c.1).sqrt())
            .fold(0.0, f64::max)
    };
    let nr = norm(&rr);
    let s = amp / (nr * norm(&ra) * norm(&rd));
    for (r, &(xr, yr)) in rr.iter().enumerate() {
        let mr = (xr * xr + yr * yr).sqrt();
        if mr < 1e-3 * nr {
            continue;
        }
        for (a, &(xa, ya)) in ra.iter().enumerate() {
            let (pr, pi) = (xr * xa - yr * ya, xr * ya + yr * xa);
            for (d, &(xd, yd)) in rd.iter().enumerate() {
                let (qr, qi) = (pr * xd - pi * yd, pr * yd + pi * xd);
                let c = &mut cube[h.index(r, a, d)];
                c.re += (qr * s) as f32;
                c.im += (qi * s) as f32;
            }
        }
    }
}
