//! Shared by the viewer tests: the viewer process with its bound address, a test publisher of
//! tracks, detections, RA maps and camera frames over real shared memory, and a WebSocket
//! client speaking the Foxglove protocol.
#![allow(dead_code)]

use std::net::TcpStream;
use std::path::Path;
use std::time::Duration;

use rcmot_ipc::{IpcNode, SlicePublisher, ValuePublisher};
use shm_types::{
    CameraDetection, CameraDetections, CameraFrameHeader, FrameHeader, ObjectClass, PixelFormat,
    RadCubeHeader, RadarDetection, RadarDetections, ServiceSizing, Track, TrackState, TrackerKind,
    Tracks, service_names as names,
};

use crate::common::{Proc, wait_until};

/// Starts `rcmot-viewer` on a free loopback port; returns it and its `host:port`.
pub fn start_viewer(ns: &str, dir: &Path, extra: &[&str]) -> (Proc, String) {
    let addr_file = dir.join("viewer.addr");
    let addr_arg = addr_file.display().to_string();
    let mut args = vec!["--listen", "127.0.0.1:0", "--addr-file", &addr_arg];
    args.extend_from_slice(extra);
    let mut viewer = Proc::spawn("rcmot-viewer", ns, &args);
    let addr = wait_until(Duration::from_secs(30), "the viewer's address file", || {
        assert!(viewer.try_exit().is_none(), "rcmot-viewer exited at start");
        std::fs::read_to_string(&addr_file)
            .ok()
            .filter(|s| s.contains(':'))
    });
    (viewer, addr)
}

/// One simulated object: id, class and position (metres, radar frame).
#[derive(Debug, Clone, Copy)]
pub struct Object {
    pub id: u64,
    pub class: ObjectClass,
    pub x_m: f32,
    pub y_m: f32,
}

/// Camera frame size the publisher sends.
pub const FRAME_W: u32 = 320;
pub const FRAME_H: u32 = 240;
/// Colour of every pixel of the published camera frames.
pub const FRAME_RGB: [u8; 3] = [20, 90, 230];
/// RA map size the publisher sends (range × azimuth).
pub const RA_BINS: (u32, u32) = (64, 32);

/// Publishes a scene over real iceoryx2 services, like the pipeline's processes would.
pub struct TestPublisher {
    pub node: IpcNode,
    tracks: ValuePublisher<Tracks>,
    radar: ValuePublisher<RadarDetections>,
    camera: ValuePublisher<CameraDetections>,
    ra: SlicePublisher<f32, RadCubeHeader>,
    frames: SlicePublisher<u8, CameraFrameHeader>,
    seq: u64,
}

impl TestPublisher {
    pub fn open(ns: &str) -> Self {
        let node = IpcNode::new("viewer_test_pub", ns).expect("node");
        let tracks =
            ValuePublisher::open(&node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
        let radar =
            ValuePublisher::open(&node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
                .unwrap();
        let camera =
            ValuePublisher::open(&node, names::CAMERA_DETECTIONS, &ServiceSizing::DETECTIONS)
                .unwrap();
        let ra = SlicePublisher::open(
            &node,
            names::RA_POWER,
            &ServiceSizing::RA_POWER,
            (RA_BINS.0 * RA_BINS.1) as usize,
        )
        .unwrap();
        let frames = SlicePublisher::open(
            &node,
            names::CAMERA_FRAMES,
            &ServiceSizing::CAMERA_FRAMES,
            (FRAME_W * FRAME_H * 3) as usize,
        )
        .unwrap();
        Self {
            node,
            tracks,
            radar,
            camera,
            ra,
            frames,
            seq: 0,
        }
    }

    fn header(&self) -> FrameHeader {
        FrameHeader {
            seq: self.seq,
            t_capture_ns: shm_types::monotonic_ns(),
            t_sensor_wall_ns: shm_types::wall_ns(),
            ..FrameHeader::default()
        }
    }

    /// Publishes the fused tracks of `objects`.
    pub fn publish_tracks(&mut self, objects: &[Object]) {
        let mut t = Tracks::EMPTY;
        t.frame = self.header();
        t.tracker = TrackerKind::Fusion as u32;
        for (i, o) in objects.iter().enumerate() {
            t.tracks[i] = Track {
                id: o.id,
                x_m: o.x_m,
                y_m: o.y_m,
                vy_mps: 1.0,
                class: o.class as u8,
                state: TrackState::Confirmed as u8,
                sources: Track::SRC_RADAR | Track::SRC_CAMERA,
                hits: 10,
                ..Track::default()
            };
        }
        t.count = objects.len() as u32;
        self.tracks.publish_copy(&t).unwrap();
        self.seq += 1;
    }

    /// Radar detections at the objects' positions.
    pub fn publish_radar(&mut self, objects: &[Object]) {
        let mut d = RadarDetections::EMPTY;
        d.frame = self.header();
        for o in objects {
            d.push(RadarDetection {
                x_m: o.x_m + 1.5,
                y_m: o.y_m,
                range_m: o.y_m,
                snr_db: 20.0,
                ..RadarDetection::ZERO
            });
        }
        self.radar.publish_copy(&d).unwrap();
    }

    /// One camera detection (a car box in the left half of the image).
    pub fn publish_camera_detections(&mut self) {
        let mut d = CameraDetections::EMPTY;
        d.frame = self.header();
        d.image_width = FRAME_W;
        d.image_height = FRAME_H;
        d.push(CameraDetection::from_box(
            ObjectClass::Car,
            0.9,
            [40.0, 60.0, 140.0, 160.0],
        ));
        self.camera.publish_copy(&d).unwrap();
    }

    /// An RA power map: a textured floor with a bright 4×4 block at far range, left azimuth.
    pub fn publish_ra(&mut self) {
        let (rb, ab) = (RA_BINS.0 as usize, RA_BINS.1 as usize);
        let mut loan = self.ra.loan(rb * ab).unwrap();
        let (h, p) = loan.parts_mut();
        *h = RadCubeHeader {
            frame: FrameHeader {
                seq: self.seq,
                t_sensor_wall_ns: shm_types::wall_ns(),
                ..FrameHeader::default()
            },
            range_bins: rb as u32,
            azimuth_bins: ab as u32,
            doppler_bins: 1,
            ..RadCubeHeader::default()
        };
        for (i, v) in p.iter_mut().enumerate() {
            let (r, a) = (i / ab, i % ab);
            // A textured floor 25..35 dB below the peak, falling off with range.
            let floor = 300.0 * (1.5 + (i as f32 * 0.37).sin()) / (1.0 + r as f32 / 16.0);
            *v = if (48..52).contains(&r) && (4..8).contains(&a) {
                1e6
            } else {
                floor
            };
        }
        loan.send().unwrap();
    }

    /// A camera frame of one colour ([`FRAME_RGB`]).
    pub fn publish_frame(&mut self) {
        let len = (FRAME_W * FRAME_H * 3) as usize;
        let mut loan = self.frames.loan(len).unwrap();
        let (h, p) = loan.parts_mut();
        *h = CameraFrameHeader::packed(self.header(), FRAME_W, FRAME_H, PixelFormat::Rgb8);
        for px in p.chunks_exact_mut(3) {
            px.copy_from_slice(&FRAME_RGB);
        }
        loan.send().unwrap();
    }
}

/// A WebSocket client over loopback (`tungstenite`), with a read timeout so no read blocks
/// forever.
pub fn ws_connect(
    url: &str,
    protocol: Option<&str>,
) -> (
    tungstenite::WebSocket<TcpStream>,
    tungstenite::handshake::client::Response,
) {
    use tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request().unwrap();
    if let Some(p) = protocol {
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", p.parse().unwrap());
    }
    let host = url
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap()
        .to_owned();
    let stream = TcpStream::connect(&host).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let (ws, resp) = tungstenite::client(req, stream).unwrap();
    (ws, resp)
}

/// Reads one message; `None` on a read timeout.
pub fn ws_read(ws: &mut tungstenite::WebSocket<TcpStream>) -> Option<tungstenite::Message> {
    match ws.read() {
        Ok(m) => Some(m),
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("websocket read failed: {e}"),
    }
}

/// A plain HTTP GET over loopback; returns the status line, the headers and the body (read up
/// to `Content-Length`, or to the end of the connection without one).
pub fn http_get(addr: &str, path: &str) -> (String, String, Vec<u8>) {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let (head_end, length) = loop {
        let n = s.read(&mut chunk).expect("reading an HTTP response");
        assert!(n > 0, "connection closed before the response head");
        buf.extend_from_slice(&chunk[..n]);
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..p]).to_ascii_lowercase();
            let length = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok());
            break (p, length);
        }
    };
    match length {
        Some(len) => {
            while buf.len() < head_end + 4 + len {
                let n = s.read(&mut chunk).expect("reading an HTTP body");
                assert!(n > 0, "connection closed inside the body");
                buf.extend_from_slice(&chunk[..n]);
            }
        }
        None => {
            s.read_to_end(&mut buf).expect("reading an HTTP body");
        }
    }
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let (status, headers) = head.split_once("\r\n").unwrap_or((&head, ""));
    (
        status.to_owned(),
        headers.to_owned(),
        buf[head_end + 4..].to_vec(),
    )
}
