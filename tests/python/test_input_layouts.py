"""Array layouts and sizes at the Python boundary, on the pose paths: a Fortran-ordered or
misaligned array means the same numbers as its C-ordered copy, an input over the memory
budget is refused before it is copied, a solve over the budget before it runs, and
`evaluate` takes the pose targets its model was trained on. (Found by a fuzz campaign:
Fortran-ordered targets were read in buffer order, silently.)"""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import ganpso_rs as gp


@pytest.fixture(scope="module")
def panda():
    m = gp.IkModel.pretrained("panda")
    r = m.robot
    q = gp.generate_dataset(r, 6, seed=31).q
    return m, r, q, r.fk(q)


def quat_rows(T):
    """(N, 4, 4) → (N, 7) position + quaternion (x, y, z, w), from the rotation's trace."""
    out = []
    for t in T:
        R = t[:3, :3]
        w = 0.5 * np.sqrt(max(1.0 + np.trace(R), 1e-300))
        v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4 * w)
        out.append([*t[:3, 3], *v, w])
    return np.array(out)


def test_fortran_ordered_targets_and_joints_are_read_by_index(panda):
    m, r, q, T = panda
    X = quat_rows(T)
    assert np.abs(X[:, 3:] ** 2).sum(axis=1).min() > 0.99  # (trace > -1 for these poses)
    for a in (T, X):
        f = np.asfortranarray(a)
        assert f.flags.f_contiguous and not f.flags.c_contiguous
        c = m.solve(a, n_solutions=2, seed=3)
        s = m.solve(f, n_solutions=2, seed=3)
        np.testing.assert_array_equal(s.q, c.q)
        np.testing.assert_array_equal(m.predict(f, 3, seed=1), m.predict(a, 3, seed=1))
    qf = np.asfortranarray(q)
    assert not qf.flags.c_contiguous
    np.testing.assert_array_equal(r.fk(qf), T)
    path = np.asfortranarray(np.stack([T[0], T[0]]))
    np.testing.assert_array_equal(
        m.trajectory(path)["q"], m.trajectory(np.ascontiguousarray(path))["q"]
    )


def test_misaligned_float64_targets_are_read(panda):
    m, _, _, T = panda
    X = quat_rows(T[:2])
    buf = np.zeros(X.size * 8 + 1, np.uint8)
    Xm = np.frombuffer(buf[1:].data, dtype=np.float64).reshape(X.shape)
    Xm[:] = X
    assert not Xm.flags.aligned
    np.testing.assert_array_equal(m.solve(Xm, n_solutions=1).q, m.solve(X, n_solutions=1).q)


def test_quaternions_of_any_finite_nonzero_norm_are_normalised(panda):
    m, _, _, T = panda
    X = quat_rows(T[:1])
    ref = m.solve(X, n_solutions=1, seed=2)
    assert ref.valid[0, 0]
    for s in (1e200, 1e-200, 3.0):
        Y = X.copy()
        Y[:, 3:] *= s
        got = m.solve(Y, n_solutions=1, seed=2)
        np.testing.assert_allclose(got.q, ref.q, atol=1e-9)
    Y[:, 3:] = 0.0
    with pytest.raises(gp.InvalidValueError, match="zero norm"):
        m.solve(Y)


def test_a_reflection_is_named_as_one(panda):
    m, _, _, T = panda
    bad = T[:1].copy()
    bad[0, :3, 2] *= -1.0
    with pytest.raises(gp.InvalidValueError, match="reflection"):
        m.solve(bad)


def run_isolated(code, timeout=120):
    """`code` in a fresh interpreter (a failed allocation aborts it, not the test run)."""
    src = "import sys, numpy as np, ganpso_rs as gp\n" + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=timeout)


def test_an_input_over_the_budget_is_refused_before_it_is_copied():
    # A broadcast view of 10^8 + 1 rows takes no memory; its float64 copies would take 11 GB.
    p = run_isolated(
        """
        m = gp.IkModel.pretrained("panda")
        gp.set_memory_budget(200_000_000)
        x = np.broadcast_to(np.array([0.4, 0.1, 0.5, 0, 0, 0, 1.0]), (10**8 + 1, 7))
        try:
            m.solve(x, n_solutions=1)
        except gp.ResourceLimitError as e:
            print("TYPED", e)
            sys.exit(0)
        sys.exit(3)
        """
    )
    assert p.returncode == 0 and "array" in p.stdout, (p.returncode, p.stdout, p.stderr[-2000:])


def test_a_pose_solve_over_the_budget_is_refused_before_it_runs():
    p = run_isolated(
        """
        m = gp.IkModel.pretrained("panda")
        gp.set_memory_budget(100_000_000)
        X = np.tile([0.4, 0.1, 0.5, 0, 0, 0, 1.0], (1000, 1))
        try:
            m.solve(X, n_solutions=10000, refine="none")  # q alone: 560 MB
        except gp.ResourceLimitError as e:
            print("TYPED", e)
            small = m.solve(X[:2], n_solutions=10, refine="none")  # well within it
            assert small.q.shape == (2, 10, 7)
            sys.exit(0)
        sys.exit(3)
        """
    )
    assert p.returncode == 0 and "solve" in p.stdout, (p.returncode, p.stdout, p.stderr[-2000:])


def test_evaluate_takes_the_pose_targets_of_a_pose_model(panda):
    m, _, _, T = panda
    for x in (T, quat_rows(T)):
        ev = gp.evaluate(m, x=x, n_solutions=2, explore=0)
        assert ev["targets"] == len(T)
        assert ev["generator"]["success"] == 1.0
        assert np.isfinite(ev["raw"]["median_mm"])
    with pytest.raises(gp.InvalidValueError, match="trained on poses"):
        gp.evaluate(m, x=T[:, :3, 3])
