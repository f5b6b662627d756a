//! The simulated scene: objects turned into radar scatterers (visible faces of vehicles,
//! limbs of pedestrians and riders), static clutter, radar shadowing and scintillation, plus
//! the ground truth in the radar frame.

use crate::radar::{MicroMotion, Scatterer};
use crate::rng::{Stream, frame_rng, mix};
use crate::scenario::{Scenario, SimClass};
use crate::world::{ObjectState, World};
use rand::Rng;
use rand_distr::StandardNormal;

/// One ground-truth object in the radar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthObject {
    /// Object id.
    pub id: u32,
    /// Class.
    pub class: SimClass,
    /// x right (m).
    pub x_m: f64,
    /// y forward (m).
    pub y_m: f64,
    /// Velocity x (m/s).
    pub vx_mps: f64,
    /// Velocity y (m/s).
    pub vy_mps: f64,
}

/// Radar pose in the world: rotation world → radar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadarPose {
    /// World position x (m).
    pub x_m: f64,
    /// World position y (m).
    pub y_m: f64,
    /// Height above ground (m).
    pub height_m: f64,
    /// cos(yaw).
    cos_yaw: f64,
    /// sin(yaw).
    sin_yaw: f64,
}

impl RadarPose {
    /// From the scenario's radar section.
    pub fn new(s: &Scenario) -> Self {
        let (sin_yaw, cos_yaw) = s.radar.yaw_deg.to_radians().sin_cos();
        Self {
            x_m: s.radar.x_m,
            y_m: s.radar.y_m,
            height_m: s.radar.height_m,
            cos_yaw,
            sin_yaw,
        }
    }

    /// World ground point → radar frame (x right, y forward).
    pub fn radar_from_world(&self, x: f64, y: f64) -> [f64; 2] {
        let (dx, dy) = (x - self.x_m, y - self.y_m);
        [
            self.cos_yaw * dx - self.sin_yaw * dy,
            self.sin_yaw * dx + self.cos_yaw * dy,
        ]
    }

    /// World vector → radar frame.
    pub fn radar_vec_from_world(&self, vx: f64, vy: f64) -> [f64; 2] {
        [
            self.cos_yaw * vx - self.sin_yaw * vy,
            self.sin_yaw * vx + self.cos_yaw * vy,
        ]
    }

    /// Radar frame vector → world.
    pub fn world_vec_from_radar(&self, x: f64, y: f64) -> [f64; 2] {
        [
            self.cos_yaw * x + self.sin_yaw * y,
            -self.sin_yaw * x + self.cos_yaw * y,
        ]
    }

    /// The radar's boresight yaw in the world (rad).
    pub fn yaw_rad(&self) -> f64 {
        self.sin_yaw.atan2(self.cos_yaw)
    }
}

#[derive(Debug, Clone, Copy)]
struct ClutterReflector {
    pos_m: [f64; 3],
    rcs_m2: f64,
    phase_rad: f64,
}

/// Scene set-up shared by the radar and camera generators.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The scenario (resolved).
    pub scenario: Scenario,
    /// Effective seed.
    pub seed: u64,
    /// Object trajectories.
    pub world: World,
    /// Radar pose.
    pub radar_pose: RadarPose,
    clutter: Vec<ClutterReflector>,
}

/// Maximum scatterers one object contributes.
pub const MAX_SCATTERERS_PER_OBJECT: usize = 24;

impl Scene {
    /// Builds the scene of `scenario` with `seed` (random clutter is drawn here).
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        let mut scenario = scenario.clone();
        scenario.seed = seed;
        let radar_pose = RadarPose::new(&scenario);
        let mut rng = frame_rng(seed, Stream::Scene, 0);
        let cl = &scenario.clutter;
        let mut clutter = Vec::with_capacity(cl.points.len() + cl.random_count as usize);
        for p in &cl.points {
            let [x, y] = radar_pose.radar_from_world(p.x_m, p.y_m);
            clutter.push(ClutterReflector {
                pos_m: [x, y, p.z_m - radar_pose.height_m],
                rcs_m2: p.rcs_m2,
                phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
            });
        }
        let [x0, x1, y0, y1] = cl.random_region_m;
        let [lo, hi] = cl.random_rcs_m2;
        for _ in 0..cl.random_count {
            let wx = x0 + (x1 - x0) * rng.random::<f64>();
            let wy = y0 + (y1 - y0) * rng.random::<f64>();
            let rcs = (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp();
            let z = 0.1 + 0.9 * rng.random::<f64>();
            let [x, y] = radar_pose.radar_from_world(wx, wy);
            clutter.push(ClutterReflector {
                pos_m: [x, y, z - radar_pose.height_m],
                rcs_m2: rcs,
                phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
            });
        }
        Self {
            world: World::new(&scenario),
            radar_pose,
            clutter,
            seed,
            scenario,
        }
    }

    /// Upper bound of the scatterers of one frame (for buffer reservation).
    pub fn max_scatterers(&self) -> usize {
        self.world.len() * MAX_SCATTERERS_PER_OBJECT + self.clutter.len()
    }

    /// Ground truth at `t_s` in the radar frame: the objects inside the radar field of view
    /// (|azimuth| ≤ `radar.fov_deg`, range below `max_range_m`).
    pub fn truth(&self, states: &[ObjectState], max_range_m: f64, out: &mut Vec<TruthObject>) {
        out.clear();
        let fov = self.scenario.radar.fov_deg.to_radians();
        for st in states {
            let [x, y] = self.radar_pose.radar_from_world(st.x_m, st.y_m);
            let [vx, vy] = self.radar_pose.radar_vec_from_world(st.vx_mps, st.vy_mps);
            if y <= 0.0 || x.atan2(y).abs() > fov || x.hypot(y) >= max_range_m {
                continue;
            }
            out.push(TruthObject {
                id: st.id,
                class: st.class,
                x_m: x,
                y_m: y,
                vx_mps: vx,
                vy_mps: vy,
            });
        }
    }

    /// Scatterers of all objects and the clutter at scenario time `t_s` (states from
    /// [`World::states_at`] at `t_s`); `rng` draws the scintillation of this frame.
    pub fn scatterers<R: Rng>(
        &self,
        t_s: f64,
        states: &[ObjectState],
        rng: &mut R,
        out: &mut Vec<Scatterer>,
    ) {
        out.clear();
        let fluct_db = self.scenario.noise.rcs_fluctuation_db;
        for st in states {
            let start = out.len();
            self.object_scatterers(t_s, st, out);
            // Shadowing by nearer objects, then scintillation.
            for s in &mut out[start..] {
                s.gain *= self.shadow_factor(st.index, s, states);
                if fluct_db > 0.0 {
                    let g: f64 = rng.sample(StandardNormal);
                    s.gain *= 10f64.powf(fluct_db * g / 20.0);
                }
            }
        }
        for c in &self.clutter {
            out.push(Scatterer {
                pos_m: c.pos_m,
                vel_mps: [0.0; 3],
                rcs_m2: c.rcs_m2,
                phase_rad: c.phase_rad,
                gain: 1.0,
                micro: MicroMotion::default(),
            });
        }
    }

    fn shadow_factor(&self, own: usize, s: &Scatterer, states: &[ObjectState]) -> f64 {
        let factor = self.scenario.radar.shadow_amplitude_factor;
        if factor >= 1.0 {
            return 1.0;
        }
        let [sx, sy, sz] = s.pos_m;
        let d2 = sx * sx + sy * sy;
        if d2 < 1e-6 {
            return 1.0;
        }
        let mut g = 1.0;
        for o in states {
            if o.index == own {
                continue;
            }
            let [ox, oy] = self.radar_pose.radar_from_world(o.x_m, o.y_m);
            let t = (ox * sx + oy * sy) / d2;
            if !(0.0..0.98).contains(&t) {
                continue;
            }
            // Distance of the occluder's centre from the line of sight, and its half-extent
            // across that line.
            let dist = (ox * sy - oy * sx).abs() / d2.sqrt();
            let ray_heading = sx.atan2(sy);
            let alpha = o.heading_rad - self.radar_pose.yaw_rad() - ray_heading;
            let [l, w, h] = o.extent_m;
            let half = 0.5 * (l * alpha.sin().abs() + w * alpha.cos().abs());
            // Height of the line of sight above ground where it passes the occluder.
            let z_ray = self.radar_pose.height_m + sz * t;
            if dist < half && z_ray < h {
                g *= factor;
            }
        }
        g
    }

    fn object_scatterers(&self, t_s: f64, st: &ObjectState, out: &mut Vec<Scatterer>) {
        let pose = &self.radar_pose;
        let [cx, cy] = pose.radar_from_world(st.x_m, st.y_m);
        let [vx, vy] = pose.radar_vec_from_world(st.vx_mps, st.vy_mps);
        let h = st.heading_rad - pose.yaw_rad();
        let fwd = [h.sin(), h.cos()];
        let right = [h.cos(), -h.sin()];
        let zr = pose.height_m;
        let [l, w, height] = st.extent_m;
        let base_phase = |k: u64| {
            (mix(self.seed, 0x5ca7 + st.id as u64, k) as f64 / u64::MAX as f64) * std::f64::consts::TAU
        };
        let start = out.len();
        let mut push = |f: f64, r: f64, z: f64, weight: f64, micro: MicroMotion, k: u64| {
            if out.len() - start >= MAX_SCATTERERS_PER_OBJECT {
                return;
            }
            out.push(Scatterer {
                pos_m: [
                    cx + f * fwd[0] + r * right[0],
                    cy + f * fwd[1] + r * right[1],
                    z - zr,
                ],
                vel_mps: [vx, vy, 0.0],
                rcs_m2: weight,
                phase_rad: base_phase(k),
                gain: 1.0,
                micro,
            });
        };
        let speed = st.speed_mps();
        let dir3 = [fwd[0], fwd[1], 0.0];
        match st.class {
            SimClass::Person => {
                // Torso, head, two arms and two legs; limbs swing along the heading at the gait
                // frequency, arms opposite to the legs on the same side.
                let gait = (speed / 1.4).clamp(0.0, 1.5);
                let omega = TWO_PI_F * 0.95 * (0.6 + 0.4 * gait);
                let phase0 = base_phase(99) + omega * t_s;
                let swing = |amp: f64, ph: f64| MicroMotion {
                    dir: dir3,
                    amp_m: if speed > 0.15 { amp * gait.min(1.2) } else { 0.0 },
                    omega_rad_s: omega,
                    phase_rad: phase0 + ph,
                };
                let s = height / 1.75;
                push(0.0, 0.0, 1.25 * s, 0.42, MicroMotion::default(), 0);
                push(0.0, 0.0, 1.62 * s, 0.08, MicroMotion::default(), 1);
                push(0.0, -0.22, 1.05 * s, 0.1, swing(0.22, 0.0), 2);
                push(0.0, 0.22, 1.05 * s, 0.1, swing(0.22, std::f64::consts::PI), 3);
                push(0.0, -0.1, 0.45 * s, 0.15, swing(0.32, std::f64::consts::PI), 4);
                push(0.0, 0.1, 0.45 * s, 0.15, swing(0.32, 0.0), 5);
            }
            SimClass::Bicycle => {
                // Frame and wheels, rider torso, pedalling legs.
                let omega = TWO_PI_F * 1.2 * (speed / 4.0).clamp(0.0, 1.5);
                let phase0 = base_phase(99) + omega * t_s;
                let pedal = |ph: f64| MicroMotion {
                    dir: dir3,
                    amp_m: if speed > 0.3 { 0.17 } else { 0.0 },
                    omega_rad_s: omega,
                    phase_rad: phase0 + ph,
                };
                push(0.45 * l, 0.0, 0.35, 0.15, MicroMotion::default(), 0);
                push(-0.45 * l, 0.0, 0.35, 0.15, MicroMotion::default(), 1);
                push(0.0, 0.0, 0.6, 0.15, MicroMotion::default(), 2);
                push(-0.1 * l, 0.0, 1.3 * height / 1.75, 0.35, MicroMotion::default(), 3);
                push(0.0, -0.15, 0.55, 0.1, pedal(0.0), 4);
                push(0.0, 0.15, 0.55, 0.1, pedal(std::f64::consts::PI), 5);
            }
            SimClass::Car | SimClass::Truck | SimClass::Bus | SimClass::Motorcycle => {
                // Visible faces of the footprint rectangle: a face is seen when its outward
                // normal points towards the radar; specular faces reflect more.
                let z = (0.35 * height).clamp(0.3, 1.2);
                let to_radar = {
                    let d = (cx * cx + cy * cy).sqrt().max(1e-6);
                    [-cx / d, -cy / d]
                };
                let cos_f = fwd[0] * to_radar[0] + fwd[1] * to_radar[1];
                let cos_r = right[0] * to_radar[0] + right[1] * to_radar[1];
                let per_side = ((l / 1.5).round() as usize).clamp(2, 6);
                let per_end = if w > 1.0 { 2 } else { 1 };
                let mut k = 0u64;
                let mut pts: [(f64, f64, f64); MAX_SCATTERERS_PER_OBJECT] =
                    [(0.0, 0.0, 0.0); MAX_SCATTERERS_PER_OBJECT];
                let mut np = 0usize;
                let mut add = |f: f64, r: f64, wgt: f64| {
                    if np < pts.len() {
                        pts[np] = (f, r, wgt);
                        np += 1;
                    }
                };
                // Front or back face.
                if cos_f.abs() > 0.05 {
                    let f = 0.5 * l * cos_f.signum();
                    for i in 0..per_end {
                        let r = w * ((i as f64 + 0.5) / per_end as f64 - 0.5);
                        add(f, r, 0.3 + cos_f.abs());
                    }
                }
                // Left or right side.
                if cos_r.abs() > 0.05 {
                    let r = 0.5 * w * cos_r.signum();
                    for i in 0..per_side {
                        let f = l * ((i as f64 + 0.5) / per_side as f64 - 0.5);
                        add(f, r, 0.3 + cos_r.abs());
                    }
                }
                // The corner between the two visible faces (strong edge return).
                add(0.5 * l * cos_f.signum(), 0.5 * w * cos_r.signum(), 0.8);
                let total: f64 = pts[..np].iter().map(|p| p.2).sum();
                for &(f, r, wgt) in &pts[..np] {
                    push(f, r, z, wgt / total.max(1e-9), MicroMotion::default(), k);
                    k += 1;
                }
            }
        }
        for s in &mut out[start..] {
            s.rcs_m2 *= st.rcs_m2;
        }
    }
}

const TWO_PI_F: f64 = std::f64::consts::TAU;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn car_scatterers_sum_to_rcs_and_face_the_radar() {
        let s = Scenario::parse(
            "duration_s = 1.0\n[noise]\nrcs_fluctuation_db = 0.0\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, -5.0, 10.0], [1.0, 5.0, 10.0]]\n",
            "t",
        )
        .unwrap();
        let scene = Scene::new(&s, 1);
        let mut st = Vec::new();
        scene.world.states_at(0.5, &mut st);
        let mut out = Vec::new();
        let mut rng = frame_rng(1, Stream::Radar, 0);
        scene.scatterers(0.5, &st, &mut rng, &mut out);
        let total: f64 = out.iter().map(|s| s.rcs_m2).sum();
        assert!((total - 10.0).abs() < 1e-9, "{total}");
        // Car crossing at y = 10 m: only its near (y < 10) side is visible.
        assert!(out.iter().all(|s| s.pos_m[1] <= 10.0 + 1e-9), "{out:?}");
        assert!(out.iter().all(|s| (s.vel_mps[0] - 10.0).abs() < 1e-9));
    }

    #[test]
    fn person_behind_car_is_shadowed() {
        let s = Scenario::parse(
            "duration_s = 1.0\n[noise]\nrcs_fluctuation_db = 0.0\n\
             [[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 8.0]]\nheading_deg = 90.0\n\
             [[objects]]\nclass = \"person\"\nextent_m = [0.45, 0.55, 1.2]\nwaypoints = [[0.0, 0.0, 14.0]]\n",
            "t",
        )
        .unwrap();
        let scene = Scene::new(&s, 1);
        let mut st = Vec::new();
        scene.world.states_at(0.0, &mut st);
        let mut out = Vec::new();
        let mut rng = frame_rng(1, Stream::Radar, 0);
        scene.scatterers(0.0, &st, &mut rng, &mut out);
        let person: Vec<_> = out.iter().filter(|s| s.pos_m[1] > 12.0).collect();
        assert!(!person.is_empty());
        assert!(person.iter().all(|s| s.gain < 0.5), "{person:?}");
    }
}
