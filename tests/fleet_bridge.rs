//! `rcmot-bridge` and `rcmot-fleet` as real processes over real Zenoh sessions on 127.0.0.1
//! (feature `zenoh`; docs/fleet.md). Each test starts its own router on a free port, uses its
//! own iceoryx2 namespaces, and plays the rig's tracker itself (a real iceoryx2 publisher of
//! `tracks/fusion`), so what crosses the network is known exactly.
//!
//! Build the binaries first: `cargo build --release --workspace --bins --features
//! rcmot-camera-ingest/gstreamer,rcmot-workspace/zenoh` (tools/test.sh does).

mod common;
mod fleet_support;

use std::time::{Duration, Instant};

use common::{CleanupOnDrop, assert_no_leftovers, namespace, wait_until};
use fleet_support::*;
use rcmot_ipc::{IpcNode, ValuePublisher, ValueSubscriber};
use rcmot_net::wire;
use shm_types::{
    FrameHeader, ServiceSizing, SiteTracks, Stage, Track, Tracks, monotonic_ns,
    service_names as names,
};
use zenoh::Wait;

const LIMIT: Duration = Duration::from_secs(30);

/// A track list with `n` tracks whose content depends on `seq`.
fn list(seq: u64, n: usize) -> Box<Tracks> {
    let mut t = Box::new(Tracks::EMPTY);
    let now = monotonic_ns();
    t.frame = FrameHeader {
        seq,
        t_capture_ns: now - 10_000_000,
        ..Default::default()
    };
    t.frame.stamp(Stage::Track, now);
    t.t_update_ns = now - 10_000_000;
    for i in 0..n {
        t.push(Track {
            id: 100 + i as u64,
            x_m: seq as f32 * 0.01 + i as f32,
            y_m: 10.0 + i as f32,
            vx_mps: 1.0,
            pos_std_m: 0.3,
            hits: seq as u32,
            class: 3,
            state: 1,
            ..Default::default()
        });
    }
    t
}

/// Publishes lists of `tracks` tracks (seq 0, 1, ...) until one reaches `consumer`, the path
/// being up; returns the next seq.
fn path_up(
    tracker: &ValuePublisher<Tracks>,
    consumer: &ValueSubscriber<Tracks>,
    what: &str,
    tracks: usize,
) -> u64 {
    let mut seq = 0u64;
    wait_until(LIMIT, what, || {
        tracker.publish_copy(&list(seq, tracks)).unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(30));
        let mut got = false;
        while let Ok(Some(_)) = consumer.receive() {
            got = true;
        }
        got.then_some(())
    });
    seq
}

/// Publishes `n` lists at 30 Hz from seq `first` (list k with (k · `stride`) mod 65 tracks),
/// waits up to 3 s for the stragglers, asserts that every list that arrived equals what was
/// sent and returns how many arrived.
fn send_and_compare(
    tracker: &ValuePublisher<Tracks>,
    consumer: &ValueSubscriber<Tracks>,
    first: u64,
    n: u64,
    stride: usize,
) -> usize {
    let mut sent = std::collections::BTreeMap::new();
    let mut received = std::collections::BTreeMap::new();
    for k in 0..n {
        let l = list(first + k, (k as usize * stride) % 65);
        tracker.publish_copy(&l).unwrap();
        sent.insert(first + k, l);
        std::thread::sleep(Duration::from_millis(33));
        while let Ok(Some(s)) = consumer.receive() {
            received.insert(s.frame.seq, Box::new(*s));
        }
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline && received.range(first..).count() < sent.len() {
        while let Ok(Some(s)) = consumer.receive() {
            received.insert(s.frame.seq, Box::new(*s));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for (s, got) in received.range(first..) {
        assert_eq!(**got, *sent[s], "list {s} changed on the way");
    }
    received.range(first..).count()
}

fn stop_all(procs: &mut [&mut Logged]) {
    for p in procs.iter_mut() {
        let s = p.stop(Duration::from_secs(10));
        assert!(
            s.success(),
            "{} exited with {s}; log:\n{}",
            p.name,
            p.log_text()
        );
    }
}

/// Rig → router → server: every track list arrives unchanged in the server's iceoryx2
/// namespace; a message of another type version is refused naming both versions; a truncated
/// one is refused; the rig's health summary arrives on Zenoh.
#[test]
fn export_import_round_trip_refuses_other_versions() {
    let (ns_rig, ns_srv) = (namespace("brig"), namespace("bsrv"));
    let _c1 = CleanupOnDrop::new(&ns_rig);
    let _c2 = CleanupOnDrop::new(&ns_srv);
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let site = "s1";
    let mut router = Logged::spawn(
        dir.path(),
        "router",
        "rcmot-bridge",
        &[
            "--config",
            router_config(dir.path(), "router.toml", port)
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    let mut import = Logged::spawn(
        dir.path(),
        "import",
        "rcmot-bridge",
        &[
            "--config",
            import_config(dir.path(), site, "r1", port)
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    let mut export = Logged::spawn(
        dir.path(),
        "export",
        "rcmot-bridge",
        &[
            "--config",
            export_config(dir.path(), site, "r1", port, "")
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_rig,
        ],
    );

    let rig_node = IpcNode::new("test-tracker", &ns_rig).unwrap();
    let tracker: ValuePublisher<Tracks> =
        ValuePublisher::open(&rig_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    let srv_node = IpcNode::new("test-consumer", &ns_srv).unwrap();
    let consumer = wait_until(LIMIT, "the import bridge's tracks/fusion service", || {
        ValueSubscriber::<Tracks>::open(&srv_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
            .ok()
    });

    // Until the path is up (bridges connect to the router), lists are published and lost.
    let mut seq = path_up(
        &tracker,
        &consumer,
        "the first list through rig → router → server",
        3,
    );

    // 200 lists at 30 Hz with 0..=64 tracks each: every one arrives equal to what was sent.
    let arrived = send_and_compare(&tracker, &consumer, seq, 200, 7);
    assert!(arrived >= 195, "{arrived} of 200 lists arrived");

    // Forged messages on the rig's key: type version 2, and a truncated v1.
    let session = rcmot_net::session::open(&rcmot_net::ZenohSection::client(&format!(
        "tcp/127.0.0.1:{port}"
    )))
    .unwrap();
    let key = rcmot_net::keys::rig_key(site, "r1", rcmot_net::Channel::TracksFusion);
    let mut buf = Vec::new();
    wire::encode(&*list(1_000_000, 2), &wire::Envelope::default(), &mut buf);
    let name_at = wire::ENVELOPE_LEN + "rcmot.Tracks.v".len();
    let mut v2 = buf.clone();
    v2[name_at] = b'2';
    let truncated = buf[..buf.len() - 10].to_vec();
    let mut wire_v9 = buf.clone();
    wire_v9[4] = 9;
    for m in [&v2, &truncated, &wire_v9] {
        session.put(&key, m.as_slice()).wait().unwrap();
    }
    wait_until(LIMIT, "the import bridge to refuse the v2 message", || {
        import
            .log_text()
            .contains("message type rcmot.Tracks.v2 received, this build reads rcmot.Tracks.v1")
            .then_some(())
    });
    std::thread::sleep(Duration::from_millis(300));
    while let Ok(Some(s)) = consumer.receive() {
        assert_ne!(
            s.frame.seq, 1_000_000,
            "a refused message reached the local service"
        );
    }

    // The health channel: the rig's counters.
    let health = session
        .declare_subscriber(rcmot_net::keys::rig_key(
            site,
            "r1",
            rcmot_net::Channel::Health,
        ))
        .wait()
        .unwrap();
    let h = wait_until(LIMIT, "a health report", || {
        tracker.publish_copy(&list(seq, 1)).unwrap();
        seq += 1;
        health
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()
    });
    let h = rcmot_net::health::RigHealth::parse(&h.payload().to_bytes()).unwrap();
    assert_eq!((h.site.as_str(), h.rig.as_str()), (site, "r1"));
    let c = &h.channels[0];
    assert_eq!(c.channel, "tracks/fusion");
    assert!(c.received >= 200 && c.published >= 195, "{c:?}");
    assert!(h.tracks_e2e_ms.is_some(), "{h:?}");
    drop(health);
    drop(session);

    stop_all(&mut [&mut export, &mut import]);
    let ilog = import.log_text();
    assert!(ilog.contains("import bridge stopped"), "{ilog}");
    router.stop(Duration::from_secs(10));
    drop((tracker, consumer, rig_node, srv_node));
    assert_no_leftovers(&ns_rig);
    assert_no_leftovers(&ns_srv);
}

/// A queue of one sample and a burst of lists: the bridge drops (and counts) what does not
/// fit instead of making the tracker wait; every list is either published or counted dropped.
#[test]
fn a_full_queue_drops_and_counts_never_waits() {
    let ns_rig = namespace("bdrop");
    let _c = CleanupOnDrop::new(&ns_rig);
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let mut router = Logged::spawn(
        dir.path(),
        "router",
        "rcmot-bridge",
        &[
            "--config",
            router_config(dir.path(), "router.toml", port)
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_rig,
        ],
    );
    let cfg = export_config(dir.path(), "s2", "r1", port, "queue_samples = 1");
    let mut export = Logged::spawn(
        dir.path(),
        "export",
        "rcmot-bridge",
        &["--config", cfg.to_str().unwrap(), "--namespace", &ns_rig],
    );
    let node = IpcNode::new("test-tracker", &ns_rig).unwrap();
    let tracker: ValuePublisher<Tracks> =
        ValuePublisher::open(&node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    let session = rcmot_net::session::open(&rcmot_net::ZenohSection::client(&format!(
        "tcp/127.0.0.1:{port}"
    )))
    .unwrap();
    let health = session
        .declare_subscriber(rcmot_net::keys::rig_key(
            "s2",
            "r1",
            rcmot_net::Channel::Health,
        ))
        .wait()
        .unwrap();
    // The bridge is subscribed once its health arrives.
    wait_until(LIMIT, "the bridge's first health report", || {
        health
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()
    });
    let mut sent = 0u64;
    for burst in 0..20u64 {
        for k in 0..6u64 {
            // Six lists back to back: the pool of one buffer cannot take them all before the
            // Zenoh thread frees it. Fewer than the bridge's iceoryx2 subscriber queue holds (8),
            // so a bridge slowed down by a loaded machine still receives every one: a burst of
            // 8 left no slack, and one list still queued from the burst before was overwritten
            // there (iceoryx2's safe overflow), so `received` never reached `sent`.
            tracker.publish_copy(&list(burst * 6 + k, 64)).unwrap();
            sent += 1;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let h = wait_until(LIMIT, "a health report counting every list", || {
        let s = health
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()?;
        let h = rcmot_net::health::RigHealth::parse(&s.payload().to_bytes()).ok()?;
        let c = h.channels[0].clone();
        (c.received == sent && c.published + c.dropped_queue == sent).then_some(c)
    });
    assert!(
        h.dropped_queue > 0,
        "the burst must overflow a queue of one: {h:?}"
    );
    assert!(h.published > 0, "{h:?}");
    drop(health);
    drop(session);
    stop_all(&mut [&mut export]);
    router.stop(Duration::from_secs(10));
    drop((tracker, node));
    assert_no_leftovers(&ns_rig);
}

/// Peer mode, no router: the rig's export bridge listens as a Zenoh peer, the server's import
/// bridge connects to it as a peer; every list arrives unchanged in the server's namespace.
/// A peer that listens on a port already taken fails at start naming the endpoint.
#[test]
fn peer_mode_without_a_router() {
    let (ns_rig, ns_srv) = (namespace("bpeer-rig"), namespace("bpeer-srv"));
    let ns_clash = namespace("bpeer-clash");
    let _c1 = CleanupOnDrop::new(&ns_rig);
    let _c2 = CleanupOnDrop::new(&ns_srv);
    let _c3 = CleanupOnDrop::new(&ns_clash);
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let peer = |listen: &str, connect: &str| {
        format!(
            "[zenoh]\nmode = \"peer\"\nlisten = [{listen}]\nconnect = [{connect}]\nconnect_timeout_ms = 10000\nreconnect_max_ms = 300\n"
        )
    };
    let endpoint = format!("\"tcp/127.0.0.1:{port}\"");
    let export_cfg = write(
        dir.path(),
        "export-peer.toml",
        &format!(
            "[bridge]\ndirection = \"export\"\nsite = \"sp\"\nrig = \"r1\"\nchannels = [\"tracks/fusion\"]\n{}",
            peer(&endpoint, "")
        ),
    );
    let import_cfg = write(
        dir.path(),
        "import-peer.toml",
        &format!(
            "[bridge]\ndirection = \"import\"\nsite = \"sp\"\nrig = \"r1\"\nchannels = [\"tracks/fusion\"]\n{}",
            peer("", &endpoint)
        ),
    );
    let mut export = Logged::spawn(
        dir.path(),
        "export",
        "rcmot-bridge",
        &[
            "--config",
            export_cfg.to_str().unwrap(),
            "--namespace",
            &ns_rig,
        ],
    );
    let rig_node = IpcNode::new("test-tracker", &ns_rig).unwrap();
    let tracker: ValuePublisher<Tracks> =
        ValuePublisher::open(&rig_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    // The exporter listens once it has subscribed to the tracker's service.
    wait_until(LIMIT, "the export peer to listen", || {
        std::net::TcpStream::connect(("127.0.0.1", port))
            .ok()
            .map(drop)
    });

    // A second peer on the same listen port: refused at start, naming the endpoint.
    let mut clash = Logged::spawn(
        dir.path(),
        "clash",
        "rcmot-bridge",
        &[
            "--config",
            export_cfg.to_str().unwrap(),
            "--namespace",
            &ns_clash,
        ],
    );
    let status = wait_until(LIMIT, "the clashing peer to exit", || clash.exited());
    assert!(
        !status.success(),
        "a second listener on the same port started"
    );
    let log = clash.log_text();
    assert!(log.contains(&format!("127.0.0.1:{port}")), "{log}");

    let mut import = Logged::spawn(
        dir.path(),
        "import",
        "rcmot-bridge",
        &[
            "--config",
            import_cfg.to_str().unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    let srv_node = IpcNode::new("test-consumer", &ns_srv).unwrap();
    let consumer = wait_until(LIMIT, "the import bridge's tracks/fusion service", || {
        ValueSubscriber::<Tracks>::open(&srv_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
            .ok()
    });
    let first = path_up(&tracker, &consumer, "the first list peer → peer", 2);
    let arrived = send_and_compare(&tracker, &consumer, first, 100, 11);
    assert!(arrived >= 97, "{arrived} of 100 lists arrived peer to peer");
    stop_all(&mut [&mut import, &mut export]);
    drop((tracker, consumer, rig_node, srv_node));
    assert_no_leftovers(&ns_rig);
    assert_no_leftovers(&ns_srv);
    assert_no_leftovers(&ns_clash);
}

/// A CA and a server certificate for 127.0.0.1 / localhost, as PEM files in `dir`.
fn certificates(
    dir: &std::path::Path,
) -> (std::path::PathBuf, std::path::PathBuf, std::path::PathBuf) {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(rcgen::DnType::CommonName, "rcmot test CA");
    let ca = CertifiedIssuer::self_signed(ca_params, KeyPair::generate().unwrap()).unwrap();
    let key = KeyPair::generate().unwrap();
    let mut params =
        CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()]).unwrap();
    params
        .distinguished_name
        .push(rcgen::DnType::CommonName, "rcmot-router");
    let cert = params.signed_by(&key, &ca).unwrap();
    let ca_pem = write(dir, "ca.pem", &ca.pem());
    let cert_pem = write(dir, "router.pem", &cert.pem());
    let key_pem = write(dir, "router-key.pem", &key.serialize_pem());
    (ca_pem, cert_pem, key_pem)
}

/// TLS, user/password authentication and access control (docs/fleet.md, "Security"): the
/// router listens on TLS only and knows two users; `rig` may only publish under `rcmot/**`,
/// `server` may only subscribe. A server with its credentials receives the rig's tracks; a
/// client without credentials cannot open a session; a client with the rig's credentials
/// cannot subscribe (nothing reaches its namespace); plain TCP to the TLS port gets nowhere.
#[test]
fn tls_credentials_and_access_control() {
    let (ns_rig, ns_ok, ns_rigcreds) = (namespace("srig"), namespace("sok"), namespace("sdeny"));
    let _c1 = CleanupOnDrop::new(&ns_rig);
    let _c2 = CleanupOnDrop::new(&ns_ok);
    let _c3 = CleanupOnDrop::new(&ns_rigcreds);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (ca, cert, key) = certificates(d);
    let users = write(d, "users.txt", "rig:rig-secret\nserver:server-secret\n");
    let rig_pw = write(d, "rig.pw", "rig-secret\n");
    let srv_pw = write(d, "server.pw", "server-secret\n");
    let acl = write(
        d,
        "acl.json5",
        r#"{
  enabled: true,
  default_permission: "deny",
  rules: [
    { id: "publish", messages: ["put"], flows: ["ingress"], permission: "allow", key_exprs: ["rcmot/**"] },
    { id: "subscribe", messages: ["declare_subscriber"], flows: ["ingress"], permission: "allow", key_exprs: ["rcmot/**"] },
    { id: "deliver", messages: ["put"], flows: ["egress"], permission: "allow", key_exprs: ["rcmot/**"] },
    { id: "interest", messages: ["declare_subscriber"], flows: ["egress"], permission: "allow", key_exprs: ["rcmot/**"] },
  ],
  subjects: [
    { id: "rigs", usernames: ["rig"] },
    { id: "servers", usernames: ["server"] },
  ],
  policies: [
    { rules: ["publish", "interest"], subjects: ["rigs"] },
    { rules: ["subscribe", "deliver"], subjects: ["servers"] },
  ],
}"#,
    );
    let port = free_port();
    let p = |x: &std::path::Path| x.display().to_string();
    let router_cfg = write(
        d,
        "router.toml",
        &format!(
            "[bridge]\ndirection = \"router\"\n[zenoh]\nmode = \"router\"\nlisten = [\"tls/127.0.0.1:{port}\"]\ntls_listen_certificate = \"{}\"\ntls_listen_private_key = \"{}\"\nusers_file = \"{}\"\nacl_file = \"{}\"\n",
            p(&cert),
            p(&key),
            p(&users),
            p(&acl)
        ),
    );
    let zen = |user: Option<(&str, &std::path::Path)>| {
        let mut z = format!(
            "[zenoh]\nmode = \"client\"\nconnect = [\"tls/localhost:{port}\"]\ntls_root_ca = \"{}\"\nconnect_timeout_ms = 3000\n",
            p(&ca)
        );
        if let Some((u, pw)) = user {
            z.push_str(&format!("user = \"{u}\"\npassword_file = \"{}\"\n", p(pw)));
        }
        z
    };
    let bridge = |name: &str, dir_: &str, user: Option<(&str, &std::path::Path)>| {
        write(
            d,
            name,
            &format!(
                "[bridge]\ndirection = \"{dir_}\"\nsite = \"sec\"\nrig = \"r1\"\nchannels = [\"tracks/fusion\"]\n{}",
                zen(user)
            ),
        )
    };
    let mut router = Logged::spawn(
        d,
        "router",
        "rcmot-bridge",
        &[
            "--config",
            router_cfg.to_str().unwrap(),
            "--namespace",
            &ns_ok,
        ],
    );
    let mut export = Logged::spawn(
        d,
        "export",
        "rcmot-bridge",
        &[
            "--config",
            bridge("e.toml", "export", Some(("rig", &rig_pw)))
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_rig,
        ],
    );
    let mut import_ok = Logged::spawn(
        d,
        "import-ok",
        "rcmot-bridge",
        &[
            "--config",
            bridge("i.toml", "import", Some(("server", &srv_pw)))
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_ok,
        ],
    );
    let mut import_rigcreds = Logged::spawn(
        d,
        "import-rigcreds",
        "rcmot-bridge",
        &[
            "--config",
            bridge("ir.toml", "import", Some(("rig", &rig_pw)))
                .to_str()
                .unwrap(),
            "--namespace",
            &ns_rigcreds,
        ],
    );
    let mut import_anon = Logged::spawn(
        d,
        "import-anon",
        "rcmot-bridge",
        &[
            "--config",
            bridge("ia.toml", "import", None).to_str().unwrap(),
            "--namespace",
            &namespace("sanon"),
        ],
    );
    let plain = write(
        d,
        "plain.toml",
        &format!(
            "[bridge]\ndirection = \"import\"\nsite = \"sec\"\nrig = \"r1\"\nchannels = [\"tracks/fusion\"]\n[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\nconnect_timeout_ms = 3000\n"
        ),
    );
    let mut import_plain = Logged::spawn(
        d,
        "import-plain",
        "rcmot-bridge",
        &[
            "--config",
            plain.to_str().unwrap(),
            "--namespace",
            &namespace("splain"),
        ],
    );

    let rig_node = IpcNode::new("test-tracker", &ns_rig).unwrap();
    let tracker: ValuePublisher<Tracks> =
        ValuePublisher::open(&rig_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    let ok_node = IpcNode::new("test-consumer", &ns_ok).unwrap();
    let ok_sub = wait_until(LIMIT, "the authorised importer's service", || {
        ValueSubscriber::<Tracks>::open(&ok_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS).ok()
    });
    let deny_node = IpcNode::new("test-consumer", &ns_rigcreds).unwrap();
    let deny_sub = wait_until(LIMIT, "the rig-credentials importer's service", || {
        ValueSubscriber::<Tracks>::open(&deny_node, names::TRACKS_FUSION, &ServiceSizing::TRACKS)
            .ok()
    });
    let mut seq = 0;
    let mut ok_count = 0;
    let mut denied_count = 0;
    let deadline = Instant::now() + LIMIT;
    while ok_count < 60 && Instant::now() < deadline {
        tracker.publish_copy(&list(seq, 2)).unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(30));
        while let Ok(Some(_)) = ok_sub.receive() {
            ok_count += 1;
        }
        while let Ok(Some(_)) = deny_sub.receive() {
            denied_count += 1;
        }
    }
    assert!(
        ok_count >= 60,
        "the authorised server received {ok_count} lists; router log:\n{}",
        router.log_text()
    );
    assert_eq!(
        denied_count, 0,
        "a client without subscribe permission received data"
    );
    // No credentials, and plain TCP on the TLS port: no session at all.
    for p in [&mut import_anon, &mut import_plain] {
        let name = p.name.clone();
        let status = wait_until(LIMIT, &format!("{name} to give up"), || p.exited());
        assert!(!status.success(), "{name} should fail to open a session");
        assert!(
            p.log_text().contains("opening the zenoh session"),
            "{name}: {}",
            p.log_text()
        );
    }
    stop_all(&mut [&mut export, &mut import_ok, &mut import_rigcreds]);
    router.stop(Duration::from_secs(10));
    drop((tracker, ok_sub, deny_sub, rig_node, ok_node, deny_node));
    for ns in [
        &ns_rig,
        &ns_ok,
        &ns_rigcreds,
        &namespace("sanon"),
        &namespace("splain"),
    ] {
        assert_no_leftovers(ns);
    }
}

/// Two rigs report the same object; rig b's bridge stamps with a clock 3 s ahead. The fleet
/// flags rig b (status file, `rigs_clock_suspect`), not rig a, and still fuses the object by
/// aligning b's lists by arrival time.
#[test]
fn a_rig_with_a_wrong_clock_is_detected_and_reported() {
    let (ns_a, ns_b, ns_srv) = (namespace("ca"), namespace("cb"), namespace("csrv"));
    let _c1 = CleanupOnDrop::new(&ns_a);
    let _c2 = CleanupOnDrop::new(&ns_b);
    let _c3 = CleanupOnDrop::new(&ns_srv);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let port = free_port();
    let site = "clk";
    let mut router = Logged::spawn(
        d,
        "router",
        "rcmot-bridge",
        &[
            "--config",
            router_config(d, "router.toml", port).to_str().unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    // Rig a at the origin looking north; rig b at (20, 0) looking north as well.
    let fleet_cfg = fleet_config(
        d,
        site,
        port,
        &[("a", 0.0, 0.0, 0.0), ("b", 20.0, 0.0, 0.0)],
    );
    let mut fleet = Logged::spawn(
        d,
        "fleet",
        "rcmot-fleet",
        &[
            "--config",
            fleet_cfg.to_str().unwrap(),
            "--namespace",
            &ns_srv,
        ],
    );
    let mut ea = Logged::spawn(
        d,
        "export-a",
        "rcmot-bridge",
        &[
            "--config",
            export_config(d, site, "a", port, "").to_str().unwrap(),
            "--namespace",
            &ns_a,
        ],
    );
    let eb_cfg = write(
        d,
        "export-b-skewed.toml",
        &std::fs::read_to_string(export_config(d, site, "b", port, "clock_offset_ms = 3000"))
            .unwrap(),
    );
    let mut eb = Logged::spawn(
        d,
        "export-b",
        "rcmot-bridge",
        &["--config", eb_cfg.to_str().unwrap(), "--namespace", &ns_b],
    );
    let na = IpcNode::new("test-tracker", &ns_a).unwrap();
    let nb = IpcNode::new("test-tracker", &ns_b).unwrap();
    let ta: ValuePublisher<Tracks> =
        ValuePublisher::open(&na, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    let tb: ValuePublisher<Tracks> =
        ValuePublisher::open(&nb, names::TRACKS_FUSION, &ServiceSizing::TRACKS).unwrap();
    let ns_node = IpcNode::new("test-consumer", &ns_srv).unwrap();
    let site_sub = wait_until(LIMIT, "the fleet's site/tracks service", || {
        ValueSubscriber::<SiteTracks>::open(
            &ns_node,
            names::SITE_TRACKS,
            &ServiceSizing::SITE_TRACKS,
        )
        .ok()
    });
    // One object at site (10, 15) moving east at 1 m/s: x = 10 in rig a, x = -10 in rig b.
    let t0 = monotonic_ns();
    let object = |seq: u64, x_rig: f32| {
        let mut l = list(seq, 0);
        let now = monotonic_ns();
        l.t_update_ns = now;
        let dt = (now - t0) as f32 * 1e-9;
        l.push(Track {
            id: 7,
            x_m: x_rig + dt,
            y_m: 15.0,
            vx_mps: 1.0,
            pos_std_m: 0.3,
            class: 3,
            state: 1,
            ..Default::default()
        });
        l
    };
    let mut seq = 0;
    let last = wait_until(
        Duration::from_secs(40),
        "the fleet to flag rig b and fuse the object",
        || {
            ta.publish_copy(&object(seq, 10.0)).unwrap();
            tb.publish_copy(&object(seq, -10.0)).unwrap();
            seq += 1;
            std::thread::sleep(Duration::from_millis(33));
            let mut last = None;
            while let Ok(Some(s)) = site_sub.receive() {
                last = Some(Box::new(*s));
            }
            let s = last?;
            (s.rigs_clock_suspect == 0b10 && s.count == 1 && s.tracks[0].rig_count == 2)
                .then_some(s)
        },
    );
    assert_eq!(last.rigs_live, 0b11);
    let status = wait_until(LIMIT, "the status file to report rig b", || {
        let s = fleet_status(d)?;
        (s["rigs"][1]["clock_suspect"] == true).then_some(s)
    });
    assert_eq!(status["rigs"][0]["clock_suspect"], false, "{status}");
    let age_b = status["rigs"][1]["median_age_ms"].as_f64().unwrap();
    assert!(
        (-3200.0..-2800.0).contains(&age_b),
        "rig b's stamps are 3 s ahead: {age_b}"
    );
    assert!(
        fleet.log_text().contains("clock offset suspected"),
        "{}",
        fleet.log_text()
    );
    stop_all(&mut [&mut ea, &mut eb, &mut fleet]);
    router.stop(Duration::from_secs(10));
    drop((ta, tb, site_sub, na, nb, ns_node));
    for ns in [&ns_a, &ns_b, &ns_srv] {
        assert_no_leftovers(ns);
    }
}

/// Bad configs are refused at start with the file and field named, never a panic.
#[test]
fn bad_configs_name_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "rcmot-bridge",
            "[bridge]\nsite = \"s\"\nrig = \"r\"\nchannels = [\"adc\"]\n[zenoh]\nconnect = [\"tcp/127.0.0.1:1\"]\n",
            "bridge.channels[0]",
        ),
        (
            "rcmot-bridge",
            "[bridge]\nsite = \"s\"\nrig = \"r\"\n[zenoh]\nconnect = [\"quic/127.0.0.1:1\"]\n",
            "zenoh.connect[0]",
        ),
        ("rcmot-bridge", "[bridge\n", "bad.toml:1"),
        (
            "rcmot-fleet",
            "rigs = []\n[fleet]\nsite = \"s\"\n[zenoh]\nconnect = [\"tcp/127.0.0.1:1\"]\n",
            "rigs: 1 to 32",
        ),
    ];
    for (binary, text, expect) in cases {
        let p = write(dir.path(), "bad.toml", text);
        let out = std::process::Command::new(common::bin(binary))
            .args([
                "--config",
                p.to_str().unwrap(),
                "--namespace",
                &namespace("bad"),
            ])
            .output()
            .unwrap();
        let err = strip_ansi(&String::from_utf8_lossy(&out.stderr));
        assert_eq!(out.status.code(), Some(1), "{binary}: {err}");
        assert!(
            err.contains(expect) && err.contains("bad.toml"),
            "{binary}: expected {expect:?} in {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}
