//! Foxglove well-known schemas (JSON message encoding with a `jsonschema` schema), so the
//! Foxglove app shows a recording without rcmot's layouts: `foxglove.CompressedImage` /
//! `foxglove.RawImage` for camera frames and the RA heatmap, `foxglove.SceneUpdate` for tracks
//! and radar detections in the radar ground frame (`frame_id = "radar"`: x right, y forward,
//! metres). These channels are derived views; replay uses the rcmot channels only.

use base64::Engine as _;
use serde_json::{Value, json};
use shm_types::{ObjectClass, RadarDetections, Tracks};

/// A schema: its well-known name and a JSON schema for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsonSchema {
    /// The Foxglove schema name.
    pub name: &'static str,
    /// The JSON schema text.
    pub schema: &'static str,
}

const TIME: &str = r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;

/// `foxglove.CompressedImage`.
pub const COMPRESSED_IMAGE: JsonSchema = JsonSchema {
    name: "foxglove.CompressedImage",
    schema: concat!(
        r#"{"title":"foxglove.CompressedImage","type":"object","properties":{"timestamp":"#,
        r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"#,
        r#""frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}}"#
    ),
};

/// `foxglove.RawImage`.
pub const RAW_IMAGE: JsonSchema = JsonSchema {
    name: "foxglove.RawImage",
    schema: concat!(
        r#"{"title":"foxglove.RawImage","type":"object","properties":{"timestamp":"#,
        r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"#,
        r#""frame_id":{"type":"string"},"width":{"type":"integer"},"height":{"type":"integer"},"#,
        r#""encoding":{"type":"string"},"step":{"type":"integer"},"data":{"type":"string","contentEncoding":"base64"}}}"#
    ),
};

/// `foxglove.SceneUpdate` (the parts rcmot fills: cube and text primitives).
pub const SCENE_UPDATE: JsonSchema = JsonSchema {
    name: "foxglove.SceneUpdate",
    schema: concat!(
        r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":{"type":"array"},"#,
        r#""entities":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object"},"#,
        r#""frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"type":"object"},"frame_locked":{"type":"boolean"},"#,
        r#""metadata":{"type":"array"},"arrows":{"type":"array"},"cubes":{"type":"array"},"spheres":{"type":"array"},"#,
        r#""cylinders":{"type":"array"},"lines":{"type":"array"},"triangles":{"type":"array"},"texts":{"type":"array"},"models":{"type":"array"}}}}}}"#
    ),
};

/// `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM: JsonSchema = JsonSchema {
    name: "foxglove.FrameTransform",
    schema: concat!(
        r#"{"title":"foxglove.FrameTransform","type":"object","properties":{"timestamp":"#,
        r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"#,
        r#""parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"#,
        r#""translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"#,
        r#""rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#
    ),
};

/// Unused but kept visible: the `Time` sub-schema the others inline.
pub const TIME_SCHEMA: &str = TIME;

/// Foxglove topics rcmot writes.
pub mod topics {
    /// Camera frames (`CompressedImage` or `RawImage`).
    pub const CAMERA_IMAGE: &str = "/foxglove/camera/image";
    /// The RA heatmap (`RawImage`, mono8, rows = range bins, columns = azimuth bins).
    pub const RA_HEATMAP: &str = "/foxglove/radar/ra_heatmap";
    /// Fusion tracks (`SceneUpdate`).
    pub const TRACKS_FUSION: &str = "/foxglove/tracks/fusion";
    /// Radar detections (`SceneUpdate`).
    pub const RADAR_DETECTIONS: &str = "/foxglove/radar/detections";
    /// The camera pose in the radar frame (`FrameTransform`, parent `radar`, child `camera`).
    pub const CAMERA_POSE: &str = "/foxglove/tf";
}

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose(x: f32, y: f32, z: f32) -> Value {
    json!({"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}})
}

fn class_color(class: u8) -> Value {
    let (r, g, b) = match ObjectClass::from_u8(class) {
        ObjectClass::Person => (0.95, 0.3, 0.3),
        ObjectClass::Bicycle | ObjectClass::Motorcycle => (0.3, 0.85, 0.3),
        ObjectClass::Car | ObjectClass::Bus | ObjectClass::Truck => (0.3, 0.5, 0.95),
        _ => (0.8, 0.8, 0.8),
    };
    json!({"r": r, "g": g, "b": b, "a": 0.8})
}

fn entity(t_ns: u64, id: String, cubes: Vec<Value>, texts: Vec<Value>) -> Value {
    json!({
        "timestamp": time(t_ns), "frame_id": "radar", "id": id,
        "lifetime": {"sec": 0, "nsec": 200_000_000}, "frame_locked": false,
        "metadata": [], "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": texts, "models": [],
    })
}

/// Tracks as a `SceneUpdate`: one 1 m cube per track, coloured by class, with its id.
pub fn tracks_scene(t_ns: u64, tracks: &Tracks) -> Vec<u8> {
    let entities: Vec<Value> = tracks
        .as_slice()
        .iter()
        .map(|t| {
            let cube = json!({"pose": pose(t.x_m, t.y_m, 0.5), "size": {"x": 1.0, "y": 1.0, "z": 1.0}, "color": class_color(t.class)});
            let text = json!({"pose": pose(t.x_m, t.y_m, 1.5), "billboard": true, "font_size": 14.0,
                "scale_invariant": true, "color": {"r": 1, "g": 1, "b": 1, "a": 1},
                "text": format!("{} {}", t.id, ObjectClass::from_u8(t.class).name())});
            entity(t_ns, format!("track-{}", t.id), vec![cube], vec![text])
        })
        .collect();
    json!({"deletions": [], "entities": entities})
        .to_string()
        .into_bytes()
}

/// Radar detections as a `SceneUpdate`: one box per detection sized by its extent.
pub fn detections_scene(t_ns: u64, dets: &RadarDetections) -> Vec<u8> {
    let cubes: Vec<Value> = dets
        .as_slice()
        .iter()
        .map(|d| {
            json!({"pose": pose(d.x_m, d.y_m, 0.1),
                "size": {"x": d.extent_cross_m.max(0.3), "y": d.extent_range_m.max(0.3), "z": 0.2},
                "color": {"r": 1.0, "g": 0.8, "b": 0.1, "a": 0.6}})
        })
        .collect();
    let entities = vec![entity(t_ns, "radar-detections".into(), cubes, vec![])];
    json!({"deletions": [], "entities": entities})
        .to_string()
        .into_bytes()
}

/// The camera pose as a `FrameTransform` from frame `radar` (parent) to `camera` (the optical
/// frame the images are in: x right, y down, z forward).
pub fn camera_transform(t_ns: u64, pose: &crate::pose::CameraPose) -> Vec<u8> {
    let [x, y, z] = pose.translation;
    let [qx, qy, qz, qw] = pose.rotation;
    json!({"timestamp": time(t_ns), "parent_frame_id": "radar", "child_frame_id": "camera",
        "translation": {"x": x, "y": y, "z": z}, "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}})
    .to_string()
    .into_bytes()
}

/// A `CompressedImage` of JPEG bytes.
pub fn compressed_image(t_ns: u64, frame_id: &str, format: &str, data: &[u8]) -> Vec<u8> {
    let b64 = base64::engine::general_purpose::STANDARD.encode(data);
    json!({"timestamp": time(t_ns), "frame_id": frame_id, "format": format, "data": b64})
        .to_string()
        .into_bytes()
}

/// A `RawImage` (`encoding`: `rgb8`, `bgr8`, `mono8`, `yuyv`, ...).
pub fn raw_image(
    t_ns: u64,
    frame_id: &str,
    (width, height, step): (u32, u32, u32),
    encoding: &str,
    data: &[u8],
) -> Vec<u8> {
    let b64 = base64::engine::general_purpose::STANDARD.encode(data);
    json!({"timestamp": time(t_ns), "frame_id": frame_id, "width": width, "height": height,
        "encoding": encoding, "step": step, "data": b64})
    .to_string()
    .into_bytes()
}

/// The RA power map (`R×A` row-major linear power) as 8-bit grey levels in `out` (resized):
/// 10·log10, the top `dynamic_range_db` mapped to 0..255.
pub fn heatmap_mono8(power: &[f32], dynamic_range_db: f32, out: &mut Vec<u8>) {
    out.clear();
    let db = |p: f32| 10.0 * p.max(1e-12).log10();
    let max = power.iter().copied().map(db).fold(f32::MIN, f32::max);
    let lo = max - dynamic_range_db.max(1.0);
    out.extend(
        power
            .iter()
            .map(|&p| (((db(p) - lo) / (max - lo)).clamp(0.0, 1.0) * 255.0) as u8),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json() {
        for s in [COMPRESSED_IMAGE, RAW_IMAGE, SCENE_UPDATE, FRAME_TRANSFORM] {
            let v: Value = serde_json::from_str(s.schema).unwrap();
            assert_eq!(v["title"], s.name);
        }
        let _: Value = serde_json::from_str(TIME_SCHEMA).unwrap();
    }

    #[test]
    fn tracks_become_entities() {
        let mut t = Tracks::EMPTY;
        t.push(shm_types::Track {
            id: 7,
            x_m: 1.0,
            y_m: 9.0,
            ..Default::default()
        });
        let v: Value = serde_json::from_slice(&tracks_scene(1_500_000_000, &t)).unwrap();
        assert_eq!(v["entities"][0]["id"], "track-7");
        assert_eq!(v["entities"][0]["timestamp"]["sec"], 1);
        assert_eq!(v["entities"][0]["cubes"][0]["pose"]["position"]["y"], 9.0);
    }

    #[test]
    fn heatmap_spans_the_range() {
        let mut out = Vec::new();
        heatmap_mono8(&[1.0, 10.0, 1e4], 40.0, &mut out);
        assert_eq!(out[2], 255);
        assert_eq!(out[0], 0);
        assert!(out[1] > 0 && out[1] < 255);
    }
}
