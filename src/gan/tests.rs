use super::testing::{data, quick_cfg, tmp, trained};
use super::*;
use crate::dataset::Dataset;
use crate::nn::{Float, Mlp};
use crate::robot::preset;
use crate::Error;

#[test]
fn training_cuts_the_validation_error_by_a_large_factor() {
    let robot = preset("paper-arm").unwrap();
    let cfg = quick_cfg(30, Mode::GanPso);
    let untrained = IkModel::new(&robot, &cfg).unwrap();
    let (_, val) = split_for_training(data(), &cfg).unwrap();
    let e0 = raw_errors(&untrained, &val.x[..1500], 1).unwrap();
    let e0 = e0.iter().sum::<f64>() / e0.len() as f64;
    let m = trained();
    let e1 = raw_errors(m, &val.x[..1500], 1).unwrap();
    let e1 = e1.iter().sum::<f64>() / e1.len() as f64;
    eprintln!("untrained {:.2} mm → trained {:.2} mm", e0 * 1e3, e1 * 1e3);
    assert!(e1 < e0 / 3.0, "untrained {e0}, trained {e1}");
    assert_eq!(m.history.val_error.len(), 30);
    assert!(m.history.refined_error.iter().all(|e| e.is_finite()));
}

/// Each config fails validation naming its key.
fn expect_config_errors<const N: usize>(cases: [(TrainConfig, &str); N]) {
    for (bad, key) in cases {
        match bad.validate() {
            Err(Error::Config { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
}

/// `f` run on a pool of `threads` threads.
fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

#[test]
fn same_seed_same_weights_on_one_and_two_threads() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1500);
    let cfg = quick_cfg(3, Mode::GanPso);
    let run = |t: usize| on_threads(t, || train(&robot, &small, &cfg, &mut |_| true).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!(a.generator.params(), b.generator.params());
    assert_eq!(a.discriminator.params(), b.discriminator.params());
    // Called outside any pool (this test's thread), the large products split over the
    // global pool's threads by rows: still the same weights.
    let direct = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    assert_eq!(a.generator.params(), direct.generator.params());
    let c = train(&robot, &small, &TrainConfig { seed: 1, ..cfg }, &mut |_| true).unwrap();
    assert_ne!(a.generator.params(), c.generator.params());
}

#[test]
fn resumed_training_equals_uninterrupted() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = quick_cfg(4, Mode::GanPso);
    let full = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    let mut model = IkModel::new(&robot, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    train_from(&mut model, &mut state, &small, 2, &mut |_| true).unwrap();
    let p = tmp("ckpt.safetensors");
    save(&model, Some(&state), &p).unwrap();
    let (mut back, st) = load(&p).unwrap();
    let mut st = st.expect("checkpoint has state");
    assert_eq!(st.epoch, 2);
    train_from(&mut back, &mut st, &small, 4, &mut |_| true).unwrap();
    assert_eq!(back.generator.params(), full.generator.params());
    assert_eq!(back.history.val_error, full.history.val_error);
}

#[test]
fn finetune_phase_rests_the_discriminator_and_resumes_across_its_start() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = TrainConfig { finetune_epochs: 2, finetune_wta_weight: 0.5, ..quick_cfg(4, Mode::Gan) };
    assert!(!cfg.in_finetune(1) && cfg.in_finetune(2) && cfg.in_finetune(3));
    assert_eq!((cfg.for_epoch(2).adv_weight, cfg.for_epoch(2).wta_weight), (0.0, 0.5));
    assert_eq!(cfg.for_epoch(1), cfg);
    let full = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    let mut model = IkModel::new(&robot, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    train_from(&mut model, &mut state, &small, 2, &mut |_| true).unwrap();
    let d_before = model.discriminator.params().to_vec();
    let p = tmp("ckpt-finetune.safetensors");
    save(&model, Some(&state), &p).unwrap();
    let (mut back, st) = load(&p).unwrap();
    let mut st = st.unwrap();
    train_from(&mut back, &mut st, &small, 4, &mut |_| true).unwrap();
    assert_eq!(back.generator.params(), full.generator.params());
    assert_eq!(back.discriminator.params(), &d_before[..], "the discriminator does not train in the phase");
    assert_ne!(back.generator.params(), model.generator.params());
    let h = &full.history.d_loss;
    assert!(h[..2].iter().all(|v| v.is_finite()) && h[2..].iter().all(|v| v.is_nan()), "{h:?}");
    assert!((st.opt_g.lr - cfg.finetune_lr * cfg.lr_decay).abs() < 1e-15);
    expect_config_errors([
        (TrainConfig { finetune_epochs: 4, ..cfg.clone() }, "finetune_epochs"),
        (TrainConfig { finetune_lr: 0.0, ..cfg.clone() }, "finetune_lr"),
        (TrainConfig { finetune_wta_weight: f64::NAN, ..cfg.clone() }, "finetune_wta_weight"),
        (TrainConfig { fk_weight: 0.0, ..cfg.clone() }, "finetune_epochs"),
        (TrainConfig { rot_columns: 4, ..cfg.clone() }, "rot_columns"),
    ]);
}

#[test]
fn anneal_epochs_ramp_the_rates_down_over_the_last_epochs() {
    let base = TrainConfig {
        lr: 2e-3,
        lr_decay: 0.9,
        finetune_epochs: 3,
        finetune_lr: 1e-3,
        ..quick_cfg(6, Mode::Gan)
    };
    let rates = |c: &TrainConfig| {
        let mut st = TrainState::new(c);
        (0..6)
            .map(|e| {
                st.schedule(c, e);
                (st.opt_g.lr, st.opt_d.lr)
            })
            .collect::<Vec<(f64, f64)>>()
    };
    let plain = rates(&base);
    let want = [2e-3, 2e-3 * 0.9, 2e-3 * 0.81, 1e-3, 1e-3 * 0.9, 1e-3 * 0.81];
    assert!(plain.iter().zip(want).all(|(r, w)| (r.0 - w).abs() < 1e-15), "{plain:?}");
    // The last 4 epochs (one of the GAN phase, both networks; three of fine-tuning) at
    // 4/5, 3/5, 2/5, 1/5 of those rates.
    let cfg = TrainConfig { anneal_epochs: 4, ..base.clone() };
    let r = rates(&cfg);
    let ramp = [1.0, 1.0, 0.8, 0.6, 0.4, 0.2];
    for e in 0..6 {
        assert!((r[e].0 - plain[e].0 * ramp[e]).abs() < 1e-15, "epoch {e}: {r:?}");
    }
    assert!((r[2].1 - plain[2].1 * 0.8).abs() < 1e-15 && r[1].1 == plain[1].1, "{r:?}");
    assert_eq!(
        cfg.for_epoch(3),
        TrainConfig { anneal_epochs: 4, ..base.for_epoch(3) },
        "only the rates change"
    );
    expect_config_errors([(TrainConfig { anneal_epochs: 7, ..base }, "anneal_epochs")]);
}

/// Trains the two configs side by side: their generators bit for bit the same after `epoch`
/// epochs, different after one more (each run continued from its own state: the same as a
/// fresh run of that length).
fn same_until_then_not(
    robot: &crate::robot::Robot,
    data: &Dataset,
    cfgs: [&TrainConfig; 2],
    epoch: usize,
    why: &str,
) {
    let mut runs = cfgs.map(|c| (IkModel::new(robot, c).unwrap(), TrainState::new(c)));
    let mut until = |epochs: usize| {
        runs.each_mut().map(|(m, st)| {
            train_from(m, st, data, epochs, &mut |_| true).unwrap();
            m.generator.params()
        })
    };
    let [a, b] = until(epoch);
    assert_eq!(a, b, "before epoch {epoch}");
    let [a, b] = until(epoch + 1);
    assert_ne!(a, b, "{why}");
}

#[test]
fn wta_free_epochs_lift_the_pull_at_the_end_of_the_phase_only() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let pulled = TrainConfig { finetune_epochs: 3, finetune_wta_weight: 0.5, ..quick_cfg(5, Mode::Gan) };
    let cfg = TrainConfig { wta_free_epochs: 2, ..pulled.clone() };
    let weights: Vec<f64> = (0..5).map(|e| cfg.for_epoch(e).wta_weight).collect();
    assert_eq!(weights, [cfg.wta_weight, cfg.wta_weight, 0.5, 0.0, 0.0]);
    // Bit for bit the pulled run up to the first free epoch, different after it.
    same_until_then_not(&robot, &small, [&cfg, &pulled], 3, "the pull is off in epoch 3");
    expect_config_errors([(TrainConfig { wta_free_epochs: 4, ..cfg.clone() }, "wta_free_epochs")]);
}

#[test]
fn late_collision_epochs_raise_the_collision_weight_at_the_end_only() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    // A margin wider than the arm: every generated row is inside it, so the weight tells.
    let base = TrainConfig { collision_weight: 1.0, collision_margin: 1.0, ..quick_cfg(4, Mode::Gan) };
    let cfg = TrainConfig { late_collision_epochs: 1, late_collision_weight: 50.0, ..base.clone() };
    let weights: Vec<f64> = (0..4).map(|e| cfg.for_epoch(e).collision_weight).collect();
    assert_eq!(weights, [1.0, 1.0, 1.0, 50.0]);
    let off = TrainConfig { late_collision_weight: 50.0, ..base.clone() };
    assert_eq!(off.for_epoch(3).collision_weight, 1.0, "0 late epochs: off");
    same_until_then_not(&robot, &small, [&cfg, &base], 3, "epoch 3 trains at the late weight");
    expect_config_errors([
        (TrainConfig { late_collision_epochs: 5, ..cfg.clone() }, "late_collision_epochs"),
        (TrainConfig { late_collision_weight: -1.0, ..cfg.clone() }, "late_collision_weight"),
        (TrainConfig { late_collision_weight: f64::NAN, ..cfg }, "late_collision_weight"),
    ]);
}

#[test]
fn finetune_beta1_drives_the_phase_and_resumes_inside_it() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let base = TrainConfig { finetune_epochs: 3, finetune_wta_weight: 0.5, ..quick_cfg(4, Mode::Gan) };
    let cfg = TrainConfig { finetune_beta1: Some(0.9), ..base.clone() };
    assert_eq!((cfg.beta1_g(0), cfg.beta1_g(1), base.beta1_g(1)), (cfg.beta1, 0.9, base.beta1));
    let full = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    let plain = train(&robot, &small, &base, &mut |_| true).unwrap();
    assert_ne!(full.generator.params(), plain.generator.params(), "β1 reaches the optimiser");
    // Stopped after the phase's first epoch, resumed from the file: the same weights.
    let mut model = IkModel::new(&robot, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    train_from(&mut model, &mut state, &small, 2, &mut |_| true).unwrap();
    assert_eq!(state.opt_g.beta1, 0.9);
    let p = tmp("ckpt-finetune-beta1.safetensors");
    save(&model, Some(&state), &p).unwrap();
    let (mut back, st) = load(&p).unwrap();
    let mut st = st.unwrap();
    assert_eq!((st.opt_g.beta1, st.opt_d.beta1), (0.9, cfg.beta1));
    train_from(&mut back, &mut st, &small, 4, &mut |_| true).unwrap();
    assert_eq!(back.generator.params(), full.generator.params());
    match (TrainConfig { finetune_beta1: Some(1.0), ..cfg }).validate() {
        Err(Error::Config { key, .. }) => assert_eq!(key, "finetune_beta1"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_same_model_is_the_same_bytes() {
    // The metadata is built in a HashMap, whose order differs between instances.
    let m = trained();
    let first = to_bytes(m).unwrap();
    for _ in 0..8 {
        assert_eq!(to_bytes(m).unwrap(), first);
    }
    let n = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&first[8..8 + n]).unwrap();
    let meta = header["__metadata__"].as_object().unwrap();
    let mut keys: Vec<&String> = meta.keys().collect();
    keys.sort();
    let text = std::str::from_utf8(&first[8..8 + n]).unwrap();
    let at: Vec<usize> = keys.iter().map(|k| text.find(&format!("\"{k}\":")).unwrap()).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "metadata keys not in sorted order: {keys:?}");
    let back = from_bytes(&first).unwrap();
    assert_eq!(back.generator.params(), m.generator.params());
}

#[test]
fn model_files_round_trip_bit_exactly_and_reject_garbage() {
    let m = trained();
    let p = tmp("model.safetensors");
    save(m, None, &p).unwrap();
    let (back, state) = load(&p).unwrap();
    assert!(state.is_none());
    let x = &data().x[..3000];
    assert_eq!(m.predict(x, 4, 7).unwrap(), back.predict(x, 4, 7).unwrap());
    let on = |t: usize| on_threads(t, || m.predict(x, 3, 1).unwrap());
    assert_eq!(on(1), on(2));
    assert_eq!(back.history, m.history);
    // A plain-GAN history holds NaN (no refinement); it must survive the JSON metadata.
    let gan =
        train(&preset("paper-arm").unwrap(), &data().slice(0, 500), &quick_cfg(1, Mode::Gan), &mut |_| true)
            .unwrap();
    assert!(gan.history.refined_error[0].is_nan());
    save(&gan, None, &p).unwrap();
    let (g2, _) = load(&p).unwrap();
    assert!(g2.history.refined_error[0].is_nan() && g2.history.val_error == gan.history.val_error);
    assert_eq!(back.robot.name(), "paper-arm");
    let bytes = std::fs::read(&p).unwrap();
    let bad = tmp("bad.safetensors");
    for (what, b) in [
        ("truncated", bytes[..bytes.len() - 100].to_vec()),
        ("garbage", b"\x08\x00\x00\x00\x00\x00\x00\x00{}".to_vec()),
        ("empty", vec![]),
    ] {
        std::fs::write(&bad, &b).unwrap();
        let e = load(&bad).unwrap_err();
        assert!(matches!(e, crate::Error::File { .. }), "{what}: {e}");
    }
    // A valid safetensors file that is not ours.
    let v = safetensors::tensor::TensorView::new(safetensors::tensor::Dtype::F32, vec![1], &[0, 0, 0, 0])
        .unwrap();
    std::fs::write(&bad, safetensors::serialize([("w", v)], None).unwrap()).unwrap();
    assert!(load(&bad).unwrap_err().to_string().contains("metadata"));
    assert!(matches!(load(&tmp("missing.safetensors")).unwrap_err(), crate::Error::Io { .. }));
}

#[test]
fn bad_configs_and_foreign_data_are_typed_errors() {
    let robot = preset("paper-arm").unwrap();
    let checks: [(TrainConfig, &str); 7] = [
        (TrainConfig { epochs: 0, ..Default::default() }, "epochs"),
        (TrainConfig { batch_size: 0, ..Default::default() }, "batch_size"),
        (TrainConfig { hidden: vec![64, 0], ..Default::default() }, "hidden"),
        (TrainConfig { lr: f64::NAN, ..Default::default() }, "lr"),
        (TrainConfig { leaky_slope: 1e100, ..Default::default() }, "leaky_slope"),
        (TrainConfig { noise_dim: 0, ..Default::default() }, "noise_dim"),
        (TrainConfig { refine_fraction: 2.0, ..Default::default() }, "refine_fraction"),
    ];
    for (cfg, key) in checks {
        let e = train(&robot, data(), &cfg, &mut |_| true).unwrap_err();
        assert!(matches!(&e, crate::Error::Config { key: k, .. } if k == key), "{key}: {e}");
    }
    let panda = preset("panda").unwrap();
    let e = train(&panda, data(), &quick_cfg(1, Mode::Gan), &mut |_| true).unwrap_err();
    assert!(e.to_string().contains("paper-arm"), "{e}");
    assert!("gann".parse::<Mode>().is_err());
}

#[test]
fn trains_on_a_redundant_arm() {
    let panda = preset("panda").unwrap();
    let ds = Dataset::generate(&panda, 3000, 2, true).unwrap();
    let cfg = TrainConfig { epochs: 15, mode: Mode::Gan, fk_weight: 10.0, ..Default::default() };
    let untrained = IkModel::new(&panda, &cfg).unwrap();
    let m = train(&panda, &ds, &cfg, &mut |_| true).unwrap();
    let x = &ds.x[..600];
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let (e0, e1) = (mean(raw_errors(&untrained, x, 3).unwrap()), mean(raw_errors(&m, x, 3).unwrap()));
    eprintln!("panda raw error: untrained {:.1} mm, trained {:.1} mm", e0 * 1e3, e1 * 1e3);
    assert!(e1 < e0 / 2.0);
}

#[test]
fn oversized_requests_are_resource_errors_before_allocating() {
    let robot = preset("paper-arm").unwrap();
    let m = IkModel::new(&robot, &TrainConfig { hidden: vec![8], ..TrainConfig::default() }).unwrap();
    for n in [1usize << 62, 1_000_000_000] {
        let e = m.predict(&[0.1, 0.2, 0.3], n, 0).unwrap_err();
        assert!(matches!(e, Error::Resource { .. }), "{e}");
    }
    let bad = [
        TrainConfig { hidden: vec![1_000_000_000], ..TrainConfig::default() },
        TrainConfig { noise_dim: 1_000_000_000_000, ..TrainConfig::default() },
        TrainConfig { batch_size: usize::MAX, ..TrainConfig::default() },
        TrainConfig { hidden: vec![8; 1000], ..TrainConfig::default() },
    ];
    for c in bad {
        let e = c.validate().unwrap_err();
        assert!(matches!(e, Error::Resource { .. }), "{:?}: {e}", &c.hidden[..1]);
    }
    let mut c = TrainConfig::default();
    c.refine.pso.particles = 1_000_000_000;
    assert!(matches!(c.validate().unwrap_err(), Error::Config { .. }));
}

#[test]
fn model_file_claiming_huge_networks_is_a_file_error() {
    let m = trained();
    let p = tmp("huge_meta.safetensors");
    save(m, None, &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let text = String::from_utf8_lossy(&bytes).to_string();
    let from = "\\\"noise_dim\\\":3";
    assert!(text.contains(from), "metadata layout changed");
    // Same length: keeps the header's offsets valid.
    let patched = bytes_replace(&bytes, from.as_bytes(), b"\\\"noise_dim\\\":9");
    std::fs::write(&p, &patched).unwrap();
    let _ = load(&p); // a small change must load or fail cleanly
    let patched = bytes_replace(&bytes, b"\\\"hidden\\\":[64,64,64]", b"\\\"hidden\\\":[99999999]");
    std::fs::write(&p, &patched).unwrap();
    let e = load(&p).unwrap_err();
    assert!(matches!(e, Error::File { .. }) && e.to_string().contains("limit"), "{e}");
}

fn bytes_replace(b: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    let i = b.windows(from.len()).position(|w| w == from).expect("pattern present");
    let mut out = b[..i].to_vec();
    out.extend_from_slice(to);
    out.extend_from_slice(&b[i + from.len()..]);
    out
}

#[test]
fn crc32_matches_the_standard_check_value_and_flipped_weights_fail_to_load() {
    assert_eq!(super::checkpoint::crc32_for_tests(b"123456789"), 0xCBF4_3926);
    let p = tmp("flip.safetensors");
    save(trained(), None, &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize + 8;
    // Flip one byte in each of several places of the tensor data.
    for off in [0usize, 17, 1000, 4001] {
        let mut b = bytes.clone();
        b[header + off] ^= 0x10;
        std::fs::write(&p, &b).unwrap();
        let e = load(&p).unwrap_err();
        assert!(matches!(e, Error::File { .. }) && e.to_string().contains("checksum"), "{e}");
    }
    // A file of the format before checksums (no `crc32` key) still loads.
    use safetensors::SafeTensors;
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, h) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut meta = h.metadata().clone().unwrap();
    assert!(meta.remove("crc32").is_some());
    let old = safetensors::serialize(st.tensors(), Some(meta)).unwrap();
    std::fs::write(&p, &old).unwrap();
    let (m, _) = load(&p).unwrap();
    assert_eq!(m.generator.tensors(), trained().generator.tensors());
}

#[test]
fn dataset_fingerprint_covers_q_and_x_not_the_rotations() {
    let data = data().slice(0, 300);
    let crc = super::checkpoint::dataset_crc;
    // The same samples with or without their rotations (a format-1 file read without its
    // robot) have one fingerprint; another q or x has another.
    assert_eq!(crc(&data), crc(&Dataset { rot: Vec::new(), ..data.clone() }));
    let mut x = data.clone();
    x.x[5] += 1e-12;
    let mut q = data.clone();
    q.q[0] += 1e-12;
    assert!(crc(&x) != crc(&data) && crc(&q) != crc(&data) && crc(&x) != crc(&q));
}

#[test]
fn pose_fk_term_gradient_matches_finite_differences() {
    let robot = preset("panda").unwrap();
    let q = [0.3, -0.4, 0.2, -1.9, 0.1, 1.6, 0.5];
    let target = robot.fk(&[0.5, -0.2, 0.1, -1.5, 0.3, 1.2, 0.2]);
    let c = super::model::pose_cond(&target);
    let (scale, wr) = (1.0 / robot.reach(), 0.7);
    let mut g = [0.0; 7];
    let f0 = super::losses::fk_pose_row(&robot, &q, &c, scale, wr, 1.0, &mut g);
    assert!(f0 > 1e-3, "the test pose must be away from the target");
    for j in 0..7 {
        let h = 1e-6;
        let (mut qp, mut qm) = (q, q);
        qp[j] += h;
        qm[j] -= h;
        let mut sink = [0.0; 7];
        let fp = super::losses::fk_pose_row(&robot, &qp, &c, scale, wr, 1.0, &mut sink);
        let fm = super::losses::fk_pose_row(&robot, &qm, &c, scale, wr, 1.0, &mut sink);
        let fd = (fp - fm) / (2.0 * h);
        assert!(
            (fd - g[j]).abs() < 0.05 * fd.abs().max(1e-3),
            "joint {j}: analytic {} vs numeric {fd}",
            g[j]
        );
    }
}

#[test]
fn collision_term_gradient_matches_finite_differences() {
    let robot = preset("panda").unwrap();
    let scale = 1.0 / robot.reach();
    // Configurations within the margin of a contact (drawn until three are found).
    let mut r = crate::rng::stream(8, 0, 0);
    let mut checked = 0;
    while checked < 3 {
        let q: Vec<f64> = robot.limits().iter().map(|l| crate::rng::uniform(&mut r, l[0], l[1])).collect();
        let cl = robot.clearance(&q);
        if !(-0.03..0.0).contains(&cl) {
            continue;
        }
        checked += 1;
        let margin = 0.02;
        let mut g = [0.0; 7];
        let f0 = super::losses::collision_row(&robot, &q, margin, scale, 1.0, &mut g);
        assert!((f0 - ((margin - cl) * scale).powi(2)).abs() < 1e-15);
        for j in 0..7 {
            let h = 1e-4;
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            let mut sink = [0.0; 7];
            let fp = super::losses::collision_row(&robot, &qp, margin, scale, 1.0, &mut sink);
            let fm = super::losses::collision_row(&robot, &qm, margin, scale, 1.0, &mut sink);
            let fd = (fp - fm) / (2.0 * h);
            assert!((fd - g[j]).abs() < 0.05 * fd.abs().max(1e-6), "joint {j}: {} vs numeric {fd}", g[j]);
        }
    }
    // Outside the margin: no loss, no gradient.
    let free = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8];
    let mut g = [0.0; 7];
    assert!(robot.clearance(&free) > 0.05);
    assert_eq!(super::losses::collision_row(&robot, &free, 0.02, scale, 1.0, &mut g), 0.0);
    assert!(g.iter().all(|v| *v == 0.0));
}

#[test]
fn diverging_training_is_a_convergence_error_naming_epoch_and_term() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 400);
    // Whichever term goes non-finite first is named, with the epoch.
    let terms = [
        "adversarial",
        "fk_consistency",
        "pull_to_refined",
        "winner_takes_all",
        "collision",
        "unit_norm",
        "discriminator",
    ];
    for cfg in [
        TrainConfig { wta_weight: 1e308, ..quick_cfg(3, Mode::Gan) },
        TrainConfig { lr: 1e308, ..quick_cfg(3, Mode::Gan) },
    ] {
        match train(&robot, &small, &cfg, &mut |_| true) {
            Err(Error::Convergence { what }) => {
                assert!(what.contains("at epoch ") && terms.iter().any(|t| what.contains(t)), "{what}");
            }
            other => panic!("expected Convergence, got {:?}", other.map(|m| m.history.val_error)),
        }
    }
}

#[test]
fn resuming_with_another_dataset_is_refused() {
    let robot = preset("paper-arm").unwrap();
    let cfg = TrainConfig { epochs: 2, hidden: vec![8], mode: Mode::Gan, ..TrainConfig::default() };
    let path = tmp("other-data.ckpt");
    let _ = std::fs::remove_file(&path);
    let a = data().slice(0, 300);
    train_checkpointed(&robot, &a, &TrainConfig { epochs: 1, ..cfg.clone() }, &path, 1, &mut |_| true)
        .unwrap();
    let b = data().slice(300, 600);
    match train_checkpointed(&robot, &b, &cfg, &path, 1, &mut |_| true) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("different dataset"), "{reason}"),
        other => panic!("expected a file error, got {:?}", other.map(|(_, s)| s.epoch)),
    }
    // The same data resumes.
    let (_, s) = train_checkpointed(&robot, &a, &cfg, &path, 1, &mut |_| true).unwrap();
    assert_eq!(s.epoch, 2);
}

/// GAN-PSO on pose targets: W refines each generated row on the full pose (polish first, the
/// swarm on the pose cost otherwise), the discriminator sees W(G(z)) and the generator is
/// pulled towards it. The refined rows land on the pose (the recorded mean position error
/// is that of W's output), and the run is the same on one and two threads.
#[test]
fn pose_targets_train_in_gan_pso_mode_with_the_pose_refinement() {
    use crate::kinematics::pose_error;
    let panda = preset("panda").unwrap();
    let ds = Dataset::generate(&panda, 1200, 4, true).unwrap();
    let cfg = TrainConfig {
        epochs: 2,
        mode: Mode::GanPso,
        target: Target::Pose,
        rot_weight: 0.05,
        fk_weight: 10.0,
        codes: 4,
        refine_fraction: 0.25,
        val_samples: 50,
        ..Default::default()
    };
    cfg.validate().unwrap();
    let run = |t: usize| on_threads(t, || train(&panda, &ds, &cfg, &mut |_| true).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!(a.generator.params(), b.generator.params());
    assert_eq!(a.history.refined_error, b.history.refined_error);
    // Most rows polish onto the pose from a poorly trained generator's samples: the mean of
    // the refined position errors is far below the raw validation error.
    for (r, v) in a.history.refined_error.iter().zip(&a.history.val_error) {
        assert!(r.is_finite() && *r < 0.1 * v, "refined {r} m vs raw {v} m");
    }
    // W itself: a pose from the dataset, a start 0.1 rad off its configuration.
    let rf = crate::refine::Refiner::new(&panda, &cfg.refine, 3).unwrap();
    let q = &ds.q[..7];
    let target = panda.fk(q);
    let start: Vec<f64> = q.iter().map(|v| v + 0.1).collect();
    let out = rf.refine_pose_many(&[target], &start).unwrap();
    let (ep, er) = pose_error(&target, &panda.fk(&out[0].q));
    assert!(ep <= 1e-9 && er <= 1e-9 && (out[0].error - ep).abs() < 1e-15, "{ep} m, {er} rad");
    assert!(panda.check_limits(&out[0].q).is_ok());
    assert!(rf.refine_pose_many(&[target, target], &start).is_err(), "1 row for 2 targets");
}

#[test]
fn newton_term_pulls_each_row_to_a_gauss_newton_step_of_its_pose() {
    let robot = preset("panda").unwrap();
    let goal = [0.5, -0.2, 0.1, -1.5, 0.3, 1.2, 0.2];
    let target = robot.fk(&goal);
    let c = super::model::pose_cond(&target);
    let (scale, wr) = (1.0 / robot.reach(), 0.05f64);
    let err = |q: &[f64]| crate::kinematics::pose_error(&target, &robot.fk(q));
    // Near the target the step −g/2 (weight 1) is a (damped) Gauss–Newton step: the pose error drops
    // by an order of magnitude in one step, and the pull is a descent direction of the FK term.
    let q: Vec<f64> = goal.iter().enumerate().map(|(j, v)| v + 0.02 * (1.0 + j as f64 / 7.0)).collect();
    let mut g = [0.0; 7];
    let v = super::losses::newton_row(&robot, &q, &c, scale, wr.sqrt(), 1.0, &mut g);
    let step: f64 = g.iter().map(|x| x * x / 4.0).sum();
    assert!((v - step).abs() < 1e-12 * v.max(1.0), "value {v} is |dq|^2 {step}");
    let moved: Vec<f64> = q.iter().zip(&g).map(|(a, b)| a - b / 2.0).collect();
    let (e0, r0) = err(&q);
    let (e1, r1) = err(&moved);
    assert!(e1 < 0.1 * e0 && r1 < 0.1 * r0, "pose error {e0} m / {r0} rad -> {e1} / {r1}");
    let mut gfk = [0.0; 7];
    super::losses::fk_pose_row(&robot, &q, &c, scale, wr, 1.0, &mut gfk);
    assert!(g.iter().zip(&gfk).map(|(a, b)| a * b).sum::<f64>() > 0.0);
    // Far away the step is capped (largest joint change 0.5 rad); positions use 3 rows.
    let far = [-1.0, 0.8, -1.2, -0.5, 1.5, 3.0, -2.0];
    let mut g = [0.0; 7];
    super::losses::newton_row(&robot, &far, &c, scale, wr.sqrt(), 1.0, &mut g);
    let big = g.iter().fold(0.0f64, |m, x| m.max(x.abs() / 2.0));
    assert!(big > 0.1 && big <= 0.5 + 1e-12, "largest step {big}");
    let x = [target.pos[0], target.pos[1], target.pos[2]];
    let mut g = [0.0; 7];
    super::losses::newton_row(&robot, &q, &x, scale, 0.0, 1.0, &mut g);
    let moved: Vec<f64> = q.iter().zip(&g).map(|(a, b)| a - b / 2.0).collect();
    assert!(err(&moved).0 < 0.05 * e0, "position step: {} m from {e0}", err(&moved).0);
}

/// Two generator input rows that differ only in the (cos, sin) input pair at `k`, the first
/// row's being that of `angle`.
fn assert_rows_differ_in_the_angle_input(
    ra: &[crate::nn::Float],
    rb: &[crate::nn::Float],
    k: usize,
    angle: f64,
) {
    use crate::nn::Float;
    assert_eq!((ra[k], ra[k + 1]), (angle.cos() as Float, angle.sin() as Float));
    for i in (0..ra.len()).filter(|&i| i != k && i != k + 1) {
        assert!((ra[i] - rb[i]).abs() < 1e-5, "input {i}: {} vs {}", ra[i], rb[i]);
    }
}

/// Two trainings with the same G losses (to 1e-4 relative), epoch by epoch.
fn assert_same_g_losses(a: &IkModel, b: &IkModel) {
    assert_eq!(a.history.g_loss.len(), b.history.g_loss.len());
    for (la, lb) in a.history.g_loss.iter().zip(&b.history.g_loss) {
        assert!((la - lb).abs() < 1e-4 * lb.abs(), "G loss {la} vs {lb}");
    }
}

/// A pose model of `robot` with `canonical_yaw`, trained (or not) on `ds` for `epochs`.
fn yaw_cfg(epochs: usize, canonical: bool, azimuth_input: bool) -> TrainConfig {
    TrainConfig {
        epochs,
        mode: Mode::Gan,
        target: Target::Pose,
        rot_weight: 0.05,
        fk_weight: 10.0,
        adv_weight: 0.0,
        codes: 4,
        hidden: vec![32, 32],
        val_samples: 50,
        canonical_yaw: canonical,
        azimuth_input,
        ..Default::default()
    }
}

#[test]
fn canonical_yaw_generator_is_equivariant_about_joint_1() {
    use crate::kinematics::wrap_angle;
    // Turning a target by α about the base z axis turns every sample's joint 1 by α and
    // leaves the other joints as they were: the generator sees the same input either way.
    for name in ["ur5", "panda"] {
        let robot = preset(name).unwrap();
        let m = IkModel::new(&robot, &yaw_cfg(1, true, false)).unwrap();
        let ds = Dataset::generate(&robot, 40, 5, true).unwrap();
        let d = robot.dof();
        let targets: Vec<_> = ds.q.chunks_exact(d).map(|q| robot.fk(q)).collect();
        let alpha = 0.9;
        let rz = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), alpha);
        let turned: Vec<_> = targets
            .iter()
            .map(|f| crate::kinematics::Frame { rot: rz.matrix() * f.rot, pos: rz * f.pos })
            .collect();
        let (a, b) = (m.predict_poses(&targets, 4, 7).unwrap(), m.predict_poses(&turned, 4, 7).unwrap());
        let lim = robot.limits();
        let strictly_inside = |q: &[f64]| q.iter().zip(lim).take(3).all(|(&a, l)| a > l[0] && a < l[1]);
        let mut compared = 0;
        for (qa, qb) in a.chunks_exact(d).zip(b.chunks_exact(d)) {
            // Joints 4.. as they were (the shoulder's Euler flip, which decoding takes on the
            // Panda, touches joints 1-3 only).
            for j in 3..d {
                assert!((qa[j] - qb[j]).abs() < 1e-4, "{name} joint {}: {} vs {}", j + 1, qa[j], qb[j]);
            }
            // Joint 1 turns with the target and joints 2-3 stay, unless a clamp into the
            // limits cut one of them; up to the flip when one side took it.
            if strictly_inside(qa) && strictly_inside(qb) {
                let want = [wrap_angle(qa[0] + alpha), qa[1], qa[2]];
                let mut flipped = want;
                super::canon::flip(&mut flipped);
                let near = |w: &[f64; 3]| w.iter().zip(qb).all(|(x, y)| wrap_angle(x - y).abs() < 1e-4);
                assert!(near(&want) || near(&flipped), "{name} joints 1-3: {:?} vs {want:?}", &qb[..3]);
                compared += 1;
            }
        }
        assert!(compared > 100, "{name}: only {compared} rows compared");
        // Without canonical_yaw the same test fails: the network sees another input.
        let plain = IkModel::new(&robot, &yaw_cfg(1, false, true)).unwrap();
        let (a, b) =
            (plain.predict_poses(&targets, 1, 7).unwrap(), plain.predict_poses(&turned, 1, 7).unwrap());
        assert!(a.iter().zip(&b).skip(1).any(|(x, y)| (x - y).abs() > 1e-3));
        // With the azimuth input the generator's rows differ in (cos φ, sin φ) only.
        let m = IkModel::new(&robot, &yaw_cfg(1, true, true)).unwrap();
        let (cd, din) = (m.config.cond_dim(), m.generator.input_dim());
        for (f, g) in targets.iter().zip(&turned) {
            let (mut ra, mut rb) = (vec![0.0; din], vec![0.0; din]);
            let pa =
                m.fill_input(&super::model::pose_cond(f)[..cd], 1, &mut crate::rng::stream(1, 2, 3), &mut ra);
            let pb =
                m.fill_input(&super::model::pose_cond(g)[..cd], 1, &mut crate::rng::stream(1, 2, 3), &mut rb);
            let (pa, pb) = (pa.yaw, pb.yaw);
            assert!((wrap_angle(pb - pa) - alpha).abs() < 1e-9);
            assert_rows_differ_in_the_angle_input(&ra, &rb, cd, pa);
        }
    }
}

#[test]
fn canonical_yaw_training_equals_training_on_targets_turned_into_the_canonical_frame() {
    use crate::kinematics::wrap_angle;
    // The UR5 (joint 1 covers ±2π: no clamp) trained with canonical_yaw on D, and without it
    // on D turned into each sample's azimuth frame (q1 − φ, target Rz(−φ)·T), from the same
    // initial weights (no azimuth input: the same shapes): the same losses, so the same
    // training, up to rounding — the turn of the output and of its gradient are wired right.
    let robot = preset("ur5").unwrap();
    let ds = Dataset::generate(&robot, 640, 6, true).unwrap();
    let d = robot.dof();
    let mut q2 = ds.q.clone();
    for q in q2.chunks_exact_mut(d) {
        let p = robot.position(q);
        q[0] = wrap_angle(q[0] - p[1].atan2(p[0]));
    }
    let x2: Vec<f64> =
        q2.chunks_exact(d).flat_map(|q| robot.position(q).iter().copied().collect::<Vec<_>>()).collect();
    let ds2 = Dataset::from_arrays(&robot, q2, x2).unwrap();
    let a = train(&robot, &ds, &yaw_cfg(2, true, false), &mut |_| true).unwrap();
    let b = train(&robot, &ds2, &yaw_cfg(2, false, false), &mut |_| true).unwrap();
    assert_same_g_losses(&a, &b);
    let targets: Vec<_> = ds.q.chunks_exact(d).take(60).map(|q| robot.fk(q)).collect();
    let canon: Vec<_> = ds2.q.chunks_exact(d).take(60).map(|q| robot.fk(q)).collect();
    let (pa, pb) = (a.predict_poses(&targets, 2, 3).unwrap(), b.predict_poses(&canon, 2, 3).unwrap());
    for (i, (qa, qb)) in pa.chunks_exact(d).zip(pb.chunks_exact(d)).enumerate() {
        let p = targets[i / 2].pos;
        let phi = p[1].atan2(p[0]);
        assert!(
            wrap_angle(qa[0] - qb[0] - phi).abs() < 1e-3,
            "row {i} joint 1: {} vs {} + {phi}",
            qa[0],
            qb[0]
        );
        for j in 1..d {
            assert!((qa[j] - qb[j]).abs() < 1e-3, "row {i} joint {}: {} vs {}", j + 1, qa[j], qb[j]);
        }
    }
}

#[test]
fn canonical_yaw_needs_joint_1_about_the_base_z_axis() {
    use crate::kinematics::Frame;
    let ur5 = preset("ur5").unwrap();
    let c = ur5.chain();
    let on_base = |rot: nalgebra::Matrix3<f64>, pos: nalgebra::Vector3<f64>| {
        let (dh, lim) = (c.dh().to_vec(), Some(c.limits().to_vec()));
        let chain = crate::kinematics::Chain::new(
            "ur5",
            c.convention().unwrap(),
            dh,
            lim,
            Some(Frame { rot, pos }),
            Some(*c.tool()),
        );
        crate::robot::Robot::from_chain(chain.unwrap())
    };
    let cfg = yaw_cfg(1, true, true);
    // The same arm on a base tilted about x: joint 1 no longer turns about the base z axis.
    let tilt = *nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 0.4).matrix();
    match IkModel::new(&on_base(tilt, nalgebra::Vector3::zeros()), &cfg) {
        Err(Error::Config { key, reason }) => {
            assert!(key == "canonical_yaw" && reason.contains("joint 1"), "{reason}")
        }
        other => panic!("expected a config error, got {other:?}"),
    }
    // Shifted along z the axis is still the base z axis: accepted; shifted along x it is not.
    let id = nalgebra::Matrix3::identity();
    assert!(IkModel::new(&on_base(id, nalgebra::Vector3::new(0.0, 0.0, 0.3)), &cfg).is_ok());
    assert!(IkModel::new(&on_base(id, nalgebra::Vector3::new(0.2, 0.0, 0.0)), &cfg).is_err());
    assert!(IkModel::new(&ur5, &cfg).is_ok());
}

/// `yaw_cfg` with `canonical_roll` (and `roll_input`).
fn roll_cfg(epochs: usize, yaw: bool, roll_input: bool) -> TrainConfig {
    TrainConfig { canonical_roll: true, roll_input, ..yaw_cfg(epochs, yaw, false) }
}

/// The UR5 with a tool offset off its last joint's axis (the hand's origin 5 cm beside it).
fn ur5_offset_tool() -> crate::robot::Robot {
    use crate::kinematics::Frame;
    let c = preset("ur5").unwrap().chain().clone();
    let tool = Frame { rot: nalgebra::Matrix3::identity(), pos: nalgebra::Vector3::new(0.05, 0.02, 0.1) };
    let chain = crate::kinematics::Chain::new(
        "ur5-offset",
        c.convention().unwrap(),
        c.dh().to_vec(),
        Some(c.limits().to_vec()),
        Some(*c.base()),
        Some(c.tool().mul(&tool)),
    );
    crate::robot::Robot::from_chain(chain.unwrap())
}

#[test]
fn wrist_input_is_the_shoulder_to_wrist_vector_its_length_and_its_direction_in_the_hand() {
    // The Panda (modified DH): the shoulder is where joints 1 and 2 meet, (0, 0, 0.333), and the
    // wrist the origin of frame 7 (on joint 7's axis, at the foot of the common normal from
    // joint 6's). The inputs are their difference over the reach, its length, and its direction
    // in the hand's frame. With both turns on, the difference is turned about z with the target
    // (height and length kept) and the hand's direction about the last joint's axis (the
    // hand's z axis: its z component kept).
    use crate::kinematics::Frame;
    use nalgebra::Vector3;
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 30, 3, false).unwrap();
    for turned in [false, true] {
        let cfg = TrainConfig { wrist_input: true, canonical_roll: turned, ..roll_cfg(1, turned, false) };
        let m = IkModel::new(&robot, &cfg).unwrap();
        let c0 = cfg.gen_cond_dim() - super::config::WRIST_FEATURES;
        assert_eq!(c0, 9, "no (cos, sin) inputs in this config");
        let mut row = vec![0.0; m.generator.input_dim()];
        for q in ds.q.chunks_exact(7) {
            let mut frames = vec![Frame::identity(); 8];
            robot.chain().frames(q, &mut frames);
            let hand = robot.fk(q);
            let d = frames[7].pos - Vector3::new(0.0, 0.0, 0.333);
            let h = hand.rot.transpose() * d.normalize();
            let mut r = crate::rng::stream(1, 2, 3);
            m.fill_input(&super::model::pose_cond(&hand)[..9], 0, &mut r, &mut row);
            let got: Vec<f64> = row[c0..c0 + 7].iter().map(|&v| f64::from(v)).collect();
            let v = Vector3::new(got[0], got[1], got[2]) / m.x_scale();
            let (len, hg) = (got[3] / m.x_scale(), Vector3::new(got[4], got[5], got[6]));
            assert!((len - d.norm()).abs() < 1e-5, "length {len} vs {}", d.norm());
            assert!((v.norm() - d.norm()).abs() < 1e-5);
            assert!((hg.norm() - 1.0).abs() < 1e-5);
            if turned {
                assert!((v.z - d.z).abs() < 1e-5, "the yaw turn keeps the height: {} vs {}", v.z, d.z);
                assert!((hg.z - h.z).abs() < 1e-5, "the roll keeps the axis component: {} vs {}", hg.z, h.z);
            } else {
                assert!((v - d).norm() < 1e-5, "{v} vs {d}");
                assert!((hg - h).norm() < 1e-5, "{hg} vs {h}");
            }
        }
    }
    let bad = TrainConfig { wrist_input: true, target: Target::Position, ..TrainConfig::default() };
    assert!(matches!(bad.validate(), Err(Error::Config { key, .. }) if key == "wrist_input"));
    expect_sliding_shoulder_refused(
        TrainConfig { wrist_input: true, ..yaw_cfg(1, false, false) },
        "wrist_input",
    );
}

/// A chain whose second joint slides has no fixed shoulder point: `cfg` on it is a config
/// error naming `key` and the revolute joints it needs.
fn expect_sliding_shoulder_refused(cfg: TrainConfig, key: &str) {
    let slide = crate::robot::Robot::from_chain(crate::kinematics::tests::prismatic_chain());
    match IkModel::new(&slide, &cfg) {
        Err(Error::Config { key: k, reason }) => assert!(k == key && reason.contains("revolute"), "{reason}"),
        other => panic!("expected a config error, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn canonical_roll_generator_is_equivariant_about_the_last_joint() {
    use crate::kinematics::wrap_angle;
    // Turning the hand about the last joint's axis by α (the target FK(q + α·eₙ) for the
    // target FK(q)) turns every sample's last joint by α and leaves the others alone — with
    // and without the yaw turn, on an axis through the hand's origin (UR5, Panda) and off it.
    for (name, robot) in
        [("ur5", preset("ur5").unwrap()), ("panda", preset("panda").unwrap()), ("offset", ur5_offset_tool())]
    {
        for yaw in [false, true] {
            let m = IkModel::new(&robot, &roll_cfg(1, yaw, false)).unwrap();
            let d = robot.dof();
            let ds = Dataset::generate(&robot, 40, 5, false).unwrap();
            let alpha = -1.1;
            let targets: Vec<_> = ds.q.chunks_exact(d).map(|q| robot.fk(q)).collect();
            let turned: Vec<_> =
                ds.q.chunks_exact(d)
                    .map(|q| {
                        let mut q2 = q.to_vec();
                        q2[d - 1] += alpha;
                        robot.fk(&q2)
                    })
                    .collect();
            let (a, b) = (m.predict_poses(&targets, 4, 7).unwrap(), m.predict_poses(&turned, 4, 7).unwrap());
            let lim = robot.limits()[d - 1];
            let mut compared = 0;
            for (qa, qb) in a.chunks_exact(d).zip(b.chunks_exact(d)) {
                for j in 0..d - 1 {
                    let diff = if j == 0 { wrap_angle(qa[j] - qb[j]) } else { qa[j] - qb[j] };
                    assert!(diff.abs() < 1e-4, "{name} yaw {yaw} joint {}: {} vs {}", j + 1, qa[j], qb[j]);
                }
                let want = wrap_angle(qa[d - 1] + alpha);
                if qa[d - 1] > lim[0] && qa[d - 1] < lim[1] && want > lim[0] && want < lim[1] {
                    let e = wrap_angle(qb[d - 1] - want);
                    assert!(e.abs() < 1e-4, "{name} yaw {yaw} last joint: {} vs {want}", qb[d - 1]);
                    compared += 1;
                }
            }
            assert!(compared > 80, "{name}: only {compared} rows compared");
        }
        // Without the roll the generator sees another input.
        let plain = IkModel::new(&robot, &yaw_cfg(1, true, false)).unwrap();
        let q0: Vec<f64> = Dataset::generate(&robot, 1, 5, false).unwrap().q;
        let mut q1 = q0.clone();
        q1[robot.dof() - 1] += 0.7;
        let (a, b) = (
            plain.predict_poses(&[robot.fk(&q0)], 1, 7).unwrap(),
            plain.predict_poses(&[robot.fk(&q1)], 1, 7).unwrap(),
        );
        assert!(a[..robot.dof() - 1].iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-3), "{name}");
    }
    // With the roll input, the rows differ in (cos β, sin β) only, and β moves by α.
    let robot = preset("panda").unwrap();
    let m = IkModel::new(&robot, &TrainConfig { azimuth_input: true, ..roll_cfg(1, true, true) }).unwrap();
    let (cd, din) = (m.config.cond_dim(), m.generator.input_dim());
    assert_eq!(din, cd + 4 + m.config.codes + m.config.noise_dim);
    for q in Dataset::generate(&robot, 20, 8, false).unwrap().q.chunks_exact(7) {
        let mut q2 = q.to_vec();
        q2[6] += 0.6;
        let (mut ra, mut rb) = (vec![0.0; din], vec![0.0; din]);
        let fill = |q: &[f64], row: &mut [crate::nn::Float]| {
            let x = super::model::pose_cond(&robot.fk(q));
            m.fill_input(&x[..cd], 2, &mut crate::rng::stream(1, 2, 3), row)
        };
        let (ta, tb) = (fill(q, &mut ra), fill(&q2, &mut rb));
        assert!((wrap_angle(tb.roll - ta.roll) - 0.6).abs() < 1e-9, "{ta:?} {tb:?}");
        assert!((ta.yaw - tb.yaw).abs() < 1e-12);
        assert_rows_differ_in_the_angle_input(&ra, &rb, cd + 2, ta.roll);
    }
}

#[test]
fn canonical_roll_training_equals_training_on_targets_turned_into_the_roll_frame() {
    use crate::kinematics::wrap_angle;
    // As the yaw test: the UR5 (±2π, nothing clamped) trained with canonical_roll on D, and
    // without it on D turned into each sample's roll frame (qₙ − β, target T·S(−β)), from the
    // same initial weights: the same losses and predictions — the output's turn and its
    // gradient's are wired right.
    let robot = preset("ur5").unwrap();
    let ds = Dataset::generate(&robot, 640, 6, true).unwrap();
    let d = robot.dof();
    let m = IkModel::new(&robot, &roll_cfg(1, false, false)).unwrap();
    let roll = |q: &[f64]| m.canon.turn(&super::model::pose_cond(&robot.fk(q))[..9]).roll;
    let mut q2 = ds.q.clone();
    for q in q2.chunks_exact_mut(d) {
        q[d - 1] = wrap_angle(q[d - 1] - roll(q));
    }
    let x2: Vec<f64> =
        q2.chunks_exact(d).flat_map(|q| robot.position(q).iter().copied().collect::<Vec<_>>()).collect();
    let ds2 = Dataset::from_arrays(&robot, q2, x2).unwrap();
    // Every turned target is its own canonical form: roll 0.
    assert!(ds2.q.chunks_exact(d).all(|q| roll(q).abs() < 1e-9));
    let a = train(&robot, &ds, &roll_cfg(2, false, false), &mut |_| true).unwrap();
    let no_roll = TrainConfig { canonical_roll: false, ..roll_cfg(2, false, false) };
    let b = train(&robot, &ds2, &no_roll, &mut |_| true).unwrap();
    assert_same_g_losses(&a, &b);
    let targets: Vec<_> = ds.q.chunks_exact(d).take(60).map(|q| robot.fk(q)).collect();
    let canon: Vec<_> = ds2.q.chunks_exact(d).take(60).map(|q| robot.fk(q)).collect();
    let (pa, pb) = (a.predict_poses(&targets, 2, 3).unwrap(), b.predict_poses(&canon, 2, 3).unwrap());
    for (i, (qa, qb)) in pa.chunks_exact(d).zip(pb.chunks_exact(d)).enumerate() {
        let beta = roll(&ds.q[(i / 2) * d..(i / 2 + 1) * d]);
        let e = wrap_angle(qa[d - 1] - qb[d - 1] - beta);
        assert!(e.abs() < 1e-3, "row {i} last joint: {} vs {} + {beta}", qa[d - 1], qb[d - 1]);
        for j in 0..d - 1 {
            assert!((qa[j] - qb[j]).abs() < 1e-3, "row {i} joint {}: {} vs {}", j + 1, qa[j], qb[j]);
        }
    }
}

#[test]
fn canonical_roll_needs_pose_targets() {
    let cfg = TrainConfig { canonical_roll: true, ..TrainConfig::default() };
    match cfg.validate() {
        Err(Error::Config { key, .. }) => assert_eq!(key, "canonical_roll"),
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn a_negative_or_nan_limit_weight_is_a_config_error() {
    expect_config_errors(
        [-1.0, f64::NAN].map(|w| (TrainConfig { limit_weight: w, ..TrainConfig::default() }, "limit_weight")),
    );
}

#[test]
fn the_limit_term_is_the_squared_angle_outside_the_limits_and_its_gradient() {
    let panda = preset("panda").unwrap();
    let lim = panda.limits();
    let tau = std::f64::consts::TAU;
    // Inside the limits (joint 6 at 3.5, read by atan2 as 3.5 − 2π, is inside): nothing.
    let inside = [0.3, -0.5, 0.2, -2.0, 0.4, 3.5 - tau, 0.1];
    let mut g = [0.0; 7];
    assert_eq!(super::losses::limits_row(lim, &inside, 1.0, &mut g), 0.0);
    assert_eq!(g, [0.0; 7]);
    // Joint 1 0.1 past its upper limit, joint 6 0.05 past its upper one (as atan2 reads it)
    // and joint 4 (−3.07..−0.07) at 3.0, nearer its lower limit round the circle (0.21).
    let q = [lim[0][1] + 0.1, -0.5, 0.2, 3.0, 0.4, lim[5][1] + 0.05 - tau, 0.1];
    let over4 = crate::kinematics::wrap_angle(3.0 - lim[3][0]);
    assert!((over4 + 0.2114).abs() < 1e-3, "{over4}");
    let v = super::losses::limits_row(lim, &q, 2.0, &mut g);
    let want = 0.1f64.powi(2) + 0.05f64.powi(2) + over4 * over4;
    assert!((v - want).abs() < 1e-12, "{v} vs {want}");
    // The gradient against central differences, joint by joint.
    for j in 0..7 {
        let (mut qp, mut qm, mut sink) = (q, q, [0.0; 7]);
        qp[j] += 1e-6;
        qm[j] -= 1e-6;
        let fd = 2.0
            * (super::losses::limits_row(lim, &qp, 0.0, &mut sink)
                - super::losses::limits_row(lim, &qm, 0.0, &mut sink))
            / 2e-6;
        assert!((g[j] - fd).abs() < 1e-6, "joint {j}: {} vs {fd}", g[j]);
    }
    assert!(g[0] > 0.0 && g[5] > 0.0 && g[3] < 0.0, "{g:?}");
}

#[test]
fn decoding_puts_angles_past_pi_into_a_range_that_reaches_there() {
    // The Panda's joint 6 runs to 3.7525 rad: 3.5 rad is the pair (cos 3.5, sin 3.5), which
    // atan2 reads as 3.5 − 2π; clamping that gave the lower limit, a wrist turned over.
    let panda = preset("panda").unwrap();
    let lim = panda.limits();
    let q = [0.3, -0.5, 0.2, -2.0, 0.4, 3.5, 0.1];
    let mut raw = vec![0.0 as crate::nn::Float; 14];
    encode_q(&q, &mut raw);
    let mut out = [0.0; 7];
    decode_q(&raw, lim, &mut out);
    for (a, b) in out.iter().zip(&q) {
        assert!((a - b).abs() < 1e-6, "{out:?} vs {q:?}");
    }
    // Outside the range either way round: the nearer limit, as before (joint 1: ±2.8973).
    encode_q(&[3.0, -0.5, 0.2, -2.0, 0.4, 1.0, 0.1], &mut raw);
    decode_q(&raw, lim, &mut out);
    assert_eq!(out[0], lim[0][1]);
    // Joint 6 just past its upper limit (3.8, read as 3.8 − 2π): that limit, the nearer one
    // round the circle, not the lower limit the linear clamp of 3.8 − 2π gave.
    encode_q(&[0.3, -0.5, 0.2, -2.0, 0.4, 3.8, 0.1], &mut raw);
    decode_q(&raw, lim, &mut out);
    assert_eq!(out[5], lim[5][1]);
    // And through the canonical-yaw decode of joint 1 on the UR5 (±2π: never clamped).
    let ur5 = preset("ur5").unwrap();
    let mut raw6 = vec![0.0 as crate::nn::Float; 12];
    encode_q(&[-3.0, 0.1, 0.2, 0.3, 0.4, 0.5], &mut raw6);
    let mut o6 = [0.0; 6];
    let turn = super::canon::Turn { yaw: 0.5, roll: -1.0 };
    super::model::decode_turned(&raw6, turn, ur5.limits(), &[], &mut o6);
    assert!((crate::kinematics::wrap_angle(o6[0] - (-2.5))).abs() < 1e-6, "{o6:?}");
    // The roll turns the last joint: 0.5 − 1.0.
    assert!((crate::kinematics::wrap_angle(o6[5] - (-0.5))).abs() < 1e-6, "{o6:?}");
    assert!(o6[1..5].iter().zip([0.1, 0.2, 0.3, 0.4]).all(|(a, b)| (a - b).abs() < 1e-6), "{o6:?}");
}

#[test]
fn euler_flips_are_found_where_the_fk_allows_them_and_nowhere_else() {
    use super::canon::{euler_flips, flip};
    use rand::{RngExt, SeedableRng};
    // The Panda's shoulder (joints 1-3 meet at one point); its wrist has the 8.8 cm offset of
    // joint 7, so no flip there. The UR5's parallel shoulder and elbow and its offset wrist
    // have none. The Puma 560's spherical wrist (joints 4-6) has one.
    let expect = [("panda", vec![0]), ("ur5", vec![]), ("puma560", vec![3]), ("paper-arm", vec![])];
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(3);
    for (name, want) in expect {
        let robot = preset(name).unwrap();
        let got = euler_flips(&robot);
        assert_eq!(got, want, "{name}");
        // Each flip found leaves the pose alone at random configurations; a triple not found
        // moves it.
        let n = robot.dof();
        for k in 0..n.saturating_sub(2) {
            let q: Vec<f64> = robot.limits().iter().map(|l| rng.random_range(l[0]..l[1])).collect();
            let mut f = q.clone();
            flip(&mut f[k..k + 3]);
            let (a, b) = (robot.fk(&q), robot.fk(&f));
            let moved = (a.pos - b.pos).norm() + (a.rot - b.rot).norm();
            assert_eq!(moved < 1e-9, got.contains(&k), "{name} joints {k}..{}: {moved}", k + 3);
        }
    }
}

#[test]
fn decoding_takes_the_shoulder_flip_when_joint_1_is_past_its_limit() {
    let panda = preset("panda").unwrap();
    let (lim, flips) = (panda.limits(), super::canon::euler_flips(&panda));
    let decode = |q: &[f64]| {
        let mut raw = vec![0.0 as Float; 14];
        encode_q(q, &mut raw);
        let mut out = [0.0; 7];
        super::model::decode_turned(&raw, super::canon::Turn::default(), lim, &flips, &mut out);
        out
    };
    // Joint 1 at 3.0 rad, past its 2.8973 limit: (3.0 - pi, -0.5, 1.2 - pi) is inside every
    // limit and reaches the same pose, where the clamp to 2.8973 missed it.
    let q = [3.0, 0.5, 1.2, -2.0, 0.4, 1.0, 0.1];
    let out = decode(&q);
    let pi = std::f64::consts::PI;
    let want = [3.0 - pi, -0.5, 1.2 - pi];
    assert!(out[..3].iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{out:?}");
    assert!(out[3..].iter().zip(&q[3..]).all(|(a, b)| (a - b).abs() < 1e-6), "{out:?}");
    assert!(panda.check_limits(&out).is_ok());
    let (a, b) = (panda.fk(&q), panda.fk(&out));
    assert!((a.pos - b.pos).norm() < 1e-6 && (a.rot - b.rot).norm() < 1e-6);
    // Joint 3 at 0.1: flipped it would be 0.1 - pi, past -2.8973, so the clamp stays.
    let out = decode(&[3.0, 0.5, 0.1, -2.0, 0.4, 1.0, 0.1]);
    assert_eq!(out[0], lim[0][1]);
    assert!((out[1] - 0.5).abs() < 1e-6 && (out[2] - 0.1).abs() < 1e-6, "{out:?}");
    // Inside the limits: never flipped.
    let inside = [2.5, 0.5, 1.2, -2.0, 0.4, 1.0, 0.1];
    let out = decode(&inside);
    assert!(out.iter().zip(&inside).all(|(a, b)| (a - b).abs() < 1e-6), "{out:?}");
    // decode_q knows no robot and takes no flip.
    let mut raw = vec![0.0 as Float; 14];
    encode_q(&q, &mut raw);
    let mut plain = [0.0; 7];
    decode_q(&raw, lim, &mut plain);
    assert_eq!(plain[0], lim[0][1]);
}

#[test]
fn experts_split_as_copies_at_their_phase_and_resume_bit_exactly() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = TrainConfig { expert_epochs: 2, finetune_epochs: 1, ..quick_cfg(4, Mode::Gan) };
    assert!(cfg.codes >= 2 && !cfg.in_experts(1) && cfg.in_experts(2) && cfg.in_experts(3));
    let full = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    assert_eq!(full.generator.experts(), cfg.codes);
    let nets = full.generator.nets();
    assert!(nets.windows(2).all(|w| w[0].params() != w[1].params()), "the experts train apart");
    // Stopped before the split and inside the phase, resumed from the file: the same weights.
    for stop in [2, 3] {
        let mut model = IkModel::new(&robot, &cfg).unwrap();
        let mut state = TrainState::new(&cfg);
        train_from(&mut model, &mut state, &small, stop, &mut |_| true).unwrap();
        assert_eq!(model.generator.experts(), if stop == 2 { 0 } else { cfg.codes });
        let p = tmp(&format!("ckpt-experts-{stop}.safetensors"));
        save(&model, Some(&state), &p).unwrap();
        let (mut back, st) = load(&p).unwrap();
        assert_eq!(back.generator, model.generator);
        let mut st = st.unwrap();
        train_from(&mut back, &mut st, &small, 4, &mut |_| true).unwrap();
        assert_eq!(back.generator.params(), full.generator.params(), "resumed after epoch {stop}");
    }
    // A split alone changes no output: every expert starts as the shared network.
    let mut model = IkModel::new(&robot, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    train_from(&mut model, &mut state, &small, 2, &mut |_| true).unwrap();
    let x = &small.x[..300];
    let before = model.predict(x, 2 * cfg.codes, 5).unwrap();
    model.generator.split(cfg.codes);
    assert_eq!(model.predict(x, 2 * cfg.codes, 5).unwrap(), before);
    // A saved expert model predicts what it did, and through the solver's one-row path.
    let p = tmp("experts.safetensors");
    save(&full, None, &p).unwrap();
    let (back, _) = load(&p).unwrap();
    assert_eq!(back.predict(x, 2 * cfg.codes, 5).unwrap(), full.predict(x, 2 * cfg.codes, 5).unwrap());
    let din = full.generator.input_dim();
    let rows: Vec<Float> = (0..20 * din).map(|i| ((i * 37 % 101) as Float) / 50.0 - 1.0).collect();
    let mut batch = vec![0.0 as Float; 20 * full.generator.output_dim()];
    full.generator.predict_rows(&rows, 20, |k| k * 3 + 1, &mut batch);
    let mut ws = full.generator.workspace1();
    for (k, (row, out)) in
        rows.chunks_exact(din).zip(batch.chunks_exact(full.generator.output_dim())).enumerate()
    {
        assert_eq!(full.generator.forward_one(row, k * 3 + 1, &mut ws), out, "row {k}");
    }
    expect_config_errors([
        (TrainConfig { expert_epochs: 5, ..cfg.clone() }, "expert_epochs"),
        (TrainConfig { codes: 1, wta_weight: 0.0, ..cfg.clone() }, "expert_epochs"),
    ]);
}

#[test]
fn experts_from_the_start_give_the_same_weights_on_one_and_two_threads() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = TrainConfig { expert_epochs: 2, ..quick_cfg(2, Mode::GanPso) };
    let run = |t: usize| on_threads(t, || train(&robot, &small, &cfg, &mut |_| true).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!(a.generator.experts(), cfg.codes);
    assert_eq!(a.generator.params(), b.generator.params());
    assert_eq!(a.discriminator.params(), b.discriminator.params());
}

#[test]
fn expert_tensors_the_config_does_not_announce_are_refused() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 500);
    let cfg = TrainConfig { expert_epochs: 1, ..quick_cfg(1, Mode::Gan) };
    let mut m = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    m.config.expert_epochs = 0;
    let p = tmp("experts-unannounced.safetensors");
    save(&m, None, &p).unwrap();
    match load(&p) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("expert"), "{reason}"),
        other => panic!("{:?}", other.map(|_| ())),
    }
}

#[test]
fn a_tanh_generator_is_xavier_initialised_trains_and_loads_as_tanh() {
    use crate::nn::Activation;
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let leaky = quick_cfg(2, Mode::Gan);
    let cfg = TrainConfig { generator_activation: GeneratorActivation::Tanh, ..leaky.clone() };
    // Xavier: every weight within ±sqrt(6 / (fan_in + fan_out)) of its layer; He's normal
    // weights of the first layer (std sqrt(2 / fan_in)) reach past the widest of those bounds.
    let s = IkModel::new(&robot, &cfg).unwrap().generator.sizes().to_vec();
    let bound = s.windows(2).map(|w| (6.0 / (w[0] + w[1]) as f64).sqrt()).fold(0.0, f64::max);
    let biggest = |c: &TrainConfig| {
        IkModel::new(&robot, c)
            .unwrap()
            .generator
            .params()
            .iter()
            .fold(0.0f64, |m, &p| m.max((p as f64).abs()))
    };
    assert!(biggest(&cfg) <= bound, "{} > {bound}", biggest(&cfg));
    assert!(biggest(&leaky) > bound, "{} <= {bound}", biggest(&leaky));
    let m = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    assert_eq!(m.generator.net(0).hidden_activation(), Activation::Tanh);
    assert_eq!(m.discriminator.hidden_activation(), Activation::LeakyRelu(cfg.leaky_slope));
    let p = tmp("tanh.safetensors");
    save(&m, None, &p).unwrap();
    let (back, _) = load(&p).unwrap();
    assert_eq!(back.config.generator_activation, GeneratorActivation::Tanh);
    assert_eq!(back.generator.net(0).hidden_activation(), Activation::Tanh);
    let x = &small.x[..300];
    assert_eq!(m.predict(x, 4, 7).unwrap(), back.predict(x, 4, 7).unwrap());
    let l = train(&robot, &small, &leaky, &mut |_| true).unwrap();
    assert_ne!(l.predict(x, 4, 7).unwrap(), m.predict(x, 4, 7).unwrap());
    // A config written before the option (no such key) reads as LeakyReLU; a bad name is an
    // error listing the valid ones.
    let mut old = serde_json::to_value(&leaky).unwrap();
    old.as_object_mut().unwrap().remove("generator_activation").unwrap();
    let old: TrainConfig = serde_json::from_value(old).unwrap();
    assert_eq!(old.generator_activation, GeneratorActivation::LeakyRelu);
    let e = serde_json::from_str::<TrainConfig>(r#"{"generator_activation": "relu"}"#).unwrap_err();
    assert!(e.to_string().contains("leaky_relu") && e.to_string().contains("tanh"), "{e}");
}

/// Generator outputs of `rows` random input rows with code `code_of(k)` in row k's one-hot
/// block (the rest fixed by k), through the one-row path.
fn outputs_with_codes(m: &IkModel, rows: usize, code_of: impl Fn(usize) -> usize) -> Vec<Vec<Float>> {
    let (din, c0, k) = (m.generator.input_dim(), m.config.gen_cond_dim(), m.config.codes);
    let mut ws = m.generator.workspace1();
    (0..rows)
        .map(|r| {
            let mut x: Vec<Float> =
                (0..din).map(|i| (((r * 31 + i * 17) % 97) as Float) / 48.0 - 1.0).collect();
            x[c0..c0 + k].fill(0.0);
            x[c0 + code_of(r)] = 1.0;
            m.generator.forward_one(&x, code_of(r), &mut ws).to_vec()
        })
        .collect()
}

#[test]
fn ordered_codes_are_the_same_networks_renumbered_best_first() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    for expert_epochs in [0, 2] {
        let cfg = TrainConfig { expert_epochs, ..quick_cfg(3, Mode::Gan) };
        let plain = train(&robot, &small, &cfg, &mut |_| true).unwrap();
        let ord_cfg = TrainConfig { order_codes: true, ..cfg.clone() };
        let ordered = train(&robot, &small, &ord_cfg, &mut |_| true).unwrap();
        let (order, med) = (&ordered.history.code_order, &ordered.history.code_error_median);
        let k = cfg.codes;
        let mut sorted = order.clone();
        sorted.sort();
        assert_eq!(sorted, (0..k).collect::<Vec<_>>(), "a permutation: {order:?}");
        assert_ne!(order, &sorted, "the seeds give an order that is not the identity");
        assert!(med.len() == k && med.windows(2).all(|w| w[0] <= w[1]), "best first: {med:?}");
        assert!(plain.history.code_order.is_empty() && plain.history.val_error == ordered.history.val_error);
        // Code j of the ordered model is, bit for bit, code order[j] of the plain one.
        let n = 5 * k;
        assert_eq!(
            outputs_with_codes(&ordered, n, |r| r % k),
            outputs_with_codes(&plain, n, |r| order[r % k]),
            "experts {expert_epochs}"
        );
        // The medians are the codes' own, on the ranking's targets and noise.
        let targets =
            Dataset::generate(&robot, CODE_ORDER_TARGETS, cfg.seed ^ crate::rng::tag::CODE_ORDER, true)
                .unwrap();
        let errs = raw_errors(&plain, &targets.x, cfg.seed ^ crate::rng::tag::CODE_ORDER).unwrap();
        for (j, &c) in order.iter().enumerate() {
            let e: Vec<f64> = errs.iter().skip(c).step_by(k).copied().collect();
            assert_eq!(super::train::median(&e), med[j], "code {j} (trained as {c})");
        }
        // Ordering a model whose codes were renumbered before composes with that numbering
        // (the history keeps training numbers): before = a 3-cycle, the order found non-trivial.
        let mut again = plain.clone();
        let before = vec![1, 2, 0, 3];
        again.history.code_order = before.clone();
        let second = order_codes(&mut again).unwrap();
        assert_eq!(&second, order);
        let composed: Vec<usize> = second.iter().map(|&j| before[j]).collect();
        assert_eq!(again.history.code_order, composed);
        assert_ne!(
            composed,
            before.iter().map(|&j| second[j]).collect::<Vec<_>>(),
            "the two compositions differ"
        );
        // A 3-cycle (not its own inverse) through the permutation itself.
        let cycle = [1, 2, 0, 3];
        let mut g = plain.clone();
        g.generator.reorder_codes(&cycle, cfg.gen_cond_dim());
        assert_eq!(outputs_with_codes(&g, n, |r| r % k), outputs_with_codes(&plain, n, |r| cycle[r % k]));
        assert_ne!(
            outputs_with_codes(&g, n, |r| r % k),
            outputs_with_codes(&plain, n, |r| [2, 0, 1, 3][r % k])
        );
    }
}

#[test]
fn a_permuted_one_hot_block_gives_the_same_outputs_at_any_width() {
    use crate::nn::{Activation, Init};
    let mut r = crate::rng::stream(3, 0, 0);
    for width in [5, 12, 60, 64] {
        let net =
            Mlp::<Float>::new(&[9, width, 4], Activation::Tanh, Activation::Identity, Init::Xavier, &mut r)
                .unwrap();
        let mut p = net.clone();
        let perm = [2, 0, 3, 1];
        p.permute_inputs(3, &perm);
        let mut ws = net.workspace1();
        for row in 0..50 {
            // A one-hot block (a code), as the generator's input has.
            let mut x: Vec<Float> =
                (0..9).map(|i| (((row * 13 + i * 7) % 23) as Float) / 11.0 - 1.0).collect();
            x[3..7].fill(0.0);
            x[3 + row % 4] = 1.0;
            let mut xp = x.clone();
            for (j, &s) in perm.iter().enumerate() {
                xp[3 + j] = x[3 + s];
            }
            let a = net.forward_one(&x, &mut ws).to_vec();
            let b = p.forward_one(&xp, &mut ws).to_vec();
            for (u, v) in a.iter().zip(&b) {
                assert!((u - v).abs() <= 1e-5 * (1.0 + u.abs()), "width {width}: {a:?} vs {b:?}");
            }
            if width % 8 == 0 {
                assert_eq!(a, b, "width {width}: the same bits");
            }
        }
    }
}

#[test]
fn a_checkpointed_run_orders_its_result_but_checkpoints_the_training_order() {
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = TrainConfig { order_codes: true, expert_epochs: 1, ..quick_cfg(2, Mode::Gan) };
    let direct = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    let one = on_threads(1, || train(&robot, &small, &cfg, &mut |_| true).unwrap());
    assert!(
        one.generator == direct.generator && one.history.code_order == direct.history.code_order,
        "1 thread"
    );
    let p = tmp("ordered.ckpt.safetensors");
    let _ = std::fs::remove_file(&p);
    let (m, st) = train_checkpointed(&robot, &small, &cfg, &p, 1, &mut |_| true).unwrap();
    assert_eq!(st.epoch, 2);
    assert_eq!(m.generator, direct.generator);
    assert_eq!(m.history.code_order, direct.history.code_order);
    let (back, _) = load(&p).unwrap();
    assert!(back.history.code_order.is_empty(), "the checkpoint is in training order");
    let plain =
        train(&robot, &small, &TrainConfig { order_codes: false, ..cfg.clone() }, &mut |_| true).unwrap();
    assert_eq!(back.generator, plain.generator);
    // A run stopped early is not ordered (it has not finished).
    let stopped = train(&robot, &small, &cfg, &mut |r| r.epoch < 1).unwrap();
    assert!(stopped.history.code_order.is_empty());
    // A model saved ordered loads with its order.
    let q = tmp("ordered.safetensors");
    save(&m, None, &q).unwrap();
    let (o, _) = load(&q).unwrap();
    assert!(o.generator == m.generator, "the saved weights");
    assert_eq!(
        (&o.history.code_order, &o.history.code_error_median),
        (&m.history.code_order, &m.history.code_error_median)
    );
    expect_config_errors([(
        TrainConfig { codes: 1, wta_weight: 0.0, expert_epochs: 0, ..cfg.clone() },
        "order_codes",
    )]);
    let mut one = train(
        &robot,
        &small,
        &TrainConfig { codes: 0, wta_weight: 0.0, ..quick_cfg(1, Mode::Gan) },
        &mut |_| true,
    )
    .unwrap();
    assert!(matches!(order_codes(&mut one), Err(Error::InvalidValue { .. })));
}

#[test]
fn a_lead_stage_places_the_last_joints_parent_point_from_the_target_and_the_lead_angle() {
    // The Panda (modified DH): joints 5 and 6 meet at the origin of frames 5 and 6 (O6), a
    // point of link 6 that moves in the hand's frame with joint 7 alone. Given the target and
    // joint 7's angle, the lead features are the shoulder-to-O6 vector over the reach, its
    // length, and its direction in a frame of link 6 (the hand's frame at joint 7 = 0). With
    // both turns the input is canonical: the lead angle is then relative to the roll, and the
    // vector turned about z with the target (height and length kept).
    use crate::kinematics::Frame;
    use nalgebra::Vector3;
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 30, 4, false).unwrap();
    for turned in [false, true] {
        let cfg = TrainConfig { lead_hidden: vec![8], ..roll_cfg(1, turned, false) };
        let cfg = TrainConfig { canonical_roll: turned, ..cfg };
        let m = IkModel::new(&robot, &cfg).unwrap();
        let point = m.generator.lead().expect("a lead stage");
        let mut row = vec![0.0; m.generator.input_dim()];
        let mut feats = [0.0 as Float; super::config::LEAD_FEATURES];
        for q in ds.q.chunks_exact(7) {
            let mut frames = vec![Frame::identity(); 8];
            robot.chain().frames(q, &mut frames);
            assert!((frames[5].pos - frames[6].pos).norm() < 1e-12);
            let d = frames[6].pos - Vector3::new(0.0, 0.0, 0.333);
            let mut q0 = q.to_vec();
            q0[6] = 0.0;
            let h = robot.fk(&q0).rot.transpose() * d.normalize();
            let mut r = crate::rng::stream(1, 2, 3);
            let turn = m.fill_input(&super::model::pose_cond(&robot.fk(q))[..9], 0, &mut r, &mut row);
            let (s, c) = (q[6] - turn.roll).sin_cos();
            point.features(&row, &[c as Float, s as Float], &mut feats);
            let got: Vec<f64> = feats.iter().map(|&v| f64::from(v)).collect();
            assert!((got[0] - c).abs() < 1e-6 && (got[1] - s).abs() < 1e-6);
            let v = Vector3::new(got[2], got[3], got[4]) / m.x_scale();
            let (len, hg) = (got[5] / m.x_scale(), Vector3::new(got[6], got[7], got[8]));
            assert!((len - d.norm()).abs() < 1e-5, "length {len} vs {}", d.norm());
            assert!((v.norm() - d.norm()).abs() < 1e-5 && (hg.norm() - 1.0).abs() < 1e-5);
            if turned {
                assert!((v.z - d.z).abs() < 1e-5, "the yaw turn keeps the height: {} vs {}", v.z, d.z);
            } else {
                assert!((v - d).norm() < 1e-5, "{v} vs {d}");
                assert!((hg - h).norm() < 1e-5, "{hg} vs {h}");
                let r0 = robot.fk(&q0).rot;
                for k in 0..2 {
                    let col = Vector3::new(got[9 + 3 * k], got[10 + 3 * k], got[11 + 3 * k]);
                    assert!((col - r0.column(k)).norm() < 1e-5, "column {k}: {col} vs {}", r0.column(k));
                }
            }
        }
    }
    expect_config_errors([
        (
            TrainConfig { lead_hidden: vec![8], target: Target::Position, ..TrainConfig::default() },
            "lead_hidden",
        ),
        (TrainConfig { lead_hidden: vec![8, 0], ..roll_cfg(1, true, false) }, "lead_hidden"),
    ]);
    expect_sliding_shoulder_refused(
        TrainConfig { lead_hidden: vec![8], ..yaw_cfg(1, false, false) },
        "lead_hidden",
    );
}

#[test]
fn a_two_stage_generator_trains_both_stages_and_agrees_on_every_path_and_thread_count() {
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 600, 5, true).unwrap();
    let cfg = TrainConfig {
        lead_hidden: vec![16, 16],
        wrist_input: true,
        expert_epochs: 1,
        finetune_epochs: 1,
        order_codes: true,
        ..roll_cfg(3, true, false)
    };
    let init = IkModel::new(&robot, &cfg).unwrap();
    assert_eq!(init.generator.lead_nets().len(), 1);
    assert_eq!(init.generator.output_dim(), 14);
    assert_eq!(init.generator.sizes()[0], init.generator.input_dim() + super::config::LEAD_FEATURES);
    let run = |t: usize| on_threads(t, || train(&robot, &ds, &cfg, &mut |_| true).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!(a.generator.params(), b.generator.params(), "one thread and two");
    assert_eq!(a.generator.experts(), cfg.codes);
    assert_eq!(a.generator.lead_nets().len(), cfg.codes);
    // Both stages learned: no network is its initial copy.
    let (m0, l0) = (init.generator.nets()[0].params(), init.generator.lead_nets()[0].params());
    assert!(a.generator.nets().iter().all(|n| n.params() != m0));
    assert!(a.generator.lead_nets().iter().all(|n| n.params() != l0));
    // Saved and loaded: the same networks and samples; the batched and one-row paths agree.
    let p = tmp("lead.safetensors");
    save(&a, None, &p).unwrap();
    let (back, _) = load(&p).unwrap();
    assert_eq!(back.generator, a.generator);
    let poses: Vec<_> = ds.q.chunks_exact(7).take(40).map(|q| robot.fk(q)).collect();
    assert_eq!(back.predict_poses(&poses, 8, 3).unwrap(), a.predict_poses(&poses, 8, 3).unwrap());
    let din = a.generator.input_dim();
    let rows: Vec<Float> = (0..20 * din).map(|i| ((i * 37 % 101) as Float) / 50.0 - 1.0).collect();
    let dout = a.generator.output_dim();
    let mut batch = vec![0.0 as Float; 20 * dout];
    a.generator.predict_rows(&rows, 20, |k| k * 3 + 1, &mut batch);
    let mut ws = a.generator.workspace1();
    for (k, (row, out)) in rows.chunks_exact(din).zip(batch.chunks_exact(dout)).enumerate() {
        assert_eq!(a.generator.forward_one(row, k * 3 + 1, &mut ws), out, "row {k}");
    }
    let mut cache = GenCache::default();
    let trained_layout: Vec<Float> = rows[..16 * din].to_vec();
    let fwd = a.generator.forward(&trained_layout, 16, cfg.codes, &mut cache).to_vec();
    let mut pr = vec![0.0 as Float; 16 * dout];
    a.generator.predict_rows(&trained_layout, 16, |k| k % cfg.codes, &mut pr);
    assert_eq!(fwd, pr, "the training forward and inference");
    // A lead network wider than the main one's layers (narrower than its input): the solver's
    // one-row workspace fits both.
    let wide = TrainConfig { lead_hidden: vec![24], hidden: vec![16], ..roll_cfg(1, true, false) };
    let w = IkModel::new(&robot, &wide).unwrap();
    assert!(w.generator.sizes()[0] > 24 && w.generator.sizes()[1] < 24);
    let (din, dout) = (w.generator.input_dim(), w.generator.output_dim());
    let rows: Vec<Float> = (0..4 * din).map(|i| ((i * 37 % 101) as Float) / 50.0 - 1.0).collect();
    let mut one = vec![0.0 as Float; 4 * dout];
    w.generator.predict_rows(&rows, 4, |k| k, &mut one);
    let mut ws = w.generator.workspace1();
    for (k, (row, out)) in rows.chunks_exact(din).zip(one.chunks_exact(dout)).enumerate() {
        assert_eq!(w.generator.forward_one(row, k, &mut ws), out, "row {k}");
    }
    // A lead tensor in a file whose config has no lead stage is refused.
    let mut plain = a.clone();
    plain.config.lead_hidden.clear();
    let p2 = tmp("lead-unannounced.safetensors");
    save(&plain, None, &p2).unwrap();
    assert!(matches!(load(&p2), Err(Error::File { .. })));
}

#[test]
fn a_two_stage_generators_gradients_match_central_differences_network_by_network() {
    // The main networks' outputs (joints 1-6) back to the main networks' weights, the lead
    // pair (joint 7) back to the lead networks'; the lead inputs pass nothing back, so a loss
    // on the main outputs leaves the lead networks' gradients at zero (and the reverse).
    let robot = preset("panda").unwrap();
    // tanh: smooth, where a LeakyReLU unit near its kink makes a central difference average
    // its two slopes.
    let cfg = TrainConfig {
        lead_hidden: vec![8],
        hidden: vec![16],
        generator_activation: GeneratorActivation::Tanh,
        ..roll_cfg(1, true, false)
    };
    let mut m = IkModel::new(&robot, &cfg).unwrap();
    assert!(m.generator.split(cfg.codes));
    let g = cfg.codes;
    let n = 2 * g;
    let (din, dout) = (m.generator.input_dim(), m.generator.output_dim());
    let ds = Dataset::generate(&robot, n, 8, true).unwrap();
    let mut rows = vec![0.0 as Float; n * din];
    for (r, row) in rows.chunks_exact_mut(din).enumerate() {
        let c = super::model::pose_cond(&robot.fk(&ds.q[7 * (r / g)..7 * (r / g) + 7]));
        m.fill_input(&c[..9], r % g, &mut crate::rng::stream(4, r as u64, 0), row);
    }
    let weights: Vec<Float> = (0..n * dout).map(|i| ((i * 29 % 17) as Float - 8.0) / 8.0).collect();
    for lead_part in [false, true] {
        let w: Vec<Float> = weights
            .iter()
            .enumerate()
            .map(|(i, &v)| if (i % dout >= dout - 2) == lead_part { v } else { 0.0 })
            .collect();
        let loss = |gen: &Generator| {
            let mut cache = GenCache::default();
            let out = gen.forward(&rows, n, g, &mut cache);
            out.iter().zip(&w).map(|(o, w)| f64::from(*o) * f64::from(*w)).sum::<f64>()
        };
        let mut cache = GenCache::default();
        m.generator.forward(&rows, n, g, &mut cache);
        let mut grads = m.generator.zero_grads();
        m.generator.backward(&cache, &w, &mut grads);
        let (own, other) = if lead_part { (g + 1, 1) } else { (1, g + 1) };
        assert!(grads.per[other].as_slice().iter().all(|&v| v == 0.0), "lead part {lead_part}");
        let mut checked = 0;
        for p in (0..grads.per[own].len()).step_by(3) {
            let h = 1e-2 as Float;
            let mut gen = m.generator.clone();
            gen.all_nets_mut()[own].params_mut()[p] += h;
            let up = loss(&gen);
            gen.all_nets_mut()[own].params_mut()[p] -= 2.0 * h;
            let down = loss(&gen);
            let fd = (up - down) / (2.0 * f64::from(h));
            let an = f64::from(grads.per[own].as_slice()[p]);
            assert!(
                (fd - an).abs() <= 2e-3 + 2e-2 * an.abs(),
                "lead part {lead_part}, param {p}: {fd} vs {an}"
            );
            checked += 1;
        }
        assert!(checked > 10);
    }
}

#[test]
fn the_weight_average_is_the_recurrence_begins_at_the_split_resumes_and_ends_the_run() {
    // The recurrence itself, on two small networks, and its restart on another size.
    let mut rng = crate::rng::stream(3, 0, 0);
    let new = |r: &mut crate::rng::Rng, w: usize| {
        use crate::nn::{Activation, Init};
        Mlp::<Float>::new(&[2, w, 1], Activation::Tanh, Activation::Identity, Init::Xavier, r).unwrap()
    };
    let (a, b) = (new(&mut rng, 3), new(&mut rng, 4));
    let mut st = TrainState::new(&TrainConfig::default());
    st.average(&[a.clone(), b.clone()], 0.75);
    let first: Vec<Float> = a.params().iter().chain(b.params()).copied().collect();
    assert_eq!(st.ema, first, "begun from the weights");
    let (a2, b2) = (new(&mut rng, 3), new(&mut rng, 4));
    st.average(&[a2.clone(), b2.clone()], 0.75);
    let second: Vec<Float> = a2.params().iter().chain(b2.params()).copied().collect();
    for ((e, x), y) in st.ema.iter().zip(&first).zip(&second) {
        assert_eq!(*e, 0.75 * x + 0.25 * y);
    }
    let mut nets = [a.clone(), b.clone()];
    st.apply_average(&mut nets).unwrap();
    assert_eq!(nets[0].params(), &st.ema[..a.num_params()]);
    assert_eq!(nets[1].params(), &st.ema[a.num_params()..]);
    st.average(std::slice::from_ref(&b2), 0.75);
    assert_eq!(st.ema, b2.params(), "another size begins the average again");

    // A run: fine-tuning from epoch 2, experts from epoch 3 (the average begins again there).
    let robot = preset("paper-arm").unwrap();
    let small = data().slice(0, 1000);
    let cfg = TrainConfig { finetune_epochs: 3, expert_epochs: 2, ema_decay: 0.9, ..quick_cfg(5, Mode::Gan) };
    cfg.validate().unwrap();
    let p = tmp("ema.ckpt.safetensors");
    let _ = std::fs::remove_file(&p);
    let (m, st) = train_checkpointed(&robot, &small, &cfg, &p, 0, &mut |_| true).unwrap();
    let all: Vec<Float> = m.generator.all_nets().iter().flat_map(|n| n.params().iter().copied()).collect();
    assert_eq!(st.ema, all, "the run ends with the average");
    let (live, _) = load(&p).unwrap();
    assert_ne!(live.generator, m.generator, "the checkpoint keeps the trained weights");
    let plain = train(&robot, &small, &TrainConfig { ema_decay: 0.0, ..cfg.clone() }, &mut |_| true).unwrap();
    assert_eq!(live.generator, plain.generator, "averaging does not change the training");
    let direct = train(&robot, &small, &cfg, &mut |_| true).unwrap();
    assert_eq!(direct.generator, m.generator);
    assert_eq!(on_threads(1, || train(&robot, &small, &cfg, &mut |_| true).unwrap()).generator, m.generator);
    // Stopped before the phase, just before the split and one epoch into the experts: resumed
    // from the file, the same average.
    for stop in [1, 3, 4] {
        let q = tmp(&format!("ema-{stop}.ckpt.safetensors"));
        let _ = std::fs::remove_file(&q);
        let mut model = IkModel::new(&robot, &cfg).unwrap();
        let mut state = TrainState::new(&cfg);
        train_from(&mut model, &mut state, &small, stop, &mut |_| true).unwrap();
        assert_eq!(state.ema.is_empty(), stop < 3, "stop {stop}");
        save(&model, Some(&state), &q).unwrap();
        let (_, back) = load(&q).unwrap();
        assert_eq!(back.unwrap().ema, state.ema, "stop {stop}");
        let (r, _) = train_resumable(
            &robot,
            &small,
            &cfg,
            &Checkpointing { path: &q, every: 0, resume: true },
            &mut |_| true,
        )
        .unwrap();
        assert_eq!(r.generator, m.generator, "resumed after epoch {stop}");
    }
    // With `order_codes` the codes of the average are ranked: the same as ordering afterwards.
    let ordered =
        train(&robot, &small, &TrainConfig { order_codes: true, ..cfg.clone() }, &mut |_| true).unwrap();
    let mut by_hand = m.clone();
    order_codes(&mut by_hand).unwrap();
    assert_eq!(ordered.generator, by_hand.generator);
    // Epochs of two minibatches (steps 2e, 2e + 1): the split epoch 5 has no averaged step
    // (those are the steps 4k). Its checkpoint holds no average of the shared network's size
    // beside the experts, so it loads, and the run ends on the experts' average (step 12 on).
    let tiny = data().slice(0, 100);
    let few = TrainConfig { epochs: 8, finetune_epochs: 5, expert_epochs: 3, ..cfg.clone() };
    let (mut model, mut state) = (IkModel::new(&robot, &few).unwrap(), TrainState::new(&few));
    train_from(&mut model, &mut state, &tiny, 6, &mut |_| true).unwrap();
    assert!(model.generator.experts() > 0 && state.ema.is_empty(), "the split began the average again");
    let q = tmp("ema-tiny.ckpt.safetensors");
    save(&model, Some(&state), &q).unwrap();
    let (_, back) = load(&q).unwrap();
    assert!(back.unwrap().ema.is_empty());
    let q2 = tmp("ema-tiny2.ckpt.safetensors");
    let _ = std::fs::remove_file(&q2);
    let (t, st) = train_checkpointed(&robot, &tiny, &few, &q2, 1, &mut |_| true).unwrap();
    let all: Vec<Float> = t.generator.all_nets().iter().flat_map(|n| n.params().iter().copied()).collect();
    assert_eq!(st.ema, all, "a short run ends on the experts' average");
    // An average of another size than the file's generator is a file error, not a restart.
    let mut state = TrainState::new(&cfg);
    state.ema = vec![0.5; 7];
    let q = tmp("ema-bad.ckpt.safetensors");
    save(&m, Some(&state), &q).unwrap();
    match load(&q) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("ema"), "{reason}"),
        other => panic!("{:?}", other.map(|_| ())),
    }
    expect_config_errors([
        (TrainConfig { ema_decay: 1.0, ..cfg.clone() }, "ema_decay"),
        (TrainConfig { ema_decay: -0.1, ..cfg.clone() }, "ema_decay"),
        (TrainConfig { ema_decay: f64::NAN, ..cfg.clone() }, "ema_decay"),
        (TrainConfig { finetune_epochs: 0, expert_epochs: 0, ..cfg.clone() }, "ema_decay"),
    ]);
}
