//! The full solver (generator samples → swarm refinement + polish → collision filter) on
//! paper-arm. Goals (issue 6): one target, one solution ≤ 50 µs; ≥ 20 000 targets/s in batch.
//!
//! The cost depends on how good the generator is (an untrained one leaves the swarm, and
//! often the wide fallback, all the work), so the setup trains a small model first: 7 200
//! samples, 60 epochs of the default GAN-PSO recipe (~10 s on 2 cores). Set
//! `GANPSO_BENCH_MODEL=path` to bench a saved model file instead.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{self, IkModel, TrainConfig};
use ganpso_rs::preset;
use ganpso_rs::solver::{solve, SolveConfig};
use std::hint::black_box;
use std::time::Instant;

fn model() -> IkModel {
    let arm = preset("paper-arm").unwrap();
    if let Ok(path) = std::env::var("GANPSO_BENCH_MODEL") {
        eprintln!("solve bench: model loaded from {path}");
        return gan::load(std::path::Path::new(&path)).unwrap().0;
    }
    let t = Instant::now();
    let data = Dataset::generate(&arm, 7200, 0, true).unwrap();
    let cfg = TrainConfig { epochs: 60, ..Default::default() };
    let m = gan::train(&arm, &data, &cfg, &mut |_| true).unwrap();
    let err = m.history.val_error.last().copied().unwrap_or(f64::NAN);
    eprintln!(
        "solve bench: trained {} epochs ({}) in {:.1} s, raw validation error {:.2} mm",
        cfg.epochs,
        cfg.mode.name(),
        t.elapsed().as_secs_f64(),
        err * 1e3
    );
    m
}

fn bench(c: &mut Criterion) {
    let model = model();
    let arm = &model.robot;
    // Reachable targets (each has a collision-free configuration), not seen in training.
    let targets = Dataset::generate(arm, 2000, 99, true).unwrap().x;
    let one = SolveConfig { n_solutions: 1, ..SolveConfig::default() };
    let eight = SolveConfig { n_solutions: 8, ..SolveConfig::default() };
    for (name, cfg) in [("n1", &one), ("n8", &eight)] {
        let s = solve(&model, &targets, cfg).unwrap();
        let solved = s.reachable.iter().filter(|&&r| r).count();
        let found = s.valid.iter().filter(|&&v| v).count();
        eprintln!(
            "solve bench: {name}: {solved}/{} targets solved, {found} valid solutions, {:.0} swarm evaluations/target",
            s.n,
            s.evaluations as f64 / s.n as f64
        );
    }

    // Single-target latency, cycling through 256 different targets (one per iteration) so
    // the figure is an average over easy and hard targets, not one lucky target.
    let mut g = c.benchmark_group("solve");
    for (name, cfg) in [("paper-arm/1target/n1", &one), ("paper-arm/1target/n8", &eight)] {
        let mut i = 0usize;
        g.bench_function(name, |b| {
            b.iter(|| {
                let t = &targets[3 * i..3 * i + 3];
                i = (i + 1) % 256;
                black_box(solve(&model, black_box(t), cfg).unwrap().evaluations)
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("solve_batch");
    g.sample_size(10);
    g.throughput(Throughput::Elements(2000));
    g.bench_function("paper-arm/2000/n1", |b| b.iter(|| black_box(solve(&model, &targets, &one).unwrap().n)));
    g.bench_function("paper-arm/2000/n8", |b| {
        b.iter(|| black_box(solve(&model, &targets, &eight).unwrap().n))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
