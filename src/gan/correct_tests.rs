//! The correction pass (`TrainConfig::correct_hidden`): its fit, its use by `predict`, its
//! model file, its config, its determinism.

use super::*;
use crate::dataset::Dataset;
use crate::kinematics::Frame;
use crate::robot::preset;
use crate::Error;

/// The shipped Panda model's generator with a fresh, small pass config (no pass fitted).
fn panda(hidden: usize, epochs: usize) -> IkModel {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/panda-pose.safetensors");
    let (mut m, _) = load(std::path::Path::new(path)).unwrap();
    m.corrector = None;
    m.history.correct_val_error_median.clear();
    m.history.correct_loss.clear();
    m.config.correct_hidden = vec![hidden];
    m.config.correct_epochs = epochs;
    m
}

/// A two-epoch pose config of one 8-wide layer with an 8-wide pass fitted for `correct_epochs`.
fn tiny_pose_cfg(correct_epochs: usize) -> TrainConfig {
    TrainConfig {
        target: Target::Pose,
        mode: Mode::Gan,
        hidden: vec![8],
        epochs: 2,
        correct_hidden: vec![8],
        correct_epochs,
        ..TrainConfig::default()
    }
}

fn poses(robot: &crate::robot::Robot, n: usize, seed: u64) -> Vec<Frame> {
    let ds = Dataset::generate(robot, n, seed, true).unwrap();
    (0..n).map(|i| ds.pose(i).unwrap()).collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Position errors (m) of samples `q` (n_samples per pose) against `poses`.
fn errors(robot: &crate::robot::Robot, poses: &[Frame], q: &[f64], per: usize) -> Vec<f64> {
    let d = robot.dof();
    q.chunks_exact(d).enumerate().map(|(r, qi)| (robot.fk(qi).pos - poses[r / per].pos).norm()).collect()
}

#[test]
fn the_shipped_panda_pass_lowers_the_raw_error_on_unseen_poses() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/panda-pose.safetensors");
    let (m, _) = load(std::path::Path::new(path)).unwrap();
    assert!(m.corrector.is_some(), "the shipped Panda model has no correction pass");
    let plain = IkModel { corrector: None, ..m.clone() };
    let p = poses(&m.robot, 300, 0x005E_ED0C);
    let k = m.config.codes;
    let first = m.predict_poses_first_pass(&p, k, 3).unwrap();
    assert_eq!(first, plain.predict_poses(&p, k, 3).unwrap());
    let corrected = m.predict_poses(&p, k, 3).unwrap();
    let (e0, e1) = (median(errors(&m.robot, &p, &first, k)), median(errors(&m.robot, &p, &corrected, k)));
    eprintln!("median position error: first pass {:.3} mm, corrected {:.3} mm", e0 * 1e3, e1 * 1e3);
    assert!(e1 < 0.8 * e0, "corrected {e1} m, first pass {e0} m");
    for q in corrected.chunks_exact(m.dof()) {
        assert!(m.robot.check_limits(q).is_ok(), "{q:?}");
    }
}

#[test]
fn the_guard_never_returns_a_sample_worse_than_its_first_pass() {
    // The shipped UR5 pass alone moves some samples to a larger pose error and a few into
    // contact; with the guard (what `predict` returns) no sample is worse than its first
    // pass or collides where the first pass's did not, and the rest are the moved ones.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/ur5-pose.safetensors");
    let (m, _) = load(std::path::Path::new(path)).unwrap();
    let net = m.corrector.as_ref().expect("the shipped UR5 model has no correction pass");
    let (p, k, d) = (poses(&m.robot, 400, 0x00C0_FFEE), m.config.codes, m.dof());
    let cd = m.config.cond_dim();
    let cond: Vec<f64> = p.iter().flat_map(|f| pose_cond(f).into_iter().take(cd)).collect();
    let first = m.predict_poses_first_pass(&p, k, 5).unwrap();
    let guarded = m.predict_poses(&p, k, 5).unwrap();
    let mut moved = first.clone();
    super::correct::apply_rows(net, &m.robot, &cond, cd, k, &mut moved, false);
    // Scored against the frame the guard reads (the conditioning row's), not the pose itself.
    let frame = |r: usize| super::canon::cond_frame(&cond[cd * (r / k)..cd * (r / k) + 9]);
    let err = |q: &[f64], r: usize| super::correct::guard_error(&frame(r), &m.robot.fk(q));
    let (mut worse, mut kept) = (0, 0);
    for (r, ((f, g), u)) in
        first.chunks_exact(d).zip(guarded.chunks_exact(d)).zip(moved.chunks_exact(d)).enumerate()
    {
        let hurt = err(u, r) > err(f, r) || (m.robot.in_collision(u) && !m.robot.in_collision(f));
        worse += usize::from(hurt);
        assert!(err(g, r) <= err(f, r), "row {r}: the guard returned a larger error than the first pass's");
        assert!(!m.robot.in_collision(g) || m.robot.in_collision(f), "row {r}: newly colliding");
        if g == f {
            kept += 1;
        } else {
            assert_eq!(g, u, "row {r}: neither the first pass's sample nor the moved one");
        }
    }
    eprintln!("{worse} of {} moved rows worse than their first pass; {kept} kept", first.len() / d);
    assert!(worse > 0, "the unguarded pass made no row worse: the test checks nothing");
    assert!(kept >= worse && kept < first.len() / d / 4, "{kept} rows kept, {worse} worse");
}

#[test]
fn a_fit_lowers_its_loss_and_leaves_the_first_pass_as_it_was() {
    let mut m = panda(64, 5);
    let plain = m.clone();
    let ds = Dataset::generate(&m.robot, 20_000, 41, true).unwrap();
    fit_correction(&mut m, &ds).unwrap();
    assert_eq!(m.history.correct_val_error_median.len(), 6);
    let loss = &m.history.correct_loss;
    eprintln!("fit loss {loss:?}");
    assert_eq!(loss.len(), 5);
    assert!(loss[4] < 0.9 * loss[0], "the fit's loss did not fall: {loss:?}");
    // (So small a fit barely generalises: the shipped model's test above checks that. Here:
    // the first pass is the plain generator's output bit for bit, and every corrected
    // sample is inside the limits.)
    let p = poses(&m.robot, 300, 77);
    let k = m.config.codes;
    let first = m.predict_poses_first_pass(&p, k, 3).unwrap();
    assert_eq!(first, plain.predict_poses(&p, k, 3).unwrap());
    let corrected = m.predict_poses(&p, k, 3).unwrap();
    assert_ne!(first, corrected);
    for q in corrected.chunks_exact(m.dof()) {
        assert!(m.robot.check_limits(q).is_ok(), "{q:?}");
    }
}

#[test]
fn the_pass_is_saved_loaded_and_refused_where_the_config_has_none() {
    let mut m = panda(8, 1);
    let ds = Dataset::generate(&m.robot, 800, 42, true).unwrap();
    fit_correction(&mut m, &ds).unwrap();
    let back = from_bytes(&to_bytes(&m).unwrap()).unwrap();
    assert_eq!(
        back.corrector.as_ref().map(|n| n.params().to_vec()),
        m.corrector.as_ref().map(|n| n.params().to_vec())
    );
    assert_eq!(back.history.correct_val_error_median, m.history.correct_val_error_median);
    let p = poses(&m.robot, 20, 3);
    assert_eq!(back.predict_poses(&p, 4, 1).unwrap(), m.predict_poses(&p, 4, 1).unwrap());
    // Tensors of a pass in a file whose config has none.
    let mut foreign = m.clone();
    foreign.config.correct_hidden.clear();
    foreign.config.correct_epochs = 0;
    match from_bytes(&to_bytes(&foreign).unwrap()) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("correct_hidden"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // A pass of other widths than the config's.
    let mut wider = m.clone();
    wider.config.correct_hidden = vec![9];
    match from_bytes(&to_bytes(&wider).unwrap()) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("corrector"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // A model file whose history records a fitted pass but which lost its tensors.
    let stripped = IkModel { corrector: None, ..m.clone() };
    match from_bytes(&to_bytes(&stripped).unwrap()) {
        Err(Error::File { reason, .. }) => assert!(reason.contains("no corrector tensors"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // A checkpoint holds no pass (one is fitted after the last checkpoint): not an error.
    let state = TrainState::new(&stripped.config);
    let path = crate::gan::testing::tmp("stripped_pass.ckpt");
    save(&stripped, Some(&state), &path).unwrap();
    assert!(load(&path).unwrap().0.corrector.is_none());
}

#[test]
fn the_fit_is_the_same_on_one_and_two_threads() {
    let ds = Dataset::generate(&preset("panda").unwrap(), 600, 43, true).unwrap();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| {
            let mut m = panda(8, 2);
            fit_correction(&mut m, &ds).unwrap();
            m
        })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.corrector.unwrap().params(), b.corrector.unwrap().params());
    assert_eq!(a.history.correct_val_error_median, b.history.correct_val_error_median);
}

#[test]
fn a_finished_run_fits_the_pass_and_a_stopped_one_does_not() {
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 400, 44, true).unwrap();
    let cfg = tiny_pose_cfg(2);
    let m = train(&robot, &ds, &cfg, &mut |_| true).unwrap();
    assert!(m.corrector.is_some());
    assert_eq!(m.history.correct_val_error_median.len(), 3);
    let stopped = train(&robot, &ds, &cfg, &mut |_| false).unwrap();
    assert!(stopped.corrector.is_none() && stopped.history.correct_val_error_median.is_empty());
    // Fitting needs the config's fields.
    let mut plain =
        IkModel::new(&robot, &TrainConfig { correct_hidden: vec![], correct_epochs: 0, ..cfg }).unwrap();
    match fit_correction(&mut plain, &ds) {
        Err(Error::Config { key, .. }) => assert_eq!(key, "correct_epochs"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn pass_configs_are_checked_naming_the_key() {
    let pose = TrainConfig {
        target: Target::Pose,
        correct_hidden: vec![8],
        correct_epochs: 2,
        ..TrainConfig::default()
    };
    assert!(pose.validate().is_ok());
    for (bad, key) in [
        (TrainConfig { correct_epochs: 0, ..pose.clone() }, "correct_epochs"),
        (TrainConfig { correct_hidden: vec![], ..pose.clone() }, "correct_hidden"),
        (TrainConfig { correct_hidden: vec![8, 0], ..pose.clone() }, "correct_hidden"),
        (TrainConfig { target: Target::Position, ..pose.clone() }, "correct_hidden"),
        (TrainConfig { correct_lr: f64::NAN, ..pose.clone() }, "correct_lr"),
        (TrainConfig { correct_lr: 0.0, ..pose.clone() }, "correct_lr"),
        (TrainConfig { correct_lr_decay: 0.0, ..pose.clone() }, "correct_lr_decay"),
        (TrainConfig { correct_lr_decay: 1.5, ..pose.clone() }, "correct_lr_decay"),
        (TrainConfig { correct_margin: -0.001, ..pose.clone() }, "correct_margin"),
        (TrainConfig { correct_margin: f64::INFINITY, ..pose.clone() }, "correct_margin"),
    ] {
        match bad.validate() {
            Err(Error::Config { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
    match (TrainConfig { correct_epochs: usize::MAX, ..pose }).validate() {
        Err(e) => assert!(e.to_string().contains("correct_epochs"), "{e}"),
        Ok(()) => panic!("accepted usize::MAX epochs"),
    }
}

#[test]
fn the_fit_works_with_three_rotation_columns_and_without_a_validation_split() {
    // rot_columns = 3: the generator reads 12 conditioning columns, the pass its 9.
    // val_fraction = 0: the fit's curve is of training targets (finite, not NaN).
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 203, 45, true).unwrap();
    let cfg = TrainConfig { rot_columns: 3, val_fraction: 0.0, ..tiny_pose_cfg(2) };
    let mut m = IkModel::new(&robot, &cfg).unwrap();
    fit_correction(&mut m, &ds).unwrap();
    let curve = &m.history.correct_val_error_median;
    assert_eq!(curve.len(), 3);
    assert!(curve.iter().all(|v| v.is_finite()), "{curve:?}");
    let p = poses(&robot, 5, 46);
    assert_eq!(m.predict_poses(&p, cfg.codes, 1).unwrap().len(), 5 * cfg.codes * robot.dof());
}

#[test]
fn a_pass_too_large_for_the_memory_budget_is_refused_by_the_config() {
    let cfg = TrainConfig {
        target: Target::Pose,
        correct_hidden: vec![crate::limits::MAX_HIDDEN_WIDTH; 64],
        correct_epochs: 1,
        ..TrainConfig::default()
    };
    match cfg.validate() {
        Err(e @ Error::Resource { .. }) => assert!(e.to_string().contains("correct_hidden"), "{e}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn training_on_drops_a_pass_fitted_to_the_generator_before() {
    let robot = preset("panda").unwrap();
    let ds = Dataset::generate(&robot, 300, 47, true).unwrap();
    let cfg = tiny_pose_cfg(1);
    let mut m = IkModel::new(&robot, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    train_from(&mut m, &mut state, &ds, 1, &mut |_| true).unwrap();
    fit_correction(&mut m, &ds).unwrap();
    assert!(m.corrector.is_some());
    // No epoch to run: the pass stays.
    train_from(&mut m, &mut state, &ds, 1, &mut |_| true).unwrap();
    assert!(m.corrector.is_some());
    train_from(&mut m, &mut state, &ds, 2, &mut |_| true).unwrap();
    assert!(m.corrector.is_none(), "a pass fitted to the old generator was kept");
    assert!(m.history.correct_val_error_median.is_empty() && m.history.correct_loss.is_empty());
    // Saved and loaded as a model file: no pass, and none claimed.
    let path = crate::gan::testing::tmp("retrained_pass.safetensors");
    save(&m, None, &path).unwrap();
    assert!(load(&path).unwrap().0.corrector.is_none());
}
