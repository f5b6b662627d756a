//! The viewer's Foxglove WebSocket protocol over loopback against the real `rcmot-viewer`
//! binary, fed by a test publisher over real shared memory: the subprotocol is selected,
//! `serverInfo` and `advertise` come first, a subscription receives `messageData` frames whose
//! JSON is the published tracks as a `foxglove.SceneUpdate`, an unsubscribe stops them, a bad
//! client message gets a status reply, and the page is served over HTTP on the same port.
//!
//! Needs the binaries: `cargo build --release -p rcmot-viewer`.

mod common;
mod viewer_common;

use std::time::{Duration, Instant};

use common::{CleanupOnDrop, assert_no_leftovers, namespace};
use serde_json::Value;
use shm_types::ObjectClass;
use tungstenite::Message;
use viewer_common::{Object, TestPublisher, http_get, start_viewer, ws_connect, ws_read};

const LIMIT: Duration = Duration::from_secs(60);

/// A binary frame split into (subscription id, log time, JSON payload).
fn message_data(m: &Message) -> Option<(u32, u64, Value)> {
    let Message::Binary(b) = m else { return None };
    assert!(b.len() >= 13, "short messageData frame");
    assert_eq!(b[0], 1, "opcode");
    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
    let json = serde_json::from_slice(&b[13..]).expect("a JSON payload");
    Some((sub, t, json))
}

fn channel_id(advertise: &Value, topic: &str) -> u64 {
    advertise["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == topic)
        .unwrap_or_else(|| panic!("{topic} not advertised"))["id"]
        .as_u64()
        .unwrap()
}

#[test]
fn foxglove_protocol_streams_published_tracks() {
    let ns = namespace("viewerws");
    let _cleanup = CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().unwrap();
    {
        let mut publisher = TestPublisher::open(&ns);
        let (mut viewer, addr) = start_viewer(&ns, dir.path(), &[]);

        // The page and a 404 on the same port.
        let (status, headers, body) = http_get(&addr, "/");
        assert!(status.contains("200"), "{status}");
        assert!(
            headers.to_ascii_lowercase().contains("text/html"),
            "{headers}"
        );
        let page = String::from_utf8(body).unwrap();
        assert!(page.contains("foxglove.websocket.v1"));
        assert!(
            !page.contains("http://") && !page.contains("https://"),
            "the page loads nothing from elsewhere"
        );
        let (status, _, _) = http_get(&addr, "/missing");
        assert!(status.contains("404"), "{status}");

        let (mut ws, resp) = ws_connect(&format!("ws://{addr}/"), Some("foxglove.websocket.v1"));
        assert_eq!(
            resp.headers()
                .get("sec-websocket-protocol")
                .map(|v| v.to_str().unwrap()),
            Some("foxglove.websocket.v1")
        );
        let first = common::wait_until(LIMIT, "serverInfo", || ws_read(&mut ws));
        let info: Value = serde_json::from_str(first.to_text().unwrap()).unwrap();
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["metadata"]["namespace"], ns.as_str());
        let second = common::wait_until(LIMIT, "advertise", || ws_read(&mut ws));
        let adv: Value = serde_json::from_str(second.to_text().unwrap()).unwrap();
        assert_eq!(adv["op"], "advertise");
        for c in adv["channels"].as_array().unwrap() {
            assert_eq!(c["encoding"], "json");
            let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
            assert_eq!(schema["type"], "object");
        }
        let tracks_ch = channel_id(&adv, "/tracks/fusion");
        let radar_ch = channel_id(&adv, "/radar/detections");
        assert_eq!(adv["channels"][0]["schemaName"], "foxglove.SceneUpdate");

        // A malformed op is answered with a warning status, the connection stays up.
        ws.send(Message::text(r#"{"op":"subscribe"}"#)).unwrap();
        let status = common::wait_until(LIMIT, "a status reply", || {
            ws_read(&mut ws).filter(|m| m.is_text())
        });
        let status: Value = serde_json::from_str(status.to_text().unwrap()).unwrap();
        assert_eq!(status["op"], "status");
        assert_eq!(status["level"], 1);

        ws.send(Message::text(format!(
            r#"{{"op":"subscribe","subscriptions":[{{"id":42,"channelId":{tracks_ch}}}]}}"#
        )))
        .unwrap();
        let car = Object {
            id: 5,
            class: ObjectClass::Car,
            x_m: 3.0,
            y_m: 20.0,
        };
        let person = Object {
            id: 9,
            class: ObjectClass::Person,
            x_m: -4.0,
            y_m: 8.5,
        };
        let (log_time, scene) = common::wait_until(LIMIT, "tracks from the viewer", || {
            publisher.publish_tracks(&[car, person]);
            let m = ws_read(&mut ws)?;
            let (sub, t, json) = message_data(&m)?;
            assert_eq!(sub, 42, "frames carry the client's subscription id");
            Some((t, json))
        });
        let now = shm_types::wall_ns();
        assert!(
            log_time > now - 60_000_000_000 && log_time <= now,
            "log time is wall clock ns"
        );
        assert_eq!(scene["deletions"][0]["type"], 1);
        let entities = scene["entities"].as_array().unwrap();
        assert_eq!(entities.len(), 2);
        let e = &entities[0];
        assert_eq!(e["frame_id"], "radar");
        assert_eq!(e["metadata"][0]["key"], "id");
        assert_eq!(e["metadata"][0]["value"], "5");
        assert_eq!(e["metadata"][1]["value"], "car");
        assert_eq!(e["cubes"][0]["pose"]["position"]["x"], 3.0);
        assert_eq!(e["cubes"][0]["pose"]["position"]["y"], 20.0);
        assert_eq!(e["texts"][0]["text"], "#5 car");
        assert_eq!(entities[1]["texts"][0]["text"], "#9 person");
        let c = rcmot_viewer::scene::track_color(5);
        let g = e["cubes"][0]["color"]["g"].as_f64().unwrap();
        assert!(
            (g - f64::from(c[1]) / 255.0).abs() < 1e-9,
            "track colour {g}"
        );
        assert!(
            !e["lines"][0]["points"].as_array().unwrap().is_empty(),
            "a trail"
        );

        // Unsubscribe from the tracks, subscribe to the radar detections: once a detection
        // frame arrives, no tracks frame may follow (the client's ops are handled in order).
        ws.send(Message::text(
            r#"{"op":"unsubscribe","subscriptionIds":[42]}"#,
        ))
        .unwrap();
        ws.send(Message::text(format!(
            r#"{{"op":"subscribe","subscriptions":[{{"id":7,"channelId":{radar_ch}}}]}}"#
        )))
        .unwrap();
        let mut after = 0;
        let mut seen_radar = false;
        let deadline = Instant::now() + LIMIT;
        while after < 10 {
            assert!(
                Instant::now() < deadline,
                "timed out waiting for radar detections"
            );
            publisher.publish_tracks(&[car]);
            publisher.publish_radar(&[car]);
            let Some(m) = ws_read(&mut ws) else { continue };
            let Some((sub, _, json)) = message_data(&m) else {
                continue;
            };
            if sub == 7 {
                seen_radar = true;
                after += 1;
                assert_eq!(
                    json["entities"][0]["cubes"][0]["pose"]["position"]["x"],
                    4.5
                );
            } else {
                assert_eq!(sub, 42);
                assert!(
                    !seen_radar,
                    "a tracks frame after the unsubscribe took effect"
                );
            }
        }
        drop(ws);
        let status = viewer.interrupt_and_wait(Duration::from_secs(30));
        assert!(status.success(), "rcmot-viewer exited with {status}");
    }
    assert_no_leftovers(&ns);
}

#[test]
fn a_client_without_the_subprotocol_is_still_served() {
    let ns = namespace("viewerws2");
    let _cleanup = CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().unwrap();
    {
        let (mut viewer, addr) = start_viewer(&ns, dir.path(), &[]);
        let (mut ws, resp) = ws_connect(&format!("ws://{addr}/"), None);
        assert!(resp.headers().get("sec-websocket-protocol").is_none());
        let first = common::wait_until(LIMIT, "serverInfo", || ws_read(&mut ws));
        assert!(first.to_text().unwrap().contains("serverInfo"));
        drop(ws);
        let status = viewer.interrupt_and_wait(Duration::from_secs(30));
        assert!(status.success(), "rcmot-viewer exited with {status}");
    }
    assert_no_leftovers(&ns);
}
