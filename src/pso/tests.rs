//! Tests of the swarm: convergence on the classic functions, determinism across thread
//! counts, seeds, bounds, stopping rules and error paths.

use std::sync::atomic::{AtomicUsize, Ordering};

use super::*;
use crate::error::{Error, Result};

fn cfg(particles: usize, iterations: usize, seed: u64) -> PsoConfig {
    PsoConfig { particles, iterations, seed, ..PsoConfig::default() }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

/// Sphere shifted to `c`.
struct Shifted(Vec<f64>);

impl BatchObjective for Shifted {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        for (xi, o) in x.chunks_exact(d).zip(out.iter_mut()) {
            *o = xi.iter().zip(&self.0).map(|(a, c)| (a - c) * (a - c)).sum();
        }
        Ok(())
    }
}

#[test]
fn sphere_10d_converges() {
    let b = builtin_bounds(Builtin::Sphere, 10).unwrap();
    let r = minimize(&Builtin::Sphere, &b, &cfg(50, 1000, 1), None).unwrap();
    assert!(r.best_cost < 1e-8, "best {}", r.best_cost);
    assert!(r.best_x.iter().all(|v| v.abs() < 1e-4));
    assert_eq!(r.iterations, 1000);
    assert_eq!(r.history.len(), 1001);
    assert_eq!(r.evaluations, 50 * 1001);
    assert!(!r.converged);
}

#[test]
fn rosenbrock_2d_finds_one_one() {
    let b = builtin_bounds(Builtin::Rosenbrock, 2).unwrap();
    for seed in 0..5 {
        let r = minimize(&Builtin::Rosenbrock, &b, &cfg(50, 1000, seed), None).unwrap();
        assert!(r.best_cost < 1e-8, "seed {seed}: best {}", r.best_cost);
        assert!((r.best_x[0] - 1.0).abs() < 1e-3 && (r.best_x[1] - 1.0).abs() < 1e-3);
    }
}

#[test]
fn rastrigin_2d_finds_low_basin() {
    let b = builtin_bounds(Builtin::Rastrigin, 2).unwrap();
    let mut global = 0;
    for seed in 0..10 {
        let r = minimize(&Builtin::Rastrigin, &b, &cfg(50, 500, seed), None).unwrap();
        assert!(r.best_cost < 1.0 + 1e-9, "seed {seed}: best {}", r.best_cost);
        global += usize::from(r.best_cost < 1e-8);
    }
    assert!(global >= 7, "global minimum found by only {global}/10 seeds");
}

#[test]
fn history_is_non_increasing_and_counts_match() {
    let b = builtin_bounds(Builtin::Rastrigin, 5).unwrap();
    let r = minimize(&Builtin::Rastrigin, &b, &cfg(20, 200, 3), None).unwrap();
    assert!(r.history.windows(2).all(|w| w[1] <= w[0]));
    assert_eq!(*r.history.last().unwrap(), r.best_cost);
    assert_eq!(Builtin::Rastrigin.cost(&r.best_x), r.best_cost);
    assert!(r.history[0] > r.best_cost);
}

#[test]
fn per_particle_is_thread_count_independent() {
    let b = builtin_bounds(Builtin::Rastrigin, 6).unwrap();
    let f = PerParticle(|x: &[f64]| Builtin::Rastrigin.cost(x));
    let c = cfg(37, 150, 9);
    let one = in_pool(1, || minimize(&f, &b, &c, None).unwrap());
    let four = in_pool(4, || minimize(&f, &b, &c, None).unwrap());
    assert_eq!(one, four); // bit-identical best_x, best_cost, history
                           // Same streams as the sequential path and as the batch builtin.
    assert_eq!(one, minimize_seq(&f, &b, &c, None, 0).unwrap());
    assert_eq!(one, minimize(&Builtin::Rastrigin, &b, &c, None).unwrap());
    // Another seed or swarm index gives another run.
    assert_ne!(one.history, minimize_seq(&f, &b, &c, None, 1).unwrap().history);
}

#[test]
fn minimize_many_is_thread_count_independent_and_per_swarm() {
    let b = Bounds::uniform(3, -2.0, 2.0).unwrap();
    let probs: Vec<Problem<Shifted>> = (0..64)
        .map(|i| {
            let s = i as f64 / 64.0;
            Problem::new(Shifted(vec![s, -s, 0.5 * s]), &b)
        })
        .collect();
    let c = cfg(16, 60, 5);
    let one = in_pool(1, || minimize_many(&probs, &c).unwrap());
    let four = in_pool(4, || minimize_many(&probs, &c).unwrap());
    assert_eq!(one, four);
    for (i, (r, p)) in one.iter().zip(&probs).enumerate() {
        assert_eq!(*r, minimize_seq(&p.objective, &b, &c, None, i as u64).unwrap());
        assert!(r.best_cost < 1e-6, "swarm {i}: {}", r.best_cost);
        assert!(r.best_x.iter().zip(&p.objective.0).all(|(a, s)| (a - s).abs() < 1e-2));
    }
    // The closure form builds the same problems on demand.
    let lazy = in_pool(4, || {
        minimize_many_with(probs.len(), &c, |i| Ok(Problem::new(&probs[i].objective, &b))).unwrap()
    });
    assert_eq!(one, lazy);
}

#[test]
fn minimize_many_uses_each_swarms_bounds_and_init() {
    let b0 = Bounds::uniform(2, 1.0, 2.0).unwrap(); // optimum of the sphere at the corner (1, 1)
    let b1 = Bounds::uniform(2, -3.0, -2.0).unwrap(); // ... at (-2, -2)
    let b2 = builtin_bounds(Builtin::Sphere, 2).unwrap();
    let seed = [0.0, 0.0]; // the optimum
    let probs = [
        Problem::new(Builtin::Sphere, &b0),
        Problem::new(Builtin::Sphere, &b1),
        Problem::new(Builtin::Sphere, &b2).with_init(&seed),
    ];
    let r = minimize_many(&probs, &cfg(10, 50, 0)).unwrap();
    assert_eq!(r[0].best_x, vec![1.0, 1.0]);
    assert_eq!(r[1].best_x, vec![-2.0, -2.0]);
    assert_eq!(r[2].history[0], 0.0);
}

#[test]
fn init_seed_at_optimum_is_best_at_iteration_zero() {
    let b = builtin_bounds(Builtin::Rosenbrock, 4).unwrap();
    let init = Builtin::Rosenbrock.argmin(4);
    let r = minimize(&Builtin::Rosenbrock, &b, &cfg(20, 30, 0), Some(&init)).unwrap();
    assert_eq!(r.history[0], 0.0);
    assert_eq!(r.best_cost, 0.0);
    assert_eq!(r.best_x, init);
    // With a target, the run stops before any update.
    let c = PsoConfig { target_cost: Some(1e-12), ..cfg(20, 30, 0) };
    let r = minimize(&Builtin::Rosenbrock, &b, &c, Some(&init)).unwrap();
    assert_eq!((r.iterations, r.evaluations, r.converged), (0, 20, true));
}

#[test]
fn init_rows_are_clamped_and_used_in_order() {
    let b = Bounds::new(vec![-1.0, 0.0], vec![1.0, 2.0]).unwrap();
    let init = [5.0, -5.0, 0.25, 0.5];
    let first = std::sync::Mutex::new(Vec::new());
    let obj = BatchFn(|x: &[f64], _d: usize, out: &mut [f64]| {
        let mut f = first.lock().unwrap();
        if f.is_empty() {
            f.extend_from_slice(&x[..4]);
        }
        out.fill(1.0);
        Ok(())
    });
    minimize(&obj, &b, &cfg(5, 3, 0), Some(&init)).unwrap();
    assert_eq!(*first.lock().unwrap(), vec![1.0, 0.0, 0.25, 0.5]);
}

#[test]
fn every_evaluated_position_is_inside_the_box() {
    // Optimum far outside the box: particles keep hitting the walls.
    let b = Bounds::new(vec![1.0, -0.5, 3.0], vec![2.0, 0.5, 3.0]).unwrap();
    let outside = AtomicUsize::new(0);
    let evals = AtomicUsize::new(0);
    let obj = PerParticle(|x: &[f64]| {
        evals.fetch_add(1, Ordering::Relaxed);
        if !b.contains(x) {
            outside.fetch_add(1, Ordering::Relaxed);
        }
        (x[0] + 10.0).powi(2) + (x[1] - 7.0).powi(2) + x[2]
    });
    let c = PsoConfig { velocity_clamp: 1.0, inertia: 0.9, ..cfg(30, 200, 2) };
    let r = minimize(&obj, &b, &c, Some(&[9.0, 9.0, 9.0])).unwrap();
    assert_eq!(outside.load(Ordering::Relaxed), 0);
    assert_eq!(evals.load(Ordering::Relaxed), r.evaluations);
    assert_eq!(r.best_x, vec![1.0, 0.5, 3.0]);
}

#[test]
fn nan_costs_never_become_best() {
    // NaN on the half-space holding the true optimum.
    let b = builtin_bounds(Builtin::Sphere, 3).unwrap();
    let obj = PerParticle(|x: &[f64]| if x[0] < 0.5 { f64::NAN } else { Builtin::Sphere.cost(x) });
    let r = minimize(&obj, &b, &cfg(30, 300, 4), Some(&[0.0, 0.0, 0.0])).unwrap();
    assert!(r.best_cost.is_finite() && r.best_x[0] >= 0.5, "{r:?}");
    assert!(r.history.iter().all(|h| !h.is_nan()));
    // All NaN, or nothing written: best stays +inf and the tol rule does not fire.
    let c = PsoConfig { tol: 1e-3, patience: 5, ..cfg(8, 20, 0) };
    let nan = PerParticle(|_: &[f64]| f64::NAN);
    let silent = BatchFn(|_: &[f64], _: usize, _: &mut [f64]| Ok(()));
    for obj in [&nan as &dyn BatchObjective, &silent] {
        let r = minimize(obj, &b, &c, None).unwrap();
        assert_eq!(r.best_cost, f64::INFINITY);
        assert_eq!((r.iterations, r.converged), (20, false));
    }
}

#[test]
fn objective_errors_propagate_unchanged() {
    let b = builtin_bounds(Builtin::Sphere, 2).unwrap();
    let calls = AtomicUsize::new(0);
    let obj = BatchFn(|_: &[f64], _: usize, out: &mut [f64]| {
        if calls.fetch_add(1, Ordering::Relaxed) == 3 {
            return Err(Error::Callback("ValueError: boom".into()));
        }
        out.fill(0.0);
        Ok(())
    });
    let e = minimize(&obj, &b, &cfg(4, 10, 0), None).unwrap_err();
    assert!(matches!(&e, Error::Callback(m) if m == "ValueError: boom"), "{e}");
    assert_eq!(calls.load(Ordering::Relaxed), 4);

    // In a batch, the lowest failing swarm's error is returned.
    struct FailsFor(usize);
    impl BatchObjective for FailsFor {
        fn evaluate(&self, _: &[f64], _: usize, out: &mut [f64]) -> Result<()> {
            if self.0 % 3 == 2 {
                return Err(Error::Callback(format!("swarm {}", self.0)));
            }
            out.fill(1.0);
            Ok(())
        }
    }
    let probs: Vec<_> = (0..20).map(|i| Problem::new(FailsFor(i), &b)).collect();
    let e = in_pool(4, || minimize_many(&probs, &cfg(4, 5, 0)).unwrap_err());
    assert!(matches!(&e, Error::Callback(m) if m == "swarm 2"), "{e}");
    let e = minimize_many_with(5, &cfg(4, 5, 0), |i| {
        if i == 3 {
            Err(Error::invalid("target", "bad"))
        } else {
            Ok(Problem::new(Builtin::Sphere, &b))
        }
    })
    .unwrap_err();
    assert!(matches!(&e, Error::InvalidValue { what, .. } if what == "target"), "{e}");
}

#[test]
fn stopping_rules() {
    let b = builtin_bounds(Builtin::Sphere, 4).unwrap();
    let c = PsoConfig { target_cost: Some(1e-3), ..cfg(30, 1000, 0) };
    let r = minimize(&Builtin::Sphere, &b, &c, None).unwrap();
    assert!(r.converged && r.best_cost <= 1e-3 && r.iterations < 1000);
    assert!(r.history[r.iterations - 1] > 1e-3);
    assert_eq!(r.history.len(), r.iterations + 1);

    let c = PsoConfig { tol: 1e-6, patience: 10, ..cfg(30, 5000, 0) };
    let r = minimize(&Builtin::Sphere, &b, &c, None).unwrap();
    let n = r.iterations;
    assert!(r.converged && n < 5000);
    assert!(r.history[n - 10] - r.history[n] < 1e-6);
    assert!(r.history[n - 11] - r.history[n - 1] >= 1e-6);
}

#[test]
fn config_validation_names_the_field() {
    assert!(PsoConfig::default().validate().is_ok());
    let bad = |c: PsoConfig, field: &str| {
        let e = c.validate().unwrap_err();
        // A bad config field is a ConfigError naming it (the one rule for TrainConfig and PsoConfig).
        assert!(matches!(&e, Error::Config { key, .. } if key == field), "{e}");
        // minimize rejects it too
        let b = Bounds::uniform(1, 0.0, 1.0).unwrap();
        assert!(minimize(&Builtin::Sphere, &b, &c, None).is_err());
    };
    let d = PsoConfig::default;
    bad(PsoConfig { particles: 0, ..d() }, "PsoConfig.particles");
    bad(PsoConfig { iterations: 0, ..d() }, "PsoConfig.iterations");
    bad(PsoConfig { inertia: f64::NAN, ..d() }, "PsoConfig.inertia");
    bad(PsoConfig { c_p: -0.1, ..d() }, "PsoConfig.c_p");
    bad(PsoConfig { c_g: f64::INFINITY, ..d() }, "PsoConfig.c_g");
    bad(PsoConfig { velocity_clamp: 0.0, ..d() }, "PsoConfig.velocity_clamp");
    bad(PsoConfig { tol: -1.0, ..d() }, "PsoConfig.tol");
    bad(PsoConfig { tol: 1e-6, patience: 0, ..d() }, "PsoConfig.patience");
    bad(PsoConfig { target_cost: Some(f64::NAN), ..d() }, "PsoConfig.target_cost");
}

#[test]
fn bounds_validation() {
    assert!(matches!(Bounds::new(vec![], vec![]).unwrap_err(), Error::InvalidValue { .. }));
    assert!(matches!(Bounds::new(vec![0.0], vec![1.0, 2.0]).unwrap_err(), Error::Shape { .. }));
    let e = Bounds::new(vec![0.0, f64::NAN], vec![1.0, 1.0]).unwrap_err();
    assert!(matches!(e, Error::NonFinite { index: 1, .. }), "{e}");
    let e = Bounds::new(vec![0.0, 0.0], vec![1.0, f64::INFINITY]).unwrap_err();
    assert!(matches!(e, Error::NonFinite { index: 1, .. }), "{e}");
    let e = Bounds::new(vec![0.0, 3.0], vec![1.0, 2.0]).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("dimension 1") && msg.contains('3') && msg.contains('2'), "{msg}");
    let b = Bounds::new(vec![0.0, 2.0], vec![1.0, 2.0]).unwrap(); // pinned dimension is fine
    assert_eq!((b.dim(), b.lower(), b.upper()), (2, &[0.0, 2.0][..], &[1.0, 2.0][..]));
    assert!(b.contains(&[0.5, 2.0]) && !b.contains(&[0.5, 2.1]) && !b.contains(&[0.5]));
}

#[test]
fn init_validation() {
    let b = Bounds::uniform(2, 0.0, 1.0).unwrap();
    let c = cfg(2, 5, 0);
    for init in [&[0.1, 0.2, 0.3][..], &[0.0; 6][..]] {
        let e = minimize(&Builtin::Sphere, &b, &c, Some(init)).unwrap_err();
        assert!(matches!(e, Error::Shape { .. }), "{e}");
    }
    let e = minimize(&Builtin::Sphere, &b, &c, Some(&[0.1, f64::NAN])).unwrap_err();
    assert!(matches!(e, Error::NonFinite { index: 1, .. }), "{e}");
    assert!(minimize(&Builtin::Sphere, &b, &c, Some(&[])).is_ok()); // k = 0
}

#[test]
fn builtins_by_name_and_values() {
    for b in Builtin::ALL {
        assert_eq!(b.name().parse::<Builtin>().unwrap(), b);
        assert_eq!(b.cost(&b.argmin(5)), 0.0);
        assert_eq!(b.to_string(), b.name());
    }
    assert_eq!(Builtin::from_name("RASTRIGIN").unwrap(), Builtin::Rastrigin);
    let msg = Builtin::from_name("ackley").unwrap_err().to_string();
    assert!(msg.contains("ackley") && msg.contains("sphere, rosenbrock, rastrigin"), "{msg}");
    assert_eq!(Builtin::Sphere.cost(&[1.0, 2.0]), 5.0);
    assert_eq!(Builtin::Rosenbrock.cost(&[0.0, 0.0]), 1.0);
    assert!((Builtin::Rastrigin.cost(&[0.5]) - 20.25).abs() < 1e-12);
    assert_eq!(builtin_bounds(Builtin::Rosenbrock, 3).unwrap().upper(), &[2.048; 3]);
    assert!(builtin_bounds(Builtin::Sphere, 0).is_err());
    let mut out = [0.0; 2];
    assert!(Builtin::Rosenbrock.evaluate(&[1.0, 2.0], 1, &mut out).is_err());
    assert!(Builtin::Sphere.evaluate(&[1.0, 2.0, 3.0], 2, &mut out).is_err());
}

/// Drives a [`Swarm`] by hand with `f`, optionally round-tripping its state through JSON
/// before every tell.
fn drive(mut s: Swarm, f: &dyn BatchObjective, via_json: bool) -> PsoResult {
    let d = s.dim();
    let mut out = vec![0.0; s.particles()];
    let mut batches = 0;
    while let Some(x) = s.ask() {
        assert_eq!(s.iteration(), batches);
        f.evaluate_seq(x, d, &mut out).unwrap();
        if via_json {
            s = Swarm::from_json(&s.to_json()).unwrap();
        }
        s.tell(&out).unwrap();
        batches += 1;
    }
    let r = s.result().unwrap();
    assert_eq!(batches, r.iterations + 1);
    r
}

#[test]
fn ask_tell_equals_minimize_and_survives_json_round_trips() {
    let sphere_nan = BatchFn(|x: &[f64], d: usize, out: &mut [f64]| -> Result<()> {
        for (i, (xi, o)) in x.chunks_exact(d).zip(out.iter_mut()).enumerate() {
            // Some NaN and +inf costs, which JSON cannot hold as numbers.
            *o = if i % 3 == 1 {
                f64::NAN
            } else if i % 5 == 2 {
                f64::INFINITY
            } else {
                xi.iter().map(|v| v * v).sum()
            };
        }
        Ok(())
    });
    // A box without 0 inside (personal bests start as zeros before the first tell).
    let b = Bounds::new(vec![0.25, -4.0, 1.0], vec![3.0, -1.0, 6.0]).unwrap();
    let init = [0.5, -2.5, 2.0, 9.0, 9.0, 9.0];
    let cases = [
        (cfg(7, 30, 4), None),
        (PsoConfig { tol: 1e-3, patience: 3, ..cfg(6, 200, 1) }, Some(&init[..])),
        (PsoConfig { target_cost: Some(0.5), ..cfg(5, 100, 2) }, None),
    ];
    for (c, ini) in cases {
        for (obj, name) in [(&Builtin::Rosenbrock as &dyn BatchObjective, "rosenbrock"), (&sphere_nan, "nan")]
        {
            let want = minimize_seq(obj, &b, &c, ini, 3).unwrap();
            for via_json in [false, true] {
                let got = drive(Swarm::new(b.clone(), c.clone(), ini, 3).unwrap(), obj, via_json);
                assert_eq!(got, want, "{name}, json {via_json}, {c:?}");
            }
        }
    }
    // Swarm index 0 is `minimize`.
    let c = cfg(8, 20, 9);
    let want = minimize(&Builtin::Sphere, &b, &c, None).unwrap();
    assert_eq!(drive(Swarm::new(b.clone(), c, None, 0).unwrap(), &Builtin::Sphere, false), want);
}

#[test]
fn ask_tell_errors() {
    let b = Bounds::uniform(2, -1.0, 1.0).unwrap();
    let mut s = Swarm::new(b.clone(), cfg(3, 1, 0), None, 0).unwrap();
    assert!(s.result().is_none());
    assert!(matches!(s.tell(&[1.0, 2.0]), Err(Error::Shape { .. })));
    s.tell(&[1.0, 2.0, 3.0]).unwrap();
    s.tell(&[0.0, 2.0, 3.0]).unwrap();
    assert!(s.is_finished() && s.ask().is_none());
    assert!(matches!(s.tell(&[1.0, 2.0, 3.0]), Err(Error::InvalidValue { .. })));
    assert_eq!(s.result().unwrap().best_cost, 0.0);
    assert!(Swarm::new(b.clone(), cfg(0, 1, 0), None, 0).is_err());
    // Corrupt states are typed errors, not panics later on.
    let good = Swarm::new(b, cfg(3, 5, 0), None, 0).unwrap().to_json();
    assert!(matches!(Swarm::from_json("{"), Err(Error::Config { .. })));
    let short = good.replacen("\"gi\":0", "\"gi\":7", 1);
    assert_ne!(short, good);
    assert!(matches!(Swarm::from_json(&short), Err(Error::Config { .. })));
    let bad_bounds = good.replacen("\"upper\":[1.0,1.0]", "\"upper\":[1.0,-2.0]", 1);
    assert_ne!(bad_bounds, good);
    assert!(Swarm::from_json(&bad_bounds).is_err());
}

#[test]
fn absurd_sizes_and_ranges_are_errors_not_panics() {
    let b = Bounds::uniform(2, -1.0, 1.0).unwrap();
    assert!(Swarm::new(b.clone(), cfg(3, usize::MAX, 0), None, 0).is_ok());
    // Sizes above `crate::limits` are resource errors (issue 14).
    assert!(matches!(
        Swarm::new(b.clone(), cfg(usize::MAX / 2, 1, 0), None, 0),
        Err(Error::InvalidValue { .. } | Error::Resource { .. })
    ));
    assert!(matches!(
        minimize(&Builtin::Sphere, &b, &cfg(1 << 40, 1, 0), None),
        Err(Error::InvalidValue { .. } | Error::Resource { .. })
    ));
    assert!(matches!(Bounds::new(vec![-1e308], vec![1e308]), Err(Error::InvalidValue { .. })));
}

#[test]
fn inconsistent_states_are_rejected() {
    let b = Bounds::uniform(2, -1.0, 1.0).unwrap();
    let good = Swarm::new(b, cfg(2, 5, 0), None, 0).unwrap().to_json();
    assert!(Swarm::from_json(&good).is_ok());
    for (from, to) in [("\"done\":0", "\"done\":3"), ("\"vmax\":[0.4,0.4]", "\"vmax\":[9.0,0.4]")] {
        let bad = good.replacen(from, to, 1);
        assert_ne!(bad, good, "{from} not in the state");
        assert!(matches!(Swarm::from_json(&bad), Err(Error::Config { .. })), "{to}");
    }
}

#[test]
fn oversized_swarms_are_resource_errors() {
    for c in [
        PsoConfig { particles: 1_000_000_000, ..Default::default() },
        PsoConfig { iterations: 1_000_000_000, ..Default::default() },
    ] {
        assert!(matches!(c.validate_run().unwrap_err(), Error::Resource { .. }));
    }
}
