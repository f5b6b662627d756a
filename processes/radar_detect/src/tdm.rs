//! TDM-MIMO Doppler–angle work per detection (`[tdm]`): the azimuth of a moving target without
//! the coupling, and its velocity beyond ±v_max.
//!
//! With TDM-MIMO the chirps of TX slot `s` leave `s` slots after those of slot 0, so a target of
//! radial velocity `v` adds the phase `2π·(v / V)·(s / S)` to the antennas of that slot (`V` the
//! velocity period `D·Δv` = 2·v_max, `S` the slots per loop). DESIGN.md's RAD cube does not undo
//! it: for the default profile the two halves of the 8-element array then disagree by
//! `(2π/3)·v/v_max`, and a fast target's azimuth peak shifts and splits into two. The Doppler
//! bin also cannot tell `v` from `v ± V`, yet the phase between the halves can: it differs by
//! `2π·k·s/S` for alias `k`, so only the true alias gives one clean peak. The separation is
//! modest: for the default array (two halves of 4 elements, 120° apart under a wrong alias) the
//! wrong hypothesis' best peak still reaches ≈ 1/1.43 of the true one's power, so `margin` must
//! stay well below 1.43 (at 1.5 the fast cars of urban-intersection seed 2 were no longer
//! de-aliased at all).
//!
//! [`TdmRefiner::refine`] recovers the antenna samples of a detection's (range bin, Doppler bin)
//! from the zero-padded azimuth spectrum (its inverse DFT: `x_a = (1/A)·Σ_m RAD[m]·e^(+j2πa(m−A/2)/A)`),
//! undoes the slot phases for each alias `k ∈ [−max_alias, max_alias]` (on top of what the FFT
//! already compensated, `FLAG_DOPPLER_COMPENSATED`), and keeps the alias whose azimuth spectrum
//! peaks highest (a non-zero alias must beat alias 0 by `margin`, and is tried only when the
//! bin's velocity is at least `min_alias_speed_mps`: static clutter). The detection then takes that
//! spectrum's interpolated peak as its azimuth and `v + k·V` as its velocity. The slot layout
//! comes from the cube (`RadCubeHeader::tdm_layout`, written by `radar_fft`); without one
//! nothing is refined. No allocation per call.

use serde::{Deserialize, Serialize};
use shm_types::{C32, RadCubeHeader, TdmLayout};
use std::f64::consts::PI;

/// `[tdm]` settings of the detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TdmConfig {
    /// Refine each detection's azimuth and velocity (on, the default since session 16; off: the
    /// heatmap peak and the Doppler bin, as DESIGN.md defines them; measured in
    /// docs/tracking.md).
    pub refine: bool,
    /// Aliases tried on each side (1: velocities up to 3·v_max; 0: azimuth compensation only).
    pub max_alias: u32,
    /// A non-zero alias is taken only when its azimuth peak power exceeds alias 0's by this
    /// factor (≥ 1).
    pub margin: f32,
    /// Non-zero aliases are tried only for detections whose Doppler-bin velocity is at least
    /// this fast (m/s). Static clutter fills its zero-Doppler cells at many azimuths at once,
    /// and for such a cell any hypothesis may peak highest: on urban-intersection seed 2
    /// (tuning), 2829 of 12 300 detections with no object within 3 m and |v| < 1 m/s took a
    /// non-zero alias at 0, none at 1 m/s. The price: a target whose true speed is within this
    /// of a multiple of 2·v_max (15.4 m/s, 55 km/h radial, for the default profile) is not
    /// de-aliased.
    pub min_alias_speed_mps: f32,
}

impl Default for TdmConfig {
    fn default() -> Self {
        Self {
            refine: true,
            max_alias: 1,
            margin: 1.0,
            min_alias_speed_mps: 1.0,
        }
    }
}

/// Largest `tdm.max_alias` accepted.
pub const MAX_ALIAS: u32 = 4;

/// A detection's azimuth and velocity after [`TdmRefiner::refine`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    /// Azimuth bin (fractional) of the compensated spectrum's peak.
    pub azimuth_bin: f32,
    /// Radial velocity, m/s (the Doppler bin's plus `alias` velocity periods).
    pub velocity_mps: f32,
    /// The alias taken.
    pub alias: i32,
}

/// Per-detection TDM refinement for one cube shape (tables built once).
#[derive(Debug, Clone)]
pub struct TdmRefiner {
    layout: TdmLayout,
    azimuth_bins: usize,
    /// `e^(−j2π·a·(m − A/2)/A)` as `[m][a]` (re, im), the azimuth FFT's kernel.
    kernel: Vec<(f32, f32)>,
    max_alias: i32,
    margin: f32,
    min_alias_speed: f32,
}

impl TdmRefiner {
    /// A refiner for cubes shaped like `h`, `None` when `cfg.refine` is off or the cube carries
    /// no TDM layout (or one with more antennas than azimuth bins).
    pub fn new(h: &RadCubeHeader, cfg: &TdmConfig) -> Option<Self> {
        let layout = h.tdm_layout()?;
        let a_bins = h.azimuth_bins as usize;
        if !cfg.refine || a_bins < layout.antennas || h.doppler_bins == 0 {
            return None;
        }
        let n = layout.antennas;
        let half = (a_bins / 2) as f64;
        let kernel = (0..a_bins)
            .flat_map(|m| {
                (0..n).map(move |a| {
                    let ph = -2.0 * PI * a as f64 * (m as f64 - half) / a_bins as f64;
                    (ph.cos() as f32, ph.sin() as f32)
                })
            })
            .collect();
        Some(Self {
            layout,
            azimuth_bins: a_bins,
            kernel,
            max_alias: cfg.max_alias.min(MAX_ALIAS) as i32,
            margin: cfg.margin.max(1.0),
            min_alias_speed: cfg.min_alias_speed_mps.max(0.0),
        })
    }

    /// Refines the detection at range bin `r`, Doppler bin `d0` (velocity `v0`, interpolated)
    /// of `cube` (shape `h`, the one this refiner was built for). `None` when the samples are
    /// all zero or not finite.
    pub fn refine(
        &self,
        h: &RadCubeHeader,
        cube: &[C32],
        r: usize,
        d0: usize,
        v0: f32,
    ) -> Option<Refined> {
        let (a_bins, n) = (self.azimuth_bins, self.layout.antennas);
        // Antenna samples: the inverse of the zero-padded azimuth DFT (the 1/A scale is common
        // to every hypothesis and dropped).
        let mut x = [(0f32, 0f32); 8];
        for m in 0..a_bins {
            let v = *cube.get(h.index(r, m, d0))?;
            let w = &self.kernel[m * n..(m + 1) * n];
            for (xa, &(c, s)) in x.iter_mut().zip(w) {
                // v · conj(kernel)
                xa.0 += v.re * c + v.im * s;
                xa.1 += v.im * c - v.re * s;
            }
        }
        if !x[..n].iter().all(|v| v.0.is_finite() && v.1.is_finite())
            || x[..n].iter().all(|v| v.0 == 0.0 && v.1 == 0.0)
        {
            return None;
        }
        let period = h.velocity_period_mps() as f64;
        // What the FFT already turned back: the phase of the bin's own velocity.
        let done = if h.flags & RadCubeHeader::FLAG_DOPPLER_COMPENSATED != 0 {
            h.velocity_mps(d0 as f32) as f64
        } else {
            0.0
        };
        let max_alias = if v0.abs() < self.min_alias_speed {
            0
        } else {
            self.max_alias
        };
        // (alias, peak bin, peak power) of the best hypothesis and of alias 0.
        let mut best = (0i32, 0usize, -1f32);
        let mut zero = (0usize, 0f32);
        for k in -max_alias..=max_alias {
            let y = self.turned_back(&x, v0 as f64 + k as f64 * period, done, period);
            let (m, p) = self.peak(&y[..n]);
            if k == 0 {
                zero = (m, p);
            }
            if p > best.2 {
                best = (k, m, p);
            }
        }
        let (mut k, mut m, p) = best;
        if k != 0 && p < self.margin * zero.1 {
            (k, m) = (0, zero.0);
        }
        // Parabolic interpolation on ln P over ±A/64 bins (the main lobe is ~A/8 wide), on the
        // chosen hypothesis' spectrum.
        let v = v0 as f64 + k as f64 * period;
        let y = self.turned_back(&x, v, done, period);
        let off = (a_bins / 64).max(1);
        let q = |i: usize| self.power_at(&y[..n], i % a_bins).max(1e-30).ln();
        let frac = super::parabolic(q(m + a_bins - off), q(m), q(m + off));
        Some(Refined {
            azimuth_bin: m as f32 + off as f32 * frac,
            velocity_mps: v as f32,
            alias: k,
        })
    }

    /// The antenna samples `x` with the slot phases of velocity `v` turned back (less the
    /// velocity `done` the FFT already compensated).
    fn turned_back(&self, x: &[(f32, f32); 8], v: f64, done: f64, period: f64) -> [(f32, f32); 8] {
        let per = self.layout.slots_per_loop as f64;
        let mut y = [(0f32, 0f32); 8];
        for a in 0..self.layout.antennas {
            let ph = -2.0 * PI * ((v - done) / period) * (self.layout.slots[a] as f64 / per);
            let (c, s) = (ph.cos() as f32, ph.sin() as f32);
            y[a] = (x[a].0 * c - x[a].1 * s, x[a].0 * s + x[a].1 * c);
        }
        y
    }

    /// `|Σ_a y_a·kernel[m][a]|²`: the azimuth spectrum of the samples `y` at bin `m`.
    fn power_at(&self, y: &[(f32, f32)], m: usize) -> f32 {
        let n = y.len();
        let w = &self.kernel[m * n..(m + 1) * n];
        let (mut re, mut im) = (0f32, 0f32);
        for (&(yr, yi), &(c, s)) in y.iter().zip(w) {
            re += yr * c - yi * s;
            im += yr * s + yi * c;
        }
        re * re + im * im
    }

    /// The peak (bin, power) of the azimuth spectrum of `y`.
    fn peak(&self, y: &[(f32, f32)]) -> (usize, f32) {
        (0..self.azimuth_bins)
            .map(|m| (m, self.power_at(y, m)))
            .fold((0, -1.0), |b, c| if c.1 > b.1 { c } else { b })
    }
}
