//! The common frame header carried by every message.

use iceoryx2::prelude::*;

/// Number of stage stamp slots in a [`FrameHeader`]; indexed by [`Stage`].
pub const MAX_STAGES: usize = 8;

/// The pipeline stages that stamp a message when they publish it.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// `radar_ingest`: ADC frame complete and published.
    RadarIngest = 0,
    /// `radar_fft`: RAD cube published.
    RadarFft = 1,
    /// `radar_detect`: radar detections published.
    RadarDetect = 2,
    /// `camera_detect`: camera detections published.
    CameraDetect = 3,
    /// `calibrate`: calibration published.
    Calibrate = 4,
    /// `track`: tracks published.
    Track = 5,
    /// `camera_ingest`: camera frame published.
    CameraIngest = 6,
}

impl Stage {
    /// Every stage, in index order.
    pub const ALL: [Stage; 7] = [
        Stage::RadarIngest,
        Stage::RadarFft,
        Stage::RadarDetect,
        Stage::CameraDetect,
        Stage::Calibrate,
        Stage::Track,
        Stage::CameraIngest,
    ];

    /// Short lowercase name, as used in reports and process names.
    pub fn name(self) -> &'static str {
        match self {
            Stage::RadarIngest => "radar_ingest",
            Stage::RadarFft => "radar_fft",
            Stage::RadarDetect => "radar_detect",
            Stage::CameraDetect => "camera_detect",
            Stage::Calibrate => "calibrate",
            Stage::Track => "track",
            Stage::CameraIngest => "camera_ingest",
        }
    }
}

/// Header at the start of every message: identity and timing of the sensor frame it derives from.
///
/// All `*_ns` fields are `CLOCK_MONOTONIC` nanoseconds except `t_sensor_wall_ns`; `0` means
/// "not set / stage not passed".
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rcmot.FrameHeader.v1")]
pub struct FrameHeader {
    /// Sequence number of the sensor frame, per source, starting at 0, gap-free unless frames
    /// were lost upstream.
    pub seq: u64,
    /// Monotonic time at which the sensor frame was complete (last ADC byte / camera exposure end).
    pub t_capture_ns: u64,
    /// Wall-clock time of the sensor frame (from the recording when replaying).
    pub t_sensor_wall_ns: u64,
    /// Publish stamp of each stage the data passed, indexed by [`Stage`]; 0 = not passed.
    pub stage_publish_ns: [u64; MAX_STAGES],
    /// Identifies the producing source (e.g. radar 0, camera 0).
    pub source_id: u32,
    /// Bit flags, see the `FLAG_*` constants.
    pub flags: u32,
}

const _: () = assert!(core::mem::size_of::<FrameHeader>() == 96);
const _: () = assert!(core::mem::align_of::<FrameHeader>() == 8);

impl FrameHeader {
    /// The frame carries zero-filled data (lost UDP packets, truncated capture).
    pub const FLAG_INCOMPLETE: u32 = 1 << 0;
    /// The frame came from the simulator.
    pub const FLAG_SIMULATED: u32 = 1 << 1;
    /// The frame is replayed from a recording.
    pub const FLAG_REPLAYED: u32 = 1 << 2;

    /// Records that `stage` published this message at `t_ns`.
    pub fn stamp(&mut self, stage: Stage, t_ns: u64) {
        self.stage_publish_ns[stage as usize] = t_ns;
    }

    /// Publish stamp of `stage`, if it passed.
    pub fn stamp_of(&self, stage: Stage) -> Option<u64> {
        match self.stage_publish_ns[stage as usize] {
            0 => None,
            t => Some(t),
        }
    }

    /// Nanoseconds from capture to `t_ns` (0 if the capture time is unknown or later).
    pub fn age_ns(&self, t_ns: u64) -> u64 {
        if self.t_capture_ns == 0 {
            0
        } else {
            t_ns.saturating_sub(self.t_capture_ns)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(FrameHeader, seq), 0);
        assert_eq!(offset_of!(FrameHeader, t_capture_ns), 8);
        assert_eq!(offset_of!(FrameHeader, t_sensor_wall_ns), 16);
        assert_eq!(offset_of!(FrameHeader, stage_publish_ns), 24);
        assert_eq!(offset_of!(FrameHeader, source_id), 88);
        assert_eq!(offset_of!(FrameHeader, flags), 92);
        // SAFETY: type_name only reads a static string.
        assert_eq!(unsafe { FrameHeader::type_name() }, "rcmot.FrameHeader.v1");
    }

    #[test]
    fn stamps() {
        let mut h = FrameHeader {
            t_capture_ns: 100,
            ..Default::default()
        };
        assert_eq!(h.stamp_of(Stage::Track), None);
        h.stamp(Stage::Track, 250);
        assert_eq!(h.stamp_of(Stage::Track), Some(250));
        assert_eq!(h.age_ns(250), 150);
        assert_eq!(h.age_ns(50), 0);
        assert_eq!(Stage::ALL.len(), 7);
        assert!(Stage::ALL.iter().all(|s| (*s as usize) < MAX_STAGES));
    }
}
