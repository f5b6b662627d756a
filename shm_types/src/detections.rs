//! Detection lists: `radar_detect` / `camera_detect` → `calibrate`, `track`.
//!
//! Fixed capacity; a producer that finds more objects than fit sets `overflow` to the number it
//! could not store (never a silent truncation).

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// Length of the feature vector of every detection (the paper's 128-d common feature).
pub const FEATURE_DIM: usize = 128;
/// Capacity of [`RadarDetections`].
pub const MAX_RADAR_DETECTIONS: usize = 64;
/// Capacity of [`CameraDetections`].
pub const MAX_CAMERA_DETECTIONS: usize = 64;

/// One radar object detected on the range–azimuth map.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.RadarDetection.v1")]
pub struct RadarDetection {
    /// Range of the object centre in metres.
    pub range_m: f32,
    /// Azimuth in radians, positive to the right.
    pub azimuth_rad: f32,
    /// Radar-frame x (right) in metres: `range·sinθ`.
    pub x_m: f32,
    /// Radar-frame y (forward) in metres: `range·cosθ`.
    pub y_m: f32,
    /// Radial velocity in m/s, positive receding (not de-aliased).
    pub velocity_mps: f32,
    /// Peak power of the RA heatmap in dB.
    pub peak_power_db: f32,
    /// Peak SNR over the CFAR noise estimate in dB.
    pub snr_db: f32,
    /// RMS spread of the Doppler profile in m/s.
    pub doppler_spread_mps: f32,
    /// Extent along range in metres.
    pub extent_range_m: f32,
    /// Extent across range (arc length at the object's range) in metres.
    pub extent_cross_m: f32,
    /// Detection score in [0, 1] (1 for CFAR, the model's confidence for RadarYOLO).
    pub score: f32,
    /// Box in RA bins: first range bin (inclusive).
    pub range_bin_lo: u16,
    /// Box in RA bins: last range bin (inclusive).
    pub range_bin_hi: u16,
    /// Box in RA bins: first azimuth bin (inclusive).
    pub azimuth_bin_lo: u16,
    /// Box in RA bins: last azimuth bin (inclusive).
    pub azimuth_bin_hi: u16,
    /// Number of CFAR cells in the object.
    pub num_cells: u16,
    /// [`crate::ObjectClass`] as u8 (Unknown for CFAR).
    pub class: u8,
    /// Reserved, zero.
    pub reserved: u8,
    /// Feature vector from the RAD crop (see the detector's docs).
    pub feature: [f32; FEATURE_DIM],
}

const _: () = assert!(core::mem::size_of::<RadarDetection>() == 568);
const _: () = assert!(core::mem::align_of::<RadarDetection>() == 4);

impl RadarDetection {
    /// An all-zero detection.
    pub const ZERO: Self = Self {
        range_m: 0.0,
        azimuth_rad: 0.0,
        x_m: 0.0,
        y_m: 0.0,
        velocity_mps: 0.0,
        peak_power_db: 0.0,
        snr_db: 0.0,
        doppler_spread_mps: 0.0,
        extent_range_m: 0.0,
        extent_cross_m: 0.0,
        score: 0.0,
        range_bin_lo: 0,
        range_bin_hi: 0,
        azimuth_bin_lo: 0,
        azimuth_bin_hi: 0,
        num_cells: 0,
        class: 0,
        reserved: 0,
        feature: [0.0; FEATURE_DIM],
    };
}

impl Default for RadarDetection {
    fn default() -> Self {
        Self::ZERO
    }
}

/// All radar detections of one radar frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.RadarDetections.v1")]
pub struct RadarDetections {
    /// Frame identity and timing (from the RAD cube, plus the detect stamp).
    pub frame: FrameHeader,
    /// Valid entries in `detections`.
    pub count: u32,
    /// Objects found beyond the capacity and not stored.
    pub overflow: u32,
    /// The detections; only the first `count` are valid.
    pub detections: [RadarDetection; MAX_RADAR_DETECTIONS],
}

const _: () = assert!(core::mem::size_of::<RadarDetections>() == 96 + 8 + 568 * 64);
const _: () = assert!(core::mem::align_of::<RadarDetections>() == 8);

impl RadarDetections {
    /// An empty list.
    pub const EMPTY: Self = Self {
        frame: FrameHeader {
            seq: 0,
            t_capture_ns: 0,
            t_sensor_wall_ns: 0,
            stage_publish_ns: [0; crate::MAX_STAGES],
            source_id: 0,
            flags: 0,
        },
        count: 0,
        overflow: 0,
        detections: [RadarDetection::ZERO; MAX_RADAR_DETECTIONS],
    };

    /// The valid detections.
    pub fn as_slice(&self) -> &[RadarDetection] {
        &self.detections[..(self.count as usize).min(MAX_RADAR_DETECTIONS)]
    }

    /// The valid detections, to change in place (e.g. to fill their features).
    pub fn as_mut_slice(&mut self) -> &mut [RadarDetection] {
        &mut self.detections[..(self.count as usize).min(MAX_RADAR_DETECTIONS)]
    }

    /// Removes all detections (keeps the header).
    pub fn clear(&mut self) {
        self.count = 0;
        self.overflow = 0;
    }

    /// Appends `d`; when full, counts it in `overflow` and returns false.
    pub fn push(&mut self, d: RadarDetection) -> bool {
        let n = self.count as usize;
        if n < MAX_RADAR_DETECTIONS {
            self.detections[n] = d;
            self.count += 1;
            true
        } else {
            self.overflow += 1;
            false
        }
    }
}

impl Default for RadarDetections {
    fn default() -> Self {
        Self::EMPTY
    }
}

/// One camera detection (image pixels, u right, v down, origin top-left).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.CameraDetection.v1")]
pub struct CameraDetection {
    /// Box left edge (px).
    pub u0: f32,
    /// Box top edge (px).
    pub v0: f32,
    /// Box right edge (px).
    pub u1: f32,
    /// Box bottom edge (px).
    pub v1: f32,
    /// Detector confidence in [0, 1].
    pub confidence: f32,
    /// Ground point u: bottom centre of the box.
    pub ground_u: f32,
    /// Ground point v: bottom edge of the box.
    pub ground_v: f32,
    /// [`crate::ObjectClass`] as u8.
    pub class: u8,
    /// Reserved, zero.
    pub reserved: [u8; 3],
    /// Image feature vector (see the camera process docs).
    pub feature: [f32; FEATURE_DIM],
}

const _: () = assert!(core::mem::size_of::<CameraDetection>() == 544);
const _: () = assert!(core::mem::align_of::<CameraDetection>() == 4);

impl CameraDetection {
    /// An all-zero detection.
    pub const ZERO: Self = Self {
        u0: 0.0,
        v0: 0.0,
        u1: 0.0,
        v1: 0.0,
        confidence: 0.0,
        ground_u: 0.0,
        ground_v: 0.0,
        class: 0,
        reserved: [0; 3],
        feature: [0.0; FEATURE_DIM],
    };

    /// A detection from a box, with the ground point set to the bottom centre.
    pub fn from_box(class: crate::ObjectClass, confidence: f32, b: [f32; 4]) -> Self {
        Self {
            u0: b[0],
            v0: b[1],
            u1: b[2],
            v1: b[3],
            confidence,
            ground_u: 0.5 * (b[0] + b[2]),
            ground_v: b[3],
            class: class as u8,
            ..Self::ZERO
        }
    }
}

impl Default for CameraDetection {
    fn default() -> Self {
        Self::ZERO
    }
}

/// All camera detections of one camera frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rcmot.CameraDetections.v1")]
pub struct CameraDetections {
    /// Frame identity and timing.
    pub frame: FrameHeader,
    /// Image width in pixels.
    pub image_width: u32,
    /// Image height in pixels.
    pub image_height: u32,
    /// Valid entries in `detections`.
    pub count: u32,
    /// Objects found beyond the capacity and not stored.
    pub overflow: u32,
    /// The detections; only the first `count` are valid.
    pub detections: [CameraDetection; MAX_CAMERA_DETECTIONS],
}

const _: () = assert!(core::mem::size_of::<CameraDetections>() == 96 + 16 + 544 * 64);
const _: () = assert!(core::mem::align_of::<CameraDetections>() == 8);

impl CameraDetections {
    /// An empty list.
    pub const EMPTY: Self = Self {
        frame: RadarDetections::EMPTY.frame,
        image_width: 0,
        image_height: 0,
        count: 0,
        overflow: 0,
        detections: [CameraDetection::ZERO; MAX_CAMERA_DETECTIONS],
    };

    /// The valid detections.
    pub fn as_slice(&self) -> &[CameraDetection] {
        &self.detections[..(self.count as usize).min(MAX_CAMERA_DETECTIONS)]
    }

    /// The valid detections, to change in place (e.g. to fill their features).
    pub fn as_mut_slice(&mut self) -> &mut [CameraDetection] {
        &mut self.detections[..(self.count as usize).min(MAX_CAMERA_DETECTIONS)]
    }

    /// Removes all detections (keeps the header and image size).
    pub fn clear(&mut self) {
        self.count = 0;
        self.overflow = 0;
    }

    /// Appends `d`; when full, counts it in `overflow` and returns false.
    pub fn push(&mut self, d: CameraDetection) -> bool {
        let n = self.count as usize;
        if n < MAX_CAMERA_DETECTIONS {
            self.detections[n] = d;
            self.count += 1;
            true
        } else {
            self.overflow += 1;
            false
        }
    }
}

impl Default for CameraDetections {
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
        assert_eq!(offset_of!(RadarDetection, range_m), 0);
        assert_eq!(offset_of!(RadarDetection, score), 40);
        assert_eq!(offset_of!(RadarDetection, range_bin_lo), 44);
        assert_eq!(offset_of!(RadarDetection, num_cells), 52);
        assert_eq!(offset_of!(RadarDetection, class), 54);
        assert_eq!(offset_of!(RadarDetection, feature), 56);
        assert_eq!(offset_of!(RadarDetections, count), 96);
        assert_eq!(offset_of!(RadarDetections, overflow), 100);
        assert_eq!(offset_of!(RadarDetections, detections), 104);
        assert_eq!(offset_of!(CameraDetection, confidence), 16);
        assert_eq!(offset_of!(CameraDetection, class), 28);
        assert_eq!(offset_of!(CameraDetection, feature), 32);
        assert_eq!(offset_of!(CameraDetections, image_width), 96);
        assert_eq!(offset_of!(CameraDetections, count), 104);
        assert_eq!(offset_of!(CameraDetections, detections), 112);
        // SAFETY: type_name only reads a static string.
        unsafe {
            assert_eq!(RadarDetections::type_name(), "rcmot.RadarDetections.v1");
            assert_eq!(CameraDetections::type_name(), "rcmot.CameraDetections.v1");
        }
    }

    #[test]
    fn overflow_is_counted() {
        let mut l = Box::new(RadarDetections::EMPTY);
        for i in 0..(MAX_RADAR_DETECTIONS + 3) {
            let d = RadarDetection {
                range_m: i as f32,
                ..RadarDetection::ZERO
            };
            assert_eq!(l.push(d), i < MAX_RADAR_DETECTIONS);
        }
        assert_eq!(l.as_slice().len(), MAX_RADAR_DETECTIONS);
        assert_eq!(l.overflow, 3);
        l.clear();
        assert!(l.as_slice().is_empty());

        let mut c = Box::new(CameraDetections::EMPTY);
        c.count = 1000; // corrupt count never reads out of bounds
        assert_eq!(c.as_slice().len(), MAX_CAMERA_DETECTIONS);
        c.clear();
        assert!(c.push(CameraDetection::from_box(
            crate::ObjectClass::Car,
            0.9,
            [10.0, 20.0, 30.0, 60.0]
        )));
        assert_eq!(c.as_slice()[0].ground_u, 20.0);
        assert_eq!(c.as_slice()[0].ground_v, 60.0);
    }
}
