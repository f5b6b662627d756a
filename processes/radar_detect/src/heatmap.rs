//! The streaming RA-map pass: one read of the RAD cube.

use shm_types::C32;

/// Views a `C32` slice as interleaved `f32` (re, im, re, im, ...).
pub fn as_f32(cube: &[C32]) -> &[f32] {
    // SAFETY: `C32` is `#[repr(C)] { re: f32, im: f32 }` with size 8 and alignment 4 (pinned by
    // compile-time asserts in shm_types), so `len` C32 values are exactly `2·len` properly
    // aligned, initialised f32 values; the returned slice borrows `cube` immutably.
    unsafe { std::slice::from_raw_parts(cube.as_ptr().cast::<f32>(), cube.len() * 2) }
}

/// `Σ v²` over a slice of interleaved floats (8 accumulators so it vectorises).
#[inline(always)]
pub fn sum_squares(v: &[f32]) -> f32 {
    let mut acc = [0f32; 16];
    let chunks = v.chunks_exact(16);
    let rem = chunks.remainder();
    for c in chunks {
        for i in 0..16 {
            acc[i] += c[i] * c[i];
        }
    }
    let mut s = 0.0;
    for i in 0..8 {
        s += acc[i] + acc[i + 8];
    }
    for x in rem {
        s += x * x;
    }
    s
}

#[inline(always)]
fn ra_power_generic(floats: &[f32], stride: usize, power: &mut [f32]) -> Option<usize> {
    let mut bad = None;
    for (i, (p, cell)) in power
        .iter_mut()
        .zip(floats.chunks_exact(stride))
        .enumerate()
    {
        let s = sum_squares(cell);
        if !s.is_finite() && bad.is_none() {
            bad = Some(i);
        }
        *p = s;
    }
    bad
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn ra_power_avx2(floats: &[f32], stride: usize, power: &mut [f32]) -> Option<usize> {
    ra_power_generic(floats, stride, power)
}

/// Linear RA power `Σ_d |RAD[r,a,d]|²` of every cell into `power` (length R·A), one streaming
/// pass (AVX2 when the CPU has it). Returns the index of the first non-finite cell, if any.
pub fn ra_power(cube: &[C32], doppler_bins: usize, power: &mut [f32]) -> Option<usize> {
    let floats = as_f32(cube);
    let stride = 2 * doppler_bins;
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2`), the only requirement of
        // calling a `#[target_feature(enable = "avx2,fma")]` function.
        return unsafe { ra_power_avx2(floats, stride, power) };
    }
    ra_power_generic(floats, stride, power)
}

#[inline(always)]
fn sum_generic(v: &[f32]) -> f32 {
    let mut acc = [0f32; 16];
    let chunks = v.chunks_exact(16);
    let rem = chunks.remainder();
    for c in chunks {
        for i in 0..16 {
            acc[i] += c[i];
        }
    }
    acc.iter().sum::<f32>() + rem.iter().sum::<f32>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn sum_avx2(v: &[f32]) -> f32 {
    sum_generic(v)
}

/// `Σ v` (16 lanes so it vectorises; AVX2 when available); non-finite when any value is.
pub fn sum(v: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2`).
        return unsafe { sum_avx2(v) };
    }
    sum_generic(v)
}

/// True when the CPU has AVX2 and FMA (cached by std's feature detection).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Fast `10·log10(x)` for `x ≥ 1` (normal positive floats), |error| < 1e-4 dB.
#[inline(always)]
pub fn fast_db(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    // log2(m) = 2/ln2 · atanh(s)
    let log2m =
        2.885_39 * s * (1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 / 9.0))));
    3.010_3 * (e as f32 + log2m)
}

#[inline(always)]
fn to_db_generic(power: &[f32], db: &mut [f32]) {
    for (d, &p) in db.iter_mut().zip(power) {
        *d = fast_db(p.max(0.0) + 1.0);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn to_db_avx2(power: &[f32], db: &mut [f32]) {
    to_db_generic(power, db)
}

/// `10·log10(p + 1)` for every cell (AVX2 when available).
pub fn to_db(power: &[f32], db: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2`).
        return unsafe { to_db_avx2(power, db) };
    }
    to_db_generic(power, db)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_db_is_accurate() {
        let mut x = 1.0f32;
        while x < 1e12 {
            let exact = 10.0 * (x as f64).log10();
            assert!(
                (fast_db(x) as f64 - exact).abs() < 1e-4 * exact.max(1.0),
                "{x}"
            );
            x *= 1.37;
        }
        assert_eq!(fast_db(1.0), 0.0);
    }

    #[test]
    fn power_sums_doppler() {
        let cube = vec![C32::new(1.0, 2.0); 2 * 3 * 5];
        let mut p = vec![0.0; 6];
        assert_eq!(ra_power(&cube, 5, &mut p), None);
        assert!(p.iter().all(|&v| (v - 25.0).abs() < 1e-5));
        let mut bad = cube.clone();
        bad[17].im = f32::NAN;
        assert_eq!(ra_power(&bad, 5, &mut p), Some(3));
    }
}
