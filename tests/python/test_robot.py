import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ganpso_rs as gp
from conftest import random_q


def paper_fk(q):
    d1, a2, a3 = 0.030, 0.060, 0.090
    r = a2 * np.cos(q[:, 1]) + a3 * np.cos(q[:, 1] + q[:, 2])
    h = a2 * np.sin(q[:, 1]) + a3 * np.sin(q[:, 1] + q[:, 2])
    return np.stack([r * np.cos(q[:, 0]), r * np.sin(q[:, 0]), d1 + h], axis=1)


def test_presets_and_properties():
    assert set(gp.Robot.presets()) >= {"paper-arm", "puma560", "ur5", "panda"}
    for name in gp.Robot.presets():
        r = gp.Robot.preset(name)
        assert r.name == name
        assert r.dh.shape == (r.dof, 4) and r.dh.dtype == np.float64
        assert r.joint_limits.shape == (r.dof, 2)
        assert np.all(r.joint_limits[:, 0] <= r.joint_limits[:, 1])
        assert r.base.shape == (4, 4) and r.tool.shape == (4, 4)
    assert gp.Robot.preset("paper-arm").reach == pytest.approx(0.150)
    assert gp.Robot.preset("panda").convention == "modified"


def test_fk_shapes_and_closed_form(arm, rng):
    q = random_q(arm, 1000, rng)
    T = arm.fk(q)
    assert T.shape == (1000, 4, 4) and T.dtype == np.float64 and T.flags.c_contiguous
    np.testing.assert_allclose(T[:, :3, 3], paper_fk(q), atol=1e-12)
    np.testing.assert_allclose(arm.position(q), paper_fk(q), atol=1e-12)
    np.testing.assert_allclose(T[:, 3], np.tile([0, 0, 0, 1.0], (1000, 1)))
    # A single sample returns the unbatched shape; lists work.
    assert arm.fk([0.1, 0.2, 0.3]).shape == (4, 4)
    assert arm.position([0.1, 0.2, 0.3]).shape == (3,)
    assert arm.jacobian([0.1, 0.2, 0.3]).shape == (6, 3)


def test_jacobian_matches_finite_differences(rng):
    for name in gp.Robot.presets():
        r = gp.Robot.preset(name)
        q = random_q(r, 5, rng)
        J = r.jacobian(q)
        assert J.shape == (5, 6, r.dof)
        h = 1e-6
        for k in range(r.dof):
            dq = np.zeros(r.dof)
            dq[k] = h
            dp = (r.position(q + dq) - r.position(q - dq)) / (2 * h)
            np.testing.assert_allclose(J[:, :3, k], dp, atol=1e-7)


def test_analytic_ik_round_trip(arm, rng):
    q = random_q(arm, 20000, rng)
    x = arm.position(q)
    branches = arm.analytic_ik(x)
    assert branches.shape == (20000, 4, 3)
    present = ~np.isnan(branches[..., 0])
    assert present.any(axis=1).all()
    flat = branches[present]
    xs = np.repeat(x[:, None, :], 4, axis=1)[present]
    err = np.linalg.norm(arm.position(flat) - xs, axis=1)
    assert err.max() < 1e-9
    wrapped = np.angle(np.exp(1j * (branches - q[:, None, :])))
    hit = np.nanmax(np.abs(wrapped), axis=2) < 1e-6
    assert hit.any(axis=1).all()
    # Unreachable target: all NaN, no exception.
    assert np.isnan(arm.analytic_ik([1.0, 0.0, 0.0])).all()
    with pytest.raises(gp.InvalidValueError, match="paper-arm"):
        gp.Robot.preset("ur5").analytic_ik([0.1, 0.0, 0.1])


def test_joint_velocities(arm):
    q = np.array([[0.3, 0.4, -0.8]])
    xdot = np.array([[0.01, 0.0, -0.02]])
    qd = arm.joint_velocities(q, xdot)
    assert qd.shape == (1, 3)
    J = arm.jacobian(q)[0, :3]
    np.testing.assert_allclose(J @ qd[0], xdot[0], atol=1e-12)
    # Singular (stretched) arm: finite and bounded.
    qd = arm.joint_velocities([0.0, 0.0, 0.0], [0.1, 0.0, 0.0])
    assert np.isfinite(qd).all() and np.abs(qd).max() < 1e4
    # Full twist also accepted.
    assert arm.joint_velocities(q, np.zeros((1, 6))).shape == (1, 3)
    with pytest.raises(gp.ShapeError):
        arm.joint_velocities(q, np.zeros((1, 4)))


def test_from_dh_standard_equals_modified_twin(rng):
    std_dh = np.array([[0.1, 0.2, 0.3, 0.5], [0.0, -0.1, 0.25, -1.0], [0.3, 0.05, 0.1, 0.7]])
    n = len(std_dh)
    mod_dh = std_dh.copy()
    mod_dh[:, 2:] = np.vstack([[0.0, 0.0], std_dh[:-1, 2:]])
    a, al = std_dh[-1, 2], std_dh[-1, 3]
    tool = np.array([[1, 0, 0, a], [0, np.cos(al), -np.sin(al), 0], [0, np.sin(al), np.cos(al), 0], [0, 0, 0, 1.0]])
    rs = gp.Robot.from_dh(std_dh)
    rm = gp.Robot.from_dh(mod_dh, convention="modified", tool=tool)
    q = rng.uniform(-np.pi, np.pi, size=(100, n))
    np.testing.assert_allclose(rs.fk(q), rm.fk(q), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, exc, msg",
    [
        (dict(dh=np.zeros((0, 4))), gp.ShapeError, "dh"),
        (dict(dh=np.zeros((3, 3))), gp.ShapeError, "dh"),
        (dict(dh=[[0, np.nan, 0.1, 0]]), gp.InvalidValueError, "non-finite"),
        (dict(dh=[[0, 0, 0.1, 0]], joint_limits=[[1.0, -1.0]]), gp.InvalidValueError, "min 1 > max -1"),
        (dict(dh=[[0, 0, 0.1, 0]], joint_limits=[[0, 1], [0, 1]]), gp.ShapeError, "joint_limits"),
        (dict(dh=[[0, 0, 0.1, 0]], convention="weird"), gp.InvalidValueError, "convention"),
        (dict(dh=[[0, 0, 0.1, 0]], tool=np.eye(3)), gp.ShapeError, "tool"),
        (dict(dh=[[0, 0, 0.1, 0]], base=np.diag([2.0, 1, 1, 1])), gp.InvalidValueError, "rotation"),
        (dict(dh=[[0, 0, 0.1, 0]], base=2 * np.eye(4)), gp.InvalidValueError, "bottom row"),
    ],
)
def test_from_dh_validation(kwargs, exc, msg):
    with pytest.raises(exc, match=msg):
        gp.Robot.from_dh(**kwargs)


def test_bad_inputs_raise_typed_errors(arm):
    with pytest.raises(gp.InvalidValueError, match="valid presets: paper-arm"):
        gp.Robot.preset("kuka")
    with pytest.raises(gp.ShapeError, match=r"\(N, 3\)"):
        arm.fk(np.zeros((5, 4)))
    with pytest.raises(gp.ShapeError):
        arm.position(np.zeros((2, 3, 1)))
    with pytest.raises(gp.InvalidValueError, match="non-finite"):
        arm.position([0.0, np.nan, 0.0])
    with pytest.raises(gp.InvalidValueError):
        arm.position([0.0, np.inf, 0.0])
    with pytest.raises(gp.InvalidValueError):
        arm.fk("abc")
    with pytest.raises(gp.JointLimitError, match="joint 2"):
        arm.check_limits([0.0, 0.0, 3.0])
    # Every error is a GanpsoError and a ValueError.
    with pytest.raises(ValueError):
        arm.fk(np.zeros((5, 4)))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-3.1, 3.1), min_size=3, max_size=3))
def test_hypothesis_ik_round_trip(q):
    arm = gp.Robot.preset("paper-arm")
    q = np.array(q)
    q[2] = np.clip(q[2], -2.79, 2.79)
    x = arm.position(q)
    b = arm.analytic_ik(x)
    ok = ~np.isnan(b[:, 0])
    assert ok.any()
    assert np.abs(arm.position(b[ok]) - x).max() < 1e-9


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 6), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_hypothesis_nonfinite_rejected(n, bad):
    arm = gp.Robot.preset("paper-arm")
    q = np.zeros((n, 3))
    q[n - 1, 1] = bad
    with pytest.raises(gp.InvalidValueError):
        arm.in_collision(q)


def test_gil_released_for_batches(arm, rng):
    import threading
    q = random_q(arm, 200_000, rng)
    results = []
    ts = [threading.Thread(target=lambda: results.append(arm.position(q))) for _ in range(2)]
    [t.start() for t in ts]
    [t.join() for t in ts]
    assert len(results) == 2 and np.array_equal(results[0], results[1])
