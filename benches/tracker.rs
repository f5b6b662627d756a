//! One fusion-tracker update with 50 detections × 50 tracks (budget ≤ 200 µs median), plus the
//! whole `TrackNode` step (radar + camera + fusion trackers) for the same scene.
//!
//! `cargo bench -p rcmot-workspace --bench tracker`

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rcmot_sim::synthetic::SyntheticScene;
use rcmot_track::FrameView;
use rcmot_track::fusion::{Fuser, NoCfd};
use rcmot_track::{MAX_MEASUREMENTS, TrackConfig, TrackNode, Tracker};
use shm_types::{CameraDetections, RadarDetections, TrackerKind, Tracks};
use std::hint::black_box;

fn view<'a>(r: &'a RadarDetections, c: &'a [shm_types::CameraDetection]) -> FrameView<'a> {
    FrameView {
        t_radar_ns: r.frame.t_capture_ns,
        t_camera_ns: r.frame.t_capture_ns,
        radar: r.as_slice(),
        camera: c,
        image_width: 640,
        image_height: 480,
    }
}

fn bench(c: &mut Criterion) {
    // Defaults, except that the synthetic scene's 50 objects (random, some within 2 m of each
    // other with the same Doppler) must stay 50 tracks: clustering and coalescence are made
    // too tight to fire — their loops still run at full cost.
    let mut cfg = TrackConfig::default();
    cfg.cluster.distance_m = 0.2;
    cfg.merge.distance_m = 0.2;
    cfg.merge.distance_vehicle_m = 0.2;
    cfg.birth.same_body_m = 0.2;
    cfg.birth.same_body_vehicle_m = 0.2;
    // The scene spans ±76° (x ≤ 12 m at y ≥ 3 m).
    cfg.cluster.max_azimuth_deg = 90.0;
    // Objects moving across the line of sight would be held back for the clutter map's
    // first 3 s (the bench warms up for 1 s).
    cfg.static_tracks.hide = false;
    let calib = SyntheticScene::calibration();

    // Fusion tracker fed with 50 fused measurements (radar detections), 50 confirmed tracks.
    let mut scene = SyntheticScene::new(50, 1);
    let mut radar = Box::new(RadarDetections::EMPTY);
    let mut camera = Box::new(CameraDetections::EMPTY);
    let mut fuser = Fuser::new(&cfg);
    let mut meas = Vec::with_capacity(MAX_MEASUREMENTS);
    let mut tracker = Tracker::new(TrackerKind::Fusion, &cfg);
    let mut out = Box::new(Tracks::EMPTY);
    for _ in 0..30 {
        scene.step(&mut radar, &mut camera);
        fuser.fuse(
            &view(&radar, &camera.as_slice()[..0]),
            Some(&calib),
            &mut NoCfd,
            &cfg,
            &mut meas,
        );
        tracker.update(scene.t_ns(), &meas, &cfg);
    }
    tracker.write(&mut out, &cfg);
    assert!(out.count >= 45, "only {} tracks", out.count);
    // Each iteration takes the next frame (generated, and for the update alone fused, in the
    // untimed setup), so the 50 tracks stay matched to their 50 objects however long criterion
    // runs.
    let mut frame = |scene: &mut SyntheticScene| {
        scene.step(&mut radar, &mut camera);
        (scene.t_ns(), radar.clone(), camera.clone())
    };
    c.bench_function("fusion_tracker_update_50x50", |b| {
        b.iter_batched_ref(
            || {
                let (t, r, _) = frame(&mut scene);
                fuser.fuse(&view(&r, &[]), Some(&calib), &mut NoCfd, &cfg, &mut meas);
                (t, meas.clone())
            },
            |(t, m)| tracker.update(*t, black_box(m), &cfg),
            BatchSize::SmallInput,
        )
    });
    tracker.write(&mut out, &cfg);
    assert!(out.count >= 45, "after the bench: {} tracks", out.count);

    // Fusion step including detection-level fusion of 50 radar + 50 camera detections.
    let mut fuser2 = Fuser::new(&cfg);
    let mut meas2 = Vec::with_capacity(MAX_MEASUREMENTS);
    c.bench_function("fuse_and_update_50r_50c_50tracks", |b| {
        b.iter_batched_ref(
            || frame(&mut scene),
            |(t, r, cam)| {
                // As the node does: the tracks anchor the radar clustering.
                tracker.anchors(*t, &cfg, fuser2.track_anchors());
                fuser2.fuse(
                    &view(r, cam.as_slice()),
                    Some(&calib),
                    &mut NoCfd,
                    &cfg,
                    &mut meas2,
                );
                tracker.update(*t, black_box(&meas2), &cfg);
            },
            BatchSize::SmallInput,
        )
    });
    tracker.write(&mut out, &cfg);
    assert!(out.count >= 45, "after the bench: {} tracks", out.count);

    // Whole node step: radar, camera and fusion trackers on a moving 50-object scene; and the
    // same without track-anchored clustering (`cluster.track_split_mps` = 0: one clustering
    // pass shared by the fusion and radar trackers), the cost of that feature as a ratio.
    let mut no_anchors = cfg;
    no_anchors.cluster.track_split_mps = 0.0;
    for (name, cfg) in [
        ("track_node_step_50_objects", cfg),
        ("track_node_step_50_objects_no_track_anchors", no_anchors),
    ] {
        let mut node = TrackNode::new(cfg).unwrap_or_else(|e| panic!("{e}"));
        node.on_calibration(&calib);
        let mut scene = SyntheticScene::new(50, 2);
        let mut outs = Box::new([Tracks::EMPTY; 3]);
        let mut step = |node: &mut TrackNode| {
            scene.step(&mut radar, &mut camera);
            let t = scene.t_ns();
            node.on_camera(&camera, t);
            node.on_radar(&radar, t);
            while node.poll(t, &mut outs) {}
        };
        for _ in 0..30 {
            step(&mut node);
        }
        c.bench_function(name, |b| b.iter(|| step(&mut node)));
        let n = outs.iter().map(|o| o.count).collect::<Vec<_>>();
        assert!(
            n[2] >= 45,
            "{name}: after the bench: radar/camera/fusion {n:?} tracks"
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
