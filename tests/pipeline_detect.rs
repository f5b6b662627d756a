//! Real processes over real iceoryx2: `rcmot-radar-ingest` (file source on a recording the
//! simulator writes here) → `rcmot-radar-fft` → `rcmot-radar-detect` → this test's
//! `RadarDetections` subscriber, against `rcmot detect` (the offline CLI) on the same recording.
//! Every frame must arrive once, in order, with exactly the CLI's detections (count, order, RA
//! boxes, cells; range, azimuth, x, y, velocity, SNR within the CSV's rounding); the FFT must
//! publish each cube's RA power map on `ra_power`; the final telemetry must show no drops or
//! errors; and after shutdown nothing of the test's namespace is left in /dev/shm.
//!
//! The recording is `controlled-1` (two persons, a car, static reflectors) with the default
//! 256×256×64 profile slowed to 10 frames/s, so a loaded machine drops nothing.
//!
//! Needs the process binaries and the CLI: `cargo build --release --workspace --bins` first.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use rcmot_ipc::{Inbox, IpcNode, SliceSubscriber, TelemetrySubscriber, ValueSubscriber};
use rcmot_sim::live::DEFAULT_RADAR_CFG;
use rcmot_sim::{RecordOptions, Scenario, write_recording};
use shm_types::{RadCubeHeader, RadarDetections, ServiceSizing, Stage, service_names as names};

mod common;
use common::{Proc, assert_no_leftovers, bin, namespace, wait_until};

const FRAMES: u64 = 15;
const SECONDS: f64 = 1.5; // 15 frames at 10 frames/s

/// One detection as both sides report it (the CSV's columns).
#[derive(Debug, Clone, Copy)]
struct Det {
    range_m: f64,
    azimuth_rad: f64,
    x: f64,
    y: f64,
    velocity_mps: f64,
    snr_db: f64,
    bins: [u32; 4],
    num_cells: u32,
}

fn write_slow_recording(dir: &Path) {
    let slow =
        DEFAULT_RADAR_CFG.replace("frameCfg 0 2 64 0 33.333 1 0", "frameCfg 0 2 64 0 100 1 0");
    assert_ne!(
        slow, DEFAULT_RADAR_CFG,
        "the default profile's frameCfg changed"
    );
    let cfg_path = dir.join("slow.cfg");
    std::fs::write(&cfg_path, slow).expect("write slow.cfg");
    let mut s = Scenario::load("controlled-1").expect("preset");
    s.radar.cfg = Some(cfg_path.to_str().expect("utf-8 path").to_owned());
    let summary = write_recording(
        &s,
        &dir.join("rec"),
        &RecordOptions {
            seconds: Some(SECONDS),
            seed: None,
        },
        &mut |_, _| {},
    )
    .expect("simulated recording");
    assert_eq!(summary.radar_frames, FRAMES, "{summary:?}");
    assert_eq!(summary.radar_outage_frames, 0, "{summary:?}");
}

/// `rcmot detect` rows grouped by frame, in file order.
fn read_cli_csv(path: &Path) -> BTreeMap<u64, Vec<Det>> {
    let text = std::fs::read_to_string(path).expect("read detections csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("csv header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("csv has no column {name}: {header:?}"))
    };
    let c = [
        col("frame"),
        col("range_m"),
        col("azimuth_rad"),
        col("x"),
        col("y"),
        col("velocity_mps"),
        col("snr_db"),
        col("range_bin_lo"),
        col("range_bin_hi"),
        col("azimuth_bin_lo"),
        col("azimuth_bin_hi"),
        col("num_cells"),
    ];
    let mut by_frame: BTreeMap<u64, Vec<Det>> = BTreeMap::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let num = |k: usize| -> f64 {
            f[c[k]]
                .parse()
                .unwrap_or_else(|e| panic!("csv line {}: column {k}: {e}", i + 2))
        };
        by_frame.entry(num(0) as u64).or_default().push(Det {
            range_m: num(1),
            azimuth_rad: num(2),
            x: num(3),
            y: num(4),
            velocity_mps: num(5),
            snr_db: num(6),
            bins: [num(7) as u32, num(8) as u32, num(9) as u32, num(10) as u32],
            num_cells: num(11) as u32,
        });
    }
    by_frame
}

fn from_shm(d: &RadarDetections) -> Vec<Det> {
    d.as_slice()
        .iter()
        .map(|d| Det {
            range_m: d.range_m as f64,
            azimuth_rad: d.azimuth_rad as f64,
            x: d.x_m as f64,
            y: d.y_m as f64,
            velocity_mps: d.velocity_mps as f64,
            snr_db: d.snr_db as f64,
            bins: [
                d.range_bin_lo as u32,
                d.range_bin_hi as u32,
                d.azimuth_bin_lo as u32,
                d.azimuth_bin_hi as u32,
            ],
            num_cells: d.num_cells as u32,
        })
        .collect()
}

/// The CSV rounds to 4 decimals (m, m/s), 5 (rad) and 2 (dB): allow one unit of the last digit.
fn assert_same(frame: u64, k: usize, got: &Det, want: &Det) {
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol;
    let ok = got.bins == want.bins
        && got.num_cells == want.num_cells
        && close(got.range_m, want.range_m, 1e-4)
        && close(got.azimuth_rad, want.azimuth_rad, 1e-5)
        && close(got.x, want.x, 1e-4)
        && close(got.y, want.y, 1e-4)
        && close(got.velocity_mps, want.velocity_mps, 1e-4)
        && close(got.snr_db, want.snr_db, 1e-2);
    assert!(
        ok,
        "frame {frame}, detection {k}: process {got:?} vs rcmot detect {want:?}"
    );
}

#[test]
fn fft_and_detect_processes_publish_what_rcmot_detect_finds() {
    let ns = namespace("pipedet");
    let _cleanup = common::CleanupOnDrop::new(&ns);
    let dir = tempfile::tempdir().expect("tempdir");
    write_slow_recording(dir.path());
    let rec = dir.path().join("rec");
    let cfg_arg = rec.join("radar.cfg");
    let cfg_arg = cfg_arg.to_str().expect("utf-8");
    let adc_arg = rec.join("adc.bin");
    let adc_arg = adc_arg.to_str().expect("utf-8");

    let mut got: BTreeMap<u64, Vec<Det>> = BTreeMap::new();
    let mut maps = Vec::new();
    {
        let node = IpcNode::new("pipeline_detect_test", &ns).expect("node");
        let tel = TelemetrySubscriber::open(&node).expect("telemetry");
        let dets: ValueSubscriber<RadarDetections> =
            ValueSubscriber::open(&node, names::RADAR_DETECTIONS, &ServiceSizing::DETECTIONS)
                .expect("detections sub");
        let power: SliceSubscriber<f32, RadCubeHeader> =
            SliceSubscriber::open(&node, names::RA_POWER, &ServiceSizing::RA_POWER)
                .expect("ra_power sub");
        let inbox = Inbox::open(&node, &[names::RADAR_DETECTIONS]).expect("inbox");

        // Consumers first, each ready once its first telemetry sample is out (it subscribed).
        let mut detect = Proc::spawn("rcmot-radar-detect", &ns, &["--telemetry-ms", "50"]);
        wait_until(Duration::from_secs(60), "radar_detect telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            std::iter::from_fn(|| tel.receive().ok().flatten())
                .find(|r| r.process == "radar_detect")
        });
        let mut fft = Proc::spawn(
            "rcmot-radar-fft",
            &ns,
            &["--cfg", cfg_arg, "--telemetry-ms", "50"],
        );
        wait_until(Duration::from_secs(60), "radar_fft telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            std::iter::from_fn(|| tel.receive().ok().flatten()).find(|r| r.process == "radar_fft")
        });
        let mut ingest = Proc::spawn(
            "rcmot-radar-ingest",
            &ns,
            &[
                "--source",
                "file",
                "--cfg",
                cfg_arg,
                "--adc",
                adc_arg,
                "--pace",
                "realtime",
                "--max-frames",
                &FRAMES.to_string(),
            ],
        );

        // Until every frame is in, or the ingest is done and nothing came for 10 s (then the
        // assertion below names the missing frames).
        let mut progress = Instant::now();
        wait_until(Duration::from_secs(120), "detection lists", || {
            let _ = inbox.wait(Duration::from_millis(100));
            let before = got.len();
            while let Some(s) = dets.receive().expect("receive detections") {
                let seq = s.frame.seq;
                assert!(seq < FRAMES, "unexpected seq {seq}");
                assert!(
                    s.frame.stamp_of(Stage::RadarFft).is_some()
                        && s.frame.stamp_of(Stage::RadarDetect).is_some(),
                    "frame {seq}: stage stamps missing"
                );
                assert_eq!(s.overflow, 0, "frame {seq}: over capacity");
                assert!(
                    got.insert(seq, from_shm(&s)).is_none(),
                    "frame {seq} published twice"
                );
            }
            while let Some(m) = power.receive().expect("receive ra_power") {
                let h = *m.header();
                assert_eq!(
                    m.payload().len(),
                    h.range_bins as usize * h.azimuth_bins as usize
                );
                let total: f64 = m.payload().iter().map(|&p| p as f64).sum();
                assert!(
                    total.is_finite() && total > 0.0,
                    "map of frame {}",
                    h.frame.seq
                );
                maps.push(h.frame.seq);
            }
            if got.len() > before {
                progress = Instant::now();
            }
            let stalled =
                ingest.try_exit().is_some() && progress.elapsed() > Duration::from_secs(10);
            (got.len() as u64 >= FRAMES || stalled).then_some(())
        });
        assert_eq!(
            got.keys().copied().collect::<Vec<_>>(),
            (0..FRAMES).collect::<Vec<_>>(),
            "every frame once (RA power maps seen: {maps:?})"
        );

        assert!(
            ingest.wait(Duration::from_secs(30)).success(),
            "ingest exit status"
        );
        assert!(
            fft.interrupt_and_wait(Duration::from_secs(30)).success(),
            "fft exit status"
        );
        assert!(
            detect.interrupt_and_wait(Duration::from_secs(30)).success(),
            "detect exit status"
        );
        while let Some(m) = power.receive().expect("receive ra_power") {
            maps.push(m.header().frame.seq);
        }
        let (mut fft_final, mut det_final) = (None, None);
        wait_until(Duration::from_secs(5), "final telemetry", || {
            let _ = tel.inbox().wait(Duration::from_millis(50));
            while let Ok(Some(r)) = tel.receive() {
                if r.is_final() && r.process == "radar_fft" {
                    fft_final = Some(r);
                } else if r.is_final() && r.process == "radar_detect" {
                    det_final = Some(r);
                }
            }
            (fft_final.is_some() && det_final.is_some()).then_some(())
        });
        for r in [fft_final, det_final].into_iter().flatten() {
            let c = r.counters;
            assert_eq!(
                (c.received, c.processed),
                (FRAMES, FRAMES),
                "{}: {c:?}",
                r.process
            );
            assert_eq!(
                (c.dropped_overflow, c.errors),
                (0, 0),
                "{}: {c:?}",
                r.process
            );
        }
    }
    assert_no_leftovers(&ns);
    // The test's queue holds 2 maps: at least the last ones arrived, every one at most once.
    maps.dedup();
    assert!(!maps.is_empty(), "no RA power map published");
    assert!(
        maps.windows(2).all(|w| w[0] < w[1]),
        "maps out of order: {maps:?}"
    );

    // The offline CLI on the same recording.
    let csv = dir.path().join("dets.csv");
    let status = std::process::Command::new(bin("rcmot"))
        .args(["detect", "--recording"])
        .arg(&rec)
        .arg("--out")
        .arg(&csv)
        .status()
        .expect("run rcmot detect");
    assert!(status.success(), "rcmot detect: {status}");
    let want = read_cli_csv(&csv);

    let mut total = 0;
    for (frame, dets) in &got {
        let expected = want.get(frame).map_or(&[][..], Vec::as_slice);
        assert_eq!(
            dets.len(),
            expected.len(),
            "frame {frame}: {} detections from the processes, {} from rcmot detect",
            dets.len(),
            expected.len()
        );
        for (k, (g, w)) in dets.iter().zip(expected).enumerate() {
            assert_same(*frame, k, g, w);
        }
        total += dets.len();
    }
    assert!(
        want.keys().all(|f| got.contains_key(f)),
        "rcmot detect has frames the processes did not publish"
    );
    // The scene has 3 moving objects and static reflectors: a vacuous match is a failure.
    assert!(
        total as u64 >= 2 * FRAMES,
        "only {total} detections in {FRAMES} frames"
    );
    eprintln!(
        "{FRAMES} frames, {total} detections identical between the processes and rcmot detect"
    );
}
