use super::*;
use crate::robot::preset;
use std::path::Path;

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ganpso_ds_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn generated_dataset_is_collision_free_exact_and_reproducible() {
    let robot = preset("paper-arm").unwrap();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| Dataset::generate(&robot, 7200, 42, true).unwrap())
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a, b);
    assert_eq!(a.len(), 7200);
    for (q, x) in a.q.chunks_exact(3).zip(a.x.chunks_exact(3)) {
        assert!(!robot.in_collision(q));
        assert!(robot.clearance(q) >= 0.0);
        let p = robot.position(q);
        assert!((p[0] - x[0]).abs() + (p[1] - x[1]).abs() + (p[2] - x[2]).abs() == 0.0);
    }
    let c = Dataset::generate(&robot, 7200, 43, true).unwrap();
    assert_ne!(a.q, c.q);
    // Without rejection, about half the box collides.
    let raw = Dataset::generate(&robot, 20_000, 1, false).unwrap();
    let coll = raw.q.chunks_exact(3).filter(|q| robot.in_collision(q)).count() as f64 / 20_000.0;
    assert!((0.35..0.65).contains(&coll), "{coll}");
}

#[test]
fn npz_round_trip_is_bit_exact_and_split_works() {
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 3600, 5, true).unwrap();
    let p = tmp("panda.npz");
    ds.save(&p).unwrap();
    let back = Dataset::load(&p, None).unwrap();
    assert_eq!(ds, back);
    back.check_robot(&robot).unwrap();
    assert!(back.check_robot(&preset("paper-arm").unwrap()).is_err());
    let (tr, va, te) = ds.split(0.8, 0.1).unwrap();
    assert_eq!((tr.len(), va.len(), te.len()), (2880, 360, 360));
    assert_eq!(tr.q[..7], ds.q[..7]);
    assert!(ds.split(0.9, 0.2).is_err());
    assert!(ds.split(0.0, 0.2).is_err());
    let s = ds.x_stats();
    assert!(s.std.iter().all(|v| *v > 0.0));
}

#[test]
fn corrupt_and_foreign_files_are_typed_errors() {
    let robot = preset("paper-arm").unwrap();
    let ds = Dataset::generate(&robot, 100, 5, true).unwrap();
    let p = tmp("ok.npz");
    ds.save(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    // Truncated.
    let t = tmp("trunc.npz");
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(Dataset::load(&t, None).unwrap_err(), Error::File { .. }));
    // Not a zip at all.
    std::fs::write(&t, b"hello world").unwrap();
    let e = Dataset::load(&t, None).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("trunc.npz"), "{e}");
    // A foreign npz without q.
    write_npz(&t, &[("weights", NpyArray::F64 { shape: vec![2], data: vec![1.0, 2.0] })]).unwrap();
    let e = Dataset::load(&t, None).unwrap_err();
    assert!(e.to_string().contains("missing array \"q\""), "{e}");
    // Missing file.
    assert!(matches!(Dataset::load(&tmp("nope.npz"), None).unwrap_err(), Error::Io { .. }));
    assert!(Dataset::generate(&robot, 0, 0, true).is_err());
}

#[test]
fn oversized_dataset_is_a_resource_error_before_allocating() {
    let robot = preset("paper-arm").unwrap();
    for n in [1usize << 62, 1_000_000_000_000, crate::limits::MAX_DATASET + 1] {
        let e = Dataset::generate(&robot, n, 0, true).unwrap_err();
        assert!(matches!(e, Error::Resource { .. }), "{e}");
    }
}

#[test]
fn npz_header_whose_shape_overflows_is_a_file_error() {
    let p = tmp("overflow.npz");
    let arr = NpyArray::F64 { shape: vec![1, 3], data: vec![0.0; 3] };
    write_npz(&p, &[("q", arr.clone()), ("x", arr)]).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    // Rewrite both shapes "(1, 3)" as a product that overflows usize (same length).
    let from = b"(1, 3)";
    let to = b"(9999999999999999999, 9)";
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i..].starts_with(from) {
            out.extend_from_slice(to);
            i += from.len();
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    bytes = out;
    std::fs::write(&p, &bytes).unwrap();
    let e = Dataset::load(&p, None).unwrap_err();
    assert!(matches!(e, Error::File { .. }), "{e}");
}

/// The arrays of `ds` as `save` writes them, with `meta` of `format` and `rot` replaced by
/// `rot` (None: left out).
fn write_raw(p: &Path, ds: &Dataset, format: u32, robot: &str, rot: Option<NpyArray>) {
    let meta = Meta {
        format,
        robot: robot.to_string(),
        dof: ds.dof,
        seed: ds.seed,
        collision_free: ds.collision_free,
        robot_hash: if robot == ds.robot { ds.robot_hash.clone() } else { String::new() },
    };
    let meta = serde_json::to_vec(&meta).unwrap();
    let n = ds.len();
    let mut arrays = vec![
        ("q", NpyArray::F64 { shape: vec![n, ds.dof], data: ds.q.clone() }),
        ("x", NpyArray::F64 { shape: vec![n, 3], data: ds.x.clone() }),
        ("meta", NpyArray::U8 { shape: vec![meta.len()], data: meta }),
    ];
    if let Some(r) = rot {
        arrays.push(("rot", r));
    }
    write_npz(p, &arrays).unwrap();
}

fn rot3(ds: &Dataset, data: Vec<f64>) -> NpyArray {
    NpyArray::F64 { shape: vec![ds.len(), 3, 3], data }
}

#[test]
fn samples_carry_their_fk_pose_through_save_slice_and_load() {
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 500, 9, true).unwrap();
    assert_eq!(ds.rot.len(), 9 * ds.len());
    for i in 0..ds.len() {
        let q = &ds.q[7 * i..7 * i + 7];
        let f = robot.fk(q);
        let p = ds.pose(i).unwrap();
        assert_eq!(p.rot, f.rot, "sample {i}: the rotation is FK's, bit for bit");
        assert_eq!(p.pos.as_slice(), &ds.x[3 * i..3 * i + 3]);
        assert!((p.pos - f.pos).norm() < 1e-12);
    }
    assert!(ds.pose(ds.len()).is_none());
    // Round trip (with and without the robot), slices and arrays built from q and x.
    let p = tmp("poses.npz");
    ds.save(&p).unwrap();
    assert!(
        matches!(read_npz(&p).unwrap().get("rot"), Some(NpyArray::F64 { shape, .. }) if shape == &[500, 3, 3])
    );
    assert_eq!(Dataset::load(&p, None).unwrap(), ds);
    assert_eq!(Dataset::load(&p, Some(&robot)).unwrap(), ds);
    let s = ds.slice(100, 110);
    assert_eq!(s.rot, ds.rot[900..990]);
    assert_eq!(s.pose(0), ds.pose(100));
    let built = Dataset::from_arrays(&robot, ds.q.clone(), ds.x.clone()).unwrap();
    assert_eq!(built.rot, ds.rot);
    // Loaded with another robot: the robot check names the file.
    let e = Dataset::load(&p, Some(&preset("paper-arm").unwrap())).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("poses.npz"), "{e}");
}

#[test]
fn format_1_files_still_load_with_rotations_from_fk() {
    let robot = preset("paper-arm").unwrap();
    let ds = Dataset::generate(&robot, 200, 4, true).unwrap();
    let p = tmp("format1.npz");
    write_raw(&p, &ds, 1, &ds.robot, None);
    // The preset the file names is found by itself, or the robot is given.
    assert_eq!(Dataset::load(&p, None).unwrap(), ds);
    assert_eq!(Dataset::load(&p, Some(&robot)).unwrap(), ds);
    // A robot that is not a preset and is not given: no rotations, and saved back as format 1.
    write_raw(&p, &ds, 1, "my-arm", None);
    let d = Dataset::load(&p, None).unwrap();
    assert!(!d.has_poses() && d.pose(0).is_none() && d.q == ds.q && d.robot == "my-arm");
    let back = tmp("format1_back.npz");
    d.save(&back).unwrap();
    assert_eq!(Dataset::load(&back, None).unwrap(), d);
    // numpy's own file (no meta): rotations only with the robot, whose joint count must fit.
    write_npz(
        &p,
        &[
            ("q", NpyArray::F64 { shape: vec![200, 3], data: ds.q.clone() }),
            ("x", NpyArray::F64 { shape: vec![200, 3], data: ds.x.clone() }),
        ],
    )
    .unwrap();
    assert!(!Dataset::load(&p, None).unwrap().has_poses());
    assert_eq!(Dataset::load(&p, Some(&robot)).unwrap().rot, ds.rot);
    let e = Dataset::load(&p, Some(&preset("panda").unwrap())).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("format1.npz"), "{e}");
    // A format-2 file must have its rotations.
    write_raw(&p, &ds, 2, &ds.robot, None);
    let e = Dataset::load(&p, None).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("missing array \"rot\""), "{e}");
}

#[test]
fn corrupted_rotations_are_file_errors_naming_the_file() {
    let robot = preset("paper-arm").unwrap();
    let ds = Dataset::generate(&robot, 50, 6, true).unwrap();
    let p = tmp("badrot.npz");
    let expect_file_error = |robot: Option<&Robot>, what: &str| {
        let e = Dataset::load(&p, robot).unwrap_err();
        assert!(matches!(e, Error::File { .. }), "{e}");
        let m = e.to_string();
        assert!(m.contains("badrot.npz") && m.contains(what), "{m}");
    };
    // Off by more than 1e-9 from FK (still nearly a rotation): caught with the robot, given
    // or found from the file's preset.
    let mut off = ds.rot.clone();
    off[9 * 17 + 4] += 1e-7;
    write_raw(&p, &ds, 2, &ds.robot, Some(rot3(&ds, off.clone())));
    expect_file_error(None, "sample 17");
    expect_file_error(Some(&robot), "forward kinematics");
    // Within 1e-9 it loads, as stored.
    let mut near = ds.rot.clone();
    near[3] += 1e-12;
    write_raw(&p, &ds, 2, &ds.robot, Some(rot3(&ds, near.clone())));
    assert_eq!(Dataset::load(&p, None).unwrap().rot, near);
    // Without the robot (not a preset, not given) stored rotations are only checked to be
    // proper rotations, to the same 1e-9: the 1e-7 entry fails that too, and so does a mirror.
    write_raw(&p, &ds, 2, "my-arm", Some(rot3(&ds, off)));
    expect_file_error(None, "sample 17");
    let mut mirrored = ds.rot.clone();
    for v in &mut mirrored[9 * 3..9 * 3 + 3] {
        *v = -*v; // determinant -1, still orthonormal
    }
    write_raw(&p, &ds, 2, "my-arm", Some(rot3(&ds, mirrored)));
    expect_file_error(None, "sample 3");
    // Wrong shape, dtype, or non-finite values.
    let flat = NpyArray::F64 { shape: vec![ds.len(), 9], data: ds.rot.clone() };
    write_raw(&p, &ds, 2, &ds.robot, Some(flat));
    expect_file_error(None, "shape");
    let short = NpyArray::F64 { shape: vec![ds.len() - 1, 3, 3], data: ds.rot[9..].to_vec() };
    write_raw(&p, &ds, 2, &ds.robot, Some(short));
    expect_file_error(Some(&robot), "shape");
    write_raw(
        &p,
        &ds,
        2,
        &ds.robot,
        Some(NpyArray::U8 { shape: vec![ds.len() * 9], data: vec![0; ds.len() * 9] }),
    );
    expect_file_error(None, "float64");
    let mut nan = ds.rot.clone();
    nan[5] = f64::NAN;
    write_raw(&p, &ds, 2, &ds.robot, Some(rot3(&ds, nan)));
    expect_file_error(None, "non-finite");
    // A deserialised dataset with rotations of the wrong length is refused too.
    let bad = Dataset { rot: ds.rot[..9].to_vec(), ..ds.clone() };
    assert!(matches!(bad.validated().unwrap_err(), Error::Shape { .. }));
    assert!(Dataset { rot: Vec::new(), ..ds.clone() }.validated().is_ok());
}
