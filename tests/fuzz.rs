//! Property tests (issue 14 §7): constructors, loaders and geometry return `Ok` or a typed
//! `Err` for any input — never a panic — and what they accept behaves: accepted geometry is
//! finite and its clearances agree with a brute-force reference. proptest catches panics and
//! reports them as failures (shrunk); an abort fails the test binary. Fixed case counts and
//! proptest's deterministic default seed keep CI reproducible and under a minute (release).
//! The long campaign with many more cases is `scripts/fuzz.sh` (`PROPTEST_CASES` scales these).

use ganpso_rs::collision::{Obstacle, ObstacleShape};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{self, IkModel, Mode, TrainConfig};
use ganpso_rs::kinematics::{DhConvention, DhRow, Frame};
use ganpso_rs::robot::{preset, Robot, RobotSpec};
use ganpso_rs::urdf::UrdfOptions;
use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

/// `base` cases, scaled by `FUZZ_SCALE`, from the fixed seed `FUZZ_SEED` (default 14), so CI
/// is reproducible; scripts/fuzz.sh raises the scale and varies the seed for the campaign.
fn cfg(base: u32) -> Config {
    let env = |k: &str, d: u64| std::env::var(k).ok().and_then(|s| s.parse().ok()).unwrap_or(d);
    Config {
        cases: base.saturating_mul(env("FUZZ_SCALE", 1).clamp(1, 100_000) as u32),
        rng_seed: RngSeed::Fixed(env("FUZZ_SEED", 14)),
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    }
}

/// Floats of every class: ordinary, zero / negative zero, subnormal, huge, at and just past
/// the documented range, NaN and infinities.
fn any_f64(scale: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -scale..scale,
        1 => prop::sample::select(vec![
            0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e5, 1.0000001e5, 1e6, -1e6, 1.0000001e6, 1e7,
            1e100, 1e234, 1e300, -1e300, f64::MAX, f64::MIN, f64::NAN, f64::INFINITY,
            f64::NEG_INFINITY,
        ]),
    ]
}

/// Counts a case's outcome (accepted or a typed error); prints the tally once all `base`
/// cases of `name` ran (`scripts/fuzz.sh` shows these lines: `-- --nocapture`).
fn tally<T>(name: &'static str, base: u32, r: &Result<T, ganpso_rs::Error>) {
    static T: Mutex<BTreeMap<&'static str, (u32, u32)>> = Mutex::new(BTreeMap::new());
    let mut t = T.lock().unwrap_or_else(|e| e.into_inner());
    let e = t.entry(name).or_default();
    if r.is_ok() {
        e.0 += 1
    } else {
        e.1 += 1
    }
    if e.0 + e.1 == cfg(base).cases {
        println!("fuzz-count {name}: cases {}, ok {}, typed {}", e.0 + e.1, e.0, e.1);
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ganpso_fuzz_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn arm() -> &'static Robot {
    static R: OnceLock<Robot> = OnceLock::new();
    R.get_or_init(|| preset("paper-arm").unwrap())
}

/// A tiny position model (1 epoch, 8×8) and its file bytes, built once per test binary.
fn model() -> &'static (IkModel, Vec<u8>) {
    static M: OnceLock<(IkModel, Vec<u8>)> = OnceLock::new();
    M.get_or_init(|| {
        let r = arm();
        let data = Dataset::generate(r, 200, 0, true).unwrap();
        let cfg = TrainConfig { epochs: 1, hidden: vec![8, 8], mode: Mode::Gan, ..TrainConfig::default() };
        let m = gan::train(r, &data, &cfg, &mut |_| true).unwrap();
        let b = gan::to_bytes(&m).unwrap();
        (m, b)
    })
}

/// Cases per target in CI (about 10 s for all of them in release on 2 busy cores).
const N: u32 = 2000;

const X: [f64; 6] = [0.08, 0.03, 0.06, 0.05, -0.05, 0.1];

// ---------------------------------------------------------------------------------------------
// brute-force geometry references
// ---------------------------------------------------------------------------------------------

fn seg_point(a: Vector3<f64>, b: Vector3<f64>, p: Vector3<f64>) -> f64 {
    let ab = b - a;
    let l = ab.norm_squared();
    let t = if l == 0.0 { 0.0 } else { ((p - a).dot(&ab) / l).clamp(0.0, 1.0) };
    (a + ab * t - p).norm()
}

/// min over t ∈ [0, 1] of a convex function of t (ternary search plus the ends).
fn convex_min(f: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if f(m1) <= f(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    f(lo).min(f(0.0)).min(f(1.0))
}

fn point_box_sd(p: Vector3<f64>, c: Vector3<f64>, r: &Matrix3<f64>, h: [f64; 3]) -> f64 {
    let l = r.transpose() * (p - c);
    let d = Vector3::new(l.x.abs() - h[0], l.y.abs() - h[1], l.z.abs() - h[2]);
    d.map(|v| v.max(0.0)).norm() + d.max().min(0.0)
}

fn capsules(robot: &Robot, q: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    let c = ganpso_rs::robot::capsules_batch(robot, q).unwrap();
    let v = |s: &[f64], i: usize| Vector3::new(s[3 * i], s[3 * i + 1], s[3 * i + 2]);
    (0..c.radius.len()).map(|i| (v(&c.a, i), v(&c.b, i), c.radius[i])).collect()
}

// ---------------------------------------------------------------------------------------------
// constructors
// ---------------------------------------------------------------------------------------------

fn dh_rows() -> impl Strategy<Value = Vec<[f64; 4]>> {
    prop::collection::vec([any_f64(3.0), any_f64(0.5), any_f64(0.5), any_f64(3.0)], 0..5)
}

proptest! {
    #![proptest_config(cfg(N))]

    /// Robot::new (DH) accepts only the documented range, and what it accepts is usable.
    #[test]
    fn robot_from_dh_is_ok_or_typed(
        rows in dh_rows(),
        modified in any::<bool>(),
        limits in prop::option::of(prop::collection::vec([any_f64(4.0), any_f64(4.0)], 0..5)),
        tool in prop::option::of([any_f64(0.3), any_f64(0.3), any_f64(0.3)]),
    ) {
        let dh: Vec<DhRow> =
            rows.iter().map(|r| DhRow { theta_offset: r[0], d: r[1], a: r[2], alpha: r[3] }).collect();
        let conv = if modified { DhConvention::Modified } else { DhConvention::Standard };
        let lims = limits.map(|l| l.into_iter().collect::<Vec<[f64; 2]>>());
        let tool = match tool {
            None => None,
            Some(t) => match Frame::from_row_major("tool", &[
                1.0, 0.0, 0.0, t[0], 0.0, 1.0, 0.0, t[1], 0.0, 0.0, 1.0, t[2], 0.0, 0.0, 0.0, 1.0,
            ]) {
                Ok(f) => Some(f),
                Err(e) => {
                    tally("robot_from_dh", N, &Err::<(), _>(e));
                    return Ok(());
                }
            },
        };
        let res = Robot::new("fuzz", conv, dh, lims, None, tool);
        tally("robot_from_dh", N, &res);
        if let Ok(r) = res {
            for row in &rows {
                prop_assert!(row.iter().all(|v| v.is_finite() && v.abs() <= 1e6), "accepted {row:?}");
            }
            prop_assert!(r.reach().is_finite() && r.reach() > 0.0, "reach {}", r.reach());
            let q: Vec<f64> = r.limits().iter().map(|l| {
                prop_assert!(l[0].is_finite() && l[1].is_finite() && l[0] <= l[1], "limits {l:?}");
                Ok((l[0] + l[1]) / 2.0)
            }).collect::<Result<_, TestCaseError>>()?;
            prop_assert!(r.fk(&q).pos.iter().all(|v| v.is_finite()));
            let c = r.clearance(&q);
            prop_assert!(c.is_finite() || c == f64::INFINITY, "clearance {c}");
        }
    }

    /// Obstacle::new + clearance: never panics, refuses what is outside the documented range,
    /// and inside it agrees with a brute-force distance (spheres, capsules; boxes when apart).
    #[test]
    fn obstacle_clearance_matches_brute_force(
        kind in 0u8..3,
        c in [any_f64(0.4), any_f64(0.4), any_f64(0.4)],
        size in [any_f64(0.2), any_f64(0.2), any_f64(0.2)],
        b in [any_f64(0.4), any_f64(0.4), any_f64(0.4)],
        axis in [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0],
        angle in -3.2f64..3.2,
        q in [-3.1f64..3.1, -3.1f64..3.1, -2.7f64..2.7],
    ) {
        let shape = match kind {
            0 => ObstacleShape::Sphere { radius: size[0] },
            1 => ObstacleShape::Box { half_extents: size },
            _ => ObstacleShape::Capsule { a: [0.0; 3], b, radius: size[0] },
        };
        let ax = Vector3::from(axis);
        let rot = if ax.norm() > 1e-3 {
            *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(ax), angle).matrix()
        } else {
            Matrix3::identity()
        };
        let centre = Vector3::from(c);
        let res = Obstacle::new("o", shape.clone(), rot, centre);
        tally("obstacle_clearance", N, &res);
        let Ok(o) = res else { return Ok(()) };
        prop_assert!(c.iter().all(|v| v.is_finite() && v.abs() <= 1e6), "centre {c:?} accepted");
        let mut robot = arm().clone();
        let base = robot.clearance(&q);
        robot.collision_mut().add_obstacle(o);
        let got = robot.clearance(&q);
        prop_assert!(got.is_finite(), "clearance {got}");
        let mut want = base;
        let mut penetrating_box = false;
        for (a, bb, r) in capsules(&robot, &q) {
            let d = match &shape {
                ObstacleShape::Sphere { radius } => seg_point(a, bb, centre) - r - radius,
                ObstacleShape::Box { half_extents } => {
                    let d = convex_min(|t| point_box_sd(a + (bb - a) * t, centre, &rot, *half_extents)) - r;
                    penetrating_box |= d < 0.0;
                    d
                }
                ObstacleShape::Capsule { a: _, b: ob, radius } => {
                    let ob = centre + rot * Vector3::from(*ob);
                    convex_min(|t| seg_point(centre, ob, a + (bb - a) * t)) - r - radius
                }
            };
            want = want.min(d);
        }
        let tol = 1e-7 * (1.0 + c.iter().chain(&size).map(|v| v.abs()).fold(0.0, f64::max));
        if penetrating_box {
            // parry reports the penetration depth (EPA), not the min signed distance: sign only
            prop_assert!(got < tol, "box penetrates (reference {want}), clearance {got}");
        } else {
            prop_assert!((got - want).abs() <= tol, "clearance {got}, brute force {want}");
        }
        prop_assert_eq!(robot.in_collision(&q), got < 0.0);
    }

    /// A robot spec (what pickles and model files carry) with random edits: Ok or typed.
    #[test]
    fn robot_from_edited_spec_is_ok_or_typed(
        which in 0usize..4,
        edits in prop::collection::vec((0usize..64, any_f64(2.0)), 1..4),
    ) {
        let name = ["paper-arm", "ur5", "panda", "puma560"][which];
        let spec = preset(name).unwrap().spec();
        let mut v = serde_json::to_value(&spec).unwrap();
        let mut leaves = Vec::new();
        collect_numbers(&v, String::new(), &mut leaves);
        for (i, x) in &edits {
            let p = &leaves[i % leaves.len()];
            // JSON has no NaN/inf: those become null, which must also be refused cleanly
            *v.pointer_mut(p).unwrap() = serde_json::Number::from_f64(*x).map_or(serde_json::Value::Null, Into::into);
        }
        let res = serde_json::from_value::<RobotSpec>(v)
            .map_err(|e| ganpso_rs::Error::invalid("spec", e.to_string()))
            .and_then(|spec| Robot::from_spec(&spec));
        tally("robot_from_spec", N, &res);
        if let Ok(r) = res {
            prop_assert!(r.reach().is_finite() && r.reach() > 0.0);
            for o in r.collision().obstacles() {
                prop_assert!(o.translation.iter().all(|v| v.abs() <= 1e6));
            }
            let q: Vec<f64> = r.limits().iter().map(|l| (l[0] + l[1]) / 2.0).collect();
            prop_assert!(r.fk(&q).pos.iter().all(|v| v.is_finite()));
            let c = r.clearance(&q);
            prop_assert!(c.is_finite() || c == f64::INFINITY, "clearance {c}");
        }
    }
}

fn collect_numbers(v: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Number(_) => out.push(path),
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                collect_numbers(x, format!("{path}/{i}"), out);
            }
        }
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                collect_numbers(x, format!("{path}/{}", k.replace('~', "~0").replace('/', "~1")), out);
            }
        }
        _ => {}
    }
}

// ---------------------------------------------------------------------------------------------
// loaders
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
enum Mutation {
    Flip(usize, u8),
    Truncate(usize),
    Insert(usize, Vec<u8>),
    Overwrite(usize, u64),
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(
        prop_oneof![
            4 => (any::<usize>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
            1 => any::<usize>().prop_map(Mutation::Truncate),
            1 => (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(i, v)| Mutation::Insert(i, v)),
            1 => (any::<usize>(), any::<u64>()).prop_map(|(i, v)| Mutation::Overwrite(i, v)),
        ],
        1..4,
    )
}

/// Applies the mutations; returns the bytes and the smallest index changed.
fn mutate(orig: &[u8], muts: &[Mutation]) -> (Vec<u8>, usize) {
    let mut b = orig.to_vec();
    let mut first = usize::MAX;
    for m in muts {
        if b.is_empty() {
            break;
        }
        match m {
            Mutation::Flip(i, bit) => {
                let i = i % b.len();
                b[i] ^= 1 << bit;
                first = first.min(i);
            }
            Mutation::Truncate(i) => {
                let i = i % b.len();
                b.truncate(i);
                first = first.min(i);
            }
            Mutation::Insert(i, v) => {
                let i = i % b.len();
                b.splice(i..i, v.iter().copied());
                first = first.min(i);
            }
            Mutation::Overwrite(i, v) => {
                let i = i % b.len();
                let e = (i + 8).min(b.len());
                b[i..e].copy_from_slice(&v.to_le_bytes()[..e - i]);
                first = first.min(i);
            }
        }
    }
    (b, first)
}

fn header_end(b: &[u8]) -> usize {
    8 + u64::from_le_bytes(b[..8].try_into().unwrap()) as usize
}

proptest! {
    #![proptest_config(cfg(N))]

    /// Model file bytes: corrupt, truncated or grown files are typed errors; a file that
    /// loads after a change in the tensor bytes predicts exactly as the original (checksums).
    #[test]
    fn model_bytes_are_ok_or_typed(muts in mutations()) {
        let (m, orig) = model();
        let (b, first) = mutate(orig, &muts);
        let res = gan::from_bytes(&b);
        tally("model_bytes", N, &res);
        if let Ok(loaded) = res {
            let p = loaded.predict(&X, 2, 3).unwrap();
            prop_assert!(p.iter().all(|v| v.is_finite()));
            let only_flips = muts.iter().all(|m| matches!(m, Mutation::Flip(..) | Mutation::Overwrite(..)));
            if only_flips && first >= header_end(orig) {
                prop_assert_eq!(p, m.predict(&X, 2, 3).unwrap(), "corrupt tensor bytes loaded");
            }
        }
    }

    /// Metadata edits (the JSON header: robot, config, history, checksums, tensor table).
    #[test]
    fn model_metadata_edits_are_ok_or_typed(
        key in 0usize..16,
        edits in prop::collection::vec((0usize..256, any_f64(100.0)), 1..3),
        table in prop::option::of((0usize..8, 0u8..3, any::<u64>())),
    ) {
        let (_, orig) = model();
        let n = header_end(orig);
        let mut h: serde_json::Value = serde_json::from_slice(&orig[8..n]).unwrap();
        let meta = h["__metadata__"].as_object_mut().unwrap();
        let keys: Vec<String> = meta.keys().cloned().collect();
        let k = &keys[key % keys.len()];
        if let Ok(mut inner) = serde_json::from_str::<serde_json::Value>(meta[k].as_str().unwrap()) {
            let mut leaves = Vec::new();
            collect_numbers(&inner, String::new(), &mut leaves);
            for (i, x) in &edits {
                if leaves.is_empty() {
                    break;
                }
                let p = &leaves[i % leaves.len()];
                *inner.pointer_mut(p).unwrap() =
                    serde_json::Number::from_f64(*x).map_or(serde_json::Value::Null, Into::into);
            }
            meta[k] = serde_json::Value::String(inner.to_string());
        } else {
            meta[k] = serde_json::Value::String(format!("{}", edits[0].1));
        }
        if let Some((t, field, v)) = table {
            let names: Vec<String> = h.as_object().unwrap().keys().filter(|k| *k != "__metadata__").cloned().collect();
            let e = &mut h[&names[t % names.len()]];
            match field {
                0 => e["shape"] = serde_json::json!([v % 1000, v >> 40]),
                1 => e["data_offsets"] = serde_json::json!([v % 5000, v % 7000]),
                _ => e["dtype"] = serde_json::json!(["F64", "F16", "I32", "BOOL"][(v % 4) as usize]),
            }
        }
        let mut hs = h.to_string().into_bytes();
        while !hs.len().is_multiple_of(8) {
            hs.push(b' ');
        }
        let mut b = (hs.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(&hs);
        b.extend_from_slice(&orig[n..]);
        let res = gan::from_bytes(&b);
        tally("model_metadata", N, &res);
        if let Ok(loaded) = res {
            let p = loaded.predict(&X, 2, 3).unwrap();
            // A loaded model's config passed TrainConfig::validate (leaky slope in [0, 1]).
            prop_assert!(p.iter().all(|v| v.is_finite()), "NaN prediction from edited metadata");
        }
    }

    /// Checkpoints (model + optimiser state) through `gan::load` from a file.
    #[test]
    fn checkpoint_bytes_are_ok_or_typed(muts in mutations()) {
        static CK: OnceLock<Vec<u8>> = OnceLock::new();
        let orig = CK.get_or_init(|| {
            let r = arm();
            let data = Dataset::generate(r, 200, 0, true).unwrap();
            let cfg = TrainConfig { epochs: 1, hidden: vec![8], mode: Mode::Gan, ..TrainConfig::default() };
            let path = tmp("c.ckpt");
            let _ = std::fs::remove_file(&path);
            gan::train_checkpointed(r, &data, &cfg, &path, 1, &mut |_| true).unwrap();
            std::fs::read(path).unwrap()
        });
        let (b, _) = mutate(orig, &muts);
        let path = tmp(&format!("m{}.ckpt", rand_name(&b)));
        std::fs::write(&path, &b).unwrap();
        let res = gan::load(&path);
        tally("checkpoint_bytes", N, &res);
        if let Ok((m, _state)) = res {
            prop_assert!(m.predict(&X, 1, 0).unwrap().iter().all(|v| v.is_finite()));
        }
        let _ = std::fs::remove_file(path);
    }

    /// Dataset `.npz` files: byte mutations and crafted `.npy` headers (shape, dtype, order).
    #[test]
    fn dataset_npz_is_ok_or_typed(
        muts in mutations(),
        header in prop::option::of((0usize..2, 0usize..12)),
    ) {
        static DS: OnceLock<Vec<u8>> = OnceLock::new();
        let orig = DS.get_or_init(|| {
            let p = tmp("d.npz");
            Dataset::generate(arm(), 20, 0, true).unwrap().save(&p).unwrap();
            std::fs::read(p).unwrap()
        });
        let b = match header {
            None => mutate(orig, &muts).0,
            Some((which, e)) => crafted_npz(which, e),
        };
        let path = tmp(&format!("d{}.npz", rand_name(&b)));
        std::fs::write(&path, &b).unwrap();
        let res = Dataset::load(&path, None);
        tally("dataset_npz", N, &res);
        if let Ok(d) = res {
            prop_assert!(!d.is_empty() && d.q.len() == d.len() * d.dof && d.x.len() == d.len() * 3);
            prop_assert!(d.q.iter().chain(&d.x).chain(&d.rot).all(|v| v.is_finite()));
            prop_assert!(d.rot.is_empty() || d.rot.len() == d.len() * 9);
            if header.is_some() {
                prop_assert!(d.len() == 20 && d.dof == 3, "crafted header loaded as {} x {}", d.len(), d.dof);
            }
        }
        let _ = std::fs::remove_file(path);
    }

    /// URDF text with mutated attribute values, deleted and duplicated elements, truncations.
    #[test]
    fn urdf_text_is_ok_or_typed(edits in prop::collection::vec((0u8..4, any::<usize>(), 0usize..16), 1..4)) {
        const NUM: [&str; 16] = ["0", "-0", "1e308", "-1e308", "1e7", "nan", "inf", "-inf", "1e-320",
                                 "0.5", "", "x", "1 2", "1e400", "0 0 0", "3"];
        let mut s = URDF.to_string();
        for (kind, i, v) in &edits {
            match kind {
                0 => {
                    let quotes: Vec<usize> = s.match_indices('"').map(|(i, _)| i).collect();
                    if quotes.len() >= 2 {
                        let k = (i % (quotes.len() / 2)) * 2;
                        s.replace_range(quotes[k] + 1..quotes[k + 1], NUM[*v]);
                    }
                }
                1 | 2 => {
                    let tags: Vec<(usize, usize)> = s.match_indices('<').filter_map(|(a, _)| {
                        s[a..].find("/>").map(|e| (a, a + e + 2))
                    }).collect();
                    if !tags.is_empty() {
                        let (a, e) = tags[i % tags.len()];
                        if s[a..e].matches('<').count() == 1 {
                            if *kind == 1 { s.replace_range(a..e, "") } else { let t = s[a..e].to_string(); s.insert_str(e, &t) }
                        }
                    }
                }
                _ => {
                    let mut cut = i % (s.len() + 1);
                    while !s.is_char_boundary(cut) { cut -= 1; }
                    s.truncate(cut);
                }
            }
        }
        let opts = UrdfOptions { acm_samples: 100, ..UrdfOptions::default() };
        let res = Robot::from_urdf(&s, &opts);
        tally("urdf_text", N, &res);
        if let Ok(r) = res {
            prop_assert!(r.reach().is_finite() && r.reach() > 0.0, "reach {}", r.reach());
            let q: Vec<f64> = r.limits().iter().map(|l| {
                prop_assert!(l.iter().all(|v| v.is_finite() && v.abs() <= 1e6), "limits {l:?}");
                Ok((l[0] + l[1]) / 2.0)
            }).collect::<Result<_, TestCaseError>>()?;
            prop_assert!(r.fk(&q).pos.iter().all(|v| v.is_finite()));
            let c = r.clearance(&q);
            prop_assert!(c.is_finite() || c == f64::INFINITY, "clearance {c}");
        }
    }

    /// predict refuses targets outside the geometry range instead of returning NaN
    /// (fuzz find: |x| ≳ 1e38 gave NaN joints), and is finite inside it.
    #[test]
    fn predict_is_finite_or_typed(x in [any_f64(0.2), any_f64(0.2), any_f64(0.2)], n in 1usize..4) {
        let (m, _) = model();
        let res = m.predict(&x, n, 0);
        tally("predict", N, &res);
        match res {
            Ok(q) => {
                prop_assert!(x.iter().all(|v| v.is_finite() && v.abs() <= 1e6), "accepted {x:?}");
                prop_assert!(q.iter().all(|v| v.is_finite()), "NaN joints for {x:?}");
                prop_assert_eq!(q.len(), n * 3);
            }
            Err(e) => prop_assert!(
                matches!(e, ganpso_rs::Error::NonFinite { .. } | ganpso_rs::Error::InvalidValue { .. }),
                "{e:?}"
            ),
        }
    }
}

fn rand_name(b: &[u8]) -> u64 {
    b.iter().fold(1469598103934665603u64, |h, &x| (h ^ x as u64).wrapping_mul(1099511628211))
}

/// An `.npz` of a 20×3 dataset with the `.npy` header of `q` (which = 0) or `x` (1) replaced
/// by one of a list of hostile headers; the zip itself is valid (stored, right CRCs).
fn crafted_npz(which: usize, e: usize) -> Vec<u8> {
    use std::io::Write;
    let d = Dataset::generate(arm(), 20, 0, true).unwrap();
    const HEADERS: [&str; 12] = [
        "{'descr': '<f8', 'fortran_order': False, 'shape': (2305843009213693952, 3), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (18446744073709551615, 1), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (0, 3), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (60,), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (20, 3, 1), }",
        "{'descr': '<f8', 'fortran_order': True, 'shape': (20, 3), }",
        "{'descr': '>f8', 'fortran_order': False, 'shape': (20, 3), }",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (20, 3), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 6), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (-1, 3), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (), }",
        "{'descr': '|O', 'fortran_order': False, 'shape': (20, 3), }",
    ];
    let npy = |header: &str, data: &[f64]| {
        let mut h = header.to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut v = b"\x93NUMPY\x01\x00".to_vec();
        v.extend_from_slice(&(h.len() as u16).to_le_bytes());
        v.extend_from_slice(h.as_bytes());
        for x in data {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v
    };
    let plain = "{'descr': '<f8', 'fortran_order': False, 'shape': (20, 3), }";
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        let opt = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        for (k, (name, data)) in [("q.npy", &d.q), ("x.npy", &d.x)].into_iter().enumerate() {
            z.start_file(name, opt).unwrap();
            z.write_all(&npy(if k == which { HEADERS[e] } else { plain }, data)).unwrap();
        }
        z.finish().unwrap();
    }
    buf.into_inner()
}

const URDF: &str = r#"<robot name="r">
  <link name="base"><collision><geometry><cylinder radius="0.05" length="0.1"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry></collision></link>
  <link name="slider"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <link name="tip"><collision><geometry><capsule radius="0.01" length="0.05"/></geometry></collision></link>
  <joint name="turn" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="arm"/><child link="slider"/>
    <origin xyz="0 0 0.2" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/><limit lower="0" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="slider"/><child link="tip"/><origin xyz="0 0 0.02"/><axis xyz="1 0 0"/></joint>
</robot>"#;

/// Regression (found by `obstacle_clearance_matches_brute_force`, FUZZ_SCALE=30): a rotated,
/// elongated box 2 cm from the arm was reported touching (clearance 0) by parry's GJK/EPA on
/// the rotated cuboid; the query now runs in the box's frame.
#[test]
fn rotated_elongated_box_clearance_regression() {
    let c = Vector3::new(0.1145624728178091, -0.35408675676141554, -0.3825125646380914);
    let axis = nalgebra::Unit::new_normalize(Vector3::new(
        0.8604092131800491,
        0.45762836435732085,
        0.6537727814483912,
    ));
    let rot = *Rotation3::from_axis_angle(&axis, 2.679641783853221).matrix();
    let q = [0.0, 2.453115837220357, -2.195786191425822];
    for long in [1e5, 3e4, 1e4, 1e3, 10.0] {
        let h = [long, 0.1454396716188351, 0.1373020643865471];
        let mut robot = arm().clone();
        let base = robot.clearance(&q);
        robot
            .collision_mut()
            .add_obstacle(Obstacle::new("b", ObstacleShape::Box { half_extents: h }, rot, c).unwrap());
        let want = capsules(&robot, &q)
            .into_iter()
            .map(|(a, b, r)| convex_min(|t| point_box_sd(a + (b - a) * t, c, &rot, h)) - r)
            .fold(base, f64::min);
        let got = robot.clearance(&q);
        assert!((got - want).abs() < 1e-9, "half extent {long}: clearance {got}, brute force {want}");
    }
}

/// Regression (found by `model_metadata_edits_are_ok_or_typed`, FUZZ_SCALE=40): a reach of
/// 5e-324 in a model file's robot metadata passed "finite and > 0" and made every prediction
/// NaN (targets are divided by the reach); reaches below 1 µm are refused on every path.
#[test]
fn subnormal_reach_is_refused() {
    for bad in [5e-324, 1e-300, 1e-7] {
        assert!(arm().clone().with_reach(bad).is_err(), "{bad}");
        let mut spec = arm().spec();
        spec.reach = bad;
        assert!(Robot::from_spec(&spec).is_err(), "{bad}");
    }
    assert!(arm().clone().with_reach(1e-6).is_ok());
}
