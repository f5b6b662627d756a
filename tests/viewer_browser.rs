//! The viewer's own web page in a real headless Chromium: the test publisher sends tracks,
//! radar detections, a camera frame with a box and an RA map over real shared memory, the
//! real `rcmot-viewer` serves the page, Chromium (driven over the DevTools protocol) loads it,
//! and the screenshot is checked pixel by pixel: each track's colour is drawn in the
//! bird's-eye view exactly where its position maps to, the camera view shows the frame's
//! colour and the box, the heatmap shows the peak's colour.
//!
//! Needs `rcmot-viewer` built (`cargo build --release -p rcmot-viewer`) and `chromium`
//! (Debian package; `RCMOT_CHROMIUM` names another binary). Without Chromium the test is
//! skipped with a message, unless `CI` or `RCMOT_REQUIRE_BROWSER` is set: then it fails.
//! `RCMOT_VIEWER_SCREENSHOT=path` also writes the screenshot there (the one in docs/).

mod common;
mod viewer_common;

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use common::{CleanupOnDrop, assert_no_leftovers, namespace};
use serde_json::{Value, json};
use shm_types::ObjectClass;
use tungstenite::Message;
use viewer_common::{FRAME_RGB, Object, TestPublisher, start_viewer};

const LIMIT: Duration = Duration::from_secs(90);
const WINDOW: (u32, u32) = (1280, 800);

fn chromium_binary() -> Option<String> {
    if let Ok(b) = std::env::var("RCMOT_CHROMIUM") {
        return Some(b);
    }
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        })
        .map(str::to_owned)
}

/// Headless Chromium in its own process group, killed (the whole group) on drop.
struct Browser {
    child: Child,
    devtools_port: u16,
}

impl Browser {
    fn start(bin: &str, url: &str, profile: &std::path::Path) -> Self {
        use std::os::unix::process::CommandExt as _;
        let mut child = Command::new(bin)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--disable-background-networking",
                "--hide-scrollbars",
                "--force-device-scale-factor=1",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
                &format!("--window-size={},{}", WINDOW.0, WINDOW.1),
                &format!("--user-data-dir={}", profile.display()),
                url,
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("starting chromium");
        // "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/<id>" on stderr.
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("DevTools listening on ws://").nth(1) {
                    let _ = tx.send(rest.to_owned());
                }
            }
        });
        let mut b = Browser {
            child,
            devtools_port: 0,
        };
        let rest = rx
            .recv_timeout(LIMIT)
            .expect("chromium did not print its DevTools address");
        let port = rest
            .split('/')
            .next()
            .and_then(|hp| hp.rsplit(':').next())
            .and_then(|p| p.parse().ok())
            .expect("a DevTools port");
        b.devtools_port = port;
        b
    }

    /// The DevTools WebSocket URL of the page showing `url_prefix`.
    fn page_ws_url(&self, url_prefix: &str) -> String {
        common::wait_until(LIMIT, "the page target", || {
            let (_, _, body) =
                viewer_common::http_get(&format!("127.0.0.1:{}", self.devtools_port), "/json/list");
            let list: Value = serde_json::from_slice(&body).ok()?;
            list.as_array()?
                .iter()
                .find(|t| {
                    t["type"] == "page"
                        && t["url"].as_str().is_some_and(|u| u.starts_with(url_prefix))
                })
                .and_then(|t| t["webSocketDebuggerUrl"].as_str().map(str::to_owned))
        })
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // SAFETY: kill(2) on the process group this test created for its own chromium child
        // (process_group(0): pgid = the child's pid), not yet reaped.
        unsafe {
            libc::kill(-(self.child.id() as i32), libc::SIGKILL);
        }
        let _ = self.child.wait();
    }
}

/// A minimal DevTools protocol client: one request at a time, replies matched by id.
struct DevTools {
    ws: tungstenite::WebSocket<TcpStream>,
    next_id: u64,
}

impl DevTools {
    fn connect(url: &str) -> Self {
        let host = url.trim_start_matches("ws://").split('/').next().unwrap();
        let stream = TcpStream::connect(host).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
        let (ws, _) = tungstenite::client(url, stream).expect("DevTools handshake");
        Self { ws, next_id: 1 }
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        self.ws
            .send(Message::text(
                json!({"id": id, "method": method, "params": params}).to_string(),
            ))
            .unwrap();
        loop {
            let m = self.ws.read().expect("DevTools reply");
            let Ok(text) = m.to_text() else { continue };
            let v: Value = serde_json::from_str(text).unwrap();
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        );
        r["result"]["value"].clone()
    }
}

/// Pixels of `img` inside `rect` (x, y, w, h) within `tol` of `rgb`: count and centroid.
fn find_colour(img: &image::RgbImage, rect: [f64; 4], rgb: [u8; 3], tol: i32) -> (u32, f64, f64) {
    let (mut n, mut sx, mut sy) = (0u32, 0.0, 0.0);
    let x0 = rect[0].max(0.0) as u32;
    let y0 = rect[1].max(0.0) as u32;
    let x1 = ((rect[0] + rect[2]) as u32).min(img.width());
    let y1 = ((rect[1] + rect[3]) as u32).min(img.height());
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y).0;
            if (0..3).all(|c| (i32::from(p[c]) - i32::from(rgb[c])).abs() <= tol) {
                n += 1;
                sx += f64::from(x);
                sy += f64::from(y);
            }
        }
    }
    if n == 0 {
        (0, f64::NAN, f64::NAN)
    } else {
        (n, sx / f64::from(n), sy / f64::from(n))
    }
}

fn rect_of(dt: &mut DevTools, id: &str) -> [f64; 4] {
    let r = dt.eval(&format!(
        "(() => {{ const r = document.getElementById('{id}').getBoundingClientRect(); \
         return [r.x, r.y, r.width, r.height]; }})()"
    ));
    let a = r.as_array().expect("a rect");
    [0, 1, 2, 3].map(|i| a[i].as_f64().unwrap())
}

#[test]
fn the_page_draws_tracks_camera_and_heatmap_in_a_real_browser() {
    let Some(chromium) = chromium_binary() else {
        let required =
            std::env::var_os("CI").is_some() || std::env::var_os("RCMOT_REQUIRE_BROWSER").is_some();
        assert!(
            !required,
            "chromium is required here (CI / RCMOT_REQUIRE_BROWSER set) but not installed: \
             apt-get install -y chromium"
        );
        eprintln!("SKIPPED: chromium not installed (apt-get install -y chromium)");
        return;
    };
    let ns = namespace("viewerpage");
    let _cleanup = CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().unwrap();
    let max_range_m = 40.0;
    {
        let mut publisher = TestPublisher::open(&ns);
        let (mut viewer, addr) = start_viewer(
            &ns,
            dir.path(),
            &["--max-range-m", "40", "--image-fps", "20"],
        );
        let url = format!("http://{addr}/");
        let browser = Browser::start(&chromium, &url, &dir.path().join("profile"));
        let mut dt = DevTools::connect(&browser.page_ws_url(&url));
        // The viewport itself (--window-size includes the window's frame in headless mode).
        dt.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": WINDOW.0, "height": WINDOW.1, "deviceScaleFactor": 1, "mobile": false}),
        );

        // The objects move for a while (so the trails show), then stand still: the checks
        // below look for them at their final positions.
        let mut left = Object {
            id: 1,
            class: ObjectClass::Person,
            x_m: -16.0,
            y_m: 20.0,
        };
        let mut right = Object {
            id: 2,
            class: ObjectClass::Car,
            x_m: 12.0,
            y_m: 4.0,
        };
        let fin = [(-10.0f32, 25.0f32), (12.0f32, 10.0f32)];
        let state = |dt: &mut DevTools| -> Value {
            let v = dt.eval("JSON.stringify(window.rcmotView)");
            serde_json::from_str(v.as_str().unwrap_or("{}")).unwrap()
        };
        let deadline = Instant::now() + LIMIT;
        let mut k = 0u32;
        let mut still_since: Option<u64> = None;
        loop {
            // 0.2 m per frame towards the final position, snapping onto it exactly.
            let towards = |from: f32, to: f32| {
                if (to - from).abs() <= 0.2 {
                    to
                } else {
                    from + 0.2 * (to - from).signum()
                }
            };
            let step = |o: &mut Object, (x, y): (f32, f32)| {
                o.x_m = towards(o.x_m, x);
                o.y_m = towards(o.y_m, y);
            };
            step(&mut left, fin[0]);
            step(&mut right, fin[1]);
            publisher.publish_tracks(&[left, right]);
            publisher.publish_radar(&[left, right]);
            publisher.publish_camera_detections();
            publisher.publish_ra();
            publisher.publish_frame();
            k += 1;
            let arrived = (left.x_m, left.y_m) == fin[0] && (right.x_m, right.y_m) == fin[1];
            if k.is_multiple_of(5) || arrived {
                let v = state(&mut dt);
                let msgs = v["trackMessages"].as_u64().unwrap_or(0);
                if arrived && still_since.is_none() && v["connected"] == true {
                    still_since = Some(msgs);
                }
                // Drawn: several track lists received since the objects stopped, an image
                // and a heatmap.
                if v["tracksDrawn"] == 2
                    && still_since.is_some_and(|s| msgs >= s + 5)
                    && v["images"].as_u64() >= Some(1)
                    && v["heatmaps"].as_u64() >= Some(1)
                {
                    break;
                }
                assert!(
                    Instant::now() < deadline,
                    "the page did not draw everything: {v}"
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // Two animation frames after the last message so the canvases show it.
        dt.eval("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))");
        let bev = rect_of(&mut dt, "bev");
        let cam = rect_of(&mut dt, "cam");
        let ra = rect_of(&mut dt, "ra");
        let shot = dt.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot["data"].as_str().unwrap())
            .unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        std::fs::write(dir.path().join("screenshot.png"), &png).unwrap();
        if let Some(p) = std::env::var_os("RCMOT_VIEWER_SCREENSHOT") {
            std::fs::write(&p, &png).unwrap();
        }
        assert_eq!((img.width(), img.height()), WINDOW, "screenshot size");

        // Bird's-eye view: the page's mapping (sensor at the bottom centre, same scale on
        // both axes, `max_range_m` fitting the canvas).
        let (w, h) = (bev[2].floor(), bev[3].floor());
        let margin = 36.0;
        let lateral = (120f64 / 2.0).to_radians().sin(); // default --fov-deg 120
        let s = ((h - 2.0 * margin) / max_range_m)
            .min((w - 2.0 * margin) / (2.0 * max_range_m * lateral));
        for o in [left, right] {
            let colour = rcmot_viewer::scene::track_color(o.id);
            let (n, cx, cy) = find_colour(&img, bev, colour, 2);
            // The marker is a disc of radius 8 px: ~200 pixels of exactly the track's colour.
            assert!(n >= 100, "track {} colour {colour:?}: {n} pixels", o.id);
            // Where it was drawn last (its newest position; the trail is drawn translucent).
            let want_x = bev[0] + w / 2.0 + f64::from(o.x_m) * s;
            let want_y = bev[1] + h - margin - f64::from(o.y_m) * s;
            assert!(
                (cx - want_x).abs() < 4.0 && (cy - want_y).abs() < 4.0,
                "track {} drawn at ({cx:.1}, {cy:.1}), expected ({want_x:.1}, {want_y:.1})",
                o.id
            );
        }
        // The camera view shows the frame (JPEG: near its colour) and the car's box.
        let (n, _, _) = find_colour(&img, cam, FRAME_RGB, 12);
        assert!(n > 10_000, "camera frame colour: {n} pixels");
        let car = rcmot_viewer::scene::class_color(ObjectClass::Car);
        let (n, bx, _) = find_colour(&img, cam, car, 40);
        assert!(n > 100, "camera box colour: {n} pixels");
        assert!(
            bx < cam[0] + cam[2] / 2.0,
            "the box is in the left half of the image"
        );
        // The heatmap shows the peak at full scale, in its upper half (far range on top).
        let peak = rcmot_viewer::picture::colormap(1.0);
        let (n, _, py) = find_colour(&img, ra, peak, 3);
        assert!(n > 50, "RA peak colour: {n} pixels");
        assert!(py < ra[1] + ra[3] / 2.0, "far range is drawn at the top");

        drop(dt);
        drop(browser);
        let status = viewer.interrupt_and_wait(Duration::from_secs(30));
        assert!(status.success(), "rcmot-viewer exited with {status}");
    }
    assert_no_leftovers(&ns);
}
