//! Raw generator prediction G(x, z) of `IkModel` (no swarm) on paper-arm. Goals (issue 4):
//! batch-1 latency well under the paper's 0.028 ms; batch 10 000 as throughput. The weights
//! are untrained: the cost of a forward pass does not depend on their values.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{decode_q, IkModel, TrainConfig};
use ganpso_rs::nn::Float;
use ganpso_rs::preset;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let arm = preset("paper-arm").unwrap();
    let model = IkModel::new(&arm, &TrainConfig::default()).unwrap();
    let targets = Dataset::generate(&arm, 10_000, 7, true).unwrap().x;
    let x1 = &targets[..3];
    c.bench_function("predict/paper-arm/1", |b| {
        b.iter(|| black_box(model.predict(black_box(x1), 1, 0).unwrap()))
    });

    // The allocation-free batch-1 path the solver takes per candidate: fill the input row,
    // one `forward_one`, decode the (cos, sin) pairs into clamped angles.
    let mut ws = model.generator.workspace1();
    let mut input = vec![0.25 as Float; model.generator.input_dim()];
    let mut q = vec![0.0; model.dof()];
    let s = model.x_scale();
    c.bench_function("predict/paper-arm/forward_one+decode", |b| {
        b.iter(|| {
            for k in 0..3 {
                input[k] = (black_box(x1[k]) * s) as Float;
            }
            decode_q(model.generator.forward_one(&input, 0, &mut ws), model.robot.limits(), &mut q);
            black_box(q[0])
        })
    });

    let mut g = c.benchmark_group("predict_batch");
    g.throughput(Throughput::Elements(10_000));
    g.bench_function("paper-arm/10k", |b| {
        b.iter(|| black_box(model.predict(black_box(&targets), 1, 0).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
