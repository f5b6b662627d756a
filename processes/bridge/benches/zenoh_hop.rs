//! Bridge hop on loopback: rig → router → server through the bridge's own Zenoh side
//! ([`Sender`] with its pool, a Zenoh router, [`Receiver`] with its pool), three real Zenoh
//! sessions on 127.0.0.1 in one process. Measures, for fusion track lists of 20 tracks (the
//! wire message of a busy scene: 48 + 15 + 120 + 800 bytes):
//!
//! - latency at 30 Hz and at 1 kHz: queued on the rig side → decoded on the server side
//!   (p50, p99, p99.9, max), the iceoryx2 legs excluded (each ~µs, docs/ipc.md);
//! - throughput: lists of 64 tracks as fast as the sender takes them for 2 s (messages/s, MB/s,
//!   drops at the pool).
//!
//! `cargo bench -p rcmot-bridge --features zenoh --bench zenoh_hop`

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use rcmot_bridge::net::{Receiver, Sender};
use rcmot_bridge::{Message, Pool, max_message_len};
use rcmot_net::wire::{self, Envelope};
use rcmot_net::{Channel, Mode, ZenohSection};
use shm_types::{Track, Tracks, monotonic_ns};

fn list(n: usize, seq: u64) -> Box<Tracks> {
    let mut t = Box::new(Tracks::EMPTY);
    t.frame.seq = seq;
    for i in 0..n {
        t.push(Track {
            id: i as u64,
            x_m: i as f32,
            y_m: 10.0,
            pos_std_m: 0.3,
            state: 1,
            ..Default::default()
        });
    }
    t
}

fn main() {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    drop(l);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let router = rcmot_net::session::open(&ZenohSection {
        mode: Mode::Router,
        listen: vec![endpoint.clone()],
        ..Default::default()
    })
    .unwrap();
    let rig = rcmot_net::session::open(&ZenohSection::client(&endpoint)).unwrap();
    let server = rcmot_net::session::open(&ZenohSection::client(&endpoint)).unwrap();
    let tx_pool = Pool::new(64, max_message_len());
    let rx_pool = Pool::new(256, max_message_len());
    let sender = Sender::start(
        &rig,
        "bench",
        "r1",
        &[Channel::TracksFusion],
        tx_pool.clone(),
        0,
    )
    .unwrap();
    let receiver = Receiver::start(
        &server,
        "bench",
        "r1",
        &[Channel::TracksFusion],
        rx_pool.clone(),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut out = Box::new(Tracks::EMPTY);

    for (label, rate_hz, n) in [("30 Hz", 30.0, 600u64), ("1 kHz", 1000.0, 5000)] {
        let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).unwrap();
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        let mut next = Instant::now();
        let mut lost = 0;
        for seq in 0..n {
            let mut msg = list(20, seq);
            msg.t_update_ns = monotonic_ns();
            let Some(mut buf) = tx_pool.take() else {
                lost += 1;
                continue;
            };
            wire::encode(
                &*msg,
                &Envelope {
                    seq,
                    ..Default::default()
                },
                &mut buf,
            );
            tx_pool.send(Message {
                channel: Channel::TracksFusion,
                bytes: buf,
            });
            match rx_pool.recv(Duration::from_secs(1)) {
                Some(m) => {
                    let t_rx = monotonic_ns();
                    wire::decode(&m.bytes, &mut *out).unwrap();
                    h.record(t_rx - out.t_update_ns).unwrap();
                    rx_pool.give_back(m.bytes);
                }
                None => lost += 1,
            }
            next += period;
            if let Some(d) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        let us = |q: f64| h.value_at_quantile(q) as f64 * 1e-3;
        println!(
            "bridge hop rig -> router -> server, {label}, {} lists of 20 tracks: p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us, lost {lost}",
            h.len(),
            us(0.5),
            us(0.99),
            us(0.999),
            h.max() as f64 * 1e-3
        );
    }

    // Throughput: 64-track lists (2.7 KB on the wire) as fast as the pool takes them.
    let t0 = Instant::now();
    let (mut offered, mut dropped, mut got, mut bytes) = (0u64, 0u64, 0u64, 0u64);
    let sample = list(64, 0);
    while t0.elapsed() < Duration::from_secs(2) {
        offered += 1;
        match tx_pool.take() {
            Some(mut buf) => {
                wire::encode(&*sample, &Envelope::default(), &mut buf);
                tx_pool.send(Message {
                    channel: Channel::TracksFusion,
                    bytes: buf,
                });
            }
            None => dropped += 1,
        }
        while let Some(m) = rx_pool.recv(Duration::ZERO) {
            got += 1;
            bytes += m.bytes.len() as u64;
            rx_pool.give_back(m.bytes);
        }
    }
    let deadline = Instant::now() + Duration::from_secs(1);
    while Instant::now() < deadline {
        if let Some(m) = rx_pool.recv(Duration::from_millis(50)) {
            got += 1;
            bytes += m.bytes.len() as u64;
            rx_pool.give_back(m.bytes);
        }
    }
    let s = 2.0;
    println!(
        "throughput, 64-track lists ({} B): offered {:.0}/s, dropped at the rig pool {:.0}/s, received {:.0}/s = {:.1} MB/s, receiver-side drops {}",
        wire::ENVELOPE_LEN + 15 + size_of::<Tracks>(),
        offered as f64 / s,
        dropped as f64 / s,
        got as f64 / s,
        bytes as f64 / s / 1e6,
        receiver.dropped.load(std::sync::atomic::Ordering::Relaxed)
    );
    drop(receiver);
    sender.stop();
    drop((rig, server, router));
}
