//! Simulator radar physics checked through the real RAD FFT (`rcmot_radar_fft`): bin positions
//! of point targets (range, azimuth, Doppler, with the TDM-MIMO Doppler–angle coupling), angular
//! resolution, and the radar equation.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rcmot_radar::RadarConfig;
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_sim::live::DEFAULT_RADAR_CFG;
use rcmot_sim::{RadarSynth, Scatterer};
use shm_types::{C32, CI16, RadCubeHeader};

struct Rig {
    cfg: RadarConfig,
    fft: RadFft,
    hdr: RadCubeHeader,
    adc: Vec<CI16>,
    rad: Vec<C32>,
}

impl Rig {
    fn new() -> Self {
        Self::with(FftOptions::default())
    }

    fn with(opts: FftOptions) -> Self {
        let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
        let fft = RadFft::new(&cfg, opts).unwrap();
        let hdr = fft.header_template();
        let adc = vec![CI16::default(); cfg.adc_frame_len()];
        let rad = vec![C32::default(); fft.output_len()];
        Self {
            cfg,
            fft,
            hdr,
            adc,
            rad,
        }
    }

    /// Renders the scatterers (no noise) and runs the FFT.
    fn run(&mut self, scatterers: &[Scatterer], amplitude: f64) {
        let mut synth = RadarSynth::new(&self.cfg, amplitude, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let st = synth.render(scatterers, &mut rng, &mut self.adc).unwrap();
        assert_eq!(st.saturated, 0, "test signal must not clip");
        self.fft.process_into(&self.adc, &mut self.rad).unwrap();
    }

    fn peak(&self) -> (usize, usize, usize, f32) {
        let (i, v) = self
            .rad
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.norm_sqr().total_cmp(&b.1.norm_sqr()))
            .unwrap();
        let d = self.hdr.doppler_bins as usize;
        let a = self.hdr.azimuth_bins as usize;
        (i / (a * d), (i / d) % a, i % d, v.norm_sqr())
    }

    fn range_of_bin(&self, k: f64) -> f64 {
        k * self.hdr.range_resolution_m as f64
    }
}

fn az_for_bin(m: f64, a: f64) -> f64 {
    (2.0 * (m - a / 2.0) / a).asin()
}

fn near(got: usize, want: f64, tol: f64) -> bool {
    (got as f64 - want).abs() <= tol
}

#[test]
fn static_point_target_lands_in_expected_bins() {
    let mut rig = Rig::new();
    let a = rig.hdr.azimuth_bins as f64;
    for (k, m) in [(50.0, 160.0), (120.0, 96.0), (20.0, 128.0), (200.0, 180.0)] {
        let r = rig.range_of_bin(k);
        rig.run(&[Scatterer::point(r, az_for_bin(m, a), 0.0, 1.0)], 200.0);
        let (pk, pm, pd, _) = rig.peak();
        assert!(near(pk, k, 1.0), "range bin {pk}, want {k}");
        assert!(
            near(pm, m, 1.0),
            "azimuth bin {pm}, want {m} (x > 0 must be above A/2)"
        );
        assert_eq!(
            pd,
            rig.hdr.doppler_bins as usize / 2,
            "static target at zero Doppler"
        );
    }
}

/// Azimuth bin where the TDM-coupled array response of a target at `sin_theta` moving at `v`
/// peaks: element a (slot s) carries the extra phase 4π·v·s·T_slot/λ.
fn predicted_azimuth_bin(cfg: &RadarConfig, sin_theta: f64, v: f64, a_bins: usize) -> f64 {
    let mut best = (0usize, 0.0f64);
    for m in 0..a_bins {
        let s = 2.0 * (m as f64 - a_bins as f64 / 2.0) / a_bins as f64;
        let (mut re, mut im) = (0.0, 0.0);
        for va in &cfg.virtual_azimuth {
            let p = va.position.x - cfg.virtual_azimuth[0].position.x;
            let ph = std::f64::consts::PI * p * (sin_theta - s)
                + 4.0 * std::f64::consts::PI * v * va.tx_slot as f64 * cfg.chirp_slot_s
                    / cfg.wavelength_m;
            re += ph.cos();
            im += ph.sin();
        }
        let p = re * re + im * im;
        if p > best.1 {
            best = (m, p);
        }
    }
    best.0 as f64
}

#[test]
fn moving_point_target_doppler_sign_and_tdm_coupling() {
    let mut rig = Rig::new();
    let dv = rig.hdr.velocity_resolution_mps as f64;
    let half_d = rig.hdr.doppler_bins as f64 / 2.0;
    let a_bins = rig.hdr.azimuth_bins as usize;
    for (k, dbins, m) in [
        (40.0, 10.0, 128.0),
        (80.0, -12.0, 150.0),
        (60.0, 25.0, 100.0),
    ] {
        let v = dbins * dv;
        let az = az_for_bin(m, a_bins as f64);
        rig.run(&[Scatterer::point(rig.range_of_bin(k), az, v, 1.0)], 200.0);
        let (pk, pm, pd, _) = rig.peak();
        assert!(near(pk, k, 1.0), "range bin {pk}, want {k}");
        assert!(
            near(pd, half_d + dbins, 1.0),
            "Doppler bin {pd}, want {} (receding above D/2)",
            half_d + dbins
        );
        let want_m = predicted_azimuth_bin(&rig.cfg, az.sin(), v, a_bins);
        assert!(
            near(pm, want_m, 1.0),
            "azimuth bin {pm}, want {want_m} (TDM-coupled)"
        );
        // The coupling is real: the peak moved away from the static position for these speeds.
        assert!(
            (want_m - m).abs() >= 1.0,
            "coupling too small to test at v = {v}"
        );
    }
}

/// `doppler_compensation` undoes the coupling: a moving target peaks where a static one at
/// its azimuth does, for both signs of velocity and up to the maximum unambiguous velocity, and
/// the cube says it was applied.
#[test]
fn doppler_compensation_puts_moving_targets_at_their_azimuth() {
    let opts = FftOptions {
        doppler_compensation: true,
        ..FftOptions::default()
    };
    let mut rig = Rig::with(opts);
    assert_ne!(
        rig.hdr.flags & RadCubeHeader::FLAG_DOPPLER_COMPENSATED,
        0,
        "flag set"
    );
    let dv = rig.hdr.velocity_resolution_mps as f64;
    let half_d = rig.hdr.doppler_bins as f64 / 2.0;
    let a_bins = rig.hdr.azimuth_bins as usize;
    let mut plain = Rig::new();
    assert_eq!(plain.hdr.flags & RadCubeHeader::FLAG_DOPPLER_COMPENSATED, 0);
    for (k, dbins, m) in [
        (40.0, 10.0, 128.0),
        (80.0, -12.0, 150.0),
        (60.0, 25.0, 100.0),
        (70.0, -30.0, 170.0),
        (50.0, 31.0, 90.0),
    ] {
        let v = dbins * dv;
        let az = az_for_bin(m, a_bins as f64);
        let target = [Scatterer::point(rig.range_of_bin(k), az, v, 1.0)];
        rig.run(&target, 200.0);
        let (pk, pm, pd, _) = rig.peak();
        assert!(near(pk, k, 1.0), "range bin {pk}, want {k}");
        assert!(near(pd, half_d + dbins, 1.0), "Doppler bin {pd}");
        assert!(
            near(pm, m, 1.0),
            "azimuth bin {pm}, want {m} (compensated) at v = {v:.2} m/s"
        );
        // Without the option the same target peaks elsewhere (the test sees the difference).
        plain.run(&target, 200.0);
        let (_, pm_plain, _, _) = plain.peak();
        assert!(
            !near(pm_plain, m, 1.0),
            "uncompensated peak {pm_plain} already at {m} for v = {v:.2}"
        );
    }
}

/// The detector's TDM refiner (`[tdm] refine`) recovers what the Doppler bin cannot: targets
/// beyond ±v_max get their true velocity (the alias whose slot phases line the two array halves
/// up) and their true azimuth, from cubes with and without `doppler_compensation`; slow targets
/// keep alias 0.
#[test]
fn tdm_refiner_recovers_velocity_beyond_vmax_and_azimuth() {
    use rcmot_radar_detect::tdm::{TdmConfig, TdmRefiner};
    for compensated in [false, true] {
        let mut rig = Rig::with(FftOptions {
            doppler_compensation: compensated,
            ..FftOptions::default()
        });
        let h = rig.hdr;
        let cfg = TdmConfig {
            refine: true,
            ..TdmConfig::default()
        };
        let refiner = TdmRefiner::new(&h, &cfg).expect("the FFT writes a TDM layout");
        let period = h.velocity_period_mps() as f64;
        let dv = h.velocity_resolution_mps as f64;
        let a_bins = h.azimuth_bins as f64;
        assert!(
            (period - 2.0 * 7.68).abs() < 0.05,
            "default profile: v_max 7.68 m/s"
        );
        for (k, v, m, alias) in [
            (40.0, 9.1, 128.0, 1),
            (80.0, -10.3, 150.0, -1),
            (60.0, 12.6, 100.0, 1),
            (70.0, -14.0, 170.0, -1),
            (50.0, 3.1, 140.0, 0),
            (90.0, -6.2, 110.0, 0),
        ] {
            let az = az_for_bin(m, a_bins);
            rig.run(&[Scatterer::point(rig.range_of_bin(k), az, v, 1.0)], 200.0);
            let (pk, _, pd, _) = rig.peak();
            let v0 = h.velocity_mps(pd as f32);
            assert!(
                ((v0 as f64 - v) - alias as f64 * -period).abs() < dv,
                "bin velocity {v0} is {v} aliased {alias} times"
            );
            let r = refiner
                .refine(&h, &rig.rad, pk, pd, v0)
                .expect("a target gives samples");
            let ctx = format!("v = {v}, compensated = {compensated}: {r:?}");
            assert_eq!(r.alias, alias, "{ctx}");
            assert!((r.velocity_mps as f64 - v).abs() < dv, "{ctx}");
            assert!(
                (r.azimuth_bin as f64 - m).abs() <= 1.0,
                "azimuth bin, want {m}: {ctx}"
            );
        }
    }
}

/// Local maxima of the azimuth profile at (range k, Doppler d) within 6 dB of its maximum.
fn azimuth_peaks(rig: &Rig, k: usize, d: usize) -> usize {
    let a = rig.hdr.azimuth_bins as usize;
    let prof: Vec<f32> = (0..a)
        .map(|m| rig.rad[rig.hdr.index(k, m, d)].norm_sqr())
        .collect();
    let max = prof.iter().cloned().fold(0.0f32, f32::max);
    (1..a - 1)
        .filter(|&m| prof[m] > prof[m - 1] && prof[m] >= prof[m + 1] && prof[m] > max / 4.0)
        .count()
}

#[test]
fn angular_resolution_merges_close_targets_and_separates_far_ones() {
    let mut rig = Rig::new();
    let r = rig.range_of_bin(60.0);
    let d0 = rig.hdr.doppler_bins as usize / 2;
    // Rayleigh resolution of the 8-element λ/2 array: Δsinθ = 2/8 = 0.25.
    let close = [
        Scatterer::point(r, 0.04f64.asin(), 0.0, 1.0),
        Scatterer::point(r, (-0.04f64).asin(), 0.0, 1.0),
    ];
    rig.run(&close, 150.0);
    assert_eq!(azimuth_peaks(&rig, 60, d0), 1, "Δsinθ = 0.08 must merge");
    let far = [
        Scatterer::point(r, 0.3f64.asin(), 0.0, 1.0),
        Scatterer::point(r, (-0.3f64).asin(), 0.0, 1.0),
    ];
    rig.run(&far, 150.0);
    assert_eq!(azimuth_peaks(&rig, 60, d0), 2, "Δsinθ = 0.6 must separate");
}

#[test]
fn received_power_follows_the_radar_equation() {
    let mut rig = Rig::new();
    let mut power = Vec::new();
    for k in [25.0, 50.0, 100.0] {
        rig.run(
            &[Scatterer::point(rig.range_of_bin(k), 0.0, 0.0, 1.0)],
            300.0,
        );
        let (pk, _, _, p) = rig.peak();
        assert!(near(pk, k, 0.0));
        power.push(p as f64);
    }
    // Power ∝ 1/R⁴: doubling the range costs 10·log10(16) = 12.04 dB.
    for w in power.windows(2) {
        let db = 10.0 * (w[0] / w[1]).log10();
        assert!((db - 12.04).abs() < 0.3, "{db:.2} dB per range doubling");
    }
    // And ∝ σ: 4× the RCS is +6.02 dB.
    rig.run(
        &[Scatterer::point(rig.range_of_bin(50.0), 0.0, 0.0, 4.0)],
        300.0,
    );
    let db = 10.0 * (rig.peak().3 as f64 / power[1]).log10();
    assert!((db - 6.02).abs() < 0.3, "{db:.2} dB for 4× RCS");
}

#[test]
fn quantisation_saturates_instead_of_wrapping() {
    let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut synth = RadarSynth::new(&cfg, 1e6, 0.0);
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let st = synth
        .render(&[Scatterer::point(5.0, 0.0, 0.0, 1.0)], &mut rng, &mut adc)
        .unwrap();
    assert!(st.saturated > 0);
    assert!(adc.iter().any(|s| s.re == i16::MAX || s.re == i16::MIN));
    // Wrong buffer length is an error, not a panic.
    assert!(synth.render(&[], &mut rng, &mut adc[1..]).is_err());
}
