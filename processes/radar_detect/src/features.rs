//! The 128-f32 radar feature vector of a detection, from its RAD crop.
//!
//! The crop is every Doppler bin of the RA cells inside the detection box (clamped to at most
//! `crop_range_cells × crop_azimuth_cells` around the peak). Layout (all blocks roughly in [0, 1]
//! or [−1, 1], independent of absolute power so the same object gives similar vectors at
//! different ranges):
//!
//! | index | content |
//! | --- | --- |
//! | 0..32 | Doppler power profile of the crop, `Σ_{cells} |RAD[r,a,d]|²`, D bins averaged into 32 groups, `1 + (dB − max dB)/40` clamped to [0, 1] |
//! | 32..48 | range profile: power summed over the box's azimuth bins and all Doppler bins, range bins `r*−8 .. r*+7` around the peak, same dB scaling (outside the map: 0) |
//! | 48..64 | azimuth profile: power summed over the box's range bins and all Doppler bins at azimuth bins `a*−16, a*−14, …, a*+14` (wrapping), same dB scaling |
//! | 64..80 | mean `|Re RAD|` over the crop per Doppler group (16 groups) |
//! | 80..96 | mean `|Im RAD|` over the crop per Doppler group (16 groups); 64..96 divided by their common maximum |
//! | 96 | range / max range |
//! | 97 | sin θ |
//! | 98 | radial velocity / max velocity |
//! | 99 | Doppler spread / max velocity |
//! | 100 | range extent / 10 m |
//! | 101 | cross-range extent / 10 m |
//! | 102 | ln(1 + cells) / 10 |
//! | 103 | SNR dB / 50 |
//! | 104 | peak power dB / 100 |
//! | 105..113 | `sin(kπ·r/r_max), cos(kπ·r/r_max)`, k = 1..4 (interleaved) |
//! | 113..121 | `sin(kπ·sinθ), cos(kπ·sinθ)`, k = 1..4 (interleaved) |
//! | 121..128 | reserved, 0 |

use shm_types::{C32, FEATURE_DIM, RadCubeHeader};

/// Scalar measurements that enter the feature vector.
#[derive(Debug, Clone, Copy, Default)]
pub struct FeatureScalars {
    /// Range in metres.
    pub range_m: f32,
    /// sin θ.
    pub sin_azimuth: f32,
    /// Radial velocity.
    pub velocity_mps: f32,
    /// Doppler spread.
    pub doppler_spread_mps: f32,
    /// Extents.
    pub extent_range_m: f32,
    /// Cross-range extent.
    pub extent_cross_m: f32,
    /// Cell count.
    pub num_cells: u32,
    /// SNR.
    pub snr_db: f32,
    /// Peak power.
    pub peak_power_db: f32,
}

/// Crop box in bins (inclusive), with the peak.
#[derive(Debug, Clone, Copy)]
pub struct CropBox {
    /// Range bins.
    pub r_lo: usize,
    /// Range bins.
    pub r_hi: usize,
    /// Azimuth bins (may wrap: `a_lo > a_hi` is not used; boxes never wrap).
    pub a_lo: usize,
    /// Azimuth bins.
    pub a_hi: usize,
    /// Peak cell.
    pub peak: (usize, usize),
}

const DB_SPAN: f32 = 40.0;

fn db_profile(v: &mut [f32]) {
    let mut max = f32::MIN;
    for x in v.iter_mut() {
        *x = if *x > 0.0 {
            10.0 * x.log10()
        } else {
            f32::NEG_INFINITY
        };
        max = max.max(*x);
    }
    for x in v.iter_mut() {
        *x = if x.is_finite() && max.is_finite() {
            (1.0 + (*x - max) / DB_SPAN).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
}

/// Per-Doppler-bin accumulators of [`compute`], sized once for `D` bins (no per-frame allocation).
#[derive(Debug, Clone, Default)]
pub struct FeatureScratch {
    pow: Vec<f32>,
    re: Vec<f32>,
    im: Vec<f32>,
}

impl FeatureScratch {
    /// Accumulators for `doppler_bins` bins.
    pub fn new(doppler_bins: usize) -> Self {
        Self {
            pow: vec![0.0; doppler_bins],
            re: vec![0.0; doppler_bins],
            im: vec![0.0; doppler_bins],
        }
    }
}

/// Adds `|v|²`, `|Re v|`, `|Im v|` of one cell's Doppler spectrum to the accumulators (one pass
/// over contiguous memory, vectorised; AVX2 when available).
#[inline]
fn accumulate(cell: &[C32], pow: &mut [f32], re: &mut [f32], im: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if crate::heatmap::has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked by `has_avx2`).
        return unsafe { accumulate_avx2(cell, pow, re, im) };
    }
    accumulate_generic(cell, pow, re, im)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn accumulate_avx2(cell: &[C32], pow: &mut [f32], re: &mut [f32], im: &mut [f32]) {
    accumulate_generic(cell, pow, re, im)
}

#[inline(always)]
fn accumulate_generic(cell: &[C32], pow: &mut [f32], re: &mut [f32], im: &mut [f32]) {
    let n = cell.len().min(pow.len()).min(re.len()).min(im.len());
    let (cell, pow, re, im) = (&cell[..n], &mut pow[..n], &mut re[..n], &mut im[..n]);
    for d in 0..n {
        let v = cell[d];
        pow[d] += v.re * v.re + v.im * v.im;
        re[d] += v.re.abs();
        im[d] += v.im.abs();
    }
}

/// Fills `f` with the feature vector (layout in the module docs). Reads only the crop.
#[allow(clippy::too_many_arguments)]
pub fn compute(
    h: &RadCubeHeader,
    cube: &[C32],
    power: &[f32],
    b: CropBox,
    s: &FeatureScalars,
    max_range_m: f32,
    max_velocity_mps: f32,
    scratch: &mut FeatureScratch,
    f: &mut [f32; FEATURE_DIM],
) {
    let (rows, cols, dbins) = (
        h.range_bins as usize,
        h.azimuth_bins as usize,
        h.doppler_bins as usize,
    );
    f.fill(0.0);
    let (pr, pa) = b.peak;
    let mut re_acc = [0f32; 16];
    let mut im_acc = [0f32; 16];
    let mut cnt16 = [0u32; 16];
    {
        let (dop, _) = f.split_at_mut(32);
        let mut cnt32 = [0u32; 32];
        // Sum the crop per Doppler bin first (contiguous, vectorised), then into the groups.
        if scratch.pow.len() != dbins || scratch.re.len() != dbins || scratch.im.len() != dbins {
            *scratch = FeatureScratch::new(dbins); // only when built for another shape
        }
        let FeatureScratch { pow, re, im } = scratch;
        pow.fill(0.0);
        re.fill(0.0);
        im.fill(0.0);
        let mut cells = 0u32;
        for r in b.r_lo..=b.r_hi.min(rows.saturating_sub(1)) {
            let (a_lo, a_hi) = (b.a_lo, b.a_hi.min(cols.saturating_sub(1)));
            if a_lo > a_hi {
                continue;
            }
            let base = h.index(r, a_lo, 0);
            let Some(run) = cube.get(base..base + (a_hi - a_lo + 1) * dbins) else {
                continue;
            };
            for cell in run.chunks_exact(dbins) {
                accumulate(cell, pow, re, im);
                cells += 1;
            }
        }
        for d in 0..dbins {
            let g32 = d * 32 / dbins;
            let g16 = d * 16 / dbins;
            dop[g32] += pow[d];
            cnt32[g32] += cells;
            re_acc[g16] += re[d];
            im_acc[g16] += im[d];
            cnt16[g16] += cells;
        }
        for (x, &c) in dop.iter_mut().zip(&cnt32) {
            if c > 0 {
                *x /= c as f32;
            }
        }
        if dbins < 32 {
            // Fill empty groups from the nearest populated one.
            for g in 0..32 {
                if cnt32[g] == 0 {
                    let src = (g * dbins / 32) * 32 / dbins;
                    dop[g] = dop[src.min(31)];
                }
            }
        }
        db_profile(dop);
    }
    // Range profile.
    {
        let prof = &mut f[32..48];
        for (i, x) in prof.iter_mut().enumerate() {
            let r = pr as isize - 8 + i as isize;
            if r < 0 || r as usize >= rows {
                continue;
            }
            let r = r as usize;
            for a in b.a_lo..=b.a_hi.min(cols.saturating_sub(1)) {
                *x += power.get(r * cols + a).copied().unwrap_or(0.0);
            }
        }
        db_profile(prof);
    }
    // Azimuth profile.
    {
        let prof = &mut f[48..64];
        for (i, x) in prof.iter_mut().enumerate() {
            let a = (pa as isize - 16 + 2 * i as isize).rem_euclid(cols.max(1) as isize) as usize;
            for r in b.r_lo..=b.r_hi.min(rows.saturating_sub(1)) {
                *x += power.get(r * cols + a).copied().unwrap_or(0.0);
            }
        }
        db_profile(prof);
    }
    // Re/Im magnitude profiles.
    {
        let mut max = 0f32;
        for g in 0..16 {
            let c = cnt16[g].max(1) as f32;
            f[64 + g] = re_acc[g] / c;
            f[80 + g] = im_acc[g] / c;
            max = max.max(f[64 + g]).max(f[80 + g]);
        }
        if max > 0.0 {
            for x in &mut f[64..96] {
                *x /= max;
            }
        }
    }
    let rn = if max_range_m > 0.0 {
        s.range_m / max_range_m
    } else {
        0.0
    };
    let vmax = max_velocity_mps.max(1e-6);
    f[96] = rn;
    f[97] = s.sin_azimuth;
    f[98] = s.velocity_mps / vmax;
    f[99] = s.doppler_spread_mps / vmax;
    f[100] = s.extent_range_m / 10.0;
    f[101] = s.extent_cross_m / 10.0;
    f[102] = (1.0 + s.num_cells as f32).ln() / 10.0;
    f[103] = s.snr_db / 50.0;
    f[104] = s.peak_power_db / 100.0;
    for k in 1..=4 {
        let kf = k as f32 * std::f32::consts::PI;
        f[105 + 2 * (k - 1)] = (kf * rn).sin();
        f[106 + 2 * (k - 1)] = (kf * rn).cos();
        f[113 + 2 * (k - 1)] = (kf * s.sin_azimuth).sin();
        f[114 + 2 * (k - 1)] = (kf * s.sin_azimuth).cos();
    }
    for x in f.iter_mut() {
        if !x.is_finite() {
            *x = 0.0;
        }
    }
}
