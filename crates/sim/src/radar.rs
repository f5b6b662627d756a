//! FMCW radar ADC synthesis: point scatterers → complex int16 baseband samples of every chirp.
//!
//! Signal of one scatterer at chirp `c` (loop ℓ, TX slot s), virtual antenna `e`, sample `n`:
//!
//! ```text
//! x[c, rx, n] = A · exp(j·(4π·R(τ_c)/λ + φ₀))          range/Doppler phase, τ_c = ℓ·T_loop + s·T_slot
//!                 · exp(j·π·(p_x·u_x + p_z·u_z))          array phase, p = TX + RX position (λ/2 units)
//!                 · exp(j·2π·f_b·(n − N/2)/f_s)           beat tone, f_b = S·2R/c + 2v_r/λ
//! A = A_ref · √σ · (10 m / R)² · (y/R)²                   radar equation (power ∝ σ/R⁴), two-way pattern
//! ```
//!
//! with `u_x = x/R` (= sinθ·cosφ) and `u_z = z/R` (= sinφ). These are the sign conventions of
//! DESIGN.md's forward FFTs: a positive beat frequency lands in range bin `R/Δr`, a receding
//! target (`v_r > 0`) has a positive phase progression over loops (Doppler bin above `L/2`) and a
//! target to the right (`x > 0`) lands in an azimuth bin above `A/2`. The TDM-MIMO time offset of
//! each TX slot is part of `τ_c`, so moving targets show the physical Doppler–angle coupling.
//! The beat frequency is held for the frame (range migration within the ~8 ms of chirps is below
//! a range bin at road speeds). Scatterers beyond the maximum range, or behind the radar, are
//! cut by the IF filter / antenna pattern.
//!
//! The per-sample work is a complex multiply–accumulate of precomputed fast-time tones (`f32`,
//! structure of arrays), so a frame with ~100 scatterers renders well above 30 frames/s on one core.

use rand::Rng;
use rand_distr::StandardNormal;
use rcmot_radar::RadarConfig;
use shm_types::CI16;

const C_MPS: f64 = rcmot_radar::config::SPEED_OF_LIGHT_MPS;
const TWO_PI: f64 = std::f64::consts::TAU;

/// Periodic limb motion of a scatterer: offset `dir · amp · (sin(ω·τ + φ) − sin φ)` at time τ
/// after the frame start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MicroMotion {
    /// Unit direction of the oscillation (radar frame).
    pub dir: [f64; 3],
    /// Amplitude (m); 0 = none.
    pub amp_m: f64,
    /// Angular frequency (rad/s).
    pub omega_rad_s: f64,
    /// Phase at the frame start (rad).
    pub phase_rad: f64,
}

/// One point scatterer, relative to the radar at the frame start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Scatterer {
    /// Position in the radar frame (x right, y forward, z up relative to the radar), m.
    pub pos_m: [f64; 3],
    /// Velocity in the radar frame, m/s.
    pub vel_mps: [f64; 3],
    /// Radar cross-section, m².
    pub rcs_m2: f64,
    /// Constant reflection phase, rad.
    pub phase_rad: f64,
    /// Extra amplitude factor (shadowing, scintillation); 1 = none.
    pub gain: f64,
    /// Limb motion.
    pub micro: MicroMotion,
}

impl Scatterer {
    /// A static point target at range `r_m`, azimuth `az_rad` (positive right), height 0.
    pub fn point(r_m: f64, az_rad: f64, radial_velocity_mps: f64, rcs_m2: f64) -> Self {
        let (s, c) = az_rad.sin_cos();
        Self {
            pos_m: [r_m * s, r_m * c, 0.0],
            vel_mps: [radial_velocity_mps * s, radial_velocity_mps * c, 0.0],
            rcs_m2,
            phase_rad: 0.0,
            gain: 1.0,
            micro: MicroMotion::default(),
        }
    }

    fn pos_at(&self, tau_s: f64) -> [f64; 3] {
        let mut p = [
            self.pos_m[0] + self.vel_mps[0] * tau_s,
            self.pos_m[1] + self.vel_mps[1] * tau_s,
            self.pos_m[2] + self.vel_mps[2] * tau_s,
        ];
        let m = &self.micro;
        if m.amp_m != 0.0 {
            let d = m.amp_m * ((m.omega_rad_s * tau_s + m.phase_rad).sin() - m.phase_rad.sin());
            for (pi, di) in p.iter_mut().zip(m.dir) {
                *pi += di * d;
            }
        }
        p
    }
}

/// Errors of [`RadarSynth::render`].
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The output slice does not hold one ADC frame.
    #[error("ADC output has {found} samples, the radar config needs {expected}")]
    OutputLength {
        /// `RadarConfig::adc_frame_len()`.
        expected: usize,
        /// Length given.
        found: usize,
    },
}

/// What one rendered frame contained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RenderStats {
    /// Scatterers that contributed (inside range and field of view).
    pub scatterers: usize,
    /// I or Q values clipped to the ADC range.
    pub saturated: usize,
}

/// Renders ADC frames for one radar configuration, reusing its buffers (no allocation once the
/// scatterer count has been seen).
#[derive(Debug)]
pub struct RadarSynth {
    n_samples: usize,
    n_rx: usize,
    n_slots: usize,
    n_chirps: usize,
    /// Virtual element positions `[x, z]` (λ/2 units), index `slot * n_rx + rx_index`.
    elements: Vec<[f64; 2]>,
    wavelength_m: f64,
    slope_hz_per_s: f64,
    sample_rate_sps: f64,
    loop_period_s: f64,
    chirp_slot_s: f64,
    max_range_m: f64,
    adc_max: f32,
    amplitude_ref: f64,
    noise_std: f32,
    wave_re: Vec<f32>,
    wave_im: Vec<f32>,
    chirp_phasor: Vec<[f32; 2]>,
    array_phasor: Vec<[f32; 2]>,
    tile_re: Vec<f32>,
    tile_im: Vec<f32>,
    coef_re: Vec<f32>,
    coef_im: Vec<f32>,
    noise_table: Vec<f32>,
    kernel: Kernel,
}

/// Which multiply–accumulate kernel renders the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Portable Rust, auto-vectorised for the build target.
    Portable,
    /// x86-64 AVX2 + FMA (selected at run time when the CPU has them).
    Avx2Fma,
}

/// Samples per register tile.
const TILE: usize = 16;

/// One tile of one ADC row: `Σ_j coef[j] · wave[j][tile]` (complex, split re/im). `wr`/`wi`
/// hold the tile of every scatterer contiguously (`j·TILE + l`), so they stay in L1 while all
/// rows are accumulated; the sums stay in registers over the scatterers.
#[inline(always)]
fn tile_sum<const FMA: bool>(
    cr: &[f32],
    ci: &[f32],
    wr: &[f32],
    wi: &[f32],
    sr: &mut [f32; TILE],
    si: &mut [f32; TILE],
) {
    *sr = [0.0; TILE];
    *si = [0.0; TILE];
    for (((&a, &b), xr), xi) in cr
        .iter()
        .zip(ci)
        .zip(wr.chunks_exact(TILE))
        .zip(wi.chunks_exact(TILE))
    {
        for l in 0..TILE {
            if FMA {
                sr[l] = a.mul_add(xr[l], (-b).mul_add(xi[l], sr[l]));
                si[l] = a.mul_add(xi[l], b.mul_add(xr[l], si[l]));
            } else {
                sr[l] += a * xr[l] - b * xi[l];
                si[l] += a * xi[l] + b * xr[l];
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tile_sum_avx2_fma(
    cr: &[f32],
    ci: &[f32],
    wr: &[f32],
    wi: &[f32],
    sr: &mut [f32; TILE],
    si: &mut [f32; TILE],
) {
    tile_sum::<true>(cr, ci, wr, wi, sr, si);
}

#[inline(always)]
fn tile_dispatch(
    kernel: Kernel,
    cr: &[f32],
    ci: &[f32],
    wr: &[f32],
    wi: &[f32],
    sr: &mut [f32; TILE],
    si: &mut [f32; TILE],
) {
    match kernel {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2Fma => {
            // SAFETY: `Kernel::Avx2Fma` is only selected after `is_x86_feature_detected!`
            // confirmed AVX2 and FMA on this CPU (see `detect_kernel`).
            unsafe { tile_sum_avx2_fma(cr, ci, wr, wi, sr, si) }
        }
        _ => tile_sum::<false>(cr, ci, wr, wi, sr, si),
    }
}

/// Entries of the Gaussian noise table (16-bit indices).
const NOISE_TABLE_LEN: usize = 1 << 16;

/// `NOISE_TABLE_LEN` standard-normal samples × `std`, from a fixed seed (the per-frame
/// randomness is in which entries are drawn).
fn noise_table(std: f32) -> Vec<f32> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x006e_6f69_7365);
    (0..NOISE_TABLE_LEN)
        .map(|_| std * rng.sample::<f32, _>(StandardNormal))
        .collect()
}

fn detect_kernel() -> Kernel {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return Kernel::Avx2Fma;
        }
    }
    Kernel::Portable
}

impl RadarSynth {
    /// A synthesiser for `cfg`: `amplitude_counts_1m2_at_10m` is the ADC amplitude of a 1 m²
    /// boresight point at 10 m, `noise_std_counts` the thermal noise per I/Q component.
    pub fn new(cfg: &RadarConfig, amplitude_counts_1m2_at_10m: f64, noise_std_counts: f64) -> Self {
        let n_rx = cfg.num_rx();
        let mut elements = Vec::with_capacity(cfg.tx_order.len() * n_rx);
        for &tx in &cfg.tx_order {
            for &rx in &cfg.rx_enabled {
                let t = cfg.layout.tx.get(tx).copied();
                let r = cfg.layout.rx.get(rx).copied();
                let (tx_x, tx_z) = t.map_or((0.0, 0.0), |p| (p.x, p.z));
                let (rx_x, rx_z) = r.map_or((0.0, 0.0), |p| (p.x, p.z));
                elements.push([tx_x + rx_x, tx_z + rx_z]);
            }
        }
        let n = cfg.num_samples;
        Self {
            n_samples: n,
            n_rx,
            n_slots: cfg.tx_order.len(),
            n_chirps: cfg.chirps_per_frame,
            elements,
            wavelength_m: cfg.wavelength_m,
            slope_hz_per_s: cfg.slope_hz_per_s,
            sample_rate_sps: cfg.sample_rate_sps,
            loop_period_s: cfg.loop_period_s,
            chirp_slot_s: cfg.chirp_slot_s,
            max_range_m: cfg.max_range_m,
            adc_max: ((1u32 << (cfg.adc_bits.clamp(2, 16) - 1)) - 1) as f32,
            amplitude_ref: amplitude_counts_1m2_at_10m,
            noise_std: noise_std_counts as f32,
            wave_re: Vec::new(),
            wave_im: Vec::new(),
            chirp_phasor: Vec::new(),
            array_phasor: Vec::new(),
            tile_re: Vec::new(),
            tile_im: Vec::new(),
            coef_re: Vec::new(),
            coef_im: Vec::new(),
            noise_table: noise_table(noise_std_counts as f32),
            kernel: detect_kernel(),
        }
    }

    /// The multiply–accumulate kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Forces the portable kernel (for comparisons; results agree to f32 rounding).
    pub fn use_portable_kernel(&mut self) {
        self.kernel = Kernel::Portable;
    }

    /// `CI16` samples of one frame.
    pub fn frame_len(&self) -> usize {
        self.n_chirps * self.n_rx * self.n_samples
    }

    /// Reserves buffers for `n` scatterers so later frames do not allocate.
    pub fn reserve(&mut self, n: usize) {
        let ne = self.elements.len();
        self.wave_re.reserve(n * self.n_samples);
        self.wave_im.reserve(n * self.n_samples);
        self.chirp_phasor.reserve(n * self.n_chirps);
        self.array_phasor.reserve(n * ne);
        let rows = self.n_chirps * self.n_rx;
        self.coef_re.reserve(n * rows);
        self.coef_im.reserve(n * rows);
        self.tile_re.reserve(n * TILE);
        self.tile_im.reserve(n * TILE);
    }

    /// Renders one frame: the scatterers' echoes plus thermal noise drawn from `rng`, quantised
    /// to int16 with saturation at the ADC's range. `out` must hold `frame_len()` samples,
    /// layout `(chirp in transmit order, rx, sample)`.
    pub fn render<R: Rng>(
        &mut self,
        scatterers: &[Scatterer],
        rng: &mut R,
        out: &mut [CI16],
    ) -> Result<RenderStats, RenderError> {
        let expected = self.frame_len();
        if out.len() != expected {
            return Err(RenderError::OutputLength {
                expected,
                found: out.len(),
            });
        }
        let n = self.n_samples;
        let ne = self.elements.len();
        self.wave_re.clear();
        self.wave_im.clear();
        self.chirp_phasor.clear();
        self.array_phasor.clear();
        let k_phase = 2.0 * TWO_PI / self.wavelength_m;
        let mut used = 0usize;
        for s in scatterers {
            let [x, y, z] = s.pos_m;
            let r0 = (x * x + y * y + z * z).sqrt();
            if !(r0 > 0.05 && r0 < self.max_range_m && y > 0.0 && s.rcs_m2.is_finite()) {
                continue;
            }
            let pattern = (y / r0) * (y / r0);
            let amp = self.amplitude_ref * s.rcs_m2.max(0.0).sqrt() * (10.0 / r0).powi(2) * pattern * s.gain;
            if !(amp.is_finite() && amp > 1e-9) {
                continue;
            }
            used += 1;
            let (ux, uz) = (x / r0, z / r0);
            let vr = (x * s.vel_mps[0] + y * s.vel_mps[1] + z * s.vel_mps[2]) / r0;
            // Fast-time tone, f64 phasor recurrence from sample 0 at phase −ω·N/2.
            let f_b = self.slope_hz_per_s * 2.0 * r0 / C_MPS + 2.0 * vr / self.wavelength_m;
            let w = TWO_PI * f_b / self.sample_rate_sps;
            let (step_im, step_re) = w.sin_cos();
            let (mut p_im, mut p_re) = (-w * (n as f64) / 2.0).sin_cos();
            for _ in 0..n {
                self.wave_re.push(p_re as f32);
                self.wave_im.push(p_im as f32);
                let re = p_re * step_re - p_im * step_im;
                p_im = p_re * step_im + p_im * step_re;
                p_re = re;
            }
            for e in &self.elements {
                let (im, re) = (std::f64::consts::PI * (e[0] * ux + e[1] * uz)).sin_cos();
                self.array_phasor.push([re as f32, im as f32]);
            }
            for c in 0..self.n_chirps {
                let tau = (c / self.n_slots) as f64 * self.loop_period_s
                    + (c % self.n_slots) as f64 * self.chirp_slot_s;
                let p = s.pos_at(tau);
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let phase = (k_phase * r + s.phase_rad).rem_euclid(TWO_PI);
                let (im, re) = phase.sin_cos();
                self.chirp_phasor.push([(amp * re) as f32, (amp * im) as f32]);
            }
        }
        // Coefficient of every (row, scatterer): chirp phasor × array phasor.
        let rows = self.n_chirps * self.n_rx;
        self.coef_re.clear();
        self.coef_im.clear();
        for c in 0..self.n_chirps {
            let slot = c % self.n_slots;
            for rx in 0..self.n_rx {
                let e = slot * self.n_rx + rx;
                for j in 0..used {
                    let a = self.chirp_phasor[j * self.n_chirps + c];
                    let b = self.array_phasor[j * ne + e];
                    self.coef_re.push(a[0] * b[0] - a[1] * b[1]);
                    self.coef_im.push(a[0] * b[1] + a[1] * b[0]);
                }
            }
        }
        let lim = self.adc_max;
        let mut saturated = 0usize;
        let quant = |v: f32, sat: &mut usize| -> i16 {
            let q = v.round();
            if q > lim {
                *sat += 1;
                lim as i16
            } else if q < -lim - 1.0 {
                *sat += 1;
                (-lim - 1.0) as i16
            } else {
                q as i16
            }
        };
        let with_noise = self.noise_std > 0.0;
        let table = &self.noise_table;
        let mask = NOISE_TABLE_LEN - 1;
        let mut sr = [0f32; TILE];
        let mut si = [0f32; TILE];
        let tiles = n.div_ceil(TILE);
        for t in 0..tiles {
            let base = t * TILE;
            let width = TILE.min(n - base);
            // Gather this tile of every scatterer's tone, zero-padded to TILE.
            self.tile_re.clear();
            self.tile_im.clear();
            for j in 0..used {
                let row = j * n + base;
                self.tile_re.extend_from_slice(&self.wave_re[row..row + width]);
                self.tile_im.extend_from_slice(&self.wave_im[row..row + width]);
                for _ in width..TILE {
                    self.tile_re.push(0.0);
                    self.tile_im.push(0.0);
                }
            }
            for row in 0..rows {
                let cr = &self.coef_re[row * used..(row + 1) * used];
                let ci = &self.coef_im[row * used..(row + 1) * used];
                tile_dispatch(self.kernel, cr, ci, &self.tile_re, &self.tile_im, &mut sr, &mut si);
                let dst = &mut out[row * n + base..row * n + base + width];
                if with_noise {
                    // Thermal noise: i.i.d. draws from a table of Gaussian samples, four
                    // 16-bit indices per random u64 (two complex samples).
                    let mut bits = 0u64;
                    for (l, o) in dst.iter_mut().enumerate() {
                        if l % 2 == 0 {
                            bits = rng.next_u64();
                        }
                        let nr = table[(bits as usize) & mask];
                        let ni = table[((bits >> 16) as usize) & mask];
                        bits >>= 32;
                        o.re = quant(sr[l] + nr, &mut saturated);
                        o.im = quant(si[l] + ni, &mut saturated);
                    }
                } else {
                    for (l, o) in dst.iter_mut().enumerate() {
                        o.re = quant(sr[l], &mut saturated);
                        o.im = quant(si[l], &mut saturated);
                    }
                }
            }
        }
        Ok(RenderStats {
            scatterers: used,
            saturated,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn kernels_agree_and_noise_has_the_configured_std() {
        let cfg = RadarConfig::parse(crate::scenario::DEFAULT_RADAR_CFG, "default").unwrap();
        let sc: Vec<Scatterer> = (0..23)
            .map(|i| Scatterer::point(3.0 + i as f64 * 1.1, 0.03 * i as f64 - 0.3, 0.25 * i as f64 - 3.0, 1.0))
            .collect();
        let mut a = vec![CI16::default(); cfg.adc_frame_len()];
        let mut b = a.clone();
        let mut fast = RadarSynth::new(&cfg, 60.0, 0.0);
        let mut portable = RadarSynth::new(&cfg, 60.0, 0.0);
        portable.use_portable_kernel();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        fast.render(&sc, &mut rng, &mut a).unwrap();
        portable.render(&sc, &mut rng, &mut b).unwrap();
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x.re - y.re).abs().max((x.im - y.im).abs()))
            .max()
            .unwrap();
        assert!(worst <= 1, "kernels differ by {worst} counts");
        assert!(a.iter().any(|x| x.re.abs() > 50));

        // Noise only: per-component std ≈ configured.
        let mut noisy = RadarSynth::new(&cfg, 60.0, 20.0);
        noisy.render(&[], &mut rng, &mut a).unwrap();
        let n = a.len() as f64;
        let var = a.iter().map(|x| (x.re as f64).powi(2) + (x.im as f64).powi(2)).sum::<f64>() / (2.0 * n);
        assert!((var.sqrt() - 20.0).abs() < 0.5, "noise std {}", var.sqrt());
        let mean = a.iter().map(|x| x.re as f64).sum::<f64>() / n;
        assert!(mean.abs() < 0.3, "noise mean {mean}");
    }
}
