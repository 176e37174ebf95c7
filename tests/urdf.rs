//! Robots from URDF: small descriptions written here for the edge cases, and the Panda and UR5
//! of PyPI's `example-robot-data` (BSD-3; set `ERD_ROOT` to its `.../share/example-robot-data`
//! folder — `scripts/test.sh` does, and sets `REQUIRE_ERD=1` so a missing copy fails).

use ganpso_rs::kinematics::{Frame, JointType};
use ganpso_rs::rng::{stream, uniform};
use ganpso_rs::robot::{preset, Robot};
use ganpso_rs::urdf::{PackageDirs, UrdfOptions};
use ganpso_rs::Error;
use nalgebra::{Matrix3, Vector3};
use std::path::PathBuf;

fn erd_root() -> Option<PathBuf> {
    match std::env::var_os("ERD_ROOT") {
        Some(r) => Some(PathBuf::from(r)),
        None => {
            assert!(std::env::var_os("REQUIRE_ERD").is_none(), "REQUIRE_ERD is set but ERD_ROOT is not");
            eprintln!("note: ERD_ROOT not set; skipping the example-robot-data checks");
            None
        }
    }
}

fn random_q(r: &Robot, seed: u64, i: u64) -> Vec<f64> {
    let mut g = stream(seed, i, 0);
    r.limits().iter().map(|l| uniform(&mut g, l[0], l[1])).collect()
}

const RPC: &str = r#"<robot name="rpc">
  <link name="base"><collision><geometry><cylinder radius="0.05" length="0.1"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry></collision></link>
  <link name="slider"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <link name="flange"/>
  <link name="wrist"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="arm"/><child link="slider"/>
    <origin xyz="0 0 0.2" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/><limit lower="0" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="bolt" type="fixed"><parent link="slider"/><child link="flange"/><origin xyz="0.05 0 0"/></joint>
  <joint name="spin" type="continuous"><parent link="flange"/><child link="wrist"/><origin xyz="0 0 0.02"/><axis xyz="1 0 0"/></joint>
</robot>"#;

#[test]
fn prismatic_continuous_and_fixed_joints_from_urdf() {
    let r = Robot::from_urdf(RPC, &UrdfOptions::default()).unwrap();
    assert_eq!(r.dof(), 3);
    assert_eq!(r.joint_names(), ["turn", "slide", "spin"]);
    assert_eq!(r.link_names(), ["base", "arm", "slider", "wrist"]);
    assert_eq!(r.joint_types(), [JointType::Revolute, JointType::Prismatic, JointType::Continuous]);
    assert_eq!(r.limits()[1], [0.0, 0.3]);
    // The slide runs along the arm's x after the pitch: z of the rotated frame = world x.
    let p0 = r.position(&[0.0, 0.0, 0.0]);
    let p1 = r.position(&[0.0, 0.2, 0.0]);
    assert!(((p1 - p0) - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12, "{:?}", p1 - p0);
    // Home: base 0.1 up, arm 0.2 up, fixed bolt 0.05 along the slider's x (= world −z),
    // continuous joint 0.02 along the flange's z (= world +x).
    assert!((p0 - Vector3::new(0.02, 0.0, 0.25)).norm() < 1e-12, "{p0:?}");
    // Collision bodies: one per link with geometry, the fixed flange has none.
    let names: Vec<&str> = r.collision().bodies().iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["base", "arm", "slider"]);
    // The description survives the spec round trip, hash included.
    let spec = r.spec();
    let back = Robot::from_spec(&spec).unwrap();
    assert_eq!(back.spec().description_hash(), spec.description_hash());
    for i in 0..20 {
        let q = random_q(&r, 3, i);
        assert_eq!(back.fk(&q), r.fk(&q));
        assert_eq!(back.clearance(&q), r.clearance(&q));
    }
}

#[test]
fn tree_errors_name_the_links_and_joints() {
    let tree = r#"<robot name="t">
      <link name="b"/><link name="l"/><link name="f1"/><link name="f2"/>
      <joint name="j" type="revolute"><parent link="b"/><child link="l"/><limit lower="-1" upper="1"/></joint>
      <joint name="g1" type="prismatic"><parent link="l"/><child link="f1"/><limit lower="0" upper="0.04"/></joint>
      <joint name="g2" type="prismatic"><parent link="l"/><child link="f2"/><limit lower="0" upper="0.04"/>
        <mimic joint="g1"/></joint>
    </robot>"#;
    let e = Robot::from_urdf(tree, &UrdfOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, Error::Config { .. })
            && msg.contains("f1")
            && msg.contains("f2")
            && msg.contains("tip_link"),
        "{msg}"
    );
    let opts = UrdfOptions { tip_link: Some("f1".into()), ..Default::default() };
    assert_eq!(Robot::from_urdf(tree, &opts).unwrap().dof(), 2);
    let opts = UrdfOptions { tip_link: Some("f2".into()), ..Default::default() };
    let e = Robot::from_urdf(tree, &opts).unwrap_err().to_string();
    assert!(e.contains("g2") && e.contains("mimic"), "{e}");
    let e = Robot::from_urdf("<robot name='x'><link name='a'/>", &UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, Error::File { .. } | Error::InvalidValue { .. } | Error::Config { .. }), "{e}");
    let e = Robot::from_urdf("/no/such/robot.urdf", &UrdfOptions::default()).unwrap_err();
    assert!(e.to_string().contains("/no/such/robot.urdf"), "{e}");
}

#[test]
fn user_allowed_pairs_and_unknown_names() {
    let base = Robot::from_urdf(RPC, &UrdfOptions { acm_samples: 0, ..Default::default() }).unwrap();
    let opts = UrdfOptions {
        acm_samples: 0,
        allowed_pairs: vec![("base".into(), "slider".into())],
        ..Default::default()
    };
    let r = Robot::from_urdf(RPC, &opts).unwrap();
    let (b, s) = (r.collision().body_index("base").unwrap(), r.collision().body_index("slider").unwrap());
    assert!(r.collision().allowed_pairs().contains(&(b, s)));
    assert!(
        !base.collision().allowed_pairs().contains(&(b, s)) || base.collision().checked_pairs().is_empty()
    );
    let opts = UrdfOptions { allowed_pairs: vec![("base".into(), "nope".into())], ..Default::default() };
    assert!(Robot::from_urdf(RPC, &opts).unwrap_err().to_string().contains("nope"));
}

fn erd_robot(root: &std::path::Path, file: &str, base: &str, tip: &str) -> Robot {
    let opts = UrdfOptions {
        base_link: Some(base.into()),
        tip_link: Some(tip.into()),
        package_dirs: PackageDirs::List(vec![root.to_path_buf()]),
        ..Default::default()
    };
    let path = root.join("robots").join(file);
    Robot::from_urdf(path.to_str().unwrap(), &opts).unwrap()
}

#[test]
fn panda_from_example_robot_data_equals_the_dh_preset() {
    let Some(root) = erd_root() else { return };
    let u = erd_robot(&root, "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8");
    let d = preset("panda").unwrap();
    assert_eq!(u.dof(), 7);
    assert_eq!(u.limits(), d.limits());
    let mut worst: f64 = 0.0;
    for i in 0..1000 {
        let q = random_q(&d, 11, i);
        let (a, b) = (u.fk(&q), d.fk(&q));
        worst = worst.max((a.pos - b.pos).norm()).max((a.rot - b.rot).abs().max());
        let (mut ja, mut jb) = (vec![0.0; 42], vec![0.0; 42]);
        u.jacobian(&q, &mut ja);
        d.jacobian(&q, &mut jb);
        assert!(ja.iter().zip(&jb).all(|(x, y)| (x - y).abs() < 1e-12));
    }
    eprintln!("panda URDF vs DH: largest FK difference {worst:.2e}");
    assert!(worst <= 1e-12, "{worst}");
    // Its collision model: fitted capsules per link, home pose free, a sensible colliding share.
    let names: Vec<&str> = u.collision().bodies().iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names[..2], ["panda_link0", "panda_link1"]);
    assert!(!u.in_collision(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]));
    let n = 2000;
    let hits = (0..n).filter(|&i| u.in_collision(&random_q(&u, 12, i))).count();
    eprintln!("panda: {hits}/{n} random configurations collide (self or ground)");
    assert!(hits > 0 && hits < n as usize);
}

/// Rotation by `a` about z.
fn rz(a: f64) -> Frame {
    Frame {
        rot: Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::zeros(),
    }
}

fn inverse(f: &Frame) -> Frame {
    let rt = f.rot.transpose();
    Frame { rot: rt, pos: -(rt * f.pos) }
}

#[test]
fn ur5_from_example_robot_data_equals_the_dh_preset_up_to_base_and_tool() {
    let Some(root) = erd_root() else { return };
    let u = erd_robot(&root, "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0");
    let d = preset("ur5").unwrap();
    assert_eq!(u.dof(), 6);
    // T_urdf(q) = B · T_dh(q) · C for a base turn B about z and a constant tool C.
    let found = (0..4).map(|k| rz(k as f64 * std::f64::consts::FRAC_PI_2)).find_map(|b| {
        let c0 = inverse(&b.mul(&d.fk(&[0.0; 6]))).mul(&u.fk(&[0.0; 6]));
        let ok = (0..500).all(|i| {
            let q = random_q(&d, 13, i);
            let c = inverse(&b.mul(&d.fk(&q))).mul(&u.fk(&q));
            (c.pos - c0.pos).norm() < 1e-9 && (c.rot - c0.rot).abs().max() < 1e-9
        });
        ok.then_some((b, c0))
    });
    let (b, c) = found.expect("UR5 URDF and DH preset differ by more than a base turn and a tool frame");
    eprintln!("UR5: base turn {:?}, tool {:?}", b.rot, c);
}

/// Every vertex of every collision mesh on the chain, in world coordinates at `q` (URDF FK).
fn mesh_vertices_world(
    root: &std::path::Path,
    file: &str,
    base: &str,
    tip: &str,
    u: &Robot,
    q: &[f64],
) -> Vec<(String, Vector3<f64>)> {
    use ganpso_rs::urdf::{load_mesh_vertices, parse_chain_file, Geometry};
    let dirs = PackageDirs::List(vec![root.to_path_buf()]);
    let chain = parse_chain_file(&root.join("robots").join(file), Some(base), Some(tip), &dirs).unwrap();
    let mut frames = vec![Frame::identity(); u.dof() + 1];
    u.frames(q, &mut frames);
    let mut out = Vec::new();
    // Link k of the URDF chain sits on chain frame f with pose `pose` (fixed joints folded).
    let (mut f, mut pose) = (0usize, Frame::identity());
    for (k, link) in chain.links.iter().enumerate() {
        if k > 0 {
            let j = &chain.joints[k - 1];
            let r = j.origin.rotation();
            let o = Frame {
                rot: Matrix3::new(
                    r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
                ),
                pos: Vector3::from(j.origin.xyz),
            };
            if j.kind == ganpso_rs::urdf::JointKind::Fixed {
                pose = pose.mul(&o);
            } else {
                f += 1;
                pose = Frame::identity();
            }
        }
        for c in &link.collisions {
            if let Geometry::Mesh { path, scale } = &c.geometry {
                for v in load_mesh_vertices(path, *scale).unwrap() {
                    let local = Vector3::from(c.origin.transform_point(v));
                    out.push((link.name.clone(), frames[f].apply(&pose.apply(&local))));
                }
            }
        }
    }
    out
}

/// The fitted presets cover their meshes: every mesh vertex of link L lies inside one of the
/// preset's capsules of body L, in random configurations (preset FK, URDF meshes).
#[test]
fn fitted_preset_capsules_cover_every_mesh_vertex() {
    let Some(root) = erd_root() else { return };
    let cases = [
        ("panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8", 0.0),
        ("ur5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0", std::f64::consts::PI),
    ];
    for (name, file, base, tip, turn) in cases {
        let u = erd_robot(&root, file, base, tip);
        let d = preset(name).unwrap();
        let back = rz(-turn); // URDF world → DH world
        let mut checked = 0;
        for i in 0..5 {
            let q = random_q(&d, 21, i);
            let mut frames = vec![Frame::identity(); d.dof() + 1];
            d.frames(&q, &mut frames);
            for (link, w) in mesh_vertices_world(&root, file, base, tip, &u, &q) {
                let w = back.rot * w;
                let k = d.collision().body_index(&link).unwrap();
                let body = &d.collision().bodies()[k];
                let inside = body.segments.iter().enumerate().any(|(s, seg)| {
                    let a = frames[seg[0].frame].apply(&Vector3::from(seg[0].offset));
                    let b = frames[seg[1].frame].apply(&Vector3::from(seg[1].offset));
                    let t = ((w - a).dot(&(b - a)) / (b - a).norm_squared().max(1e-300)).clamp(0.0, 1.0);
                    (w - (a + (b - a) * t)).norm() <= body.radii[s] + 1e-9
                });
                assert!(inside, "{name}: a vertex of {link} is outside its capsules");
                checked += 1;
            }
        }
        eprintln!("{name}: {checked} mesh vertices inside the preset's capsules");
    }
}
