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
            rot_columns: 3,
            ..TrainConfig::default()
        };
        train(&robot, &ds, &cfg, &mut |_| true).unwrap()
    })
}

#[test]
fn default_distinct_separates_isolated_roots_and_spaces_a_continuum() {
    use super::{Refine, DISTINCT_CONTINUUM as C, DISTINCT_ISOLATED as I};
    let d = SolveConfig::default();
    assert_eq!([d.distinct_for(6, true), d.distinct_for(7, true), d.distinct_for(3, false)], [I, C, C]);
    let raw = SolveConfig { refine: Refine::None, ..d.clone() };
    assert_eq!(raw.distinct_for(6, true), C, "raw samples are not roots");
    let set = SolveConfig { distinct: Some(0.3), ..d.clone() };
    assert_eq!([set.distinct_for(6, true), set.distinct_for(7, false)], [0.3, 0.3]);
    for bad in [f64::NAN, -0.1, f64::INFINITY] {
        assert!(SolveConfig { distinct: Some(bad), ..d.clone() }.validate().is_err(), "{bad}");
    }
}

#[test]
fn pose_solutions_are_exact_distinct_collision_free_and_in_limits() {
    let m = ur5_pose_model();
    let robot = &m.robot;
    // Conditioned on the position and all three rotation columns.
    assert_eq!(m.generator.input_dim(), 12 + 8 + m.noise_dim());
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
                assert!(o[0].is_nan() || joint_distance(q, o) >= super::DISTINCT_ISOLATED);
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

#[test]
fn distinct_set_answers_as_a_linear_scan() {
    use super::distinct::Distinct;
    use crate::rng::{stream, uniform};
    // Cells 2·delta wide: 10, 1, 1, -, 3141 of them; 2 and 3 (the neighbours of a cell on
    // either side coincide or touch), and delta a fifth of π (cells exactly 2·delta wide).
    for (dof, delta) in [
        (7, 0.3),
        (3, 2.5),
        (2, 4.0),
        (6, 0.0),
        (7, 1e-3),
        (4, 1.2),
        (5, 0.9),
        (7, std::f64::consts::PI / 5.0),
    ] {
        let mut r = stream(4, dof as u64, 0);
        let mut set = Distinct::new(delta);
        let mut scan: Vec<Cand> = Vec::new();
        for t in 0..600 {
            // Values cluster near ±π so the wrap-around cells are exercised.
            let q: Vec<f64> = (0..dof)
                .map(|_| if t % 3 == 0 { uniform(&mut r, 2.9, 3.5) } else { uniform(&mut r, -3.4, 3.4) })
                .collect();
            let error = uniform(&mut r, 0.0, 1.0);
            let c = || Cand { q: q.clone(), error, rot: f64::NAN, collision: false };
            let near: Vec<usize> =
                (0..scan.len()).filter(|&j| joint_distance(&scan[j].q, &q) < delta).collect();
            match near[..] {
                [j] if error < scan[j].error => scan[j] = c(),
                [] => scan.push(c()),
                _ => {}
            }
            set.keep(c());
        }
        let got = set.into_vec();
        assert_eq!(got.len(), scan.len(), "dof {dof}, distinct {delta}");
        for (i, (a, b)) in got.iter().zip(&scan).enumerate() {
            assert_eq!(a.q, b.q);
            assert!(got[..i].iter().all(|o| joint_distance(&o.q, &a.q) >= delta), "not pairwise distinct");
        }
    }
}

#[test]
fn self_motion_walk_gives_many_distinct_exact_panda_solutions() {
    let m = crate::gan::testing::untrained_pose_model("panda");
    let robot = &m.robot;
    let poses = [
        robot.fk(&[0.2, -0.3, 0.1, -2.0, 0.2, 1.8, 0.6]),
        robot.fk(&[-0.5, 0.4, -0.3, -1.2, 0.4, 1.4, -0.3]),
    ];
    let (k, delta) = (300, 0.01);
    let cfg = SolveConfig {
        n_solutions: k,
        distinct: Some(delta),
        explore: 0,
        seeds: Seeds::Uniform,
        ..Default::default()
    };
    let sol = solve_poses(&m, &poses, &cfg).unwrap();
    let d = 7;
    for (i, pose) in poses.iter().enumerate() {
        let rows: Vec<&[f64]> =
            (0..k).map(|s| &sol.q[(i * k + s) * d..(i * k + s + 1) * d]).filter(|q| !q[0].is_nan()).collect();
        // 64 uniform seeds alone give at most 64; the walk along the self-motion gives more.
        assert!(rows.len() > 100, "pose {i}: only {} solutions", rows.len());
        for (a, q) in rows.iter().enumerate() {
            let (ep, er) = crate::kinematics::pose_error(pose, &robot.fk(q));
            assert!(ep <= 1e-6 && er <= 1e-6 && !robot.in_collision(q) && robot.check_limits(q).is_ok());
            assert!(rows[..a].iter().all(|o| joint_distance(q, o) >= delta));
        }
    }
}

/// The walk steps just over the threshold: neighbouring solutions along the self-motion are
/// about `distinct` apart, not two or more times it (steps of 0.01 rad at 0.005 before).
#[test]
fn self_motion_walk_packs_solutions_about_one_threshold_apart() {
    let m = crate::gan::testing::untrained_pose_model("panda");
    let robot = &m.robot;
    let pose = robot.fk(&[0.2, -0.3, 0.1, -2.0, 0.2, 1.8, 0.6]);
    for delta in [0.005, 0.05] {
        let cfg = SolveConfig {
            n_solutions: 200,
            distinct: Some(delta),
            explore: 0,
            seeds: Seeds::Uniform,
            ..Default::default()
        };
        let sol = solve_poses(&m, std::slice::from_ref(&pose), &cfg).unwrap();
        let rows: Vec<&[f64]> = sol.q.chunks(7).filter(|q| !q[0].is_nan()).collect();
        assert!(rows.len() > 100, "{delta}: only {} solutions", rows.len());
        let mut nearest: Vec<f64> = rows
            .iter()
            .enumerate()
            .map(|(a, q)| {
                let others = rows.iter().enumerate().filter(|(b, _)| *b != a);
                others.map(|(_, o)| joint_distance(q, o)).fold(f64::INFINITY, f64::min)
            })
            .collect();
        nearest.sort_by(f64::total_cmp);
        let median = nearest[nearest.len() / 2];
        assert!(median >= delta && median < 1.3 * delta, "{delta}: median neighbour {median}");
    }
}

#[test]
fn raw_pose_samples_are_returned_flagged_with_refine_none() {
    let m = crate::gan::testing::untrained_pose_model("panda");
    let robot = &m.robot;
    let poses = [robot.fk(&[0.2, -0.3, 0.1, -2.0, 0.2, 1.8, 0.6])];
    let k = 4;
    let cfg = SolveConfig { n_solutions: k, refine: Refine::None, ..Default::default() };
    let sol = solve_poses(&m, &poses, &cfg).unwrap();
    assert_eq!(sol.evaluations, 0);
    let raw = m.predict_poses(&poses, 1, 0).unwrap();
    assert!(raw.iter().all(|v| v.is_finite()));
    for s in 0..k {
        let q = &sol.q[s * 7..(s + 1) * 7];
        if q[0].is_nan() {
            continue;
        }
        let (ep, er) = crate::kinematics::pose_error(&poses[0], &robot.fk(q));
        assert_eq!((sol.error[s], sol.rot_error[s]), (ep, er));
        assert_eq!(sol.collision[s], robot.in_collision(q));
        assert_eq!(sol.valid[s], ep <= 1e-6 && er <= 1e-6 && !sol.collision[s]);
    }
    // An untrained generator is far off: nothing valid, and nothing polished.
    assert!(!sol.reachable[0] && sol.error[0] > 1e-3);
}

/// The shipped Panda model given a robot with an obstacle (`IkModel::with_robot`): every
/// valid solution clears it, though solutions of the model without it hit it; the model's
/// own robot is unchanged; a robot with other kinematics is refused, naming what differs.
#[test]
fn with_robot_solves_around_an_added_obstacle() {
    use crate::collision::{Obstacle, ObstacleShape};
    use nalgebra::Matrix3;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/panda-pose.safetensors");
    let (model, _) = crate::gan::load(std::path::Path::new(path)).unwrap();
    let mut robot = model.robot.clone();
    let ball = Obstacle::new(
        "ball",
        ObstacleShape::Sphere { radius: 0.12 },
        Matrix3::identity(),
        Vector3::new(0.35, 0.0, 0.45),
    );
    robot.collision_mut().add_obstacle(ball.unwrap());
    let scene = model.with_robot(&robot).unwrap();
    assert!(model.robot.collision().obstacles().is_empty());
    let data = Dataset::generate(&model.robot, 60, 21, true).unwrap();
    let poses: Vec<_> = data.q.chunks_exact(7).map(|q| model.robot.fk(q)).collect();
    let cfg = SolveConfig { n_solutions: 8, ..SolveConfig::default() };
    let valid_rows = |s: &Solutions| -> Vec<Vec<f64>> {
        (0..s.n * s.k).filter(|&r| s.valid[r]).map(|r| s.q[r * s.dof..(r + 1) * s.dof].to_vec()).collect()
    };
    let plain = valid_rows(&solve_poses(&model, &poses, &cfg).unwrap());
    let hits = plain.iter().filter(|q| robot.in_collision(q)).count();
    assert!(hits > 0, "no solution of the plain model hits the ball: the test checks nothing");
    let s = solve_poses(&scene, &poses, &cfg).unwrap();
    let around = valid_rows(&s);
    assert!(around.iter().all(|q| !robot.in_collision(q)));
    let solved = s.reachable.iter().filter(|&&r| r).count();
    eprintln!("{hits} of {} plain solutions hit the ball; with it {solved}/60 poses solved", plain.len());
    assert!(solved >= 40, "{solved}/60");
    let ur5 = crate::robot::preset("ur5").unwrap();
    let e = model.with_robot(&ur5).unwrap_err().to_string();
    assert!(e.contains("differs from the model's"), "{e}");
}

#[test]
fn an_empty_batch_solves_to_an_empty_result_and_options_are_still_checked() {
    let m = trained();
    let sol = solve(m, &[], &SolveConfig { n_solutions: 4, ..Default::default() }).unwrap();
    assert_eq!((sol.n, sol.k, sol.dof), (0, 4, 3));
    assert!(sol.q.is_empty() && sol.valid.is_empty() && sol.reachable.is_empty());
    assert_eq!(sol.evaluations, 0);
    // A bad option or the wrong target kind is still an error with no targets to solve.
    assert!(solve(m, &[], &SolveConfig { tol: f64::NAN, ..Default::default() }).is_err());
    assert!(solve_poses(m, &[], &SolveConfig::default()).is_err());
    let p = crate::gan::testing::untrained_pose_model("panda");
    let sol = solve_poses(&p, &[], &SolveConfig::default()).unwrap();
    assert_eq!((sol.n, sol.dof), (0, 7));
    assert!(sol.q.is_empty() && sol.rot_error.is_empty());
    assert!(solve(&p, &[], &SolveConfig::default()).is_err());
}
