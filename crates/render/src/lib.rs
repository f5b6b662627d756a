//! Simulator camera images: the scenario's world seen by its pinhole camera, rendered into a
//! caller's RGB8 buffer, with the ground-truth boxes of exactly what was drawn.
//!
//! The image of camera frame `k` shows the scenario at the time the detection model uses for
//! the same frame (`offset + k · period`, looped over the scenario's duration) through
//! [`PinholeCamera::from_scenario`] (decalibration events applied):
//!
//! - the ground plane `z = 0` by ray casting per pixel: the preset's layout ([`ground`]: streets
//!   with lane markings, kerbs, sidewalks and zebra crossings; parking lot; grass) with a
//!   per-cell texture, fading into the horizon with distance; a sky gradient above it;
//! - every object as its 3-D box (`extent_m`, `heading_rad`: the geometry of
//!   [`PinholeCamera::object_box`]) with the faces the camera sees filled, lit by a sun, with
//!   class-specific details painted on the faces (windows, wheels, lights; legs, shirt, head)
//!   in colours that vary per object id; drawn far to near so nearer objects occlude;
//! - a global light level that drifts over time (clouds), [`Weather`] (rain: grey sky, wet
//!   road, streaks, lower contrast; night: dark sky, a light falling off with distance, lit
//!   vehicle lights) and per-pixel sensor noise.
//!
//! Ground truth ([`Renderer::labels`]) is the bounding box of the projection of the faces that
//! were drawn (equal to `object_box` when the object is in front of the camera; cut at the near
//! plane otherwise), clipped to the image, and the visible fraction: pixels of the object left
//! after nearer objects were drawn over it, over the area of its whole projection. Images are
//! deterministic per (scenario, seed, weather, frame index); nothing is allocated per frame.
//!
//! ```
//! use rcmot_render::{Renderer, RenderOptions};
//! let s = rcmot_sim::Scenario::load("controlled-1").unwrap();
//! let mut r = Renderer::new(&s, 1, RenderOptions::default());
//! let (w, h) = r.image_size();
//! let mut rgb = vec![0u8; (w * h * 3) as usize];
//! r.render(30, &mut rgb, 3 * w as usize).unwrap();
//! assert!(r.labels().iter().all(|l| l.box_px[2] > l.box_px[0] && l.visible > 0.0));
//! ```

pub mod export;
pub mod ground;
pub mod live;
mod raster;

use rcmot_sim::PinholeCamera;
use rcmot_sim::rng::mix;
use rcmot_sim::scenario::{Scenario, Sensor, SimClass};
use rcmot_sim::world::{ObjectState, World};
use shm_types::ObjectClass;

use ground::Layout;
use raster::{Poly, Target};

/// Random stream of the renderer in [`rcmot_sim::rng::mix`] (the simulator's own streams are
/// 1–3).
pub const RENDER_STREAM: u64 = 16;

/// Weather and light of the rendered images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Weather {
    /// Daylight, dry.
    Clear,
    /// Light rain: grey sky, darker wet ground, streaks, lower contrast, more noise.
    Rain,
    /// Night: dark sky, light falling off with distance, vehicle lights on, strong noise.
    Night,
}

impl Weather {
    /// Every variant.
    pub const ALL: [Weather; 3] = [Weather::Clear, Weather::Rain, Weather::Night];

    /// Lowercase name (`clear`, `rain`, `night`).
    pub fn name(self) -> &'static str {
        match self {
            Weather::Clear => "clear",
            Weather::Rain => "rain",
            Weather::Night => "night",
        }
    }

    /// The variant named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|w| w.name() == name)
    }

    /// The weather a scenario is rendered in by default: `rain` for `urban-intersection`
    /// (its description says light rain; its detector model has the weather misses), `clear`
    /// otherwise.
    pub fn for_scenario(name: &str) -> Self {
        if name == "urban-intersection" {
            Weather::Rain
        } else {
            Weather::Clear
        }
    }
}

/// Options of a [`Renderer`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderOptions {
    /// Weather; `None` = [`Weather::for_scenario`].
    pub weather: Option<Weather>,
    /// Leave out the sensor noise (tests that compare pixels with a model).
    pub noiseless: bool,
}

/// Ground truth of one object drawn in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectLabel {
    /// Ground-truth id (as in `gt.csv`).
    pub id: u32,
    /// Class.
    pub class: ObjectClass,
    /// `[u0, v0, u1, v1]` (px) of what was drawn, clipped to the image.
    pub box_px: [f32; 4],
    /// Fraction of the object's projection visible in the frame: in the image and not covered
    /// by nearer objects, in (0, 1].
    pub visible: f32,
}

/// Why a frame cannot be rendered into the given buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    /// The stride is less than a row of RGB8 pixels.
    #[error("stride {stride} is less than a row of {width} RGB8 pixels ({min} bytes)")]
    StrideTooSmall {
        /// Given stride.
        stride: usize,
        /// Image width.
        width: u32,
        /// Least stride.
        min: usize,
    },
    /// The buffer does not hold the image at that stride.
    #[error("buffer of {found} bytes is too small for the image ({needed} bytes at this stride)")]
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        found: usize,
    },
}

/// Statistics of one rendered frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Objects that exist at the frame's time.
    pub objects: usize,
    /// Objects with at least one pixel in the image.
    pub visible: usize,
}

/// Per-object bookkeeping while drawing one frame.
#[derive(Debug, Clone, Copy, Default)]
struct Drawn {
    state: usize,
    depth: f64,
    /// Bounding box of the projected drawn faces (unclipped).
    bbox: [f64; 4],
    /// Area of the whole projection (px², unclipped).
    area: f64,
    /// Pixels of this object in the image now.
    pixels: i64,
}

/// Light of one frame.
#[derive(Debug, Clone, Copy)]
struct Light {
    /// Overall gain (clouds, weather).
    gain: f32,
    /// Ambient fraction on faces.
    ambient: f32,
    /// Direction to the sun (world, unit).
    sun: [f64; 3],
    /// Night: light falls off with distance `d` as `1 / (1 + (d / falloff)²)`.
    falloff_m: f32,
    /// Sky colour at the horizon and the zenith.
    horizon: [f32; 3],
    zenith: [f32; 3],
    /// Fog distance (m).
    fog_m: f32,
    /// Blend towards mid grey (rain haze).
    haze: f32,
}

/// Renders camera frames of one scenario and seed (see the [crate docs](crate)).
#[derive(Debug)]
pub struct Renderer {
    scenario: Scenario,
    world: World,
    seed: u64,
    weather: Weather,
    noiseless: bool,
    layout: Layout,
    period_ns: u64,
    offset_ns: i64,
    size: (u32, u32),
    states: Vec<ObjectState>,
    drawn: Vec<Drawn>,
    labels: Vec<ObjectLabel>,
    /// Per pixel: 1 + index into `drawn` of the object drawn there, 0 = background.
    ids: Vec<u16>,
    noise_lut: [i16; 256],
    background: BackgroundCache,
}

/// Sky and ground of one camera pose without the frame's light gain: per colour channel
/// `colour = scaled·gain + added` (ground: albedo × wetness × night falloff × (1 − fog), and
/// the fog's horizon colour; sky: its colour, nothing added). The pose changes only at a
/// scenario's decalibration events, so the per-pixel ray casting, texture and layout lookups run
/// once per pose and a frame's background is one multiply–add per byte.
#[derive(Debug)]
struct BackgroundCache {
    /// The camera pose the arrays hold (`None`: not filled yet).
    pose: Option<PinholeCamera>,
    scaled: Vec<f32>,
    added: Vec<f32>,
}

/// A small fast generator for per-pixel noise and streaks (SplitMix64).
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    #[inline]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    #[inline]
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Hash of an integer cell to [-1, 1] (ground texture).
#[inline]
fn cell_noise(ix: i32, iy: i32, salt: u32) -> f32 {
    let mut h = (ix as u32).wrapping_mul(0x8DA6_B343)
        ^ (iy as u32).wrapping_mul(0xD816_3841)
        ^ salt.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5BD1_E995);
    h ^= h >> 15;
    (h & 0xFFFF) as f32 / 32767.5 - 1.0
}

/// Colours of an object (linear 0–255), from its class and id.
#[derive(Debug, Clone, Copy)]
struct Paint {
    body: [f32; 3],
    detail: [f32; 3],
    extra: [f32; 3],
}

fn paint(class: SimClass, id: u32, seed: u64) -> Paint {
    let h = mix(seed, RENDER_STREAM + 1, u64::from(id));
    let pick = |n: u64, shift: u32| ((h >> shift) % n) as usize;
    let vary = |c: [f32; 3], shift: u32| {
        let f = 0.85 + 0.3 * ((h >> shift) & 0xFF) as f32 / 255.0;
        c.map(|x| (x * f).min(255.0))
    };
    const CARS: [[f32; 3]; 8] = [
        [200.0, 30.0, 30.0],
        [30.0, 60.0, 170.0],
        [220.0, 220.0, 220.0],
        [25.0, 25.0, 28.0],
        [140.0, 140.0, 150.0],
        [30.0, 110.0, 60.0],
        [210.0, 160.0, 30.0],
        [90.0, 40.0, 110.0],
    ];
    const SHIRTS: [[f32; 3]; 8] = [
        [200.0, 40.0, 40.0],
        [40.0, 80.0, 190.0],
        [230.0, 230.0, 220.0],
        [40.0, 40.0, 40.0],
        [230.0, 190.0, 40.0],
        [60.0, 150.0, 70.0],
        [230.0, 120.0, 30.0],
        [150.0, 60.0, 160.0],
    ];
    const TROUSERS: [[f32; 3]; 4] = [
        [30.0, 40.0, 80.0],
        [40.0, 40.0, 40.0],
        [110.0, 95.0, 70.0],
        [70.0, 70.0, 75.0],
    ];
    const SKIN: [[f32; 3]; 4] = [
        [230.0, 190.0, 160.0],
        [190.0, 140.0, 100.0],
        [140.0, 95.0, 65.0],
        [90.0, 60.0, 40.0],
    ];
    match class {
        SimClass::Person => Paint {
            body: vary(SHIRTS[pick(8, 0)], 8),
            detail: TROUSERS[pick(4, 16)],
            extra: SKIN[pick(4, 24)],
        },
        SimClass::Bicycle | SimClass::Motorcycle => Paint {
            body: vary(SHIRTS[pick(8, 0)], 8),
            detail: [35.0, 35.0, 38.0],
            extra: SKIN[pick(4, 24)],
        },
        SimClass::Car => Paint {
            body: vary(CARS[pick(8, 0)], 8),
            detail: [45.0, 60.0, 75.0],
            extra: [20.0, 20.0, 20.0],
        },
        SimClass::Truck => Paint {
            body: vary(
                [
                    [230.0, 230.0, 225.0],
                    [200.0, 60.0, 30.0],
                    [40.0, 70.0, 150.0],
                ][pick(3, 0)],
                8,
            ),
            detail: [45.0, 60.0, 75.0],
            extra: [20.0, 20.0, 20.0],
        },
        SimClass::Bus => Paint {
            body: vary(
                [
                    [230.0, 180.0, 30.0],
                    [200.0, 40.0, 40.0],
                    [230.0, 230.0, 230.0],
                ][pick(3, 0)],
                8,
            ),
            detail: [40.0, 55.0, 70.0],
            extra: [20.0, 20.0, 20.0],
        },
    }
}

/// Face of an object box: 0 front (+heading), 1 back, 2 right, 3 left, 4 top.
type FaceIndex = usize;

/// A rectangle painted on a face, in face coordinates: `s` along the face's width (0–1),
/// `t` up (0 = ground, 1 = top).
#[derive(Debug, Clone, Copy)]
struct Decal {
    faces: &'static [FaceIndex],
    s: [f64; 2],
    t: [f64; 2],
    colour: DecalColour,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DecalColour {
    Detail,
    Extra,
    Headlight,
    Taillight,
}

const SIDES: &[FaceIndex] = &[0, 1, 2, 3];
const LONG: &[FaceIndex] = &[2, 3];
const ENDS: &[FaceIndex] = &[0, 1];

const fn decal(
    faces: &'static [FaceIndex],
    s: [f64; 2],
    t: [f64; 2],
    colour: DecalColour,
) -> Decal {
    Decal {
        faces,
        s,
        t,
        colour,
    }
}

fn decals(class: SimClass) -> &'static [Decal] {
    use DecalColour::*;
    const PERSON: &[Decal] = &[
        decal(SIDES, [0.0, 1.0], [0.0, 0.47], Detail),
        decal(SIDES, [0.2, 0.8], [0.84, 1.0], Extra),
    ];
    const CYCLE: &[Decal] = &[
        decal(LONG, [0.03, 0.37], [0.0, 0.38], Detail),
        decal(LONG, [0.63, 0.97], [0.0, 0.38], Detail),
        decal(SIDES, [0.35, 0.65], [0.86, 1.0], Extra),
        decal(&[0], [0.4, 0.6], [0.45, 0.52], Headlight),
    ];
    const CAR: &[Decal] = &[
        decal(LONG, [0.25, 0.78], [0.62, 0.93], Detail),
        decal(ENDS, [0.1, 0.9], [0.6, 0.93], Detail),
        decal(LONG, [0.12, 0.28], [0.0, 0.3], Extra),
        decal(LONG, [0.72, 0.88], [0.0, 0.3], Extra),
        decal(&[0], [0.05, 0.2], [0.35, 0.48], Headlight),
        decal(&[0], [0.8, 0.95], [0.35, 0.48], Headlight),
        decal(&[1], [0.05, 0.2], [0.38, 0.5], Taillight),
        decal(&[1], [0.8, 0.95], [0.38, 0.5], Taillight),
    ];
    const TRUCK: &[Decal] = &[
        decal(LONG, [0.02, 0.2], [0.55, 0.8], Detail),
        decal(&[0], [0.1, 0.9], [0.5, 0.8], Detail),
        decal(LONG, [0.05, 0.15], [0.0, 0.18], Extra),
        decal(LONG, [0.7, 0.8], [0.0, 0.18], Extra),
        decal(LONG, [0.85, 0.95], [0.0, 0.18], Extra),
        decal(&[0], [0.05, 0.18], [0.2, 0.3], Headlight),
        decal(&[0], [0.82, 0.95], [0.2, 0.3], Headlight),
        decal(&[1], [0.05, 0.15], [0.2, 0.3], Taillight),
        decal(&[1], [0.85, 0.95], [0.2, 0.3], Taillight),
    ];
    const BUS: &[Decal] = &[
        decal(SIDES, [0.03, 0.97], [0.5, 0.85], Detail),
        decal(LONG, [0.08, 0.16], [0.0, 0.15], Extra),
        decal(LONG, [0.75, 0.83], [0.0, 0.15], Extra),
        decal(&[0], [0.05, 0.18], [0.15, 0.25], Headlight),
        decal(&[0], [0.82, 0.95], [0.15, 0.25], Headlight),
        decal(&[1], [0.05, 0.15], [0.15, 0.25], Taillight),
        decal(&[1], [0.85, 0.95], [0.15, 0.25], Taillight),
    ];
    match class {
        SimClass::Person => PERSON,
        SimClass::Bicycle | SimClass::Motorcycle => CYCLE,
        SimClass::Car => CAR,
        SimClass::Truck => TRUCK,
        SimClass::Bus => BUS,
    }
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The corners of face `f` of an object box (counter-clockwise seen from outside, starting
/// bottom-left so that `s` runs along corners 0→1 and `t` along 0→3), and its outward normal.
fn face(st: &ObjectState, f: FaceIndex) -> ([[f64; 3]; 4], [f64; 3]) {
    let [l, w, h] = st.extent_m;
    let (s, c) = st.heading_rad.sin_cos();
    let fwd = [s, c, 0.0];
    let right = [c, -s, 0.0];
    let at = |fl: f64, rl: f64, z: f64| {
        [
            st.x_m + fl * l * fwd[0] + rl * w * right[0],
            st.y_m + fl * l * fwd[1] + rl * w * right[1],
            z,
        ]
    };
    let neg = |v: [f64; 3]| [-v[0], -v[1], -v[2]];
    match f {
        // Seen from the front, the object's right is on the viewer's left.
        0 => (
            [
                at(0.5, 0.5, 0.0),
                at(0.5, -0.5, 0.0),
                at(0.5, -0.5, h),
                at(0.5, 0.5, h),
            ],
            fwd,
        ),
        1 => (
            [
                at(-0.5, -0.5, 0.0),
                at(-0.5, 0.5, 0.0),
                at(-0.5, 0.5, h),
                at(-0.5, -0.5, h),
            ],
            neg(fwd),
        ),
        2 => (
            [
                at(-0.5, 0.5, 0.0),
                at(0.5, 0.5, 0.0),
                at(0.5, 0.5, h),
                at(-0.5, 0.5, h),
            ],
            right,
        ),
        3 => (
            [
                at(0.5, -0.5, 0.0),
                at(-0.5, -0.5, 0.0),
                at(-0.5, -0.5, h),
                at(0.5, -0.5, h),
            ],
            neg(right),
        ),
        _ => (
            [
                at(-0.5, -0.5, h),
                at(-0.5, 0.5, h),
                at(0.5, 0.5, h),
                at(0.5, -0.5, h),
            ],
            [0.0, 0.0, 1.0],
        ),
    }
}

/// Bilinear point of a face at `(s, t)`.
fn face_point(q: &[[f64; 3]; 4], s: f64, t: f64) -> [f64; 3] {
    let mut p = [0.0; 3];
    for (k, v) in p.iter_mut().enumerate() {
        let bottom = q[0][k] + s * (q[1][k] - q[0][k]);
        let top = q[3][k] + s * (q[2][k] - q[3][k]);
        *v = bottom + t * (top - bottom);
    }
    p
}

impl Renderer {
    /// A renderer of `scenario`'s camera with `seed` (the seed the recording or pipeline uses).
    pub fn new(scenario: &Scenario, seed: u64, opts: RenderOptions) -> Self {
        let cam = &scenario.camera;
        let size = (cam.width_px.max(1), cam.height_px.max(1));
        let weather = opts
            .weather
            .unwrap_or_else(|| Weather::for_scenario(&scenario.name));
        let world = World::new(scenario);
        let n = world.len();
        let sigma = match weather {
            Weather::Clear => 2.0,
            Weather::Rain => 3.5,
            Weather::Night => 6.0,
        };
        let mut noise_lut = [0i16; 256];
        for (i, v) in noise_lut.iter_mut().enumerate() {
            // Logistic quantile scaled to standard deviation `sigma` (close to Gaussian).
            let p = (i as f64 + 0.5) / 256.0;
            *v = ((p / (1.0 - p)).ln() * 3f64.sqrt() / std::f64::consts::PI * sigma).round() as i16;
        }
        Self {
            layout: Layout::for_scenario(&scenario.name),
            period_ns: (1e9 / scenario.camera.rate_hz.max(1e-3)).round() as u64,
            offset_ns: (scenario.camera.time_offset_ms * 1e6).round() as i64,
            scenario: scenario.clone(),
            world,
            seed,
            weather,
            noiseless: opts.noiseless,
            size,
            states: Vec::with_capacity(n),
            drawn: Vec::with_capacity(n),
            labels: Vec::with_capacity(n),
            ids: vec![0; size.0 as usize * size.1 as usize],
            noise_lut,
            background: BackgroundCache {
                pose: None,
                scaled: vec![0.0; 3 * size.0 as usize * size.1 as usize],
                added: vec![0.0; 3 * size.0 as usize * size.1 as usize],
            },
        }
    }

    /// Image size `(width, height)` (px).
    pub fn image_size(&self) -> (u32, u32) {
        self.size
    }

    /// The weather the images are rendered in.
    pub fn weather(&self) -> Weather {
        self.weather
    }

    /// Camera frame period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Time of camera frame 0 relative to radar frame 0 (ns).
    pub fn offset_ns(&self) -> i64 {
        self.offset_ns
    }

    /// Frames in one pass of the scenario (frames past it loop the scenario).
    pub fn num_frames(&self) -> u64 {
        let d = self.scenario.duration_s - self.offset_ns as f64 * 1e-9;
        if d <= 0.0 || self.period_ns == 0 {
            return 0;
        }
        ((d * 1e9) / self.period_ns as f64 + 1e-6).floor() as u64
    }

    /// Scenario time (s) of camera frame `index` (looped).
    pub fn time_s(&self, index: u64) -> f64 {
        let raw = self.offset_ns as f64 + index as f64 * self.period_ns as f64;
        (raw * 1e-9).rem_euclid(self.scenario.duration_s.max(1e-9))
    }

    /// True when the scenario's camera is silent at frame `index` (a live source publishes
    /// nothing; the detection model has no rows).
    pub fn in_outage(&self, index: u64) -> bool {
        self.scenario.in_outage(Sensor::Camera, self.time_s(index))
    }

    /// The ground truth of the last rendered frame: one label per object with a visible pixel,
    /// by id.
    pub fn labels(&self) -> &[ObjectLabel] {
        &self.labels
    }

    /// Renders camera frame `index` into `out` (RGB8, rows `stride` bytes apart; bytes between
    /// rows are left alone) and updates [`Renderer::labels`].
    pub fn render(
        &mut self,
        index: u64,
        out: &mut [u8],
        stride: usize,
    ) -> Result<FrameStats, RenderError> {
        let (w, h) = self.size;
        let min = 3 * w as usize;
        if stride < min {
            return Err(RenderError::StrideTooSmall {
                stride,
                width: w,
                min,
            });
        }
        let needed = stride * (h as usize - 1) + min;
        if out.len() < needed {
            return Err(RenderError::BufferTooSmall {
                needed,
                found: out.len(),
            });
        }
        let t = self.time_s(index);
        let cam = PinholeCamera::from_scenario(&self.scenario, t);
        let light = self.light(t);
        let mut rng = Rng(mix(self.seed, RENDER_STREAM, index));
        self.world.states_at(t, &mut self.states);
        if self.background.pose != Some(cam) {
            self.fill_background(&cam, &light);
            self.background.pose = Some(cam);
        }
        self.background(&light, out, stride);
        self.ids.fill(0);
        self.objects(&cam, &light, out, stride);
        if self.weather == Weather::Rain {
            self.streaks(&mut rng, out, stride);
        }
        if !self.noiseless {
            self.noise(&mut rng, out, stride);
        }
        self.make_labels();
        Ok(FrameStats {
            objects: self.states.len(),
            visible: self.labels.len(),
        })
    }

    fn light(&self, t: f64) -> Light {
        use std::f64::consts::TAU;
        let phase = (mix(self.seed, RENDER_STREAM + 2, 0) % 1000) as f64 / 1000.0 * TAU;
        let clouds = 1.0
            + 0.12 * (TAU * t / 17.0 + phase).sin()
            + 0.05 * (TAU * t / 4.3 + 2.0 * phase).sin();
        let az = phase;
        let sun = {
            let (s, c) = az.sin_cos();
            let el = 40f64.to_radians();
            [s * el.cos(), c * el.cos(), el.sin()]
        };
        match self.weather {
            Weather::Clear => Light {
                gain: clouds as f32,
                ambient: 0.45,
                sun,
                falloff_m: 0.0,
                horizon: [190.0, 210.0, 230.0],
                zenith: [70.0, 120.0, 200.0],
                fog_m: 180.0,
                haze: 0.0,
            },
            Weather::Rain => Light {
                gain: (0.75 * clouds) as f32,
                ambient: 0.75,
                sun,
                falloff_m: 0.0,
                horizon: [165.0, 168.0, 172.0],
                zenith: [120.0, 124.0, 130.0],
                fog_m: 70.0,
                haze: 0.25,
            },
            Weather::Night => Light {
                gain: (1.0 + 0.3 * (clouds - 1.0)) as f32,
                ambient: 0.6,
                sun: [0.0, 0.0, 1.0],
                falloff_m: 14.0,
                horizon: [28.0, 30.0, 42.0],
                zenith: [5.0, 6.0, 14.0],
                fog_m: 300.0,
                haze: 0.0,
            },
        }
    }

    /// A frame's sky and ground from the cache: `(scaled·gain + added)·(1 − haze) + grey`.
    fn background(&self, light: &Light, out: &mut [u8], stride: usize) {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let (gain, keep, grey) = (light.gain, 1.0 - light.haze, 128.0 * light.haze);
        let cache = &self.background;
        for v in 0..h {
            let row = &mut out[v * stride..v * stride + 3 * w];
            let at = v * 3 * w..(v + 1) * 3 * w;
            for ((px, s), a) in row
                .iter_mut()
                .zip(&cache.scaled[at.clone()])
                .zip(&cache.added[at])
            {
                *px = ((s * gain + a) * keep + grey).clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Sky and ground of the camera pose `cam`, per pixel, into the cache.
    fn fill_background(&mut self, cam: &PinholeCamera, light: &Light) {
        let (w, h) = self.size;
        let [fx, fy, cx, cy] = cam.intrinsics;
        let [right, down, fwd] = cam.rotation;
        let c = cam.centre_m;
        let cz = c[2] as f32;
        let wet = if self.weather == Weather::Rain {
            0.7
        } else {
            1.0
        };
        let cache = &mut self.background;
        for v in 0..h as usize {
            let b = (v as f64 + 0.5 - cy) / fy;
            // Ray of pixel (u, v): d0 + u·du (world).
            let a0 = (0.5 - cx) / fx;
            let d0 = [
                (fwd[0] + b * down[0] + a0 * right[0]) as f32,
                (fwd[1] + b * down[1] + a0 * right[1]) as f32,
                (fwd[2] + b * down[2] + a0 * right[2]) as f32,
            ];
            let du = [
                (right[0] / fx) as f32,
                (right[1] / fx) as f32,
                (right[2] / fx) as f32,
            ];
            let at = v * 3 * w as usize..(v + 1) * 3 * w as usize;
            let rows = cache.scaled[at.clone()]
                .chunks_exact_mut(3)
                .zip(cache.added[at].chunks_exact_mut(3));
            for (u, (scaled, added)) in rows.enumerate() {
                let uf = u as f32;
                let d = [d0[0] + uf * du[0], d0[1] + uf * du[1], d0[2] + uf * du[2]];
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let (sc, ad) = if d[2] < -1e-4 * norm {
                    let t = -cz / d[2];
                    let gx = c[0] as f32 + t * d[0];
                    let gy = c[1] as f32 + t * d[1];
                    let dist = t * norm;
                    let amp = 1.0 / (1.0 + dist * 0.05);
                    let tex = amp
                        * (0.6
                            * cell_noise(
                                ground::fast_floor(gx * 4.0) as i32,
                                ground::fast_floor(gy * 4.0) as i32,
                                1,
                            )
                            + 0.4
                                * cell_noise(
                                    ground::fast_floor(gx * 0.5) as i32,
                                    ground::fast_floor(gy * 0.5) as i32,
                                    2,
                                ));
                    let alb = self.layout.albedo(gx, gy, tex);
                    let mut lit = wet;
                    if light.falloff_m > 0.0 {
                        let r = dist / light.falloff_m;
                        lit *= 0.08 + 1.0 / (1.0 + r * r);
                    }
                    // d / (d + fog): like 1 − exp(−d / fog) near and far, without a libm call per pixel.
                    let fog = dist / (dist + light.fog_m);
                    (
                        [0, 1, 2].map(|k| alb[k] * lit * (1.0 - fog)),
                        [0, 1, 2].map(|k| light.horizon[k] * fog),
                    )
                } else {
                    let e = (d[2] / norm).clamp(0.0, 1.0);
                    let s = (e * 3.0).min(1.0);
                    (
                        [0, 1, 2]
                            .map(|k| light.horizon[k] + s * (light.zenith[k] - light.horizon[k])),
                        [0.0; 3],
                    )
                };
                scaled.copy_from_slice(&sc);
                added.copy_from_slice(&ad);
            }
        }
    }

    /// Objects far to near: visible faces, then their decals.
    fn objects(&mut self, cam: &PinholeCamera, light: &Light, out: &mut [u8], stride: usize) {
        self.drawn.clear();
        for (i, st) in self.states.iter().enumerate() {
            let depth = cam.camera_from_world([st.x_m, st.y_m, 0.5 * st.extent_m[2]])[2];
            // Entirely behind the camera: nothing to draw.
            if depth < -0.5 * (st.extent_m[0] + st.extent_m[1]) {
                continue;
            }
            self.drawn.push(Drawn {
                state: i,
                depth,
                bbox: [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
                area: 0.0,
                pixels: 0,
            });
        }
        self.drawn
            .sort_unstable_by(|a, b| b.depth.total_cmp(&a.depth).then(a.state.cmp(&b.state)));
        let (w, h) = self.size;
        let mut target = Target {
            rgb: out,
            stride,
            width: w as usize,
            height: h as usize,
            ids: &mut self.ids,
        };
        for k in 0..self.drawn.len() {
            let d = self.drawn[k];
            let Some(st) = self.states.get(d.state) else {
                continue;
            };
            let p = paint(st.class, st.id, self.seed);
            let mut lit = light.gain;
            if light.falloff_m > 0.0 {
                let r = d.depth.max(0.0) as f32 / light.falloff_m;
                lit *= 0.08 + 1.0 / (1.0 + r * r);
            }
            let mut bbox = d.bbox;
            let mut area = 0.0;
            for f in 0..5 {
                let (q, n) = face(st, f);
                let to_cam = [
                    cam.centre_m[0] - q[0][0],
                    cam.centre_m[1] - q[0][1],
                    cam.centre_m[2] - q[0][2],
                ];
                if dot3(n, to_cam) <= 0.0 {
                    continue;
                }
                let shade =
                    light.ambient + (1.0 - light.ambient) * dot3(n, light.sun).max(0.0) as f32;
                let Some(poly) = Poly::project(cam, &q) else {
                    continue;
                };
                for v in poly.vertices() {
                    bbox = [
                        bbox[0].min(v[0]),
                        bbox[1].min(v[1]),
                        bbox[2].max(v[0]),
                        bbox[3].max(v[1]),
                    ];
                }
                area += poly.area();
                let colour = shade_colour(p.body, shade * lit, light.haze);
                let counts = &mut self.drawn;
                target.fill(&poly, colour, Some((k, counts)));
                for dc in decals(st.class).iter().filter(|dc| dc.faces.contains(&f)) {
                    let quad = [
                        face_point(&q, dc.s[0], dc.t[0]),
                        face_point(&q, dc.s[1], dc.t[0]),
                        face_point(&q, dc.s[1], dc.t[1]),
                        face_point(&q, dc.s[0], dc.t[1]),
                    ];
                    let Some(dpoly) = Poly::project(cam, &quad) else {
                        continue;
                    };
                    let colour = match (dc.colour, self.weather) {
                        (DecalColour::Detail, _) => shade_colour(p.detail, shade * lit, light.haze),
                        (DecalColour::Extra, _) => shade_colour(p.extra, shade * lit, light.haze),
                        (DecalColour::Headlight, Weather::Night) => [255, 250, 225],
                        (DecalColour::Taillight, Weather::Night) => [255, 40, 30],
                        (DecalColour::Headlight, _) => {
                            shade_colour([225.0, 225.0, 210.0], shade * lit, light.haze)
                        }
                        (DecalColour::Taillight, _) => {
                            shade_colour([170.0, 25.0, 20.0], shade * lit, light.haze)
                        }
                    };
                    target.fill(&dpoly, colour, None);
                }
            }
            if let Some(dk) = self.drawn.get_mut(k) {
                dk.bbox = bbox;
                dk.area = area;
            }
        }
    }

    /// Rain streaks: short slanted bright lines blended over the image.
    fn streaks(&self, rng: &mut Rng, out: &mut [u8], stride: usize) {
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        let n = (w * h / 1500.0) as usize;
        for _ in 0..n {
            let x0 = rng.unit() * w;
            let y0 = rng.unit() * h;
            let len = 6.0 + 14.0 * rng.unit();
            for s in 0..len as usize {
                let x = (x0 + 0.25 * s as f64) as usize;
                let y = (y0 + s as f64) as usize;
                if x >= self.size.0 as usize || y >= self.size.1 as usize {
                    break;
                }
                let i = y * stride + 3 * x;
                if let Some(px) = out.get_mut(i..i + 3) {
                    for c in px {
                        *c = ((u16::from(*c) * 3 + 210) / 4) as u8;
                    }
                }
            }
        }
    }

    /// Additive per-byte sensor noise.
    fn noise(&self, rng: &mut Rng, out: &mut [u8], stride: usize) {
        let (w, h) = self.size;
        let lut = &self.noise_lut;
        for v in 0..h as usize {
            let row = &mut out[v * stride..v * stride + 3 * w as usize];
            let mut chunks = row.chunks_exact_mut(8);
            for c in &mut chunks {
                let r = rng.next().to_le_bytes();
                for (x, b) in c.iter_mut().zip(r) {
                    *x = (i16::from(*x) + lut[b as usize]).clamp(0, 255) as u8;
                }
            }
            let r = rng.next().to_le_bytes();
            for (x, b) in chunks.into_remainder().iter_mut().zip(r) {
                *x = (i16::from(*x) + lut[b as usize]).clamp(0, 255) as u8;
            }
        }
    }

    fn make_labels(&mut self) {
        self.labels.clear();
        let (w, h) = (f64::from(self.size.0), f64::from(self.size.1));
        for d in &self.drawn {
            if d.pixels <= 0 || d.area <= 0.0 {
                continue;
            }
            let Some(st) = self.states.get(d.state) else {
                continue;
            };
            let b = d.bbox;
            self.labels.push(ObjectLabel {
                id: st.id,
                class: st.class.object_class(),
                box_px: [
                    b[0].clamp(0.0, w),
                    b[1].clamp(0.0, h),
                    b[2].clamp(0.0, w),
                    b[3].clamp(0.0, h),
                ]
                .map(|x| x as f32),
                visible: (d.pixels as f64 / d.area).min(1.0) as f32,
            });
        }
        self.labels.sort_unstable_by_key(|l| l.id);
    }
}

fn shade_colour(c: [f32; 3], k: f32, haze: f32) -> [u8; 3] {
    c.map(|x| (x * k * (1.0 - haze) + 128.0 * haze).clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weather_names_round_trip() {
        for w in Weather::ALL {
            assert_eq!(Weather::from_name(w.name()), Some(w));
        }
        assert_eq!(Weather::for_scenario("urban-intersection"), Weather::Rain);
        assert_eq!(Weather::for_scenario("campus-street"), Weather::Clear);
    }

    #[test]
    fn noise_lut_is_centred() {
        let s = Scenario::load("controlled-1").unwrap();
        let r = Renderer::new(&s, 1, RenderOptions::default());
        let sum: i32 = r.noise_lut.iter().map(|&x| i32::from(x)).sum();
        assert!(sum.abs() <= 2, "{sum}");
    }
}

#[cfg(test)]
mod tests_render;
