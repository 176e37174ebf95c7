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
