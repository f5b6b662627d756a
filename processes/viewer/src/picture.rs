//! Images for the view: camera frames downscaled to RGB, the RA power map as a colour heatmap,
//! and their JPEG / PNG encodings.
//!
//! Downscaling is integer decimation (every `k`-th pixel of every `k`-th row, `k` the smallest
//! factor that fits the maximum width): cheap enough for the receive loop, which copies the
//! reduced image out of the shared-memory sample and hands it to the encoder thread.

use image::ImageEncoder as _;
use shm_types::{CameraFrameHeader, PixelFormat, RadCubeHeader};

/// Errors of [`encode`].
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The buffer does not hold `width × height` RGB pixels.
    #[error("{len} bytes is not a {width}×{height} RGB image")]
    BadSize {
        /// Buffer length.
        len: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// The encoder failed.
    #[error("encoding {format}: {source}")]
    Codec {
        /// `jpeg` or `png`.
        format: &'static str,
        /// The cause.
        source: image::ImageError,
    },
}

/// Errors of [`ra_heatmap`].
#[derive(Debug, thiserror::Error)]
pub enum HeatmapError {
    /// The header's range × azimuth does not match the payload.
    #[error("RA map header says {range_bins}×{azimuth_bins} cells, payload has {len}")]
    Mismatch {
        /// Range bins.
        range_bins: u32,
        /// Azimuth bins.
        azimuth_bins: u32,
        /// Payload length.
        len: usize,
    },
}

/// Decimation factor and output size for an image of `width × height` shown at most
/// `max_width` wide.
pub fn scaled_size(width: u32, height: u32, max_width: u32) -> (u32, u32, u32) {
    let k = width.div_ceil(max_width.max(1)).max(1);
    (k, (width / k).max(1), (height / k).max(1))
}

/// An RGB image owned by the viewer.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Rgb {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// `width × height × 3` bytes, rows top to bottom.
    pub data: Vec<u8>,
}

fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    // BT.601 limited range.
    let c = (i32::from(y) - 16).max(0) * 298;
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let clamp = |x: i32| ((x + 128) >> 8).clamp(0, 255) as u8;
    [
        clamp(c + 409 * e),
        clamp(c - 100 * d - 208 * e),
        clamp(c + 516 * d),
    ]
}

/// Downscales a validated camera frame (`format` from [`CameraFrameHeader::validate`]) into
/// `out` (its buffer is reused).
pub fn downscale_frame(
    header: &CameraFrameHeader,
    format: PixelFormat,
    pixels: &[u8],
    max_width: u32,
    out: &mut Rgb,
) {
    let (k, ow, oh) = scaled_size(header.width, header.height, max_width);
    let stride = header.stride as usize;
    let (k, ow, oh) = (k as usize, ow as usize, oh as usize);
    out.width = ow as u32;
    out.height = oh as u32;
    out.data.clear();
    out.data.reserve(ow * oh * 3);
    let uv_plane = stride * header.height as usize;
    for oy in 0..oh {
        let y = oy * k;
        let row = &pixels[y * stride..];
        for ox in 0..ow {
            let x = ox * k;
            let px = match format {
                PixelFormat::Rgb8 => [row[3 * x], row[3 * x + 1], row[3 * x + 2]],
                PixelFormat::Bgr8 => [row[3 * x + 2], row[3 * x + 1], row[3 * x]],
                PixelFormat::Gray8 => [row[x]; 3],
                PixelFormat::Yuyv => {
                    let pair = 4 * (x / 2);
                    yuv_to_rgb(row[2 * x], row[pair + 1], row[pair + 3])
                }
                PixelFormat::Nv12 => {
                    let uv = uv_plane + (y / 2) * stride + 2 * (x / 2);
                    yuv_to_rgb(row[x], pixels[uv], pixels[uv + 1])
                }
            };
            out.data.extend_from_slice(&px);
        }
    }
}

/// A perceptual dark-to-bright colour map (black → purple → orange → yellow), `t` in 0..1.
pub fn colormap(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.0, 0.0, 4.0],
        [87.0, 16.0, 110.0],
        [188.0, 55.0, 84.0],
        [249.0, 142.0, 9.0],
        [252.0, 255.0, 164.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let f = t * (STOPS.len() - 1) as f32;
    let i = (f as usize).min(STOPS.len() - 2);
    let w = f - i as f32;
    let mix = |c: usize| (STOPS[i][c] * (1.0 - w) + STOPS[i + 1][c] * w).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// The RA power map as a colour image: `10·log10` power, the top `dynamic_range_db` below the
/// frame's maximum mapped through [`colormap`]; far range at the top, azimuth bins left to
/// right. Decimated to at most `max_side` pixels per side.
pub fn ra_heatmap(
    header: &RadCubeHeader,
    power: &[f32],
    dynamic_range_db: f32,
    max_side: u32,
    out: &mut Rgb,
) -> Result<(), HeatmapError> {
    let (rb, ab) = (header.range_bins as usize, header.azimuth_bins as usize);
    if rb == 0 || ab == 0 || rb.checked_mul(ab) != Some(power.len()) {
        return Err(HeatmapError::Mismatch {
            range_bins: header.range_bins,
            azimuth_bins: header.azimuth_bins,
            len: power.len(),
        });
    }
    let kr = rb.div_ceil(max_side.max(1) as usize).max(1);
    let ka = ab.div_ceil(max_side.max(1) as usize).max(1);
    let (oh, ow) = (rb / kr, ab / ka);
    let max = power
        .iter()
        .copied()
        .filter(|p| p.is_finite())
        .fold(0.0f32, f32::max);
    let top_db = 10.0 * max.max(1e-30).log10();
    let span = dynamic_range_db.max(1.0);
    out.width = ow as u32;
    out.height = oh as u32;
    out.data.clear();
    out.data.reserve(ow * oh * 3);
    for oy in 0..oh {
        let r = (oh - 1 - oy) * kr;
        for ox in 0..ow {
            let p = power[r * ab + ox * ka];
            let db = 10.0 * p.max(1e-30).log10();
            out.data
                .extend_from_slice(&colormap(1.0 - (top_db - db) / span));
        }
    }
    Ok(())
}

/// Encodes `img` as JPEG (`quality` 1..=100) or, with `quality == 0`, PNG.
pub fn encode(img: &Rgb, quality: u8, out: &mut Vec<u8>) -> Result<&'static str, EncodeError> {
    if img.data.len() != img.width as usize * img.height as usize * 3 || img.width == 0 {
        return Err(EncodeError::BadSize {
            len: img.data.len(),
            width: img.width,
            height: img.height,
        });
    }
    out.clear();
    let t = image::ExtendedColorType::Rgb8;
    if quality == 0 {
        image::codecs::png::PngEncoder::new_with_quality(
            &mut *out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        )
        .write_image(&img.data, img.width, img.height, t)
        .map_err(|source| EncodeError::Codec {
            format: "png",
            source,
        })?;
        Ok("png")
    } else {
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut *out, quality.min(100))
            .encode(&img.data, img.width, img.height, t)
            .map_err(|source| EncodeError::Codec {
                format: "jpeg",
                source,
            })?;
        Ok("jpeg")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::FrameHeader;

    #[test]
    fn scaled_size_fits_the_width() {
        assert_eq!(scaled_size(1280, 720, 640), (2, 640, 360));
        assert_eq!(scaled_size(1281, 720, 640), (3, 427, 240));
        assert_eq!(scaled_size(320, 240, 640), (1, 320, 240));
    }

    #[test]
    fn every_format_downscales_to_the_same_colour() {
        let (w, h) = (8u32, 4u32);
        let rgb = [200u8, 100, 50];
        for format in PixelFormat::ALL {
            let hdr = CameraFrameHeader::packed(FrameHeader::default(), w, h, format);
            let mut px = vec![0u8; hdr.payload_bytes as usize];
            match format {
                PixelFormat::Rgb8 => px.chunks_mut(3).for_each(|c| c.copy_from_slice(&rgb)),
                PixelFormat::Bgr8 => px
                    .chunks_mut(3)
                    .for_each(|c| c.copy_from_slice(&[50, 100, 200])),
                PixelFormat::Gray8 => px.fill(128),
                PixelFormat::Yuyv => px
                    .chunks_mut(4)
                    .for_each(|c| c.copy_from_slice(&[128, 128, 128, 128])),
                PixelFormat::Nv12 => px.fill(128),
            }
            let f = hdr.validate(px.len()).unwrap();
            let mut out = Rgb::default();
            downscale_frame(&hdr, f, &px, 4, &mut out);
            assert_eq!((out.width, out.height), (4, 2), "{format:?}");
            let want = match format {
                PixelFormat::Rgb8 | PixelFormat::Bgr8 => rgb,
                PixelFormat::Gray8 => [128; 3],
                // Y = 128, neutral chroma: mid grey (BT.601 limited range).
                _ => [130; 3],
            };
            assert_eq!(&out.data[..3], &want, "{format:?}");
            assert_eq!(out.data.len(), 4 * 2 * 3);
        }
    }

    #[test]
    fn heatmap_puts_the_peak_at_full_scale_and_far_range_on_top() {
        let hdr = RadCubeHeader {
            range_bins: 4,
            azimuth_bins: 2,
            ..RadCubeHeader::default()
        };
        let mut p = vec![1e-3f32; 8];
        p[3 * 2 + 1] = 1.0; // far range, right azimuth
        let mut out = Rgb::default();
        ra_heatmap(&hdr, &p, 40.0, 256, &mut out).unwrap();
        assert_eq!((out.width, out.height), (2, 4));
        assert_eq!(&out.data[3..6], &colormap(1.0)); // row 0 = far range
        assert_eq!(&out.data[0..3], &colormap(0.25)); // -30 dB of 40
        assert!(ra_heatmap(&hdr, &p[..7], 40.0, 256, &mut out).is_err());
    }

    #[test]
    fn encodes_jpeg_and_png_and_refuses_a_bad_buffer() {
        let img = Rgb {
            width: 4,
            height: 2,
            data: vec![7; 24],
        };
        let mut out = Vec::new();
        assert_eq!(encode(&img, 80, &mut out).unwrap(), "jpeg");
        assert_eq!(&out[..2], &[0xFF, 0xD8]);
        assert_eq!(encode(&img, 0, &mut out).unwrap(), "png");
        assert_eq!(&out[1..4], b"PNG");
        let bad = Rgb { width: 5, ..img };
        assert!(encode(&bad, 80, &mut out).is_err());
    }
}
