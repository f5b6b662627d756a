//! Camera frames: `camera_ingest` → `camera_detect` (and the recorder and viewer).
//!
//! Service payload: `[u8]` slice holding one image, rows top to bottom, `stride` bytes apart,
//! pixels as [`PixelFormat`] says, with user header [`CameraFrameHeader`]. The service's slice
//! length is the pipeline's maximum frame size (`[camera] max_width × max_height` in the
//! pipeline TOML, bytes of the widest format the source may give); a frame uses the first
//! [`CameraFrameHeader::payload_bytes`] bytes. The source writes the pixels once into the loaned
//! sample; every consumer reads them in place.
//!
//! The frame's [`FrameHeader::t_capture_ns`] is the end of exposure on CLOCK_MONOTONIC (a
//! source maps its own buffer clock to it) and `t_sensor_wall_ns` the wall clock of the same
//! instant.

use crate::header::FrameHeader;
use iceoryx2::prelude::*;

/// Pixel layout of a [`CameraFrameHeader`]'s payload. Stored as `u32` in the header; unknown
/// values are refused by [`PixelFormat::from_u32`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// 8-bit R, G, B per pixel, 3 bytes, in that order.
    Rgb8 = 1,
    /// 8-bit luma, 1 byte per pixel.
    Gray8 = 2,
    /// Y plane (`height` rows of `stride` bytes) then interleaved U, V at half resolution
    /// (`height / 2` rows of `stride` bytes). Even width and height.
    Nv12 = 3,
    /// Packed Y0 U Y1 V, 2 bytes per pixel. Even width.
    Yuyv = 4,
    /// 8-bit B, G, R per pixel (OpenCV order), 3 bytes.
    Bgr8 = 5,
}

impl PixelFormat {
    /// Every format, in code order.
    pub const ALL: [PixelFormat; 5] = [
        PixelFormat::Rgb8,
        PixelFormat::Gray8,
        PixelFormat::Nv12,
        PixelFormat::Yuyv,
        PixelFormat::Bgr8,
    ];

    /// The format stored as `code`, if it is one.
    pub fn from_u32(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|f| *f as u32 == code)
    }

    /// Lowercase name, as used in configs and reports (`rgb8`, `gray8`, `nv12`, `yuyv`, `bgr8`).
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Gray8 => "gray8",
            PixelFormat::Nv12 => "nv12",
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Bgr8 => "bgr8",
        }
    }

    /// The format named `name` (see [`PixelFormat::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Bytes of one row's pixels (the least valid stride) at `width`.
    pub fn min_stride(self, width: u32) -> u64 {
        let w = u64::from(width);
        match self {
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3 * w,
            PixelFormat::Gray8 | PixelFormat::Nv12 => w,
            PixelFormat::Yuyv => 2 * w,
        }
    }

    /// Bytes of a whole image of `height` rows `stride` bytes apart.
    pub fn image_bytes(self, stride: u32, height: u32) -> u64 {
        let rows = match self {
            PixelFormat::Nv12 => u64::from(height) + u64::from(height).div_ceil(2),
            _ => u64::from(height),
        };
        rows * u64::from(stride)
    }
}

/// User header of a camera frame sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("rcmot.CameraFrameHeader.v1")]
pub struct CameraFrameHeader {
    /// Frame identity and timing (`seq` per camera, gap-free unless frames were dropped).
    pub frame: FrameHeader,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Bytes from the start of one row to the next (≥ [`PixelFormat::min_stride`]).
    pub stride: u32,
    /// [`PixelFormat`] code.
    pub format: u32,
    /// Bytes of the payload this frame uses (= `format.image_bytes(stride, height)`).
    pub payload_bytes: u64,
    /// Frames the source dropped before this one since the previous published frame (its
    /// queue was full, or the camera skipped them); 0 normally.
    pub dropped_before: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

const _: () = assert!(core::mem::size_of::<CameraFrameHeader>() == 128);
const _: () = assert!(core::mem::align_of::<CameraFrameHeader>() == 8);

/// Why a [`CameraFrameHeader`] does not describe a readable image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraFrameError {
    /// The `format` code is not a [`PixelFormat`].
    UnknownFormat(u32),
    /// Width or height is 0, or odd where the format needs even.
    BadSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// The format.
        format: PixelFormat,
    },
    /// `stride` is less than a row's pixels.
    StrideTooSmall {
        /// The header's stride.
        stride: u32,
        /// The least valid stride.
        min: u64,
    },
    /// `payload_bytes` disagrees with the size, or exceeds the sample's slice.
    PayloadMismatch {
        /// The header's payload bytes.
        payload_bytes: u64,
        /// What the size and format need.
        expected: u64,
        /// The sample's slice length.
        slice_len: usize,
    },
}

impl core::fmt::Display for CameraFrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::UnknownFormat(c) => write!(f, "unknown pixel format code {c}"),
            Self::BadSize {
                width,
                height,
                format,
            } => write!(f, "bad image size {width}×{height} for {}", format.name()),
            Self::StrideTooSmall { stride, min } => {
                write!(f, "stride {stride} is less than a row's {min} bytes")
            }
            Self::PayloadMismatch {
                payload_bytes,
                expected,
                slice_len,
            } => write!(
                f,
                "payload_bytes {payload_bytes} but the image needs {expected} and the sample holds {slice_len}"
            ),
        }
    }
}

impl std::error::Error for CameraFrameError {}

impl CameraFrameHeader {
    /// A header for a tightly packed image (`stride` = a row's pixels), `payload_bytes` set.
    pub fn packed(frame: FrameHeader, width: u32, height: u32, format: PixelFormat) -> Self {
        let stride = format.min_stride(width).min(u64::from(u32::MAX)) as u32;
        Self {
            frame,
            width,
            height,
            stride,
            format: format as u32,
            payload_bytes: format.image_bytes(stride, height),
            dropped_before: 0,
            reserved: 0,
        }
    }

    /// Checks that the header describes an image that fits a sample of `slice_len` bytes, and
    /// returns its format. Consumers call this before reading pixels: a header from a
    /// misbehaving or mismatched producer is refused, never read out of bounds.
    pub fn validate(&self, slice_len: usize) -> Result<PixelFormat, CameraFrameError> {
        let format = PixelFormat::from_u32(self.format)
            .ok_or(CameraFrameError::UnknownFormat(self.format))?;
        let needs_even_w = matches!(format, PixelFormat::Nv12 | PixelFormat::Yuyv);
        let needs_even_h = matches!(format, PixelFormat::Nv12);
        if self.width == 0
            || self.height == 0
            || (needs_even_w && self.width % 2 == 1)
            || (needs_even_h && self.height % 2 == 1)
        {
            return Err(CameraFrameError::BadSize {
                width: self.width,
                height: self.height,
                format,
            });
        }
        let min = format.min_stride(self.width);
        if u64::from(self.stride) < min {
            return Err(CameraFrameError::StrideTooSmall {
                stride: self.stride,
                min,
            });
        }
        let expected = format.image_bytes(self.stride, self.height);
        if self.payload_bytes != expected || expected > slice_len as u64 {
            return Err(CameraFrameError::PayloadMismatch {
                payload_bytes: self.payload_bytes,
                expected,
                slice_len,
            });
        }
        Ok(format)
    }
}

/// Default maximum frame the camera service is sized for when the pipeline does not say:
/// 1280×720 RGB8 (2.6 MiB per sample).
pub const DEFAULT_MAX_FRAME_BYTES: usize = 1280 * 720 * 3;

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn layout_is_pinned() {
        assert_eq!(offset_of!(CameraFrameHeader, frame), 0);
        assert_eq!(offset_of!(CameraFrameHeader, width), 96);
        assert_eq!(offset_of!(CameraFrameHeader, height), 100);
        assert_eq!(offset_of!(CameraFrameHeader, stride), 104);
        assert_eq!(offset_of!(CameraFrameHeader, format), 108);
        assert_eq!(offset_of!(CameraFrameHeader, payload_bytes), 112);
        assert_eq!(offset_of!(CameraFrameHeader, dropped_before), 120);
        // SAFETY: type_name only reads a static string.
        let name = unsafe { CameraFrameHeader::type_name() };
        assert_eq!(name, "rcmot.CameraFrameHeader.v1");
    }

    #[test]
    fn formats_round_trip_and_size() {
        for f in PixelFormat::ALL {
            assert_eq!(PixelFormat::from_u32(f as u32), Some(f));
            assert_eq!(PixelFormat::from_name(f.name()), Some(f));
        }
        assert_eq!(PixelFormat::from_u32(0), None);
        assert_eq!(PixelFormat::Rgb8.image_bytes(1920, 480), 640 * 480 * 3);
        assert_eq!(PixelFormat::Nv12.image_bytes(640, 480), 640 * 720);
        assert_eq!(PixelFormat::Yuyv.min_stride(640), 1280);
    }

    #[test]
    fn validate_refuses_what_cannot_be_read() {
        let h = CameraFrameHeader::packed(FrameHeader::default(), 640, 480, PixelFormat::Rgb8);
        assert_eq!(h.validate(640 * 480 * 3), Ok(PixelFormat::Rgb8));
        assert!(matches!(
            h.validate(640 * 480 * 3 - 1),
            Err(CameraFrameError::PayloadMismatch { .. })
        ));
        let mut bad = h;
        bad.format = 99;
        assert_eq!(
            bad.validate(usize::MAX),
            Err(CameraFrameError::UnknownFormat(99))
        );
        let mut bad = h;
        bad.stride = 100;
        assert!(matches!(
            bad.validate(usize::MAX),
            Err(CameraFrameError::StrideTooSmall { .. })
        ));
        let odd = CameraFrameHeader::packed(FrameHeader::default(), 641, 480, PixelFormat::Nv12);
        assert!(matches!(
            odd.validate(usize::MAX),
            Err(CameraFrameError::BadSize { .. })
        ));
        let mut lie = h;
        lie.payload_bytes = 1;
        assert!(lie.validate(usize::MAX).is_err());
        // A huge declared size cannot overflow the checks.
        let big = CameraFrameHeader::packed(
            FrameHeader::default(),
            u32::MAX,
            u32::MAX,
            PixelFormat::Rgb8,
        );
        assert!(big.validate(usize::MAX).is_err());
    }
}
