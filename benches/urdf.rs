//! Robots from URDF (issue 12): load time (parse + mesh capsule fit + allowed pairs) of the
//! Panda and UR5 of PyPI example-robot-data (needs `ERD_ROOT`, skipped otherwise), and FK /
//! Jacobian of the URDF chains beside the DH presets of the same arms.
use criterion::{criterion_group, criterion_main, Criterion};
use ganpso_rs::robot::{preset, Robot};
use ganpso_rs::urdf::{PackageDirs, UrdfOptions};
use std::hint::black_box;
use std::path::PathBuf;

fn opts(root: &std::path::Path, base: &str, tip: &str) -> UrdfOptions {
    UrdfOptions {
        base_link: Some(base.into()),
        tip_link: Some(tip.into()),
        package_dirs: PackageDirs::List(vec![root.to_path_buf()]),
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let Some(root) = std::env::var_os("ERD_ROOT").map(PathBuf::from) else {
        eprintln!("ERD_ROOT not set: skipping the URDF benches");
        return;
    };
    let cases = [
        ("panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8"),
        ("ur5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    ];
    let mut g = c.benchmark_group("urdf_load");
    g.sample_size(10);
    for (name, file, base, tip) in cases {
        let path = root.join("robots").join(file);
        let path = path.to_str().unwrap().to_string();
        let o = opts(&root, base, tip);
        g.bench_function(name, |b| b.iter(|| black_box(Robot::from_urdf(&path, &o).unwrap().dof())));
    }
    g.finish();
    for (name, file, base, tip) in cases {
        let path = root.join("robots").join(file);
        let u = Robot::from_urdf(path.to_str().unwrap(), &opts(&root, base, tip)).unwrap();
        let d = preset(name).unwrap();
        let q: Vec<f64> = d.limits().iter().map(|l| 0.3 * l[0] + 0.7 * l[1]).collect();
        let mut j = vec![0.0; 6 * d.dof()];
        c.bench_function(&format!("fk/{name}/urdf"), |b| b.iter(|| black_box(u.fk(black_box(&q)))));
        c.bench_function(&format!("fk/{name}/dh"), |b| b.iter(|| black_box(d.fk(black_box(&q)))));
        c.bench_function(&format!("jacobian/{name}/urdf"), |b| {
            b.iter(|| black_box(u.jacobian(black_box(&q), &mut j)))
        });
        c.bench_function(&format!("jacobian/{name}/dh"), |b| {
            b.iter(|| black_box(d.jacobian(black_box(&q), &mut j)))
        });
        c.bench_function(&format!("collision/{name}/fitted"), |b| {
            b.iter(|| black_box(d.in_collision(black_box(&q))))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
