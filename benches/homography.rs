//! RANSAC homography from 500 pairs with 30 % outliers (budget: ≤ 5 ms median), plus the
//! normalised DLT alone and the LM refinement's share, for comparison.
//!
//! `cargo bench --bench homography` (one core: `taskset -c 1 cargo bench --bench homography`).

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rcmot_calibrate::homography::{Homography, Ransac, RansacConfig, fit_dlt};
use std::hint::black_box;

/// 500 radar-plane → image pairs of a plausible camera, 30 % gross outliers, 1 px noise.
fn pairs() -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let h = Homography::from_array([545.0, 315.0, 0.0, 0.0, 250.0, 1635.0 * 0.545, 0.0, 1.0, 0.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let noise = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    while src.len() < 500 {
        let p = [rng.random_range(-8.0..8.0), rng.random_range(3.0..30.0)];
        let Some(q) = h.apply(p) else { continue };
        if src.len() % 10 < 3 {
            dst.push([rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)]);
        } else {
            dst.push([q[0] + noise.sample(&mut rng), q[1] + noise.sample(&mut rng)]);
        }
        src.push(p);
    }
    (src, dst)
}

fn bench(c: &mut Criterion) {
    let (src, dst) = pairs();
    let mut g = c.benchmark_group("homography_500_pairs_30pct_outliers");
    let mut ransac = Ransac::new(RansacConfig {
        threshold: 4.0,
        ..Default::default()
    });
    g.bench_function("ransac_refit_lm", |b| {
        b.iter(|| {
            black_box(
                ransac
                    .estimate(black_box(&src), black_box(&dst))
                    .map(|f| f.inliers),
            )
        })
    });
    let mut ransac_nolm = Ransac::new(RansacConfig {
        threshold: 4.0,
        refine_lm: false,
        ..Default::default()
    });
    g.bench_function("ransac_refit", |b| {
        b.iter(|| {
            black_box(
                ransac_nolm
                    .estimate(black_box(&src), black_box(&dst))
                    .map(|f| f.inliers),
            )
        })
    });
    g.bench_function("dlt_all_pairs", |b| {
        b.iter(|| black_box(fit_dlt(black_box(&src), black_box(&dst))))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
