//! Camera synthesis: pinhole geometry of the emitted boxes (through the truth-free live API),
//! occlusion misses, detector error model, decalibration, scenario errors.

use rcmot_sim::camera::{CameraSynth, PinholeCamera};
use rcmot_sim::live::LiveCamera;
use rcmot_sim::rng::{Stream, frame_rng};
use rcmot_sim::scenario::DetectorSection;
use rcmot_sim::world::World;
use rcmot_sim::{Scenario, ScenarioError};
use shm_types::{CameraDetections, ObjectClass};

const PERFECT: &str = "[camera.detector]\nbox_noise_px = 0.0\nmiss_rate = 0.0\nfalse_positives_per_frame = 0.0\nclass_confusion = 0.0\n";

fn write(dir: &tempfile::TempDir, text: &str) -> String {
    let p = dir.path().join("s.toml");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn boxes_follow_the_pinhole_formula() {
    // Level camera (pitch 0) 1.635 m high; a 0.4 × 0.4 × 1.8 m person 10 m ahead, 1 m right.
    let t = tempfile::tempdir().unwrap();
    let path = write(
        &t,
        &format!(
            "duration_s = 1.0\n[camera]\npitch_deg = 0.0\n{PERFECT}\n[[objects]]\nclass = \"person\"\n\
             extent_m = [0.4, 0.4, 1.8]\nwaypoints = [[0.0, 1.0, 10.0]]\nheading_deg = 0.0\n"
        ),
    );
    let mut cam = LiveCamera::new(&path, 1).unwrap();
    let mut d = Box::new(CameraDetections::EMPTY);
    assert!(cam.frame(0, &mut d));
    assert_eq!(d.as_slice().len(), 1);
    let det = d.as_slice()[0];
    let (fx, fy, cx, cy, h) = (545.0f64, 545.0f64, 315.0f64, 250.0f64, 1.635f64);
    // The near face (Z = 9.8 m) bounds right, top and bottom; the left edge is the far-left
    // corner (x = 0.8 m at Z = 10.2 m) since the object is right of the optical axis.
    let z = 9.8;
    let want = [
        fx * 0.8 / 10.2 + cx,
        fy * (h - 1.8) / z + cy,
        fx * 1.2 / z + cx,
        fy * h / z + cy,
    ];
    let got = [det.u0, det.v0, det.u1, det.v1];
    for (g, w) in got.iter().zip(want) {
        assert!(
            (*g as f64 - w).abs() < 1e-3,
            "box {got:?}, formula {want:?}"
        );
    }
    assert_eq!(det.class, ObjectClass::Person as u8);
    assert!((det.ground_u - 0.5 * (det.u0 + det.u1)).abs() < 1e-6 && det.ground_v == det.v1);
}

#[test]
fn pitch_and_decalibration_move_the_boxes() {
    let t = tempfile::tempdir().unwrap();
    let base = format!(
        "duration_s = 10.0\n{PERFECT}\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 15.0]]\n\
         [[decalibrations]]\nt_s = 5.0\ndelta_yaw_deg = 3.0\ndelta_pitch_deg = -2.0\n"
    );
    let path = write(&t, &base);
    let mut cam = LiveCamera::new(&path, 1).unwrap();
    let mut d = Box::new(CameraDetections::EMPTY);
    cam.frame(0, &mut d);
    let before = d.as_slice()[0];
    cam.frame(200, &mut d); // 6.7 s: after the event
    let after = d.as_slice()[0];
    // Yaw to the right moves the object left; pitching further down moves it up.
    let du = after.ground_u - before.ground_u;
    let dv = after.ground_v - before.ground_v;
    assert!(
        (du as f64 + 545.0 * 3f64.to_radians().tan()).abs() < 3.0,
        "du {du}"
    );
    assert!(dv < -10.0, "dv {dv}");
}

#[test]
fn occluded_objects_are_missed_and_side_by_side_ones_are_not() {
    let det = DetectorSection {
        box_noise_px: 0.0,
        miss_rate: 0.0,
        false_positives_per_frame: 0.0,
        class_confusion: 0.0,
        ..DetectorSection::default()
    };
    let run = |objects: &str| {
        let s = Scenario::parse(&format!("duration_s = 1.0\n{objects}"), "t").unwrap();
        let w = World::new(&s);
        let mut st = Vec::new();
        w.states_at(0.0, &mut st);
        let cam = PinholeCamera::from_scenario(&s, 0.0);
        let mut out = Vec::new();
        let mut rng = frame_rng(1, Stream::Camera, 0);
        CameraSynth::new().frame(&cam, &det, &st, &mut rng, &mut out);
        out.iter().filter_map(|d| d.object_id).collect::<Vec<_>>()
    };
    // A person 12 m away straight behind a car at 7 m: covered → missed.
    let behind = run(
        "[[objects]]\nid = 1\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 7.0]]\nheading_deg = 90.0\n\
         [[objects]]\nid = 2\nclass = \"person\"\nwaypoints = [[0.0, 0.0, 12.0]]\n",
    );
    assert_eq!(behind, vec![1]);
    // Two persons at the same depth far apart: both seen.
    let side = run(
        "[[objects]]\nid = 1\nclass = \"person\"\nwaypoints = [[0.0, -2.0, 10.0]]\n\
         [[objects]]\nid = 2\nclass = \"person\"\nwaypoints = [[0.0, 2.0, 10.0]]\n",
    );
    assert_eq!(side.len(), 2);
    // Partial overlap below the threshold: still seen.
    let partial = run(
        "[[objects]]\nid = 1\nclass = \"person\"\nwaypoints = [[0.0, 0.0, 8.0]]\n\
         [[objects]]\nid = 2\nclass = \"person\"\nwaypoints = [[0.0, 0.7, 12.0]]\n",
    );
    assert_eq!(partial.len(), 2, "{partial:?}");
}

#[test]
fn detector_error_rates_are_honoured() {
    let t = tempfile::tempdir().unwrap();
    let path = write(
        &t,
        "duration_s = 100.0\n[camera.detector]\nmiss_rate = 0.3\nfalse_positives_per_frame = 0.5\n\
         class_confusion = 0.2\n[[objects]]\nclass = \"car\"\nwaypoints = [[0.0, 0.0, 12.0]]\n",
    );
    let mut cam = LiveCamera::new(&path, 4).unwrap();
    let mut d = Box::new(CameraDetections::EMPTY);
    let (mut hits, mut confused, mut fps) = (0, 0, 0);
    let n = 2000;
    for j in 0..n {
        cam.frame(j, &mut d);
        for x in d.as_slice() {
            // The car's box is centred near u = 315; false positives land anywhere.
            let is_car = (x.ground_u - 315.0).abs() < 20.0
                && x.v1 > 270.0
                && x.v1 < 340.0
                && x.confidence > 0.6;
            if is_car {
                hits += 1;
                if x.class != ObjectClass::Car as u8 {
                    confused += 1;
                }
            } else {
                fps += 1;
            }
        }
    }
    let hit_rate = hits as f64 / n as f64;
    assert!((hit_rate - 0.7).abs() < 0.05, "hit rate {hit_rate}");
    let conf_rate = confused as f64 / hits as f64;
    assert!((conf_rate - 0.2).abs() < 0.05, "confusion rate {conf_rate}");
    let fp_rate = fps as f64 / n as f64;
    assert!(
        (fp_rate - 0.5).abs() < 0.1,
        "false positives per frame {fp_rate}"
    );
}

#[test]
fn scenario_errors_name_the_field() {
    let e = Scenario::parse("duration_s = 1.0\n[radar]\nheigth_m = 1.0\n", "bad.toml").unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, ScenarioError::Toml { .. })
            && msg.contains("bad.toml")
            && msg.contains("heigth_m"),
        "{msg}"
    );
    assert!(msg.contains("line 3") || msg.contains(":3:"), "{msg}");
    let e = Scenario::parse(
        "duration_s = 1.0\n[[objects]]\nclass = \"car\"\nwaypoints = [[1.0, 0.0, 5.0], [0.5, 0.0, 6.0]]\n",
        "w.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("objects[0].waypoints") && e.contains("increase"),
        "{e}"
    );
    for (extra, reason) in [
        (
            "path_m = [[0.0, 5.0], [4.0, 5.0]]\nspeed_mps = 1.0\nturn_radius_m = -1.0",
            "[0, 1000]",
        ),
        (
            "waypoints = [[0.0, 0.0, 5.0]]\nturn_radius_m = 2.0",
            "path_m",
        ),
    ] {
        let e = Scenario::parse(
            &format!("duration_s = 1.0\n[[objects]]\nclass = \"car\"\n{extra}\n"),
            "t.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("objects[0].turn_radius_m") && e.contains(reason),
            "{e}"
        );
    }
    let e = Scenario::parse(
        "duration_s = 1.0\n[[objects]]\nclass = \"dog\"\nwaypoints = [[0.0, 0.0, 5.0]]\n",
        "c.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dog"), "{e}");
    let e = Scenario::parse("duration_s = -1.0\n", "d.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("duration_s"), "{e}");
    let e = Scenario::parse("duration_s = 1.0\n[radar]\ncfg = \"nope.cfg\"\n", "r.toml")
        .unwrap()
        .radar_config()
        .unwrap_err()
        .to_string();
    assert!(e.contains("radar.cfg") && e.contains("nope.cfg"), "{e}");
    let e = Scenario::load("no-such-preset").unwrap_err().to_string();
    assert!(
        e.contains("controlled-1") && e.contains("decalibration"),
        "{e}"
    );
    // Every shipped preset file equals its embedded copy and validates.
    for (name, text) in rcmot_sim::PRESETS {
        let file = std::fs::read_to_string(format!(
            "{}/scenarios/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        assert_eq!(&file, text, "{name}");
        let s = Scenario::parse(text, name).unwrap();
        assert_eq!(s.name, *name);
        // Round trip of the resolved form.
        let back = Scenario::parse(&s.to_toml(), "resolved").unwrap();
        assert_eq!(back.objects, s.objects, "{name}");
    }
}
