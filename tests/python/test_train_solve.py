import threading

import numpy as np
import pytest

import ganpso_rs as gp


@pytest.fixture(scope="module")
def setup():
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 4000, seed=0)
    cfg = gp.TrainConfig(epochs=20, seed=0)
    model = gp.train(robot, ds, cfg, progress=False)
    test = gp.generate_dataset(robot, 200, seed=99)
    return robot, ds, cfg, model, test


def test_config_defaults_and_errors():
    c = gp.TrainConfig()
    assert c.epochs == 5000 and c.batch_size == 64 and c.hidden == [64, 64, 64]
    assert c.mode == "gan-pso" and c.leaky_slope == 0.1 and c.pso.particles == 50
    assert c.pso.c_p == 0.5 and c.pso.c_g == 0.9
    assert gp.TrainConfig(mode="gan").mode == "gan"
    assert gp.TrainConfig(pso=gp.PsoConfig(particles=100)).pso.particles == 100
    assert c.replace(epochs=3).epochs == 3 and c.epochs == 5000
    with pytest.raises(gp.ConfigError, match='"epoch"'):
        gp.TrainConfig(epoch=3)
    with pytest.raises(gp.ConfigError, match='"epochs"'):
        gp.TrainConfig(epochs="many")
    with pytest.raises(gp.ConfigError, match="epochs"):
        gp.TrainConfig(epochs=0)
    with pytest.raises(gp.ConfigError, match="hidden"):
        gp.TrainConfig(hidden=[64, 0])
    with pytest.raises(gp.ConfigError, match="mode"):
        gp.TrainConfig(mode="wgan")
    with pytest.raises(gp.InvalidValueError, match="particles"):
        gp.PsoConfig(particles=0)
    assert isinstance(c.to_dict(), dict)


def test_training_history_and_accuracy(setup):
    robot, ds, cfg, model, test = setup
    h = model.history
    assert set(h) >= {"d_loss", "g_loss", "val_error", "time"}
    assert all(len(v) == 20 for v in h.values())
    assert h["val_error"][-1] < 0.5 * h["val_error"][0]
    q = model.predict(test.x, n_samples=4, seed=1)
    assert q.shape == (200, 4, 3)
    assert model.predict(test.x[0], n_samples=2).shape == (2, 3)
    np.testing.assert_array_equal(q, model.predict(test.x, n_samples=4, seed=1))
    lim = robot.joint_limits
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])


def test_solve_contract(setup):
    robot, ds, cfg, model, test = setup
    sol = model.solve(test.x, n_solutions=8)
    assert sol.q.shape == (200, 8, 3) and sol.position_error.shape == (200, 8)
    assert sol.valid.dtype == np.bool_ and sol.reachable.all()
    v = sol.valid
    assert np.all(sol.position_error[v] <= 1e-6)
    assert not robot.in_collision(sol.q[v]).any()
    assert np.isnan(sol.q[~v]).all()
    assert gp.branch_coverage(robot, test.x, sol.q) > 0.25
    one = model.solve(test.x[0], n_solutions=1)
    assert one.q.shape == (1, 3) and one.reachable
    far = model.solve([[1.0, 0.0, 0.0]])
    assert not far.reachable[0] and np.isnan(far.q).all()
    with pytest.raises(gp.InvalidValueError):
        model.solve([np.nan, 0.0, 0.0])
    with pytest.raises(gp.InvalidValueError, match="refine"):
        model.solve(test.x, refine="magic")
    with pytest.raises(gp.ShapeError):
        model.solve(np.zeros((3, 2)))
    raw = model.solve(test.x, refine="none")
    assert raw.position_error[~np.isnan(raw.position_error)].min() > 0


def test_an_empty_batch_solves_to_empty_arrays_like_predict(setup):
    model = setup[3]
    sol = model.solve(np.zeros((0, 3)), n_solutions=4)
    assert sol.q.shape == (0, 4, 3) and sol.position_error.shape == (0, 4)
    assert sol.reachable.shape == (0,) and sol.valid.shape == (0, 4)
    assert model.predict(np.zeros((0, 3))).shape[0] == 0
    # The options and the target kind are still checked.
    with pytest.raises(gp.InvalidValueError, match="tol"):
        model.solve(np.zeros((0, 3)), tol=-1.0)
    with pytest.raises(gp.GanpsoError, match="target"):
        model.solve(np.zeros((0, 7)))
    panda = gp.IkModel.pretrained("panda")
    sol = panda.solve(np.zeros((0, 4, 4)), n_solutions=2)
    assert sol.q.shape == (0, 2, 7) and sol.orientation_error.shape == (0, 2)


def test_save_load_round_trip(setup, tmp_path):
    robot, ds, cfg, model, test = setup
    p = tmp_path / "m.safetensors"
    model.save(p)
    back = gp.IkModel.load(p)
    np.testing.assert_array_equal(back.predict(test.x, 3, seed=5), model.predict(test.x, 3, seed=5))
    np.testing.assert_array_equal(back.history["val_error"], model.history["val_error"])
    assert back.config == model.config and back.robot.name == "paper-arm"
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(p.read_bytes()[:200])
    with pytest.raises(gp.ModelFileError, match="bad.safetensors"):
        gp.IkModel.load(bad)
    with pytest.raises(gp.GanpsoIOError):
        gp.IkModel.load(tmp_path / "none.safetensors")


def test_train_validation_and_callback(setup):
    robot, ds, cfg, model, test = setup
    with pytest.raises(gp.InvalidValueError, match="paper-arm"):
        gp.train(gp.Robot.preset("panda"), ds, gp.TrainConfig(epochs=1), progress=False)
    seen = []
    m = gp.train(robot, ds, gp.TrainConfig(epochs=10, mode="gan"), progress=False,
                 callback=lambda r: seen.append(r["epoch"]) or r["epoch"] < 3)
    assert seen == [1, 2, 3] and len(m.history["val_error"]) == 3

    def boom(r):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        gp.train(robot, ds, gp.TrainConfig(epochs=3, mode="gan"), progress=False, callback=boom)


def test_same_seed_same_model_and_gil_released(setup):
    robot, ds, cfg, model, test = setup
    small = gp.Dataset(robot, ds.q[:800], ds.x[:800])
    c = gp.TrainConfig(epochs=3, seed=4)
    out = []
    ts = [threading.Thread(target=lambda: out.append(gp.train(robot, small, c, progress=False))) for _ in range(2)]
    [t.start() for t in ts]
    [t.join() for t in ts]
    np.testing.assert_array_equal(out[0].predict(test.x, 2), out[1].predict(test.x, 2))


def test_pso_minimize():
    r = gp.pso_minimize("sphere", np.tile([-5.12, 5.12], (10, 1)), particles=50, iterations=1000)
    assert r["cost"] < 1e-8 and r["x"].shape == (10,)
    assert np.all(np.diff(r["history"]) <= 0)
    r = gp.pso_minimize(lambda X: ((X - 1.0) ** 2).sum(axis=1), ([-5, -5, -5], [5, 5, 5]), seed=3)
    np.testing.assert_allclose(r["x"], 1.0, atol=1e-3)
    a = gp.pso_minimize("rastrigin", np.tile([-5.12, 5.12], (2, 1)), seed=1)
    b = gp.pso_minimize("rastrigin", np.tile([-5.12, 5.12], (2, 1)), seed=1)
    np.testing.assert_array_equal(a["x"], b["x"])
    with pytest.raises(gp.InvalidValueError):
        gp.pso_minimize("sphere", np.zeros((0, 2)))
    with pytest.raises(gp.InvalidValueError, match="lower"):
        gp.pso_minimize("sphere", [[1.0, -1.0]])
    with pytest.raises(gp.InvalidValueError):
        gp.pso_minimize("sphere", [[np.nan, 1.0]])
    with pytest.raises(gp.InvalidValueError, match="sphere"):
        gp.pso_minimize("spherical", [[-1.0, 1.0]])

    def bad(X):
        raise ZeroDivisionError("objective failed")

    with pytest.raises(ZeroDivisionError, match="objective failed"):
        gp.pso_minimize(bad, [[-1.0, 1.0]])
    with pytest.raises(gp.ShapeError, match="objective result"):
        gp.pso_minimize(lambda X: X, [[-1.0, 1.0], [-1.0, 1.0]])


def test_trajectory_line(setup):
    robot, ds, cfg, model, test = setup
    T = 100
    s = np.linspace(0, 1, T)
    path = np.stack([np.full(T, 0.08), -0.05 + 0.1 * s, np.full(T, 0.08)], axis=1)
    tr = model.trajectory(path, dt=0.02)
    assert tr["q"].shape == (T, 3) and tr["qdot"].shape == (T, 3)
    assert tr["switches"] == [] and tr["max_step"] <= 0.2
    assert tr["position_error"].max() <= 1e-6
    assert not robot.in_collision(tr["q"]).any()
    steps = np.abs(np.angle(np.exp(1j * np.diff(tr["q"], axis=0)))).max()
    assert steps <= 0.2
    # qdot from eq. 24 reproduces the path velocity: J(q) qdot ≈ dx/dt.
    J = robot.jacobian(tr["q"])[:, :3]
    v = np.einsum("tij,tj->ti", J, tr["qdot"])
    np.testing.assert_allclose(v[1:-1], (path[2:] - path[:-2]) / (2 * 0.02), atol=1e-6)
    with pytest.raises(gp.ShapeError):
        model.trajectory(np.zeros((5, 2)))
    with pytest.raises(gp.InvalidValueError):
        model.trajectory(path, dt=0.0)


def test_tuner_algorithm2():
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 1000, seed=2)
    cfg = gp.TrainConfig(mode="gan", val_samples=100)
    r = gp.tune(robot, ds, cfg, particles=3, iterations=1, epochs=2, seed=1)
    assert set(r["best"]) == {"lr", "width", "val_error"}
    assert len(r["trials"]) == 6
    assert r["best"]["val_error"] == min(t["val_error"] for t in r["trials"])
    assert 1e-4 <= r["best"]["lr"] <= 1e-2 and r["best"]["width"] in {16, 32, 64, 128, 256}
    with pytest.raises(gp.ConfigError, match="lr_min"):
        gp.tune(robot, ds, cfg, lr_min=0.1, lr_max=0.01)


def test_expert_phase_trains_one_network_per_code(setup, tmp_path):
    robot, ds, _, _, test = setup
    # The last 2 of 4 epochs: one generator network per code, each begun as a copy.
    cfg = gp.TrainConfig(epochs=4, seed=0, mode="gan", expert_epochs=2)
    model = gp.train(robot, ds, cfg, progress=False)
    assert model.config.expert_epochs == 2 and gp.TrainConfig().expert_epochs == 0
    path = tmp_path / "experts.safetensors"
    model.save(path)
    back = gp.IkModel.load(path)
    np.testing.assert_array_equal(back.predict(test.x, n_samples=8, seed=3), model.predict(test.x, n_samples=8, seed=3))
    sols = back.solve(test.x[:5], n_solutions=4)
    assert sols.valid.any(axis=-1).all() and not (sols.valid & sols.collision).any()
    # Without the phase the same seed gives another generator.
    plain = gp.train(robot, ds, cfg.replace(expert_epochs=0), progress=False)
    assert not np.array_equal(plain.predict(test.x, n_samples=8, seed=3), model.predict(test.x, n_samples=8, seed=3))
    with pytest.raises(gp.ConfigError, match="expert_epochs"):
        gp.TrainConfig(codes=1, wta_weight=0.0, expert_epochs=1)
    with pytest.raises(gp.ConfigError, match="expert_epochs"):
        gp.TrainConfig(epochs=3, expert_epochs=4)


def test_wta_free_epochs_lift_the_pull_for_the_last_fine_tuning_epochs(setup):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=4, seed=0, mode="gan", finetune_epochs=2, finetune_wta_weight=0.5)
    free = cfg.replace(wta_free_epochs=1)
    assert free.wta_free_epochs == 1 and gp.TrainConfig().wta_free_epochs == 0
    a = gp.train(robot, ds, cfg, progress=False).predict(test.x, n_samples=4, seed=3)
    b = gp.train(robot, ds, free, progress=False).predict(test.x, n_samples=4, seed=3)
    assert not np.array_equal(a, b), "the last epoch trains without the pull"
    with pytest.raises(gp.ConfigError, match="wta_free_epochs"):
        cfg.replace(wta_free_epochs=3)


def test_limit_weight_is_a_keyword_with_a_default_and_a_check(setup):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=2, seed=0, mode="gan")
    assert gp.TrainConfig().limit_weight == 0.0 and cfg.replace(limit_weight=1.5).limit_weight == 1.5
    a = gp.train(robot, ds, cfg, progress=False)
    b = gp.train(robot, ds, cfg.replace(limit_weight=50.0), progress=False)
    assert b.config.limit_weight == 50.0
    assert not np.array_equal(a.predict(test.x, n_samples=4, seed=3), b.predict(test.x, n_samples=4, seed=3))
    with pytest.raises(gp.ConfigError, match="limit_weight"):
        cfg.replace(limit_weight=-1.0)


def test_late_collision_weight_is_a_keyword_with_a_default_and_a_check(setup):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=2, seed=0, mode="gan", collision_weight=1.0, collision_margin=1.0)
    assert gp.TrainConfig().late_collision_epochs == 0 and gp.TrainConfig().late_collision_weight == 0.0
    a = gp.train(robot, ds, cfg, progress=False)
    late = cfg.replace(late_collision_epochs=1, late_collision_weight=500.0)
    b = gp.train(robot, ds, late, progress=False)
    assert (b.config.late_collision_epochs, b.config.late_collision_weight) == (1, 500.0)
    assert not np.array_equal(a.predict(test.x, n_samples=4, seed=3), b.predict(test.x, n_samples=4, seed=3))
    with pytest.raises(gp.ConfigError, match="late_collision_epochs"):
        cfg.replace(late_collision_epochs=3)
    with pytest.raises(gp.ConfigError, match="late_collision_weight"):
        cfg.replace(late_collision_weight=-1.0)


def test_generator_activation_is_a_keyword_saved_with_the_model(setup, tmp_path):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=2, seed=0, mode="gan")
    assert cfg.generator_activation == "leaky_relu"
    a = gp.train(robot, ds, cfg, progress=False)
    b = gp.train(robot, ds, cfg.replace(generator_activation="tanh"), progress=False)
    assert b.config.generator_activation == "tanh"
    pa, pb = a.predict(test.x, n_samples=4, seed=3), b.predict(test.x, n_samples=4, seed=3)
    assert np.isfinite(pb).all() and not np.array_equal(pa, pb)
    b.save(str(tmp_path / "tanh.safetensors"))
    back = gp.IkModel.load(str(tmp_path / "tanh.safetensors"))
    assert back.config.generator_activation == "tanh"
    assert np.array_equal(back.predict(test.x, n_samples=4, seed=3), pb)
    with pytest.raises(gp.ConfigError, match="generator_activation.*leaky_relu"):
        cfg.replace(generator_activation="relu")


def test_anneal_epochs_ramp_the_last_epochs_down(setup):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=4, seed=0, mode="gan", finetune_epochs=2)
    ramp = cfg.replace(anneal_epochs=2)
    assert ramp.anneal_epochs == 2 and gp.TrainConfig().anneal_epochs == 0
    a = gp.train(robot, ds, cfg, progress=False)
    b = gp.train(robot, ds, ramp, progress=False)
    assert b.config.anneal_epochs == 2
    assert not np.array_equal(a.predict(test.x, n_samples=4, seed=3), b.predict(test.x, n_samples=4, seed=3))
    with pytest.raises(gp.ConfigError, match="anneal_epochs"):
        cfg.replace(anneal_epochs=5)


def test_order_codes_renumbers_the_codes_best_first(setup, tmp_path):
    robot, ds, _, _, test = setup
    cfg = gp.TrainConfig(epochs=4, seed=0, mode="gan", expert_epochs=2)
    assert gp.TrainConfig().order_codes is False
    plain = gp.train(robot, ds, cfg, progress=False)
    ordered = gp.train(robot, ds, cfg.replace(order_codes=True), progress=False)
    assert plain.code_order == [] and plain.code_error_median.shape == (0,)
    order, med = ordered.code_order, ordered.code_error_median
    assert sorted(order) == list(range(cfg.codes)) and med.shape == (cfg.codes,)
    assert (np.diff(med) >= 0).all() and np.isfinite(med).all()
    # The same weights, renumbered: the training history is the plain run's.
    np.testing.assert_array_equal(ordered.history["val_error"], plain.history["val_error"])
    path = tmp_path / "ordered.safetensors"
    ordered.save(path)
    back = gp.IkModel.load(path)
    assert back.code_order == order and back.config.order_codes
    np.testing.assert_array_equal(back.code_error_median, med)
    np.testing.assert_array_equal(back.predict(test.x, n_samples=8, seed=3), ordered.predict(test.x, n_samples=8, seed=3))
    # Ordering a model trained without it gives the model trained with it.
    late = plain.with_codes_ordered()
    assert plain.code_order == [] and late.code_order == order
    np.testing.assert_array_equal(late.predict(test.x, n_samples=8, seed=3), ordered.predict(test.x, n_samples=8, seed=3))
    one = gp.train(robot, ds, gp.TrainConfig(epochs=1, seed=0, mode="gan", codes=0, wta_weight=0.0), progress=False)
    with pytest.raises(gp.InvalidValueError, match="codes"):
        one.with_codes_ordered()
    with pytest.raises(gp.ConfigError, match="order_codes"):
        gp.TrainConfig(codes=1, wta_weight=0.0, order_codes=True)
