//! URDF import: parse a kinematic chain out of a URDF file ([`parse`]), load the collision
//! meshes of its links ([`mesh`]), cover each link's collision geometry with at most three
//! capsules ([`fit`]) and build the [`crate::Robot`] (`Robot::from_urdf`).
//!
//! Everything here treats its input as untrusted: sizes are bounded before anything is
//! allocated, every number is checked to be finite and of sane magnitude, and every error
//! names the joint, link and file it is about.

mod build;
pub mod fit;
pub mod mesh;
pub mod parse;

pub use build::{robot_from_chain, RobotSource, UrdfOptions};

pub use fit::{
    chain_capsules, fit_capsules, fit_mesh_capsules, fit_report, geometry_capsules, FitCapsule, FitReport,
    LinkCapsules,
};
pub use mesh::{load_mesh, load_mesh_vertices, Mesh};
pub use parse::{
    parse_chain, parse_chain_file, Collision, Geometry, JointKind, Mimic, Origin, PackageDirs, UrdfChain,
    UrdfJoint, UrdfLink,
};

/// Largest URDF text accepted, in bytes (64 MiB).
pub const MAX_URDF_BYTES: usize = 64 << 20;
/// Largest number of `<link>` or of `<joint>` elements accepted in one URDF.
pub const MAX_ELEMENTS: usize = 4096;
/// Largest mesh file accepted, in bytes (512 MiB).
pub const MAX_MESH_BYTES: u64 = 512 << 20;
/// Largest number of triangles (STL facets, OBJ faces) accepted in one mesh.
pub const MAX_TRIANGLES: usize = 5_000_000;
/// Largest number of vertices accepted in one OBJ mesh (three per allowed triangle).
pub const MAX_OBJ_VERTICES: usize = 3 * MAX_TRIANGLES;
/// Largest magnitude accepted for a coordinate, length or limit, in metres (or radians).
pub const MAX_COORD: f64 = 1e6;

/// Checks against the URDFs of the `example-robot-data` wheel, when `ERD_ROOT` points at its
/// `.../share/example-robot-data` folder (skipped with a note otherwise).
#[cfg(test)]
mod erd_tests {
    use super::*;
    use std::path::PathBuf;

    fn erd_root() -> Option<PathBuf> {
        match std::env::var_os("ERD_ROOT") {
            Some(r) => Some(PathBuf::from(r)),
            None => {
                eprintln!("note: ERD_ROOT not set; skipping the example-robot-data checks");
                None
            }
        }
    }

    /// Fits every collision element of every link, asserts coverage of all mesh vertices, and
    /// prints per-link capsule count and volumes.
    fn fit_and_report(chain: &UrdfChain) {
        for link in &chain.links {
            for c in &link.collisions {
                let caps = geometry_capsules(c, 3).expect("fit");
                let Geometry::Mesh { path, scale } = &c.geometry else {
                    eprintln!("{:>16}: primitive {:?} -> {} capsule(s)", link.name, c.geometry, caps.len());
                    continue;
                };
                let pts: Vec<[f64; 3]> = load_mesh_vertices(path, *scale)
                    .expect("mesh")
                    .iter()
                    .map(|&p| c.origin.transform_point(p))
                    .collect();
                for p in &pts {
                    assert!(
                        caps.iter().any(|k| k.contains(*p, fit::COVER_TOLERANCE)),
                        "{}: {p:?} uncovered",
                        link.name
                    );
                }
                let r = fit_report(&pts, &caps);
                eprintln!(
                    "{:>16}: {} capsule(s), capsule volume {:.6} m3, hull volume {:.6} m3, ratio {:.2} ({} vertices, {})",
                    link.name,
                    caps.len(),
                    r.capsule_volume,
                    r.hull_volume,
                    r.capsule_volume / r.hull_volume,
                    pts.len(),
                    path.file_name().map(|f| f.to_string_lossy()).unwrap_or_default()
                );
            }
        }
    }

    #[test]
    fn panda() {
        let Some(root) = erd_root() else { return };
        let urdf = root.join("robots/panda_description/urdf/panda.urdf");
        let dirs = PackageDirs::List(vec![root.clone()]);
        let e = parse_chain_file(&urdf, None, None, &dirs).expect_err("panda has several leaves");
        eprintln!("default tip: {e}");
        assert!(matches!(&e, crate::Error::Config { key, .. } if key == "tip_link"));
        let chain = parse_chain_file(&urdf, Some("panda_link0"), Some("panda_link8"), &dirs).expect("panda");
        // The package folder is also found from the URDF's own ancestors.
        assert_eq!(
            parse_chain_file(&urdf, Some("panda_link0"), Some("panda_link8"), &PackageDirs::None)
                .expect("panda"),
            chain
        );
        let revolute: Vec<&UrdfJoint> =
            chain.joints.iter().filter(|j| j.kind == JointKind::Revolute).collect();
        assert_eq!(revolute.len(), 7);
        assert_eq!(chain.joints.len(), 8);
        assert_eq!(chain.joints[7].kind, JointKind::Fixed);
        let limits = [
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ];
        for (j, l) in revolute.iter().zip(limits) {
            assert_eq!(j.limits, Some(l), "{}", j.name);
            assert_eq!(j.axis, [0.0, 0.0, 1.0]);
        }
        assert_eq!(chain.links.len(), 9);
        fit_and_report(&chain);
    }

    #[test]
    fn ur5() {
        let Some(root) = erd_root() else { return };
        let urdf = root.join("robots/ur_description/urdf/ur5_robot.urdf");
        let dirs = PackageDirs::List(vec![root.clone()]);
        let e = parse_chain_file(&urdf, None, None, &dirs).expect_err("ur5 has several leaves");
        eprintln!("default tip: {e}");
        let msg = e.to_string();
        assert!(msg.contains("tool0") && msg.contains("ee_link") && msg.contains("\"base\""), "{msg}");
        for tip in ["tool0", "ee_link"] {
            let chain = parse_chain_file(&urdf, Some("base_link"), Some(tip), &dirs).expect("ur5");
            assert_eq!(chain.joints.iter().filter(|j| j.kind == JointKind::Revolute).count(), 6);
            assert_eq!(chain.joints.len(), 7);
            // The file's literal, 3.14159265359 (elbow_joint).
            let [lo, hi] = chain.joints[2].limits.expect("elbow limits");
            let file_pi: f64 = "3.14159265359".parse().expect("number");
            assert_eq!((lo, hi), (-file_pi, file_pi));
            if tip == "tool0" {
                fit_and_report(&chain);
            }
        }
    }
}
