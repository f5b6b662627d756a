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

impl RadarConfig {
    /// Reads and parses a `.cfg` file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, RadarConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RadarConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses the CLI text; `origin` labels error messages (usually the file path).
    ///
    /// Required: `channelCfg`, `adcCfg`, `profileCfg`, at least one `chirpCfg`, `frameCfg`.
    /// `adcbufCfg` is checked when present (complex output required). Other commands are
    /// ignored with a debug log. `%` starts a comment.
    pub fn parse(text: &str, origin: &str) -> Result<Self, RadarConfigError> {
        let ctx = Ctx { origin };
        let mut channel: Option<(usize, u32, u32)> = None;
        let mut adc: Option<(usize, u32)> = None;
        let mut profile: Option<(usize, Profile)> = None;
        // (line, start, end, profile, tx mask)
        let mut chirps: Vec<(usize, u32, u32, u32, u32)> = Vec::new();
        let mut frame: Option<(usize, u32, u32, u32, u32, f64)> = None;

        for (i, raw) in text.lines().enumerate() {
            let content = raw.split('%').next().unwrap_or("").trim();
            if content.is_empty() {
                continue;
            }
            let mut it = content.split_whitespace();
            let Some(command) = it.next() else { continue };
            let l = Line {
                number: i + 1,
                command,
                fields: it.collect(),
            };
            match command {
                "channelCfg" => {
                    ctx.need(&l, 2)?;
                    let rx = ctx.uint(&l, 0, "rxChannelEn")?;
                    let tx = ctx.uint(&l, 1, "txChannelEn")?;
                    channel = Some((l.number, rx, tx));
                }
                "adcCfg" => {
                    ctx.need(&l, 2)?;
                    let b = ctx.uint(&l, 0, "numADCBits")?;
                    let fmt = ctx.uint(&l, 1, "adcOutputFmt")?;
                    if fmt == 0 {
                        return Err(ctx.invalid(
                            l.number,
                            "adcCfg.adcOutputFmt",
                            "real ADC output (0) is not supported; use complex (1 or 2)".into(),
                        ));
                    }
                    let bits = match b {
                        0 => 12,
                        1 => 14,
                        2 => 16,
                        _ => return Err(ctx.bad(&l, 0, "numADCBits", "0, 1 or 2")),
                    };
                    adc = Some((l.number, bits));
                }
                "adcbufCfg" => {
                    ctx.need(&l, 2)?;
                    ctx.int(&l, 0, "subFrameIdx")?;
                    let fmt = ctx.uint(&l, 1, "adcOutputFmt")?;
                    if fmt != 0 {
                        return Err(ctx.invalid(
                            l.number,
                            "adcbufCfg.adcOutputFmt",
                            "real ADC buffer output (1) is not supported; use complex (0)".into(),
                        ));
                    }
                }
                "profileCfg" => {
                    ctx.need(&l, 14)?;
                    let p = Profile {
                        id: ctx.uint(&l, 0, "profileId")?,
                        start_freq_ghz: ctx.float(&l, 1, "startFreq")?,
                        idle_time_us: ctx.float(&l, 2, "idleTime")?,
                        adc_start_time_us: ctx.float(&l, 3, "adcStartTime")?,
                        ramp_end_time_us: ctx.float(&l, 4, "rampEndTime")?,
                        freq_slope_mhz_per_us: ctx.float(&l, 7, "freqSlopeConst")?,
                        tx_start_time_us: ctx.float(&l, 8, "txStartTime")?,
                        num_adc_samples: ctx.uint(&l, 9, "numAdcSamples")?,
                        sample_rate_ksps: ctx.float(&l, 10, "digOutSampleRate")?,
                        rx_gain_db: ctx.float(&l, 13, "rxGain")?,
                    };
                    if profile.is_some() {
                        tracing::debug!(
                            "{origin}:{}: additional profileCfg ignored (rcmot uses the first)",
                            l.number
                        );
                    } else {
                        profile = Some((l.number, p));
                    }
                }
                "chirpCfg" => {
                    ctx.need(&l, 8)?;
                    chirps.push((
                        l.number,
                        ctx.uint(&l, 0, "startIdx")?,
                        ctx.uint(&l, 1, "endIdx")?,
                        ctx.uint(&l, 2, "profileId")?,
                        ctx.uint(&l, 7, "txEnable")?,
                    ));
                }
                "frameCfg" => {
                    ctx.need(&l, 5)?;
                    frame = Some((
                        l.number,
                        ctx.uint(&l, 0, "chirpStartIdx")?,
                        ctx.uint(&l, 1, "chirpEndIdx")?,
                        ctx.uint(&l, 2, "numLoops")?,
                        ctx.uint(&l, 3, "numFrames")?,
                        ctx.float(&l, 4, "framePeriodicity")?,
                    ));
                }
                other => tracing::debug!("{origin}:{}: command `{other}` ignored", l.number),
            }
        }

        let missing = |command| RadarConfigError::Missing {
            origin: origin.to_string(),
            command,
        };
        let (ch_line, rx_mask, tx_mask) = channel.ok_or_else(|| missing("channelCfg"))?;
        let (_, adc_bits) = adc.ok_or_else(|| missing("adcCfg"))?;
        let (p_line, profile) = profile.ok_or_else(|| missing("profileCfg"))?;
        if chirps.is_empty() {
            return Err(missing("chirpCfg"));
        }
        let (f_line, f_start, f_end, num_loops, num_frames, frame_period_ms) =
            frame.ok_or_else(|| missing("frameCfg"))?;

        let layout = AntennaLayout::awr1843boost();
        let rx_enabled = bits(rx_mask);
        let tx_enabled = bits(tx_mask);
        if rx_enabled.is_empty() || rx_enabled.iter().any(|&r| r >= layout.rx.len()) {
            return Err(ctx.invalid(
                ch_line,
                "channelCfg.rxChannelEn",
                format!("mask {rx_mask} must enable 1..4 of RX0..RX3"),
            ));
        }
        if tx_enabled.is_empty() || tx_enabled.iter().any(|&t| t >= layout.tx.len()) {
            return Err(ctx.invalid(
                ch_line,
                "channelCfg.txChannelEn",
                format!("mask {tx_mask} must enable 1..3 of TX0..TX2"),
            ));
        }

        // Profile sanity.
        if profile.num_adc_samples == 0 {
            return Err(ctx.invalid(p_line, "profileCfg.numAdcSamples", "must be > 0".into()));
        }
        if profile.sample_rate_ksps <= 0.0 || profile.freq_slope_mhz_per_us <= 0.0 {
            return Err(ctx.invalid(
                p_line,
                "profileCfg.digOutSampleRate/freqSlopeConst",
                "must be > 0".into(),
            ));
        }
        let sampling_us = profile.num_adc_samples as f64 / (profile.sample_rate_ksps / 1000.0);
        if profile.adc_start_time_us + sampling_us > profile.ramp_end_time_us + 1e-9 {
            return Err(ctx.invalid(
                p_line,
                "profileCfg.rampEndTime",
                format!(
                    "ramp ends at {} µs but sampling runs until {:.2} µs",
                    profile.ramp_end_time_us,
                    profile.adc_start_time_us + sampling_us
                ),
            ));
        }

        // Chirp slots of one loop.
        if f_end < f_start {
            return Err(ctx.invalid(
                f_line,
                "frameCfg.chirpEndIdx",
                format!("{f_end} < chirpStartIdx {f_start}"),
            ));
        }
        let mut tx_order = Vec::new();
        for idx in f_start..=f_end {
            let entry = chirps
                .iter()
                .find(|c| c.1 <= idx && idx <= c.2)
                .ok_or_else(|| {
                    ctx.invalid(
                        f_line,
                        "frameCfg.chirpStartIdx/chirpEndIdx",
                        format!("chirp index {idx} has no chirpCfg"),
                    )
                })?;
            if entry.3 != profile.id {
                return Err(ctx.invalid(
                    entry.0,
                    "chirpCfg.profileId",
                    format!(
                        "refers to profile {} but only {} is defined",
                        entry.3, profile.id
                    ),
                ));
            }
            let txs = bits(entry.4);
            if txs.len() != 1 {
                return Err(ctx.invalid(
                    entry.0,
                    "chirpCfg.txEnable",
                    format!("mask {} must enable exactly one TX (TDM-MIMO)", entry.4),
                ));
            }
            if !tx_enabled.contains(&txs[0]) {
                return Err(ctx.invalid(
                    entry.0,
                    "chirpCfg.txEnable",
                    format!("TX{} is not enabled in channelCfg", txs[0]),
                ));
            }
            tx_order.push(txs[0]);
        }
        if num_loops == 0 {
            return Err(ctx.invalid(f_line, "frameCfg.numLoops", "must be > 0".into()));
        }

        let num_samples = profile.num_adc_samples as usize;
        let num_loops = num_loops as usize;
        let chirps_per_frame = num_loops * tx_order.len();
        let sample_rate_sps = profile.sample_rate_ksps * 1e3;
        let slope_hz_per_s = profile.freq_slope_mhz_per_us * 1e12;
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
        if frame_period_ms < active_ms {
            return Err(ctx.invalid(
                f_line,
                "frameCfg.framePeriodicity",
                format!("{frame_period_ms} ms is shorter than the chirps of one frame ({active_ms:.3} ms)"),
            ));
        }

        // Virtual array: azimuth row = elements at z = 0, unique x, sorted.
        let mut virtual_azimuth: Vec<VirtualAntenna> = Vec::new();
        for (tx_slot, &tx) in tx_order.iter().enumerate() {
            for (rx_index, &rx) in rx_enabled.iter().enumerate() {
                let position = ElementPosition {
                    x: layout.tx[tx].x + layout.rx[rx].x,
                    z: layout.tx[tx].z + layout.rx[rx].z,
                };
                if position.z == 0.0 && !virtual_azimuth.iter().any(|v| v.position.x == position.x)
                {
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

        Ok(Self {
            origin: origin.to_string(),
            text: text.to_string(),
            adc_frame_bytes: chirps_per_frame * rx_enabled.len() * num_samples * 4,
            rx_enabled,
            tx_enabled,
            adc_bits,
            profile,
            tx_order,
            num_loops,
            frame_period_ms,
            num_frames,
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

    proptest::proptest! {
        #[test]
        fn never_panics_on_garbage(s in "\\PC{0,400}") {
            let _ = RadarConfig::parse(&s, "fuzz");
        }

        #[test]
        fn never_panics_on_mutated_profile(line in 0usize..16, field in 0usize..14, v in "[-0-9a-z.e]{0,8}") {
            let mut lines: Vec<String> = SHIPPED.lines().map(String::from).collect();
            if let Some(l) = lines.get_mut(line) {
                let mut parts: Vec<String> = l.split_whitespace().map(String::from).collect();
                if field + 1 < parts.len() { parts[field + 1] = v; }
                *l = parts.join(" ");
            }
            let _ = RadarConfig::parse(&lines.join("\n"), "fuzz");
        }
    }
}
