//! Track lists: `track` → consumers (one service per tracker kind).

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// Capacity of [`Tracks`].
pub const MAX_TRACKS: usize = 64;

/// Which tracker produced a track list.
#[repr(u32)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum TrackerKind {
    /// Radar-only tracker.
    Radar = 0,
    /// Camera-only tracker (positions via the calibration).
    Camera = 1,
    /// Radar–camera fusion tracker (the main output).
    #[default]
    Fusion = 2,
}

impl TrackerKind {
    /// All kinds.
    pub const ALL: [TrackerKind; 3] =
        [TrackerKind::Radar, TrackerKind::Camera, TrackerKind::Fusion];

    /// Lowercase name (`radar` | `camera` | `fusion`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Radar => "radar",
            Self::Camera => "camera",
            Self::Fusion => "fusion",
        }
    }

    /// Decodes the stored `u32` (unknown values are `Fusion`).
    pub fn from_u32(v: u32) -> Self {
        match v {
            0 => Self::Radar,
            1 => Self::Camera,
            _ => Self::Fusion,
        }
    }
}

/// Life-cycle state of a track.
#[repr(u8)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum TrackState {
    /// Not yet confirmed (fewer than M hits in N frames).
    #[default]
    Tentative = 0,
    /// Confirmed.
    Confirmed = 1,
    /// Confirmed, but missed in the latest update (coasting on prediction).
    Coasting = 2,
}

/// One track, radar frame, metres.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rcmot.Track.v1")]
pub struct Track {
    /// Track id: monotonic per tracker, never reused.
    pub id: u64,
    /// x (right), m.
    pub x_m: f32,
    /// y (forward), m.
    pub y_m: f32,
    /// Velocity along x, m/s.
    pub vx_mps: f32,
    /// Velocity along y, m/s.
    pub vy_mps: f32,
    /// Position standard deviation (sqrt of the mean positional variance), m.
    pub pos_std_m: f32,
    /// Hits since birth.
    pub hits: u32,
    /// Consecutive misses.
    pub misses: u32,
    /// [`crate::ObjectClass`] as u8 (vote over camera-labelled hits).
    pub class: u8,
    /// [`TrackState`] as u8.
    pub state: u8,
    /// Bit flags of the sensors that updated the track in this frame (`SRC_*`).
    pub sources: u8,
    /// Reserved, zero.
    pub reserved: u8,
}

const _: () = assert!(core::mem::size_of::<Track>() == 40);
const _: () = assert!(core::mem::align_of::<Track>() == 8);

impl Track {
    /// Updated by a radar detection in this frame.
    pub const SRC_RADAR: u8 = 1 << 0;
    /// Updated by a camera detection in this frame.
    pub const SRC_CAMERA: u8 = 1 << 1;
}

/// Tracks of one tracker after one update.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.Tracks.v1")]
pub struct Tracks {
    /// Header of the frame that drove the update (radar frame, or camera frame when the radar is down).
    pub frame: FrameHeader,
    /// Time of the update (state time of the tracks), monotonic ns.
    pub t_update_ns: u64,
    /// [`TrackerKind`] as u32.
    pub tracker: u32,
    /// Valid entries in `tracks`.
    pub count: u32,
    /// Tracks not stored for lack of room.
    pub overflow: u32,
    /// Bit flags, see `FLAG_*`.
    pub flags: u32,
    /// The tracks (confirmed and coasting only); the first `count` are valid.
    pub tracks: [Track; MAX_TRACKS],
}

const _: () = assert!(core::mem::size_of::<Tracks>() == 96 + 24 + 40 * 64);
const _: () = assert!(core::mem::align_of::<Tracks>() == 8);

impl Tracks {
    /// No radar frame was available for this update (camera only).
    pub const FLAG_RADAR_MISSING: u32 = 1 << 0;
    /// No camera frame was available for this update (radar only).
    pub const FLAG_CAMERA_MISSING: u32 = 1 << 1;
    /// No calibration existed: camera detections could not be placed.
    pub const FLAG_UNCALIBRATED: u32 = 1 << 2;

    /// An empty list.
    pub const EMPTY: Self = Self {
        frame: crate::RadarDetections::EMPTY.frame,
        t_update_ns: 0,
        tracker: TrackerKind::Fusion as u32,
        count: 0,
        overflow: 0,
        flags: 0,
        tracks: [Track {
            id: 0,
            x_m: 0.0,
            y_m: 0.0,
            vx_mps: 0.0,
            vy_mps: 0.0,
            pos_std_m: 0.0,
            hits: 0,
            misses: 0,
            class: 0,
            state: 0,
            sources: 0,
            reserved: 0,
        }; MAX_TRACKS],
    };

    /// The valid tracks.
    pub fn as_slice(&self) -> &[Track] {
        &self.tracks[..(self.count as usize).min(MAX_TRACKS)]
    }

    /// Removes all tracks.
    pub fn clear(&mut self) {
        self.count = 0;
        self.overflow = 0;
    }

    /// Appends `t`; when full, counts it in `overflow` and returns false.
    pub fn push(&mut self, t: Track) -> bool {
        let n = self.count as usize;
        if n < MAX_TRACKS {
            self.tracks[n] = t;
            self.count += 1;
            true
        } else {
            self.overflow += 1;
            false
        }
    }
}

impl Default for Tracks {
    fn default() -> Self {
        Self::EMPTY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(Track, id), 0);
        assert_eq!(offset_of!(Track, x_m), 8);
        assert_eq!(offset_of!(Track, hits), 28);
        assert_eq!(offset_of!(Track, class), 36);
        assert_eq!(offset_of!(Tracks, t_update_ns), 96);
        assert_eq!(offset_of!(Tracks, tracker), 104);
        assert_eq!(offset_of!(Tracks, count), 108);
        assert_eq!(offset_of!(Tracks, tracks), 120);
        // SAFETY: type_name only reads a static string.
        assert_eq!(unsafe { Tracks::type_name() }, "rcmot.Tracks.v1");
    }

    #[test]
    fn push_and_overflow() {
        let mut t = Box::new(Tracks::EMPTY);
        for i in 0..(MAX_TRACKS as u64 + 1) {
            t.push(Track {
                id: i,
                ..Default::default()
            });
        }
        assert_eq!(t.as_slice().len(), MAX_TRACKS);
        assert_eq!(t.overflow, 1);
        assert_eq!(TrackerKind::from_u32(1), TrackerKind::Camera);
    }
}

/// Capacity of [`SiteTracks`].
pub const MAX_SITE_TRACKS: usize = 256;

/// One object of the site picture (`rcmot-fleet`): site frame, metres.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rcmot.SiteTrack.v1")]
pub struct SiteTrack {
    /// Global id: one per road user for the whole run, kept through hand-offs between rigs,
    /// never reused.
    pub global_id: u64,
    /// x in the site frame, m.
    pub x_m: f32,
    /// y in the site frame, m.
    pub y_m: f32,
    /// Velocity along site x, m/s.
    pub vx_mps: f32,
    /// Velocity along site y, m/s.
    pub vy_mps: f32,
    /// Position standard deviation of the fused estimate, m.
    pub pos_std_m: f32,
    /// Bit `i` set: rig `i` (index in the fleet config) contributed to this update.
    pub rigs: u32,
    /// Milliseconds since any rig last saw the object (0 = seen in this update; coasting above).
    pub coast_ms: u32,
    /// [`crate::ObjectClass`] as u8.
    pub class: u8,
    /// [`TrackState`] as u8 (`Confirmed` or `Coasting`).
    pub state: u8,
    /// Number of rigs that contributed to this update.
    pub rig_count: u8,
    /// Reserved, zero.
    pub reserved: u8,
}

const _: () = assert!(core::mem::size_of::<SiteTrack>() == 40);
const _: () = assert!(core::mem::align_of::<SiteTrack>() == 8);

/// The site picture after one fleet update.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.SiteTracks.v1")]
pub struct SiteTracks {
    /// `seq`: update number; `t_capture_ns`: the state time of the tracks (site clock, wall ns);
    /// `t_sensor_wall_ns`: the same; `stage_publish_ns`: unused (the fleet runs on another host).
    pub frame: FrameHeader,
    /// Site time of the update (wall-clock ns of the site clock, the time the tracks are
    /// predicted to).
    pub t_site_ns: u64,
    /// Rigs whose data reached the fleet in the last second (bit per rig index).
    pub rigs_live: u32,
    /// Valid entries in `tracks`.
    pub count: u32,
    /// Tracks not stored for lack of room.
    pub overflow: u32,
    /// Rigs flagged with a clock offset (bit per rig index).
    pub rigs_clock_suspect: u32,
    /// The objects; the first `count` are valid.
    pub tracks: [SiteTrack; MAX_SITE_TRACKS],
}

const _: () = assert!(core::mem::size_of::<SiteTracks>() == 96 + 24 + 40 * MAX_SITE_TRACKS);
const _: () = assert!(core::mem::align_of::<SiteTracks>() == 8);

impl SiteTracks {
    /// An empty list.
    pub const EMPTY: Self = Self {
        frame: crate::RadarDetections::EMPTY.frame,
        t_site_ns: 0,
        rigs_live: 0,
        count: 0,
        overflow: 0,
        rigs_clock_suspect: 0,
        tracks: [SiteTrack {
            global_id: 0,
            x_m: 0.0,
            y_m: 0.0,
            vx_mps: 0.0,
            vy_mps: 0.0,
            pos_std_m: 0.0,
            rigs: 0,
            coast_ms: 0,
            class: 0,
            state: 0,
            rig_count: 0,
            reserved: 0,
        }; MAX_SITE_TRACKS],
    };

    /// The valid tracks.
    pub fn as_slice(&self) -> &[SiteTrack] {
        &self.tracks[..(self.count as usize).min(MAX_SITE_TRACKS)]
    }

    /// Removes all tracks.
    pub fn clear(&mut self) {
        self.count = 0;
        self.overflow = 0;
    }

    /// Appends `t`; when full, counts it in `overflow` and returns false.
    pub fn push(&mut self, t: SiteTrack) -> bool {
        let n = self.count as usize;
        if n < MAX_SITE_TRACKS {
            self.tracks[n] = t;
            self.count += 1;
            true
        } else {
            self.overflow += 1;
            false
        }
    }
}

impl Default for SiteTracks {
    fn default() -> Self {
        Self::EMPTY
    }
}

#[cfg(test)]
mod site_tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn site_layout_is_pinned() {
        assert_eq!(offset_of!(SiteTrack, global_id), 0);
        assert_eq!(offset_of!(SiteTrack, rigs), 28);
        assert_eq!(offset_of!(SiteTrack, class), 36);
        assert_eq!(offset_of!(SiteTracks, t_site_ns), 96);
        assert_eq!(offset_of!(SiteTracks, count), 108);
        assert_eq!(offset_of!(SiteTracks, tracks), 120);
        // SAFETY: type_name only reads a static string.
        assert_eq!(unsafe { SiteTracks::type_name() }, "rcmot.SiteTracks.v1");
    }
}
