//! A crafted person/car encounter: the two approach each other on the same line, meet, and both
//! turn back. A constant-velocity prediction carries each track through the meeting point, so
//! without the category-consistency check the tracks take the other object (IDs swap); with the
//! check each track keeps its own class's detections.

use rcmot_track::{Measurement, TrackConfig, Tracker};
use shm_types::{ObjectClass, Track, TrackerKind, Tracks};

const DT_NS: u64 = 33_333_333;

/// Positions of person and car at frame `k` (1.5 m/s towards each other, meet at x = 0 at
/// frame 80, then reverse).
fn truth(k: u64) -> [(ObjectClass, f64, f64); 2] {
    let t = k as f64 / 30.0;
    let t_meet = 80.0 / 30.0;
    let s = if t <= t_meet { t } else { 2.0 * t_meet - t };
    [
        (ObjectClass::Person, -4.0 + 1.5 * s, 10.0),
        (ObjectClass::Car, 4.0 - 1.5 * s, 10.0),
    ]
}

/// Runs the encounter and returns, at the start and at the end, the id of the track nearest
/// to the person and to the car.
fn run(category_check: bool) -> ([u64; 2], [u64; 2]) {
    let mut cfg = TrackConfig::default();
    cfg.gate.category_check = category_check;
    let mut tracker = Tracker::new(TrackerKind::Fusion, &cfg);
    let mut out = Box::new(Tracks::EMPTY);
    let nearest = |out: &Tracks, x: f64, y: f64| -> u64 {
        out.as_slice()
            .iter()
            .min_by(|a, b| {
                let da = (a.x_m as f64 - x).hypot(a.y_m as f64 - y);
                let db = (b.x_m as f64 - x).hypot(b.y_m as f64 - y);
                da.total_cmp(&db)
            })
            .map_or(0, |t| t.id)
    };
    let mut first = [0; 2];
    for k in 0..160u64 {
        let meas = truth(k).map(|(class, x, y)| {
            Measurement::isotropic(x, y, 0.15, class, Track::SRC_RADAR | Track::SRC_CAMERA)
        });
        tracker.update(k * DT_NS, &meas, &cfg);
        tracker.write(&mut out, &cfg);
        if k == 20 {
            let [p, c] = truth(k);
            first = [nearest(&out, p.1, p.2), nearest(&out, c.1, c.2)];
        }
    }
    let [p, c] = truth(159);
    (first, [nearest(&out, p.1, p.2), nearest(&out, c.1, c.2)])
}

#[test]
fn category_check_prevents_the_id_swap() {
    let (start, end) = run(true);
    assert_ne!(start[0], start[1]);
    assert!(start[0] != 0 && start[1] != 0);
    assert_eq!(start, end, "with the check the ids stay with their objects");
}

#[test]
fn without_category_check_the_ids_swap() {
    let (start, end) = run(false);
    assert_ne!(start[0], start[1]);
    assert_eq!(
        [start[1], start[0]],
        end,
        "without the check the tracks follow the prediction through the turn"
    );
}
