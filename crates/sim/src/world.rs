//! Object kinematics: where every scenario object is at scenario time `t`.
//!
//! ```
//! # #[cfg(feature = "truth")] {
//! use rcmot_sim::{Scenario, world::World};
//! let s = Scenario::parse(
//!     "duration_s = 10.0\n[[objects]]\nclass = \"person\"\nwaypoints = [[0.0, 0.0, 5.0], [10.0, 0.0, 15.0]]\n",
//!     "inline",
//! ).unwrap();
//! let w = World::new(&s);
//! let mut states = Vec::new();
//! w.states_at(5.0, &mut states);
//! assert!((states[0].y_m - 10.0).abs() < 1e-9 && (states[0].vy_mps - 1.0).abs() < 1e-9);
//! # }
//! ```

use crate::scenario::{ObjectSpec, Scenario, SimClass};

/// State of one object at one instant (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectState {
    /// Index into `Scenario::objects`.
    pub index: usize,
    /// Ground-truth id.
    pub id: u32,
    /// Class.
    pub class: SimClass,
    /// Centre x (m).
    pub x_m: f64,
    /// Centre y (m).
    pub y_m: f64,
    /// Velocity x (m/s).
    pub vx_mps: f64,
    /// Velocity y (m/s).
    pub vy_mps: f64,
    /// Heading, radians from +y towards +x.
    pub heading_rad: f64,
    /// `[length, width, height]` (m).
    pub extent_m: [f64; 3],
    /// Radar cross-section (m²).
    pub rcs_m2: f64,
}

impl ObjectState {
    /// Speed over ground (m/s).
    pub fn speed_mps(&self) -> f64 {
        self.vx_mps.hypot(self.vy_mps)
    }
}

#[derive(Debug, Clone)]
enum Motion {
    Waypoints(Vec<[f64; 3]>),
    Path {
        /// The path as straight pieces and corner arcs, in travel order.
        pieces: Vec<Piece>,
        total_m: f64,
        closed: bool,
        /// `[t, v]` knots; a single knot = constant speed.
        speed: Vec<[f64; 2]>,
        /// `F(t_k)` = distance travelled from the first knot to knot k.
        cum_dist: Vec<f64>,
        start_s: f64,
    },
}

/// One piece of a path: a straight segment or the arc that rounds a corner.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    /// Distance along the path where the piece starts (m).
    start_m: f64,
    len_m: f64,
    shape: Shape,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// From `from` along the unit vector `dir` (zero for a repeated point).
    Line { from: [f64; 2], dir: [f64; 2] },
    /// Circle of `radius` about `centre`, from polar angle `angle0` (rad, from +x towards +y),
    /// turning counter-clockwise for `ccw`.
    Arc {
        centre: [f64; 2],
        radius: f64,
        angle0: f64,
        ccw: bool,
    },
}

impl Piece {
    /// Position and unit tangent `u` metres into the piece.
    fn at(&self, u: f64) -> ([f64; 2], [f64; 2]) {
        match self.shape {
            Shape::Line { from, dir } => ([from[0] + u * dir[0], from[1] + u * dir[1]], dir),
            Shape::Arc {
                centre,
                radius,
                angle0,
                ccw,
            } => {
                let sign = if ccw { 1.0 } else { -1.0 };
                let (sin, cos) = (angle0 + sign * u / radius).sin_cos();
                (
                    [centre[0] + radius * cos, centre[1] + radius * sin],
                    [-sign * sin, sign * cos],
                )
            }
        }
    }
}

/// Turns above this (rad) are reversals: no arc of finite radius fits, the object turns on the
/// spot as before.
const MAX_ROUNDED_TURN_RAD: f64 = 175.0 * std::f64::consts::PI / 180.0;

/// Splits polyline `points` into straight pieces and corner arcs of radius at most `radius`
/// (each arc takes at most half of either adjacent segment). A closed path starts where the
/// arc of its first corner ends, so that every piece joins the next with the same tangent.
fn path_pieces(points: &[[f64; 2]], closed: bool, radius: f64) -> (Vec<Piece>, f64) {
    // A repeated point would make a zero-length side and leave both its corners sharp.
    let same = |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) <= 1e-9;
    let mut points: Vec<[f64; 2]> = points.to_vec();
    points.dedup_by(|b, a| same(a, b));
    while closed && points.len() > 1 && same(&points[0], &points[points.len() - 1]) {
        points.pop();
    }
    let points = &points[..];
    let n = points.len();
    let segs = if closed { n } else { n.saturating_sub(1) };
    let seg = |i: usize| {
        let (a, b) = (points[i % n], points[(i + 1) % n]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let dir = if len > 1e-12 {
            [(b[0] - a[0]) / len, (b[1] - a[1]) / len]
        } else {
            [0.0, 0.0]
        };
        (a, dir, len)
    };
    // Corner k (at points[k]): tangent length and the arc, if it is rounded.
    let corner = |k: usize| -> (f64, Option<(Shape, f64)>) {
        let interior = if closed { n >= 3 } else { k >= 1 && k + 1 < n };
        if !interior || radius <= 0.0 {
            return (0.0, None);
        }
        let (_, d_in, l_in) = seg((k + n - 1) % n);
        let (_, d_out, l_out) = seg(k);
        if l_in <= 1e-12 || l_out <= 1e-12 {
            return (0.0, None);
        }
        let cross = d_in[0] * d_out[1] - d_in[1] * d_out[0];
        let turn = cross.atan2(d_in[0] * d_out[0] + d_in[1] * d_out[1]).abs();
        if !(1e-9..=MAX_ROUNDED_TURN_RAD).contains(&turn) {
            return (0.0, None);
        }
        let half_tan = (0.5 * turn).tan();
        let r = radius.min(0.5 * l_in.min(l_out) / half_tan);
        if r < 1e-3 {
            return (0.0, None);
        }
        let t = r * half_tan;
        let p = points[k];
        let t_in = [p[0] - t * d_in[0], p[1] - t * d_in[1]];
        let ccw = cross > 0.0;
        let normal = if ccw {
            [-d_in[1], d_in[0]]
        } else {
            [d_in[1], -d_in[0]]
        };
        let centre = [t_in[0] + r * normal[0], t_in[1] + r * normal[1]];
        let angle0 = (t_in[1] - centre[1]).atan2(t_in[0] - centre[0]);
        let arc = Shape::Arc {
            centre,
            radius: r,
            angle0,
            ccw,
        };
        (t, Some((arc, r * turn)))
    };
    let mut pieces = Vec::with_capacity(2 * segs + 1);
    let mut at = 0.0;
    let mut push = |pieces: &mut Vec<Piece>, shape: Shape, len_m: f64| {
        pieces.push(Piece {
            start_m: at,
            len_m,
            shape,
        });
        at += len_m;
    };
    for i in 0..segs {
        let (a, dir, len) = seg(i);
        let (t0, _) = corner(i);
        let end = (i + 1) % n;
        let (t1, arc) = corner(end);
        let from = [a[0] + t0 * dir[0], a[1] + t0 * dir[1]];
        push(&mut pieces, Shape::Line { from, dir }, (len - t0 - t1).max(0.0));
        if let Some((shape, len_m)) = arc {
            push(&mut pieces, shape, len_m);
        }
    }
    if pieces.is_empty()
        && let Some(&p0) = points.first()
    {
        push(
            &mut pieces,
            Shape::Line {
                from: p0,
                dir: [0.0, 0.0],
            },
            0.0,
        );
    }
    (pieces, at)
}

#[derive(Debug, Clone)]
struct Body {
    id: u32,
    class: SimClass,
    extent_m: [f64; 3],
    rcs_m2: f64,
    appear_s: f64,
    disappear_s: f64,
    heading_override: Option<f64>,
    motion: Motion,
}

/// All objects' trajectories, evaluated at any time.
#[derive(Debug, Clone)]
pub struct World {
    bodies: Vec<Body>,
}

fn heading_of(dx: f64, dy: f64) -> Option<f64> {
    if dx.hypot(dy) > 1e-9 {
        Some(dx.atan2(dy))
    } else {
        None
    }
}

impl Motion {
    fn from_spec(o: &ObjectSpec) -> Self {
        if !o.waypoints.is_empty() {
            return Motion::Waypoints(o.waypoints.clone());
        }
        let radius = o
            .turn_radius_m
            .unwrap_or_else(|| o.class.default_turn_radius_m());
        let (pieces, total_m) = path_pieces(&o.path_m, o.closed, radius);
        let speed = if o.speed_profile.is_empty() {
            vec![[0.0, o.speed_mps.unwrap_or(0.0)]]
        } else {
            o.speed_profile.clone()
        };
        let mut cum_dist = vec![0.0];
        for w in speed.windows(2) {
            let last = cum_dist.last().copied().unwrap_or(0.0);
            cum_dist.push(last + 0.5 * (w[0][1] + w[1][1]) * (w[1][0] - w[0][0]));
        }
        Motion::Path {
            pieces,
            total_m,
            closed: o.closed,
            speed,
            cum_dist,
            start_s: o.start_s,
        }
    }
}

/// Speed and distance-from-first-knot of a piecewise-linear profile at `t`.
fn profile_at(speed: &[[f64; 2]], cum: &[f64], t: f64) -> (f64, f64) {
    let Some(first) = speed.first() else {
        return (0.0, 0.0);
    };
    if speed.len() == 1 || t <= first[0] {
        return (first[1], first[1] * (t - first[0]));
    }
    for (k, w) in speed.windows(2).enumerate() {
        if t < w[1][0] {
            let f = (t - w[0][0]) / (w[1][0] - w[0][0]);
            let v = w[0][1] + f * (w[1][1] - w[0][1]);
            return (v, cum[k] + 0.5 * (w[0][1] + v) * (t - w[0][0]));
        }
    }
    let last = speed[speed.len() - 1];
    let c = cum.last().copied().unwrap_or(0.0);
    (last[1], c + last[1] * (t - last[0]))
}

impl Body {
    /// Position, velocity and heading at `t` (None heading = undefined, caller keeps default).
    fn kinematics(&self, t: f64) -> ([f64; 2], [f64; 2], Option<f64>) {
        match &self.motion {
            Motion::Waypoints(w) => {
                let seg_heading = |i: usize| {
                    // Heading of segment i, else the nearest moving segment.
                    let h = |j: usize| {
                        w.get(j + 1)
                            .and_then(|b| heading_of(b[1] - w[j][1], b[2] - w[j][2]))
                    };
                    h(i).or_else(|| (0..i).rev().find_map(h))
                        .or_else(|| (i + 1..w.len().saturating_sub(1)).find_map(h))
                };
                let (Some(first), Some(last)) = (w.first(), w.last()) else {
                    return ([0.0, 0.0], [0.0, 0.0], None);
                };
                if t <= first[0] || w.len() == 1 {
                    return ([first[1], first[2]], [0.0, 0.0], seg_heading(0));
                }
                if t >= last[0] {
                    return (
                        [last[1], last[2]],
                        [0.0, 0.0],
                        seg_heading(w.len().saturating_sub(2)),
                    );
                }
                let i = w.windows(2).position(|s| t < s[1][0]).unwrap_or(0);
                let (a, b) = (w[i], w[i + 1]);
                let dt = b[0] - a[0];
                let f = (t - a[0]) / dt;
                let v = [(b[1] - a[1]) / dt, (b[2] - a[2]) / dt];
                (
                    [a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])],
                    v,
                    seg_heading(i),
                )
            }
            Motion::Path {
                pieces,
                total_m,
                closed,
                speed,
                cum_dist,
                start_s,
            } => {
                let Some(first) = pieces.first() else {
                    return ([0.0, 0.0], [0.0, 0.0], None);
                };
                let (p0, d0) = first.at(0.0);
                let first_heading = heading_of(d0[0], d0[1]);
                if *total_m <= 1e-9 {
                    return (p0, [0.0, 0.0], None);
                }
                if t < *start_s {
                    return (p0, [0.0, 0.0], first_heading);
                }
                let (v_now, f_now) = profile_at(speed, cum_dist, t);
                let (_, f_start) = profile_at(speed, cum_dist, *start_s);
                let mut s = f_now - f_start;
                let mut v = v_now;
                if *closed {
                    s = s.rem_euclid(*total_m);
                } else if s >= *total_m {
                    s = *total_m;
                    v = 0.0;
                }
                let s = s.max(0.0);
                let piece = pieces
                    .iter()
                    .find(|p| s < p.start_m + p.len_m)
                    .unwrap_or(&pieces[pieces.len() - 1]);
                let (p, dir) = piece.at((s - piece.start_m).clamp(0.0, piece.len_m));
                (p, [dir[0] * v, dir[1] * v], heading_of(dir[0], dir[1]))
            }
        }
    }
}

impl World {
    /// Builds the trajectories of a validated scenario.
    pub fn new(s: &Scenario) -> Self {
        let bodies = s
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| Body {
                id: s.object_id(i),
                class: o.class,
                extent_m: o.extent_m.unwrap_or_else(|| o.class.default_extent_m()),
                rcs_m2: o.rcs_m2.unwrap_or_else(|| o.class.default_rcs_m2()),
                appear_s: o.appear_s.unwrap_or(f64::NEG_INFINITY),
                disappear_s: o.disappear_s.unwrap_or(f64::INFINITY),
                heading_override: o.heading_deg.map(f64::to_radians),
                motion: Motion::from_spec(o),
            })
            .collect();
        Self { bodies }
    }

    /// Number of objects in the scenario.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// True when the scenario has no objects.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// The objects that exist at `t_s`, appended to `out` after clearing it.
    pub fn states_at(&self, t_s: f64, out: &mut Vec<ObjectState>) {
        out.clear();
        for (index, b) in self.bodies.iter().enumerate() {
            if t_s < b.appear_s || t_s >= b.disappear_s {
                continue;
            }
            let (p, v, h) = b.kinematics(t_s);
            let moving = v[0].hypot(v[1]) > 1e-6;
            let heading_rad = match (moving, b.heading_override, h) {
                (true, _, _) => v[0].atan2(v[1]),
                (false, Some(o), _) => o,
                (false, None, Some(h)) => h,
                (false, None, None) => 0.0,
            };
            out.push(ObjectState {
                index,
                id: b.id,
                class: b.class,
                x_m: p[0],
                y_m: p[1],
                vx_mps: v[0],
                vy_mps: v[1],
                heading_rad,
                extent_m: b.extent_m,
                rcs_m2: b.rcs_m2,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(objects: &str) -> World {
        let s = Scenario::parse(&format!("duration_s = 20.0\n{objects}"), "t").unwrap();
        World::new(&s)
    }

    #[test]
    fn waypoints_interpolate_and_hold() {
        let w = world("[[objects]]\nclass = \"car\"\nwaypoints = [[2.0, 0.0, 10.0], [4.0, 4.0, 10.0]]\n");
        let mut st = Vec::new();
        w.states_at(0.0, &mut st);
        assert_eq!((st[0].x_m, st[0].vx_mps), (0.0, 0.0));
        assert!((st[0].heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        w.states_at(3.0, &mut st);
        assert!((st[0].x_m - 2.0).abs() < 1e-12 && (st[0].vx_mps - 2.0).abs() < 1e-12);
        w.states_at(9.0, &mut st);
        assert_eq!((st[0].x_m, st[0].vx_mps), (4.0, 0.0));
    }

    #[test]
    fn closed_path_repeats_at_constant_speed() {
        // Square of side 2 m at 1 m/s: period 8 s.
        let w = world(
            "[[objects]]\nclass = \"person\"\npath_m = [[0.0, 5.0], [2.0, 5.0], [2.0, 7.0], [0.0, 7.0]]\nclosed = true\nspeed_mps = 1.0\n",
        );
        let mut a = Vec::new();
        let mut b = Vec::new();
        w.states_at(1.0, &mut a);
        w.states_at(9.0, &mut b);
        assert!((a[0].x_m - b[0].x_m).abs() < 1e-9 && (a[0].y_m - b[0].y_m).abs() < 1e-9);
        assert!((a[0].x_m - 1.0).abs() < 1e-9 && (a[0].vx_mps - 1.0).abs() < 1e-9);
        w.states_at(3.0, &mut a);
        assert!((a[0].x_m - 2.0).abs() < 1e-9 && (a[0].y_m - 6.0).abs() < 1e-9);
        assert!((a[0].vy_mps - 1.0).abs() < 1e-9);
    }

    /// A car on a 10 m square at 2 m/s: corners become arcs of the class's 4 m radius, so the
    /// loop is 4·(10 − 2·4) + 4·(π/2·4) m long, and position and heading change smoothly.
    #[test]
    fn a_car_rounds_its_corners() {
        let w = world(
            "[[objects]]\nclass = \"car\"\npath_m = [[0.0, 5.0], [10.0, 5.0], [10.0, 15.0], [0.0, 15.0]]\nclosed = true\nspeed_mps = 2.0\n",
        );
        let total = 4.0 * 2.0 + 4.0 * std::f64::consts::FRAC_PI_2 * 4.0;
        let period = total / 2.0;
        let (mut a, mut b) = (Vec::new(), Vec::new());
        w.states_at(0.0, &mut a);
        // Starts where the first corner's arc ends, 4 m along the first side.
        assert!((a[0].x_m - 4.0).abs() < 1e-9 && (a[0].y_m - 5.0).abs() < 1e-9, "{:?}", a[0]);
        w.states_at(period, &mut b);
        assert!((a[0].x_m - b[0].x_m).abs() < 1e-9 && (a[0].y_m - b[0].y_m).abs() < 1e-9);
        let dt = 1e-3;
        let mut prev = a[0];
        let mut max_turn: f64 = 0.0;
        let mut t = dt;
        while t < period {
            w.states_at(t, &mut a);
            let s = a[0];
            assert!((s.speed_mps() - 2.0).abs() < 1e-9, "speed at {t}: {s:?}");
            let step = (s.x_m - prev.x_m).hypot(s.y_m - prev.y_m);
            assert!(step <= 2.0 * dt * (1.0 + 1e-6), "jump at {t}: {step}");
            let turn = (s.heading_rad - prev.heading_rad + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            max_turn = max_turn.max(turn.abs());
            assert!(s.x_m > -1e-9 && s.x_m < 10.0 + 1e-9 && s.y_m > 5.0 - 1e-9 && s.y_m < 15.0 + 1e-9);
            prev = s;
            t += dt;
        }
        // Yaw rate v/r = 0.5 rad/s, never the instantaneous 90° of a sharp corner.
        assert!(max_turn <= 0.5 * dt * 1.01 && max_turn > 0.4 * dt, "{max_turn}");
    }

    /// The arc is clamped to half of the shorter adjacent side (a 12 × 4 m loop gets 2 m
    /// half-circle ends), a reversal stays sharp, and `turn_radius_m = 0` keeps sharp corners.
    #[test]
    fn corner_arcs_are_clamped_and_optional() {
        let loop_of = |extra: &str| {
            let w = world(&format!(
                "[[objects]]\nclass = \"car\"\npath_m = [[-6.0, 16.0], [6.0, 16.0], [6.0, 20.0], [-6.0, 20.0]]\nclosed = true\nspeed_mps = 1.0\n{extra}"
            ));
            let mut st = Vec::new();
            w.states_at(0.0, &mut st);
            let start = st[0];
            (w, start)
        };
        let (w, start) = loop_of("");
        assert!((start.x_m + 4.0).abs() < 1e-9, "{start:?}");
        let total = 2.0 * 8.0 + 4.0 * std::f64::consts::FRAC_PI_2 * 2.0;
        let mut st = Vec::new();
        w.states_at(8.0 + std::f64::consts::FRAC_PI_2 * 2.0, &mut st);
        assert!((st[0].x_m - 6.0).abs() < 1e-9 && (st[0].y_m - 18.0).abs() < 1e-9, "{:?}", st[0]);
        w.states_at(total, &mut st);
        assert!((st[0].x_m - start.x_m).abs() < 1e-9 && (st[0].y_m - start.y_m).abs() < 1e-9);
        let (w, start) = loop_of("turn_radius_m = 0.0\n");
        assert_eq!((start.x_m, start.y_m), (-6.0, 16.0));
        w.states_at(12.5, &mut st);
        assert!((st[0].x_m - 6.0).abs() < 1e-9 && (st[0].y_m - 16.5).abs() < 1e-9);
        // A repeated point (and a closed path that repeats its first point) changes nothing.
        let square = |pts: &str| {
            let w = world(&format!(
                "[[objects]]\nclass = \"car\"\npath_m = {pts}\nclosed = true\nspeed_mps = 1.0\n"
            ));
            let mut st = Vec::new();
            w.states_at(7.3, &mut st);
            (st[0].x_m, st[0].y_m, st[0].heading_rad)
        };
        let plain = square("[[0.0, 5.0], [10.0, 5.0], [10.0, 15.0], [0.0, 15.0]]");
        let repeated =
            square("[[0.0, 5.0], [10.0, 5.0], [10.0, 5.0], [10.0, 15.0], [0.0, 15.0], [0.0, 5.0]]");
        assert!(
            (plain.0 - repeated.0).abs() < 1e-9
                && (plain.1 - repeated.1).abs() < 1e-9
                && (plain.2 - repeated.2).abs() < 1e-9,
            "{plain:?} vs {repeated:?}"
        );
        // Back and forth: 180° turns cannot be rounded.
        let w = world(
            "[[objects]]\nclass = \"car\"\npath_m = [[0.0, 5.0], [4.0, 5.0]]\nclosed = true\nspeed_mps = 1.0\n",
        );
        w.states_at(5.0, &mut st);
        assert!((st[0].x_m - 3.0).abs() < 1e-9 && (st[0].vx_mps + 1.0).abs() < 1e-9);
    }

    #[test]
    fn speed_profile_integrates() {
        // v ramps 0 → 2 m/s over 2 s (2 m travelled), then constant 2 m/s; open path ends at 10 m.
        let w = world(
            "[[objects]]\nclass = \"car\"\npath_m = [[0.0, 5.0], [10.0, 5.0]]\nspeed_profile = [[0.0, 0.0], [2.0, 2.0]]\n",
        );
        let mut st = Vec::new();
        w.states_at(2.0, &mut st);
        assert!((st[0].x_m - 2.0).abs() < 1e-9, "{:?}", st[0]);
        w.states_at(4.0, &mut st);
        assert!((st[0].x_m - 6.0).abs() < 1e-9 && (st[0].vx_mps - 2.0).abs() < 1e-9);
        w.states_at(100.0, &mut st);
        assert!((st[0].x_m - 10.0).abs() < 1e-9 && st[0].vx_mps == 0.0);
    }

    #[test]
    fn appear_and_disappear() {
        let w = world(
            "[[objects]]\nclass = \"person\"\nwaypoints = [[0.0, 0.0, 5.0]]\nappear_s = 1.0\ndisappear_s = 2.0\n",
        );
        let mut st = Vec::new();
        w.states_at(0.5, &mut st);
        assert!(st.is_empty());
        w.states_at(1.5, &mut st);
        assert_eq!(st.len(), 1);
        w.states_at(2.0, &mut st);
        assert!(st.is_empty());
    }
}
