//! The rcmot shared-memory contract.
//!
//! Every type that crosses a process boundary lives here. Each is `#[repr(C)]`, derives
//! [`ZeroCopySend`], carries a versioned iceoryx2 type name (`rcmot.X.vN`) and has its size and
//! alignment pinned at compile time, so a process built against a different layout fails at
//! service open with an incompatible-type error instead of reading garbage. Change a layout → bump
//! its version suffix and the pinned sizes.
//!
//! Large tensors (`AdcFrame`, `RadCube`, camera frames) travel as `publish_subscribe::<[T]>()` slices with a
//! fixed user header; the payload is written in place into the loaned sample.
//!
//! ```
//! use shm_types::{C32, FrameHeader, Stage};
//! let mut h = FrameHeader::default();
//! h.stamp(Stage::RadarFft, 1_000);
//! assert_eq!(h.stage_publish_ns[Stage::RadarFft as usize], 1_000);
//! assert_eq!(std::mem::size_of::<C32>(), 8);
//! ```

#![warn(missing_docs)]

pub mod adc;
pub mod calibration;
pub mod camera;
pub mod classes;
pub mod detections;
pub mod header;
pub mod rad;
pub mod services;
pub mod telemetry;
pub mod tracks;

pub use adc::{AdcHeader, CI16};
pub use calibration::{CalibMode, Calibration};
pub use camera::{CameraFrameError, CameraFrameHeader, DEFAULT_MAX_FRAME_BYTES, PixelFormat};
pub use classes::ObjectClass;
pub use detections::{
    CameraDetection, CameraDetections, FEATURE_DIM, MAX_CAMERA_DETECTIONS, MAX_RADAR_DETECTIONS,
    RadarDetection, RadarDetections,
};
pub use header::{FrameHeader, MAX_STAGES, Stage};
pub use rad::{C32, RadCubeHeader, TdmLayout};
pub use services::{ServiceSizing, service_names};
pub use telemetry::{TELEMETRY_MAX_BYTES, TelemetryHeader};
pub use tracks::{
    MAX_SITE_TRACKS, MAX_TRACKS, SiteTrack, SiteTracks, Track, TrackState, TrackerKind, Tracks,
};

/// Monotonic clock (`CLOCK_MONOTONIC`) in nanoseconds: the time base of every `t_*_ns` stamp
/// inside one run. Comparable across processes on the same host.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Wall clock (`CLOCK_REALTIME`) in nanoseconds since the Unix epoch, used in recordings.
pub fn wall_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clk: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and both clock ids exist on Linux, so the call
    // only writes into `ts`.
    unsafe {
        libc::clock_gettime(clk, &mut ts);
    }
    (ts.tv_sec as u64)
        .wrapping_mul(1_000_000_000)
        .wrapping_add(ts.tv_nsec as u64)
}

/// Copies `s` into a fixed, NUL-padded byte array (truncating at a char boundary if too long).
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// Reads a NUL-padded fixed byte array written by [`fixed_str`].
pub fn str_from_fixed(bytes: &[u8]) -> &str {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    match std::str::from_utf8(&bytes[..end]) {
        Ok(s) => s,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_advance() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a);
        assert!(wall_ns() > 1_600_000_000_000_000_000);
    }

    #[test]
    fn fixed_strings_round_trip_and_truncate() {
        let f: [u8; 8] = fixed_str("radar_fft");
        assert_eq!(str_from_fixed(&f), "radar_ff");
        let g: [u8; 8] = fixed_str("ab");
        assert_eq!(str_from_fixed(&g), "ab");
        let h: [u8; 3] = fixed_str("aé"); // 'é' is 2 bytes: must not split it
        assert_eq!(str_from_fixed(&h), "aé");
        let i: [u8; 2] = fixed_str("aé");
        assert_eq!(str_from_fixed(&i), "a");
    }
}
