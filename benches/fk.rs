//! Kinematics latency and throughput: single FK (pose and position), batch FK, Jacobian,
//! analytic IK of paper-arm. Goals (issue 2): single FK ≤ 100 ns, analytic IK ≤ 200 ns.
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ganpso_rs::kinematics::{paper_arm_ik, position_batch};
use ganpso_rs::robot::preset;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let arm = preset("paper-arm").unwrap();
    let q = [0.3, 0.5, -0.4];
    c.bench_function("fk/paper-arm/pose", |b| b.iter(|| black_box(arm.fk(black_box(&q)))));
    c.bench_function("fk/paper-arm/position", |b| b.iter(|| black_box(arm.position(black_box(&q)))));
    let panda = preset("panda").unwrap();
    let q7 = [0.1, -0.3, 0.2, -1.5, 0.3, 1.2, 0.4];
    c.bench_function("fk/panda/pose", |b| b.iter(|| black_box(panda.fk(black_box(&q7)))));
    let mut j = [0.0; 18];
    c.bench_function("jacobian/paper-arm", |b| b.iter(|| black_box(arm.jacobian(black_box(&q), &mut j))));
    let x = arm.position(&q);
    let mut out = [0.0; 12];
    c.bench_function("analytic_ik/paper-arm", |b| {
        b.iter(|| black_box(paper_arm_ik(&arm, black_box(&x), &mut out)))
    });
    let n = 100_000;
    let qs: Vec<f64> = (0..n * 3).map(|i| ((i * 7919) % 1000) as f64 * 0.006 - 3.0).collect();
    let mut g = c.benchmark_group("fk_batch");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("paper-arm/position/100k", |b| {
        b.iter_batched(|| (), |_| black_box(position_batch(&arm, &qs).unwrap()), BatchSize::SmallInput)
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
