//! The current radar–camera calibration: `calibrate` → `track`.
//!
//! Published with `history_size ≥ 1` so a late subscriber receives the current one at once.

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// Target plane of the homographies.
#[repr(u32)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum CalibMode {
    /// Image (u, v) → radar ground plane (x, y) in metres (default).
    #[default]
    Cartesian = 0,
    /// Image (u, v) → (range m, azimuth rad), the paper's RA plane.
    Polar = 1,
}

impl CalibMode {
    /// Decodes the stored `u32` (unknown values are `Cartesian`).
    pub fn from_u32(v: u32) -> Self {
        if v == 1 { Self::Polar } else { Self::Cartesian }
    }

    /// Lowercase name (`cartesian` | `polar`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Cartesian => "cartesian",
            Self::Polar => "polar",
        }
    }
}

/// Homographies from image pixels to the target plane, row-major 3×3, `p_target ~ H · (u, v, 1)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("rcmot.Calibration.v1")]
pub struct Calibration {
    /// Header of the latest frame that contributed.
    pub frame: FrameHeader,
    /// Incremented on every new estimate; 0 = never estimated.
    pub epoch: u64,
    /// [`CalibMode`] as u32.
    pub mode: u32,
    /// 1 when the Up/Down split is active (two matrices), 0 for a single matrix (`upper` only).
    pub split: u32,
    /// Image row at which the split happens (px); rows `v < split_v_px` use `upper`.
    pub split_v_px: f32,
    /// Image height used (px).
    pub image_height_px: f32,
    /// Target-from-image homography for the upper image part (or the single matrix).
    pub upper: [f64; 9],
    /// Target-from-image homography for the lower image part (ignored when `split == 0`).
    pub lower: [f64; 9],
    /// RANSAC inliers of `upper`.
    pub inliers_upper: u32,
    /// RANSAC inliers of `lower`.
    pub inliers_lower: u32,
    /// Median reprojection error radar → camera in pixels on the inliers.
    pub reproj_error_px: f32,
    /// Median error camera → radar in metres on the inliers.
    pub reproj_error_m: f32,
    /// Pairs in the sliding window when this estimate was made.
    pub window_pairs: u32,
    /// Bit flags, see `FLAG_*`.
    pub flags: u32,
}

const _: () = assert!(core::mem::size_of::<Calibration>() == 96 + 8 + 16 + 144 + 24);
const _: () = assert!(core::mem::align_of::<Calibration>() == 8);

impl Calibration {
    /// Decalibration was detected; this estimate uses fresh pairs only.
    pub const FLAG_REESTIMATED: u32 = 1 << 0;
    /// Loaded from a persisted `calibration.json` at start.
    pub const FLAG_FROM_FILE: u32 = 1 << 1;

    /// True once an estimate exists.
    pub fn is_valid(&self) -> bool {
        self.epoch > 0
    }

    /// The target plane.
    pub fn calib_mode(&self) -> CalibMode {
        CalibMode::from_u32(self.mode)
    }

    /// The matrix that applies to image row `v`.
    pub fn matrix_for(&self, v: f32) -> &[f64; 9] {
        if self.split != 0 && v >= self.split_v_px {
            &self.lower
        } else {
            &self.upper
        }
    }

    /// Maps an image point to the radar ground plane (x, y) in metres, converting from
    /// (range, azimuth) in polar mode. `None` if invalid or the point maps to infinity.
    pub fn radar_from_image(&self, u: f32, v: f32) -> Option<(f32, f32)> {
        if !self.is_valid() {
            return None;
        }
        let h = self.matrix_for(v);
        let (u, v) = (u as f64, v as f64);
        let w = h[6] * u + h[7] * v + h[8];
        if !w.is_finite() || w.abs() < 1e-12 {
            return None;
        }
        let a = (h[0] * u + h[1] * v + h[2]) / w;
        let b = (h[3] * u + h[4] * v + h[5]) / w;
        let (x, y) = match self.calib_mode() {
            CalibMode::Cartesian => (a, b),
            CalibMode::Polar => (a * b.sin(), a * b.cos()),
        };
        (x.is_finite() && y.is_finite()).then_some((x as f32, y as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(Calibration, epoch), 96);
        assert_eq!(offset_of!(Calibration, mode), 104);
        assert_eq!(offset_of!(Calibration, upper), 120);
        assert_eq!(offset_of!(Calibration, lower), 192);
        assert_eq!(offset_of!(Calibration, inliers_upper), 264);
        assert_eq!(offset_of!(Calibration, flags), 284);
        // SAFETY: type_name only reads a static string.
        assert_eq!(unsafe { Calibration::type_name() }, "rcmot.Calibration.v1");
    }

    #[test]
    fn mapping_uses_split_and_mode() {
        let mut c = Calibration {
            epoch: 1,
            split: 1,
            split_v_px: 320.0,
            upper: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            lower: [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        assert_eq!(c.radar_from_image(1.0, 10.0), Some((1.0, 10.0)));
        assert_eq!(c.radar_from_image(1.0, 400.0), Some((2.0, 800.0)));
        c.mode = CalibMode::Polar as u32;
        c.split = 0;
        c.upper = [0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]; // range 10, azimuth 0
        let (x, y) = c.radar_from_image(5.0, 5.0).unwrap();
        assert!(x.abs() < 1e-6 && (y - 10.0).abs() < 1e-6);
        assert_eq!(Calibration::default().radar_from_image(0.0, 0.0), None);
    }
}
