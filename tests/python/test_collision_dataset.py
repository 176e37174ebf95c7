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


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_dataset_carries_the_full_fk_pose(tmp_path, name):
    robot = gp.Robot.preset(name)
    ds = gp.generate_dataset(robot, 500, seed=4)
    pose = ds.pose
    assert pose.shape == (500, 4, 4) and pose.dtype == np.float64
    assert np.array_equal(pose[:, :3, 3], ds.x)
    assert np.array_equal(pose[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (500, 1)))
    rot = pose[:, :3, :3]
    np.testing.assert_allclose(rot.transpose(0, 2, 1) @ rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_allclose(pose, robot.fk(ds.q), rtol=0, atol=1e-12)
    # Stored in the file as rot (N, 3, 3), read back bit-exactly; slices keep their rows.
    p = tmp_path / "d.npz"
    ds.save(p)
    with np.load(p) as z:
        assert z["rot"].shape == (500, 3, 3) and np.array_equal(z["rot"], rot)
    assert np.array_equal(gp.Dataset.load(p).pose, pose)
    assert np.array_equal(gp.Dataset.load(p, robot=robot).pose, pose)
    tr, _, te = ds.split(0.8, 0.1)
    assert np.array_equal(tr.pose, pose[:400]) and np.array_equal(te.pose, pose[450:])
    assert np.array_equal(gp.Dataset(robot, ds.q, ds.x).pose, pose)


def test_dataset_files_without_rotations(tmp_path, arm):
    ds = gp.generate_dataset(arm, 50, seed=1)
    # numpy's own file: rotations from FK with the robot, else unknown (a typed error).
    p = tmp_path / "np.npz"
    np.savez(p, q=ds.q, x=ds.x)
    assert np.array_equal(gp.Dataset.load(p, robot=arm).pose, ds.pose)
    with pytest.raises(gp.InvalidValueError, match="robot="):
        gp.Dataset.load(p).pose
    with pytest.raises(gp.ModelFileError, match="np.npz"):
        gp.Dataset.load(p, robot=gp.Robot.preset("panda"))
    # A stored rotation that is not the FK of its q.
    ds.save(p)
    with np.load(p) as z:
        arrays = dict(z)
    arrays["rot"][7, 0, 1] += 1e-6
    np.savez(p, **arrays)
    with pytest.raises(gp.ModelFileError, match=r"np\.npz.*sample 7"):
        gp.Dataset.load(p)
    arrays["rot"] = arrays["rot"].reshape(50, 9)
    np.savez(p, **arrays)
    with pytest.raises(gp.ModelFileError, match="shape"):
        gp.Dataset.load(p)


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
