use super::*;
use crate::robot::preset;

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
    let back = Dataset::load(&p).unwrap();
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
    assert!(matches!(Dataset::load(&t).unwrap_err(), Error::File { .. }));
    // Not a zip at all.
    std::fs::write(&t, b"hello world").unwrap();
    let e = Dataset::load(&t).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("trunc.npz"), "{e}");
    // A foreign npz without q.
    write_npz(&t, &[("weights", NpyArray::F64 { shape: vec![2], data: vec![1.0, 2.0] })]).unwrap();
    let e = Dataset::load(&t).unwrap_err();
    assert!(e.to_string().contains("missing array \"q\""), "{e}");
    // Missing file.
    assert!(matches!(Dataset::load(&tmp("nope.npz")).unwrap_err(), Error::Io { .. }));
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
    let e = Dataset::load(&p).unwrap_err();
    assert!(matches!(e, Error::File { .. }), "{e}");
}
