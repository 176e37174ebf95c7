//! Full-pose IK on the Franka Panda with the shipped model (issue 13 goals: first solution
//! ≤ 25 µs median, batch ≥ 40 000 solves/s, 1 000 distinct solutions of one pose ≤ 20 ms).
//! Poses: FK of random in-limit, collision-free configurations (seed 12345), cycled one per
//! iteration so the figure averages easy and hard poses. `GANPSO_BENCH_MODEL=path` benches
//! another pose model.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan;
use ganpso_rs::kinematics::Frame;
use ganpso_rs::solver::{solve_poses, SolveConfig};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let path = std::env::var("GANPSO_BENCH_MODEL").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/panda-pose.safetensors").into()
    });
    let (model, _) = gan::load(std::path::Path::new(&path)).unwrap();
    let robot = &model.robot;
    let data = Dataset::generate(robot, 2000, 12345, true).unwrap();
    let poses: Vec<Frame> = data.q.chunks_exact(robot.dof()).map(|q| robot.fk(q)).collect();
    let one = SolveConfig { n_solutions: 1, explore: 0, ..SolveConfig::default() };
    let many = SolveConfig { n_solutions: 1000, distinct: Some(0.005), ..SolveConfig::default() };
    let s = solve_poses(&model, &poses, &one).unwrap();
    eprintln!(
        "solve_pose bench: {}: {}/{} poses solved (1e-6 m, 1e-6 rad, collision-free)",
        robot.name(),
        s.reachable.iter().filter(|&&r| r).count(),
        s.n
    );
    let mut g = c.benchmark_group("solve_pose");
    let mut i = 0usize;
    g.bench_function(format!("{}/1pose/n1", robot.name()), |b| {
        b.iter(|| {
            let t = &poses[i % 256..i % 256 + 1];
            i += 1;
            black_box(solve_poses(&model, black_box(t), &one).unwrap().n)
        })
    });
    g.sample_size(20);
    let mut i = 0usize;
    g.bench_function(format!("{}/1pose/n1000_distinct0.005", robot.name()), |b| {
        b.iter(|| {
            let t = &poses[i % 20..i % 20 + 1];
            i += 1;
            black_box(solve_poses(&model, black_box(t), &many).unwrap().valid.iter().filter(|&&v| v).count())
        })
    });
    g.finish();
    let mut g = c.benchmark_group("solve_pose_batch");
    g.sample_size(10);
    g.throughput(Throughput::Elements(poses.len() as u64));
    g.bench_function(format!("{}/2000/n1", robot.name()), |b| {
        b.iter(|| black_box(solve_poses(&model, &poses, &one).unwrap().n))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
