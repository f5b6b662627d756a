//! Letterboxing camera frames straight from their pixel buffer (shared memory) into a model's
//! NCHW input tensor: RGB8, BGR8, GRAY8, NV12 and YUYV sources, bilinear or nearest sampling,
//! padding 114 like ultralytics, RGB scaled to [0, 1]. No intermediate full-frame copy: each
//! input pixel reads its (up to four) source pixels in place, through per-column and per-row
//! sampling tables that are allocated once for the model's input size.
//!
//! YUV (NV12, YUYV) is converted with BT.601 limited ("video") range, what USB/CSI cameras
//! and GStreamer's `videoconvert` use by default.
//!
//! ```
//! use rcmot_onnx::pixels::{FrameView, Letterboxer, Resize};
//! use shm_types::PixelFormat;
//! let frame = vec![200u8; 8 * 4 * 3]; // 8×4 RGB8
//! let view = FrameView::new(&frame, 8, 4, 24, PixelFormat::Rgb8).unwrap();
//! let mut lb = Letterboxer::new(4, 4, Resize::Bilinear);
//! let mut input = vec![0f32; 3 * 4 * 4];
//! let geom = lb.run(&view, 3, &mut input);
//! assert_eq!((geom.scale, geom.pad_y), (0.5, 1.0));
//! assert!((input[4] - 200.0 / 255.0).abs() < 1e-6); // row 1 is image
//! assert!((input[0] - 114.0 / 255.0).abs() < 1e-6); // row 0 is padding
//! ```

use crate::yolo::Letterbox;
use shm_types::PixelFormat;

/// Sampling of the source image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Resize {
    /// Bilinear (ultralytics' `cv2.INTER_LINEAR`).
    #[default]
    Bilinear,
    /// Nearest neighbour (cheaper).
    Nearest,
}

/// Why a pixel buffer cannot be read as the stated image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameViewError {
    /// Width or height is 0, or odd where the format needs even.
    #[error("bad image size {width}×{height} for {format}")]
    BadSize {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// Format name.
        format: &'static str,
    },
    /// The stride is less than a row's pixels.
    #[error("stride {stride} is less than a row's {min} bytes")]
    Stride {
        /// Stride.
        stride: usize,
        /// Least valid stride.
        min: u64,
    },
    /// The buffer is smaller than the image.
    #[error("pixel buffer of {len} bytes is smaller than the {need} bytes of the image")]
    TooSmall {
        /// Buffer bytes.
        len: usize,
        /// Image bytes.
        need: u64,
    },
}

/// A checked view of an image in a byte buffer (e.g. a camera frame sample's payload).
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    format: PixelFormat,
}

impl<'a> FrameView<'a> {
    /// Checks that `data` holds a `width × height` image of `format`, rows `stride` bytes apart.
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
        format: PixelFormat,
    ) -> Result<Self, FrameViewError> {
        let even_w = matches!(format, PixelFormat::Nv12 | PixelFormat::Yuyv);
        let even_h = format == PixelFormat::Nv12;
        let (Ok(w32), Ok(h32), Ok(s32)) = (
            u32::try_from(width),
            u32::try_from(height),
            u32::try_from(stride),
        ) else {
            return Err(FrameViewError::BadSize {
                width,
                height,
                format: format.name(),
            });
        };
        if width == 0 || height == 0 || (even_w && width % 2 == 1) || (even_h && height % 2 == 1) {
            return Err(FrameViewError::BadSize {
                width,
                height,
                format: format.name(),
            });
        }
        let min = format.min_stride(w32);
        if (stride as u64) < min {
            return Err(FrameViewError::Stride { stride, min });
        }
        let need = format.image_bytes(s32, h32);
        if need > data.len() as u64 {
            return Err(FrameViewError::TooSmall {
                len: data.len(),
                need,
            });
        }
        Ok(Self {
            data,
            width,
            height,
            stride,
            format,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The RGB value (0..=255) of pixel `(x, y)`; `x < width`, `y < height`.
    pub fn rgb(&self, x: usize, y: usize) -> [f32; 3] {
        fn px<F: Fetch>(f: F, v: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
            f.finish(f.raw(v, x, y))
        }
        match self.format {
            PixelFormat::Rgb8 => px(Rgb, self, x, y),
            PixelFormat::Bgr8 => px(Bgr, self, x, y),
            PixelFormat::Gray8 => px(Gray, self, x, y),
            PixelFormat::Nv12 => px(Nv12, self, x, y),
            PixelFormat::Yuyv => px(Yuyv, self, x, y),
        }
    }
}

/// A tensor element the letterbox writes (f32, or f16 for half-precision models).
pub trait Element: Copy {
    /// Converts from f32.
    fn from_f32(v: f32) -> Self;
}

impl Element for f32 {
    #[inline]
    fn from_f32(v: f32) -> Self {
        v
    }
}

impl Element for half::f16 {
    #[inline]
    fn from_f32(v: f32) -> Self {
        half::f16::from_f32(v)
    }
}

/// Reads one pixel in the format's own three components (R, G, B or Y, U, V; monomorphised
/// per format: no dispatch per pixel), and turns (interpolated) components into RGB 0..=255.
/// Interpolating Y, U, V before the (linear) conversion gives the same result as converting
/// the four neighbours first, up to the clamping of out-of-gamut values, at a quarter of the cost.
trait Fetch: Copy {
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3];
    fn finish(self, raw: [f32; 3]) -> [f32; 3] {
        raw
    }
}

#[derive(Clone, Copy)]
struct Rgb;
#[derive(Clone, Copy)]
struct Bgr;
#[derive(Clone, Copy)]
struct Gray;
#[derive(Clone, Copy)]
struct Nv12;
#[derive(Clone, Copy)]
struct Yuyv;

// Indexing below is in bounds: `FrameView::new` checked `image_bytes(stride, height) ≤ len`,
// `stride ≥ min_stride(width)`, and the callers pass `x < width`, `y < height`.
impl Fetch for Rgb {
    #[inline(always)]
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
        let i = y * f.stride + 3 * x;
        let p = &f.data[i..i + 3];
        [f32::from(p[0]), f32::from(p[1]), f32::from(p[2])]
    }
}

impl Fetch for Bgr {
    #[inline(always)]
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
        let i = y * f.stride + 3 * x;
        let p = &f.data[i..i + 3];
        [f32::from(p[2]), f32::from(p[1]), f32::from(p[0])]
    }
}

impl Fetch for Gray {
    #[inline(always)]
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
        let v = f32::from(f.data[y * f.stride + x]);
        [v, v, v]
    }
}

/// BT.601 limited range YUV → RGB, 0..=255.
#[inline]
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [f32; 3] {
    yuv_f32_to_rgb([f32::from(y), f32::from(u), f32::from(v)])
}

#[inline(always)]
fn yuv_f32_to_rgb([y, u, v]: [f32; 3]) -> [f32; 3] {
    let c = 1.164_383 * (y - 16.0);
    let d = u - 128.0;
    let e = v - 128.0;
    [
        (c + 1.596_027 * e).clamp(0.0, 255.0),
        (c - 0.391_762 * d - 0.812_968 * e).clamp(0.0, 255.0),
        (c + 2.017_232 * d).clamp(0.0, 255.0),
    ]
}

impl Fetch for Nv12 {
    #[inline(always)]
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
        let yv = f.data[y * f.stride + x];
        let uv = (f.height + y / 2) * f.stride + (x & !1);
        let p = &f.data[uv..uv + 2];
        [f32::from(yv), f32::from(p[0]), f32::from(p[1])]
    }
    #[inline(always)]
    fn finish(self, raw: [f32; 3]) -> [f32; 3] {
        yuv_f32_to_rgb(raw)
    }
}

impl Fetch for Yuyv {
    #[inline(always)]
    fn raw(self, f: &FrameView<'_>, x: usize, y: usize) -> [f32; 3] {
        let i = y * f.stride + 4 * (x / 2);
        let p = &f.data[i..i + 4];
        [f32::from(p[2 * (x & 1)]), f32::from(p[1]), f32::from(p[3])]
    }
    #[inline(always)]
    fn finish(self, raw: [f32; 3]) -> [f32; 3] {
        yuv_f32_to_rgb(raw)
    }
}

/// Sampling taps of one output column or row: source indices and the weight of `i1`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Tap {
    inside: bool,
    i0: usize,
    i1: usize,
    w1: f32,
}

/// Letterboxes frames into a `dst_w × dst_h` NCHW input; the sampling tables are allocated
/// once here and refilled (without allocating) when the source size changes.
#[derive(Debug, Clone)]
pub struct Letterboxer {
    dst_w: usize,
    dst_h: usize,
    resize: Resize,
    cols: Vec<Tap>,
    rows: Vec<Tap>,
    src: (usize, usize),
    geometry: Letterbox,
}

/// Padding value (ultralytics' 114 grey), scaled to [0, 1].
pub const PAD: f32 = 114.0 / 255.0;

fn taps(out: &mut [Tap], src: usize, scale: f32, pad: f32, resize: Resize) {
    let last = src.saturating_sub(1);
    for (k, t) in out.iter_mut().enumerate() {
        let s = (k as f32 + 0.5 - pad) / scale;
        if !(s >= 0.0 && s < src as f32) {
            *t = Tap::default();
            continue;
        }
        *t = match resize {
            Resize::Nearest => {
                let i = (s as usize).min(last);
                Tap {
                    inside: true,
                    i0: i,
                    i1: i,
                    w1: 0.0,
                }
            }
            Resize::Bilinear => {
                let c = (s - 0.5).clamp(0.0, last as f32);
                let i0 = (c as usize).min(last);
                Tap {
                    inside: true,
                    i0,
                    i1: (i0 + 1).min(last),
                    w1: c - i0 as f32,
                }
            }
        };
    }
}

impl Letterboxer {
    /// A letterboxer into `dst_w × dst_h`.
    pub fn new(dst_w: usize, dst_h: usize, resize: Resize) -> Self {
        Self {
            dst_w,
            dst_h,
            resize,
            cols: vec![Tap::default(); dst_w],
            rows: vec![Tap::default(); dst_h],
            src: (0, 0),
            geometry: Letterbox::default(),
        }
    }

    /// The sampling.
    pub fn resize(&self) -> Resize {
        self.resize
    }

    fn prepare(&mut self, w: usize, h: usize) {
        if self.src == (w, h) {
            return;
        }
        let g = Letterbox::new(w, h, self.dst_w, self.dst_h);
        taps(&mut self.cols, w, g.scale, g.pad_x, self.resize);
        taps(&mut self.rows, h, g.scale, g.pad_y, self.resize);
        self.geometry = g;
        self.src = (w, h);
    }

    /// Letterboxes `frame` into `dst` (`channels × dst_h × dst_w`, planar; 3 channels = R, G, B,
    /// 1 channel = the mean of R, G, B) and returns the geometry. A `dst` shorter than that is
    /// left unwritten (the model's tensor always has the right length).
    pub fn run<T: Element>(
        &mut self,
        frame: &FrameView<'_>,
        channels: usize,
        dst: &mut [T],
    ) -> Letterbox {
        self.prepare(frame.width, frame.height);
        match frame.format {
            PixelFormat::Rgb8 => self.fill(Rgb, frame, channels, dst),
            PixelFormat::Bgr8 => self.fill(Bgr, frame, channels, dst),
            PixelFormat::Gray8 => self.fill(Gray, frame, channels, dst),
            PixelFormat::Nv12 => self.fill(Nv12, frame, channels, dst),
            PixelFormat::Yuyv => self.fill(Yuyv, frame, channels, dst),
        }
        self.geometry
    }

    #[inline(always)]
    fn sample<F: Fetch>(&self, fetch: F, frame: &FrameView<'_>, cx: &Tap, ry: &Tap) -> [f32; 3] {
        if self.resize == Resize::Nearest {
            return fetch.finish(fetch.raw(frame, cx.i0, ry.i0));
        }
        let a = fetch.raw(frame, cx.i0, ry.i0);
        let b = fetch.raw(frame, cx.i1, ry.i0);
        let c = fetch.raw(frame, cx.i0, ry.i1);
        let d = fetch.raw(frame, cx.i1, ry.i1);
        let (wx, wy) = (cx.w1, ry.w1);
        let mut o = [0f32; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * wx;
            let bot = c[k] + (d[k] - c[k]) * wx;
            o[k] = top + (bot - top) * wy;
        }
        fetch.finish(o)
    }

    fn fill<F: Fetch, T: Element>(
        &self,
        fetch: F,
        frame: &FrameView<'_>,
        channels: usize,
        dst: &mut [T],
    ) {
        let (w, plane) = (self.dst_w, self.dst_w * self.dst_h);
        let pad = T::from_f32(PAD);
        let k = 1.0 / 255.0;
        if channels >= 3 && dst.len() >= 3 * plane {
            let (p0, rest) = dst.split_at_mut(plane);
            let (p1, rest) = rest.split_at_mut(plane);
            let p2 = &mut rest[..plane];
            let rows = p0
                .chunks_exact_mut(w)
                .zip(p1.chunks_exact_mut(w).zip(p2.chunks_exact_mut(w)));
            for (ry, (r0, (r1, r2))) in self.rows.iter().zip(rows) {
                if !ry.inside {
                    r0.fill(pad);
                    r1.fill(pad);
                    r2.fill(pad);
                    continue;
                }
                let px = r0.iter_mut().zip(r1.iter_mut().zip(r2.iter_mut()));
                for (cx, (o0, (o1, o2))) in self.cols.iter().zip(px) {
                    if !cx.inside {
                        (*o0, *o1, *o2) = (pad, pad, pad);
                        continue;
                    }
                    let v = self.sample(fetch, frame, cx, ry);
                    *o0 = T::from_f32(v[0] * k);
                    *o1 = T::from_f32(v[1] * k);
                    *o2 = T::from_f32(v[2] * k);
                }
            }
        } else if channels >= 1 && dst.len() >= plane {
            for (ry, r0) in self.rows.iter().zip(dst[..plane].chunks_exact_mut(w)) {
                if !ry.inside {
                    r0.fill(pad);
                    continue;
                }
                for (cx, o) in self.cols.iter().zip(r0.iter_mut()) {
                    *o = if cx.inside {
                        let v = self.sample(fetch, frame, cx, ry);
                        T::from_f32((v[0] + v[1] + v[2]) * (k / 3.0))
                    } else {
                        pad
                    };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small test image: RGB from a formula, in every format (YUV via the inverse BT.601).
    fn rgb_image(w: usize, h: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                v.extend_from_slice(&[(x * 20) as u8, (y * 30) as u8, 100]);
            }
        }
        v
    }

    #[test]
    fn bgr_and_gray_match_rgb() {
        let (w, h) = (6, 4);
        let rgb = rgb_image(w, h);
        let bgr: Vec<u8> = rgb.chunks(3).flat_map(|p| [p[2], p[1], p[0]]).collect();
        let a = FrameView::new(&rgb, w, h, 3 * w, PixelFormat::Rgb8).unwrap();
        let b = FrameView::new(&bgr, w, h, 3 * w, PixelFormat::Bgr8).unwrap();
        for y in 0..h {
            for x in 0..w {
                assert_eq!(a.rgb(x, y), b.rgb(x, y));
            }
        }
        let gray = vec![77u8; 8 * 2];
        let g = FrameView::new(&gray, 5, 2, 8, PixelFormat::Gray8).unwrap();
        assert_eq!(g.rgb(4, 1), [77.0; 3]);
    }

    #[test]
    fn nv12_and_yuyv_decode_bt601() {
        // Y = 16 is black, 235 white; U = V = 128 grey; pure red ≈ (81, 90, 240).
        assert_eq!(yuv_to_rgb(16, 128, 128), [0.0, 0.0, 0.0]);
        let w = yuv_to_rgb(235, 128, 128);
        assert!(w.iter().all(|&c| (c - 255.0).abs() < 0.5), "{w:?}");
        let r = yuv_to_rgb(81, 90, 240);
        assert!(r[0] > 250.0 && r[1] < 3.0 && r[2] < 3.0, "{r:?}");
        // NV12 4×2, stride 6 (padded rows): Y plane then one UV row.
        let mut nv = vec![0u8; 6 * 3];
        nv[..4].copy_from_slice(&[16, 235, 81, 81]);
        nv[6..10].copy_from_slice(&[16, 235, 81, 81]);
        nv[12..16].copy_from_slice(&[128, 128, 90, 240]);
        let f = FrameView::new(&nv, 4, 2, 6, PixelFormat::Nv12).unwrap();
        assert_eq!(f.rgb(0, 1), [0.0, 0.0, 0.0]);
        assert!(f.rgb(3, 1)[0] > 250.0);
        // YUYV 4×1: Y0 U Y1 V.
        let yuyv = [16u8, 128, 235, 128, 81, 90, 81, 240];
        let f = FrameView::new(&yuyv, 4, 1, 8, PixelFormat::Yuyv).unwrap();
        assert_eq!(f.rgb(0, 0), [0.0, 0.0, 0.0]);
        assert!(f.rgb(1, 0)[1] > 254.0);
        assert!(f.rgb(2, 0)[0] > 250.0 && f.rgb(3, 0)[0] > 250.0);
    }

    #[test]
    fn a_buffer_too_small_or_a_bad_size_is_refused() {
        let b = [0u8; 10];
        assert!(matches!(
            FrameView::new(&b, 2, 2, 6, PixelFormat::Rgb8),
            Err(FrameViewError::TooSmall { need: 12, .. })
        ));
        assert!(matches!(
            FrameView::new(&b, 2, 2, 5, PixelFormat::Rgb8),
            Err(FrameViewError::Stride { .. })
        ));
        assert!(matches!(
            FrameView::new(&b, 3, 2, 6, PixelFormat::Yuyv),
            Err(FrameViewError::BadSize { .. })
        ));
        assert!(FrameView::new(&b, 0, 1, 1, PixelFormat::Gray8).is_err());
        // NV12 needs height + height/2 rows.
        assert!(FrameView::new(&[0u8; 11], 4, 2, 4, PixelFormat::Nv12).is_err());
        assert!(FrameView::new(&[0u8; 12], 4, 2, 4, PixelFormat::Nv12).is_ok());
    }

    #[test]
    fn letterbox_pads_and_scales_like_the_rgb_path() {
        // 8×4 → 4×4: scale 0.5, pad_y 1; the bilinear sample of a 2×2 block is its mean.
        let (w, h) = (8, 4);
        let rgb = rgb_image(w, h);
        let f = FrameView::new(&rgb, w, h, 3 * w, PixelFormat::Rgb8).unwrap();
        let mut lb = Letterboxer::new(4, 4, Resize::Bilinear);
        let mut out = vec![0f32; 48];
        let g = lb.run(&f, 3, &mut out);
        assert_eq!((g.scale, g.pad_x, g.pad_y), (0.5, 0.0, 1.0));
        for c in 0..3 {
            for x in 0..4 {
                assert_eq!(out[c * 16 + x], 114.0 / 255.0, "top pad");
                assert_eq!(out[c * 16 + 12 + x], 114.0 / 255.0, "bottom pad");
            }
        }
        // Output (x = 1, y = 1) covers source x 2..4, y 0..2: R mean of 40, 60 = 50, G of 0, 30.
        assert!((out[5] * 255.0 - 50.0).abs() < 1e-3, "{}", out[5] * 255.0);
        assert!((out[16 + 5] * 255.0 - 15.0).abs() < 1e-3);
        assert!((out[32 + 5] * 255.0 - 100.0).abs() < 1e-3);
        // Nearest takes the pixel under the centre: source (3, 1).
        let mut nn = Letterboxer::new(4, 4, Resize::Nearest);
        nn.run(&f, 3, &mut out);
        assert!((out[5] * 255.0 - 60.0).abs() < 1e-3);
        assert!((out[16 + 5] * 255.0 - 30.0).abs() < 1e-3);
        // One channel: mean of R, G, B; f16 output.
        let mut one = vec![half::f16::ZERO; 16];
        nn.run(&f, 1, &mut one);
        assert!((one[5].to_f32() * 255.0 - 190.0 / 3.0).abs() < 0.2);
        assert_eq!(one[0], half::f16::from_f32(PAD));
    }

    #[test]
    fn a_source_size_change_recomputes_the_taps() {
        let mut lb = Letterboxer::new(4, 4, Resize::Bilinear);
        let a = vec![10u8; 4 * 4 * 3];
        let b = vec![20u8; 8 * 2 * 3];
        let mut out = vec![0f32; 48];
        let g1 = lb.run(
            &FrameView::new(&a, 4, 4, 12, PixelFormat::Rgb8).unwrap(),
            3,
            &mut out,
        );
        assert_eq!(g1.scale, 1.0);
        assert!((out[0] * 255.0 - 10.0).abs() < 1e-3);
        let g2 = lb.run(
            &FrameView::new(&b, 8, 2, 24, PixelFormat::Rgb8).unwrap(),
            3,
            &mut out,
        );
        assert_eq!((g2.scale, g2.pad_y), (0.5, 1.0));
        assert_eq!(out[0], PAD);
        assert!((out[4] * 255.0 - 20.0).abs() < 1e-3);
    }
}
