//! Collision and dataset generation. Goals (issue 3): one paper-arm self-collision check
//! ≤ 300 ns; a 96 000-sample collision-free dataset ≤ 0.2 s.
use criterion::{criterion_group, criterion_main, Criterion};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::robot::preset;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let arm = preset("paper-arm").unwrap();
    let q = [0.3, 0.5, -0.4];
    c.bench_function("collision/paper-arm/in_collision", |b| {
        b.iter(|| black_box(arm.in_collision(black_box(&q))))
    });
    c.bench_function("collision/paper-arm/clearance", |b| b.iter(|| black_box(arm.clearance(black_box(&q)))));
    let panda = preset("panda").unwrap();
    let q7 = [0.1, -0.3, 0.2, -1.5, 0.3, 1.2, 0.4];
    c.bench_function("collision/panda/clearance", |b| b.iter(|| black_box(panda.clearance(black_box(&q7)))));
    let mut g = c.benchmark_group("dataset");
    g.sample_size(10);
    g.bench_function("paper-arm/96000/collision-free", |b| {
        b.iter(|| black_box(Dataset::generate(&arm, 96_000, 0, true).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
