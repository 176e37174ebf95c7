import numpy as np
import pytest

import ganpso_rs as gp
from conftest import random_q


def test_collision_shapes_and_fraction(arm, rng):
    q = random_q(arm, 50_000, rng)
    c = arm.in_collision(q)
    d = arm.clearance(q)
    assert c.shape == (50_000,) and c.dtype == np.bool_
    assert d.shape == (50_000,) and d.dtype == np.float64
    assert np.array_equal(c, d < 0)
    assert 0.35 < c.mean() < 0.65
    assert isinstance(arm.in_collision([0.0, 0.0, 0.0]), bool)
    assert arm.in_collision([0.0, -1.5, 0.0])  # hangs through the table


def test_design_pairs_and_obstacles():
    r = gp.Robot.preset("paper-arm")
    assert r.bodies == ["base", "upper_arm", "forearm"]
    assert r.checked_pairs() == [("base", "forearm")]
    r.set_ground(None)
    q = [0.0, 0.0, 0.0]
    free = r.clearance(q)
    r.add_sphere([0.1, 0.0, 0.08], 0.01, name="ball")
    assert r.obstacles == ["ball"]
    cl, a, b = r.closest_pair(q)
    assert (a, b) == ("forearm", "ball") and cl == pytest.approx(0.05 - 0.016, abs=1e-9)
    r.clear_obstacles()
    r.add_box([0.12, 0, 0.03], [0.01, 0.05, 0.05])
    assert r.in_collision(q)
    r.clear_obstacles()
    assert r.clearance(q) == pytest.approx(free)
    r.allow_collision("base", "forearm")
    assert r.checked_pairs() == []
    r.forbid_collision("base", "forearm")
    with pytest.raises(gp.InvalidValueError, match="sphere radius"):
        r.add_sphere([0, 0, 0], -1.0)
    with pytest.raises(gp.InvalidValueError, match="half extents"):
        r.add_box([0, 0, 0], [0.1, 0.0, 0.1])
    with pytest.raises(gp.InvalidValueError, match="upper_arm"):
        r.set_radius("upper_arm", float("nan"))
    with pytest.raises(gp.InvalidValueError, match="unknown body"):
        r.set_radius("elbow", 0.01)
    with pytest.raises(gp.ShapeError):
        r.add_sphere([0, 0], 0.1)


def test_dataset_generation_roundtrip(tmp_path, arm):
    ds = gp.generate_dataset(arm, 7200, seed=3)
    assert len(ds) == 7200 and ds.q.shape == (7200, 3) and ds.x.shape == (7200, 3)
    assert not arm.in_collision(ds.q).any()
    np.testing.assert_array_equal(arm.position(ds.q), ds.x)
    again = gp.generate_dataset(arm, 7200, seed=3)
    np.testing.assert_array_equal(ds.q, again.q)
    p = tmp_path / "d.npz"
    ds.save(p)
    loaded = np.load(p)
    np.testing.assert_array_equal(loaded["q"], ds.q)
    back = gp.Dataset.load(p)
    np.testing.assert_array_equal(back.q, ds.q)
    assert back.robot == "paper-arm"
    tr, va, te = ds.split(0.8, 0.1)
    assert (len(tr), len(va), len(te)) == (5760, 720, 720)
    # A numpy-written npz with q and x reads back too.
    p2 = tmp_path / "np.npz"
    np.savez(p2, q=ds.q[:10], x=ds.x[:10])
    assert len(gp.Dataset.load(p2)) == 10


def test_dataset_bad_files(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(gp.ModelFileError, match="bad.npz"):
        gp.Dataset.load(p)
    np.savez(p, weights=np.zeros(3))
    with pytest.raises(gp.ModelFileError, match='missing array "q"'):
        gp.Dataset.load(p)
    np.savez_compressed(p, q=np.zeros((3, 3)), x=np.zeros((3, 3)))
    with pytest.raises(gp.ModelFileError):
        gp.Dataset.load(p)
    with pytest.raises(gp.GanpsoIOError):
        gp.Dataset.load(tmp_path / "missing.npz")
    with pytest.raises(gp.InvalidValueError):
        gp.generate_dataset(gp.Robot.preset("paper-arm"), 0)
