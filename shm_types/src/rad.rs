//! RAD tensors: `radar_fft` → `radar_detect`.
//!
//! Service payload: `[C32]` slice of length `R × A × D`, C order `(range, azimuth, Doppler)`,
//! bin conventions of DESIGN.md, with user header [`RadCubeHeader`].

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// One complex float32 value. Bit-compatible with numpy `complex64` and
/// `num_complex::Complex32` (which is not `ZeroCopySend` itself).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rcmot.C32.v1")]
pub struct C32 {
    /// Real part.
    pub re: f32,
    /// Imaginary part.
    pub im: f32,
}

const _: () = assert!(core::mem::size_of::<C32>() == 8);
const _: () = assert!(core::mem::align_of::<C32>() == 4);

impl C32 {
    /// Creates a value.
    pub const fn new(re: f32, im: f32) -> Self {
        Self { re, im }
    }

    /// Squared magnitude.
    pub fn norm_sqr(self) -> f32 {
        self.re * self.re + self.im * self.im
    }
}

/// User header of a RAD cube sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rcmot.RadCubeHeader.v1")]
pub struct RadCubeHeader {
    /// Frame identity and timing (copied from the ADC frame, plus the FFT stamp).
    pub frame: FrameHeader,
    /// Range bins R.
    pub range_bins: u32,
    /// Azimuth bins A.
    pub azimuth_bins: u32,
    /// Doppler bins D.
    pub doppler_bins: u32,
    /// Bit flags of the processing applied (see `FLAG_*`).
    pub flags: u32,
    /// Metres per range bin (Δr).
    pub range_resolution_m: f32,
    /// Metres per second per Doppler bin (Δv).
    pub velocity_resolution_mps: f32,
    /// Radar carrier wavelength in metres.
    pub wavelength_m: f32,
    /// TDM-MIMO layout of the azimuth virtual array, for consumers that undo the Doppler–angle
    /// coupling per detection (see [`RadCubeHeader::tdm_layout`]); 0 = unknown (older producers
    /// wrote zero here).
    pub tdm_layout: u32,
}

/// The TDM-MIMO layout a RAD cube was computed with ([`RadCubeHeader::tdm_layout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TdmLayout {
    /// Azimuth virtual antennas (the `a` of the azimuth FFT), at most 8.
    pub antennas: usize,
    /// TX slot within the loop of each antenna's chirps (first `antennas` valid).
    pub slots: [u8; 8],
    /// TX slots per loop (chirps sent back to back, equal slot times).
    pub slots_per_loop: u8,
}

const _: () = assert!(core::mem::size_of::<RadCubeHeader>() == 128);
const _: () = assert!(core::mem::align_of::<RadCubeHeader>() == 8);

impl RadCubeHeader {
    /// Static clutter removal was applied.
    pub const FLAG_CLUTTER_REMOVED: u32 = 1 << 0;
    /// TDM-MIMO Doppler compensation was applied before the azimuth FFT (each virtual
    /// antenna turned back by its TX slot's Doppler phase).
    pub const FLAG_DOPPLER_COMPENSATED: u32 = 1 << 1;

    /// Number of `C32` elements of the payload.
    pub fn len(&self) -> usize {
        self.range_bins as usize * self.azimuth_bins as usize * self.doppler_bins as usize
    }

    /// True when the header describes an empty cube.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Flat index of `(range, azimuth, doppler)` in the payload.
    pub fn index(&self, range: usize, azimuth: usize, doppler: usize) -> usize {
        (range * self.azimuth_bins as usize + azimuth) * self.doppler_bins as usize + doppler
    }

    /// Range in metres at the centre of range bin `k`.
    pub fn range_m(&self, k: f32) -> f32 {
        k * self.range_resolution_m
    }

    /// sin θ at azimuth bin `m` (fractional bins allowed): `2(m − A/2)/A`.
    pub fn sin_azimuth(&self, m: f32) -> f32 {
        let a = self.azimuth_bins as f32;
        2.0 * (m - a / 2.0) / a
    }

    /// Radial velocity at Doppler bin `d` (fractional allowed): `(d − D/2)·Δv`, positive receding.
    pub fn velocity_mps(&self, d: f32) -> f32 {
        (d - self.doppler_bins as f32 / 2.0) * self.velocity_resolution_mps
    }

    /// Velocity interval after which the Doppler spectrum repeats, `D·Δv` (= 2·v_max).
    pub fn velocity_period_mps(&self) -> f32 {
        self.doppler_bins as f32 * self.velocity_resolution_mps
    }

    /// Packs `layout` into `tdm_layout`: bits 0–23 the TX slot of antennas 0–7 (3 bits each),
    /// bits 24–27 the slots per loop, bits 28–31 the antenna count. False (field left 0) when it
    /// does not fit: more than 8 antennas, a slot ≥ 8, more than 15 slots per loop.
    pub fn set_tdm_layout(&mut self, slots: &[usize], slots_per_loop: usize) -> bool {
        self.tdm_layout = 0;
        if slots.is_empty()
            || slots.len() > 8
            || slots_per_loop == 0
            || slots_per_loop > 15
            || slots.iter().any(|&s| s >= 8 || s >= slots_per_loop)
        {
            return false;
        }
        let mut v = 0u32;
        for (i, &s) in slots.iter().enumerate() {
            v |= (s as u32) << (3 * i);
        }
        self.tdm_layout = v | (slots_per_loop as u32) << 24 | (slots.len() as u32) << 28;
        true
    }

    /// The TDM-MIMO layout of `tdm_layout`, `None` when unknown (0) or inconsistent.
    pub fn tdm_layout(&self) -> Option<TdmLayout> {
        let v = self.tdm_layout;
        let antennas = (v >> 28) as usize;
        let per = ((v >> 24) & 0xF) as u8;
        if antennas == 0 || antennas > 8 || per == 0 {
            return None;
        }
        let mut slots = [0u8; 8];
        for (i, s) in slots.iter_mut().enumerate().take(antennas) {
            *s = ((v >> (3 * i)) & 7) as u8;
            if *s >= per {
                return None;
            }
        }
        Some(TdmLayout {
            antennas,
            slots,
            slots_per_loop: per,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(C32, re), 0);
        assert_eq!(offset_of!(C32, im), 4);
        assert_eq!(offset_of!(RadCubeHeader, frame), 0);
        assert_eq!(offset_of!(RadCubeHeader, range_bins), 96);
        assert_eq!(offset_of!(RadCubeHeader, azimuth_bins), 100);
        assert_eq!(offset_of!(RadCubeHeader, doppler_bins), 104);
        assert_eq!(offset_of!(RadCubeHeader, flags), 108);
        assert_eq!(offset_of!(RadCubeHeader, range_resolution_m), 112);
        assert_eq!(offset_of!(RadCubeHeader, velocity_resolution_mps), 116);
        assert_eq!(offset_of!(RadCubeHeader, wavelength_m), 120);
        assert_eq!(offset_of!(RadCubeHeader, tdm_layout), 124);
        // SAFETY: type_name only reads a static string.
        unsafe {
            assert_eq!(C32::type_name(), "rcmot.C32.v1");
            assert_eq!(RadCubeHeader::type_name(), "rcmot.RadCubeHeader.v1");
        }
    }

    #[test]
    fn tdm_layout_round_trips_and_rejects_what_does_not_fit() {
        let mut h = RadCubeHeader::default();
        assert_eq!(h.tdm_layout(), None, "zero is unknown");
        assert!(h.set_tdm_layout(&[0, 0, 0, 0, 2, 2, 2, 2], 3));
        let l = h.tdm_layout().unwrap();
        assert_eq!(l.antennas, 8);
        assert_eq!(l.slots, [0, 0, 0, 0, 2, 2, 2, 2]);
        assert_eq!(l.slots_per_loop, 3);
        assert!(h.set_tdm_layout(&[1, 0], 2));
        assert_eq!(h.tdm_layout().unwrap().slots[..2], [1, 0]);
        for (slots, per) in [
            (&[0usize; 9][..], 3),
            (&[3][..], 3),
            (&[0][..], 0),
            (&[0][..], 16),
        ] {
            assert!(!h.set_tdm_layout(slots, per), "{slots:?} / {per}");
            assert_eq!(h.tdm_layout, 0);
        }
        h.tdm_layout = 0x1F00_0007; // slot 7 of 15 is fine, but count 1 and slot ≥ per is not
        assert!(h.tdm_layout().is_some());
        h.tdm_layout = 0x1100_0007;
        assert_eq!(h.tdm_layout(), None);
    }

    #[test]
    fn bin_conventions() {
        let h = RadCubeHeader {
            range_bins: 256,
            azimuth_bins: 256,
            doppler_bins: 64,
            range_resolution_m: 0.2,
            velocity_resolution_mps: 0.1,
            ..Default::default()
        };
        assert_eq!(h.len(), 256 * 256 * 64);
        assert_eq!(h.index(1, 2, 3), (256 + 2) * 64 + 3);
        assert_eq!(h.sin_azimuth(128.0), 0.0);
        assert!(h.sin_azimuth(192.0) > 0.0); // bins above A/2 lie to the right
        assert_eq!(h.velocity_mps(32.0), 0.0);
        assert!((h.velocity_mps(33.0) - 0.1).abs() < 1e-6);
        assert!((h.range_m(10.0) - 2.0).abs() < 1e-6);
    }
}
