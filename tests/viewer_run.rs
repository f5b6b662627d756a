//! `rcmot run --view`: the supervisor starts `rcmot-viewer` as one more process of the run (in
//! the run's namespace, on the given address) and prints its URL; the viewer streams the tracks
//! the run's producer (`rcmot-misbehave --tracks-hz 30`) publishes; SIGINT ends both cleanly.
//!
//! Needs the binaries: `cargo build --release --workspace --bins`.

mod common;
mod viewer_common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::{CleanupOnDrop, assert_no_leftovers, bin, namespace, wait_until};
use serde_json::Value;
use tungstenite::Message;
use viewer_common::{ws_connect, ws_read};

const LIMIT: Duration = Duration::from_secs(60);

#[test]
fn run_view_starts_the_viewer_with_the_pipeline_and_prints_its_url() {
    let ns = namespace("viewerrun");
    let _cleanup = CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let pipeline = dir.path().join("p.toml");
    std::fs::write(
        &pipeline,
        format!(
            "[run]\nduration_s = 0\nnamespace = \"{ns}\"\noutput_dir = \"{}\"\n\
             sim_start_delay_ms = 100\nstatus_period_ms = 500\nshutdown_grace_ms = 2000\n\
             [[process]]\nname = \"producer\"\nbinary = \"rcmot-misbehave\"\n\
             args = [\"--name\", \"producer\", \"--tracks-hz\", \"30\"]\n",
            out.display()
        ),
    )
    .unwrap();
    // A port free a moment ago (the viewer needs a fixed one for the printed URL).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let listen = format!("127.0.0.1:{port}");
    let child = Command::new(bin("rcmot"))
        .args([
            "run",
            pipeline.to_str().unwrap(),
            "--status",
            "off",
            "--view",
        ])
        .args(["--view-listen", &listen])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rcmot");
    let pid = child.id() as i32;
    let mut guard = KillOnDrop(Some(child));

    let mut ws = wait_until(LIMIT, "the viewer to accept connections", || {
        std::net::TcpStream::connect(&listen).ok()?;
        Some(ws_connect(&format!("ws://{listen}/"), Some("foxglove.websocket.v1")).0)
    });
    let info = wait_until(LIMIT, "serverInfo", || ws_read(&mut ws));
    let info: Value = serde_json::from_str(info.to_text().unwrap()).unwrap();
    assert_eq!(
        info["metadata"]["namespace"],
        ns.as_str(),
        "the run's namespace"
    );
    let adv = wait_until(LIMIT, "advertise", || ws_read(&mut ws));
    let adv: Value = serde_json::from_str(adv.to_text().unwrap()).unwrap();
    let ch = adv["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/tracks/fusion")
        .unwrap()["id"]
        .as_u64()
        .unwrap();
    ws.send(Message::text(format!(
        r#"{{"op":"subscribe","subscriptions":[{{"id":1,"channelId":{ch}}}]}}"#
    )))
    .unwrap();
    let scene: Value = wait_until(LIMIT, "the producer's tracks through the viewer", || {
        let Message::Binary(b) = ws_read(&mut ws)? else {
            return None;
        };
        serde_json::from_slice(&b[13..]).ok()
    });
    assert!(
        !scene["entities"].as_array().unwrap().is_empty(),
        "the producer's tracks: {scene}"
    );
    drop(ws);

    // SAFETY: kill(2) on the rcmot child this test spawned and has not reaped yet.
    unsafe {
        libc::kill(pid, libc::SIGINT);
    }
    let child = guard.0.take().unwrap();
    let finished = wait_bounded(child);
    assert!(finished.0.success(), "rcmot run failed:\n{}", finished.2);
    assert!(
        finished.1.contains(&format!("live view: http://{listen}/")),
        "the URL is printed: {}",
        finished.1
    );
    let run: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let viewer = run["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "viewer")
        .expect("the viewer in the run report");
    assert_eq!(viewer["restarts"], 0, "{viewer:#}");
    assert_no_leftovers(&ns);
}

/// Kills the child if the test panics before it exits.
struct KillOnDrop(Option<std::process::Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits (bounded) for `child`, draining its pipes; (status, stdout, stderr).
fn wait_bounded(mut child: std::process::Child) -> (std::process::ExitStatus, String, String) {
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut s);
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    let mut guard = KillOnDrop(Some(child));
    let status = wait_until(LIMIT, "rcmot run to exit after SIGINT", || {
        guard.0.as_mut().unwrap().try_wait().ok().flatten()
    });
    guard.0 = None;
    (status, t_out.join().unwrap(), t_err.join().unwrap())
}
