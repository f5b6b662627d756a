//! Radar front end over real loopback UDP sockets (ephemeral ports, no IPC):
//! - DCA1000 packets with injected loss, reordering and duplicates reach a `UdpSource`; lost
//!   bytes are zero-filled and counted, later data is never shifted;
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
            rcvbuf_bytes: 4 << 20,
            timeout: Duration::from_millis(30),
            reorder_window_bytes: 4096,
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
