//! Conversion of the pipeline's messages into Foxglove well-known schemas (JSON encoding).
//!
//! Tracks and detections become `foxglove.SceneUpdate`s in the radar ground frame (`frame_id`
//! `"radar"`: x right, y forward, z up, metres); each update first deletes every entity of its
//! topic, so entities that disappeared do not linger. A track is a class-sized cube coloured by
//! its id ([`track_color`]), a text label `#id class` and a line strip of its last positions
//! (the trail, [`Trails`]). Camera boxes become `foxglove.ImageAnnotations` in the pixels of the
//! downscaled image the viewer sends; images are `foxglove.CompressedImage`s (base64 `data`).

use std::collections::{HashMap, VecDeque};

use base64::Engine as _;
use serde::Serialize;
use shm_types::{
    Calibration, CameraDetections, ObjectClass, RadarDetections, Track, TrackerKind, Tracks,
};

/// The radar ground frame id.
pub const RADAR_FRAME: &str = "radar";
/// The camera image frame id.
pub const CAMERA_FRAME: &str = "camera";

/// `time` (seconds + nanoseconds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
    const ZERO: Self = Self { sec: 0, nsec: 0 };
}

/// `foxglove.Vector3` / `Point3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vec3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Point2` (image pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point2 {
    /// Column.
    pub x: f64,
    /// Row.
    pub y: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quat {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quat {
    /// A rotation by `yaw` radians about +z.
    pub fn yaw(yaw: f64) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vec3,
    /// Orientation.
    pub orientation: Quat,
}

impl Pose {
    fn at(x: f64, y: f64, z: f64) -> Self {
        Self {
            position: Vec3 { x, y, z },
            orientation: Quat::yaw(0.0),
        }
    }
}

/// `foxglove.Color`, components 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

impl Color {
    /// From 8-bit RGB and an alpha.
    pub fn rgb8(c: [u8; 3], a: f64) -> Self {
        Self {
            r: f64::from(c[0]) / 255.0,
            g: f64::from(c[1]) / 255.0,
            b: f64::from(c[2]) / 255.0,
            a,
        }
    }
}

/// `foxglove.CubePrimitive`.
#[derive(Debug, Clone, Serialize)]
pub struct Cube {
    /// Centre and orientation.
    pub pose: Pose,
    /// Size in metres.
    pub size: Vec3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LinePrimitive` (type 0: line strip).
#[derive(Debug, Clone, Serialize)]
pub struct Line {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Width in metres.
    pub thickness: f64,
    /// Width in pixels instead.
    pub scale_invariant: bool,
    /// Points.
    pub points: Vec<Vec3>,
    /// Colour.
    pub color: Color,
    /// Per-point colours (unused).
    pub colors: [Color; 0],
    /// Indices (unused).
    pub indices: [u32; 0],
}

/// `foxglove.TextPrimitive`.
#[derive(Debug, Clone, Serialize)]
pub struct Text {
    /// Anchor.
    pub pose: Pose,
    /// Always faces the camera.
    pub billboard: bool,
    /// Font size (pixels when scale invariant).
    pub font_size: f64,
    /// Size in pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, Serialize)]
pub struct KeyValue {
    /// Key.
    pub key: &'static str,
    /// Value.
    pub value: String,
}

/// An empty array of primitives the viewer does not use.
type None0 = [u8; 0];

/// `foxglove.SceneEntity`.
#[derive(Debug, Clone, Serialize)]
pub struct Entity {
    /// Time of the data.
    pub timestamp: Time,
    /// Frame of the primitives.
    pub frame_id: &'static str,
    /// Unique within the topic.
    pub id: String,
    /// 0 = until replaced or deleted.
    pub lifetime: Time,
    /// Moves with its frame.
    pub frame_locked: bool,
    /// `id`, `class`, ... of the object.
    pub metadata: Vec<KeyValue>,
    /// Unused.
    pub arrows: None0,
    /// The object's box.
    pub cubes: Vec<Cube>,
    /// Unused.
    pub spheres: None0,
    /// Unused.
    pub cylinders: None0,
    /// The trail.
    pub lines: Vec<Line>,
    /// Unused.
    pub triangles: None0,
    /// The label.
    pub texts: Vec<Text>,
    /// Unused.
    pub models: None0,
}

/// `foxglove.SceneEntityDeletion` (type 1: every entity of the topic older than `timestamp`).
#[derive(Debug, Clone, Serialize)]
pub struct Deletion {
    /// Entities older than this are deleted.
    pub timestamp: Time,
    /// 0 matching id, 1 all.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Id for type 0.
    pub id: &'static str,
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, Serialize)]
pub struct SceneUpdate {
    /// Deletions, applied first.
    pub deletions: Vec<Deletion>,
    /// New or replaced entities.
    pub entities: Vec<Entity>,
}

impl SceneUpdate {
    fn replacing(t: Time, entities: Vec<Entity>) -> Self {
        Self {
            deletions: vec![Deletion {
                timestamp: t,
                kind: 1,
                id: "",
            }],
            entities,
        }
    }
}

/// Colour of track `id`: a fixed palette of saturated colours, the same in the Foxglove scene
/// and in the viewer's page (which takes it from the scene).
pub fn track_color(id: u64) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 10] = [
        [230, 25, 75],
        [60, 180, 75],
        [255, 225, 25],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
        [210, 245, 60],
        [250, 190, 212],
    ];
    PALETTE[(id % PALETTE.len() as u64) as usize]
}

/// Colour of radar detections.
pub const RADAR_DETECTION_COLOR: [u8; 3] = [255, 255, 255];
/// Colour of camera detections on the ground.
pub const CAMERA_DETECTION_COLOR: [u8; 3] = [120, 200, 255];

/// Box size (length along the heading, width, height) in metres by class.
fn class_size(class: ObjectClass) -> Vec3 {
    let (x, y, z) = match class {
        ObjectClass::Person => (0.6, 0.6, 1.8),
        ObjectClass::Bicycle | ObjectClass::Motorcycle => (1.8, 0.7, 1.6),
        ObjectClass::Car => (4.5, 1.9, 1.5),
        ObjectClass::Bus | ObjectClass::Truck => (10.0, 2.5, 3.2),
        ObjectClass::Unknown => (1.0, 1.0, 1.0),
    };
    Vec3 { x, y, z }
}

/// The last positions of every live track of one tracker.
#[derive(Debug, Default)]
pub struct Trails {
    max_len: usize,
    trails: HashMap<u64, VecDeque<[f32; 2]>>,
    seen: Vec<u64>,
}

impl Trails {
    /// Keeps `max_len` positions per track.
    pub fn new(max_len: usize) -> Self {
        Self {
            max_len: max_len.max(1),
            ..Self::default()
        }
    }

    /// Appends each track's position and forgets tracks that are gone.
    pub fn update(&mut self, tracks: &[Track]) {
        self.seen.clear();
        for t in tracks {
            let trail = self.trails.entry(t.id).or_default();
            if trail.len() == self.max_len {
                trail.pop_front();
            }
            trail.push_back([t.x_m, t.y_m]);
            self.seen.push(t.id);
        }
        let seen = &self.seen;
        self.trails.retain(|id, _| seen.contains(id));
    }

    /// The trail of track `id`, oldest first.
    pub fn get(&self, id: u64) -> impl Iterator<Item = [f32; 2]> + '_ {
        self.trails.get(&id).into_iter().flatten().copied()
    }
}

/// Time stamp of a frame: its sensor wall clock, or `now_wall_ns` when unset.
pub fn frame_time(t_sensor_wall_ns: u64, now_wall_ns: u64) -> Time {
    Time::from_ns(if t_sensor_wall_ns != 0 {
        t_sensor_wall_ns
    } else {
        now_wall_ns
    })
}

fn text(x: f64, y: f64, z: f64, color: Color, text: String) -> Text {
    Text {
        pose: Pose::at(x, y, z),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color,
        text,
    }
}

fn entity(t: Time, id: String, metadata: Vec<KeyValue>) -> Entity {
    Entity {
        timestamp: t,
        frame_id: RADAR_FRAME,
        id,
        lifetime: Time::ZERO,
        frame_locked: false,
        metadata,
        arrows: [],
        cubes: Vec::new(),
        spheres: [],
        cylinders: [],
        lines: Vec::new(),
        triangles: [],
        texts: Vec::new(),
        models: [],
    }
}

/// A track list as a scene: cube, label and trail per track (`trails` already updated).
pub fn tracks_scene(tracks: &Tracks, trails: &Trails, t: Time) -> SceneUpdate {
    let kind = TrackerKind::from_u32(tracks.tracker).name();
    let entities = tracks
        .as_slice()
        .iter()
        .map(|tr| {
            let class = ObjectClass::from_u8(tr.class);
            let color = Color::rgb8(track_color(tr.id), 1.0);
            let size = class_size(class);
            let (x, y) = (f64::from(tr.x_m), f64::from(tr.y_m));
            let speed2 = tr.vx_mps * tr.vx_mps + tr.vy_mps * tr.vy_mps;
            let yaw = if speed2 > 0.01 {
                f64::from(tr.vy_mps).atan2(f64::from(tr.vx_mps))
            } else {
                std::f64::consts::FRAC_PI_2
            };
            let mut e = entity(
                t,
                format!("{kind}-{}", tr.id),
                vec![
                    KeyValue {
                        key: "id",
                        value: tr.id.to_string(),
                    },
                    KeyValue {
                        key: "class",
                        value: class.name().to_owned(),
                    },
                    KeyValue {
                        key: "state",
                        value: tr.state.to_string(),
                    },
                    KeyValue {
                        key: "sources",
                        value: tr.sources.to_string(),
                    },
                ],
            );
            e.cubes.push(Cube {
                pose: Pose {
                    position: Vec3 {
                        x,
                        y,
                        z: size.z / 2.0,
                    },
                    orientation: Quat::yaw(yaw),
                },
                size,
                color,
            });
            e.lines.push(Line {
                kind: 0,
                pose: Pose::at(0.0, 0.0, 0.0),
                thickness: 0.15,
                scale_invariant: false,
                points: trails
                    .get(tr.id)
                    .map(|[px, py]| Vec3 {
                        x: f64::from(px),
                        y: f64::from(py),
                        z: 0.05,
                    })
                    .collect(),
                color: Color { a: 0.7, ..color },
                colors: [],
                indices: [],
            });
            e.texts.push(text(
                x,
                y,
                size.z + 0.5,
                color,
                format!("#{} {}", tr.id, class.name()),
            ));
            e
        })
        .collect();
    SceneUpdate::replacing(t, entities)
}

fn marker(t: Time, id: String, x: f64, y: f64, color: [u8; 3], meta: Vec<KeyValue>) -> Entity {
    let mut e = entity(t, id, meta);
    e.cubes.push(Cube {
        pose: Pose::at(x, y, 0.25),
        size: Vec3 {
            x: 0.5,
            y: 0.5,
            z: 0.5,
        },
        color: Color::rgb8(color, 0.8),
    });
    e
}

/// Radar detections as small cubes.
pub fn radar_detections_scene(dets: &RadarDetections, t: Time) -> SceneUpdate {
    let entities = dets
        .as_slice()
        .iter()
        .enumerate()
        .map(|(i, d)| {
            marker(
                t,
                format!("radar-{i}"),
                f64::from(d.x_m),
                f64::from(d.y_m),
                RADAR_DETECTION_COLOR,
                vec![
                    KeyValue {
                        key: "snr_db",
                        value: format!("{:.1}", d.snr_db),
                    },
                    KeyValue {
                        key: "velocity_mps",
                        value: format!("{:.2}", d.velocity_mps),
                    },
                ],
            )
        })
        .collect();
    SceneUpdate::replacing(t, entities)
}

/// Camera detections placed on the ground through `calib` (none while uncalibrated).
pub fn camera_detections_scene(
    dets: &CameraDetections,
    calib: &Calibration,
    t: Time,
) -> SceneUpdate {
    let entities = dets
        .as_slice()
        .iter()
        .enumerate()
        .filter_map(|(i, d)| {
            let (x, y) = calib.radar_from_image(d.ground_u, d.ground_v)?;
            let class = ObjectClass::from_u8(d.class);
            Some(marker(
                t,
                format!("camera-{i}"),
                f64::from(x),
                f64::from(y),
                CAMERA_DETECTION_COLOR,
                vec![
                    KeyValue {
                        key: "class",
                        value: class.name().to_owned(),
                    },
                    KeyValue {
                        key: "confidence",
                        value: format!("{:.2}", d.confidence),
                    },
                ],
            ))
        })
        .collect();
    SceneUpdate::replacing(t, entities)
}

/// `foxglove.PointsAnnotation` (type 2: line loop).
#[derive(Debug, Clone, Serialize)]
pub struct PointsAnnotation {
    /// Time of the image.
    pub timestamp: Time,
    /// 1 points, 2 line loop, 3 line strip, 4 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Corners in image pixels.
    pub points: Vec<Point2>,
    /// Outline colour.
    pub outline_color: Color,
    /// Per-point outline colours (unused).
    pub outline_colors: [Color; 0],
    /// Fill colour (transparent).
    pub fill_color: Color,
    /// Line width in pixels.
    pub thickness: f64,
}

/// `foxglove.TextAnnotation`.
#[derive(Debug, Clone, Serialize)]
pub struct TextAnnotation {
    /// Time of the image.
    pub timestamp: Time,
    /// Bottom-left of the text in image pixels.
    pub position: Point2,
    /// The text.
    pub text: String,
    /// Font size in pixels.
    pub font_size: f64,
    /// Text colour.
    pub text_color: Color,
    /// Background colour.
    pub background_color: Color,
}

/// `foxglove.ImageAnnotations`.
#[derive(Debug, Clone, Serialize)]
pub struct ImageAnnotations {
    /// Unused.
    pub circles: None0,
    /// One box per detection.
    pub points: Vec<PointsAnnotation>,
    /// One label per detection.
    pub texts: Vec<TextAnnotation>,
}

/// Colour of a camera box by class.
pub fn class_color(class: ObjectClass) -> [u8; 3] {
    match class {
        ObjectClass::Person => [255, 80, 80],
        ObjectClass::Bicycle | ObjectClass::Motorcycle => [255, 200, 0],
        ObjectClass::Car => [0, 220, 120],
        ObjectClass::Bus | ObjectClass::Truck => [80, 160, 255],
        ObjectClass::Unknown => [200, 200, 200],
    }
}

/// Camera detection boxes scaled by `scale` (downscaled image pixels per original pixel).
pub fn camera_boxes(dets: &CameraDetections, scale: f64, t: Time) -> ImageAnnotations {
    let mut out = ImageAnnotations {
        circles: [],
        points: Vec::with_capacity(dets.as_slice().len()),
        texts: Vec::with_capacity(dets.as_slice().len()),
    };
    for d in dets.as_slice() {
        let class = ObjectClass::from_u8(d.class);
        let color = Color::rgb8(class_color(class), 1.0);
        let (u0, v0) = (f64::from(d.u0) * scale, f64::from(d.v0) * scale);
        let (u1, v1) = (f64::from(d.u1) * scale, f64::from(d.v1) * scale);
        out.points.push(PointsAnnotation {
            timestamp: t,
            kind: 2,
            points: vec![
                Point2 { x: u0, y: v0 },
                Point2 { x: u1, y: v0 },
                Point2 { x: u1, y: v1 },
                Point2 { x: u0, y: v1 },
            ],
            outline_color: color,
            outline_colors: [],
            fill_color: Color { a: 0.0, ..color },
            thickness: 2.0,
        });
        out.texts.push(TextAnnotation {
            timestamp: t,
            position: Point2 { x: u0, y: v0 - 2.0 },
            text: format!("{} {:.2}", class.name(), d.confidence),
            font_size: 12.0,
            text_color: color,
            background_color: Color::rgb8([0, 0, 0], 0.6),
        });
    }
    out
}

/// `foxglove.CompressedImage`.
#[derive(Debug, Clone, Serialize)]
pub struct CompressedImage {
    /// Time of the image.
    pub timestamp: Time,
    /// Frame id.
    pub frame_id: &'static str,
    /// The encoded image, base64.
    pub data: String,
    /// `jpeg` or `png`.
    pub format: &'static str,
}

impl CompressedImage {
    /// Wraps encoded bytes.
    pub fn new(t: Time, frame_id: &'static str, format: &'static str, bytes: &[u8]) -> Self {
        Self {
            timestamp: t,
            frame_id,
            data: base64::engine::general_purpose::STANDARD.encode(bytes),
            format,
        }
    }
}

/// The calibration as JSON (`rcmot.Calibration`).
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationMsg {
    /// Time of the latest contributing frame.
    pub timestamp: Time,
    /// Estimate counter (0 = none yet).
    pub epoch: u64,
    /// `cartesian` or `polar`.
    pub mode: &'static str,
    /// Two matrices split at `split_v_px`.
    pub split: bool,
    /// Split row.
    pub split_v_px: f32,
    /// Upper (or single) matrix.
    pub upper: [f64; 9],
    /// Lower matrix.
    pub lower: [f64; 9],
    /// RANSAC inliers of `upper`.
    pub inliers_upper: u32,
    /// RANSAC inliers of `lower`.
    pub inliers_lower: u32,
    /// Median reprojection error (px).
    pub reproj_error_px: f32,
    /// Median ground error (m).
    pub reproj_error_m: f32,
    /// Pairs in the window.
    pub window_pairs: u32,
}

impl CalibrationMsg {
    /// From the shared-memory value.
    pub fn new(c: &Calibration, t: Time) -> Self {
        Self {
            timestamp: t,
            epoch: c.epoch,
            mode: c.calib_mode().name(),
            split: c.split != 0,
            split_v_px: c.split_v_px,
            upper: c.upper,
            lower: c.lower,
            inliers_upper: c.inliers_upper,
            inliers_lower: c.inliers_lower,
            reproj_error_px: c.reproj_error_px,
            reproj_error_m: c.reproj_error_m,
            window_pairs: c.window_pairs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracks(list: &[(u64, f32, f32, ObjectClass)]) -> Tracks {
        let mut t = Tracks::EMPTY;
        for (i, &(id, x, y, class)) in list.iter().enumerate() {
            t.tracks[i] = Track {
                id,
                x_m: x,
                y_m: y,
                class: class as u8,
                ..Track::default()
            };
        }
        t.count = list.len() as u32;
        t.tracker = TrackerKind::Fusion as u32;
        t
    }

    #[test]
    fn a_track_becomes_a_coloured_cube_with_label_and_trail() {
        let mut trails = Trails::new(3);
        for k in 0..5 {
            trails.update(tracks(&[(7, k as f32, 10.0, ObjectClass::Car)]).as_slice());
        }
        let scene = tracks_scene(
            &tracks(&[(7, 4.0, 10.0, ObjectClass::Car)]),
            &trails,
            Time::from_ns(1_500_000_000),
        );
        let v = serde_json::to_value(&scene).unwrap();
        assert_eq!(v["deletions"][0]["type"], 1);
        let e = &v["entities"][0];
        assert_eq!(e["frame_id"], "radar");
        assert_eq!(e["timestamp"]["sec"], 1);
        assert_eq!(e["timestamp"]["nsec"], 500_000_000);
        assert_eq!(e["cubes"][0]["pose"]["position"]["x"], 4.0);
        assert_eq!(e["cubes"][0]["size"]["x"], 4.5);
        let c = track_color(7);
        assert_eq!(e["cubes"][0]["color"]["r"], f64::from(c[0]) / 255.0);
        assert_eq!(e["texts"][0]["text"], "#7 car");
        assert_eq!(e["metadata"][0]["value"], "7");
        // The trail keeps the last 3 positions, oldest first.
        let xs: Vec<f64> = e["lines"][0]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["x"].as_f64().unwrap())
            .collect();
        assert_eq!(xs, [2.0, 3.0, 4.0]);
        assert_eq!(e["arrows"], serde_json::json!([]));
    }

    #[test]
    fn trails_forget_tracks_that_are_gone() {
        let mut trails = Trails::new(10);
        trails.update(tracks(&[(1, 0.0, 1.0, ObjectClass::Person)]).as_slice());
        trails.update(tracks(&[(2, 0.0, 1.0, ObjectClass::Person)]).as_slice());
        assert_eq!(trails.get(1).count(), 0);
        assert_eq!(trails.get(2).count(), 1);
    }

    #[test]
    fn camera_boxes_are_scaled_to_the_sent_image() {
        let mut dets = CameraDetections::EMPTY;
        dets.push(shm_types::CameraDetection::from_box(
            ObjectClass::Person,
            0.9,
            [100.0, 50.0, 200.0, 250.0],
        ));
        let a = camera_boxes(&dets, 0.5, Time::ZERO);
        let p = &a.points[0].points;
        assert_eq!((p[0].x, p[0].y, p[2].x, p[2].y), (50.0, 25.0, 100.0, 125.0));
        assert_eq!(a.texts[0].text, "person 0.90");
    }

    #[test]
    fn uncalibrated_camera_detections_are_not_placed() {
        let mut dets = CameraDetections::EMPTY;
        dets.push(shm_types::CameraDetection::from_box(
            ObjectClass::Car,
            0.5,
            [0.0, 0.0, 10.0, 10.0],
        ));
        let s = camera_detections_scene(&dets, &Calibration::default(), Time::ZERO);
        assert!(s.entities.is_empty());
        let mut calib = Calibration {
            epoch: 1,
            ..Calibration::default()
        };
        calib.upper = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let s = camera_detections_scene(&dets, &calib, Time::ZERO);
        assert_eq!(s.entities.len(), 1);
    }
}
