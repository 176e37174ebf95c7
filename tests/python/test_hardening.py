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
