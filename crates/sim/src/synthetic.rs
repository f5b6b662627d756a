//! A small deterministic synthetic scene for the tracker's tests and benchmarks (no renderer):
//! objects moving at constant velocity inside a box in front of the radar, reflected at its
//! walls, observed as radar detections (polar noise) and camera boxes through a fixed affine
//! image ↔ ground mapping, whose inverse is [`SyntheticScene::calibration`].
//!
//! ```
//! use rcmot_sim::synthetic::SyntheticScene;
//! use shm_types::{CameraDetections, RadarDetections};
//! let mut scene = SyntheticScene::new(10, 42);
//! let (mut r, mut c) = (Box::new(RadarDetections::EMPTY), Box::new(CameraDetections::EMPTY));
//! scene.step(&mut r, &mut c);
//! assert_eq!((r.count, c.count), (10, 10));
//! ```

use shm_types::{
    Calibration, CameraDetection, CameraDetections, ObjectClass, RadarDetection, RadarDetections,
};

/// Ground-truth state of one synthetic object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticObject {
    /// Ground-truth id (1-based).
    pub id: u64,
    /// Class.
    pub class: ObjectClass,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// vx, m/s.
    pub vx: f64,
    /// vy, m/s.
    pub vy: f64,
}

/// The scene; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct SyntheticScene {
    /// Objects (truth).
    pub objects: Vec<SyntheticObject>,
    /// Frame period, ns.
    pub period_ns: u64,
    /// Frames stepped so far.
    pub frame: u64,
    /// Radar range σ, m.
    pub range_std_m: f64,
    /// Radar azimuth σ, rad.
    pub azimuth_std_rad: f64,
    /// Camera box noise σ, px.
    pub pixel_std: f64,
    rng: u64,
}

/// Image from ground: `u = U0 + SU·x`, `v = V0 + SV·y`.
const U0: f64 = 320.0;
const SU: f64 = 25.0;
const V0: f64 = 40.0;
const SV: f64 = 14.0;
const X_MAX: f64 = 12.0;
const Y_MIN: f64 = 3.0;
const Y_MAX: f64 = 30.0;

impl SyntheticScene {
    /// `n` objects (every third a car, the rest persons) with seeded positions and velocities.
    pub fn new(n: usize, seed: u64) -> Self {
        let mut s = Self {
            objects: Vec::with_capacity(n),
            period_ns: 33_333_333,
            frame: 0,
            range_std_m: 0.1,
            azimuth_std_rad: 0.01,
            pixel_std: 1.0,
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
        };
        for i in 0..n {
            let car = i % 3 == 2;
            let speed = if car { 4.0 } else { 1.3 };
            let a = s.uniform() * std::f64::consts::TAU;
            let o = SyntheticObject {
                id: i as u64 + 1,
                class: if car {
                    ObjectClass::Car
                } else {
                    ObjectClass::Person
                },
                x: (s.uniform() * 2.0 - 1.0) * X_MAX,
                y: Y_MIN + s.uniform() * (Y_MAX - Y_MIN),
                vx: speed * a.cos(),
                vy: speed * a.sin(),
            };
            s.objects.push(o);
        }
        s
    }

    /// The image → ground calibration of the scene's camera.
    pub fn calibration() -> Calibration {
        Calibration {
            epoch: 1,
            upper: [
                1.0 / SU,
                0.0,
                -U0 / SU,
                0.0,
                1.0 / SV,
                -V0 / SV,
                0.0,
                0.0,
                1.0,
            ],
            image_height_px: 480.0,
            reproj_error_m: 0.2,
            ..Default::default()
        }
    }

    /// Capture time of the current frame, ns (frame 0 at one period, never 0).
    pub fn t_ns(&self) -> u64 {
        (self.frame + 1) * self.period_ns
    }

    /// Moves the objects one period and writes this frame's detections (one radar and one camera
    /// detection per object, in object order, headers with seq and capture time).
    pub fn step(&mut self, radar: &mut RadarDetections, camera: &mut CameraDetections) {
        let dt = self.period_ns as f64 * 1e-9;
        if self.frame > 0 {
            for o in &mut self.objects {
                o.x += o.vx * dt;
                o.y += o.vy * dt;
                if o.x.abs() > X_MAX {
                    o.vx = -o.vx;
                }
                if o.y < Y_MIN || o.y > Y_MAX {
                    o.vy = -o.vy;
                }
            }
        }
        self.frame += 1;
        let t = self.t_ns();
        radar.clear();
        radar.frame.seq = self.frame - 1;
        radar.frame.t_capture_ns = t;
        camera.clear();
        camera.frame.seq = self.frame - 1;
        camera.frame.t_capture_ns = t;
        camera.image_width = 640;
        camera.image_height = 480;
        for i in 0..self.objects.len() {
            let o = self.objects[i];
            let r = (o.x * o.x + o.y * o.y).sqrt() + self.gauss() * self.range_std_m;
            let az = o.x.atan2(o.y) + self.gauss() * self.azimuth_std_rad;
            radar.push(RadarDetection {
                range_m: r as f32,
                azimuth_rad: az as f32,
                x_m: (r * az.sin()) as f32,
                y_m: (r * az.cos()) as f32,
                // Radial velocity (positive away from the radar).
                velocity_mps: (o.vx * az.sin() + o.vy * az.cos()) as f32,
                score: 1.0,
                ..RadarDetection::ZERO
            });
            let u = U0 + SU * o.x + self.gauss() * self.pixel_std;
            let v = V0 + SV * o.y + self.gauss() * self.pixel_std;
            let h = if o.class == ObjectClass::Car {
                60.0
            } else {
                90.0
            };
            camera.push(CameraDetection::from_box(
                o.class,
                0.9,
                [
                    (u - 20.0) as f32,
                    (v - h) as f32,
                    (u + 20.0) as f32,
                    v as f32,
                ],
            ));
        }
    }

    fn next_u64(&mut self) -> u64 {
        // xorshift64*
        let mut x = self.rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn gauss(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-12);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
