//! A crashed process is replaceable without a supervisor: `kill -9` of `rcmot-radar-fft` while
//! ingest keeps publishing and this test keeps subscribing; a new `rcmot-radar-fft` cleans up the
//! dead node at start, takes the RAD service's only publisher slot and the RAD frames resume.
//! After everything stopped, nothing of the namespace is left (the dead node's files included).
//!
//! Needs the process binaries: `cargo build --workspace --bins` first (see tests/common).

use std::time::Duration;

use rcmot_ipc::{Inbox, IpcNode, SliceSubscriber, TelemetrySubscriber};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::BinWriter;
use shm_types::{C32, CI16, RadCubeHeader, ServiceSizing, Stage, service_names as names};

mod common;
use common::{Proc, assert_no_leftovers, namespace, wait_until};

const CFG: &str = "channelCfg 15 7 0\nadcCfg 2 1\n\
    profileCfg 0 77 7 6 35 0 0 60 1 64 10000 0 0 30\n\
    chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 4\nchirpCfg 2 2 0 0 0 0 0 2\n\
    frameCfg 0 2 16 0 50 1 0\n";

fn wait_for_fft(tel: &TelemetrySubscriber, pid: u32) {
    wait_until(Duration::from_secs(60), "radar_fft telemetry", || {
        let _ = tel.inbox().wait(Duration::from_millis(50));
        std::iter::from_fn(|| tel.receive().ok().flatten()).find(|r| r.pid == pid)
    });
}

/// Receives RAD frames until one published after `after_ns` arrives; returns its FFT stamp.
fn next_rad_after(rad: &SliceSubscriber<C32, RadCubeHeader>, inbox: &Inbox, after_ns: u64) -> u64 {
    wait_until(Duration::from_secs(60), "a RAD frame", || {
        let _ = inbox.wait(Duration::from_millis(50));
        let mut found = None;
        while let Some(s) = rad.receive().expect("receive") {
            let t = s.header().frame.stamp_of(Stage::RadarFft).unwrap_or(0);
            if t > after_ns {
                found = Some(t);
            }
        }
        found
    })
}

#[test]
fn killed_fft_is_replaced_and_frames_resume() {
    let ns = namespace("restart");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg_path = dir.path().join("radar.cfg");
    std::fs::write(&cfg_path, CFG).expect("cfg");
    let fft_toml = dir.path().join("fft.toml");
    std::fs::write(&fft_toml, "azimuth_bins = 64\n").expect("fft toml");
    let cfg = RadarConfig::parse(CFG, "radar.cfg").expect("cfg");
    let adc = dir.path().join("adc.bin");
    let mut w = BinWriter::create(&adc, cfg.adc_frame_len()).expect("writer");
    for k in 0..4i16 {
        w.write_frame(&vec![CI16 { re: 100 * k, im: 7 }; cfg.adc_frame_len()])
            .expect("frame");
    }
    w.finish().expect("finish");
    let cfg_arg = cfg_path.to_str().expect("utf-8");
    let fft_args = [
        "--cfg",
        cfg_arg,
        "--fft-config",
        fft_toml.to_str().expect("utf-8"),
        "--telemetry-ms",
        "50",
    ];

    {
        let node = IpcNode::new("restart_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let rad: SliceSubscriber<C32, RadCubeHeader> =
            SliceSubscriber::open(&node, names::RAD, &ServiceSizing::RAD).expect("rad sub");
        let inbox = Inbox::open(&node, &[names::RAD]).expect("inbox");

        let mut fft1 = Proc::spawn("rcmot-radar-fft", &ns, &fft_args);
        wait_for_fft(&tel, fft1.pid());
        let mut ingest = Proc::spawn(
            "rcmot-radar-ingest",
            &ns,
            &[
                "--source",
                "file",
                "--cfg",
                cfg_arg,
                "--adc",
                adc.to_str().expect("utf-8"),
                "--pace",
                "realtime",
                "--loop",
            ],
        );
        let t1 = next_rad_after(&rad, &inbox, 0);

        fft1.signal(libc::SIGKILL);
        let status = fft1.wait(Duration::from_secs(10)); // reaped: no zombie holds its locks
        assert!(!status.success());
        let killed_at = shm_types::monotonic_ns();

        let mut fft2 = Proc::spawn("rcmot-radar-fft", &ns, &fft_args);
        wait_for_fft(&tel, fft2.pid());
        let t2 = next_rad_after(&rad, &inbox, killed_at);
        assert!(t2 > t1);
        assert!(
            fft2.try_exit().is_none(),
            "the new FFT must still be running (it got the publisher slot)"
        );

        assert!(ingest.interrupt_and_wait(Duration::from_secs(20)).success());
        assert!(fft2.interrupt_and_wait(Duration::from_secs(20)).success());
    }
    assert_no_leftovers(&ns);
}
