"""Issue 14 §7: property tests of the Python boundary with hypothesis.

Every target of fuzz_targets.py (arrays of every dtype/shape/layout/value class into every
array entry point, random configs, corrupt model/checkpoint/dataset files, mutated URDF text)
runs in its own subprocess with a fixed seed and a fixed number of examples, so a crash or a
hang is a test failure naming the case, not a lost run. The oracle and the outcome classes are
described in fuzz_targets.py; here every case must end `ok`, `typed` or `known` (owned by the
hardening work of issue 14, listed not failed). scripts/fuzz.sh runs the same targets for
minutes each."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import ganpso_rs as gp

sys.path.insert(0, os.path.dirname(__file__))
import fuzz_targets as F  # noqa: E402

# examples per target: about 2-10 s each on the shared 2-core machine (whole file < 1 min)
BUDGET = {
    "robot_arrays": 500,
    "model_arrays": 300,
    "functions": 400,
    "constructors": 400,
    "configs": 400,
    "files": 400,
    "urdf": 300,
    "objects": 400,
}


@pytest.mark.parametrize("target", sorted(BUDGET))
def test_fuzz_target(target):
    counts, failures, known = F.run_target(target, examples=BUDGET[target], seed=14, hang_s=60, timeout=150)
    assert not failures, f"{target}: {counts}\n" + "\n".join(f[:700] for f in failures[:10])
    # the run really exercised the target: most cases ran, and both successes and errors occurred
    assert counts["cases"] >= BUDGET[target] * 0.9, counts
    assert counts["ok"] > 0 and counts["typed"] > 0, counts


def test_oracle_flags_wrong_results_and_crashes(tmp_path):
    """The harness itself: a wrong result, an untyped error, a panic-named exception and a
    hard crash of the worker are all reported (the suite could not fail otherwise)."""
    src = tmp_path / "t.py"
    src.write_text(
        "import sys, os\n"
        f"sys.path.insert(0, {os.path.dirname(__file__)!r})\n"
        "import fuzz_targets as F\n"
        "F.run_case('a', lambda: 1, lambda out: F.check(out == 2, 'one is not two'))\n"
        "F.run_case('b', lambda: {}['k'])\n"
        "class PanicException(BaseException): pass\n"
        "def boom(): raise PanicException('x')\n"
        "F.run_case('c', boom)\n"
        "import ganpso_rs as gp\n"
        "def typed(): raise gp.ShapeError('s')\n"
        "F.run_case('d', typed)\n"
        "F.run_case('e', lambda: os.abort())\n"
    )
    p = subprocess.run([sys.executable, str(src)], capture_output=True, text=True, timeout=60)
    outcomes = [line.split()[1] for line in p.stdout.splitlines() if line.startswith("O ")]
    assert outcomes == ["wrong", "untyped", "panic", "typed"], p.stdout
    assert p.returncode != 0 and p.stdout.splitlines()[-1] == "S e"


def test_driver_counts_aborts_and_hangs():
    """run_target reports a worker that dies mid-case as an abort and one that stalls as a
    hang, naming the case (the _selftest targets of fuzz_targets.py)."""
    c, fails, _ = F.run_target("_selftest_abort", examples=1)
    assert c["ok"] == 1 and c["abort"] == 1 and "dies" in fails[0], (c, fails)
    c, fails, _ = F.run_target("_selftest_hang", examples=1, hang_s=2)
    assert c["hang"] == 1 and "stalls" in fails[0], (c, fails)


# ------------------------------ regressions of what the fuzzing found ------------------------


def test_nan_or_inf_in_config_kwargs_is_a_config_error_not_a_panic():
    # found: PsoConfig(bogus=nan) -> PanicException 'json.dumps output parses'
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(gp.ConfigError):
            gp.PsoConfig(bogus=bad)
        with pytest.raises(gp.ConfigError):
            gp.TrainConfig().replace(bogus=bad)
        with pytest.raises(gp.ConfigError):
            gp.TrainConfig(lr=bad)


def test_tune_decode_clamps_outside_the_box():
    # found: tune_decode([4.035, -9.3]) -> (10843.2, 16): lr outside [lr_min, lr_max]
    lr, w = gp.tune_decode([4.035, -9.3])
    assert lr == pytest.approx(1e-2) and w == 16
    lr, w = gp.tune_decode([-1e300, 1e300])
    assert lr == pytest.approx(1e-4) and w == 256
    lr, w = gp.tune_decode([-3.0, 5.0])
    assert lr == 10 ** -3.0 and w == 32


def test_datetime_arrays_are_refused():
    # found: numpy casts datetime64 to float64 seconds; fk(datetime array) returned a pose
    r = gp.Robot.preset("paper-arm")
    for a in (np.zeros(3, dtype="datetime64[s]"), np.zeros((2, 3), dtype="timedelta64[ms]")):
        with pytest.raises(gp.InvalidValueError, match="datetime"):
            r.fk(a)
        with pytest.raises(gp.InvalidValueError):
            r.clearance(a)
    np.testing.assert_array_equal(r.fk(np.zeros(3, dtype=np.int64)), r.fk(np.zeros(3)))


def test_predict_refuses_targets_beyond_the_geometry_range():
    # found: predict(x=[1e300, 0, 0.14]) -> NaN joints (the f32 input overflows)
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 200, seed=0)
    m = gp.train(r, ds, gp.TrainConfig(epochs=1, hidden=[8], seed=0), progress=False)
    for x in ([1e300, 0.0, 0.14], [0.0, -1e39, 0.0], [1.0000001e6, 0, 0]):
        with pytest.raises(gp.InvalidValueError, match="range"):
            m.predict(np.array(x))
    assert np.isfinite(m.predict(np.array([1e6, 0.0, 0.0]), n_samples=2)).all()
    pose = gp.IkModel.pretrained("panda")
    T = pose.robot.fk(np.zeros(7))
    T[0, 3] = 1e300
    with pytest.raises(gp.InvalidValueError):
        pose.predict(T)
