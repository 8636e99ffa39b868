//! The drift watch's per-frame cost (issue 17): one stream's sequential test
//! (`ShiftTest::push` then `alarm`, the window full) — the watch runs three
//! per frame (A, B, T) on the context's worker, after the frame's detection.
//!
//!     cargo bench --bench watch
//!
//! See docs/performance.md ("Session 14") for the figures and the machine.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Matrix6, Vector6};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use vrparity::calibration::change::{Baseline, ShiftTest, ShiftTestConfig};

fn bench(c: &mut Criterion) {
    let sigma = Vector6::new(0.02, 0.02, 0.005, 0.0005, 0.003, 0.015);
    let cov = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
    let baseline = Baseline {
        mean: Vector6::zeros(),
        covariance: cov / 45.0,
        frame_information: cov.try_inverse().expect("positive definite"),
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let g = Normal::new(0.0, 1.0).expect("unit normal");
    let values: Vec<Vector6<f64>> = (0..1024)
        .map(|_| Vector6::from_fn(|k, _| g.sample(&mut rng) * sigma[k]))
        .collect();
    let mut test = ShiftTest::new(ShiftTestConfig::default(), baseline).expect("valid");
    for (i, v) in values
        .iter()
        .enumerate()
        .take(ShiftTestConfig::default().window)
    {
        test.push(i as i64, v, &cov);
    }
    let mut i = 0usize;
    c.bench_function("watch: one stream's push + alarm, window full", |b| {
        b.iter(|| {
            i += 1;
            test.push(i as i64, &values[i % values.len()], &cov);
            black_box(test.alarm())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
