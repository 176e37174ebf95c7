use super::*;
use crate::collision::*;
use crate::rng::{stream, uniform};
use crate::Error;
use nalgebra::{Matrix3, Vector3};

type V = Vector3<f64>;

/// Independent closed form: the minimum of |P(s) − Q(t)| over the unit square is either the
/// interior stationary point (when it lies inside) or on one of the four edges, where it is
/// a point–segment distance.
fn ref_point_seg(p: &V, a: &V, b: &V) -> f64 {
    let d = b - a;
    let l2 = d.norm_squared();
    let t = if l2 == 0.0 { 0.0 } else { ((p - a).dot(&d) / l2).clamp(0.0, 1.0) };
    (p - (a + d * t)).norm()
}

fn ref_seg_seg(a0: &V, a1: &V, b0: &V, b1: &V) -> f64 {
    let mut best = ref_point_seg(a0, b0, b1)
        .min(ref_point_seg(a1, b0, b1))
        .min(ref_point_seg(b0, a0, a1))
        .min(ref_point_seg(b1, a0, a1));
    let (u, v, w) = (a1 - a0, b1 - b0, a0 - b0);
    let (a, b, c, d, e) = (u.dot(&u), u.dot(&v), v.dot(&v), u.dot(&w), v.dot(&w));
    let den = a * c - b * b;
    if den > 1e-14 * a * c {
        let s = (b * e - c * d) / den;
        let t = (a * e - b * d) / den;
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t) {
            best = best.min(((a0 + u * s) - (b0 + v * t)).norm());
        }
    }
    best
}

#[test]
fn capsule_pair_cases_match_closed_form() {
    let v = |x, y, z| V::new(x, y, z);
    let r = (0.01, 0.02);
    let cases = [
        // separated, skew
        (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 1.0, 0.3), v(0.5, 2.0, -0.7), 1.09f64.sqrt() - 0.03),
        // touching: distance exactly r1 + r2
        (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 0.03, -1.0), v(0.5, 0.03, 1.0), 0.0),
        // overlapping: crossing at distance 0.01 < 0.03
        (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 0.01, -1.0), v(0.5, 0.01, 1.0), 0.01 - 0.03),
        // parallel, offset 0.5, overlapping in x
        (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.2, 0.5, 0.0), v(1.4, 0.5, 0.0), 0.5 - 0.03),
        // parallel, disjoint in x: endpoint to endpoint
        (
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(2.0, 0.5, 0.0),
            v(3.0, 0.5, 0.0),
            (1.0f64 + 0.25).sqrt() - 0.03,
        ),
        // crossing (intersecting segments)
        (v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, -1.0, 0.0), v(0.0, 1.0, 0.0), -0.03),
        // collinear, overlapping
        (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.5, 0.0, 0.0), v(2.0, 0.0, 0.0), -0.03),
    ];
    for (i, (a0, a1, b0, b1, expect)) in cases.iter().enumerate() {
        let got = segment_distance(a0, a1, b0, b1) - r.0 - r.1;
        let reference = ref_seg_seg(a0, a1, b0, b1) - r.0 - r.1;
        assert!((got - expect).abs() < 1e-12, "case {i}: {got} vs {expect}");
        assert!((got - reference).abs() < 1e-12, "case {i}: {got} vs ref {reference}");
    }
    // Random segments against the reference.
    let mut rng = stream(3, 0, 0);
    for _ in 0..20_000 {
        let mut p = || {
            V::new(uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0), uniform(&mut rng, -1.0, 1.0))
        };
        let (a0, a1, b0, b1) = (p(), p(), p(), p());
        let (g, r) = (segment_distance(&a0, &a1, &b0, &b1), ref_seg_seg(&a0, &a1, &b0, &b1));
        assert!((g - r).abs() < 1e-12, "{g} vs {r}");
    }
}

/// The design's paper-arm geometry written out directly.
fn reference_clearance(q: &[f64]) -> f64 {
    let (d1, a2, a3) = (0.030, 0.060, 0.090);
    let (c1, s1) = (q[0].cos(), q[0].sin());
    let o0 = V::zeros();
    let o1 = V::new(0.0, 0.0, d1);
    let lift = |r: f64, h: f64| V::new(r * c1, r * s1, d1 + h);
    let o2 = lift(a2 * q[1].cos(), a2 * q[1].sin());
    let o3 = lift(a2 * q[1].cos() + a3 * (q[1] + q[2]).cos(), a2 * q[1].sin() + a3 * (q[1] + q[2]).sin());
    let base_forearm = ref_seg_seg(&o0, &o1, &o2, &o3) - 0.012 - 0.006;
    let ground_upper = o1[2].min(o2[2]) - 0.008;
    let ground_fore = o2[2].min(o3[2]) - 0.006;
    base_forearm.min(ground_upper).min(ground_fore)
}

#[test]
fn paper_arm_matches_reference_model_on_100k() {
    let robot = preset("paper-arm").unwrap();
    let mut collide = 0;
    for i in 0..100_000u64 {
        let mut r = stream(21, i, 0);
        let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
        let c = robot.clearance(&q);
        let rc = reference_clearance(&q);
        let (p, c2) = robot.position_and_clearance(&q);
        assert!(c2 == c && (p - robot.position(&q)).norm() < 1e-15);
        assert!((c - rc).abs() < 1e-12, "q {q:?}: {c} vs {rc}");
        assert_eq!(robot.in_collision(&q), rc < 0.0);
        collide += (rc < 0.0) as usize;
    }
    let frac = collide as f64 / 1e5;
    eprintln!("paper-arm colliding fraction of the joint box: {frac:.4}");
    assert!((0.35..0.65).contains(&frac), "fraction {frac}");
}

#[test]
fn paper_arm_pairs_are_the_designs() {
    let robot = preset("paper-arm").unwrap();
    let m = robot.collision();
    assert_eq!(m.checked_pairs(), vec![(0, 2)]);
    assert_eq!(m.allowed_pairs(), &[(0, 1), (1, 2)]);
    // Adjacent bodies overlap at every joint, yet are never reported.
    let mut free = robot.clone();
    free.collision_mut().set_ground(None).unwrap();
    for i in 0..10_000u64 {
        let mut r = stream(4, i, 0);
        let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
        let c = free.contact(&q);
        assert_eq!(c.pair, ClosestPair::Bodies(0, 2));
    }
    // Elbow below the shoulder, forearm folded back up through the base column.
    let q = [0.0, -2.3, 2.79];
    assert!(free.in_collision(&q), "clearance {}", free.clearance(&q));
    assert_eq!(free.pair_names(free.contact(&q).pair), ("base".into(), "forearm".into()));
    // Hanging down hits the ground.
    let c = robot.contact(&[0.0, -1.5, 0.0]);
    assert!(c.clearance < 0.0 && matches!(c.pair, ClosestPair::Ground(_)));
}

#[test]
fn obstacles_sphere_box_capsule() {
    let mut robot = preset("paper-arm").unwrap();
    robot.collision_mut().set_ground(None).unwrap();
    // Arm stretched along +x at z = 0.03: forearm (0.06..0.15, 0, 0.03), r 0.006.
    let q = [0.0, 0.0, 0.0];
    let base = robot.clearance(&q);
    let sphere = Obstacle::new(
        "ball",
        ObstacleShape::Sphere { radius: 0.01 },
        Matrix3::identity(),
        V::new(0.1, 0.0, 0.08),
    )
    .unwrap();
    robot.collision_mut().add_obstacle(sphere);
    let c = robot.contact(&q);
    assert!((c.clearance - (0.05 - 0.01 - 0.006)).abs() < 1e-9, "{c:?} (self {base})");
    assert_eq!(c.pair, ClosestPair::Obstacle(2, 0));
    robot.collision_mut().clear_obstacles();
    // A box the forearm passes through.
    let bx = Obstacle::new(
        "box",
        ObstacleShape::Box { half_extents: [0.01, 0.05, 0.05] },
        Matrix3::identity(),
        V::new(0.12, 0.0, 0.03),
    )
    .unwrap();
    robot.collision_mut().add_obstacle(bx);
    assert!(robot.in_collision(&q));
    assert!(robot.clearance(&q) < -0.005);
    robot.collision_mut().clear_obstacles();
    let cap = Obstacle::new(
        "rod",
        ObstacleShape::Capsule { a: [0.0, -1.0, 0.0], b: [0.0, 1.0, 0.0], radius: 0.004 },
        Matrix3::identity(),
        V::new(0.1, 0.0, 0.05),
    )
    .unwrap();
    robot.collision_mut().add_obstacle(cap);
    assert!((robot.clearance(&q) - (0.02 - 0.004 - 0.006)).abs() < 1e-12);
}

#[test]
fn bad_geometry_is_rejected() {
    let id = Matrix3::identity();
    let o = V::zeros();
    assert!(Obstacle::new("s", ObstacleShape::Sphere { radius: -1.0 }, id, o).is_err());
    assert!(Obstacle::new("s", ObstacleShape::Sphere { radius: f64::NAN }, id, o).is_err());
    assert!(Obstacle::new("b", ObstacleShape::Box { half_extents: [0.1, 0.0, 0.1] }, id, o).is_err());
    assert!(Obstacle::new(
        "c",
        ObstacleShape::Capsule { a: [0.0; 3], b: [1.0, 0.0, 0.0], radius: 0.0 },
        id,
        o
    )
    .is_err());
    assert!(Obstacle::new("s", ObstacleShape::Sphere { radius: 1.0 }, id * 2.0, o).is_err());
    let mut robot = preset("paper-arm").unwrap();
    let e = robot.collision_mut().set_radius(1, -0.01).unwrap_err();
    assert!(e.to_string().contains("upper_arm"), "{e}");
    assert!(robot.collision_mut().set_radius(1, f64::NAN).is_err());
    assert!(robot.collision_mut().allow(0, 7).is_err());
    let e = robot.collision().body_index("elbow").unwrap_err();
    assert!(e.to_string().contains("base, upper_arm, forearm"), "{e}");
}

#[test]
fn presets_are_free_at_home_and_batches_are_thread_independent() {
    for name in ["puma560", "ur5", "panda"] {
        let robot = preset(name).unwrap();
        let home: Vec<f64> = robot.limits().iter().map(|l| 0.0f64.clamp(l[0], l[1])).collect();
        let c = robot.contact(&home);
        // Pairs touching at home were allowed; the ground may still be reached by a link.
        assert!(!matches!(c.pair, ClosestPair::Bodies(..)) || c.clearance >= 0.0, "{name}: {c:?}");
    }
    let robot: Robot = preset("panda").unwrap();
    let q: Vec<f64> = (0..30_000u64)
        .flat_map(|i| {
            let mut r = stream(8, i, 0);
            robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect::<Vec<_>>()
        })
        .collect();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| clearance_batch(&robot, &q).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    let flags = in_collision_batch(&robot, &q).unwrap();
    assert!(flags.iter().zip(&a).all(|(f, c)| *f == (*c < 0.0)));
}

#[test]
fn capsules_are_the_checked_segments_in_world_space() {
    let robot = crate::robot::preset("paper-arm").unwrap();
    let q = [0.3, 0.5, -0.4, 1.0, 0.2, 0.9];
    let c = capsules_batch(&robot, &q).unwrap();
    let s = robot.collision().segment_count();
    assert!(s >= robot.dof());
    assert_eq!((c.a.len(), c.b.len(), c.radius.len(), c.body.len()), (2 * s * 3, 2 * s * 3, s, s));
    for (r, name) in c.radius.iter().zip(&c.body) {
        let i = robot.collision().body_index(name).unwrap();
        assert_eq!(*r, robot.collision().bodies()[i].radius);
    }
    // The last link's capsule ends at the flange of paper-arm (no tool).
    let tip = robot.position(&q[3..]);
    let ends: Vec<V> = c.b[s * 3..].chunks_exact(3).map(|p| V::new(p[0], p[1], p[2])).collect();
    assert!(ends.iter().any(|e| (e - tip).norm() < 1e-12), "{ends:?} vs {tip}");
}

#[test]
fn geometry_outside_the_accepted_range_is_rejected_on_every_path() {
    let (id, o) = (Matrix3::identity(), V::zeros());
    for shape in [
        ObstacleShape::Box { half_extents: [1e300; 3] },
        ObstacleShape::Box { half_extents: [2e5, 1.0, 1.0] },
        ObstacleShape::Sphere { radius: 1e300 },
        ObstacleShape::Capsule { a: [1e300, 0.0, 0.0], b: [0.0; 3], radius: 0.1 },
    ] {
        assert!(matches!(Obstacle::new("x", shape, id, o), Err(Error::InvalidValue { .. })));
    }
    let far = Obstacle::new("s", ObstacleShape::Sphere { radius: 0.01 }, id, V::new(1e300, 0.0, 0.0));
    assert!(far.is_err());
    // A deserialised model (pickling, model metadata) takes the same checks.
    let mut robot = preset("paper-arm").unwrap();
    let ok = Obstacle::new("b", ObstacleShape::Box { half_extents: [0.1; 3] }, id, V::new(1.0, 0.0, 0.0));
    robot.collision_mut().add_obstacle(ok.unwrap());
    let json = serde_json::to_string(&robot.spec()).unwrap();
    assert!(Robot::from_spec(&serde_json::from_str(&json).unwrap()).is_ok());
    for (from, to) in [
        ("[0.1,0.1,0.1]", "[1e300,0.1,0.1]"),
        ("[0.1,0.1,0.1]", "[-0.1,0.1,0.1]"),
        ("[0.1,0.1,0.1]", "[0.0,0.1,0.1]"),
        ("\"rotation\":[1.0", "\"rotation\":[2.0"),
        ("\"allowed\":[[0,1]", "\"allowed\":[[0,9]"),
    ] {
        let bad = json.replacen(from, to, 1);
        assert_ne!(bad, json, "{from} not in {json}");
        let spec = serde_json::from_str(&bad).unwrap();
        assert!(Robot::from_spec(&spec).is_err(), "{to} accepted");
    }
    // Chains: lengths within range and a positive reach.
    use crate::kinematics::{Chain, DhConvention, DhRow};
    let row = |a: f64| DhRow { theta_offset: 0.0, d: 0.0, a, alpha: 0.0 };
    let chain = |rows: Vec<DhRow>| Chain::new("c", DhConvention::Standard, rows, None, None, None);
    assert!(chain(vec![row(0.0); 3]).unwrap_err().to_string().contains("reach"));
    assert!(chain(vec![row(1e300), row(1.0)]).is_err());
    assert!(Chain::new("c", DhConvention::Standard, vec![row(1.0)], Some(vec![[-1e308, 1e308]]), None, None)
        .is_err());
    assert!(chain(vec![row(1.0), row(0.5)]).is_ok());
}

#[test]
fn huge_but_accepted_obstacles_match_the_closed_form() {
    let mut robot = preset("paper-arm").unwrap();
    robot.collision_mut().set_ground(None).unwrap();
    // Arm stretched along +x at z = 0.03, forearm tip at x = 0.15, radius 0.006.
    let q = [0.0, 0.0, 0.0];
    let (mut face_ref, mut sphere_ref) = (None, None);
    for h in [0.01, 1.0, 1e3, 1e4, 1e5] {
        let gap = 0.01;
        let bx = Obstacle::new(
            "box",
            ObstacleShape::Box { half_extents: [h; 3] },
            Matrix3::identity(),
            V::new(0.15 + gap + h, 0.0, 0.03),
        )
        .unwrap();
        robot.collision_mut().clear_obstacles();
        robot.collision_mut().add_obstacle(bx);
        // The face nearest the arm stays at x = 0.15 + gap whatever the size.
        let c = robot.contact(&q);
        assert!(matches!(c.pair, ClosestPair::Obstacle(..)), "{c:?}");
        let face = *face_ref.get_or_insert(c.clearance);
        assert!((c.clearance - face).abs() < 1e-9 && face > 0.0, "h {h}: {c:?} vs {face}");
        // The arm inside a box of that size collides.
        robot.collision_mut().clear_obstacles();
        let inside = Obstacle::new(
            "box",
            ObstacleShape::Box { half_extents: [h.max(1.0); 3] },
            Matrix3::identity(),
            V::zeros(),
        )
        .unwrap();
        robot.collision_mut().add_obstacle(inside);
        assert!(robot.in_collision(&q), "inside a box of half size {h}");
        // A sphere beyond the tip: its surface stays `gap` from the tip whatever its size.
        robot.collision_mut().clear_obstacles();
        let center = V::new(0.15 + gap + h, 0.0, 0.03);
        let s = Obstacle::new("s", ObstacleShape::Sphere { radius: h }, Matrix3::identity(), center);
        robot.collision_mut().add_obstacle(s.unwrap());
        let c = robot.contact(&q);
        let want = *sphere_ref.get_or_insert(c.clearance);
        assert!(matches!(c.pair, ClosestPair::Obstacle(..)), "{c:?}");
        assert!((c.clearance - want).abs() < 1e-9, "sphere {h}: {c:?} vs {want}");
    }
}

/// Central differences of the clearance, for checking [`Robot::clearance_gradient`].
fn clearance_fd(robot: &Robot, q: &[f64]) -> Vec<f64> {
    const H: f64 = 1e-5;
    let mut x = q.to_vec();
    (0..q.len())
        .map(|j| {
            x[j] = q[j] + H;
            let up = robot.clearance(&x);
            x[j] = q[j] - H;
            let down = robot.clearance(&x);
            x[j] = q[j];
            (up - down) / (2.0 * H)
        })
        .collect()
}

#[test]
fn clearance_gradient_matches_central_differences_for_every_pair_kind() {
    let mut panda = preset("panda").unwrap();
    let id = Matrix3::identity();
    let tilt = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 0.8).into_inner();
    for o in [
        Obstacle::new("ball", ObstacleShape::Sphere { radius: 0.08 }, id, V::new(0.45, 0.1, 0.5)),
        Obstacle::new(
            "box",
            ObstacleShape::Box { half_extents: [0.1, 0.15, 0.05] },
            id,
            V::new(-0.3, 0.4, 0.3),
        ),
        Obstacle::new(
            "tilted",
            ObstacleShape::Box { half_extents: [0.2, 0.05, 0.1] },
            tilt,
            V::new(0.2, -0.5, 0.4),
        ),
        Obstacle::new(
            "rod",
            ObstacleShape::Capsule { a: [0.0, 0.0, -0.3], b: [0.0, 0.0, 0.3], radius: 0.03 },
            tilt,
            V::new(-0.4, -0.3, 0.6),
        ),
    ] {
        panda.collision_mut().add_obstacle(o.unwrap());
    }
    for (name, robot, want) in
        [("ur5", preset("ur5").unwrap(), [10, 10, 0]), ("panda+obstacles", panda, [10, 10, 10])]
    {
        let d = robot.dof();
        let (mut agree, mut total) = (0, 0);
        let mut kinds = [0usize; 3];
        let mut grad = vec![0.0; d];
        for i in 0..400u64 {
            let mut r = stream(77, i, 0);
            let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
            let c = robot.clearance_gradient(&q, &mut grad);
            assert_eq!(c.to_bits(), robot.clearance(&q).to_bits(), "{name}: same clearance as the query");
            let fd = clearance_fd(&robot, &q);
            total += 1;
            let k = match robot.contact(&q).pair {
                ClosestPair::Bodies(..) => 0,
                ClosestPair::Ground(_) => 1,
                _ => 2,
            };
            // Segment pairs and the ground are closed forms; obstacle distances come from
            // parry's iterative GJK/EPA, whose ~1e-8 m convergence shows in the differences.
            let tol = if k == 2 { 2e-3 } else { 1e-6 };
            if grad.iter().zip(&fd).all(|(g, f)| (g - f).abs() <= tol * (1.0 + f.abs())) {
                agree += 1;
                kinds[k] += 1;
            }
        }
        // Where the closest pair switches within the difference step the two disagree.
        assert!(agree * 100 >= total * 97, "{name}: {agree} of {total} agree");
        assert!(
            kinds.iter().zip(want).all(|(&k, w)| k >= w),
            "{name}: agreeing cases by pair kind (self, ground, obstacle) {kinds:?}"
        );
    }
}

/// Every checked pair's clearance at `q`, in the walk's order (segment pairs, ground,
/// obstacles), from the segments' own ends — no bound, nothing skipped.
fn all_clearances(robot: &Robot, q: &[f64]) -> Vec<(f64, ClosestPair)> {
    robot.with_frames(q, |f| {
        let m = robot.collision();
        let d = &m.derived;
        let ends = |s: usize| (d.segs[s].1.at(f), d.segs[s].2.at(f));
        let mut out = Vec::new();
        for &(i, j) in &d.seg_pairs {
            let ((a0, a1), (b0, b1)) = (ends(i), ends(j));
            let c = segment_distance(&a0, &a1, &b0, &b1) - d.segs[i].3 - d.segs[j].3;
            out.push((c, ClosestPair::Bodies(d.segs[i].0, d.segs[j].0)));
        }
        if let Some(z0) = m.ground {
            for &s in &d.ground_segs {
                let (a, b) = ends(s);
                out.push((a[2].min(b[2]) - d.segs[s].3 - z0, ClosestPair::Ground(d.segs[s].0)));
            }
        }
        assert!(m.obstacles.is_empty(), "obstacles are walked as before: not listed here");
        out
    })
}

#[test]
fn the_bounded_walk_finds_the_same_closest_pair_as_visiting_every_pair() {
    // The walk skips pairs whose midpoint bound cannot beat the threshold; the minimum, its
    // pair and the first penetration must be exactly those of the full list, on random
    // configurations of every preset (many of them colliding), and near contact; so must
    // the clearance gradient below a margin (the training's collision term).
    let mut compared = (0usize, 0usize);
    for name in ["paper-arm", "puma560", "ur5", "panda"] {
        let robot = preset(name).unwrap();
        assert!(robot.collision().derived.segs.len() <= 32, "{name} takes the bounded path");
        for i in 0..4000u64 {
            let mut r = stream(31, i, 0);
            let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
            let all = all_clearances(&robot, &q);
            let mut best = (f64::INFINITY, ClosestPair::None);
            for &(c, p) in &all {
                if c < best.0 {
                    best = (c, p);
                }
            }
            let got = robot.contact(&q);
            assert_eq!((got.clearance.to_bits(), got.pair), (best.0.to_bits(), best.1), "{name} {q:?}");
            assert_eq!(robot.in_collision(&q), all.iter().any(|(c, _)| *c < 0.0), "{name} {q:?}");
            // Below a margin: the same clearance and gradient when the clearance is under
            // it, else the margin and a zero gradient.
            let (mut g_all, mut g_below) = (vec![0.0; q.len()], vec![1.0; q.len()]);
            let c_all = robot.clearance_gradient(&q, &mut g_all);
            let c_below = robot.clearance_gradient_below(&q, 0.02, &mut g_below);
            if c_all < 0.02 {
                assert_eq!((c_below.to_bits(), &g_below), (c_all.to_bits(), &g_all), "{name} {q:?}");
            } else {
                assert!(c_below == 0.02 && g_below.iter().all(|g| *g == 0.0), "{name} {q:?}");
            }
            compared.0 += 1;
            compared.1 += usize::from(best.0 < 0.0);
        }
    }
    assert!(compared.1 > 100 && compared.1 < compared.0, "colliding cases {compared:?}");
}
