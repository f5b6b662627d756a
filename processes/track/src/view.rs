//! [`CameraView`]: which ground points the camera can see, from the calibration.
//!
//! The calibration maps image points to the radar ground plane with one or two homographies
//! (upper/lower image part, cartesian `(x, y)` or polar `(range, azimuth)` plane). Their
//! inverses map a ground point back into the image; a point is *seen* when it lands inside the
//! image and in front of the camera (the homogeneous scale has the sign of a reference point
//! known to be in front: the bottom centre of the image). The fusion tracker uses it so that a
//! camera "miss" is only counted for tracks the camera could have seen.
//!
//! ```
//! use rcmot_track::view::CameraView;
//! use shm_types::Calibration;
//! // Identity homography: image (u, v) = ground (x, y).
//! let c = Calibration { epoch: 1, upper: [1., 0., 0., 0., 1., 0., 0., 0., 1.], ..Default::default() };
//! let view = CameraView::new(&c, 640, 480).unwrap();
//! assert!(view.sees(100.0, 100.0));
//! assert!(!view.sees(700.0, 100.0));
//! ```

use nalgebra::{Matrix3, Vector3};
use shm_types::{CalibMode, Calibration};

/// The inverse of a calibration, for visibility tests. Plain data, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    upper: Matrix3<f64>,
    upper_sign: f64,
    lower: Option<(Matrix3<f64>, f64)>,
    split_v_px: f64,
    polar: bool,
    width: f64,
    height: f64,
}

fn matrix(h: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8])
}

/// Inverse of `h` and the sign of the homogeneous scale of image point `(u, v)` mapped there
/// and back.
fn inverse_with_sign(h: &[f64; 9], u: f64, v: f64) -> Option<(Matrix3<f64>, f64)> {
    let m = matrix(h);
    let inv = m.try_inverse()?;
    let g = m * Vector3::new(u, v, 1.0);
    if !(g.z.is_finite() && g.z.abs() > 1e-12) {
        return None;
    }
    let back = inv * (g / g.z);
    let sign = back.z.signum();
    (inv.iter().all(|x| x.is_finite()) && back.z != 0.0).then_some((inv, sign))
}

impl CameraView {
    /// The view of a valid calibration for an image of `width × height` pixels (`None` when the
    /// calibration is invalid, the size is zero or a homography is singular).
    pub fn new(calib: &Calibration, width: u32, height: u32) -> Option<Self> {
        if !calib.is_valid() || width == 0 || height == 0 {
            return None;
        }
        let (w, h) = (width as f64, height as f64);
        let (upper, upper_sign) = inverse_with_sign(&calib.upper, 0.5 * w, h - 1.0)?;
        let lower = if calib.split != 0 {
            Some(inverse_with_sign(&calib.lower, 0.5 * w, h - 1.0)?)
        } else {
            None
        };
        Some(Self {
            upper,
            upper_sign,
            lower,
            split_v_px: calib.split_v_px as f64,
            polar: calib.calib_mode() == CalibMode::Polar,
            width: w,
            height: h,
        })
    }

    fn project(inv: &Matrix3<f64>, sign: f64, p: Vector3<f64>) -> Option<(f64, f64)> {
        let q = inv * p;
        if !(q.z.is_finite() && q.z * sign > 1e-12) {
            return None;
        }
        Some((q.x / q.z, q.y / q.z))
    }

    /// Image point of ground point `(x, y)` (m, radar frame), `None` behind the camera.
    pub fn image_of(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let p = if self.polar {
            Vector3::new(x.hypot(y), x.atan2(y), 1.0)
        } else {
            Vector3::new(x, y, 1.0)
        };
        let up = Self::project(&self.upper, self.upper_sign, p);
        match (&self.lower, up) {
            (Some((inv, sign)), Some((_, v))) if v >= self.split_v_px => {
                Self::project(inv, *sign, p)
            }
            (Some((inv, sign)), None) => Self::project(inv, *sign, p),
            _ => up,
        }
    }

    /// True when ground point `(x, y)` projects inside the image, in front of the camera.
    pub fn sees(&self, x: f64, y: f64) -> bool {
        self.image_of(x, y)
            .is_some_and(|(u, v)| (0.0..self.width).contains(&u) && (0.0..self.height).contains(&v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera 1.6 m above the ground at the radar origin looking along +y (pinhole, no tilt):
    /// ground (x, y) ↔ image (cx + f x / y, cy + f h / y).
    fn pinhole() -> Calibration {
        let (f, cx, cy, h) = (545.0, 320.0, 240.0, 1.6);
        // Image → ground: y = f h / (v − cy), x = (u − cx) y / f.
        // Homogeneous: [x, y, w] = [h (u − cx), f h, v − cy].
        Calibration {
            epoch: 1,
            upper: [h, 0.0, -h * cx, 0.0, 0.0, f * h, 0.0, 1.0, -cy],
            ..Default::default()
        }
    }

    #[test]
    fn pinhole_visibility() {
        let v = CameraView::new(&pinhole(), 640, 480).unwrap();
        let (u, vv) = v.image_of(1.0, 10.0).unwrap();
        assert!((u - (320.0 + 54.5)).abs() < 1e-6, "{u}");
        assert!((vv - (240.0 + 545.0 * 1.6 / 10.0)).abs() < 1e-6, "{vv}");
        assert!(v.sees(0.0, 10.0));
        // Outside the horizontal field of view (±30°) and behind the camera.
        assert!(!v.sees(10.0, 10.0));
        assert!(!v.sees(0.0, -10.0));
        // Too close: below the image bottom.
        assert!(!v.sees(0.0, 1.0));
        assert!(CameraView::new(&Calibration::default(), 640, 480).is_none());
        assert!(CameraView::new(&pinhole(), 0, 480).is_none());
    }
}
