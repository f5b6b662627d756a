//! Telemetry: every process → supervisor, periodically.
//!
//! Service payload: `[u8]` slice of at most [`TELEMETRY_MAX_BYTES`] holding the process's latency
//! histograms in the encoding of `rcmot-ipc::telemetry` (not on the per-frame path), with user
//! header [`TelemetryHeader`] carrying the frame accounting.

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// Maximum payload bytes of one telemetry sample.
pub const TELEMETRY_MAX_BYTES: usize = 256 * 1024;

/// Frame accounting and identity of one process, sent with its histograms.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rcmot.TelemetryHeader.v2")]
pub struct TelemetryHeader {
    /// Unused frame fields except `seq` (telemetry sequence) and `t_capture_ns` (send time).
    pub frame: FrameHeader,
    /// Process name, NUL-padded UTF-8 (see [`crate::fixed_str`]).
    pub process: [u8; 32],
    /// OS process id.
    pub pid: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Input frames received.
    pub received: u64,
    /// Frames fully processed and published.
    pub processed: u64,
    /// Frames dropped because a queue overflowed (iceoryx2 safe overflow, sequence gaps).
    pub dropped_overflow: u64,
    /// Frames dropped because they arrived too late to be useful.
    pub dropped_late: u64,
    /// Frames that failed processing (bad data); counted, not published.
    pub errors: u64,
    /// Sensor frames produced by a source (ingest/camera); 0 for other stages.
    pub produced: u64,
    /// Frames published with part of their data missing (e.g. lost UDP packets, zero-filled).
    pub incomplete: u64,
    /// Bytes of sensor data missing from published frames (zero-filled), cumulative.
    pub missing_bytes: u64,
    /// Input units rejected before they became frames (forged or stray packets, bad rows).
    pub rejected: u64,
    /// Reserved, zero.
    pub reserved2: u64,
}

const _: () = assert!(core::mem::size_of::<TelemetryHeader>() == 96 + 32 + 8 + 48 + 32);
const _: () = assert!(core::mem::align_of::<TelemetryHeader>() == 8);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(TelemetryHeader, process), 96);
        assert_eq!(offset_of!(TelemetryHeader, pid), 128);
        assert_eq!(offset_of!(TelemetryHeader, received), 136);
        assert_eq!(offset_of!(TelemetryHeader, produced), 176);
        assert_eq!(offset_of!(TelemetryHeader, incomplete), 184);
        assert_eq!(offset_of!(TelemetryHeader, missing_bytes), 192);
        assert_eq!(offset_of!(TelemetryHeader, rejected), 200);
        // SAFETY: type_name only reads a static string.
        let name = unsafe { TelemetryHeader::type_name() };
        assert_eq!(name, "rcmot.TelemetryHeader.v2");
    }
}
