use super::*;
use crate::rng::{stream, uniform};
use approx::assert_abs_diff_eq;
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::PI;

fn random_q(robot: &Chain, seed: u64, i: u64) -> Vec<f64> {
    let mut r = stream(seed, i, 0);
    robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect()
}

/// Hand-derived FK of paper-arm: planar 2R in the plane of q1, lifted by d1.
fn paper_fk(q: &[f64]) -> Vector3<f64> {
    let (d1, a2, a3) = (0.030, 0.060, 0.090);
    let r = a2 * q[1].cos() + a3 * (q[1] + q[2]).cos();
    let h = a2 * q[1].sin() + a3 * (q[1] + q[2]).sin();
    Vector3::new(r * q[0].cos(), r * q[0].sin(), d1 + h)
}

#[test]
fn paper_arm_fk_matches_closed_form() {
    let robot = preset_chain("paper-arm").unwrap();
    for i in 0..10_000 {
        let q = random_q(&robot, 1, i);
        let p = robot.position(&q);
        let f = robot.fk(&q);
        let e = paper_fk(&q);
        assert!((p - e).norm() < 1e-12, "q {q:?}: {p} vs {e}");
        assert!((f.pos - e).norm() < 1e-12);
    }
    // Joint origins of the design: O1 = (0,0,d1) for every configuration.
    let mut o = [Vector3::zeros(); 4];
    robot.joint_origins(&[0.3, -0.2, 0.5], &mut o);
    assert_abs_diff_eq!(o[1], Vector3::new(0.0, 0.0, 0.030), epsilon = 1e-15);
}

#[test]
fn known_poses_of_presets() {
    let cases: [(&str, [f64; 3]); 3] = [
        ("panda", [0.088, 0.0, 0.926]),
        ("ur5", [-0.81725, -0.19145, -0.005491]),
        ("puma560", [0.4521, -0.15005, 0.4318]),
    ];
    for (name, p) in cases {
        let r = preset_chain(name).unwrap();
        let q = vec![0.0; r.dof()];
        let got = r.position(&q);
        assert!((got - Vector3::from(p)).norm() < 1e-9, "{name}: {got}");
    }
    // Panda at its home pose points the flange down: z axis of the tool = -z.
    let panda = preset_chain("panda").unwrap();
    let f = panda.fk(&[0.0; 7]);
    assert_abs_diff_eq!(f.rot.column(2).into_owned(), Vector3::new(0.0, 0.0, -1.0), epsilon = 1e-12);
}

fn random_table(seed: u64, n: usize) -> Vec<DhRow> {
    let mut r = stream(seed, 99, 0);
    (0..n)
        .map(|_| DhRow {
            theta_offset: uniform(&mut r, -PI, PI),
            d: uniform(&mut r, -0.5, 0.5),
            a: uniform(&mut r, -0.5, 0.5),
            alpha: uniform(&mut r, -PI, PI),
        })
        .collect()
}

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

#[test]
fn standard_table_equals_its_modified_twin() {
    for seed in 0..20 {
        let n = 2 + (seed as usize % 6);
        let std_rows = random_table(seed, n);
        // Standard Π Rz Tz Tx Rx regrouped: modified row i = (θi, di, a_{i-1}, α_{i-1}),
        // and the last Tx(a_n)Rx(α_n) becomes the tool.
        let mut mod_rows = Vec::new();
        for i in 0..n {
            let (a, alpha) = if i == 0 { (0.0, 0.0) } else { (std_rows[i - 1].a, std_rows[i - 1].alpha) };
            mod_rows.push(DhRow { theta_offset: std_rows[i].theta_offset, d: std_rows[i].d, a, alpha });
        }
        let last = std_rows[n - 1];
        let tool = Frame { rot: rot_x(last.alpha), pos: Vector3::new(last.a, 0.0, 0.0) };
        let rs = Chain::new("s", DhConvention::Standard, std_rows, None, None, None).unwrap();
        let rm = Chain::new("m", DhConvention::Modified, mod_rows, None, None, Some(tool)).unwrap();
        for i in 0..50 {
            let q = random_q(&rs, seed, i);
            let (fs, fm) = (rs.fk(&q), rm.fk(&q));
            assert!((fs.pos - fm.pos).norm() < 1e-12);
            assert!((fs.rot - fm.rot).abs().max() < 1e-12);
            // The Jacobians agree too (same physical joint axes).
            let mut js = vec![0.0; 6 * n];
            let mut jm = vec![0.0; 6 * n];
            rs.jacobian(&q, &mut js);
            rm.jacobian(&q, &mut jm);
            for k in 0..6 * n {
                assert!((js[k] - jm[k]).abs() < 1e-12);
            }
        }
    }
}

fn vee_skew(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5
}

#[test]
fn jacobian_matches_central_differences_for_every_preset() {
    let h = 1e-6;
    for name in PRESETS {
        let robot = preset_chain(name).unwrap();
        let n = robot.dof();
        for i in 0..30 {
            let q = random_q(&robot, 7, i);
            let mut j = vec![0.0; 6 * n];
            let f0 = robot.jacobian(&q, &mut j);
            for k in 0..n {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[k] += h;
                qm[k] -= h;
                let (fp, fm) = (robot.fk(&qp), robot.fk(&qm));
                let dp = (fp.pos - fm.pos) / (2.0 * h);
                let w = vee_skew(&((fp.rot - fm.rot) / (2.0 * h) * f0.rot.transpose()));
                for r in 0..3 {
                    assert!((j[r * n + k] - dp[r]).abs() < 1e-7, "{name} lin r{r} k{k}");
                    assert!((j[(r + 3) * n + k] - w[r]).abs() < 1e-7, "{name} ang r{r} k{k}");
                }
            }
            // Position Jacobian equals the linear rows.
            let mut jp = vec![0.0; 3 * n];
            robot.position_jacobian(&q, &mut jp);
            assert!(jp.iter().zip(&j[..3 * n]).all(|(a, b)| (a - b).abs() < 1e-15));
        }
    }
}

fn angle_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| wrap_angle(x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn analytic_ik_round_trip_100k() {
    let robot = preset_chain("paper-arm").unwrap();
    let mut worst = 0.0f64;
    let mut total_branches = 0usize;
    for i in 0..100_000 {
        let q = random_q(&robot, 11, i);
        let x = robot.position(&q);
        let mut out = [0.0; 12];
        let n = paper_arm_ik(&robot, &x, &mut out);
        total_branches += n;
        assert!(n >= 1, "no branch for {q:?}");
        let mut found = false;
        for b in 0..4 {
            let s = &out[3 * b..3 * b + 3];
            if s[0].is_nan() {
                continue;
            }
            let e = (robot.position(s) - x).norm();
            worst = worst.max(e);
            assert!(e < 1e-9, "branch {b} error {e}");
            robot.check_limits(s).unwrap();
            found |= angle_dist(s, &q) < 1e-6;
        }
        assert!(found, "generating q {q:?} not among branches {out:?}");
    }
    eprintln!("analytic IK: worst error {worst:e} m, mean branches {}", total_branches as f64 / 1e5);
}

#[test]
fn analytic_ik_singular_cases() {
    let robot = preset_chain("paper-arm").unwrap();
    let mut out = [0.0; 12];
    // Unreachable: beyond the reach.
    assert_eq!(paper_arm_ik(&robot, &Vector3::new(0.2, 0.0, 0.03), &mut out), 0);
    assert!(out.iter().all(|v| v.is_nan()));
    // On the workspace boundary (arm stretched): elbow ± coincide, one per shoulder.
    let n = paper_arm_ik(&robot, &Vector3::new(0.15, 0.0, 0.03), &mut out);
    // Front (q1 = 0, q2 = 0) and back (q1 = q2 = π) shoulders, one elbow each.
    assert_eq!(n, 2, "{out:?}");
    assert!(out[3].is_nan() && out[9].is_nan());
    // On the z axis q1 is free; the branches still reach the target.
    let x = Vector3::new(0.0, 0.0, 0.03 + 0.1);
    let n = paper_arm_ik(&robot, &x, &mut out);
    assert!(n >= 2);
    for b in 0..4 {
        if !out[3 * b].is_nan() {
            assert!((robot.position(&out[3 * b..3 * b + 3]) - x).norm() < 1e-12);
        }
    }
    // Inner boundary (|a2 − a3| = 0.03): fully folded needs q3 = ±π, outside the ±160° limit.
    assert_eq!(paper_arm_ik(&robot, &Vector3::new(0.03, 0.0, 0.03), &mut out), 0);
}

#[test]
fn joint_velocities_solve_eq24_and_stay_bounded() {
    let robot = preset_chain("paper-arm").unwrap();
    for i in 0..200 {
        let q = random_q(&robot, 3, i);
        let mut j = vec![0.0; 18];
        robot.jacobian(&q, &mut j);
        let xdot = [0.01, -0.02, 0.005];
        let qd = joint_velocities(&robot, &q, &xdot).unwrap();
        // Away from singularities J·q̇ reproduces ξ̇.
        let jm = nalgebra::DMatrix::from_row_slice(3, 3, &j[..9]);
        let smin = jm.singular_values().min();
        if smin > 0.02 * robot.reach() {
            for r in 0..3 {
                let v: f64 = (0..3).map(|k| j[r * 3 + k] * qd[k]).sum();
                assert!((v - xdot[r]).abs() < 1e-12);
            }
        }
    }
    // Stretched arm (singular): bounded, finite velocities.
    let qd = joint_velocities(&robot, &[0.0, 0.0, 0.0], &[0.1, 0.0, 0.0]).unwrap();
    assert!(qd.iter().all(|v| v.is_finite() && v.abs() < 1e4), "{qd:?}");
    assert!(joint_velocities(&robot, &[0.0; 3], &[0.0; 4]).is_err());
    assert!(joint_velocities(&robot, &[f64::NAN, 0.0, 0.0], &[0.0; 3]).is_err());
}

#[test]
fn dls_reaches_targets_from_nearby_starts() {
    let robot = preset_chain("panda").unwrap();
    for i in 0..50 {
        // Interior configurations, so the clamped steps do not stall at a limit.
        let mut r = stream(5, i, 0);
        let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0] + 0.3, l[1] - 0.3)).collect();
        let x = robot.position(&q);
        let mut q0: Vec<f64> = q.iter().map(|v| v + 0.1).collect();
        let e = dls_position(&robot, &x, &mut q0, 100, 1e-12);
        assert!(e < 1e-9, "error {e}");
    }
}

#[test]
fn validation_errors_name_the_problem() {
    let row = DhRow { theta_offset: 0.0, d: 0.0, a: 0.1, alpha: 0.0 };
    let e = Chain::new("x", DhConvention::Standard, vec![], None, None, None).unwrap_err();
    assert!(e.to_string().contains("dh"), "{e}");
    let bad = DhRow { d: f64::NAN, ..row };
    let e = Chain::new("x", DhConvention::Standard, vec![row, bad], None, None, None).unwrap_err();
    assert!(matches!(e, crate::Error::NonFinite { .. }) && e.to_string().contains("row 1"), "{e}");
    let e =
        Chain::new("x", DhConvention::Standard, vec![row], Some(vec![[1.0, -1.0]]), None, None).unwrap_err();
    assert!(e.to_string().contains("min 1 > max -1"), "{e}");
    let e = Chain::new("x", DhConvention::Standard, vec![row], Some(vec![[0.0, 1.0]; 2]), None, None)
        .unwrap_err();
    assert!(matches!(e, crate::Error::Shape { .. }), "{e}");
    let e = preset_chain("kuka").unwrap_err();
    assert!(e.to_string().contains("paper-arm, puma560, ur5, panda"), "{e}");
    let r = preset_chain("paper-arm").unwrap();
    assert!(matches!(
        r.check_limits(&[0.0, 0.0, 3.0]).unwrap_err(),
        crate::Error::JointLimit { joint: 2, .. }
    ));
    assert!(matches!(r.check_q(&[0.0, 0.0]).unwrap_err(), crate::Error::Shape { .. }));
    assert!(fk_batch(&r, &[0.0; 4]).is_err());
    assert!(analytic_ik_batch(&preset_chain("ur5").unwrap(), &[0.1, 0.0, 0.0]).is_err());
    assert!("weird".parse::<DhConvention>().is_err());
}

#[test]
fn batches_equal_single_calls_and_are_thread_independent() {
    let robot = preset_chain("ur5").unwrap();
    let n = 5000;
    let q: Vec<f64> = (0..n).flat_map(|i| random_q(&robot, 2, i as u64)).collect();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| position_batch(&robot, &q).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    for i in (0..n).step_by(97) {
        let p = robot.position(&q[6 * i..6 * i + 6]);
        assert!((p - Vector3::new(a[3 * i], a[3 * i + 1], a[3 * i + 2])).norm() == 0.0);
    }
    let poses = fk_batch(&robot, &q).unwrap();
    let f = robot.fk(&q[..6]);
    assert!((poses[3] - f.pos[0]).abs() < 1e-15 && poses[15] == 1.0);
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn ik_round_trip(q1 in -PI..PI, q2 in -PI..PI, q3 in -2.79..2.79f64) {
            let robot = preset_chain("paper-arm").unwrap();
            let x = robot.position(&[q1, q2, q3]);
            let mut out = [0.0; 12];
            let n = paper_arm_ik(&robot, &x, &mut out);
            prop_assert!(n >= 1);
            for b in 0..4 {
                if !out[3*b].is_nan() {
                    prop_assert!((robot.position(&out[3*b..3*b+3]) - x).norm() < 1e-9);
                }
            }
        }

        #[test]
        fn fk_is_rigid(q in proptest::collection::vec(-PI..PI, 6)) {
            let robot = preset_chain("puma560").unwrap();
            let f = robot.fk(&q);
            prop_assert!((f.rot.transpose() * f.rot - Matrix3::identity()).abs().max() < 1e-12);
            prop_assert!((f.rot.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn non_finite_q_is_rejected(i in 0usize..3, v in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]) {
            let robot = preset_chain("paper-arm").unwrap();
            let mut q = vec![0.1; 6];
            q[i] = v;
            let e = position_batch(&robot, &q).unwrap_err();
            let is_nonfinite = matches!(e, crate::Error::NonFinite { index, .. } if index == i);
            prop_assert!(is_nonfinite);
        }

        #[test]
        fn bad_limits_are_rejected(lo in -3.0..3.0f64, gap in 0.001..2.0f64) {
            let row = DhRow { theta_offset: 0.0, d: 0.0, a: 0.1, alpha: 0.0 };
            let r = Chain::new("x", DhConvention::Standard, vec![row], Some(vec![[lo + gap, lo]]), None, None);
            prop_assert!(r.is_err());
        }
    }
}

/// A DH chain re-expressed as general joints: joint i's origin is the previous row's fixed
/// part Tz(d)·Tx(a)·Rx(α) (standard DH) times Rz(theta_offset); the last fixed part is the tool.
fn as_joints(chain: &Chain) -> Chain {
    let row_major = |f: &Frame| {
        let mut m = vec![0.0; 16];
        f.write_row_major(&mut m);
        m
    };
    let rz = |t: f64| Frame {
        rot: Matrix3::new(t.cos(), -t.sin(), 0.0, t.sin(), t.cos(), 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::zeros(),
    };
    let post = |r: &DhRow| Frame { rot: rot_x(r.alpha), pos: Vector3::new(r.a, 0.0, r.d) };
    let mut prev = Frame::identity();
    let mut joints = Vec::new();
    for (i, r) in chain.dh().iter().enumerate() {
        joints.push(JointDef {
            name: format!("j{i}"),
            link: String::new(),
            kind: JointType::Revolute,
            origin: row_major(&prev.mul(&rz(r.theta_offset))),
            axis: [0.0, 0.0, 1.0],
            limits: chain.limits()[i],
        });
        prev = post(r);
    }
    Chain::from_joints("joints", "base", joints, Some(*chain.base()), Some(prev.mul(chain.tool()))).unwrap()
}

#[test]
fn general_joints_reproduce_standard_dh_fk_and_jacobian() {
    for name in ["paper-arm", "puma560", "ur5"] {
        let dh = preset_chain(name).unwrap();
        let gj = as_joints(&dh);
        assert_eq!(gj.convention(), None);
        assert_eq!(gj.joint_types(), vec![JointType::Revolute; dh.dof()].as_slice());
        let n = dh.dof();
        for i in 0..200 {
            let q = random_q(&dh, 5, i);
            let (a, b) = (dh.fk(&q), gj.fk(&q));
            assert!((a.pos - b.pos).norm() < 1e-12 && (a.rot - b.rot).abs().max() < 1e-12, "{name}");
            assert!((dh.position(&q) - gj.position(&q)).norm() < 1e-12);
            let (mut ja, mut jb) = (vec![0.0; 6 * n], vec![0.0; 6 * n]);
            dh.jacobian(&q, &mut ja);
            gj.jacobian(&q, &mut jb);
            assert!(ja.iter().zip(&jb).all(|(x, y)| (x - y).abs() < 1e-12), "{name} jacobian");
        }
    }
}

pub(crate) fn prismatic_chain() -> Chain {
    let t = |x: f64, y: f64, z: f64| {
        let mut m = vec![0.0; 16];
        Frame::translation(x, y, z).write_row_major(&mut m);
        m
    };
    let j = |name: &str, kind, origin, axis, limits| JointDef {
        name: name.into(),
        link: String::new(),
        kind,
        origin,
        axis,
        limits,
    };
    Chain::from_joints(
        "rpc",
        "base",
        vec![
            j("turn", JointType::Revolute, t(0.0, 0.0, 0.1), [0.0, 0.0, 1.0], [-2.0, 2.0]),
            j("slide", JointType::Prismatic, t(0.0, 0.0, 0.2), [1.0, 0.0, 0.0], [0.0, 0.5]),
            j("spin", JointType::Continuous, t(0.1, 0.0, 0.0), [0.0, 3.0, 4.0], [0.0, 0.0]),
        ],
        None,
        Some(Frame::translation(0.0, 0.05, 0.0)),
    )
    .unwrap()
}

#[test]
fn prismatic_and_continuous_joints_move_and_differentiate_correctly() {
    let c = prismatic_chain();
    assert_eq!(c.joint_names(), ["turn", "slide", "spin"]);
    assert_eq!(c.limits()[2], [-PI, PI]); // continuous: the search box
                                          // The slide moves the tip along x of the turned frame, metre for metre.
    let (p0, p1) = (c.position(&[0.0, 0.0, 0.0]), c.position(&[0.0, 0.3, 0.0]));
    assert!(((p1 - p0) - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-12);
    let (p0, p1) = (c.position(&[PI / 2.0, 0.0, 0.0]), c.position(&[PI / 2.0, 0.3, 0.0]));
    assert!(((p1 - p0) - Vector3::new(0.0, 0.3, 0.0)).norm() < 1e-12);
    // Continuous joints are not limit-checked; prismatic ones are.
    assert!(c.check_limits(&[0.0, 0.1, 40.0]).is_ok());
    assert!(matches!(
        c.check_limits(&[0.0, 0.6, 0.0]).unwrap_err(),
        crate::Error::JointLimit { joint: 1, .. }
    ));
    // Jacobian (prismatic column: v = axis, ω = 0) against central differences.
    let h = 1e-6;
    for i in 0..50 {
        let q = random_q(&c, 9, i);
        let mut j = vec![0.0; 18];
        let f0 = c.jacobian(&q, &mut j);
        for k in 0..3 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (fp, fm) = (c.fk(&qp), c.fk(&qm));
            let dp = (fp.pos - fm.pos) / (2.0 * h);
            let w = vee_skew(&((fp.rot - fm.rot) / (2.0 * h) * f0.rot.transpose()));
            for r in 0..3 {
                assert!((j[r * 3 + k] - dp[r]).abs() < 1e-7, "lin r{r} k{k}");
                assert!((j[(r + 3) * 3 + k] - w[r]).abs() < 1e-7, "ang r{r} k{k}");
            }
        }
    }
}

#[test]
fn bad_general_joints_are_named_errors() {
    let mut m = vec![0.0; 16];
    Frame::identity().write_row_major(&mut m);
    let j = |axis: [f64; 3], origin: Vec<f64>, limits| JointDef {
        name: "elbow".into(),
        link: "forearm".into(),
        kind: JointType::Revolute,
        origin,
        axis,
        limits,
    };
    let e =
        Chain::from_joints("x", "base", vec![j([0.0; 3], m.clone(), [-1.0, 1.0])], None, None).unwrap_err();
    assert!(e.to_string().contains("elbow") && e.to_string().contains("axis"), "{e}");
    let e =
        Chain::from_joints("x", "base", vec![j([0.0, 0.0, f64::NAN], m.clone(), [-1.0, 1.0])], None, None)
            .unwrap_err();
    assert!(matches!(e, crate::Error::NonFinite { .. }), "{e}");
    let mut bad = m.clone();
    bad[0] = 2.0;
    let e =
        Chain::from_joints("x", "base", vec![j([0.0, 0.0, 1.0], bad, [-1.0, 1.0])], None, None).unwrap_err();
    assert!(e.to_string().contains("elbow"), "{e}");
    assert!(Chain::from_joints("x", "base", vec![j([0.0, 0.0, 1.0], m, [1.0, -1.0])], None, None).is_err());
    assert!(Chain::from_joints("x", "base", vec![], None, None).is_err());
}

#[test]
fn batch_frames_velocities_and_limits_match_rows() {
    let robot = preset_chain("puma560").unwrap();
    let d = robot.dof();
    // More rows than PAR_CHUNK so the parallel path runs too.
    let n = PAR_CHUNK + 37;
    let q: Vec<f64> = (0..n as u64).flat_map(|i| random_q(&robot, 7, i)).collect();
    let frames = frames_batch(&robot, &q).unwrap();
    assert_eq!(frames.len(), n * (d + 1) * 16);
    for w in [3, 6] {
        let xdot: Vec<f64> = (0..n * w).map(|i| ((i % 11) as f64 - 5.0) * 0.01).collect();
        let batch = joint_velocities_batch(&robot, &q, &xdot).unwrap();
        for i in [0, 1, n / 2, n - 1] {
            let row = joint_velocities(&robot, &q[i * d..(i + 1) * d], &xdot[i * w..(i + 1) * w]).unwrap();
            assert_eq!(&batch[i * d..(i + 1) * d], row.as_slice());
        }
    }
    assert!(joint_velocities_batch(&robot, &q, &[0.0; 4]).is_err());
    for i in [0, n - 1] {
        let qi = &q[i * d..(i + 1) * d];
        let mut last = [0.0; 16];
        robot.fk(qi).write_row_major(&mut last);
        let mut f = [Frame::identity(); MAX_DOF + 1];
        robot.frames(qi, &mut f[..d + 1]);
        let mut tip = [0.0; 16];
        f[d].mul(robot.tool()).write_row_major(&mut tip);
        assert_eq!(&frames[(i * (d + 1) + d) * 16..(i * (d + 1) + d + 1) * 16], &tip);
        for (a, b) in tip.iter().zip(&last) {
            assert_abs_diff_eq!(a, b, epsilon = 1e-12);
        }
    }
    check_limits_batch(&robot, &q).unwrap();
    let mut bad = q.clone();
    bad[5 * d + 1] = 100.0;
    bad[9 * d] = 100.0;
    match check_limits_batch(&robot, &bad) {
        Err(crate::Error::JointLimit { joint, value, .. }) => assert_eq!((joint, value), (1, 100.0)),
        other => panic!("expected a joint-limit error, got {other:?}"),
    }
}

#[test]
fn rotation_vector_inverts_the_exponential_also_near_pi() {
    for (k, angle) in [0.0, 1e-9, 0.3, 2.0, PI - 1e-4, PI - 1e-9, PI].iter().enumerate() {
        let axis = Vector3::new(0.3, -0.5 + k as f64 * 0.1, 0.8).normalize();
        let r =
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), *angle).into_inner();
        let w = rotation_vector(&r);
        assert!((rotation_angle(&r) - angle).abs() < 1e-9, "angle {angle}");
        let back = nalgebra::Rotation3::new(w).into_inner();
        assert!((back - r).abs().max() < 1e-8, "angle {angle}: {w:?}");
    }
}

#[test]
fn pose_polish_converges_from_nearby_starts_on_6_and_7_dof_arms() {
    let p = PosePolish { iters: 100, tol_pos: 1e-10, tol_rot: 1e-10, length: 0.2 };
    for name in ["ur5", "panda", "puma560"] {
        let robot = preset_chain(name).unwrap();
        let mut solved = 0;
        for i in 0..100 {
            let q = random_q(&robot, 31, i);
            let target = robot.fk(&q);
            let mut g = stream(32, i, 0);
            let mut q0: Vec<f64> = q.iter().map(|v| v + uniform(&mut g, -0.2, 0.2)).collect();
            for (v, l) in q0.iter_mut().zip(robot.limits()) {
                *v = v.clamp(l[0], l[1]);
            }
            let (ep, er) = dls_pose(&robot, &target, &mut q0, &p);
            let (cp, cr) = pose_error(&target, &robot.fk(&q0));
            assert!((cp - ep).abs() < 1e-15 && (cr - er).abs() < 1e-15);
            assert!(robot.check_limits(&q0).is_ok());
            if ep < 1e-10 && er < 1e-10 {
                solved += 1;
            }
        }
        assert!(solved >= 95, "{name}: {solved}/100");
    }
}

/// Targets whose solution has a joint at its limit, polished from starts with that joint at
/// the same limit and the others off: the held joint (active set) lets the others converge.
#[test]
fn pose_polish_converges_with_a_joint_held_at_its_limit() {
    let p = PosePolish { iters: 30, tol_pos: 1e-9, tol_rot: 1e-9, length: 0.2 };
    let robot = preset_chain("panda").unwrap();
    let mut solved = 0;
    for i in 0..100 {
        let mut q = random_q(&robot, 33, i);
        let (jl, side) = ([1, 3, 5][i as usize % 3], (i as usize / 3) % 2);
        q[jl] = robot.limits()[jl][side];
        let target = robot.fk(&q);
        let mut g = stream(34, i, 0);
        let mut q0: Vec<f64> = q.iter().map(|v| v + uniform(&mut g, -0.15, 0.15)).collect();
        q0[jl] = q[jl];
        for (v, l) in q0.iter_mut().zip(robot.limits()) {
            *v = v.clamp(l[0], l[1]);
        }
        let (ep, er) = dls_pose(&robot, &target, &mut q0, &p);
        assert!(robot.check_limits(&q0).is_ok());
        if ep < 1e-9 && er < 1e-9 {
            solved += 1;
        }
    }
    eprintln!("held-limit polish solved {solved}/100");
    assert!(solved >= 95, "{solved}/100");
}

#[test]
fn pose_targets_are_validated() {
    let mut m = [0.0; 16];
    Frame::translation(0.1, 0.2, 0.3).write_row_major(&mut m);
    assert!(pose_from_matrix("pose 0", &m).is_ok());
    let mut bad = m;
    bad[0] = 1.1;
    assert!(pose_from_matrix("pose 3", &bad).unwrap_err().to_string().contains("pose 3"));
    let f = pose_from_quaternion("q", &[0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0]).unwrap(); // normalised: 180° about z
    assert!((f.rot - Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)).abs().max() < 1e-12);
    assert!(pose_from_quaternion("q", &[0.0; 7]).unwrap_err().to_string().contains("zero"));
    assert!(pose_from_quaternion("q", &[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
    // Any finite non-zero norm normalises (the squared norm of 1e200 overflows, of 1e-200
    // underflows to zero).
    for s in [1e200, 1e-200, f64::MAX] {
        let g = pose_from_quaternion("q", &[0.0, 0.0, 0.0, 0.0, 0.0, s, 0.0]).unwrap();
        assert!((g.rot - f.rot).abs().max() < 1e-12, "{s}");
    }
    // A mirror passes the orthonormality test; the error says what it is.
    let mut mirror = m;
    mirror[10] = -1.0;
    let e = pose_from_matrix("pose 1", &mirror).unwrap_err().to_string();
    assert!(e.contains("reflection") && e.contains("pose 1"), "{e}");
    // The bottom row is held to the same tolerance: rounding there (a matrix computed in
    // floating point) passes, more does not.
    for (k, off, ok) in [(12, 1e-17, true), (15, 1e-9, true), (13, 2e-6, false), (15, 1e-3, false)] {
        let mut b = m;
        b[k] += off;
        match pose_from_matrix("pose 2", &b) {
            Ok(f) => assert!(ok && (f.pos - Vector3::new(0.1, 0.2, 0.3)).norm() == 0.0, "{k} {off}"),
            Err(e) => assert!(!ok && e.to_string().contains("bottom row"), "{k} {off}: {e}"),
        }
    }
}

#[test]
fn interpolated_poses_are_linear_in_position_and_slerp_in_orientation() {
    let a = pose_from_quaternion("a", &[0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]).unwrap();
    // 120° about z.
    let (s, c) = (60f64.to_radians().sin(), 60f64.to_radians().cos());
    let b = pose_from_quaternion("b", &[0.5, -0.2, 0.3, 0.0, 0.0, s, c]).unwrap();
    assert_eq!(interpolate_pose(&a, &b, 0.0), a);
    assert_eq!(interpolate_pose(&a, &b, 1.0), b);
    for t in [0.1, 0.25, 0.5, 0.9] {
        let f = interpolate_pose(&a, &b, t);
        assert!((f.pos - (a.pos * (1.0 - t) + b.pos * t)).norm() < 1e-15);
        // Uniform angular speed about the fixed axis: angle 120°·t about +z.
        let (ep, er) = pose_error(&a, &f);
        assert!(ep > 0.0 && (er - 120f64.to_radians() * t).abs() < 1e-12, "{t}: {er}");
        assert!((f.rot[(2, 2)] - 1.0).abs() < 1e-12 && f.rot[(1, 0)] > 0.0);
        assert!(Frame::check_rotation("f", &f.rot, 1e-12).is_ok());
    }
    // The shorter arc: from +170° to -170° about z is 20° through 180°, not 340° through 0°.
    let about_z = |deg: f64| {
        let h = (deg / 2.0).to_radians();
        pose_from_quaternion("z", &[0.0, 0.0, 0.0, 0.0, 0.0, h.sin(), h.cos()]).unwrap()
    };
    let mid = interpolate_pose(&about_z(170.0), &about_z(-170.0), 0.5);
    assert!(pose_error(&about_z(180.0), &mid).1 < 1e-12);
    let quarter = interpolate_pose(&about_z(170.0), &about_z(-170.0), 0.25);
    assert!(pose_error(&about_z(175.0), &quarter).1 < 1e-12);
    // Identical orientations: no division by a zero angle.
    let f = interpolate_pose(&a, &Frame { pos: b.pos, ..a }, 0.5);
    assert!((f.rot - a.rot).abs().max() < 1e-15);
}

#[test]
fn ur_closed_form_gives_eight_exact_branches_including_the_original() {
    use crate::rng::{stream, uniform};
    let ur5 = preset_chain("ur5").unwrap();
    assert!(is_ur_structure(&ur5) && !is_ur_structure(&preset_chain("puma560").unwrap()));
    let mut out = [[0.0; 6]; 8];
    let mut r = stream(21, 0, 0);
    let mut eights = 0;
    for _ in 0..200 {
        let q: Vec<f64> = (0..6).map(|_| uniform(&mut r, -3.1, 3.1)).collect();
        let t = ur5.fk(&q);
        let n = ur_ik(&ur5, &t, &mut out);
        // Up to 8: an elbow pair is absent when its shoulder/wrist choice leaves the wrist
        // out of the two links' reach.
        assert!(n >= 2 && n.is_multiple_of(2), "{n} branches for q = {q:?}");
        eights += usize::from(n == 8);
        for s in &out[..n] {
            let (ep, er) = pose_error(&t, &ur5.fk(s));
            assert!(ep < 1e-9 && er < 1e-9, "branch {s:?} of {q:?}: {ep} m, {er} rad");
        }
        let back = out[..n].iter().any(|s| s.iter().zip(&q).all(|(a, b)| wrap_angle(a - b).abs() < 1e-7));
        assert!(back, "the original configuration {q:?} is not among the branches");
    }
    assert!(eights > 100, "only {eights} of 200 poses have all 8 branches");
    assert_eq!(ur_ik(&ur5, &Frame::translation(5.0, 0.0, 0.0), &mut out), 0);
}

#[test]
fn reach_bound_holds_for_every_configuration_of_every_preset() {
    for name in PRESETS {
        let c = preset_chain(name).unwrap();
        for i in 0..2000 {
            let q = random_q(&c, 33, i);
            let p = c.position(&q);
            assert!(!c.beyond_reach(&p), "{name}: {:?} beyond the bound {}", q, c.reach_bound());
        }
        assert!(c.beyond_reach(&(Vector3::new(c.reach_bound() * 1.01, 0.0, 0.0) + c.base().pos)));
    }
}

/// Panda targets next to the stretched-elbow singularity (joint 4 within 0.01 rad of
/// −0.4667, where the shoulder–wrist distance peaks), polished with the solver's default 60
/// iterations to 1e-6 m / 1e-6 rad from starts up to 0.4 rad off: the gain-ratio damping
/// update solves 197 of these 200; the fixed ÷10 per accepted step it replaced solved 181
/// (λ alternated between a rejected and an accepted value, and the accepted steps crept).
#[test]
fn pose_polish_converges_next_to_the_stretched_elbow_singularity() {
    let p = PosePolish { iters: 60, tol_pos: 1e-6, tol_rot: 1e-6, length: 0.2 };
    let robot = preset_chain("panda").unwrap();
    let elbow = -((0.0825f64 / 0.316).atan() + (0.0825f64 / 0.384).atan());
    let mut solved = 0;
    for i in 0..200 {
        let mut q = random_q(&robot, 35, i);
        let mut g = stream(36, i, 0);
        q[3] = elbow + uniform(&mut g, -0.01, 0.01);
        let target = robot.fk(&q);
        let mut q0: Vec<f64> = q.iter().map(|v| v + uniform(&mut g, -0.4, 0.4)).collect();
        for (v, l) in q0.iter_mut().zip(robot.limits()) {
            *v = v.clamp(l[0], l[1]);
        }
        let (ep, er) = dls_pose(&robot, &target, &mut q0, &p);
        assert!(robot.check_limits(&q0).is_ok());
        if ep <= 1e-6 && er <= 1e-6 {
            solved += 1;
        }
    }
    eprintln!("stretched-elbow polish solved {solved}/200");
    assert!(solved >= 192, "{solved}/200");
}
