//! Camera synthesis: pinhole projection of each object's 3D box and a detector model (box
//! noise, misses, false positives, class confusion, occlusion). No pixel data.
//!
//! Camera frame: X right, Y down, Z forward (optical axis). A world point `P` maps to
//! `u = fx·X/Z + cx`, `v = fy·Y/Z + cy` with `(X, Y, Z) = R·(P − C)`, where `C` is the camera
//! centre and the rows of `R` are the camera's right, down and forward axes in the world.
//!
//! ```
//! # #[cfg(feature = "truth")] {
//! use rcmot_sim::camera::PinholeCamera;
//! let cam = PinholeCamera::new([545.0, 545.0, 315.0, 250.0], (640, 480), [0.0, 0.0, 1.635], 0.0, 0.0, 0.0);
//! let (u, v) = cam.project([0.0, 10.0, 1.635]).unwrap();
//! assert!((u - 315.0).abs() < 1e-9 && (v - 250.0).abs() < 1e-9);
//! # }
//! ```

use crate::scenario::{DetectorSection, Scenario, SimClass};
use crate::scene::RadarPose;
use crate::world::ObjectState;
use rand::Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};
use shm_types::ObjectClass;

/// A pinhole camera at a pose in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// `[fx, fy, cx, cy]` (px).
    pub intrinsics: [f64; 4],
    /// Image size (px).
    pub image_size: (u32, u32),
    /// Camera centre in the world (m).
    pub centre_m: [f64; 3],
    /// Rows: right, down, forward axes in world coordinates.
    pub rotation: [[f64; 3]; 3],
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl PinholeCamera {
    /// A camera with world yaw (from +y towards +x), pitch (negative down) and roll, radians.
    pub fn new(
        intrinsics: [f64; 4],
        image_size: (u32, u32),
        centre_m: [f64; 3],
        yaw_rad: f64,
        pitch_rad: f64,
        roll_rad: f64,
    ) -> Self {
        let (sy, cy) = yaw_rad.sin_cos();
        let (sp, cp) = pitch_rad.sin_cos();
        let fwd = [sy * cp, cy * cp, sp];
        let right0 = [cy, -sy, 0.0];
        let up0 = cross(right0, fwd);
        let down0 = [-up0[0], -up0[1], -up0[2]];
        // Roll about the optical axis: positive turns the image clockwise for the viewer.
        let (sr, cr) = roll_rad.sin_cos();
        let right = [
            cr * right0[0] + sr * down0[0],
            cr * right0[1] + sr * down0[1],
            cr * right0[2] + sr * down0[2],
        ];
        let down = [
            -sr * right0[0] + cr * down0[0],
            -sr * right0[1] + cr * down0[1],
            -sr * right0[2] + cr * down0[2],
        ];
        Self {
            intrinsics,
            image_size,
            centre_m,
            rotation: [right, down, fwd],
        }
    }

    /// The scenario's camera at scenario time `t_s` (decalibration events applied).
    pub fn from_scenario(s: &Scenario, t_s: f64) -> Self {
        let c = &s.camera;
        let (mut yaw, mut pitch, mut roll) = (c.yaw_deg, c.pitch_deg, c.roll_deg);
        let (mut ox, mut oy, mut h) = (c.offset_x_m, c.offset_y_m, c.height_m);
        for e in s.decalibrations.iter().filter(|e| e.t_s <= t_s) {
            yaw += e.delta_yaw_deg;
            pitch += e.delta_pitch_deg;
            roll += e.delta_roll_deg;
            ox += e.delta_x_m;
            oy += e.delta_y_m;
            h += e.delta_height_m;
        }
        let pose = RadarPose::new(s);
        let [wx, wy] = pose.world_vec_from_radar(ox, oy);
        Self::new(
            [c.fx_px, c.fy_px, c.cx_px, c.cy_px],
            (c.width_px, c.height_px),
            [pose.x_m + wx, pose.y_m + wy, h],
            pose.yaw_rad() + yaw.to_radians(),
            pitch.to_radians(),
            roll.to_radians(),
        )
    }

    /// Camera coordinates `(X right, Y down, Z forward)` of a world point.
    pub fn camera_from_world(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.centre_m[0],
            p[1] - self.centre_m[1],
            p[2] - self.centre_m[2],
        ];
        [
            dot(self.rotation[0], d),
            dot(self.rotation[1], d),
            dot(self.rotation[2], d),
        ]
    }

    /// Pixel `(u, v)` of a world point; `None` behind (or within 5 cm of) the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        let [x, y, z] = self.camera_from_world(p);
        if z < 0.05 {
            return None;
        }
        let [fx, fy, cx, cy] = self.intrinsics;
        Some((fx * x / z + cx, fy * y / z + cy))
    }

    /// Unclipped image box `[u0, v0, u1, v1]` of an object's 3D box; `None` if any corner is
    /// behind the camera.
    pub fn object_box(&self, st: &ObjectState) -> Option<[f64; 4]> {
        let [l, w, h] = st.extent_m;
        let (s, c) = st.heading_rad.sin_cos();
        let fwd = [s, c];
        let right = [c, -s];
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for (fl, rl) in [(0.5, 0.5), (0.5, -0.5), (-0.5, 0.5), (-0.5, -0.5)] {
            let x = st.x_m + fl * l * fwd[0] + rl * w * right[0];
            let y = st.y_m + fl * l * fwd[1] + rl * w * right[1];
            for z in [0.0, h] {
                let (u, v) = self.project([x, y, z])?;
                b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
            }
        }
        Some(b)
    }
}

/// One synthetic detection (what a detector would output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthDetection {
    /// Reported class.
    pub class: ObjectClass,
    /// Confidence in [0, 1].
    pub confidence: f32,
    /// `[u0, v0, u1, v1]` (px).
    pub box_px: [f32; 4],
    /// The true object (None for false positives); truth, never passed to the pipeline.
    pub object_id: Option<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Visible {
    state: usize,
    depth: f64,
    clipped: [f64; 4],
}

/// Generates camera detections for one camera model, reusing its buffers.
#[derive(Debug, Default)]
pub struct CameraSynth {
    visible: Vec<Visible>,
}

fn confusable(c: SimClass) -> ObjectClass {
    match c {
        SimClass::Person => ObjectClass::Bicycle,
        SimClass::Bicycle => ObjectClass::Person,
        SimClass::Motorcycle => ObjectClass::Bicycle,
        SimClass::Car => ObjectClass::Truck,
        SimClass::Truck => ObjectClass::Car,
        SimClass::Bus => ObjectClass::Truck,
    }
}

impl CameraSynth {
    /// A new generator.
    pub fn new() -> Self {
        Self::default()
    }

    /// A generator with room for `objects` objects (no allocation per frame up to that).
    pub fn with_capacity(objects: usize) -> Self {
        Self {
            visible: Vec::with_capacity(objects),
        }
    }

    /// Detections of one camera frame seen by `cam` of the objects `states`, with the errors of
    /// `det` drawn from `rng`; appended to `out` after clearing it.
    pub fn frame<R: Rng>(
        &mut self,
        cam: &PinholeCamera,
        det: &DetectorSection,
        states: &[ObjectState],
        rng: &mut R,
        out: &mut Vec<SynthDetection>,
    ) {
        out.clear();
        let (wpx, hpx) = (cam.image_size.0 as f64, cam.image_size.1 as f64);
        self.visible.clear();
        for (i, st) in states.iter().enumerate() {
            let Some(b) = cam.object_box(st) else { continue };
            let area = (b[2] - b[0]) * (b[3] - b[1]);
            let clipped = [b[0].max(0.0), b[1].max(0.0), b[2].min(wpx), b[3].min(hpx)];
            let vis = (clipped[2] - clipped[0]).max(0.0) * (clipped[3] - clipped[1]).max(0.0);
            if area <= 0.0 || vis / area < det.min_visible_fraction {
                continue;
            }
            let depth = cam.camera_from_world([st.x_m, st.y_m, 0.5 * st.extent_m[2]])[2];
            self.visible.push(Visible {
                state: i,
                depth,
                clipped,
            });
        }
        self.visible
            .sort_unstable_by(|a, b| a.depth.total_cmp(&b.depth).then(a.state.cmp(&b.state)));
        for k in 0..self.visible.len() {
            let v = self.visible[k];
            let b = v.clipped;
            // Fraction of the box covered by nearer boxes, on a 12 × 12 grid.
            const G: usize = 12;
            let mut covered = 0usize;
            for gy in 0..G {
                let py = b[1] + (b[3] - b[1]) * (gy as f64 + 0.5) / G as f64;
                for gx in 0..G {
                    let px = b[0] + (b[2] - b[0]) * (gx as f64 + 0.5) / G as f64;
                    if self.visible[..k].iter().any(|n| {
                        let c = n.clipped;
                        px >= c[0] && px <= c[2] && py >= c[1] && py <= c[3]
                    }) {
                        covered += 1;
                    }
                }
            }
            let occ = covered as f64 / (G * G) as f64;
            // Draw every random number in a fixed order, whatever the outcome.
            let u_miss: f64 = rng.random();
            let u_conf: f64 = rng.random();
            let n: [f64; 5] = [
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
            ];
            let height = b[3] - b[1];
            if occ > det.occlusion_miss_fraction || height < det.min_box_height_px {
                continue;
            }
            let p_miss = (det.miss_rate + det.weather_miss_rate + 0.5 * occ).min(1.0);
            if u_miss < p_miss {
                continue;
            }
            let Some(st) = states.get(v.state) else { continue };
            let sigma = det.box_noise_px * (height / 100.0).max(0.05).sqrt();
            let mut bx = [
                b[0] + sigma * n[0],
                b[1] + sigma * n[1],
                b[2] + sigma * n[2],
                b[3] + sigma * n[3],
            ];
            if bx[0] > bx[2] {
                bx.swap(0, 2);
            }
            if bx[1] > bx[3] {
                bx.swap(1, 3);
            }
            let bx = [
                bx[0].clamp(0.0, wpx),
                bx[1].clamp(0.0, hpx),
                bx[2].clamp(0.0, wpx),
                bx[3].clamp(0.0, hpx),
            ];
            let class = if u_conf < det.class_confusion {
                confusable(st.class)
            } else {
                st.class.object_class()
            };
            let size_factor = (0.7 + 0.3 * (height / 40.0)).min(1.0);
            let conf = ((det.confidence_mean + det.confidence_std * n[4]) * (1.0 - 0.3 * occ) * size_factor)
                .clamp(0.05, 0.99);
            out.push(SynthDetection {
                class,
                confidence: conf as f32,
                box_px: bx.map(|x| x as f32),
                object_id: Some(st.id),
            });
        }
        // False positives: random boxes with low confidence.
        if det.false_positives_per_frame > 0.0
            && let Ok(p) = Poisson::new(det.false_positives_per_frame)
        {
            let count = (p.sample(rng) as usize).min(8);
            for _ in 0..count {
                let class = if rng.random::<f64>() < 0.6 {
                    ObjectClass::Person
                } else {
                    ObjectClass::Car
                };
                let h = 20.0 + 100.0 * rng.random::<f64>();
                let w = if class == ObjectClass::Person { 0.4 * h } else { 1.6 * h };
                let u0 = (wpx - w).max(1.0) * rng.random::<f64>();
                let v1 = hpx * (0.45 + 0.55 * rng.random::<f64>());
                let conf = 0.3 + 0.3 * rng.random::<f64>();
                out.push(SynthDetection {
                    class,
                    confidence: conf as f32,
                    box_px: [u0, (v1 - h).max(0.0), (u0 + w).min(wpx), v1].map(|x| x as f32),
                    object_id: None,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinhole_matches_formula() {
        let cam = PinholeCamera::new([545.0, 540.0, 315.0, 250.0], (640, 480), [0.5, 0.0, 1.6], 0.0, 0.0, 0.0);
        // Point 1 m right, 0.6 m below the camera, 8 m ahead.
        let (u, v) = cam.project([1.5, 8.0, 1.0]).unwrap();
        assert!((u - (545.0 * 1.0 / 8.0 + 315.0)).abs() < 1e-9);
        assert!((v - (540.0 * 0.6 / 8.0 + 250.0)).abs() < 1e-9);
        assert!(cam.project([0.0, -1.0, 1.0]).is_none());
    }

    #[test]
    fn pitch_down_moves_horizon_up() {
        let level = PinholeCamera::new([545.0, 545.0, 315.0, 250.0], (640, 480), [0.0, 0.0, 1.6], 0.0, 0.0, 0.0);
        let down = PinholeCamera::new([545.0, 545.0, 315.0, 250.0], (640, 480), [0.0, 0.0, 1.6], 0.0, -5f64.to_radians(), 0.0);
        let far = [0.0, 1000.0, 1.6];
        let (_, v0) = level.project(far).unwrap();
        let (_, v1) = down.project(far).unwrap();
        assert!((v0 - 250.0).abs() < 1e-6);
        assert!((v1 - (250.0 - 545.0 * 5f64.to_radians().tan())).abs() < 0.1, "{v1}");
        // Yaw to the right moves a boresight point to the left of the image.
        let yawed = PinholeCamera::new([545.0, 545.0, 315.0, 250.0], (640, 480), [0.0, 0.0, 1.6], 0.1, 0.0, 0.0);
        assert!(yawed.project([0.0, 10.0, 1.6]).unwrap().0 < 315.0);
    }
}
