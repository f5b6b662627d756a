//! Range–azimuth–Doppler FFT: one ADC frame (`[CI16]`, `(chirp, rx, sample)`) to one RAD cube
//! (`[C32]`, `(range, azimuth, Doppler)`), exactly as DESIGN.md defines it:
//!
//! 1. range:   `X1[c,a,k] = Σ_n w_N[n]·adc[c,a,n]·e^(−j2πnk/N)` (no shift)
//! 2. Doppler: `X2[d,a,k] = fftshift_d Σ_c w_L[c]·X1[c,a,k]·e^(−j2πcd/L)`
//! 3. azimuth: `RAD[k,m,d] = fftshift_m Σ_a X2[d,a,k]·e^(−j2πam/A)`, 8 antennas zero-padded to A
//!
//! with `w` the symmetric Hann window (`numpy.hanning`), `c` the loop, `a` the azimuth virtual
//! antenna (TX0·RX0..3, TX2·RX0..3 for the default profile; chirp `c·T + tx_slot`), `n` the sample.
//!
//! The range and Doppler FFTs use rustfft plans made once. The azimuth stage exploits the zero
//! padding: with `A = 8·Q` and `m = m1 + Q·m2`, `Σ_a x_a e^(−j2πam/A) = Σ_a (x_a·W_A^(a·m1))·W_8^(a·m2)`,
//! i.e. one twiddle multiply and one 8-point DFT per `m1` — vectorised across Doppler bins, which
//! are contiguous in the output, and written straight into the caller's (uninitialised) slice.
//! All buffers are allocated in [`RadFft::new`]; [`RadFft::process`] allocates nothing.
//!
//! ```
//! use rcmot_radar_fft::{FftOptions, RadFft};
//! use shm_types::{C32, CI16};
//! let cfg = rcmot_radar::RadarConfig::parse(
//!     "channelCfg 15 5 0\nadcCfg 2 1\nprofileCfg 0 77 7 6 35 0 0 30 1 16 10000 0 0 30\n\
//!      chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nframeCfg 0 1 8 0 33.333 1 0\n",
//!     "tiny.cfg",
//! ).unwrap();
//! let opts = FftOptions { azimuth_bins: 16, ..FftOptions::default() };
//! let mut fft = RadFft::new(&cfg, opts).unwrap();
//! let adc = vec![CI16 { re: 100, im: 0 }; cfg.adc_frame_len()];
//! let mut rad = vec![C32::default(); fft.output_len()];
//! fft.process_into(&adc, &mut rad).unwrap();
//! let h = fft.header_template();
//! assert_eq!((h.range_bins, h.azimuth_bins, h.doppler_bins), (16, 16, 8));
//! // A constant signal is at range bin 0, boresight (A/2), zero velocity (D/2).
//! let peak = rad.iter().enumerate().max_by(|a, b| a.1.norm_sqr().total_cmp(&b.1.norm_sqr())).unwrap().0;
//! assert_eq!(peak, h.index(0, 8, 4));
//! ```

#![warn(missing_docs)]

pub mod node;
pub mod npy;

use std::f64::consts::PI;
use std::mem::MaybeUninit;
use std::sync::Arc;

use rcmot_radar::RadarConfig;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use shm_types::{C32, CI16, RadCubeHeader};

/// A window function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Window {
    /// Symmetric Hann, `numpy.hanning(n)`: `0.5 − 0.5·cos(2πi/(n−1))`.
    #[default]
    Hann,
    /// Rectangular (no window).
    None,
}

impl Window {
    /// The `n` coefficients.
    pub fn coefficients(self, n: usize) -> Vec<f32> {
        match self {
            Window::None => vec![1.0; n],
            Window::Hann if n <= 1 => vec![1.0; n],
            Window::Hann => (0..n)
                .map(|i| (0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos()) as f32)
                .collect(),
        }
    }
}

/// Options of the RAD computation; the defaults are DESIGN.md's definition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FftOptions {
    /// Azimuth bins A (zero padding of the virtual array); a multiple of 8 uses the fast path.
    pub azimuth_bins: usize,
    /// Window over the samples of a chirp.
    pub range_window: Window,
    /// Window over the loops of a frame.
    pub doppler_window: Window,
    /// Subtract the mean over loops (static clutter) before the Doppler FFT.
    pub clutter_removal: bool,
    /// TDM-MIMO Doppler compensation before the azimuth FFT: each virtual antenna's spectrum is
    /// turned back by the phase a target of Doppler bin `d` gains in its TX slot's time offset,
    /// `e^(−j2π·(d − L/2)/L · t_slot/T_loop)`. Without it (DESIGN.md's definition, the default) a
    /// moving target's two TX halves of the array disagree by `(2π/3)·v/v_max` for the default
    /// profile (120° at the maximum velocity), and its azimuth peak shifts and splits: measured
    /// on the simulator, a car's azimuth error grows from 1.6° below 1 m/s to 6–13° above
    /// 6 m/s. Targets beyond ±v_max alias and are compensated for the aliased velocity, which
    /// is still wrong. Sets [`RadCubeHeader::FLAG_DOPPLER_COMPENSATED`].
    pub doppler_compensation: bool,
}

impl Default for FftOptions {
    fn default() -> Self {
        Self {
            azimuth_bins: 256,
            range_window: Window::Hann,
            doppler_window: Window::Hann,
            clutter_removal: false,
            doppler_compensation: false,
        }
    }
}

/// Largest azimuth bin count the options accept (4096 × 256 range × 64 Doppler bins is already a
/// 512 MiB cube); [`RadFft::new`] also needs it to be at least the number of azimuth antennas.
pub const MAX_AZIMUTH_BINS: usize = 4096;

impl FftOptions {
    /// Reads FFT options from a TOML file (`rcmot_config::load`: `deny_unknown_fields`, errors
    /// with file, line and column, or the field).
    pub fn load(path: &std::path::Path) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::load(path)
    }

    /// [`FftOptions::load`] of `path`, or the defaults when there is none: the one call of the
    /// `radar_fft` process (`--fft-config`).
    pub fn load_or_default(
        path: Option<&std::path::Path>,
    ) -> Result<Self, rcmot_config::ConfigError> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }

    /// Parses FFT options TOML; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, rcmot_config::ConfigError> {
        rcmot_config::parse(text, origin)
    }
}

impl rcmot_config::Validate for FftOptions {
    fn validate(&self) -> Result<(), rcmot_config::Invalid> {
        rcmot_config::check::int_in_range(
            "azimuth_bins",
            self.azimuth_bins as u64,
            1,
            MAX_AZIMUTH_BINS as u64,
        )
    }
}

/// Errors of [`RadFft::new`] and [`RadFft::process`].
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RadFftError {
    /// The options cannot be used with this radar configuration.
    #[error("fft option {field}: {reason}")]
    BadOption {
        /// The option.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The input slice is not one ADC frame of this configuration.
    #[error("ADC frame has {got} samples, the radar config needs {expected}")]
    InputLength {
        /// Samples given.
        got: usize,
        /// Samples expected.
        expected: usize,
    },
    /// The output slice is not one RAD cube.
    #[error("RAD output has {got} elements, R×A×D is {expected}")]
    OutputLength {
        /// Elements given.
        got: usize,
        /// Elements expected.
        expected: usize,
    },
    /// The RA power output is not one R×A map.
    #[error("RA power output has {got} elements, R×A is {expected}")]
    PowerLength {
        /// Elements given.
        got: usize,
        /// Elements expected.
        expected: usize,
    },
}

/// Doppler rows are padded to a multiple of this many floats (vector-friendly lengths).
const LANES: usize = 8;

/// The RAD FFT with its plans and scratch buffers.
pub struct RadFft {
    opts: FftOptions,
    header: RadCubeHeader,
    n: usize,
    l: usize,
    /// Doppler length padded to a multiple of LANES.
    l_pad: usize,
    a: usize,
    /// Per virtual antenna: (tx slot, rx index).
    ant: Vec<(usize, usize)>,
    /// `doppler_compensation`: phasor `(cos, sin)` per `[antenna][shifted Doppler bin]`; empty
    /// when off.
    doppler_comp: Vec<(f32, f32)>,
    tx_slots: usize,
    rx: usize,
    w_range: Vec<f32>,
    w_doppler: Vec<f32>,
    range_fft: Arc<dyn Fft<f32>>,
    doppler_fft: Arc<dyn Fft<f32>>,
    /// Range FFT output, `[antenna][loop][range]`.
    x1: Vec<Complex32>,
    /// Doppler FFT buffer, `[antenna][range][loop]`.
    x2: Vec<Complex32>,
    scratch: Vec<Complex32>,
    /// Doppler-shifted spectrum split into real/imaginary, `[range][antenna][d (padded)]`.
    xr: Vec<f32>,
    xi: Vec<f32>,
    /// Fast path: twiddles `W_A^(a·m1)` as `[m1][a]` (re, im); generic path: `F[m][a]`.
    twiddle: Vec<(f32, f32)>,
    /// Fast path: output row of DFT index `m1 + Q·m2` (fftshift applied).
    rows: Vec<u32>,
    /// Azimuth kernel scratch, `[8 or 1][l_pad]`.
    sr: Vec<f32>,
    si: Vec<f32>,
    /// Four staged output rows, streamed to the cube with non-temporal stores (x86-64).
    ob: Vec<f32>,
    /// Non-temporal output stores (x86-64, opt-in with `RCMOT_FFT_STREAM=1`: measured 2× slower
    /// on the shared 2-core VM, may pay off on bare metal).
    stream: bool,
    fast: bool,
    kernel: Kernel,
}

impl std::fmt::Debug for RadFft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RadFft")
            .field("opts", &self.opts)
            .field("dims", &(self.n, self.a, self.l))
            .field("antennas", &self.ant.len())
            .field("fast_azimuth", &self.fast)
            .field("kernel", &self.kernel)
            .finish()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl RadFft {
    /// Plans the FFTs and allocates every buffer for `cfg`.
    pub fn new(cfg: &RadarConfig, opts: FftOptions) -> Result<Self, RadFftError> {
        let n = cfg.num_samples;
        let l = cfg.num_loops;
        let m = cfg.num_azimuth_antennas();
        let a = opts.azimuth_bins;
        if a < m {
            return Err(RadFftError::BadOption {
                field: "azimuth_bins",
                reason: format!("{a} is fewer than the {m} azimuth antennas"),
            });
        }
        if a > MAX_AZIMUTH_BINS {
            return Err(RadFftError::BadOption {
                field: "azimuth_bins",
                reason: format!("{a} exceeds {MAX_AZIMUTH_BINS}"),
            });
        }
        if n == 0 || l == 0 || m == 0 {
            return Err(RadFftError::BadOption {
                field: "radar config",
                reason: format!("empty dimensions: {n} samples, {l} loops, {m} antennas"),
            });
        }
        let ant: Vec<(usize, usize)> = cfg
            .virtual_azimuth
            .iter()
            .map(|v| (v.tx_slot, v.rx_index))
            .collect();
        let mut planner = FftPlanner::<f32>::new();
        let range_fft = planner.plan_fft_forward(n);
        let doppler_fft = planner.plan_fft_forward(l);
        let scratch_len = range_fft
            .get_inplace_scratch_len()
            .max(doppler_fft.get_inplace_scratch_len());
        let fast = m == 8 && a.is_multiple_of(8);
        let twiddle = if fast {
            let q = a / 8;
            (0..q)
                .flat_map(|m1| {
                    (0..8).map(move |ai| {
                        let ph = -2.0 * PI * (ai * m1) as f64 / a as f64;
                        (ph.cos() as f32, ph.sin() as f32)
                    })
                })
                .collect()
        } else {
            // F[i][a] = e^(−j2π·a·(i − A/2)/A): the shift folded into the matrix.
            let half = (a / 2) as f64;
            (0..a)
                .flat_map(|i| {
                    (0..m).map(move |ai| {
                        let ph = -2.0 * PI * ai as f64 * (i as f64 - half) / a as f64;
                        (ph.cos() as f32, ph.sin() as f32)
                    })
                })
                .collect()
        };
        let l_pad = l.div_ceil(LANES) * LANES;
        let doppler_comp = if opts.doppler_compensation {
            doppler_compensation_table(&ant, l, cfg.chirp_slot_s / cfg.loop_period_s)
        } else {
            Vec::new()
        };
        let mut header = RadCubeHeader {
            range_bins: n as u32,
            azimuth_bins: a as u32,
            doppler_bins: l as u32,
            flags: if opts.clutter_removal {
                RadCubeHeader::FLAG_CLUTTER_REMOVED
            } else {
                0
            } | if opts.doppler_compensation {
                RadCubeHeader::FLAG_DOPPLER_COMPENSATED
            } else {
                0
            },
            range_resolution_m: cfg.range_resolution_m as f32,
            velocity_resolution_mps: cfg.velocity_resolution_mps as f32,
            wavelength_m: cfg.wavelength_m as f32,
            ..RadCubeHeader::default()
        };
        // For per-detection Doppler–angle work downstream (left 0 when it does not fit).
        let slots: Vec<usize> = ant.iter().map(|&(slot, _)| slot).collect();
        header.set_tdm_layout(&slots, cfg.num_tx_slots());
        Ok(Self {
            header,
            n,
            l,
            l_pad,
            a,
            tx_slots: cfg.num_tx_slots(),
            rx: cfg.num_rx(),
            w_range: opts.range_window.coefficients(n),
            w_doppler: opts.doppler_window.coefficients(l),
            range_fft,
            doppler_fft,
            x1: vec![Complex32::default(); m * l * n],
            x2: vec![Complex32::default(); m * l * n],
            scratch: vec![Complex32::default(); scratch_len],
            xr: vec![0.0; n * m * l_pad],
            xi: vec![0.0; n * m * l_pad],
            twiddle,
            rows: (0..a).map(|i| ((i + a / 2) % a) as u32).collect(),
            sr: vec![0.0; 8 * l_pad],
            si: vec![0.0; 8 * l_pad],
            ob: vec![0.0; 8 * l],
            stream: std::env::var_os("RCMOT_FFT_STREAM").is_some(),
            fast,
            kernel: detect_kernel(),
            ant,
            doppler_comp,
            opts,
        })
    }

    /// Name of the azimuth kernel in use (`"avx2"`, `"portable"`, or `"generic"` when the
    /// antenna count / azimuth size has no fast path).
    pub fn kernel_name(&self) -> &'static str {
        match (self.fast, self.kernel) {
            (false, _) => "generic",
            #[cfg(target_arch = "x86_64")]
            (true, Kernel::Avx2) => "avx2",
            #[cfg(target_arch = "x86_64")]
            (true, Kernel::Avx512) => "avx512",
            (true, Kernel::Portable) => "portable",
        }
    }

    /// Forces the AVX2 kernel when the CPU has it (benchmark comparison with AVX-512).
    pub fn use_avx2_kernel(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            self.kernel = Kernel::Avx2;
        }
    }

    /// Forces the portable (non-AVX2) azimuth kernel, for tests and benchmarks. The
    /// `RCMOT_FFT_PORTABLE` environment variable does the same at construction.
    pub fn use_portable_kernel(&mut self) {
        self.kernel = Kernel::Portable;
    }

    /// The options in use.
    pub fn options(&self) -> &FftOptions {
        &self.opts
    }

    /// A header with dims, resolutions, wavelength and flags filled in (frame part default).
    pub fn header_template(&self) -> RadCubeHeader {
        self.header
    }

    /// `C32` elements of one RAD cube (R·A·D).
    pub fn output_len(&self) -> usize {
        self.n * self.a * self.l
    }

    /// `CI16` elements of one ADC frame this FFT expects.
    pub fn input_len(&self) -> usize {
        self.tx_slots * self.l * self.rx * self.n
    }

    /// Computes the RAD cube of `adc` into `out`, writing every element of `out`.
    pub fn process(
        &mut self,
        adc: &[CI16],
        out: &mut [MaybeUninit<C32>],
    ) -> Result<(), RadFftError> {
        self.run(adc, out, None)
    }

    /// Elements of the RA power map [`process_with_power`](Self::process_with_power) writes (R·A).
    pub fn power_len(&self) -> usize {
        self.n * self.a
    }

    /// [`process`](Self::process) that also writes the RA power map
    /// `power[k·A + m] = Σ_d |RAD[k,m,d]|²` (R×A row-major, the detector's input): each sum is
    /// taken over the staged output row while it is still in L1, so the detector does not have
    /// to stream the whole cube back from memory for it. The cube is bit-identical to
    /// [`process`](Self::process)'s.
    pub fn process_with_power(
        &mut self,
        adc: &[CI16],
        out: &mut [MaybeUninit<C32>],
        power: &mut [f32],
    ) -> Result<(), RadFftError> {
        self.run(adc, out, Some(power))
    }

    /// Checks the lengths of `adc`, `out` and `power`, then runs every stage.
    fn run(
        &mut self,
        adc: &[CI16],
        out: &mut [MaybeUninit<C32>],
        power: Option<&mut [f32]>,
    ) -> Result<(), RadFftError> {
        if adc.len() != self.input_len() {
            return Err(RadFftError::InputLength {
                got: adc.len(),
                expected: self.input_len(),
            });
        }
        if out.len() != self.output_len() {
            return Err(RadFftError::OutputLength {
                got: out.len(),
                expected: self.output_len(),
            });
        }
        if let Some(p) = &power
            && p.len() != self.power_len()
        {
            return Err(RadFftError::PowerLength {
                got: p.len(),
                expected: self.power_len(),
            });
        }
        self.range_stage(adc);
        if self.opts.clutter_removal {
            self.remove_clutter();
        }
        self.doppler_stage();
        self.azimuth_stage(out, power);
        Ok(())
    }

    /// [`process_with_power`](Self::process_with_power) into an initialised cube slice.
    pub fn process_with_power_into(
        &mut self,
        adc: &[CI16],
        out: &mut [C32],
        power: &mut [f32],
    ) -> Result<(), RadFftError> {
        // SAFETY: as in `process_into`: same layout, only initialised values are written.
        let out = unsafe {
            std::slice::from_raw_parts_mut(out.as_mut_ptr().cast::<MaybeUninit<C32>>(), out.len())
        };
        self.process_with_power(adc, out, power)
    }

    /// [`process`](Self::process), returning the time of each stage (range, Doppler incl.
    /// transpose and shift, azimuth) in nanoseconds, for profiling.
    pub fn process_profiled(
        &mut self,
        adc: &[CI16],
        out: &mut [MaybeUninit<C32>],
    ) -> Result<[u64; 3], RadFftError> {
        if adc.len() != self.input_len() || out.len() != self.output_len() {
            return self.process(adc, out).map(|()| [0; 3]);
        }
        let t0 = std::time::Instant::now();
        self.range_stage(adc);
        if self.opts.clutter_removal {
            self.remove_clutter();
        }
        let t1 = std::time::Instant::now();
        self.doppler_stage();
        let t2 = std::time::Instant::now();
        self.azimuth_stage(out, None);
        let t3 = std::time::Instant::now();
        let ns = |a: std::time::Instant, b: std::time::Instant| (b - a).as_nanos() as u64;
        Ok([ns(t0, t1), ns(t1, t2), ns(t2, t3)])
    }

    /// [`process`](Self::process) into an initialised slice.
    pub fn process_into(&mut self, adc: &[CI16], out: &mut [C32]) -> Result<(), RadFftError> {
        // SAFETY: `MaybeUninit<C32>` has the same layout as `C32`; `process` only writes
        // initialised values, so the slice stays initialised.
        let out = unsafe {
            std::slice::from_raw_parts_mut(out.as_mut_ptr().cast::<MaybeUninit<C32>>(), out.len())
        };
        self.process(adc, out)
    }

    fn range_stage(&mut self, adc: &[CI16]) {
        let (n, l) = (self.n, self.l);
        for (ai, &(slot, rx)) in self.ant.iter().enumerate() {
            for c in 0..l {
                let chirp = c * self.tx_slots + slot;
                let src_at = (chirp * self.rx + rx) * n;
                let dst_at = (ai * l + c) * n;
                let (Some(src), Some(dst)) = (
                    adc.get(src_at..src_at + n),
                    self.x1.get_mut(dst_at..dst_at + n),
                ) else {
                    continue; // unreachable: lengths checked in `process`
                };
                for ((d, s), &w) in dst.iter_mut().zip(src).zip(&self.w_range) {
                    *d = Complex32::new(f32::from(s.re) * w, f32::from(s.im) * w);
                }
            }
        }
        self.range_fft
            .process_with_scratch(&mut self.x1, &mut self.scratch);
    }

    fn remove_clutter(&mut self) {
        let (n, l) = (self.n, self.l);
        let inv = 1.0 / l as f32;
        for block in self.x1.chunks_exact_mut(l * n) {
            for k in 0..n {
                let mut mean = Complex32::default();
                for c in 0..l {
                    mean += block[c * n + k];
                }
                mean *= inv;
                for c in 0..l {
                    block[c * n + k] -= mean;
                }
            }
        }
    }

    fn doppler_stage(&mut self) {
        let (n, l, lp) = (self.n, self.l, self.l_pad);
        let m = self.ant.len();
        // Transpose [a][c][k] → [a][k][c] with the Doppler window, in 16-range-bin blocks.
        const BK: usize = 16;
        for ai in 0..m {
            let src = &self.x1[ai * l * n..(ai + 1) * l * n];
            let dst = &mut self.x2[ai * l * n..(ai + 1) * l * n];
            for k0 in (0..n).step_by(BK) {
                let k1 = (k0 + BK).min(n);
                for c in 0..l {
                    let w = self.w_doppler[c];
                    let row = &src[c * n + k0..c * n + k1];
                    for (j, v) in row.iter().enumerate() {
                        dst[(k0 + j) * l + c] = v * w;
                    }
                }
            }
        }
        self.doppler_fft
            .process_with_scratch(&mut self.x2, &mut self.scratch);
        // fftshift over d and split into [k][a][d]: shifted[d] = X[(d − L/2) mod L].
        let half = l / 2;
        for ai in 0..m {
            for k in 0..n {
                let src = &self.x2[(ai * n + k) * l..(ai * n + k + 1) * l];
                let at = (k * m + ai) * lp;
                let (re, im) = (&mut self.xr[at..at + l], &mut self.xi[at..at + l]);
                for d in 0..l {
                    let s = src[(d + l - half) % l];
                    re[d] = s.re;
                    im[d] = s.im;
                }
                if !self.doppler_comp.is_empty() {
                    let w = &self.doppler_comp[ai * l..(ai + 1) * l];
                    for d in 0..l {
                        let (c, sn) = w[d];
                        let (x, y) = (re[d], im[d]);
                        re[d] = x * c - y * sn;
                        im[d] = x * sn + y * c;
                    }
                }
            }
        }
    }

    fn azimuth_stage(&mut self, out: &mut [MaybeUninit<C32>], power: Option<&mut [f32]>) {
        let geo = Geometry {
            a: self.a,
            l: self.l,
            l_pad: self.l_pad,
            m: self.ant.len(),
        };
        let scratch = AzScratch {
            sr: &mut self.sr,
            si: &mut self.si,
            ob: &mut self.ob,
            stream: self.stream,
        };
        if !self.fast {
            azimuth_generic(&geo, &self.xr, &self.xi, &self.twiddle, scratch, out, power);
            return;
        }
        let (xr, xi, tw, rows) = (&self.xr, &self.xi, &self.twiddle, &self.rows);
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::Avx2` is only selected when the CPU reports AVX2 and FMA.
            Kernel::Avx2 => unsafe {
                azimuth_fast_avx2(&geo, xr, xi, tw, rows, scratch, out, power)
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernel::Avx512` is only selected when the CPU reports AVX-512F/VL and FMA.
            Kernel::Avx512 => unsafe {
                azimuth_fast_avx512(&geo, xr, xi, tw, rows, scratch, out, power)
            },
            Kernel::Portable => azimuth_fast_portable(&geo, xr, xi, tw, rows, scratch, out, power),
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `sfence` has no memory-safety preconditions (SSE is baseline on x86-64); it
        // orders the kernel's non-temporal stores before anything published after this call.
        unsafe {
            std::arch::x86_64::_mm_sfence();
        }
    }
}

fn detect_kernel() -> Kernel {
    #[cfg(target_arch = "x86_64")]
    if std::env::var_os("RCMOT_FFT_PORTABLE").is_none()
        && std::env::var_os("RCMOT_FFT_NO_AVX512").is_none()
        && std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("fma")
    {
        return Kernel::Avx512;
    }
    #[cfg(target_arch = "x86_64")]
    if std::env::var_os("RCMOT_FFT_PORTABLE").is_none()
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        return Kernel::Avx2;
    }
    Kernel::Portable
}

struct Geometry {
    a: usize,
    l: usize,
    l_pad: usize,
    m: usize,
}

/// Phasors of `FftOptions::doppler_compensation`, `[antenna][d]` for the fftshifted Doppler
/// bins `d` (velocity `(d − L/2)·Δv`): `e^(−j2π·(d − L/2)/L · slot·slot_fraction)`, with `slot`
/// the antenna's TX slot in the loop and `slot_fraction` = one chirp slot over the loop period.
/// The Doppler FFT puts a target whose phase advances by `2π(d − L/2)/L` per loop in bin `d`;
/// the chirps of TX slot `s` are sent `s` slots later, so they carry that fraction of it more.
fn doppler_compensation_table(
    ant: &[(usize, usize)],
    l: usize,
    slot_fraction: f64,
) -> Vec<(f32, f32)> {
    let half = (l / 2) as f64;
    ant.iter()
        .flat_map(|&(slot, _)| {
            (0..l).map(move |d| {
                let ph = -2.0 * PI * (d as f64 - half) / l as f64 * slot as f64 * slot_fraction;
                (ph.cos() as f32, ph.sin() as f32)
            })
        })
        .collect()
}

/// Scratch of the azimuth kernels: 8 complex rows of `l_pad` (split re/im).
struct AzScratch<'a> {
    sr: &'a mut [f32],
    si: &'a mut [f32],
    /// `[4][l]` staged output rows, real parts then `[4][l]` imaginary parts.
    ob: &'a mut [f32],
    /// Use non-temporal stores for the output rows.
    stream: bool,
}

/// Interleaves a staged split row (`re`, `im`, `n` each) into `dst` — with SSE unpacks on
/// x86-64, as non-temporal stores when `stream` is set and `dst` is 16-byte aligned (avoids
/// reading destination lines first), plain stores otherwise; a scalar loop elsewhere.
///
/// # Safety
/// `dst` must be valid for writes of `n = re.len()` elements; `im.len() ≥ n`.
#[inline(always)]
unsafe fn stream_row(dst: *mut MaybeUninit<C32>, re: &[f32], im: &[f32], stream: bool) {
    let n = re.len();
    let im = &im[..n];
    #[cfg(target_arch = "x86_64")]
    if n.is_multiple_of(4) {
        use std::arch::x86_64::{
            _mm_loadu_ps, _mm_storeu_ps, _mm_stream_ps, _mm_unpackhi_ps, _mm_unpacklo_ps,
        };
        let d = dst.cast::<f32>();
        let nt = stream && (dst as usize).is_multiple_of(16);
        for i in (0..n).step_by(4) {
            // SAFETY: i + 4 ≤ n so the loads stay inside `re`/`im` and the stores inside the
            // 2n floats of `dst` (caller contract); for streaming `d + 2i` is 16-byte aligned
            // (dst aligned, 2i multiple of 8 floats). SSE is baseline on x86-64.
            unsafe {
                let r = _mm_loadu_ps(re.as_ptr().add(i));
                let m = _mm_loadu_ps(im.as_ptr().add(i));
                let (lo, hi) = (_mm_unpacklo_ps(r, m), _mm_unpackhi_ps(r, m));
                if nt {
                    _mm_stream_ps(d.add(2 * i), lo);
                    _mm_stream_ps(d.add(2 * i + 4), hi);
                } else {
                    _mm_storeu_ps(d.add(2 * i), lo);
                    _mm_storeu_ps(d.add(2 * i + 4), hi);
                }
            }
        }
        return;
    }
    // SAFETY: caller contract: `dst` valid for `n` writes.
    let out = unsafe { std::slice::from_raw_parts_mut(dst, n) };
    let _ = stream;
    for d in 0..n {
        out[d].write(C32 {
            re: re[d],
            im: im[d],
        });
    }
}

/// Writes `(re[d], im[d])` for `d < l` into output row `row` of the cube slice.
#[inline(always)]
fn write_row(out: &mut [MaybeUninit<C32>], row: usize, l: usize, re: &[f32], im: &[f32]) {
    let Some(dst) = out.get_mut(row * l..(row + 1) * l) else {
        return; // unreachable: rows < A and out holds A·L per range bin
    };
    let (re, im) = (&re[..l], &im[..l]);
    for d in 0..l {
        dst[d].write(C32 {
            re: re[d],
            im: im[d],
        });
    }
}

/// Stage 1 of the 8-point DIF with the `W_A` twiddles folded in, over one pair of rows:
/// `p = x_j·t0`, `q = x_{j+4}·t1`, `out0 = p + q`, `out1 = (p − q)·w8`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn stage1(
    (ar, ai): (&[f32], &[f32]),
    (br, bi): (&[f32], &[f32]),
    (or0, oi0): (&mut [f32], &mut [f32]),
    (or1, oi1): (&mut [f32], &mut [f32]),
    (t0r, t0i): (f32, f32),
    (t1r, t1i): (f32, f32),
    (w8r, w8i): (f32, f32),
) {
    let n = or0.len();
    let (ar, ai, br, bi) = (&ar[..n], &ai[..n], &br[..n], &bi[..n]);
    let (oi0, or1, oi1) = (&mut oi0[..n], &mut or1[..n], &mut oi1[..n]);
    for d in 0..n {
        let pr = ar[d] * t0r - ai[d] * t0i;
        let pi = ar[d] * t0i + ai[d] * t0r;
        let qr = br[d] * t1r - bi[d] * t1i;
        let qi = br[d] * t1i + bi[d] * t1r;
        or0[d] = pr + qr;
        oi0[d] = pi + qi;
        let (dr, di) = (pr - qr, pi - qi);
        or1[d] = dr * w8r - di * w8i;
        oi1[d] = dr * w8i + di * w8r;
    }
}

/// Splits an `[8][lp]` buffer into its rows.
#[inline(always)]
fn rows8(b: &mut [f32], lp: usize) -> [&mut [f32]; 8] {
    let (r0, b) = b.split_at_mut(lp);
    let (r1, b) = b.split_at_mut(lp);
    let (r2, b) = b.split_at_mut(lp);
    let (r3, b) = b.split_at_mut(lp);
    let (r4, b) = b.split_at_mut(lp);
    let (r5, b) = b.split_at_mut(lp);
    let (r6, b) = b.split_at_mut(lp);
    let (r7, _) = b.split_at_mut(lp);
    [r0, r1, r2, r3, r4, r5, r6, r7]
}

/// Pruned 8 → A azimuth DFT: for each range bin and `m1 < A/8`, twiddle by `W_A^(a·m1)` and an
/// 8-point radix-2 DIF DFT across antennas; every step is a loop over Doppler bins.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn azimuth_fast_impl<const AVX2: bool>(
    g: &Geometry,
    xr: &[f32],
    xi: &[f32],
    tw: &[(f32, f32)],
    rows: &[u32],
    scratch: AzScratch<'_>,
    out: &mut [MaybeUninit<C32>],
    power: Option<&mut [f32]>,
) {
    const R: f32 = std::f32::consts::FRAC_1_SQRT_2;
    const W8: [(f32, f32); 4] = [(1.0, 0.0), (R, -R), (0.0, -1.0), (-R, -R)];
    let (a, l, lp) = (g.a, g.l, g.l_pad);
    let q = a / 8;
    if scratch.sr.len() < 8 * lp || scratch.si.len() < 8 * lp || tw.len() < 8 * q || rows.len() < a
    {
        return; // unreachable: sized in `new`
    }
    if scratch.ob.len() < 8 * l {
        return; // unreachable: sized in `new`
    }
    let mut sr = rows8(scratch.sr, lp);
    let mut si = rows8(scratch.si, lp);
    let ob = scratch.ob;
    let stream = scratch.stream;
    let mut power_rows = power.map(|p| p.chunks_exact_mut(a));
    for ((xk_r, xk_i), cube) in xr
        .chunks_exact(8 * lp)
        .zip(xi.chunks_exact(8 * lp))
        .zip(out.chunks_exact_mut(a * l))
    {
        let mut pw = power_rows.as_mut().and_then(|it| it.next());
        for m1 in 0..q {
            let t = &tw[m1 * 8..m1 * 8 + 8];
            for j in 0..4 {
                let (lo_r, hi_r) = sr.split_at_mut(4);
                let (lo_i, hi_i) = si.split_at_mut(4);
                stage1(
                    (&xk_r[j * lp..(j + 1) * lp], &xk_i[j * lp..(j + 1) * lp]),
                    (
                        &xk_r[(j + 4) * lp..(j + 5) * lp],
                        &xk_i[(j + 4) * lp..(j + 5) * lp],
                    ),
                    (&mut *lo_r[j], &mut *lo_i[j]),
                    (&mut *hi_r[j], &mut *hi_i[j]),
                    t[j],
                    t[j + 4],
                    W8[j],
                );
            }
            // Each half (gi = 0: A rows → even DFT indices, gi = 1: B rows → odd) is a 4-point
            // DFT straight into its 4 output rows: X[2r + gi] = DFT4(s)[r].
            for gi in 0..2 {
                let b = 4 * gi;
                let r: [usize; 4] = std::array::from_fn(|j| rows[m1 + q * (2 * j + gi)] as usize);
                if r.iter().any(|&x| x >= a) {
                    continue; // unreachable: rows < A
                }
                let (ob_r, ob_i) = ob.split_at_mut(4 * l);
                dft4_split(
                    [
                        (&*sr[b], &*si[b]),
                        (&*sr[b + 1], &*si[b + 1]),
                        (&*sr[b + 2], &*si[b + 2]),
                        (&*sr[b + 3], &*si[b + 3]),
                    ],
                    ob_r,
                    ob_i,
                    l,
                );
                if let Some(pw) = pw.as_deref_mut() {
                    // Non-coherent Doppler integration of the four staged rows (still in L1).
                    for (j, &row) in r.iter().enumerate() {
                        if let Some(p) = pw.get_mut(row) {
                            let (re, im) = (&ob[j * l..(j + 1) * l], &ob[(4 + j) * l..(5 + j) * l]);
                            *p = if AVX2 {
                                #[cfg(target_arch = "x86_64")]
                                // SAFETY: `AVX2 = true` is only instantiated by the AVX2 and
                                // AVX-512 kernels, which run only on CPUs with AVX2 and FMA.
                                unsafe {
                                    sum_squares2_avx2(re, im)
                                }
                                #[cfg(not(target_arch = "x86_64"))]
                                sum_squares2(re, im)
                            } else {
                                sum_squares2(re, im)
                            };
                        }
                    }
                }
                let base = cube.as_mut_ptr();
                for (j, &row) in r.iter().enumerate() {
                    // SAFETY: row < A (checked above) so `row·l .. row·l + l` lies inside `cube`
                    // (A·L elements); the staged rows are a separate buffer.
                    unsafe {
                        stream_row(
                            base.add(row * l),
                            &ob[j * l..(j + 1) * l],
                            &ob[(4 + j) * l..(5 + j) * l],
                            stream,
                        )
                    };
                }
            }
        }
    }
}

/// `Σ re[d]² + im[d]²` of one split row (16 independent lanes so it vectorises; the
/// summation order is fixed, so every kernel gives the same value).
#[inline(always)]
fn sum_squares2(re: &[f32], im: &[f32]) -> f32 {
    let mut acc = [0f32; 16];
    let (cr, ci) = (re.chunks_exact(16), im.chunks_exact(16));
    let (rr, ri) = (cr.remainder(), ci.remainder());
    for (a, b) in cr.zip(ci) {
        for i in 0..16 {
            acc[i] += a[i] * a[i] + b[i] * b[i];
        }
    }
    // Pairwise (tree) reduction: 4 dependent vector steps instead of 8 dependent scalar adds.
    for i in 0..8 {
        acc[i] += acc[i + 8];
    }
    for i in 0..4 {
        acc[i] += acc[i + 4];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (a, b) in rr.iter().zip(ri) {
        s += a * a + b * b;
    }
    s
}

/// [`sum_squares2`] with 256-bit vectors, the same operations in the same order (two 8-lane
/// accumulators = the 16 lanes, no FMA), so it returns the same bits.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn sum_squares2_avx2(re: &[f32], im: &[f32]) -> f32 {
    use std::arch::x86_64::{
        __m256, _mm_add_ps, _mm_add_ss, _mm_cvtss_f32, _mm_movehl_ps, _mm_shuffle_ps,
        _mm256_add_ps, _mm256_castps256_ps128, _mm256_extractf128_ps, _mm256_loadu_ps,
        _mm256_mul_ps, _mm256_setzero_ps,
    };
    let n = re.len().min(im.len());
    let full = n / 16 * 16;
    let (mut lo, mut hi): (__m256, __m256) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    let (pr, pi) = (re.as_ptr(), im.as_ptr());
    let mut c = 0;
    while c < full {
        // SAFETY: c + 16 ≤ full ≤ n, so every load reads inside `re` and `im`.
        unsafe {
            let (a0, a1) = (_mm256_loadu_ps(pr.add(c)), _mm256_loadu_ps(pr.add(c + 8)));
            let (b0, b1) = (_mm256_loadu_ps(pi.add(c)), _mm256_loadu_ps(pi.add(c + 8)));
            lo = _mm256_add_ps(
                lo,
                _mm256_add_ps(_mm256_mul_ps(a0, a0), _mm256_mul_ps(b0, b0)),
            );
            hi = _mm256_add_ps(
                hi,
                _mm256_add_ps(_mm256_mul_ps(a1, a1), _mm256_mul_ps(b1, b1)),
            );
        }
        c += 16;
    }
    // acc[i] += acc[i + 8]; acc[i] += acc[i + 4]; (acc0 + acc2) + (acc1 + acc3)
    let v8 = _mm256_add_ps(lo, hi);
    let v4 = _mm_add_ps(_mm256_castps256_ps128(v8), _mm256_extractf128_ps::<1>(v8));
    let v2 = _mm_add_ps(v4, _mm_movehl_ps(v4, v4)); // [a0 + a2, a1 + a3, ..]
    let mut s = _mm_cvtss_f32(_mm_add_ss(v2, _mm_shuffle_ps::<0b01>(v2, v2)));
    for d in full..n {
        s += re[d] * re[d] + im[d] * im[d];
    }
    s
}

/// Forward 4-point DFT of four split rows into four split output rows.
#[inline(always)]
fn dft4_split(s: [(&[f32], &[f32]); 4], o_re: &mut [f32], o_im: &mut [f32], n: usize) {
    let (o0r, rest) = o_re.split_at_mut(n);
    let (o1r, rest) = rest.split_at_mut(n);
    let (o2r, o3r) = rest.split_at_mut(n);
    let (o0i, rest) = o_im.split_at_mut(n);
    let (o1i, rest) = rest.split_at_mut(n);
    let (o2i, o3i) = rest.split_at_mut(n);
    let (o3r, o3i) = (&mut o3r[..n], &mut o3i[..n]);
    let (r0, i0) = (&s[0].0[..n], &s[0].1[..n]);
    let (r1, i1) = (&s[1].0[..n], &s[1].1[..n]);
    let (r2, i2) = (&s[2].0[..n], &s[2].1[..n]);
    let (r3, i3) = (&s[3].0[..n], &s[3].1[..n]);
    for d in 0..n {
        let (t0r, t0i) = (r0[d] + r2[d], i0[d] + i2[d]);
        let (t1r, t1i) = (r0[d] - r2[d], i0[d] - i2[d]);
        let (t2r, t2i) = (r1[d] + r3[d], i1[d] + i3[d]);
        // (s1 − s3)·(−j)
        let (t3r, t3i) = (i1[d] - i3[d], r3[d] - r1[d]);
        o0r[d] = t0r + t2r;
        o0i[d] = t0i + t2i;
        o1r[d] = t1r + t3r;
        o1i[d] = t1i + t3i;
        o2r[d] = t0r - t2r;
        o2i[d] = t0i - t2i;
        o3r[d] = t1r - t3r;
        o3i[d] = t1i - t3i;
    }
}

#[allow(clippy::too_many_arguments)]
fn azimuth_fast_portable(
    g: &Geometry,
    xr: &[f32],
    xi: &[f32],
    tw: &[(f32, f32)],
    rows: &[u32],
    scratch: AzScratch<'_>,
    out: &mut [MaybeUninit<C32>],
    power: Option<&mut [f32]>,
) {
    azimuth_fast_impl::<false>(g, xr, xi, tw, rows, scratch, out, power);
}

/// The same kernel compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn azimuth_fast_avx2(
    g: &Geometry,
    xr: &[f32],
    xi: &[f32],
    tw: &[(f32, f32)],
    rows: &[u32],
    scratch: AzScratch<'_>,
    out: &mut [MaybeUninit<C32>],
    power: Option<&mut [f32]>,
) {
    azimuth_fast_impl::<true>(g, xr, xi, tw, rows, scratch, out, power);
}

/// The same kernel compiled for AVX-512 (F, VL) + FMA.
///
/// # Safety
/// The CPU must support AVX-512F, AVX-512VL and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn azimuth_fast_avx512(
    g: &Geometry,
    xr: &[f32],
    xi: &[f32],
    tw: &[(f32, f32)],
    rows: &[u32],
    scratch: AzScratch<'_>,
    out: &mut [MaybeUninit<C32>],
    power: Option<&mut [f32]>,
) {
    azimuth_fast_impl::<true>(g, xr, xi, tw, rows, scratch, out, power);
}

/// Any antenna count / azimuth size: direct sum with the shift folded into `f[i][a]`.
fn azimuth_generic(
    g: &Geometry,
    xr: &[f32],
    xi: &[f32],
    f: &[(f32, f32)],
    scratch: AzScratch<'_>,
    out: &mut [MaybeUninit<C32>],
    mut power: Option<&mut [f32]>,
) {
    let (a, l, lp, m) = (g.a, g.l, g.l_pad, g.m);
    let ranges = xr.len() / (m * lp);
    let (acc_r, acc_i) = (&mut scratch.sr[..lp], &mut scratch.si[..lp]);
    for k in 0..ranges {
        let base = k * m * lp;
        for i in 0..a {
            acc_r.fill(0.0);
            acc_i.fill(0.0);
            for ai in 0..m {
                let (wr, wi) = f[i * m + ai];
                let (x_r, x_i) = (
                    &xr[base + ai * lp..base + (ai + 1) * lp],
                    &xi[base + ai * lp..base + (ai + 1) * lp],
                );
                for d in 0..lp {
                    acc_r[d] += x_r[d] * wr - x_i[d] * wi;
                    acc_i[d] += x_r[d] * wi + x_i[d] * wr;
                }
            }
            write_row(out, k * a + i, l, acc_r, acc_i);
            if let Some(p) = power.as_deref_mut().and_then(|p| p.get_mut(k * a + i)) {
                *p = sum_squares2(&acc_r[..l], &acc_i[..l]);
            }
        }
    }
}

/// A deterministic pseudo-random ADC frame of `len` samples spanning the 12-bit range (a linear
/// congruential generator, seed 1): the input of the FFT benchmarks and profiling examples.
/// Allocates; not for the frame path.
pub fn test_frame(len: usize) -> Vec<CI16> {
    let mut s = 1u32;
    (0..len)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            CI16 {
                re: (s >> 20) as i16 - 2048,
                im: (s >> 8 & 0xfff) as i16 - 2048,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hann_matches_numpy() {
        // numpy.hanning(5) = [0, 0.5, 1, 0.5, 0]
        let w = Window::Hann.coefficients(5);
        let e = [0.0, 0.5, 1.0, 0.5, 0.0];
        for (a, b) in w.iter().zip(e) {
            assert!((a - b).abs() < 1e-7);
        }
        assert_eq!(Window::Hann.coefficients(1), vec![1.0]);
        assert_eq!(Window::None.coefficients(3), vec![1.0; 3]);
    }

    fn tiny_cfg() -> RadarConfig {
        RadarConfig::parse(
            "channelCfg 15 5 0\nadcCfg 2 1\nprofileCfg 0 77 7 6 35 0 0 30 1 16 10000 0 0 30\n\
             chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nframeCfg 0 1 8 0 33.333 1 0\n",
            "tiny.cfg",
        )
        .unwrap()
    }

    #[test]
    fn fused_power_is_the_doppler_sum_of_the_same_cube() {
        let cfg = tiny_cfg();
        // 16 bins: fast path (8 antennas, A multiple of 8); 20: generic path.
        for azimuth_bins in [16, 20] {
            let opts = FftOptions {
                azimuth_bins,
                ..FftOptions::default()
            };
            let mut fft = RadFft::new(&cfg, opts).unwrap();
            let adc: Vec<CI16> = (0..cfg.adc_frame_len())
                .map(|i| CI16 {
                    re: ((i * 7919) % 4001) as i16 - 2000,
                    im: ((i * 104_729) % 3001) as i16 - 1500,
                })
                .collect();
            let mut plain = vec![C32::default(); fft.output_len()];
            fft.process_into(&adc, &mut plain).unwrap();
            let mut cube = vec![C32::default(); fft.output_len()];
            let mut power = vec![-1.0f32; fft.power_len()];
            fft.process_with_power_into(&adc, &mut cube, &mut power)
                .unwrap();
            assert_eq!(cube, plain, "A = {azimuth_bins}: the cube is unchanged");
            let l = fft.header_template().doppler_bins as usize;
            for (i, &p) in power.iter().enumerate() {
                let want: f64 = cube[i * l..(i + 1) * l]
                    .iter()
                    .map(|c| c.norm_sqr() as f64)
                    .sum();
                assert!(
                    (p as f64 - want).abs() <= 1e-5 * want.max(1e-3),
                    "A = {azimuth_bins}, cell {i}: {p} vs {want}"
                );
            }
            let mut short = vec![0.0f32; fft.power_len() - 1];
            assert_eq!(
                fft.process_with_power_into(&adc, &mut cube, &mut short),
                Err(RadFftError::PowerLength {
                    got: fft.power_len() - 1,
                    expected: fft.power_len()
                })
            );
        }
    }

    #[test]
    fn power_sums_agree_bit_for_bit_across_kernels() {
        let v: Vec<f32> = (0..203)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.37)
            .collect();
        for n in [0, 5, 16, 64, 100] {
            let (re, im) = (&v[..n], &v[100..100 + n]);
            let portable = sum_squares2(re, im);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present (checked just above).
                let avx2 = unsafe { sum_squares2_avx2(re, im) };
                assert_eq!(portable.to_bits(), avx2.to_bits(), "n = {n}");
            }
            let exact: f64 = re.iter().chain(im).map(|&x| x as f64 * x as f64).sum();
            assert!(
                (portable as f64 - exact).abs() <= 1e-5 * exact.max(1.0),
                "n = {n}"
            );
        }
    }

    #[test]
    fn options_parse_with_defaults_and_reject_unknown() {
        let o: FftOptions =
            toml::from_str("clutter_removal = true\nrange_window = \"none\"").unwrap();
        assert!(o.clutter_removal);
        assert_eq!(o.range_window, Window::None);
        assert_eq!(o.azimuth_bins, 256);
        assert!(toml::from_str::<FftOptions>("azimuth_binz = 4").is_err());
    }

    #[test]
    fn options_load_through_rcmot_config() {
        let e = FftOptions::parse("\nazimuth_binz = 4", "fft.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("fft.toml:2:1: unknown field `azimuth_binz`"),
            "{e}"
        );
        let e = FftOptions::parse("azimuth_bins = 100000000", "fft.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "fft.toml: azimuth_bins: must be in 1..=4096, got 100000000"
        );
        assert_eq!(
            FftOptions::load_or_default(None).unwrap(),
            FftOptions::default()
        );
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("fft.toml");
        std::fs::write(&p, "azimuth_bins = 64\n").unwrap();
        assert_eq!(
            FftOptions::load_or_default(Some(&p)).unwrap().azimuth_bins,
            64
        );
        assert!(FftOptions::load(&d.path().join("none.toml")).is_err());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000),
        ))]
        /// Arbitrary text and arbitrary values of each key: an error or options that validate.
        #[test]
        fn options_parse_never_panics(
            text in "(?s).{0,120}",
            key in proptest::sample::select(vec!["azimuth_bins", "range_window", "doppler_window", "clutter_removal"]),
            value in "[-0-9a-z\\.\"]{0,24}",
        ) {
            for t in [text.clone(), format!("{key} = {value}\n")] {
                if let Ok(o) = FftOptions::parse(&t, "fuzz.toml") {
                    proptest::prop_assert!((1..=MAX_AZIMUTH_BINS).contains(&o.azimuth_bins));
                }
            }
        }
    }
}
