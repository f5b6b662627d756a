//! Raw ADC frames: `radar_ingest` → `radar_fft`.
//!
//! Service payload: `[CI16]` slice of length `chirps × rx × samples`, C order
//! `(chirp in transmit order, rx, sample)`, with user header [`AdcHeader`].

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// One complex int16 ADC sample (I, Q). Bit-compatible with a pair of little-endian int16.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rcmot.CI16.v1")]
pub struct CI16 {
    /// In-phase component.
    pub re: i16,
    /// Quadrature component.
    pub im: i16,
}

const _: () = assert!(core::mem::size_of::<CI16>() == 4);
const _: () = assert!(core::mem::align_of::<CI16>() == 2);

/// User header of an ADC frame sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rcmot.AdcHeader.v1")]
pub struct AdcHeader {
    /// Frame identity and timing.
    pub frame: FrameHeader,
    /// Chirps per frame (loops × TX slots), in transmit order.
    pub num_chirps: u32,
    /// Receive channels.
    pub num_rx: u32,
    /// Complex samples per chirp.
    pub num_samples: u32,
    /// UDP packets lost inside this frame (their bytes are zero-filled).
    pub lost_packets: u32,
    /// Bytes of this frame that were zero-filled (lost packets, truncated capture).
    pub zero_filled_bytes: u64,
}

const _: () = assert!(core::mem::size_of::<AdcHeader>() == 120);
const _: () = assert!(core::mem::align_of::<AdcHeader>() == 8);

impl AdcHeader {
    /// Number of `CI16` elements of the payload.
    pub fn len(&self) -> usize {
        self.num_chirps as usize * self.num_rx as usize * self.num_samples as usize
    }

    /// True when the header describes an empty frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(CI16, re), 0);
        assert_eq!(offset_of!(CI16, im), 2);
        assert_eq!(offset_of!(AdcHeader, frame), 0);
        assert_eq!(offset_of!(AdcHeader, num_chirps), 96);
        assert_eq!(offset_of!(AdcHeader, num_rx), 100);
        assert_eq!(offset_of!(AdcHeader, num_samples), 104);
        assert_eq!(offset_of!(AdcHeader, lost_packets), 108);
        assert_eq!(offset_of!(AdcHeader, zero_filled_bytes), 112);
        // SAFETY: type_name only reads a static string.
        unsafe {
            assert_eq!(CI16::type_name(), "rcmot.CI16.v1");
            assert_eq!(AdcHeader::type_name(), "rcmot.AdcHeader.v1");
        }
    }

    #[test]
    fn len_of_default_profile() {
        let h = AdcHeader {
            num_chirps: 192,
            num_rx: 4,
            num_samples: 256,
            ..Default::default()
        };
        assert_eq!(h.len(), 196_608);
        assert!(!h.is_empty());
    }
}
