//! `rcmot_sim` recordings: determinism, live == recorded, outages, every preset for 10 s.

use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::decode_frame;
use rcmot_recording::{Recording, read_camera_csv, read_gt_csv, read_meta};
use rcmot_sim::live::{DEFAULT_RADAR_CFG, LiveCamera, LiveRadar};
use rcmot_sim::{PRESETS, RecordOptions, Scenario, write_recording};
use shm_types::{CI16, CameraDetections};
use std::path::Path;

fn record(dir: &Path, scenario: &str, seconds: f64, seed: Option<u64>) -> rcmot_sim::RecordSummary {
    let s = Scenario::load(scenario).unwrap();
    write_recording(
        &s,
        dir,
        &RecordOptions {
            seconds: Some(seconds),
            seed,
        },
        &mut |_, _| {},
    )
    .unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    [
        "radar.cfg",
        "adc.bin",
        "camera.csv",
        "gt.csv",
        "scenario.toml",
        "meta.json",
    ]
    .iter()
    .map(|f| (f.to_string(), std::fs::read(dir.join(f)).unwrap()))
    .collect()
}

#[test]
fn same_seed_gives_byte_identical_recordings_and_other_seeds_differ() {
    let t = tempfile::tempdir().unwrap();
    let (a, b, c) = (t.path().join("a"), t.path().join("b"), t.path().join("c"));
    record(&a, "controlled-3", 0.5, None);
    record(&b, "controlled-3", 0.5, None);
    record(&c, "controlled-3", 0.5, Some(999));
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "{name} differs between two runs with the same seed");
    }
    let differ = |n: &str| {
        fa.iter()
            .zip(&fc)
            .any(|((name, x), (_, y))| name == n && x != y)
    };
    assert!(
        differ("adc.bin"),
        "different seeds must give different noise"
    );
    assert!(
        differ("camera.csv"),
        "different seeds must give different detector errors"
    );
    assert!(differ("meta.json"));
}

#[test]
fn recording_matches_the_live_generators_and_reads_back() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("rec");
    let sum = record(&dir, "campus-street", 0.4, Some(5));
    let rec = Recording::open(&dir).unwrap();
    let meta = read_meta(&rec.meta).unwrap();
    assert_eq!(meta.radar_frames, sum.radar_frames);
    assert_eq!(meta.seed, 5);
    let cfg = RadarConfig::from_file(&rec.radar_cfg).unwrap();
    assert_eq!(cfg.text, DEFAULT_RADAR_CFG);
    // The resolved scenario loads again from the recording (its cfg points at radar.cfg).
    let again = Scenario::from_file(&rec.scenario).unwrap();
    assert_eq!(again.radar_config().unwrap().text, cfg.text);
    assert_eq!(again.seed, 5);

    let bytes = std::fs::read(&rec.adc).unwrap();
    assert_eq!(bytes.len(), cfg.adc_frame_bytes * sum.radar_frames as usize);
    let mut live = LiveRadar::new("campus-street", &cfg, 5).unwrap();
    let mut from_file = vec![CI16::default(); cfg.adc_frame_len()];
    let mut from_live = vec![CI16::default(); cfg.adc_frame_len()];
    for k in [0usize, 7, sum.radar_frames as usize - 1] {
        let chunk = &bytes[k * cfg.adc_frame_bytes..(k + 1) * cfg.adc_frame_bytes];
        decode_frame(chunk, &mut from_file).unwrap();
        assert!(live.frame(k as u64, &mut from_live));
        assert!(
            from_file == from_live,
            "radar frame {k}: live and recorded ADC differ"
        );
    }
    let rows = read_camera_csv(&rec.camera_csv).unwrap();
    assert_eq!(rows.len() as u64, sum.camera_rows);
    let mut cam = LiveCamera::new("campus-street", 5).unwrap();
    let mut dets = Box::new(CameraDetections::EMPTY);
    for j in 0..sum.camera_frames {
        assert!(cam.frame(j, &mut dets));
        let want: Vec<_> = rows.iter().filter(|r| r.frame == j).collect();
        assert_eq!(dets.as_slice().len(), want.len(), "camera frame {j}");
        for (d, r) in dets.as_slice().iter().zip(want) {
            assert_eq!(shm_types::ObjectClass::from_u8(d.class), r.class);
            assert!(
                (d.u0 - r.u0).abs() < 2e-3 && (d.v1 - r.v1).abs() < 2e-3,
                "{d:?} vs {r:?}"
            );
            assert!((d.confidence - r.conf).abs() < 1e-3);
        }
        // Camera timing: frame j at offset + j·period.
        if let Some(r) = rows.iter().find(|r| r.frame == j) {
            assert_eq!(
                r.t_ns as i64,
                cam.offset_ns() + j as i64 * cam.period_ns() as i64
            );
        }
    }
    let gt = read_gt_csv(&rec.gt_csv).unwrap();
    assert_eq!(gt.len() as u64, sum.gt_rows);
    assert!(gt.iter().all(|g| g.t_ns == g.frame * meta.radar_period_ns));
}

#[test]
fn outages_produce_no_data() {
    let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let period_s = cfg.frame_period_ns() as f64 * 1e-9;
    let mut radar = LiveRadar::new("radar-then-camera-failure", &cfg, 1).unwrap();
    for k in (0..900u64).step_by(15) {
        let t = k as f64 * period_s;
        let up = radar.frame(k, &mut adc);
        assert_eq!(up, !(8.0..14.0).contains(&t), "radar frame {k} at {t:.3} s");
    }
    let mut cam = LiveCamera::new("radar-then-camera-failure", 1).unwrap();
    let mut dets = Box::new(CameraDetections::EMPTY);
    for j in (0..900u64).step_by(7) {
        let t = (cam.offset_ns() as f64 + j as f64 * cam.period_ns() as f64) * 1e-9;
        let up = cam.frame(j, &mut dets);
        assert_eq!(
            up,
            !(18.0..24.0).contains(&t),
            "camera frame {j} at {t:.3} s"
        );
        if !up {
            assert_eq!(dets.count, 0);
        }
    }
    // In a recording: radar outage frames are all-zero, camera outage frames have no rows,
    // ground truth continues.
    let t = tempfile::tempdir().unwrap();
    let s = Scenario::parse(
        "duration_s = 1.0\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 10.0]]\n\
         [[outages]]\nsensor = \"radar\"\nstart_s = 0.2\nend_s = 0.4\n\
         [[outages]]\nsensor = \"camera\"\nstart_s = 0.5\nend_s = 0.7\n",
        "inline",
    )
    .unwrap();
    let sum = write_recording(&s, t.path(), &RecordOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(sum.radar_frames, 30);
    // Radar frame k at k · 33.333 ms: frames 7..=12 lie in [0.2, 0.4) s.
    assert_eq!(sum.radar_outage_frames, 6);
    // Camera frame j at j · 33.333333 ms: frames 16..=21 lie in [0.5, 0.7) s.
    assert_eq!(sum.camera_outage_frames, 6);
    let bytes = std::fs::read(t.path().join("adc.bin")).unwrap();
    for (k, f) in bytes.chunks(cfg.adc_frame_bytes).enumerate() {
        assert_eq!(
            f.iter().all(|&b| b == 0),
            (7..=12).contains(&k),
            "frame {k}"
        );
    }
    let rows = read_camera_csv(&t.path().join("camera.csv")).unwrap();
    assert!(rows.iter().all(|r| !(16..=21).contains(&r.frame)));
    assert!(rows.iter().any(|r| r.frame == 15) && rows.iter().any(|r| r.frame == 22));
    let gt = read_gt_csv(&t.path().join("gt.csv")).unwrap();
    assert_eq!(gt.len(), 30);
    // meta.json names the outage frames, so a replay can tell them from a dead sensor.
    let meta = rcmot_recording::read_meta(&t.path().join("meta.json")).unwrap();
    assert_eq!(meta.radar_outage_frames, (7..=12).collect::<Vec<u64>>());
}

/// Expected frames in `seconds`: frame k counts when it completes inside the span,
/// `offset + (k + 1)·period ≤ seconds` (1 µs tolerance): 300 radar frames in 10 s at 30 fps.
fn expected_frames(seconds: f64, offset_ns: f64, period_ns: f64) -> u64 {
    let mut n = 0u64;
    while offset_ns + (n + 1) as f64 * period_ns <= seconds * 1e9 + 1e3 {
        n += 1;
    }
    n
}

/// Every preset for 10 s: all camera frames and all ground truth; the radar is rendered for
/// every 10th frame here (the full 10-s recordings run in the ignored test below).
#[test]
fn every_preset_runs_ten_seconds_with_expected_frame_counts() {
    let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut dets = Box::new(CameraDetections::EMPTY);
    assert_eq!(PRESETS.len(), 9);
    for (name, _) in PRESETS {
        let mut radar = LiveRadar::new(name, &cfg, 3).unwrap();
        let mut cam = LiveCamera::new(name, 3).unwrap();
        let s = Scenario::load(name).unwrap();
        let n_radar = expected_frames(10.0, 0.0, radar.period_ns() as f64);
        assert_eq!(n_radar, 300, "{name}");
        let mut up = 0;
        for k in (0..n_radar).step_by(10) {
            if radar.frame(k, &mut adc) {
                up += 1;
                assert!(adc.iter().any(|c| c.re != 0), "{name}: frame {k} is empty");
            }
        }
        assert!(up > 0, "{name}");
        let n_cam = expected_frames(10.0, cam.offset_ns() as f64, cam.period_ns() as f64);
        let mut cam_up = 0u64;
        let mut boxes = 0usize;
        for j in 0..n_cam {
            if cam.frame(j, &mut dets) {
                cam_up += 1;
                boxes += dets.as_slice().len();
                assert_eq!(dets.overflow, 0, "{name}");
                for d in dets.as_slice() {
                    assert!(
                        d.u0 >= 0.0 && d.u1 <= 640.0 && d.v0 >= 0.0 && d.v1 <= 480.0,
                        "{name}: {d:?}"
                    );
                    assert!(d.u0 <= d.u1 && d.v0 <= d.v1 && (0.0..=1.0).contains(&d.confidence));
                }
            }
        }
        let outage_frames = (0..n_cam)
            .filter(|&j| {
                let t = (cam.offset_ns() as f64 + j as f64 * cam.period_ns() as f64) * 1e-9;
                s.in_outage(rcmot_sim::scenario::Sensor::Camera, t)
            })
            .count() as u64;
        assert_eq!(cam_up + outage_frames, n_cam, "{name}");
        assert!(
            boxes as u64 > n_cam / 2,
            "{name}: only {boxes} detections in {n_cam} frames"
        );
        // Recording frame counts for 10 s (without rendering: the writer's counting rule).
        let w = rcmot_sim::scene::Scene::new(&s, 3);
        let mut st = Vec::new();
        let mut truth = Vec::new();
        let mut gt_rows = 0;
        for k in 0..n_radar {
            w.world
                .states_at(k as f64 * radar.period_ns() as f64 * 1e-9, &mut st);
            w.truth(&st, cfg.max_range_m, &mut truth);
            gt_rows += truth.len();
        }
        assert!(gt_rows > 0, "{name}: no ground truth");
    }
}

/// Full 10-s recordings of every preset (~240 MB each, written to a temp dir and removed).
/// `cargo test --release --test sim_recording -- --ignored`
#[test]
#[ignore]
fn every_preset_records_ten_seconds() {
    for (name, _) in PRESETS {
        let t = tempfile::tempdir().unwrap();
        let sum = record(t.path(), name, 10.0, None);
        assert_eq!(sum.radar_frames, 300, "{name}");
        let meta = read_meta(&t.path().join("meta.json")).unwrap();
        assert_eq!(meta.camera_frames, sum.camera_frames);
        let off = Scenario::load(name).unwrap().camera.time_offset_ms * 1e6;
        assert_eq!(
            sum.camera_frames,
            expected_frames(10.0, off, meta.camera_period_ns as f64),
            "{name}"
        );
        assert_eq!(sum.saturated_values, 0, "{name}: ADC clipped");
    }
}

#[test]
fn live_generators_loop_past_the_scenario_end() {
    let cfg = RadarConfig::parse(DEFAULT_RADAR_CFG, "default").unwrap();
    let mut radar = LiveRadar::new("controlled-1", &cfg, 1).unwrap();
    assert_eq!(radar.num_frames(), 900);
    let mut a = vec![CI16::default(); cfg.adc_frame_len()];
    let mut b = a.clone();
    assert!(radar.frame(3, &mut a));
    assert!(
        radar.frame(900 + 3, &mut b),
        "past the end the scenario loops"
    );
    assert!(b.iter().any(|c| c.re != 0));
    assert!(a != b, "noise keeps drawing fresh values after the loop");
    let mut cam = LiveCamera::new("controlled-1", 1).unwrap();
    let mut d = Box::new(CameraDetections::EMPTY);
    let n = cam.num_frames();
    let mut boxes = 0;
    for j in n..n + 30 {
        assert!(cam.frame(j, &mut d));
        boxes += d.as_slice().len();
    }
    assert!(
        boxes > 30,
        "objects are still seen after the loop ({boxes} boxes)"
    );
}
