//! The built-in crop descriptor: what the pixels inside a detection's box look like, as 56
//! numbers in the camera feature's slots 72..128 ([`crate::builtin_feature`] fills 0..72 from
//! the box geometry). Computed wherever the detector has the frame (`--source frames`: in place
//! from the shared-memory sample, [`crate::pixels::PixelDetector`]); sources without pixels
//! (`sim-boxes`, `csv`) leave these slots 0.
//!
//! The box is sampled on a fixed [`GRID`] × [`GRID`] lattice of pixel centres (nearest pixel,
//! any [`shm_types::PixelFormat`] through [`FrameView::rgb`]), so the cost does not depend on
//! the box size (≈ 10 µs per box on one core, `cargo bench --bench render -- crop`) and nothing is allocated. Each block is normalised so that
//! it does not depend on the box's size or the exposure more than it must:
//!
//! | index | content |
//! | --- | --- |
//! | 72..84 | four horizontal bands, top to bottom: mean chromaticity `r/(r+g+b)`, `g/(r+g+b)` and mean luminance / 255 (3 per band) |
//! | 84..92 | hue histogram, 8 bins of 45° from red, each pixel weighted by its saturation; sums to 1 (all 0 for a grey box) |
//! | 92..100 | luminance histogram, 8 bins of 32 levels; sums to 1 |
//! | 100..108 | gradient-orientation histogram of the upper half, 8 unsigned bins of 22.5°, weighted by magnitude; sums to 1 |
//! | 108..116 | the same for the lower half |
//! | 116 | mean gradient magnitude / 255 (edge density) |
//! | 117 | luminance standard deviation / 128 (contrast) |
//! | 118 | colourfulness: mean saturation |
//! | 119 | box mean luminance minus the mean of a ring of samples just outside the box, / 255 (figure against ground) |
//! | 120..128 | 2 × 4 grid (columns × rows) of mean luminance divided by the box mean, minus 1 (coarse shape) |
//!
//! Two boxes of the same object in nearby frames are closer in this space than boxes of
//! different objects (`tests/crop_descriptor.rs` measures it on rendered frames).

use rcmot_onnx::FrameView;

/// Samples per side of the lattice laid over a box.
pub const GRID: usize = 16;
/// First feature slot of the descriptor.
pub const OFFSET: usize = 72;
/// Length of the descriptor.
pub const LEN: usize = 56;

/// Writes the descriptor of the box `[u0, v0, u1, v1]` (pixels) of `view` into `out`
/// (`out.len() == LEN`). A box with no pixel inside the image gives all zeros. Allocates
/// nothing.
pub fn crop_descriptor(view: &FrameView<'_>, bbox: [f32; 4], out: &mut [f32]) {
    assert_eq!(out.len(), LEN, "crop descriptor length");
    out.fill(0.0);
    let (w, h) = (view.width() as f32, view.height() as f32);
    if bbox.iter().any(|x| !x.is_finite()) {
        return;
    }
    let [u0, v0, u1, v1] = bbox;
    let (u0, u1) = (u0.max(0.0), u1.min(w));
    let (v0, v1) = (v0.max(0.0), v1.min(h));
    if !(u1 - u0 >= 1.0 && v1 - v0 >= 1.0) {
        return;
    }
    let (du, dv) = ((u1 - u0) / GRID as f32, (v1 - v0) / GRID as f32);
    let pixel = |u: f32, v: f32| -> [f32; 3] {
        let x = (u.max(0.0) as usize).min(view.width() - 1);
        let y = (v.max(0.0) as usize).min(view.height() - 1);
        view.rgb(x, y)
    };
    // Luminance of every lattice sample (for gradients and the shape grid).
    let mut lum = [[0f32; GRID]; GRID];
    let (mut sum_l, mut sum_l2, mut sum_s) = (0f32, 0f32, 0f32);
    let mut bands = [[0f32; 3]; 4];
    for (gy, row) in lum.iter_mut().enumerate() {
        let v = v0 + (gy as f32 + 0.5) * dv;
        let band = gy * 4 / GRID;
        for (gx, l_out) in row.iter_mut().enumerate() {
            let u = u0 + (gx as f32 + 0.5) * du;
            let [r, g, b] = pixel(u, v);
            let l = 0.299 * r + 0.587 * g + 0.114 * b;
            *l_out = l;
            sum_l += l;
            sum_l2 += l * l;
            let s = r + g + b;
            if s > 0.0 {
                bands[band][0] += r / s;
                bands[band][1] += g / s;
            } else {
                bands[band][0] += 1.0 / 3.0;
                bands[band][1] += 1.0 / 3.0;
            }
            bands[band][2] += l / 255.0;
            let (hue, sat) = hue_saturation(r, g, b);
            sum_s += sat;
            if sat > 0.0 {
                out[12 + ((hue / 45.0) as usize).min(7)] += sat;
            }
            out[20 + ((l / 32.0) as usize).min(7)] += 1.0;
        }
    }
    let n = (GRID * GRID) as f32;
    let per_band = n / 4.0;
    for (k, b) in bands.iter().enumerate() {
        for c in 0..3 {
            out[3 * k + c] = b[c] / per_band;
        }
    }
    normalise(&mut out[12..20]);
    normalise(&mut out[20..28]);
    // Gradients on the lattice (central differences inside, one-sided at the border).
    let mut mag_sum = 0f32;
    for gy in 0..GRID {
        for gx in 0..GRID {
            let gxv = lum[gy][(gx + 1).min(GRID - 1)] - lum[gy][gx.saturating_sub(1)];
            let gyv = lum[(gy + 1).min(GRID - 1)][gx] - lum[gy.saturating_sub(1)][gx];
            let m = (gxv * gxv + gyv * gyv).sqrt();
            mag_sum += m;
            if m > 0.0 {
                // Unsigned orientation in [0, 180°).
                let mut a = gyv.atan2(gxv).to_degrees();
                if a < 0.0 {
                    a += 180.0;
                }
                let bin = ((a / 22.5) as usize).min(7);
                let half = if gy < GRID / 2 { 28 } else { 36 };
                out[half + bin] += m;
            }
        }
    }
    normalise(&mut out[28..36]);
    normalise(&mut out[36..44]);
    let mean_l = sum_l / n;
    out[44] = mag_sum / n / 255.0;
    out[45] = ((sum_l2 / n - mean_l * mean_l).max(0.0)).sqrt() / 128.0;
    out[46] = sum_s / n;
    // A ring of samples just outside the box (a quarter of the box size away, clamped to the
    // image): 4 × GRID samples.
    let (ru0, ru1) = (
        (u0 - 0.25 * (u1 - u0)).max(0.0),
        (u1 + 0.25 * (u1 - u0)).min(w - 1.0),
    );
    let (rv0, rv1) = (
        (v0 - 0.25 * (v1 - v0)).max(0.0),
        (v1 + 0.25 * (v1 - v0)).min(h - 1.0),
    );
    let mut ring = 0f32;
    for k in 0..GRID {
        let t = (k as f32 + 0.5) / GRID as f32;
        let (u, v) = (ru0 + t * (ru1 - ru0), rv0 + t * (rv1 - rv0));
        let l = |p: [f32; 3]| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
        ring += l(pixel(u, rv0)) + l(pixel(u, rv1)) + l(pixel(ru0, v)) + l(pixel(ru1, v));
    }
    out[47] = (mean_l - ring / (4 * GRID) as f32) / 255.0;
    // Coarse shape: 2 columns × 4 rows.
    let mut cells = [0f32; 8];
    for (gy, row) in lum.iter().enumerate() {
        for (gx, l) in row.iter().enumerate() {
            cells[(gy * 4 / GRID) * 2 + gx * 2 / GRID] += l;
        }
    }
    let per_cell = n / 8.0;
    for (k, c) in cells.iter().enumerate() {
        out[48 + k] = if mean_l > 1.0 {
            c / per_cell / mean_l - 1.0
        } else {
            0.0
        };
    }
    for x in out.iter_mut() {
        if !x.is_finite() {
            *x = 0.0;
        }
    }
}

/// Hue (degrees, [0, 360)) and saturation ([0, 1], HSV) of an RGB pixel (0..=255).
fn hue_saturation(r: f32, g: f32, b: f32) -> (f32, f32) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    if max <= 0.0 || c <= 0.0 {
        return (0.0, 0.0);
    }
    let h = if max == r {
        60.0 * ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / c + 2.0)
    } else {
        60.0 * ((r - g) / c + 4.0)
    };
    (h.rem_euclid(360.0), c / max)
}

fn normalise(x: &mut [f32]) {
    let s: f32 = x.iter().sum();
    if s > 0.0 {
        for v in x {
            *v /= s;
        }
    }
}

/// Cosine similarity of two descriptors (1 = same direction; 0 when either is all zeros).
pub fn similarity(a: &[f32], b: &[f32]) -> f32 {
    let (mut ab, mut aa, mut bb) = (0f32, 0f32, 0f32);
    for (x, y) in a.iter().zip(b) {
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    if aa > 0.0 && bb > 0.0 {
        ab / (aa.sqrt() * bb.sqrt())
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::PixelFormat;

    /// A 64 × 48 RGB8 image: left half red, right half blue, a grey square at (40..56, 8..24).
    fn image() -> Vec<u8> {
        let (w, h) = (64usize, 48usize);
        let mut px = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let p = &mut px[3 * (y * w + x)..3 * (y * w + x) + 3];
                let c = if (40..56).contains(&x) && (8..24).contains(&y) {
                    [128, 128, 128]
                } else if x < 32 {
                    [200, 20, 20]
                } else {
                    [20, 20, 200]
                };
                p.copy_from_slice(&c);
            }
        }
        px
    }

    #[test]
    fn colour_blocks_see_the_pixels() {
        let px = image();
        let view = FrameView::new(&px, 64, 48, 64 * 3, PixelFormat::Rgb8).unwrap();
        let (mut red, mut blue, mut grey) = ([0f32; LEN], [0f32; LEN], [0f32; LEN]);
        crop_descriptor(&view, [2.0, 2.0, 30.0, 46.0], &mut red);
        crop_descriptor(&view, [34.0, 30.0, 62.0, 46.0], &mut blue);
        crop_descriptor(&view, [40.0, 8.0, 56.0, 24.0], &mut grey);
        assert!(red[12] > 0.99, "red box: hue bin 0 {:?}", &red[12..20]);
        assert!(
            blue[12 + 5] > 0.99,
            "blue box: hue bin 5 {:?}",
            &blue[12..20]
        );
        assert!(
            grey[12..20].iter().all(|&x| x == 0.0),
            "grey box has no hue"
        );
        assert!(red[0] > 0.8 && blue[0] < 0.2, "r chromaticity");
        assert!(grey[46] == 0.0 && red[46] > 0.8, "saturation");
        // Flat boxes have no gradients; the grey square against blue has a figure/ground step.
        assert_eq!(red[44], 0.0);
        let (mut around, mut inside) = ([0f32; LEN], [0f32; LEN]);
        crop_descriptor(&view, [40.0, 8.0, 56.0, 24.0], &mut inside);
        crop_descriptor(&view, [36.0, 4.0, 60.0, 28.0], &mut around);
        assert!(around[44] > 0.0, "edges inside the larger box");
        assert!(
            inside[47] > 0.0,
            "grey (128) is brighter than the blue ring (~40)"
        );
        assert!(similarity(&red, &red) > 0.999);
        assert!(similarity(&red, &blue) < similarity(&red, &red));
    }

    #[test]
    fn degenerate_boxes_give_zeros_and_never_panic() {
        let px = image();
        let view = FrameView::new(&px, 64, 48, 64 * 3, PixelFormat::Rgb8).unwrap();
        let mut f = [1f32; LEN];
        for b in [
            [10.0, 10.0, 10.0, 30.0],
            [f32::NAN, 0.0, 10.0, 10.0],
            [100.0, 100.0, 200.0, 200.0],
            [-50.0, -50.0, -10.0, -10.0],
        ] {
            crop_descriptor(&view, b, &mut f);
            assert!(f.iter().all(|&x| x == 0.0), "{b:?}: {f:?}");
        }
        // A box larger than the image is clipped, not refused.
        crop_descriptor(&view, [-100.0, -100.0, 1e6, 1e6], &mut f);
        assert!(f.iter().all(|x| x.is_finite()) && f[46] > 0.0);
    }
}
