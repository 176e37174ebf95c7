//! Particle swarm: one swarm on the classic test functions (50 particles, 1 000 updates, no
//! early stop — the settings of the pyswarms comparison in bench_python.py), and many small
//! independent swarms in parallel as the refinement uses them. Goal (issue 5): ≥ 20× faster
//! than pyswarms at equal or better cost.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::preset;
use ganpso_rs::pso::{builtin_bounds, minimize, minimize_many, Builtin, Problem, PsoConfig};
use ganpso_rs::refine::{RefineConfig, Refiner};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let cfg = PsoConfig { particles: 50, iterations: 1000, tol: 0.0, ..PsoConfig::default() };
    let mut g = c.benchmark_group("pso");
    g.sample_size(10);
    for kind in Builtin::ALL {
        for d in [10, 30] {
            let bounds = builtin_bounds(kind, d).unwrap();
            g.bench_function(format!("{}/{d}d/50x1000", kind.name()), |b| {
                b.iter(|| black_box(minimize(&kind, &bounds, &cfg, None).unwrap().best_cost))
            });
        }
    }
    g.finish();

    // 1 000 independent 3-D swarms of refinement size (50 particles, 30 updates).
    let small = PsoConfig { particles: 50, iterations: 30, tol: 0.0, ..PsoConfig::default() };
    let bounds = builtin_bounds(Builtin::Rastrigin, 3).unwrap();
    let problems: Vec<Problem<'_, Builtin>> =
        (0..1000).map(|_| Problem::new(Builtin::Rastrigin, &bounds)).collect();
    let mut g = c.benchmark_group("pso_many");
    g.sample_size(10);
    g.throughput(Throughput::Elements(problems.len() as u64));
    g.bench_function("rastrigin/3d/1000x(50x30)", |b| {
        b.iter(|| black_box(minimize_many(&problems, &small).unwrap().len()))
    });

    // Joint-space refinement W(G(z)) of 1 000 paper-arm samples: the swarm runs on every one
    // (no polish-first shortcut), seeded 0.3 rad away from a collision-free solution.
    let arm = preset("paper-arm").unwrap();
    let ds = Dataset::generate(&arm, 1000, 11, true).unwrap();
    let q0: Vec<f64> =
        ds.q.iter().enumerate().map(|(i, v)| v + if i % 2 == 0 { 0.3 } else { -0.3 }).collect();
    let rc = RefineConfig { polish_first: false, ..RefineConfig::default() };
    let refiner = Refiner::new(&arm, &rc, 0).unwrap();
    g.bench_function("refine/paper-arm/1000", |b| {
        b.iter(|| black_box(refiner.refine_many(&ds.x, &q0).unwrap().len()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
