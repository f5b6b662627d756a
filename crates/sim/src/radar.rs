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
    acc_re: Vec<f32>,
    acc_im: Vec<f32>,
    coef_re: Vec<f32>,
    coef_im: Vec<f32>,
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
            acc_re: vec![0.0; n],
            acc_im: vec![0.0; n],
            coef_re: Vec::new(),
            coef_im: Vec::new(),
        }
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
        self.coef_re.reserve(n);
        self.coef_im.reserve(n);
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
        self.coef_re.resize(used, 0.0);
        self.coef_im.resize(used, 0.0);
        let noise = self.noise_std;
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
        for (c, chirp_out) in out.chunks_exact_mut(self.n_rx * n).enumerate() {
            let slot = c % self.n_slots;
            for (rx, row) in chirp_out.chunks_exact_mut(n).enumerate() {
                let e = slot * self.n_rx + rx;
                for j in 0..used {
                    let a = self.chirp_phasor[j * self.n_chirps + c];
                    let b = self.array_phasor[j * ne + e];
                    self.coef_re[j] = a[0] * b[0] - a[1] * b[1];
                    self.coef_im[j] = a[0] * b[1] + a[1] * b[0];
                }
                self.acc_re.fill(0.0);
                self.acc_im.fill(0.0);
                for j in 0..used {
                    let (cr, ci) = (self.coef_re[j], self.coef_im[j]);
                    let wr = &self.wave_re[j * n..(j + 1) * n];
                    let wi = &self.wave_im[j * n..(j + 1) * n];
                    for (((ar, ai), &xr), &xi) in self
                        .acc_re
                        .iter_mut()
                        .zip(self.acc_im.iter_mut())
                        .zip(wr)
                        .zip(wi)
                    {
                        *ar += cr * xr - ci * xi;
                        *ai += cr * xi + ci * xr;
                    }
                }
                if noise > 0.0 {
                    for ((o, &ar), &ai) in row.iter_mut().zip(&self.acc_re).zip(&self.acc_im) {
                        let nr: f32 = rng.sample(StandardNormal);
                        let ni: f32 = rng.sample(StandardNormal);
                        o.re = quant(ar + noise * nr, &mut saturated);
                        o.im = quant(ai + noise * ni, &mut saturated);
                    }
                } else {
                    for ((o, &ar), &ai) in row.iter_mut().zip(&self.acc_re).zip(&self.acc_im) {
                        o.re = quant(ar, &mut saturated);
                        o.im = quant(ai, &mut saturated);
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
