"""Issue 14: resource bounds, geometry range, checksums, honest numbers, pickling,
cancellation. Every risky call runs in a subprocess, so an abort or a panic is a test
failure instead of a lost test run."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import ganpso_rs as gp

PRELUDE = """
import sys, numpy as np, ganpso_rs as gp
r = gp.Robot.preset("paper-arm")
x = np.array([[0.2, 0.1, 0.3]])
"""


def isolated(code, timeout=60, **kw):
    """Runs `code` (after PRELUDE) in a fresh interpreter; returns the completed process."""
    src = PRELUDE + textwrap.dedent(code)
    return subprocess.run(
        [sys.executable, "-c", src], capture_output=True, text=True, timeout=timeout, **kw
    )


def expect_error(call, cls="ResourceLimitError", model=None, timeout=60):
    """`call` raises gp.<cls> (and nothing worse) in a subprocess, within `timeout` s."""
    load = f"m = gp.IkModel.load({str(model)!r})\n" if model else ""
    code = f"""
{load}try:
    {call}
except gp.{cls} as e:
    print("TYPED", type(e).__name__, e)
    sys.exit(0)
print("NO ERROR")
sys.exit(3)
"""
    p = isolated(code, timeout=timeout)
    assert p.returncode == 0 and "TYPED" in p.stdout, (call, p.returncode, p.stdout, p.stderr[-2000:])
    return p.stdout


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 600, seed=0)
    m = gp.train(robot, ds, gp.TrainConfig(epochs=1, hidden=[16, 16], seed=0), progress=False)
    p = tmp_path_factory.mktemp("hard") / "m.safetensors"
    m.save(p)
    return p


@pytest.mark.parametrize(
    "call",
    [
        "gp.generate_dataset(r, 2**62)",
        "gp.generate_dataset(r, 10**12)",
        "gp.TrainConfig(hidden=[10**9])",
        "gp.TrainConfig(noise_dim=10**9)",
        "gp.TrainConfig(hidden=[64] * 1000)",
        "gp.tune_bounds(width_min=2**20, width_max=2**20)",
        "gp.PsoConfig(particles=10**9)",
        "gp.pso_minimize('sphere', ([-1, -1], [1, 1]), iterations=10**9)",
        "gp.pso_minimize('sphere', ([-1, -1], [1, 1]), particles=10**9)",
    ],
)
def test_oversized_requests_are_typed_errors(call):
    expect_error(call, cls="InvalidValueError")


@pytest.mark.parametrize(
    "call",
    [
        "m.predict(x, n_samples=10**9)",
        "m.predict(x, n_samples=2**62)",
        "m.solve(x, n_solutions=10**9)",
        "m.solve(x, n_solutions=2**62)",
        "m.solve(x, candidates=10**9)",
        "m.solve(x, explore=10**9)",
    ],
)
def test_oversized_model_requests_are_resource_errors(call, model_file):
    out = expect_error(call, model=model_file)
    assert "limit" in out or "would need" in out


def test_pso_in_train_config_is_bounded():
    expect_error('gp.TrainConfig(pso={"particles": 10**9})', cls="InvalidValueError")
    expect_error('gp.TrainConfig(pso={"iterations": 10**9})', cls="InvalidValueError")


def test_memory_budget_is_settable_and_named_in_the_error():
    old = gp.memory_budget()
    try:
        gp.set_memory_budget(1000)
        robot = gp.Robot.preset("paper-arm")
        with pytest.raises(gp.ResourceLimitError, match="would need"):
            gp.generate_dataset(robot, 100)
    finally:
        gp.set_memory_budget(old)
    with pytest.raises(gp.InvalidValueError):
        gp.set_memory_budget(0)


def test_memory_budget_from_environment():
    import os

    env = dict(os.environ, GANPSO_MEMORY_BUDGET="12345")
    p = subprocess.run(
        [sys.executable, "-c", "import ganpso_rs as gp; print(gp.memory_budget())"],
        capture_output=True, text=True, env=env, timeout=60,
    )
    assert p.stdout.strip() == "12345", p.stderr


@pytest.mark.parametrize(
    "call",
    [
        "r.add_box([0.1, 0, 0.05], [1e300] * 3); r.clearance(np.zeros(3))",
        "r.add_box([0.1, 0, 0.05], [2e5] * 3)",
        "r.add_sphere([1e300, 0, 0], 0.01)",
        "r.add_sphere([0, 0, 0], -1.0)",
        "r.add_capsule([0, 0, 0], [1e7, 0, 0], 0.1)",
        "gp.Robot.from_dh(np.zeros((3, 4)))",
        "gp.Robot.from_dh([[0, 0, 1e300, 0]])",
        "gp.Robot.from_dh([[0, 0, 1, 0]], joint_limits=[[-1e308, 1e308]])",
    ],
)
def test_geometry_outside_the_range_is_a_value_error(call):
    expect_error(call, cls="InvalidValueError")


def test_unpickled_robot_takes_the_same_checks():
    r = gp.Robot.preset("paper-arm")
    r.add_box([0.3, 0, 0.05], [0.1, 0.1, 0.1])
    fn, (state,) = r.__reduce__()
    assert fn(state).clearance(np.zeros(3)) == r.clearance(np.zeros(3))
    for good, bad in [("[0.1,0.1,0.1]", "[1e300,0.1,0.1]"), ("[0.1,0.1,0.1]", "[-0.1,0.1,0.1]")]:
        assert good in state
        with pytest.raises(gp.InvalidValueError):
            fn(state.replace(good, bad, 1))


def test_flipped_generator_weight_is_a_model_file_error_naming_the_tensor(model_file, tmp_path):
    import json
    import struct

    raw = model_file.read_bytes()
    (hlen,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + hlen])
    assert "crc32" in header["__metadata__"]
    name = next(k for k in header if k.startswith("generator."))
    start = 8 + hlen + header[name]["data_offsets"][0]
    bad = bytearray(raw)
    bad[start + 1] ^= 0x01
    p = tmp_path / "flipped.safetensors"
    p.write_bytes(bytes(bad))
    out = expect_error(f"gp.IkModel.load({str(p)!r})", cls="ModelFileError")
    assert name in out and "checksum" in out


def test_complex_with_imaginary_part_is_rejected_and_real_complex_accepted():
    r = gp.Robot.preset("paper-arm")
    q = np.array([0.3, 0.5, -0.4])
    with pytest.raises(gp.InvalidValueError, match="imaginary"):
        r.fk(np.array([0.3 + 1j, 0.5, -0.4]))
    np.testing.assert_array_equal(r.fk(q.astype(complex)), r.fk(q))


def test_pso_init_of_the_wrong_shape_is_a_shape_error():
    with pytest.raises(gp.ShapeError):
        gp.pso_minimize("sphere", ([-1, -1], [1, 1]), init=np.zeros((2, 1)))
    res = gp.pso_minimize("sphere", ([-1, -1], [1, 1]), init=np.zeros((1, 2)), iterations=3)
    assert res is not None


def test_ik_model_pickles_and_deep_copies(model_file):
    import copy
    import pickle

    m = gp.IkModel.load(model_file)
    x = np.array([[0.08, 0.02, 0.06]])
    want = m.predict(x, n_samples=4, seed=1)
    for other in (pickle.loads(pickle.dumps(m)), copy.deepcopy(m), copy.copy(m)):
        np.testing.assert_array_equal(other.predict(x, n_samples=4, seed=1), want)
        assert other.history["val_error"].tolist() == m.history["val_error"].tolist()


@pytest.mark.parametrize(
    "kw, term",
    [
        (dict(lr=1e308), "loss term"),
        (dict(wta_weight=1e308), 'loss term "winner_takes_all"'),
        (dict(pull_weight=1e308), 'loss term "pull_to_refined"'),
        (dict(adv_weight=1e308), "discriminator loss"),
    ],
)
def test_diverging_training_is_a_convergence_error_naming_epoch_and_term(kw, term):
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 400, seed=0)
    with pytest.raises(gp.ConvergenceError, match="epoch 1") as e:
        gp.train(r, ds, gp.TrainConfig(epochs=3, hidden=[16, 16], seed=0, **kw), progress=False)
    assert term in str(e.value)
    assert isinstance(e.value, gp.GanpsoError)


def test_training_on_data_scaled_1e300_is_a_convergence_error():
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 400, seed=0)
    huge = gp.Dataset(r, ds.q, ds.x * 1e300)
    with pytest.raises(gp.ConvergenceError, match="diverged at epoch 1"):
        gp.train(r, huge, gp.TrainConfig(epochs=3, hidden=[16, 16], seed=0), progress=False)


@pytest.mark.parametrize(
    "call",
    [
        "gp.generate_dataset(r, -1)",
        "gp.generate_dataset(r, 10, seed=-1)",
        "gp.generate_dataset(r, 10, seed=2**64)",
        "gp.evaluate(m, n=-5)",
        "m.predict(x, n_samples=-1)",
        "m.predict(x, seed=-3)",
        "m.solve(x, n_solutions=-1)",
        "m.solve(x, explore=-1)",
        "gp.pso_minimize('sphere', ([-1, -1], [1, 1]), particles=-1)",
        "gp.Swarm(([-1.0], [1.0]), swarm_index=-1)",
        "gp.tune(r, gp.generate_dataset(r, 50), particles=-2)",
    ],
)
def test_negative_or_huge_counts_and_seeds_are_invalid_value_errors(call, model_file):
    out = expect_error(call, cls="InvalidValueError", model=model_file)
    # (a PsoConfig keyword is a ConfigError, an InvalidValueError, naming the field)
    assert any(w in out for w in ("must be >= 0", "too large", "integer `-")), out


def test_wrong_type_of_count_stays_a_type_error():
    with pytest.raises(TypeError):
        gp.generate_dataset(gp.Robot.preset("paper-arm"), "ten")


@pytest.mark.parametrize(
    "make",
    [
        lambda: gp.TrainConfig(lr=-1.0),
        lambda: gp.TrainConfig(epochs=0),
        lambda: gp.PsoConfig(particles=0),
        lambda: gp.PsoConfig(inertia=-1.0),
        lambda: gp.TrainConfig(pso={"particles": 0}),
        lambda: gp.pso_minimize("sphere", ([-1.0], [1.0]), inertia=-1.0),
    ],
)
def test_a_bad_config_field_is_a_config_error_in_every_config(make):
    # The rule (errors.py): a bad field of TrainConfig / PsoConfig (also given as keywords)
    # is ConfigError; a bad function or method argument (solve options, counts) is
    # InvalidValueError; ConfigError is an InvalidValueError.
    with pytest.raises(gp.ConfigError):
        make()


def test_bad_solve_options_are_invalid_value_errors_not_config_errors(model_file):
    m = gp.IkModel.load(model_file)
    for kw in (dict(tol=-1.0), dict(distinct=float("nan")), dict(n_solutions=0)):
        with pytest.raises(gp.InvalidValueError) as e:
            m.solve(np.array([0.05, 0.05, 0.05]), **kw)
        assert not isinstance(e.value, gp.ConfigError), kw


def test_nan_in_config_kwargs_names_the_field():
    with pytest.raises(gp.ConfigError, match='"lr": must be finite, got NaN'):
        gp.TrainConfig(lr=float("nan"))
    with pytest.raises(gp.ConfigError, match='"inertia": must be finite'):
        gp.PsoConfig(inertia=float("inf"))
    with pytest.raises(gp.ConfigError, match='"hidden"'):
        gp.TrainConfig(hidden=[16, float("nan")])


def test_huge_integer_in_config_kwargs_says_too_large():
    with pytest.raises(gp.ConfigError, match='"epochs": 1000000000000000000000000000000 is too large'):
        gp.TrainConfig(epochs=10**30)
    with pytest.raises(gp.ConfigError, match="too large"):
        gp.PsoConfig(seed=2**64)
    gp.PsoConfig(seed=2**64 - 1)  # the largest seed is fine
    gp.TrainConfig(lr=1e30 * 1e-33)  # floats are not integers


def test_joint_velocities_shape_mismatch_message_names_the_shapes():
    r = gp.Robot.preset("paper-arm")
    with pytest.raises(gp.ShapeError, match=r"expected shape \(3,\) like q, got \[1, 3\]"):
        r.joint_velocities(np.zeros(3), np.zeros((1, 3)))
    with pytest.raises(gp.ShapeError, match=r"\(2, 3\) like q, got \[3, 3\]"):
        r.joint_velocities(np.zeros((2, 3)), np.zeros((3, 3)))


def test_metric_helpers_validate_their_inputs():
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 10, seed=0)
    with pytest.raises(gp.ShapeError):
        gp.centroid_gap(r, ds.x[:5], ds.q[:2])
    with pytest.raises(gp.InvalidValueError, match="every row is NaN"):
        gp.centroid_gap(r, ds.x[:2], np.full((2, 3), np.nan))
    assert gp.centroid_gap(r, ds.x, ds.q) < 1e-12
    with pytest.raises(gp.InvalidValueError, match="entry 0 is NaN"):
        gp.error_stats([float("nan"), 1.0])
    with pytest.raises(gp.InvalidValueError, match="entry 1 is inf"):
        gp.error_stats([1.0, float("inf")])
    with pytest.raises(gp.InvalidValueError, match="entry 0 is -1"):
        gp.error_stats([-1.0])
    assert gp.error_stats([float("nan"), 1.0], skip_nan=True)["count"] == 1
    with pytest.raises(gp.InvalidValueError, match="reach"):
        gp.grmse_percent([1.0, 2.0], 0.0)
    with pytest.raises(gp.InvalidValueError, match="reach"):
        gp.grmse_percent([1.0], float("nan"))
    assert gp.grmse_percent([0.003, 0.004], 0.15) == pytest.approx(100 * np.sqrt(12.5e-6) / 0.15)


def test_a_wrong_callback_is_rejected_before_the_first_epoch():
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 20_000, seed=0)  # one epoch takes seconds
    t = __import__("time").perf_counter()
    with pytest.raises(gp.InvalidValueError, match="callback.*got int"):
        gp.train(r, ds, gp.TrainConfig(epochs=5, seed=0), progress=False, callback=3)
    assert __import__("time").perf_counter() - t < 0.5


def test_sweep_reports_bad_trial_names_per_row(tmp_path):
    from ganpso_rs.sweep import sweep

    cfgs = [{"name": "a/b", "epochs": 1}, {"name": "..", "epochs": 1},
            {"name": "ok", "epochs": 1, "mode": "gan", "hidden": [8]}]
    rows = sweep(cfgs, str(tmp_path), n_data=300, n_test=20, progress=False)
    by = {r["name"]: r for r in rows}
    assert by["a/b"]["status"] == "invalid" and "bad trial name" in by["a/b"]["error"]
    assert by[".."]["status"] == "invalid"
    assert by["ok"]["status"] == "done"
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["ok"]


def test_sweep_out_dir_that_is_a_file_or_read_only_is_a_typed_error(tmp_path):
    from ganpso_rs.sweep import sweep

    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(gp.GanpsoIOError, match="out_dir"):
        sweep([{"epochs": 1}], str(f), progress=False)
    with pytest.raises(gp.GanpsoIOError, match="out_dir"):
        sweep([{"epochs": 1}], str(f / "sub"), progress=False)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if __import__("os").access(ro, __import__("os").W_OK):
            pytest.skip("running as root: a read-only directory is writable")
        with pytest.raises(gp.GanpsoIOError, match="out_dir"):
            sweep([{"epochs": 1}], str(ro), progress=False)
    finally:
        ro.chmod(0o700)


def test_sweep_reruns_a_trial_whose_metrics_json_is_truncated(tmp_path):
    import json

    from ganpso_rs.sweep import sweep

    cfg = [{"name": "t", "epochs": 1, "mode": "gan", "hidden": [8]}]
    first = sweep(cfg, str(tmp_path), n_data=300, n_test=20, progress=False)
    metrics = tmp_path / "t" / "metrics.json"
    metrics.write_text(metrics.read_text()[:25])  # a crash mid-write of an older version
    again = sweep(cfg, str(tmp_path), n_data=300, n_test=20, progress=False)
    assert again[0]["status"] == "done"
    assert again[0]["val_error_mm"] == first[0]["val_error_mm"]
    json.loads(metrics.read_text())  # rewritten whole
