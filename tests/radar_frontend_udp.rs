//! Radar front end over real loopback UDP sockets (ephemeral ports, no IPC):
//! - DCA1000 packets with injected loss, reordering and duplicates reach a `UdpSource`; lost
//!   bytes are zero-filled and counted, later data is never shifted;
//! - hostile traffic (random datagrams from the DCA1000's address, a byte count 1000 frames
//!   ahead, a packet 3 frames late, a whole stream from a foreign address) is rejected and
//!   counted, never published; a real DCA1000 restart is still followed;
//! - the real `rcmot-radar-ingest` process over UDP puts incomplete frames, missing bytes and
//!   rejected datagrams into its telemetry counters;
//! - `rcmot dca1000-replay` streams a capture that a `UdpSource` reassembles bit-exactly;
//! - `rcmot fft` writes `.npy` RAD tensors identical to `RadFft` run in-process.
//!
//! The CLI tests need `cargo build --workspace --bins` first (see tests/common).

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::BinWriter;
use rcmot_radar::udp::{MAX_PACKET_BYTES, Packetizer, encode_packet};
use rcmot_radar_fft::{FftOptions, RadFft};
use rcmot_radar_ingest::{AdcSource, UdpSource, UdpSourceConfig};
use shm_types::{C32, CI16, FrameHeader};

use common::{CleanupOnDrop, Proc, assert_no_leftovers, namespace, wait_until};
use rcmot_ipc::{IpcNode, TelemetrySubscriber};

mod common;

/// 16 samples, 8 loops, 3 TX, 4 RX: 1536 samples = 6144 bytes per frame, 20 ms period.
const CFG: &str = "channelCfg 15 7 0\nadcCfg 2 1\n\
    profileCfg 0 77 7 6 35 0 0 30 1 16 10000 0 0 30\n\
    chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nchirpCfg 2 2 0 0 0 0 0 2\n\
    frameCfg 0 2 8 0 20 1 0\n";

fn cfg() -> RadarConfig {
    RadarConfig::parse(CFG, "frontend.cfg").expect("test cfg")
}

fn frames(cfg: &RadarConfig, n: usize) -> Vec<Vec<CI16>> {
    (0..n)
        .map(|f| {
            (0..cfg.adc_frame_len())
                .map(|i| CI16 {
                    // never zero, so a zero-filled sample is recognisable
                    re: ((i * 7 + f * 131) % 2000) as i16 + 1,
                    im: -(((i * 3 + f * 17) % 1500) as i16) - 1,
                })
                .collect()
        })
        .collect()
}

fn stream_bytes(frames: &[Vec<CI16>]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in frames {
        let mut b = vec![0u8; f.len() * 4];
        rcmot_radar::dca1000::encode_frame(f, &mut b).expect("encode");
        out.extend_from_slice(&b);
    }
    out
}

fn source() -> UdpSource {
    UdpSource::bind(
        &cfg(),
        UdpSourceConfig {
            bind: "127.0.0.1:0".parse().expect("addr"),
            source: "127.0.0.1".parse().expect("source"),
            rcvbuf_bytes: 4 << 20,
            timeout: Duration::from_millis(30),
            reorder_window_bytes: 4096,
            ..UdpSourceConfig::default()
        },
    )
    .expect("bind udp source")
}

/// Receives until `want` frames arrived or `limit` passed.
fn receive(
    src: &mut UdpSource,
    want: usize,
    limit: Duration,
) -> Vec<(rcmot_radar_ingest::SourceFrame, Vec<CI16>)> {
    let c = cfg();
    let mut buf = vec![CI16::default(); c.adc_frame_len()];
    let mut got = Vec::new();
    let t0 = Instant::now();
    while got.len() < want && t0.elapsed() < limit {
        if let Some(f) = src.next_frame(&mut buf).expect("udp source") {
            got.push((f, buf.clone()));
        }
    }
    got
}

#[test]
fn loopback_loss_reorder_duplicates() {
    let c = cfg();
    let data = frames(&c, 4);
    let bytes = stream_bytes(&data);
    let fb = c.adc_frame_bytes;
    assert_eq!(fb, 6144);
    let mut src = source();
    let to = src.local_addr();
    let tx = UdpSocket::bind("127.0.0.1:0").expect("sender");

    let mut packetizer = Packetizer::new(1000); // 1000 ∤ 6144: packets straddle frames
    let mut buf = [0u8; MAX_PACKET_BYTES];
    let packets: Vec<(u64, Vec<u8>)> = packetizer
        .packets(&bytes)
        .map(|(seq, off, payload)| {
            let n = encode_packet(seq, off, payload, &mut buf).expect("encode");
            (off, buf[..n].to_vec())
        })
        .collect();
    assert_eq!(packets.len(), 25);
    // Lose packet 2 (frame 0, bytes 2000..3000) and packet 13 (frame 2, bytes 13000..14000);
    // swap 8 and 9 (frame 1); send packet 4 twice.
    let mut order: Vec<usize> = (0..packets.len()).filter(|&i| i != 2 && i != 13).collect();
    let p8 = order.iter().position(|&i| i == 8).expect("8");
    order.swap(p8, p8 + 1);
    let p4 = order.iter().position(|&i| i == 4).expect("4");
    order.insert(p4 + 1, 4);
    for &i in &order {
        tx.send_to(&packets[i].1, to).expect("send");
    }
    let got = receive(&mut src, 4, Duration::from_secs(10));
    assert_eq!(
        got.len(),
        4,
        "all four frames (the last one flushed on timeout)"
    );
    for (k, (info, samples)) in got.iter().enumerate() {
        assert_eq!(info.seq, k as u64);
        let (lo, hi) = match k {
            0 => (2000, 3000),
            2 => (13000 - 2 * fb, 14000 - 2 * fb),
            _ => (0, 0),
        };
        assert_eq!(info.zero_filled_bytes, (hi - lo) as u64, "frame {k}");
        assert_eq!(info.lost_packets, u32::from(hi > lo), "frame {k}");
        assert_eq!(info.flags & FrameHeader::FLAG_INCOMPLETE != 0, hi > lo);
        // Samples whose 8-byte group overlaps [lo, hi) are (partly) zero; all others exact.
        for (i, (g, w)) in samples.iter().zip(&data[k]).enumerate() {
            let group = (i / 2) * 8;
            let touched = hi > lo && group + 8 > lo && group < hi;
            if !touched {
                assert_eq!(g, w, "frame {k} sample {i} shifted or corrupted");
            }
        }
        if hi > lo {
            let first_lost = lo / 8 * 2 + 2; // a sample fully inside the gap
            assert_eq!(samples[first_lost], CI16::default());
        }
    }
    let s = src.stats();
    assert_eq!(s.duplicate_packets, 1);
    assert_eq!(s.lost_packets, 2);
    assert!(s.reordered_packets >= 1);
    assert_eq!(s.incomplete_frames, 2);
}

/// Packets of `frames` from a new DCA1000 stream (sequence 1 at byte 0), 1000-byte payloads.
fn stream_packets(frames: &[Vec<CI16>]) -> Vec<Vec<u8>> {
    let bytes = stream_bytes(frames);
    let mut packetizer = Packetizer::new(1000);
    let mut buf = [0u8; MAX_PACKET_BYTES];
    packetizer
        .packets(&bytes)
        .map(|(seq, off, payload)| {
            let n = encode_packet(seq, off, payload, &mut buf).expect("encode");
            buf[..n].to_vec()
        })
        .collect()
}

/// Sends `(sender, datagram)` pairs from a thread (a short pause every 8 datagrams so the
/// socket buffer never overflows) while `src` receives; returns every frame once the sender
/// is done and the source has gone quiet (bounded by 20 s).
fn exchange(
    src: &mut UdpSource,
    senders: Vec<UdpSocket>,
    datagrams: Vec<(usize, Vec<u8>)>,
) -> Vec<(rcmot_radar_ingest::SourceFrame, Vec<CI16>)> {
    let to = src.local_addr();
    let sender = std::thread::spawn(move || {
        for (k, (who, d)) in datagrams.iter().enumerate() {
            senders[*who].send_to(d, to).expect("send");
            if k % 8 == 7 {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
    });
    let mut buf = vec![CI16::default(); cfg().adc_frame_len()];
    let mut got = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        match src.next_frame(&mut buf).expect("udp source") {
            Some(f) => got.push((f, buf.clone())),
            None if sender.is_finished() => break,
            None => {}
        }
    }
    sender.join().expect("sender thread");
    got
}

fn sender(ip: &str) -> UdpSocket {
    UdpSocket::bind((ip, 0)).expect("sender socket")
}

/// Each frame once, in order, bit-exact and complete.
fn assert_frames(got: &[(rcmot_radar_ingest::SourceFrame, Vec<CI16>)], data: &[Vec<CI16>]) {
    let seqs: Vec<u64> = got.iter().map(|g| g.0.seq).collect();
    assert_eq!(seqs, (0..data.len() as u64).collect::<Vec<_>>());
    for (info, samples) in got {
        assert_eq!(info.zero_filled_bytes, 0, "frame {}", info.seq);
        assert_eq!(samples, &data[info.seq as usize], "frame {}", info.seq);
    }
}

#[test]
fn random_datagrams_from_the_dca1000_address_are_rejected() {
    let c = cfg();
    let data = frames(&c, 45);
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut datagrams = Vec::new();
    let mut random = 0u64;
    for p in stream_packets(&data) {
        datagrams.push((0, p));
        if next().is_multiple_of(10) {
            let len = (next() % 1600) as usize;
            datagrams.push((0, (0..len).map(|_| next() as u8).collect()));
            random += 1;
        }
    }
    assert!(random >= 10, "{random}");
    let mut src = source();
    let got = exchange(&mut src, vec![sender("127.0.0.1")], datagrams);
    assert_frames(&got, &data);
    let s = src.stats();
    assert_eq!(src.rejected(), random, "{s:?}");
    assert_eq!(
        (s.stream_restarts, s.missing_frames, s.lost_packets),
        (0, 0, 0)
    );
}

#[test]
fn far_ahead_and_late_packets_make_no_phantom_or_repeated_frame() {
    let c = cfg();
    let data = frames(&c, 45);
    let fb = c.adc_frame_bytes as u64;
    let pk = stream_packets(&data);
    // 1000-byte packets: packet k covers bytes [1000k, 1000k + 1000).
    let after_frame = |f: u64| ((f + 1) * fb).div_ceil(1000) as usize;
    let mut junk = [0u8; MAX_PACKET_BYTES];
    let mut datagrams: Vec<(usize, Vec<u8>)> = Vec::new();
    for (k, p) in pk.iter().enumerate() {
        datagrams.push((0, p.clone()));
        if k + 1 == after_frame(20) {
            // The next sequence number with a byte count 1000 frames ahead (inconsistent) ...
            let n = encode_packet(k as u32 + 2, 1020 * fb, &[9; 1000], &mut junk).expect("enc");
            datagrams.push((0, junk[..n].to_vec()));
            // ... and a packet 1000 frames ahead whose sequence number matches.
            let seq = (k as u64 + 2 + 1000 * fb / 1000) as u32;
            let n = encode_packet(seq, 1020 * fb, &[9; 1000], &mut junk).expect("enc");
            datagrams.push((0, junk[..n].to_vec()));
        }
        if k + 1 == after_frame(40) {
            // A packet of frame 37 arrives again, 3 frames late.
            datagrams.push((0, pk[after_frame(36) + 1].clone()));
        }
    }
    let mut src = source();
    let got = exchange(&mut src, vec![sender("127.0.0.1")], datagrams);
    assert_frames(&got, &data);
    let s = src.stats();
    assert_eq!(
        (s.rejected.inconsistent, s.rejected.far_ahead),
        (1, 1),
        "{s:?}"
    );
    assert_eq!(s.late_packets + s.rejected.far_behind, 1, "{s:?}");
    assert_eq!(src.rejected(), 3);
    assert_eq!((s.stream_restarts, s.missing_frames, s.frames), (0, 0, 45));
}

#[test]
fn a_stream_from_a_foreign_address_is_rejected() {
    let c = cfg();
    let data = frames(&c, 12);
    let forged: Vec<Vec<CI16>> = frames(&c, 13)[1..].to_vec();
    let real = stream_packets(&data);
    let fake = stream_packets(&forged);
    // The forger (127.0.0.2) sends a complete, well-formed stream interleaved with the real one.
    let mut datagrams = Vec::new();
    for (r, f) in real.iter().zip(&fake) {
        datagrams.push((1, f.clone()));
        datagrams.push((0, r.clone()));
    }
    let mut src = source();
    let got = exchange(
        &mut src,
        vec![sender("127.0.0.1"), sender("127.0.0.2")],
        datagrams,
    );
    assert_frames(&got, &data);
    let s = src.stats();
    assert_eq!(s.rejected.foreign_source, fake.len() as u64);
    assert_eq!(src.rejected(), fake.len() as u64);
}

#[test]
fn a_real_dca1000_restart_is_followed() {
    let c = cfg();
    let first = frames(&c, 10);
    let second: Vec<Vec<CI16>> = frames(&c, 20)[10..15].to_vec();
    let mut datagrams: Vec<(usize, Vec<u8>)> =
        stream_packets(&first).into_iter().map(|p| (0, p)).collect();
    datagrams.extend(stream_packets(&second).into_iter().map(|p| (0, p)));
    let mut src = source();
    let got = exchange(&mut src, vec![sender("127.0.0.1")], datagrams);
    assert_frames(&got[..10], &first);
    assert_frames(&got[10..], &second);
    let s = src.stats();
    assert_eq!((s.stream_restarts, s.resyncs, src.rejected()), (1, 0, 0));
}

#[test]
fn ingest_process_reports_loss_and_rejects_in_its_telemetry() {
    let ns = namespace("udpingest");
    let _cleanup = CleanupOnDrop::new(&ns);
    let c = cfg();
    let data = frames(&c, 10);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg_path = dir.path().join("radar.cfg");
    std::fs::write(&cfg_path, CFG).expect("cfg");
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("free port")
        .port();
    let bind = format!("127.0.0.1:{port}");
    {
        let node = IpcNode::new("udp_ingest_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let mut ingest = Proc::spawn(
            "rcmot-radar-ingest",
            &ns,
            &[
                "--source",
                "udp",
                "--cfg",
                cfg_path.to_str().expect("utf-8"),
                "--udp-bind",
                &bind,
                "--udp-source",
                "127.0.0.1",
                "--max-frames",
                "8",
                "--telemetry-ms",
                "50",
            ],
        );
        // Its first telemetry sample: the socket is bound (it is bound before the node opens).
        wait_until(Duration::from_secs(60), "radar_ingest telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            std::iter::from_fn(|| tel.receive().ok().flatten())
                .find(|r| r.process == "radar_ingest")
        });
        // Packets 2 (frame 0) and 13 (frame 2) lost: 2000 bytes missing in 2 frames; 5 random
        // datagrams from the DCA1000's address and 3 well-formed ones from 127.0.0.2 early on.
        let pk = stream_packets(&data);
        let mut datagrams: Vec<(usize, Vec<u8>)> = vec![(0, pk[0].clone())];
        for k in 0..5u8 {
            datagrams.push((0, vec![k.wrapping_mul(37); 7 + 300 * k as usize]));
        }
        for p in &pk[1..4] {
            datagrams.push((1, p.clone()));
        }
        for (i, p) in pk.iter().enumerate().skip(1) {
            if i != 2 && i != 13 {
                datagrams.push((0, p.clone()));
            }
        }
        let tx = [sender("127.0.0.1"), sender("127.0.0.2")];
        let to: std::net::SocketAddr = bind.parse().expect("addr");
        for (k, (who, d)) in datagrams.iter().enumerate() {
            tx[*who].send_to(d, to).expect("send");
            if k % 8 == 7 {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        assert!(
            ingest.wait(Duration::from_secs(30)).success(),
            "ingest exit status"
        );
        let report = wait_until(Duration::from_secs(5), "final ingest telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            let mut last = None;
            while let Ok(Some(r)) = tel.receive() {
                if r.process == "radar_ingest" && r.is_final() {
                    last = Some(r);
                }
            }
            last
        });
        let k = report.counters;
        assert_eq!(k.produced, 8, "{k:?}");
        assert_eq!((k.incomplete, k.missing_bytes), (2, 2000), "{k:?}");
        assert_eq!((k.rejected, k.dropped_overflow), (8, 0), "{k:?}");
    }
    assert_no_leftovers(&ns);
}

#[test]
fn replay_cli_streams_a_capture_bit_exactly() {
    let c = cfg();
    let data = frames(&c, 5);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg_path = dir.path().join("radar.cfg");
    std::fs::write(&cfg_path, CFG).expect("cfg");
    let bin = dir.path().join("adc.bin");
    let mut w = BinWriter::create(&bin, c.adc_frame_len()).expect("writer");
    for f in &data {
        w.write_frame(f).expect("write");
    }
    w.finish().expect("finish");

    let mut src = source();
    let to = src.local_addr().to_string();
    let mut child = std::process::Command::new(common::bin("rcmot"))
        .args(["dca1000-replay", "--cfg"])
        .arg(&cfg_path)
        .arg("--adc")
        .arg(&bin)
        .args(["--to", &to, "--packet-bytes", "700"])
        .spawn()
        .expect("spawn rcmot dca1000-replay");
    let got = receive(&mut src, 5, Duration::from_secs(20));
    let status = child.wait().expect("wait replay");
    assert!(status.success());
    assert_eq!(got.len(), 5);
    for (k, (info, samples)) in got.iter().enumerate() {
        assert_eq!(info.seq, k as u64);
        assert_eq!(info.zero_filled_bytes, 0);
        assert_eq!(samples, &data[k], "frame {k}");
    }
    assert_eq!(src.stats().lost_packets, 0);
}

#[test]
fn fft_cli_writes_the_same_tensors_as_the_library() {
    let c = cfg();
    let data = frames(&c, 3);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg_path = dir.path().join("radar.cfg");
    std::fs::write(&cfg_path, CFG).expect("cfg");
    let bin = dir.path().join("adc.bin");
    let mut w = BinWriter::create(&bin, c.adc_frame_len()).expect("writer");
    for f in &data {
        w.write_frame(f).expect("write");
    }
    w.finish().expect("finish");
    let out = dir.path().join("out");
    let status = std::process::Command::new(common::bin("rcmot"))
        .args([
            "fft",
            "--quiet",
            "--azimuth-bins",
            "32",
            "--frames",
            "1..3",
            "--cfg",
        ])
        .arg(&cfg_path)
        .arg("--adc")
        .arg(&bin)
        .arg("--out")
        .arg(&out)
        .status()
        .expect("run rcmot fft");
    assert!(status.success());
    assert!(!out.join("RAD/000000.npy").exists(), "frame 0 not selected");
    let mut fft = RadFft::new(
        &c,
        FftOptions {
            azimuth_bins: 32,
            ..FftOptions::default()
        },
    )
    .expect("fft");
    let mut want = vec![C32::default(); fft.output_len()];
    let header = rcmot_radar_fft::npy::header_c64(&[16, 32, 8]);
    for (k, frame) in data.iter().enumerate().take(3).skip(1) {
        fft.process_into(frame, &mut want).expect("process");
        let bytes = std::fs::read(out.join(format!("RAD/{k:06}.npy"))).expect("npy written");
        assert_eq!(&bytes[..header.len()], &header[..]);
        let body = &bytes[header.len()..];
        assert_eq!(body.len(), want.len() * 8);
        for (i, v) in want.iter().enumerate() {
            let re = f32::from_le_bytes(body[i * 8..i * 8 + 4].try_into().expect("4 bytes"));
            let im = f32::from_le_bytes(body[i * 8 + 4..i * 8 + 8].try_into().expect("4 bytes"));
            assert_eq!((re, im), (v.re, v.im), "frame {k} element {i}");
        }
    }
}
