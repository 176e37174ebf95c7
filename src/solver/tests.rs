use super::*;
use crate::dataset::Dataset;
use crate::gan::testing::trained;
use crate::metrics::joint_distance;

#[test]
fn solver_returns_distinct_exact_collision_free_solutions() {
    let m = trained();
    let robot = &m.robot;
    let test = Dataset::generate(robot, 200, 77, true).unwrap();
    let sol = solve(m, &test.x, &SolveConfig { n_solutions: 8, ..Default::default() }).unwrap();
    let (k, d) = (8, 3);
    for i in 0..200 {
        assert!(sol.reachable[i], "target {i} unsolved");
        let mut prev = -1.0;
        for s in 0..k {
            let r = i * k + s;
            let q = &sol.q[r * d..(r + 1) * d];
            if q[0].is_nan() {
                assert!(!sol.valid[r]);
                continue;
            }
            assert!(sol.valid[r] && sol.error[r] <= 1e-6 && !robot.in_collision(q));
            assert!(sol.error[r] >= prev);
            prev = sol.error[r];
            for t in 0..s {
                let o = &sol.q[(i * k + t) * d..(i * k + t + 1) * d];
                if !o[0].is_nan() {
                    assert!(joint_distance(q, o) >= 0.1);
                }
            }
        }
    }
    // Unreachable target → reported, NaN target → error.
    let far = solve(m, &[1.0, 0.0, 0.0, test.x[0], test.x[1], test.x[2]], &SolveConfig::default()).unwrap();
    assert!(!far.reachable[0] && far.reachable[1]);
    assert!(far.q[..24].iter().all(|v| v.is_nan()));
    assert!(solve(m, &[f64::NAN, 0.0, 0.0], &SolveConfig::default()).is_err());
    // Determinism of solve across threads.
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| solve(m, &test.x, &SolveConfig::default()).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(
        a.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        b.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let raw = solve(m, &test.x[..30], &SolveConfig { refine: Refine::None, ..Default::default() }).unwrap();
    assert!(raw.error.iter().filter(|e| !e.is_nan()).all(|e| *e > 0.0));
}

/// A short pose-conditioned training on the UR5 (8 codes for its 8 branches).
fn ur5_pose_model() -> &'static IkModel {
    use crate::gan::{train, Mode, Target, TrainConfig};
    static M: std::sync::OnceLock<IkModel> = std::sync::OnceLock::new();
    M.get_or_init(|| {
        let robot = crate::robot::preset("ur5").unwrap();
        let ds = Dataset::generate(&robot, 4000, 5, true).unwrap();
        let cfg = TrainConfig {
            epochs: 8,
            mode: Mode::Gan,
            target: Target::Pose,
            codes: 8,
            hidden: vec![128, 128, 128],
            ..TrainConfig::default()
        };
        train(&robot, &ds, &cfg, &mut |_| true).unwrap()
    })
}

#[test]
fn pose_solutions_are_exact_distinct_collision_free_and_in_limits() {
    let m = ur5_pose_model();
    let robot = &m.robot;
    let test = Dataset::generate(robot, 60, 91, true).unwrap();
    let poses: Vec<_> = test.q.chunks_exact(6).map(|q| robot.fk(q)).collect();
    let k = 8;
    let sol = solve_poses(m, &poses, &SolveConfig { n_solutions: k, ..Default::default() }).unwrap();
    let mut found = 0;
    for (i, pose) in poses.iter().enumerate() {
        assert!(sol.reachable[i], "pose {i} unsolved");
        for s in 0..k {
            let r = i * k + s;
            let q = &sol.q[r * 6..(r + 1) * 6];
            if q[0].is_nan() {
                continue;
            }
            found += 1;
            let (ep, er) = crate::kinematics::pose_error(pose, &robot.fk(q));
            assert!(sol.valid[r] && ep <= 1e-6 && er <= 1e-6 && !robot.in_collision(q));
            assert!((ep - sol.error[r]).abs() < 1e-15 && (er - sol.rot_error[r]).abs() < 1e-15);
            assert!(robot.check_limits(q).is_ok());
            for t in 0..s {
                let o = &sol.q[(i * k + t) * 6..(i * k + t + 1) * 6];
                assert!(o[0].is_nan() || joint_distance(q, o) >= 0.1);
            }
        }
    }
    eprintln!("ur5 pose: {:.2} distinct solutions per pose", found as f64 / poses.len() as f64);
    // Thread-count independent.
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| solve_poses(m, &poses[..20], &SolveConfig::default()).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(
        a.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        b.q.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // Wrong target kind and the ablation seeds.
    assert!(crate::solver::solve(m, &[0.3, 0.1, 0.2], &SolveConfig::default()).is_err());
    let uni =
        solve_poses(m, &poses[..20], &SolveConfig { seeds: Seeds::Uniform, ..Default::default() }).unwrap();
    assert!(uni.reachable.iter().all(|&r| r));
    // An unreachable pose is reported, after bounded work.
    let far = crate::kinematics::Frame::translation(5.0, 0.0, 0.0);
    let s = solve_poses(m, &[far], &SolveConfig::default()).unwrap();
    assert!(!s.reachable[0] && s.q.iter().all(|v| v.is_nan()));
}

#[test]
fn oversized_solve_options_are_resource_errors() {
    let bad = [
        SolveConfig { n_solutions: 1 << 62, ..Default::default() },
        SolveConfig { n_solutions: 1_000_000_000, ..Default::default() },
        SolveConfig { candidates: 1_000_000_000, ..Default::default() },
        SolveConfig { explore: 1_000_000_000, ..Default::default() },
    ];
    for c in bad {
        assert!(matches!(c.validate().unwrap_err(), Error::Resource { .. }));
    }
}
