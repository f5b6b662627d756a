//! Projection of a face with near-plane clipping and a scanline fill of convex polygons.

use rcmot_sim::PinholeCamera;

use crate::Drawn;

/// Camera-frame depth of the near plane (m): what `PinholeCamera::project` refuses.
const NEAR_M: f64 = 0.05;

/// A projected convex polygon (px), at most 8 vertices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Poly {
    v: [[f64; 2]; 8],
    n: usize,
}

impl Poly {
    /// The image polygon of a planar convex world quad, cut at the near plane; `None` if
    /// nothing of it lies in front of the camera.
    pub(crate) fn project(cam: &PinholeCamera, quad: &[[f64; 3]; 4]) -> Option<Self> {
        let c: [[f64; 3]; 4] = quad.map(|p| cam.camera_from_world(p));
        // Sutherland–Hodgman against z = NEAR_M.
        let mut clipped = [[0.0; 3]; 8];
        let mut m = 0;
        for i in 0..4 {
            let a = c[i];
            let b = c[(i + 1) % 4];
            let (ina, inb) = (a[2] >= NEAR_M, b[2] >= NEAR_M);
            if ina {
                clipped[m] = a;
                m += 1;
            }
            if ina != inb {
                let t = (NEAR_M - a[2]) / (b[2] - a[2]);
                clipped[m] = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), NEAR_M];
                m += 1;
            }
        }
        if m < 3 {
            return None;
        }
        let [fx, fy, cx, cy] = cam.intrinsics;
        let mut v = [[0.0; 2]; 8];
        for (dst, p) in v.iter_mut().zip(&clipped[..m]) {
            *dst = [fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy];
        }
        Some(Self { v, n: m })
    }

    /// The vertices.
    pub(crate) fn vertices(&self) -> &[[f64; 2]] {
        &self.v[..self.n]
    }

    /// Area (px²).
    pub(crate) fn area(&self) -> f64 {
        let v = self.vertices();
        let mut a = 0.0;
        for i in 0..v.len() {
            let (p, q) = (v[i], v[(i + 1) % v.len()]);
            a += p[0] * q[1] - q[0] * p[1];
        }
        0.5 * a.abs()
    }
}

/// The image being drawn and its per-pixel object ids.
pub(crate) struct Target<'a> {
    pub(crate) rgb: &'a mut [u8],
    pub(crate) stride: usize,
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) ids: &'a mut [u16],
}

impl Target<'_> {
    /// Fills the pixels whose centres lie inside `poly` with `colour`; with `owner = (k,
    /// drawn)` they become object `k`'s, and the pixel counts of `drawn` follow.
    pub(crate) fn fill(
        &mut self,
        poly: &Poly,
        colour: [u8; 3],
        mut owner: Option<(usize, &mut Vec<Drawn>)>,
    ) {
        let v = poly.vertices();
        if v.len() < 3 {
            return;
        }
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in v {
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        let h = self.height as f64;
        let w = self.width as f64;
        if !(ymax > 0.0 && ymin < h) {
            return;
        }
        let r0 = (ymin - 0.5).ceil().max(0.0) as usize;
        let r1 = ((ymax - 0.5).floor().min(h - 1.0)) as i64;
        if r1 < r0 as i64 {
            return;
        }
        for r in r0..=r1 as usize {
            let yc = r as f64 + 0.5;
            let (mut xl, mut xr) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..v.len() {
                let (a, b) = (v[i], v[(i + 1) % v.len()]);
                if (a[1] <= yc && b[1] > yc) || (b[1] <= yc && a[1] > yc) {
                    let x = a[0] + (yc - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                    xl = xl.min(x);
                    xr = xr.max(x);
                }
            }
            if xr.partial_cmp(&xl) != Some(std::cmp::Ordering::Greater) {
                continue;
            }
            let c0 = (xl - 0.5).ceil().clamp(0.0, w) as usize;
            let c1 = (xr - 0.5).ceil().clamp(0.0, w) as usize;
            if c1 <= c0 {
                continue;
            }
            let row = &mut self.rgb[r * self.stride + 3 * c0..r * self.stride + 3 * c1];
            for px in row.chunks_exact_mut(3) {
                px.copy_from_slice(&colour);
            }
            if let Some((k, drawn)) = owner.as_mut() {
                let ids = &mut self.ids[r * self.width + c0..r * self.width + c1];
                let me = (*k + 1) as u16;
                for id in ids {
                    if *id != me {
                        if *id != 0
                            && let Some(prev) = drawn.get_mut(usize::from(*id) - 1)
                        {
                            prev.pixels -= 1;
                        }
                        *id = me;
                        if let Some(d) = drawn.get_mut(*k) {
                            d.pixels += 1;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_fills_its_pixels() {
        let mut rgb = vec![0u8; 10 * 10 * 3];
        let mut ids = vec![0u16; 100];
        let mut t = Target {
            rgb: &mut rgb,
            stride: 30,
            width: 10,
            height: 10,
            ids: &mut ids,
        };
        let p = Poly {
            v: {
                let mut v = [[0.0; 2]; 8];
                v[..4].copy_from_slice(&[[2.0, 2.0], [5.0, 2.0], [5.0, 6.0], [2.0, 6.0]]);
                v
            },
            n: 4,
        };
        assert_eq!(p.area(), 12.0);
        let mut drawn = vec![Drawn::default()];
        t.fill(&p, [9, 9, 9], Some((0, &mut drawn)));
        assert_eq!(drawn[0].pixels, 12);
        assert_eq!(rgb.iter().filter(|&&b| b == 9).count(), 36);
        assert_eq!(ids[2 * 10 + 2], 1);
        assert_eq!(ids[2 * 10 + 5], 0);
    }
}
