//! The Foxglove WebSocket protocol v1 (subprotocol `foxglove.websocket.v1`), server side.
//!
//! Text frames are JSON objects with an `op`: the server sends `serverInfo` and `advertise`
//! on connect; a client sends `subscribe` (`{id, channelId}` pairs, ids chosen by the client)
//! and `unsubscribe` (`subscriptionIds`). Data goes out as binary `messageData` frames: opcode
//! `0x01`, subscription id (u32 LE), log time in ns (u64 LE), then the payload, here a JSON
//! document of the channel's schema.

use serde::Deserialize;
use serde_json::json;

/// The WebSocket subprotocol the server selects.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Opcode of a binary message-data frame.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// The channels the viewer advertises (ids are `index + 1`, stable across runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Fusion tracks, `foxglove.SceneUpdate` in the radar ground frame.
    TracksFusion,
    /// Radar-only tracks, `foxglove.SceneUpdate`.
    TracksRadar,
    /// Camera-only tracks, `foxglove.SceneUpdate`.
    TracksCamera,
    /// Radar detections, `foxglove.SceneUpdate`.
    RadarDetections,
    /// Camera detections placed on the ground through the calibration, `foxglove.SceneUpdate`.
    CameraDetections,
    /// Camera detection boxes on the (downscaled) image, `foxglove.ImageAnnotations`.
    CameraBoxes,
    /// The current calibration, `rcmot.Calibration` (JSON).
    Calibration,
    /// The RA power map as a colour PNG (range up, azimuth left to right),
    /// `foxglove.CompressedImage`.
    RaHeatmap,
    /// The camera image, downscaled JPEG, `foxglove.CompressedImage`.
    CameraImage,
}

impl Channel {
    /// Every channel, in id order.
    pub const ALL: [Channel; 9] = [
        Channel::TracksFusion,
        Channel::TracksRadar,
        Channel::TracksCamera,
        Channel::RadarDetections,
        Channel::CameraDetections,
        Channel::CameraBoxes,
        Channel::Calibration,
        Channel::RaHeatmap,
        Channel::CameraImage,
    ];

    /// Position in [`Channel::ALL`] (bit of a subscription mask).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The advertised channel id.
    pub fn id(self) -> u32 {
        self as u32 + 1
    }

    /// The channel with advertised id `id`.
    pub fn from_id(id: u64) -> Option<Self> {
        let i = usize::try_from(id).ok()?.checked_sub(1)?;
        Self::ALL.get(i).copied()
    }

    /// Topic name.
    pub fn topic(self) -> &'static str {
        match self {
            Channel::TracksFusion => "/tracks/fusion",
            Channel::TracksRadar => "/tracks/radar",
            Channel::TracksCamera => "/tracks/camera",
            Channel::RadarDetections => "/radar/detections",
            Channel::CameraDetections => "/camera/detections",
            Channel::CameraBoxes => "/camera/boxes",
            Channel::Calibration => "/calibration",
            Channel::RaHeatmap => "/radar/ra_heatmap",
            Channel::CameraImage => "/camera/image",
        }
    }

    /// Schema name (a Foxglove well-known schema where one fits).
    pub fn schema_name(self) -> &'static str {
        match self {
            Channel::TracksFusion
            | Channel::TracksRadar
            | Channel::TracksCamera
            | Channel::RadarDetections
            | Channel::CameraDetections => "foxglove.SceneUpdate",
            Channel::CameraBoxes => "foxglove.ImageAnnotations",
            Channel::Calibration => "rcmot.Calibration",
            Channel::RaHeatmap | Channel::CameraImage => "foxglove.CompressedImage",
        }
    }

    /// JSON Schema of the channel's messages (the fields the viewer writes).
    pub fn schema(self) -> &'static str {
        match self.schema_name() {
            "foxglove.SceneUpdate" => include_str!("../schemas/SceneUpdate.json"),
            "foxglove.ImageAnnotations" => include_str!("../schemas/ImageAnnotations.json"),
            "foxglove.CompressedImage" => include_str!("../schemas/CompressedImage.json"),
            _ => include_str!("../schemas/Calibration.json"),
        }
    }
}

/// The `serverInfo` message sent first on every connection.
pub fn server_info(name: &str, session_id: &str, metadata: &[(&str, String)]) -> String {
    let meta: serde_json::Map<String, serde_json::Value> = metadata
        .iter()
        .map(|(k, v)| ((*k).to_owned(), serde_json::Value::String(v.clone())))
        .collect();
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": meta,
        "sessionId": session_id,
    })
    .to_string()
}

/// The `advertise` message listing every [`Channel`].
pub fn advertise() -> String {
    let channels: Vec<serde_json::Value> = Channel::ALL
        .iter()
        .map(|c| {
            json!({
                "id": c.id(),
                "topic": c.topic(),
                "encoding": "json",
                "schemaName": c.schema_name(),
                "schema": c.schema(),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// A `status` message (level 0 info, 1 warning, 2 error).
pub fn status(level: u8, message: &str) -> String {
    json!({ "op": "status", "level": level, "message": message }).to_string()
}

/// A binary message-data frame: opcode, subscription id, log time (ns), payload.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(13 + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&log_time_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// One `{id, channelId}` pair of a `subscribe`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// Subscription id chosen by the client.
    pub id: u32,
    /// Advertised channel id.
    pub channel_id: u64,
}

/// A client message the viewer acts on.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientOp {
    /// Start streaming channels.
    Subscribe {
        /// The new subscriptions.
        subscriptions: Vec<Subscription>,
    },
    /// Stop streaming.
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        /// Ids of earlier subscriptions.
        subscription_ids: Vec<u32>,
    },
}

/// Errors of [`parse_client_op`].
#[derive(Debug, thiserror::Error)]
pub enum ClientOpError {
    /// Not JSON, or a known op with missing or mistyped fields.
    #[error("malformed client message: {0}")]
    Malformed(String),
    /// A JSON object whose `op` the viewer does not implement (client publish, parameters,
    /// services...).
    #[error("unsupported op {0:?}")]
    Unsupported(String),
}

/// Parses a client text frame.
pub fn parse_client_op(text: &str) -> Result<ClientOp, ClientOpError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| ClientOpError::Malformed(e.to_string()))?;
    let op = value
        .get("op")
        .and_then(|o| o.as_str())
        .ok_or_else(|| ClientOpError::Malformed("no \"op\" string".into()))?
        .to_owned();
    match op.as_str() {
        "subscribe" | "unsubscribe" => serde_json::from_value(value)
            .map_err(|e| ClientOpError::Malformed(format!("{op}: {e}"))),
        _ => Err(ClientOpError::Unsupported(op)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_ids_round_trip_and_schemas_are_json() {
        for c in Channel::ALL {
            assert_eq!(Channel::from_id(u64::from(c.id())), Some(c));
            let s: serde_json::Value =
                serde_json::from_str(c.schema()).unwrap_or_else(|e| panic!("{}: {e}", c.topic()));
            assert_eq!(s["type"], "object", "{}", c.topic());
        }
        assert_eq!(Channel::from_id(0), None);
        assert_eq!(Channel::from_id(99), None);
    }

    #[test]
    fn message_data_layout() {
        let f = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"xy");
        assert_eq!(
            f,
            [
                1, 4, 3, 2, 1, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, b'x', b'y'
            ]
        );
    }

    #[test]
    fn client_ops_parse_and_bad_ones_are_errors() {
        let s = parse_client_op(r#"{"op":"subscribe","subscriptions":[{"id":3,"channelId":1}]}"#)
            .unwrap();
        assert_eq!(
            s,
            ClientOp::Subscribe {
                subscriptions: vec![Subscription {
                    id: 3,
                    channel_id: 1
                }]
            }
        );
        let u = parse_client_op(r#"{"op":"unsubscribe","subscriptionIds":[3]}"#).unwrap();
        assert_eq!(
            u,
            ClientOp::Unsubscribe {
                subscription_ids: vec![3]
            }
        );
        assert!(matches!(
            parse_client_op(r#"{"op":"getParameters","parameterNames":[]}"#),
            Err(ClientOpError::Unsupported(_))
        ));
        assert!(matches!(
            parse_client_op("{"),
            Err(ClientOpError::Malformed(_))
        ));
        assert!(matches!(
            parse_client_op(r#"{"op":"subscribe"}"#),
            Err(ClientOpError::Malformed(_))
        ));
    }

    #[test]
    fn advertise_lists_every_channel() {
        let a: serde_json::Value = serde_json::from_str(&advertise()).unwrap();
        assert_eq!(a["op"], "advertise");
        assert_eq!(a["channels"].as_array().unwrap().len(), Channel::ALL.len());
        assert_eq!(a["channels"][0]["schemaName"], "foxglove.SceneUpdate");
    }
}
