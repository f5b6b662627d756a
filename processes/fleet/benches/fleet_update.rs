//! The fleet's work per site update with 4 rigs × 50 tracks: the four rigs' lists arriving
//! (association with the global tracks) plus one `update` (fusion, coasting, merging, output).
//! 100 objects on a 60 m × 60 m site, seen by 2 of the 4 rigs each (every rig holds 50 tracks).
//!
//! `cargo bench -p rcmot-fleet --bench fleet_update`

use criterion::{Criterion, criterion_group, criterion_main};
use rcmot_fleet::{FleetSection, FleetTracker, RigSection, empty_site_tracks};
use shm_types::{Track, Tracks};
use std::hint::black_box;

const PERIOD_NS: u64 = 33_333_333;

struct Scene {
    rigs: Vec<RigSection>,
    /// Object positions and velocities in the site frame.
    objects: Vec<([f64; 2], [f64; 2])>,
}

impl Scene {
    fn new() -> Self {
        let rigs = vec![
            RigSection::at("w", -30.0, 0.0, 90.0),
            RigSection::at("e", 30.0, 0.0, 270.0),
            RigSection::at("s", 0.0, -30.0, 0.0),
            RigSection::at("n", 0.0, 30.0, 180.0),
        ];
        // A fixed pseudo-random layout (LCG): 100 objects, 1..10 m/s.
        let mut s = 12345u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let objects = (0..100)
            .map(|_| {
                let p = [r() * 40.0 - 20.0, r() * 40.0 - 20.0];
                let a = r() * std::f64::consts::TAU;
                let v = 1.0 + 9.0 * r();
                (p, [v * a.cos(), v * a.sin()])
            })
            .collect();
        Self { rigs, objects }
    }

    /// Rig `i`'s list at frame `k`: the objects assigned to it (object j goes to rigs j % 4 and
    /// (j + 1) % 4), in the rig frame.
    fn list(&self, i: usize, k: u64, out: &mut Tracks) {
        out.clear();
        let dt = k as f64 * PERIOD_NS as f64 * 1e-9;
        let pose = self.rigs[i].pose();
        for (j, (p, v)) in self.objects.iter().enumerate() {
            if j % 4 != i && (j + 1) % 4 != i {
                continue;
            }
            // Bounce inside the square so that the scene stays put.
            let pos = [bounce(p[0] + v[0] * dt), bounce(p[1] + v[1] * dt)];
            let r = pose.rig_from_site(pos[0], pos[1]);
            let (s, c) = pose.yaw_deg.to_radians().sin_cos();
            out.push(Track {
                id: j as u64 + 1000 * i as u64,
                x_m: r[0] as f32,
                y_m: r[1] as f32,
                vx_mps: (c * v[0] - s * v[1]) as f32,
                vy_mps: (s * v[0] + c * v[1]) as f32,
                pos_std_m: 0.3,
                class: 3,
                state: 1,
                ..Default::default()
            });
        }
    }
}

fn bounce(x: f64) -> f64 {
    let m = (x + 20.0).rem_euclid(80.0);
    if m < 40.0 { m - 20.0 } else { 60.0 - m }
}

fn bench(c: &mut Criterion) {
    let scene = Scene::new();
    let mut fleet = FleetTracker::new(FleetSection::default(), &scene.rigs);
    let mut lists: Vec<Box<Tracks>> = (0..4).map(|_| Box::new(Tracks::EMPTY)).collect();
    let mut out = Box::new(empty_site_tracks());
    let mut k = 0u64;
    let mut step = |fleet: &mut FleetTracker, out: &mut shm_types::SiteTracks| {
        let t = 1_000_000_000 + k * PERIOD_NS;
        for (i, l) in lists.iter_mut().enumerate() {
            scene.list(i, k, l);
            assert_eq!(l.count, 50, "every rig holds 50 tracks");
            fleet.on_tracks(i, l, t, t);
        }
        fleet.update(t, out);
        k += 1;
    };
    for _ in 0..60 {
        step(&mut fleet, &mut out);
    }
    eprintln!(
        "warm: {} site tracks from 4 rigs x 50 tracks each",
        out.count
    );
    c.bench_function("fleet update, 4 rigs x 50 tracks", |b| {
        b.iter(|| {
            step(&mut fleet, &mut out);
            black_box(out.count);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
