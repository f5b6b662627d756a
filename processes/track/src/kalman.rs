//! Constant-velocity Kalman filter on the radar ground plane, state `(x, y, vx, vy)`.
//!
//! Fixed-size nalgebra matrices (stack only, no allocation). Process noise is the discrete white
//! noise acceleration model with standard deviation `motion.accel_std_mps2`; `dt` comes from timestamps.
//! Measurement noise helpers build `R` in polar coordinates (range / cross-range) and rotate it
//! into x/y ([`polar_noise`]).
//!
//! ```
//! use nalgebra::Vector2;
//! use rcmot_track::kalman::{Kalman, polar_noise};
//! let r = polar_noise(0.0, 10.0, 0.2, 0.5);
//! let mut kf = Kalman::new(Vector2::new(0.0, 10.0), r, 5.0);
//! kf.predict(0.1, 1.0);
//! kf.update(Vector2::new(0.1, 10.1), r);
//! assert!((kf.position().y - 10.1).abs() < 0.2);
//! ```

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

/// Kalman filter state and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kalman {
    /// State `(x, y, vx, vy)` in m and m/s.
    pub x: Vector4<f64>,
    /// State covariance.
    pub p: Matrix4<f64>,
}

const H: Matrix2x4<f64> = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);

impl Kalman {
    /// A filter at measured position `z` with covariance `r`, zero velocity with standard
    /// deviation `velocity_std_mps`.
    pub fn new(z: Vector2<f64>, r: Matrix2<f64>, velocity_std_mps: f64) -> Self {
        let mut p = Matrix4::zeros();
        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
        let vv = velocity_std_mps * velocity_std_mps;
        p[(2, 2)] = vv;
        p[(3, 3)] = vv;
        Self {
            x: Vector4::new(z.x, z.y, 0.0, 0.0),
            p,
        }
    }

    /// Position `(x, y)`.
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x[0], self.x[1])
    }

    /// Velocity `(vx, vy)`.
    pub fn velocity(&self) -> Vector2<f64> {
        Vector2::new(self.x[2], self.x[3])
    }

    /// Position covariance.
    pub fn position_cov(&self) -> Matrix2<f64> {
        self.p.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// Propagates by `dt_s` seconds (negative or non-finite `dt` is treated as 0).
    pub fn predict(&mut self, dt_s: f64, accel_std_mps2: f64) {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            return;
        };
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let q = accel_std_mps2 * accel_std_mps2;
        let (dt2, dt3, dt4) = (dt * dt, dt * dt * dt, dt * dt * dt * dt);
        let mut qm = Matrix4::zeros();
        for a in 0..2 {
            qm[(a, a)] = q * dt4 / 4.0;
            qm[(a, a + 2)] = q * dt3 / 2.0;
            qm[(a + 2, a)] = q * dt3 / 2.0;
            qm[(a + 2, a + 2)] = q * dt2;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + qm;
    }

    /// Innovation `z − Hx` and its covariance `S = HPHᵀ + R`.
    pub fn innovation(&self, z: Vector2<f64>, r: Matrix2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let y = z - self.position();
        let s = self.position_cov() + r;
        (y, s)
    }

    /// Squared Mahalanobis distance of `z` (infinite if `S` is singular).
    pub fn mahalanobis_sq(&self, z: Vector2<f64>, r: Matrix2<f64>) -> f64 {
        let (y, s) = self.innovation(z, r);
        match s.try_inverse() {
            Some(si) => (y.transpose() * si * y)[(0, 0)],
            None => f64::INFINITY,
        }
    }

    /// Measurement update with position `z` and covariance `r` (Joseph form). Returns false
    /// (and leaves the state unchanged) if the innovation covariance is singular or `z` is not
    /// finite.
    pub fn update(&mut self, z: Vector2<f64>, r: Matrix2<f64>) -> bool {
        if !(z.x.is_finite() && z.y.is_finite()) {
            return false;
        }
        let (y, s) = self.innovation(z, r);
        let Some(si) = s.try_inverse() else {
            return false;
        };
        let k = self.p * H.transpose() * si;
        let i_kh = Matrix4::identity() - k * H;
        let x = self.x + k * y;
        let p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return false;
        }
        self.x = x;
        // Keep P symmetric against rounding drift.
        self.p = (p + p.transpose()) * 0.5;
        true
    }

    /// Radial velocity the state predicts for a scatterer seen at `at` (radar at the origin):
    /// `vr = u·v` with `u = at/|at|`, and its variance `uᵀ P_v u`. `None` at the origin.
    ///
    /// For a rigid body in translation every scatterer's Doppler is the body velocity
    /// projected on its own line of sight, so `at` is where the radar saw it, not the centre.
    pub fn radial_velocity(&self, at: Vector2<f64>) -> Option<(f64, f64)> {
        let u = line_of_sight(at)?;
        let pv = self.p.fixed_view::<2, 2>(2, 2);
        Some((u.dot(&self.velocity()), (u.transpose() * pv * u)[(0, 0)]))
    }

    /// Adds `extra_var` (m²/s²) to the velocity variance along the line of sight to `at` (a
    /// detected manoeuvre). No-op at the origin or for a non-finite or negative value.
    pub fn inflate_radial_velocity(&mut self, at: Vector2<f64>, extra_var: f64) {
        let Some(u) = line_of_sight(at) else {
            return;
        };
        if !(extra_var.is_finite() && extra_var > 0.0) {
            return;
        }
        let add = u * u.transpose() * extra_var;
        let mut pv = self.p.fixed_view_mut::<2, 2>(2, 2);
        pv += add;
    }

    /// Scalar update with a radial velocity `vr` (variance `var`) measured at `at`: the row
    /// `H = (0, 0, uₓ, u_y)` with the line of sight `u` fixed by the measured position. Returns
    /// false (state unchanged) for non-finite input, a point at the origin, or `var ≤ 0`.
    pub fn update_radial(&mut self, at: Vector2<f64>, vr: f64, var: f64) -> bool {
        let Some(u) = line_of_sight(at) else {
            return false;
        };
        if !(vr.is_finite() && var.is_finite() && var > 0.0) {
            return false;
        }
        let h = Vector4::new(0.0, 0.0, u.x, u.y);
        let ph = self.p * h;
        let s = h.dot(&ph) + var;
        if !(s.is_finite() && s > 0.0) {
            return false;
        }
        let k = ph / s;
        let innov = vr - h.dot(&self.x);
        let i_kh = Matrix4::identity() - k * h.transpose();
        let x = self.x + k * innov;
        let p = i_kh * self.p * i_kh.transpose() + k * k.transpose() * var;
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return false;
        }
        self.x = x;
        self.p = (p + p.transpose()) * 0.5;
        true
    }
}

fn line_of_sight(at: Vector2<f64>) -> Option<Vector2<f64>> {
    let r = at.norm();
    (r.is_finite() && r > 1e-6).then(|| at / r)
}

/// Measurement covariance of a point at `(x, y)` with standard deviation `range_std_m` along the
/// line of sight and `cross_std_m` across it, rotated into x/y.
///
/// With θ the azimuth (`x = r·sinθ`, `y = r·cosθ`), the radial unit vector is `(sinθ, cosθ)` and
/// the cross-range one `(cosθ, −sinθ)`: `R = σr²·e_r e_rᵀ + σc²·e_c e_cᵀ`.
pub fn polar_noise(x: f64, y: f64, range_std_m: f64, cross_std_m: f64) -> Matrix2<f64> {
    let r = (x * x + y * y).sqrt();
    let (s, c) = if r > 1e-9 { (x / r, y / r) } else { (0.0, 1.0) };
    let er = Vector2::new(s, c);
    let ec = Vector2::new(c, -s);
    er * er.transpose() * (range_std_m * range_std_m)
        + ec * ec.transpose() * (cross_std_m * cross_std_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal, Uniform};

    #[test]
    fn converges_on_constant_velocity_with_jittered_dt() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.2).unwrap();
        // Frame period 33 ms ± 15 ms jitter, sometimes a dropped frame (double dt).
        let jitter = Uniform::new(0.018, 0.048).unwrap();
        let (vx, vy) = (1.5, -0.8);
        let (mut tx, mut ty) = (-3.0, 15.0);
        let r = Matrix2::identity() * 0.04;
        let mut kf = Kalman::new(Vector2::new(tx, ty), r, 5.0);
        for i in 0..300 {
            let mut dt = jitter.sample(&mut rng);
            if i % 37 == 0 {
                dt *= 2.0;
            }
            tx += vx * dt;
            ty += vy * dt;
            kf.predict(dt, 0.5);
            let z = Vector2::new(tx + noise.sample(&mut rng), ty + noise.sample(&mut rng));
            assert!(kf.update(z, r));
        }
        let v = kf.velocity();
        assert!((v.x - vx).abs() < 0.15 && (v.y - vy).abs() < 0.15, "{v:?}");
        let p = kf.position();
        assert!((p.x - tx).abs() < 0.2 && (p.y - ty).abs() < 0.2, "{p:?}");
        // The filter is more certain than one measurement.
        assert!(kf.position_cov()[(0, 0)] < 0.04);
    }

    #[test]
    fn polar_noise_is_elongated_across_range() {
        // Target straight ahead: cross-range = x.
        let r = polar_noise(0.0, 10.0, 0.1, 1.0);
        assert!((r[(0, 0)] - 1.0).abs() < 1e-12 && (r[(1, 1)] - 0.01).abs() < 1e-12);
        // Target at 90° right: range = x.
        let r = polar_noise(10.0, 0.0, 0.1, 1.0);
        assert!((r[(0, 0)] - 0.01).abs() < 1e-12 && (r[(1, 1)] - 1.0).abs() < 1e-12);
        // 45°: symmetric with a positive... correlation sign check: along (1,1) small variance.
        let r = polar_noise(5.0, 5.0, 0.1, 1.0);
        let d = Vector2::new(1.0, 1.0).normalize();
        assert!(((d.transpose() * r * d)[(0, 0)] - 0.01).abs() < 1e-12);
    }

    #[test]
    fn doppler_updates_pin_the_radial_velocity() {
        // A target at (0, 20) moving away at 2 m/s; positions alone are noisy, Doppler is exact
        // up to 0.1 m/s.
        let r = Matrix2::identity() * 0.25;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, 0.5).unwrap();
        let dnoise = Normal::new(0.0, 0.1).unwrap();
        let (mut with, mut without) = (
            Kalman::new(Vector2::new(0.0, 20.0), r, 4.0),
            Kalman::new(Vector2::new(0.0, 20.0), r, 4.0),
        );
        let mut y = 20.0;
        for _ in 0..15 {
            y += 2.0 * 0.033;
            let z = Vector2::new(noise.sample(&mut rng), y + noise.sample(&mut rng));
            for kf in [&mut with, &mut without] {
                kf.predict(0.033, 1.0);
                assert!(kf.update(z, r));
            }
            assert!(with.update_radial(z, 2.0 + dnoise.sample(&mut rng), 0.01));
        }
        let (vr, var) = with.radial_velocity(Vector2::new(0.0, y)).unwrap();
        assert!((vr - 2.0).abs() < 0.15, "{vr}");
        let (_, var_without) = without.radial_velocity(Vector2::new(0.0, y)).unwrap();
        assert!(var < 0.2 * var_without, "{var} vs {var_without}");
        // Off-axis: the prediction projects the velocity on that line of sight.
        let (vr_side, _) = with.radial_velocity(Vector2::new(20.0, 0.0)).unwrap();
        assert!(vr_side.abs() < 0.5, "{vr_side}");
        // Bad input changes nothing.
        let before = with;
        assert!(!with.update_radial(Vector2::zeros(), 1.0, 0.01));
        assert!(!with.update_radial(Vector2::new(0.0, 5.0), f64::NAN, 0.01));
        assert!(!with.update_radial(Vector2::new(0.0, 5.0), 1.0, 0.0));
        assert_eq!(with, before);
        assert!(with.radial_velocity(Vector2::zeros()).is_none());
    }

    #[test]
    fn bad_input_leaves_state_unchanged() {
        let r = Matrix2::identity();
        let mut kf = Kalman::new(Vector2::new(1.0, 2.0), r, 1.0);
        let before = kf;
        assert!(!kf.update(Vector2::new(f64::NAN, 0.0), r));
        kf.predict(-1.0, 1.0);
        kf.predict(f64::NAN, 1.0);
        assert_eq!(kf, before);
    }
}
