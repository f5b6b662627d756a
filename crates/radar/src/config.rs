//! TI mmWave SDK CLI `.cfg` parsing and every quantity derived from it.
//!
//! ```
//! let cfg = rcmot_radar::RadarConfig::parse(
//!     "channelCfg 15 5 0\nadcCfg 2 1\nadcbufCfg -1 0 1 1 1\n\
//!      profileCfg 0 77 7 6 35 0 0 30 1 256 10000 0 0 30\n\
//!      chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\n\
//!      frameCfg 0 1 64 0 33.333 1 0\n",
//!     "inline.cfg",
//! ).unwrap();
//! assert_eq!(cfg.num_azimuth_antennas(), 8);
//! assert!((cfg.range_resolution_m - 0.1953).abs() < 1e-3);
//! ```

use std::path::Path;

/// Speed of light in m/s.
pub const SPEED_OF_LIGHT_MPS: f64 = 299_792_458.0;

/// Errors of [`RadarConfig::parse`] / [`RadarConfig::from_file`].
#[derive(Debug, thiserror::Error)]
pub enum RadarConfigError {
    /// The file could not be read.
    #[error("cannot read radar config {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A field of a command is not a number of the expected kind.
    #[error(
        "{origin}:{line}: `{command}` field {index} ({field}): cannot parse {value:?} as {expected}"
    )]
    BadField {
        /// File name or other origin label.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// The CLI command.
        command: String,
        /// 1-based field index after the command.
        index: usize,
        /// Field name as in the mmWave SDK user guide.
        field: &'static str,
        /// The text found.
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// A command has fewer fields than it needs.
    #[error("{origin}:{line}: `{command}` needs {needed} fields, found {found}")]
    TooFewFields {
        /// File name or other origin label.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// The CLI command.
        command: String,
        /// Fields needed.
        needed: usize,
        /// Fields found.
        found: usize,
    },
    /// A required command does not appear in the file.
    #[error("{origin}: missing required command `{command}`")]
    Missing {
        /// File name or other origin label.
        origin: String,
        /// The command.
        command: &'static str,
    },
    /// A command that may appear once appears again (`profileCfg`: the same profile id).
    #[error("{origin}:{line}: duplicate `{command}` (first at line {first_line})")]
    Duplicate {
        /// File name or other origin label.
        origin: String,
        /// 1-based line number of the repetition.
        line: usize,
        /// The command.
        command: String,
        /// Line of the first one.
        first_line: usize,
    },
    /// A tensor the configuration implies exceeds the ceiling.
    #[error(
        "{origin}: the {what} of this profile has {bytes} bytes, above the ceiling of {limit} bytes          (profileCfg.numAdcSamples × frameCfg.numLoops × chirps; raise {MAX_TENSOR_ENV} (MiB) if intended)"
    )]
    TooLarge {
        /// File name or other origin label.
        origin: String,
        /// Which tensor (`ADC frame`, `RAD cube`).
        what: &'static str,
        /// Its size.
        bytes: u64,
        /// The ceiling.
        limit: u64,
    },
    /// The values parse but describe an unsupported or inconsistent configuration.
    #[error("{origin}:{line}: {field}: {reason}")]
    Invalid {
        /// File name or other origin label.
        origin: String,
        /// 1-based line number of the offending command (0 if it concerns several).
        line: usize,
        /// The field concerned, `command.field`.
        field: &'static str,
        /// Why it is rejected.
        reason: String,
    },
}

/// `profileCfg` values (one profile; rcmot uses profile 0 / the one chirps refer to).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Profile id.
    pub id: u32,
    /// Chirp start frequency, GHz.
    pub start_freq_ghz: f64,
    /// Idle time between chirps, µs.
    pub idle_time_us: f64,
    /// ADC start time after ramp start, µs.
    pub adc_start_time_us: f64,
    /// Ramp end time, µs.
    pub ramp_end_time_us: f64,
    /// Frequency slope, MHz/µs.
    pub freq_slope_mhz_per_us: f64,
    /// TX start time, µs.
    pub tx_start_time_us: f64,
    /// Complex ADC samples per chirp.
    pub num_adc_samples: u32,
    /// ADC sample rate, ksps.
    pub sample_rate_ksps: f64,
    /// RX gain, dB.
    pub rx_gain_db: f64,
}

/// Position of an antenna element in half-wavelength units (x to the right, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementPosition {
    /// Horizontal position, λ/2 units.
    pub x: f64,
    /// Vertical position, λ/2 units.
    pub z: f64,
}

/// Physical antenna layout of the board.
#[derive(Debug, Clone, PartialEq)]
pub struct AntennaLayout {
    /// Position of each TX antenna, indexed by TX number (bit of `txChannelEn`).
    pub tx: Vec<ElementPosition>,
    /// Position of each RX antenna, indexed by RX number (bit of `rxChannelEn`).
    pub rx: Vec<ElementPosition>,
}

impl AntennaLayout {
    /// AWR1843BOOST: RX0..3 at x = 0,1,2,3; TX0 at x = 0, TX1 at x = 2 elevated by λ/2,
    /// TX2 at x = 4 (all in λ/2 units). Virtual array: TX0·RX0..3, TX2·RX0..3 form an 8-element
    /// uniform azimuth array; TX1·RX0..3 is the elevated row.
    pub fn awr1843boost() -> Self {
        let p = |x, z| ElementPosition { x, z };
        Self {
            tx: vec![p(0.0, 0.0), p(2.0, 1.0), p(4.0, 0.0)],
            rx: vec![p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0), p(3.0, 0.0)],
        }
    }
}

/// One element of the virtual (MIMO) array.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualAntenna {
    /// Chirp slot within a loop (index into [`RadarConfig::tx_order`]).
    pub tx_slot: usize,
    /// TX antenna number.
    pub tx: usize,
    /// Index of the RX among the enabled RX channels (its position in the ADC data).
    pub rx_index: usize,
    /// RX antenna number.
    pub rx: usize,
    /// Virtual position (TX + RX), λ/2 units.
    pub position: ElementPosition,
}

/// A parsed radar configuration with all derived quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct RadarConfig {
    /// Where it came from (file path or label), for messages.
    pub origin: String,
    /// The CLI text it was parsed from (written verbatim into recordings).
    pub text: String,
    /// Enabled RX antenna numbers, ascending (ADC data order).
    pub rx_enabled: Vec<usize>,
    /// Enabled TX antenna numbers, ascending.
    pub tx_enabled: Vec<usize>,
    /// ADC bits (12, 14 or 16).
    pub adc_bits: u32,
    /// The profile the chirps use.
    pub profile: Profile,
    /// TX antenna of each chirp slot of one loop, in transmit order.
    pub tx_order: Vec<usize>,
    /// Loops (chirps per TX slot) per frame: the Doppler FFT length.
    pub num_loops: usize,
    /// Frame period, ms.
    pub frame_period_ms: f64,
    /// Frames to capture (0 = infinite).
    pub num_frames: u32,
    /// Board antenna layout (AWR1843BOOST).
    pub layout: AntennaLayout,
    /// Azimuth virtual array: elements on the z = 0 row with unique positions, sorted by x.
    pub virtual_azimuth: Vec<VirtualAntenna>,
    /// Complex samples per chirp.
    pub num_samples: usize,
    /// Chirps per frame (loops × TX slots).
    pub chirps_per_frame: usize,
    /// Sampled bandwidth `slope · N / fs`, Hz.
    pub bandwidth_hz: f64,
    /// Wavelength at the centre of the sampled band, m.
    pub wavelength_m: f64,
    /// Range resolution `c / (2 B)`, m.
    pub range_resolution_m: f64,
    /// Maximum range `N · Δr` (complex sampling), m.
    pub max_range_m: f64,
    /// Time of one chirp slot (idle + ramp end), s.
    pub chirp_slot_s: f64,
    /// Time between chirps of the same TX (one loop), s.
    pub loop_period_s: f64,
    /// Velocity resolution `λ / (2 · L · T_loop)`, m/s.
    pub velocity_resolution_mps: f64,
    /// Maximum unambiguous velocity `λ / (4 · T_loop)`, m/s.
    pub max_velocity_mps: f64,
    /// ADC sample rate, samples/s.
    pub sample_rate_sps: f64,
    /// Chirp slope, Hz/s.
    pub slope_hz_per_s: f64,
    /// Bytes of one raw ADC frame (complex int16).
    pub adc_frame_bytes: usize,
}

/// Hardware and physical limits of the AWR1843 + mmWave SDK CLI that a `.cfg` is checked
/// against (sources in `docs/radar.md`, "Limits of a `.cfg`").
pub mod limits {
    /// Lowest chirp frequency of the 76–81 GHz band, GHz.
    pub const RF_MIN_GHZ: f64 = 76.0;
    /// Highest chirp frequency of the band (start + slope · ramp end time), GHz.
    pub const RF_MAX_GHZ: f64 = 81.0;
    /// Largest frequency slope, MHz/µs.
    pub const MAX_SLOPE_MHZ_PER_US: f64 = 100.0;
    /// Smallest frequency slope: one LSB of `freqSlopeConst` (3.6 GHz · 900 / 2^26 per µs),
    /// MHz/µs.
    pub const MIN_SLOPE_MHZ_PER_US: f64 = 0.048_279;
    /// Largest complex (1x) ADC sample rate, ksps.
    pub const MAX_SAMPLE_RATE_COMPLEX1X_KSPS: f64 = 12_500.0;
    /// Largest complex 2x ADC sample rate, ksps.
    pub const MAX_SAMPLE_RATE_COMPLEX2X_KSPS: f64 = 25_000.0;
    /// Largest complex ADC samples per chirp (a 16 KiB ping half of the 32 KiB ADC buffer
    /// holds 1024 complex int16 samples for each of 4 RX).
    pub const MAX_ADC_SAMPLES: u32 = 1024;
    /// Bytes of one half (ping or pong) of the ADC buffer: samples × RX × 4 must fit.
    pub const ADC_BUFFER_HALF_BYTES: usize = 16 * 1024;
    /// Largest `frameCfg` loop count.
    pub const MAX_LOOPS: u32 = 255;
    /// Largest chirp index of `chirpCfg` / `frameCfg`.
    pub const MAX_CHIRP_INDEX: u32 = 511;
    /// Largest `frameCfg` frame count (0 = infinite).
    pub const MAX_FRAMES: u32 = 65_535;
    /// Largest frame period, ms (2^28 · 5 ns).
    pub const MAX_FRAME_PERIOD_MS: f64 = 1_342.177_28;
    /// Largest idle, ADC start and ramp end time, µs (2^19 · 10 ns).
    pub const MAX_CHIRP_TIME_US: f64 = 5242.87;
    /// Largest profile id.
    pub const MAX_PROFILE_ID: u32 = 3;
}

/// Default ceiling on the bytes of one ADC frame and of one RAD cube ([`RadarLimits`]).
pub const DEFAULT_MAX_TENSOR_BYTES: u64 = 512 << 20;
/// Environment variable that overrides the tensor ceiling, in MiB.
pub const MAX_TENSOR_ENV: &str = "RCMOT_MAX_TENSOR_MIB";
/// Azimuth bins of the default RAD cube (the size check of [`RadarConfig::parse`] uses it).
pub const DEFAULT_AZIMUTH_BINS: usize = 256;

/// Ceilings on what a `.cfg` may make rcmot allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RadarLimits {
    /// Largest ADC frame and RAD cube, bytes.
    pub max_tensor_bytes: u64,
}

impl Default for RadarLimits {
    fn default() -> Self {
        Self {
            max_tensor_bytes: DEFAULT_MAX_TENSOR_BYTES,
        }
    }
}

impl RadarLimits {
    /// The default, or [`MAX_TENSOR_ENV`] (MiB) when set to a positive integer; a malformed
    /// value is ignored with a warning.
    pub fn from_env() -> Self {
        match std::env::var(MAX_TENSOR_ENV) {
            Ok(v) => match v.trim().parse::<u64>() {
                Ok(mib) if mib > 0 => Self {
                    max_tensor_bytes: mib.saturating_mul(1 << 20),
                },
                _ => {
                    tracing::warn!(
                        "{MAX_TENSOR_ENV}={v:?} is not a positive number of MiB; using the default"
                    );
                    Self::default()
                }
            },
            Err(_) => Self::default(),
        }
    }
}

struct Line<'a> {
    number: usize,
    command: &'a str,
    fields: Vec<&'a str>,
}

struct Ctx<'a> {
    origin: &'a str,
}

impl Ctx<'_> {
    fn need(&self, l: &Line<'_>, n: usize) -> Result<(), RadarConfigError> {
        if l.fields.len() < n {
            return Err(RadarConfigError::TooFewFields {
                origin: self.origin.to_string(),
                line: l.number,
                command: l.command.to_string(),
                needed: n,
                found: l.fields.len(),
            });
        }
        Ok(())
    }

    fn bad(
        &self,
        l: &Line<'_>,
        i: usize,
        field: &'static str,
        expected: &'static str,
    ) -> RadarConfigError {
        RadarConfigError::BadField {
            origin: self.origin.to_string(),
            line: l.number,
            command: l.command.to_string(),
            index: i + 1,
            field,
            value: l.fields[i].to_string(),
            expected,
        }
    }

    fn int(&self, l: &Line<'_>, i: usize, field: &'static str) -> Result<i64, RadarConfigError> {
        l.fields[i]
            .parse::<i64>()
            .map_err(|_| self.bad(l, i, field, "an integer"))
    }

    fn uint(&self, l: &Line<'_>, i: usize, field: &'static str) -> Result<u32, RadarConfigError> {
        l.fields[i]
            .parse::<u32>()
            .map_err(|_| self.bad(l, i, field, "a non-negative integer"))
    }

    /// An unsigned field within `lo..=hi`.
    fn uint_in(
        &self,
        l: &Line<'_>,
        i: usize,
        field: &'static str,
        lo: u32,
        hi: u32,
    ) -> Result<u32, RadarConfigError> {
        let v = self.uint(l, i, field)?;
        if !(lo..=hi).contains(&v) {
            return Err(self.invalid(
                l.number,
                field,
                format!("{v} is outside {lo}..={hi} (AWR1843 / mmWave SDK limit)"),
            ));
        }
        Ok(v)
    }

    fn float(&self, l: &Line<'_>, i: usize, field: &'static str) -> Result<f64, RadarConfigError> {
        match l.fields[i].parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.bad(l, i, field, "a finite number")),
        }
    }

    fn invalid(&self, line: usize, field: &'static str, reason: String) -> RadarConfigError {
        RadarConfigError::Invalid {
            origin: self.origin.to_string(),
            line,
            field,
            reason,
        }
    }
}

fn bits(mask: u32) -> Vec<usize> {
    (0..32).filter(|b| mask & (1 << b) != 0).collect()
}

/// `channelCfg <rxChannelEn> <txChannelEn> <cascading>`.
#[derive(Debug, Clone, Copy)]
struct ChannelCmd {
    line: usize,
    rx_mask: u32,
    tx_mask: u32,
}

/// `adcCfg <numADCBits> <adcOutputFmt>`.
#[derive(Debug, Clone, Copy)]
struct AdcCmd {
    line: usize,
    bits: u32,
    /// 1 = complex 1x, 2 = complex 2x.
    format: u32,
}

/// `chirpCfg <startIdx> <endIdx> <profileId> … <txEnable>`.
#[derive(Debug, Clone, Copy)]
struct ChirpCmd {
    line: usize,
    start: u32,
    end: u32,
    profile: u32,
    tx_mask: u32,
}

/// `frameCfg <chirpStartIdx> <chirpEndIdx> <numLoops> <numFrames> <framePeriodicity> …`.
#[derive(Debug, Clone, Copy)]
struct FrameCmd {
    line: usize,
    start: u32,
    end: u32,
    loops: u32,
    frames: u32,
    period_ms: f64,
}

/// The commands of one file, each checked on its own.
#[derive(Default)]
struct Commands {
    channel: Option<ChannelCmd>,
    adc: Option<AdcCmd>,
    adcbuf: Option<usize>,
    profiles: Vec<(usize, Profile)>,
    chirps: Vec<ChirpCmd>,
    frame: Option<FrameCmd>,
}

fn channel_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<ChannelCmd, RadarConfigError> {
    ctx.need(l, 2)?;
    Ok(ChannelCmd {
        line: l.number,
        rx_mask: ctx.uint(l, 0, "rxChannelEn")?,
        tx_mask: ctx.uint(l, 1, "txChannelEn")?,
    })
}

fn adc_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<AdcCmd, RadarConfigError> {
    ctx.need(l, 2)?;
    let b = ctx.uint(l, 0, "numADCBits")?;
    let format = ctx.uint(l, 1, "adcOutputFmt")?;
    if format == 0 {
        return Err(ctx.invalid(
            l.number,
            "adcCfg.adcOutputFmt",
            "real ADC output (0) is not supported; use complex (1 or 2)".into(),
        ));
    }
    if format > 2 {
        return Err(ctx.bad(l, 1, "adcOutputFmt", "1 (complex 1x) or 2 (complex 2x)"));
    }
    let bits = match b {
        0 => 12,
        1 => 14,
        2 => 16,
        _ => return Err(ctx.bad(l, 0, "numADCBits", "0, 1 or 2")),
    };
    Ok(AdcCmd {
        line: l.number,
        bits,
        format,
    })
}

fn adcbuf_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<usize, RadarConfigError> {
    ctx.need(l, 2)?;
    ctx.int(l, 0, "subFrameIdx")?;
    let fmt = ctx.uint(l, 1, "adcOutputFmt")?;
    if fmt != 0 {
        return Err(ctx.invalid(
            l.number,
            "adcbufCfg.adcOutputFmt",
            "real ADC buffer output (1) is not supported; use complex (0)".into(),
        ));
    }
    Ok(l.number)
}

/// A time of the chirp profile in `lo..=MAX_CHIRP_TIME_US` (`lo` exclusive when `positive`).
fn chirp_time(
    ctx: &Ctx<'_>,
    l: &Line<'_>,
    i: usize,
    field: &'static str,
    positive: bool,
) -> Result<f64, RadarConfigError> {
    let v = ctx.float(l, i, field)?;
    let low_ok = if positive { v > 0.0 } else { v >= 0.0 };
    if !low_ok || v > limits::MAX_CHIRP_TIME_US {
        return Err(ctx.invalid(
            l.number,
            field,
            format!(
                "{v} µs is outside {}{} µs",
                if positive { "(0, " } else { "[0, " },
                limits::MAX_CHIRP_TIME_US
            ) + "]",
        ));
    }
    Ok(v)
}

fn profile_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<Profile, RadarConfigError> {
    ctx.need(l, 14)?;
    let p = Profile {
        id: ctx.uint_in(l, 0, "profileCfg.profileId", 0, limits::MAX_PROFILE_ID)?,
        start_freq_ghz: ctx.float(l, 1, "startFreq")?,
        idle_time_us: chirp_time(ctx, l, 2, "profileCfg.idleTime", true)?,
        adc_start_time_us: chirp_time(ctx, l, 3, "profileCfg.adcStartTime", false)?,
        ramp_end_time_us: chirp_time(ctx, l, 4, "profileCfg.rampEndTime", true)?,
        freq_slope_mhz_per_us: ctx.float(l, 7, "freqSlopeConst")?,
        tx_start_time_us: ctx.float(l, 8, "txStartTime")?,
        num_adc_samples: ctx.uint(l, 9, "numAdcSamples")?,
        sample_rate_ksps: ctx.float(l, 10, "digOutSampleRate")?,
        rx_gain_db: ctx.float(l, 13, "rxGain")?,
    };
    let n = p.num_adc_samples;
    if n == 0 {
        return Err(ctx.invalid(l.number, "profileCfg.numAdcSamples", "must be > 0".into()));
    }
    if n > limits::MAX_ADC_SAMPLES || !n.is_multiple_of(2) {
        return Err(ctx.invalid(
            l.number,
            "profileCfg.numAdcSamples",
            format!(
                "{n} must be even and at most {} (AWR1843 ADC buffer; the 2-lane DCA1000 format stores sample pairs)",
                limits::MAX_ADC_SAMPLES
            ),
        ));
    }
    if p.sample_rate_ksps <= 0.0 || p.freq_slope_mhz_per_us <= 0.0 {
        return Err(ctx.invalid(
            l.number,
            "profileCfg.digOutSampleRate/freqSlopeConst",
            "must be > 0".into(),
        ));
    }
    if !(limits::MIN_SLOPE_MHZ_PER_US..=limits::MAX_SLOPE_MHZ_PER_US)
        .contains(&p.freq_slope_mhz_per_us)
    {
        return Err(ctx.invalid(
            l.number,
            "profileCfg.freqSlopeConst",
            format!(
                "{} MHz/µs is outside the AWR1843's {}..={} MHz/µs",
                p.freq_slope_mhz_per_us,
                limits::MIN_SLOPE_MHZ_PER_US,
                limits::MAX_SLOPE_MHZ_PER_US
            ),
        ));
    }
    let f_end = p.start_freq_ghz + p.freq_slope_mhz_per_us * p.ramp_end_time_us * 1e-3;
    if p.start_freq_ghz < limits::RF_MIN_GHZ || f_end > limits::RF_MAX_GHZ {
        return Err(ctx.invalid(
            l.number,
            "profileCfg.startFreq",
            format!(
                "the chirp sweeps {} .. {f_end:.3} GHz, outside the AWR1843's {}–{} GHz band",
                p.start_freq_ghz,
                limits::RF_MIN_GHZ,
                limits::RF_MAX_GHZ
            ),
        ));
    }
    let sampling_us = f64::from(n) / (p.sample_rate_ksps / 1000.0);
    if p.adc_start_time_us + sampling_us > p.ramp_end_time_us + 1e-9 {
        return Err(ctx.invalid(
            l.number,
            "profileCfg.rampEndTime",
            format!(
                "ramp ends at {} µs but sampling runs until {:.2} µs",
                p.ramp_end_time_us,
                p.adc_start_time_us + sampling_us
            ),
        ));
    }
    Ok(p)
}

fn chirp_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<ChirpCmd, RadarConfigError> {
    ctx.need(l, 8)?;
    let c = ChirpCmd {
        line: l.number,
        start: ctx.uint_in(l, 0, "chirpCfg.startIdx", 0, limits::MAX_CHIRP_INDEX)?,
        end: ctx.uint_in(l, 1, "chirpCfg.endIdx", 0, limits::MAX_CHIRP_INDEX)?,
        profile: ctx.uint(l, 2, "profileId")?,
        tx_mask: ctx.uint(l, 7, "txEnable")?,
    };
    if c.end < c.start {
        return Err(ctx.invalid(
            l.number,
            "chirpCfg.endIdx",
            format!("{} < startIdx {}", c.end, c.start),
        ));
    }
    Ok(c)
}

fn frame_cfg(ctx: &Ctx<'_>, l: &Line<'_>) -> Result<FrameCmd, RadarConfigError> {
    ctx.need(l, 5)?;
    let f = FrameCmd {
        line: l.number,
        start: ctx.uint_in(l, 0, "frameCfg.chirpStartIdx", 0, limits::MAX_CHIRP_INDEX)?,
        end: ctx.uint_in(l, 1, "frameCfg.chirpEndIdx", 0, limits::MAX_CHIRP_INDEX)?,
        loops: ctx.uint_in(l, 2, "frameCfg.numLoops", 1, limits::MAX_LOOPS)?,
        frames: ctx.uint_in(l, 3, "frameCfg.numFrames", 0, limits::MAX_FRAMES)?,
        period_ms: ctx.float(l, 4, "framePeriodicity")?,
    };
    if f.end < f.start {
        return Err(ctx.invalid(
            l.number,
            "frameCfg.chirpEndIdx",
            format!("{} < chirpStartIdx {}", f.end, f.start),
        ));
    }
    if f.period_ms <= 0.0 || f.period_ms > limits::MAX_FRAME_PERIOD_MS {
        return Err(ctx.invalid(
            l.number,
            "frameCfg.framePeriodicity",
            format!(
                "{} ms is outside (0, {}] ms",
                f.period_ms,
                limits::MAX_FRAME_PERIOD_MS
            ),
        ));
    }
    Ok(f)
}

impl Commands {
    /// Splits the text into commands, parses each one and refuses duplicates.
    fn collect(ctx: &Ctx<'_>, text: &str) -> Result<Self, RadarConfigError> {
        let mut c = Commands::default();
        for (i, raw) in text.lines().enumerate() {
            let content = raw.split('%').next().unwrap_or("").trim();
            let mut it = content.split_whitespace();
            let Some(command) = it.next() else { continue };
            let l = Line {
                number: i + 1,
                command,
                fields: it.collect(),
            };
            let first = match command {
                "channelCfg" => once(&mut c.channel, channel_cfg(ctx, &l)?, |x| x.line),
                "adcCfg" => once(&mut c.adc, adc_cfg(ctx, &l)?, |x| x.line),
                "adcbufCfg" => once(&mut c.adcbuf, adcbuf_cfg(ctx, &l)?, |x| *x),
                "frameCfg" => once(&mut c.frame, frame_cfg(ctx, &l)?, |x| x.line),
                "profileCfg" => {
                    let p = profile_cfg(ctx, &l)?;
                    let dup = c.profiles.iter().find(|(_, q)| q.id == p.id).map(|d| d.0);
                    if dup.is_none() {
                        c.profiles.push((l.number, p));
                    }
                    dup
                }
                "chirpCfg" => {
                    let ch = chirp_cfg(ctx, &l)?;
                    if let Some(o) = c
                        .chirps
                        .iter()
                        .find(|o| o.start <= ch.end && ch.start <= o.end)
                    {
                        return Err(ctx.invalid(
                            l.number,
                            "chirpCfg.startIdx/endIdx",
                            format!(
                                "chirps {}..={} overlap chirps {}..={} of line {}",
                                ch.start, ch.end, o.start, o.end, o.line
                            ),
                        ));
                    }
                    c.chirps.push(ch);
                    None
                }
                other => {
                    tracing::debug!("{}:{}: command `{other}` ignored", ctx.origin, l.number);
                    None
                }
            };
            if let Some(first_line) = first {
                return Err(RadarConfigError::Duplicate {
                    origin: ctx.origin.to_string(),
                    line: l.number,
                    command: command.to_string(),
                    first_line,
                });
            }
        }
        Ok(c)
    }
}

/// Stores `v` in an empty slot; returns the line of the earlier value otherwise.
fn once<T>(slot: &mut Option<T>, v: T, line: impl Fn(&T) -> usize) -> Option<usize> {
    match slot {
        Some(old) => Some(line(old)),
        None => {
            *slot = Some(v);
            None
        }
    }
}

/// The enabled RX and TX antennas of `channelCfg`.
fn antennas(
    ctx: &Ctx<'_>,
    ch: &ChannelCmd,
    layout: &AntennaLayout,
) -> Result<(Vec<usize>, Vec<usize>), RadarConfigError> {
    let rx_enabled = bits(ch.rx_mask);
    let tx_enabled = bits(ch.tx_mask);
    if rx_enabled.is_empty() || rx_enabled.iter().any(|&r| r >= layout.rx.len()) {
        return Err(ctx.invalid(
            ch.line,
            "channelCfg.rxChannelEn",
            format!("mask {} must enable 1..4 of RX0..RX3", ch.rx_mask),
        ));
    }
    if tx_enabled.is_empty() || tx_enabled.iter().any(|&t| t >= layout.tx.len()) {
        return Err(ctx.invalid(
            ch.line,
            "channelCfg.txChannelEn",
            format!("mask {} must enable 1..3 of TX0..TX2", ch.tx_mask),
        ));
    }
    Ok((rx_enabled, tx_enabled))
}

/// The TX of each chirp slot of one loop and the one profile those chirps use.
fn chirp_slots<'p>(
    ctx: &Ctx<'_>,
    frame: &FrameCmd,
    chirps: &[ChirpCmd],
    profiles: &'p [(usize, Profile)],
    tx_enabled: &[usize],
) -> Result<(Vec<usize>, &'p (usize, Profile)), RadarConfigError> {
    let mut tx_order = Vec::new();
    let mut used: Option<&(usize, Profile)> = None;
    for idx in frame.start..=frame.end {
        let entry = chirps
            .iter()
            .find(|c| c.start <= idx && idx <= c.end)
            .ok_or_else(|| {
                ctx.invalid(
                    frame.line,
                    "frameCfg.chirpStartIdx/chirpEndIdx",
                    format!("chirp index {idx} has no chirpCfg"),
                )
            })?;
        let Some(profile) = profiles.iter().find(|(_, p)| p.id == entry.profile) else {
            return Err(ctx.invalid(
                entry.line,
                "chirpCfg.profileId",
                format!(
                    "refers to profile {} but only {:?} defined",
                    entry.profile,
                    profiles.iter().map(|(_, p)| p.id).collect::<Vec<_>>()
                ),
            ));
        };
        if let Some(u) = used
            && u.1.id != profile.1.id
        {
            return Err(ctx.invalid(
                entry.line,
                "chirpCfg.profileId",
                format!(
                    "chirps of one frame use profiles {} and {}: rcmot needs one",
                    u.1.id, profile.1.id
                ),
            ));
        }
        used = Some(profile);
        let txs = bits(entry.tx_mask);
        if txs.len() != 1 {
            return Err(ctx.invalid(
                entry.line,
                "chirpCfg.txEnable",
                format!(
                    "mask {} must enable exactly one TX (TDM-MIMO)",
                    entry.tx_mask
                ),
            ));
        }
        if !tx_enabled.contains(&txs[0]) {
            return Err(ctx.invalid(
                entry.line,
                "chirpCfg.txEnable",
                format!("TX{} is not enabled in channelCfg", txs[0]),
            ));
        }
        tx_order.push(txs[0]);
    }
    let used = used.ok_or_else(|| ctx.invalid(frame.line, "frameCfg", "no chirp".into()))?;
    Ok((tx_order, used))
}

/// The profile's sample rate against the ADC format's limit, and one chirp's samples against
/// the ADC buffer.
fn check_sampling(
    ctx: &Ctx<'_>,
    adc: &AdcCmd,
    p_line: usize,
    profile: &Profile,
    num_rx: usize,
) -> Result<(), RadarConfigError> {
    let max_rate = if adc.format == 2 {
        limits::MAX_SAMPLE_RATE_COMPLEX2X_KSPS
    } else {
        limits::MAX_SAMPLE_RATE_COMPLEX1X_KSPS
    };
    if profile.sample_rate_ksps > max_rate {
        return Err(ctx.invalid(
            p_line,
            "profileCfg.digOutSampleRate",
            format!(
                "{} ksps exceeds the AWR1843's {max_rate} ksps for adcCfg format {} (line {})",
                profile.sample_rate_ksps, adc.format, adc.line
            ),
        ));
    }
    let num_samples = profile.num_adc_samples as usize;
    if num_samples * num_rx * 4 > limits::ADC_BUFFER_HALF_BYTES {
        return Err(ctx.invalid(
            p_line,
            "profileCfg.numAdcSamples",
            format!(
                "{num_samples} samples × {num_rx} RX × 4 B exceed the {} B half of the ADC buffer",
                limits::ADC_BUFFER_HALF_BYTES
            ),
        ));
    }
    Ok(())
}

/// Derived quantities must be finite and positive (a degenerate profile gives inf or 0).
fn check_finite(
    ctx: &Ctx<'_>,
    p_line: usize,
    values: &[(&str, f64)],
) -> Result<(), RadarConfigError> {
    for &(name, v) in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(ctx.invalid(
                p_line,
                "profileCfg",
                format!("the derived {name} is {v}: the profile's times or rates are degenerate"),
            ));
        }
    }
    Ok(())
}

/// Azimuth row of the virtual array: elements at z = 0, unique x, sorted; must be uniform.
fn azimuth_array(
    ctx: &Ctx<'_>,
    ch_line: usize,
    layout: &AntennaLayout,
    tx_order: &[usize],
    rx_enabled: &[usize],
) -> Result<Vec<VirtualAntenna>, RadarConfigError> {
    let mut virtual_azimuth: Vec<VirtualAntenna> = Vec::new();
    for (tx_slot, &tx) in tx_order.iter().enumerate() {
        for (rx_index, &rx) in rx_enabled.iter().enumerate() {
            let position = ElementPosition {
                x: layout.tx[tx].x + layout.rx[rx].x,
                z: layout.tx[tx].z + layout.rx[rx].z,
            };
            if position.z == 0.0 && !virtual_azimuth.iter().any(|v| v.position.x == position.x) {
                virtual_azimuth.push(VirtualAntenna {
                    tx_slot,
                    tx,
                    rx_index,
                    rx,
                    position,
                });
            }
        }
    }
    virtual_azimuth.sort_by(|a, b| a.position.x.total_cmp(&b.position.x));
    let Some(x0) = virtual_azimuth.first().map(|v| v.position.x) else {
        return Err(ctx.invalid(
            ch_line,
            "channelCfg",
            "no enabled TX/RX pair lies on the azimuth (z = 0) row".into(),
        ));
    };
    if virtual_azimuth
        .iter()
        .enumerate()
        .any(|(i, v)| v.position.x - x0 != i as f64)
    {
        return Err(ctx.invalid(
            ch_line,
            "channelCfg",
            "the enabled antennas do not form a uniform λ/2 azimuth array".into(),
        ));
    }
    Ok(virtual_azimuth)
}

impl RadarConfig {
    /// Reads and parses a `.cfg` file (limits from [`RadarLimits::from_env`]).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, RadarConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RadarConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses the CLI text; `origin` labels error messages (usually the file path). Limits
    /// from [`RadarLimits::from_env`].
    ///
    /// Required: `channelCfg`, `adcCfg`, `profileCfg`, at least one `chirpCfg`, `frameCfg`.
    /// `adcbufCfg` is checked when present (complex output required). Other commands are
    /// ignored with a debug log. `%` starts a comment. Each command may appear once
    /// (`profileCfg` once per profile id; `chirpCfg` index ranges must not overlap); values are
    /// checked against the AWR1843's limits ([`limits`]) and the ADC frame and RAD cube sizes
    /// against [`RadarLimits::max_tensor_bytes`].
    pub fn parse(text: &str, origin: &str) -> Result<Self, RadarConfigError> {
        Self::parse_with_limits(text, origin, &RadarLimits::from_env())
    }

    /// [`parse`](Self::parse) with explicit limits.
    pub fn parse_with_limits(
        text: &str,
        origin: &str,
        limits: &RadarLimits,
    ) -> Result<Self, RadarConfigError> {
        let ctx = Ctx { origin };
        let cmds = Commands::collect(&ctx, text)?;
        let cfg = Self::derive(&ctx, text, cmds)?;
        cfg.check_sizes(limits)?;
        Ok(cfg)
    }

    /// Resolves the commands into one configuration and its derived quantities.
    fn derive(ctx: &Ctx<'_>, text: &str, cmds: Commands) -> Result<Self, RadarConfigError> {
        let missing = |command| RadarConfigError::Missing {
            origin: ctx.origin.to_string(),
            command,
        };
        let ch = cmds.channel.ok_or_else(|| missing("channelCfg"))?;
        let adc = cmds.adc.ok_or_else(|| missing("adcCfg"))?;
        if cmds.profiles.is_empty() {
            return Err(missing("profileCfg"));
        }
        if cmds.chirps.is_empty() {
            return Err(missing("chirpCfg"));
        }
        let frame = cmds.frame.ok_or_else(|| missing("frameCfg"))?;

        let layout = AntennaLayout::awr1843boost();
        let (rx_enabled, tx_enabled) = antennas(ctx, &ch, &layout)?;
        let (tx_order, (p_line, profile)) =
            chirp_slots(ctx, &frame, &cmds.chirps, &cmds.profiles, &tx_enabled)?;
        let (p_line, profile) = (*p_line, profile.clone());
        check_sampling(ctx, &adc, p_line, &profile, rx_enabled.len())?;
        let num_samples = profile.num_adc_samples as usize;

        let num_loops = frame.loops as usize;
        let chirps_per_frame = num_loops * tx_order.len();
        let sample_rate_sps = profile.sample_rate_ksps * 1e3;
        let slope_hz_per_s = profile.freq_slope_mhz_per_us * 1e12;
        let sampling_us = num_samples as f64 / (profile.sample_rate_ksps / 1000.0);
        let bandwidth_hz = slope_hz_per_s * num_samples as f64 / sample_rate_sps;
        let centre_hz = profile.start_freq_ghz * 1e9
            + slope_hz_per_s * (profile.adc_start_time_us * 1e-6 + 0.5 * sampling_us * 1e-6);
        let wavelength_m = SPEED_OF_LIGHT_MPS / centre_hz;
        let range_resolution_m = SPEED_OF_LIGHT_MPS / (2.0 * bandwidth_hz);
        let max_range_m = range_resolution_m * num_samples as f64;
        let chirp_slot_s = (profile.idle_time_us + profile.ramp_end_time_us) * 1e-6;
        let loop_period_s = chirp_slot_s * tx_order.len() as f64;
        let velocity_resolution_mps = wavelength_m / (2.0 * num_loops as f64 * loop_period_s);
        let max_velocity_mps = wavelength_m / (4.0 * loop_period_s);
        let active_ms = chirps_per_frame as f64 * chirp_slot_s * 1e3;
        if frame.period_ms < active_ms {
            return Err(ctx.invalid(
                frame.line,
                "frameCfg.framePeriodicity",
                format!(
                    "{} ms is shorter than the chirps of one frame ({active_ms:.3} ms)",
                    frame.period_ms
                ),
            ));
        }
        check_finite(
            ctx,
            p_line,
            &[
                ("range resolution", range_resolution_m),
                ("maximum range", max_range_m),
                ("wavelength", wavelength_m),
                ("velocity resolution", velocity_resolution_mps),
                ("maximum velocity", max_velocity_mps),
            ],
        )?;
        let virtual_azimuth = azimuth_array(ctx, ch.line, &layout, &tx_order, &rx_enabled)?;

        Ok(Self {
            origin: ctx.origin.to_string(),
            text: text.to_string(),
            // ≤ 255 loops × 512 slots × 4 RX × 1024 samples × 4 B: fits in usize (64-bit).
            adc_frame_bytes: chirps_per_frame
                .saturating_mul(rx_enabled.len())
                .saturating_mul(num_samples)
                .saturating_mul(4),
            rx_enabled,
            tx_enabled,
            adc_bits: adc.bits,
            profile,
            tx_order,
            num_loops,
            frame_period_ms: frame.period_ms,
            num_frames: frame.frames,
            layout,
            virtual_azimuth,
            num_samples,
            chirps_per_frame,
            bandwidth_hz,
            wavelength_m,
            range_resolution_m,
            max_range_m,
            chirp_slot_s,
            loop_period_s,
            velocity_resolution_mps,
            max_velocity_mps,
            sample_rate_sps,
            slope_hz_per_s,
        })
    }

    /// Bytes of the RAD cube (range bins × `azimuth_bins` × Doppler bins × 8 B, complex64),
    /// saturating.
    pub fn rad_cube_bytes(&self, azimuth_bins: usize) -> u64 {
        (self.num_samples as u64)
            .saturating_mul(azimuth_bins as u64)
            .saturating_mul(self.num_loops as u64)
            .saturating_mul(8)
    }

    /// Checks the ADC frame and the RAD cube with `azimuth_bins` against `limits`.
    pub fn check_tensor_sizes(
        &self,
        azimuth_bins: usize,
        limits: &RadarLimits,
    ) -> Result<(), RadarConfigError> {
        let too_large = |what, bytes| RadarConfigError::TooLarge {
            origin: self.origin.clone(),
            what,
            bytes,
            limit: limits.max_tensor_bytes,
        };
        let adc = self.adc_frame_bytes as u64;
        if adc > limits.max_tensor_bytes {
            return Err(too_large("ADC frame", adc));
        }
        let rad = self.rad_cube_bytes(azimuth_bins);
        if rad > limits.max_tensor_bytes {
            return Err(too_large("RAD cube", rad));
        }
        Ok(())
    }

    fn check_sizes(&self, limits: &RadarLimits) -> Result<(), RadarConfigError> {
        self.check_tensor_sizes(DEFAULT_AZIMUTH_BINS, limits)
    }

    /// Enabled receive channels (ADC data has this many per chirp).
    pub fn num_rx(&self) -> usize {
        self.rx_enabled.len()
    }

    /// TX slots per loop.
    pub fn num_tx_slots(&self) -> usize {
        self.tx_order.len()
    }

    /// Elements of the azimuth virtual array.
    pub fn num_azimuth_antennas(&self) -> usize {
        self.virtual_azimuth.len()
    }

    /// `CI16` elements of one ADC frame: `chirps × rx × samples`.
    pub fn adc_frame_len(&self) -> usize {
        self.chirps_per_frame * self.num_rx() * self.num_samples
    }

    /// Index of `(chirp, rx_index, sample)` in an ADC frame (C order).
    pub fn adc_index(&self, chirp: usize, rx_index: usize, sample: usize) -> usize {
        (chirp * self.num_rx() + rx_index) * self.num_samples + sample
    }

    /// Frame period in nanoseconds.
    pub fn frame_period_ns(&self) -> u64 {
        (self.frame_period_ms * 1e6).round() as u64
    }

    /// Frame rate in Hz.
    pub fn frame_rate_hz(&self) -> f64 {
        1000.0 / self.frame_period_ms
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../configs/radar/awr1843_rad256.cfg");

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn shipped_profile_derived_values() {
        let c = RadarConfig::parse(SHIPPED, "awr1843_rad256.cfg").unwrap();
        assert_eq!(c.num_samples, 256);
        assert_eq!(c.num_loops, 64);
        assert_eq!(c.num_rx(), 4);
        assert_eq!(c.tx_order, vec![0, 2, 1]);
        assert_eq!(c.chirps_per_frame, 192);
        assert_eq!(c.adc_frame_len(), 192 * 4 * 256);
        assert_eq!(c.adc_frame_bytes, 786_432);
        assert_eq!(c.adc_bits, 16);
        // B = 30 MHz/µs · 256 / 10 Msps = 768 MHz → Δr = c / 2B = 0.19517 m
        assert!(close(c.bandwidth_hz, 768e6, 1.0));
        assert!(close(c.range_resolution_m, 0.195_177, 1e-5));
        assert!(close(c.max_range_m, 49.965, 1e-2));
        // f_c = 77 GHz + 30 MHz/µs · (6 + 12.8) µs = 77.564 GHz → λ = 3.8651 mm
        assert!(close(c.wavelength_m, 299_792_458.0 / 77.564e9, 1e-9));
        // T_loop = 3 · (7 + 35) µs = 126 µs; Δv = λ / (2·64·126 µs) = 0.2397 m/s; vmax = λ/(4 T) = 7.67 m/s
        assert!(close(c.loop_period_s, 126e-6, 1e-12));
        assert!(close(c.velocity_resolution_mps, 0.239_65, 1e-4));
        assert!(close(c.max_velocity_mps, 7.669, 1e-3));
        assert!(close(c.frame_rate_hz(), 30.0, 1e-3));
        assert_eq!(c.frame_period_ns(), 33_333_000);
        // Azimuth array: TX0·RX0..3 (slot 0) then TX2·RX0..3 (slot 1), λ/2 spacing.
        assert_eq!(c.num_azimuth_antennas(), 8);
        let order: Vec<(usize, usize)> = c.virtual_azimuth.iter().map(|v| (v.tx, v.rx)).collect();
        assert_eq!(
            order,
            vec![
                (0, 0),
                (0, 1),
                (0, 2),
                (0, 3),
                (2, 0),
                (2, 1),
                (2, 2),
                (2, 3)
            ]
        );
        assert_eq!(c.virtual_azimuth[4].tx_slot, 1);
        assert_eq!(c.adc_index(1, 2, 3), (4 + 2) * 256 + 3);
    }

    fn replace_line(prefix: &str, with: &str) -> String {
        SHIPPED
            .lines()
            .map(|l| if l.starts_with(prefix) { with } else { l })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn bad_number_names_line_and_field() {
        let text = replace_line(
            "profileCfg",
            "profileCfg 0 77 7 6 35 0 0 abc 1 256 10000 0 0 30",
        );
        let e = RadarConfig::parse(&text, "x.cfg").unwrap_err().to_string();
        assert!(e.contains("x.cfg:11"), "{e}");
        assert!(e.contains("freqSlopeConst"), "{e}");
        assert!(e.contains("abc"), "{e}");
    }

    #[test]
    fn too_few_fields() {
        let text = replace_line("frameCfg", "frameCfg 0 2");
        let e = RadarConfig::parse(&text, "x.cfg").unwrap_err();
        assert!(
            matches!(e, RadarConfigError::TooFewFields { line: 15, .. }),
            "{e}"
        );
    }

    #[test]
    fn missing_commands() {
        for cmd in ["channelCfg", "adcCfg", "profileCfg", "chirpCfg", "frameCfg"] {
            let text: String = SHIPPED
                .lines()
                .filter(|l| !l.starts_with(cmd))
                .collect::<Vec<_>>()
                .join("\n");
            let e = RadarConfig::parse(&text, "x.cfg").unwrap_err();
            assert!(
                matches!(e, RadarConfigError::Missing { command, .. } if command == cmd),
                "{cmd}: {e}"
            );
        }
    }

    #[test]
    fn inconsistent_values_rejected() {
        let cases = [
            (
                "profileCfg",
                "profileCfg 0 77 7 6 20 0 0 30 1 256 10000 0 0 30",
                "rampEndTime",
            ),
            ("frameCfg", "frameCfg 0 2 64 0 5 1 0", "framePeriodicity"),
            ("frameCfg", "frameCfg 0 3 64 0 33.333 1 0", "chirp index 3"),
            ("chirpCfg 1 1", "chirpCfg 1 1 0 0 0 0 0 5", "exactly one TX"),
            ("adcCfg", "adcCfg 2 0", "real ADC"),
            ("channelCfg", "channelCfg 15 3 0", "not enabled"),
        ];
        for (prefix, with, needle) in cases {
            let e = RadarConfig::parse(&replace_line(prefix, with), "x.cfg")
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{with}: {e}");
        }
    }

    #[test]
    fn comments_and_unknown_commands_ignored() {
        let text = format!("% header\nfooCfg 1 2 3\n{SHIPPED}\n  % trailing");
        assert!(RadarConfig::parse(&text, "x").is_ok());
    }

    #[test]
    fn missing_file_names_path() {
        let e = RadarConfig::from_file("/nonexistent/r.cfg")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/r.cfg"), "{e}");
    }

    /// The shipped profile with `with` replacing the line starting with `prefix` (or appended
    /// when `prefix` is empty); errors as text.
    fn err(prefix: &str, with: &str) -> String {
        let text = if prefix.is_empty() {
            format!("{SHIPPED}\n{with}")
        } else {
            replace_line(prefix, with)
        };
        match RadarConfig::parse_with_limits(&text, "x.cfg", &RadarLimits::default()) {
            Ok(_) => panic!("{with}: accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn values_beyond_the_awr1843_limits_are_refused_with_line_and_field() {
        // (replace line, with, line of the error, field named)
        let cases = [
            (
                "frameCfg",
                "frameCfg 0 4294967295 64 0 33.333 1 0",
                15,
                "frameCfg.chirpEndIdx",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 4000000000 0 33.333 1 0",
                15,
                "frameCfg.numLoops",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 256 0 33.333 1 0",
                15,
                "frameCfg.numLoops",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 0 0 33.333 1 0",
                15,
                "frameCfg.numLoops",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 64 70000 33.333 1 0",
                15,
                "frameCfg.numFrames",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 64 0 5000 1 0",
                15,
                "frameCfg.framePeriodicity",
            ),
            (
                "frameCfg",
                "frameCfg 0 2 64 0 -1 1 0",
                15,
                "frameCfg.framePeriodicity",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 35 0 0 30 1 4000000000 10000 0 0 30",
                11,
                "numAdcSamples",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 35 0 0 30 1 2048 10000 0 0 30",
                11,
                "numAdcSamples",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 35 0 0 30 1 255 10000 0 0 30",
                11,
                "numAdcSamples",
            ),
            (
                "profileCfg",
                "profileCfg 0 -77 7 6 35 0 0 30 1 256 10000 0 0 30",
                11,
                "startFreq",
            ),
            (
                "profileCfg",
                "profileCfg 0 80.5 7 6 35 0 0 30 1 256 10000 0 0 30",
                11,
                "startFreq",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 0 -20 0 0 0 30 1 256 10000 0 0 30",
                11,
                "profileCfg.idleTime",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 -20 0 0 0 30 1 256 10000 0 0 30",
                11,
                "profileCfg.adcStartTime",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 0 0 0 0 30 1 256 10000 0 0 30",
                11,
                "profileCfg.rampEndTime",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 1e9 0 0 30 1 256 10000 0 0 30",
                11,
                "profileCfg.rampEndTime",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 35 0 0 300 1 256 10000 0 0 30",
                11,
                "freqSlopeConst",
            ),
            (
                "profileCfg",
                "profileCfg 0 77 7 6 35 0 0 30 1 256 20000 0 0 30",
                11,
                "digOutSampleRate",
            ),
            (
                "profileCfg",
                "profileCfg 9 77 7 6 35 0 0 30 1 256 10000 0 0 30",
                11,
                "profileId",
            ),
            (
                "chirpCfg 2 2",
                "chirpCfg 2 600 0 0 0 0 0 2",
                14,
                "chirpCfg.endIdx",
            ),
            (
                "chirpCfg 2 2",
                "chirpCfg 3 2 0 0 0 0 0 2",
                14,
                "chirpCfg.endIdx",
            ),
            ("adcCfg", "adcCfg 2 7", 9, "adcOutputFmt"),
        ];
        for (prefix, with, line, field) in cases {
            let e = err(prefix, with);
            assert!(e.contains(&format!("x.cfg:{line}")), "{with}: {e}");
            assert!(e.contains(field), "{with}: {e}");
        }
    }

    #[test]
    fn duplicate_commands_are_refused() {
        for (with, line, first) in [
            ("profileCfg 0 77 7 6 35 0 0 30 1 256 10000 0 0 30", 21, 11),
            ("frameCfg 0 2 64 0 33.333 1 0", 21, 15),
            ("channelCfg 15 7 0", 21, 8),
            ("adcCfg 2 1", 21, 9),
            ("adcbufCfg -1 0 1 1 1", 21, 10),
        ] {
            let text = format!("{SHIPPED}\n{with}");
            let e = RadarConfig::parse(&text, "x.cfg").unwrap_err();
            assert!(
                matches!(e, RadarConfigError::Duplicate { line: l, first_line: f, .. } if l == line && f == first),
                "{with}: {e}"
            );
        }
        let e = err("", "chirpCfg 1 4 0 0 0 0 0 1");
        assert!(e.contains("x.cfg:21") && e.contains("overlap"), "{e}");
        // A second profile with another id is fine as long as the frame's chirps use one.
        let text = format!("{SHIPPED}\nprofileCfg 1 77 7 6 35 0 0 30 1 128 10000 0 0 30");
        assert_eq!(RadarConfig::parse(&text, "x").unwrap().num_samples, 256);
        let mixed = format!(
            "{}\nprofileCfg 1 77 7 6 35 0 0 30 1 128 10000 0 0 30",
            replace_line("chirpCfg 2 2", "chirpCfg 2 2 1 0 0 0 0 2")
        );
        let e = RadarConfig::parse(&mixed, "x.cfg").unwrap_err().to_string();
        assert!(
            e.contains("x.cfg:14") && e.contains("profiles 0 and 1"),
            "{e}"
        );
    }

    #[test]
    fn tensor_sizes_against_the_ceiling() {
        let c = RadarConfig::parse(SHIPPED, "x.cfg").unwrap();
        assert_eq!(c.rad_cube_bytes(DEFAULT_AZIMUTH_BINS), 32 << 20);
        let tight = RadarLimits {
            max_tensor_bytes: 16 << 20,
        };
        let e = RadarConfig::parse_with_limits(SHIPPED, "x.cfg", &tight).unwrap_err();
        assert!(
            matches!(e, RadarConfigError::TooLarge { what: "RAD cube", bytes, .. } if bytes == 32 << 20),
            "{e}"
        );
        assert!(e.to_string().contains(MAX_TENSOR_ENV));
        let tiny = RadarLimits {
            max_tensor_bytes: 1 << 19,
        };
        let e = RadarConfig::parse_with_limits(SHIPPED, "x.cfg", &tiny).unwrap_err();
        assert!(
            matches!(
                e,
                RadarConfigError::TooLarge {
                    what: "ADC frame",
                    ..
                }
            ),
            "{e}"
        );
        // The largest loops × samples the AWR1843 allows stay below the default ceiling.
        let big = replace_line("frameCfg", "frameCfg 0 2 255 0 40 1 0");
        let c = RadarConfig::parse_with_limits(&big, "x.cfg", &RadarLimits::default()).unwrap();
        assert!(c.rad_cube_bytes(DEFAULT_AZIMUTH_BINS) <= DEFAULT_MAX_TENSOR_BYTES);
        assert!(
            c.check_tensor_sizes(1 << 20, &RadarLimits::default())
                .is_err()
        );
        assert_eq!(c.rad_cube_bytes(usize::MAX), u64::MAX, "saturates");
    }

    /// A `.cfg` token that stresses limits and number parsing.
    fn token() -> impl proptest::strategy::Strategy<Value = String> {
        use proptest::prelude::*;
        prop_oneof![
            Just("4294967295".to_string()),
            Just("4294967296".to_string()),
            Just("-1".to_string()),
            Just("0".to_string()),
            Just("1e308".to_string()),
            Just("-1e308".to_string()),
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("1e-320".to_string()),
            (0u32..70_000).prop_map(|v| v.to_string()),
            (-1e6f64..1e6).prop_map(|v| format!("{v}")),
            "[-0-9a-z.e%]{0,8}",
        ]
    }

    /// Checks what a parse result promises: an error names the origin; an accepted profile
    /// keeps every size within the limits and the derived values finite.
    fn check_result(
        r: Result<RadarConfig, RadarConfigError>,
    ) -> Result<(), proptest::test_runner::TestCaseError> {
        match r {
            Err(e) => proptest::prop_assert!(e.to_string().starts_with("fuzz"), "{e}"),
            Ok(c) => {
                proptest::prop_assert!((c.adc_frame_bytes as u64) <= DEFAULT_MAX_TENSOR_BYTES);
                proptest::prop_assert!(
                    c.rad_cube_bytes(DEFAULT_AZIMUTH_BINS) <= DEFAULT_MAX_TENSOR_BYTES
                );
                proptest::prop_assert_eq!(c.adc_frame_len() * 4, c.adc_frame_bytes);
                proptest::prop_assert!(c.num_loops >= 1 && c.num_loops <= 255);
                proptest::prop_assert!(c.frame_period_ns() > 0);
                for v in [
                    c.range_resolution_m,
                    c.max_velocity_mps,
                    c.velocity_resolution_mps,
                    c.wavelength_m,
                ] {
                    proptest::prop_assert!(v.is_finite() && v > 0.0, "{v}");
                }
            }
        }
        Ok(())
    }

    proptest::proptest! {
        #![proptest_config(crate::fuzz::config(2000))]

        /// Arbitrary text: a clear error or a valid result, never a panic.
        #[test]
        fn parser_on_arbitrary_text(s in "\\PC{0,400}") {
            check_result(RadarConfig::parse_with_limits(&s, "fuzz", &RadarLimits::default()))?;
        }

        /// Arbitrary bytes (lossily decoded, as a file read would fail on invalid UTF-8).
        #[test]
        fn parser_on_arbitrary_bytes(b in proptest::collection::vec(proptest::num::u8::ANY, 0..600)) {
            let s = String::from_utf8_lossy(&b);
            check_result(RadarConfig::parse_with_limits(&s, "fuzz", &RadarLimits::default()))?;
        }

        /// The shipped profile with fields replaced by extreme tokens, lines dropped or
        /// repeated.
        #[test]
        fn parser_on_mutated_profile(
            edits in proptest::collection::vec((0usize..20, 0usize..15, token(), 0u8..8), 1..6),
        ) {
            let mut lines: Vec<String> = SHIPPED.lines().map(String::from).collect();
            for (line, field, v, op) in edits {
                let n = lines.len().max(1);
                let i = line % n;
                match op {
                    0 => { lines.remove(i.min(lines.len().saturating_sub(1))); }
                    1 => { let l = lines[i.min(lines.len() - 1)].clone(); lines.push(l); }
                    _ => if let Some(l) = lines.get_mut(i) {
                        let mut parts: Vec<String> = l.split_whitespace().map(String::from).collect();
                        if field + 1 < parts.len() { parts[field + 1] = v; }
                        *l = parts.join(" ");
                    },
                }
                if lines.is_empty() { break; }
            }
            check_result(RadarConfig::parse_with_limits(&lines.join("\n"), "fuzz", &RadarLimits::default()))?;
        }
    }
}
