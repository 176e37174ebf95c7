"""What the core computes and the bindings only convert: gp.evaluate (= `ganpso eval --json`),
Robot.frames / capsules, batch joint velocities and limit checks, TrainConfig.paper(), the
tqdm progress bar and pickling."""
import json
import os
import pathlib
import pickle
import subprocess

import numpy as np
import pytest

import ganpso_rs as gp
from conftest import random_q

ROOT = pathlib.Path(__file__).resolve().parents[2]
GANPSO = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "ganpso"
#: Wall-clock fields of an Evaluation (everything else is deterministic).
TIMING_KEYS = {"solve_seconds"}


@pytest.fixture(scope="module")
def model():
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 600, seed=0)
    return gp.train(robot, ds, gp.TrainConfig(epochs=3, seed=0), progress=False)


@pytest.mark.skipif(not GANPSO.exists(), reason="needs `cargo build --release --features cli`")
def test_evaluate_equals_cli_json(model, tmp_path):
    path = tmp_path / "m.safetensors"
    model.save(path)
    out = subprocess.run([str(GANPSO), "eval", "--model", str(path), "--n", "200", "--seed", "5", "--json"],
                         capture_output=True, text=True, check=True, timeout=300).stdout
    cli = json.loads(out)
    ours = gp.evaluate(gp.IkModel.load(path), n=200, seed=5)
    assert set(ours) == set(cli)
    strip = lambda d: {k: v for k, v in d.items() if k not in TIMING_KEYS}
    assert strip(ours) == strip(cli)
    assert ours["targets"] == 200 and ours["n_solutions"] == 8


def test_evaluate_defaults_and_targets(model):
    robot = model.robot
    x = gp.generate_dataset(robot, 50, seed=5).x
    a = gp.evaluate(model, x=x, n_solutions=2, explore=0)
    b = gp.evaluate(model, n=50, seed=5, n_solutions=2, explore=0)
    a.pop("solve_seconds"), b.pop("solve_seconds")
    assert a == b and a["n_solutions"] == 2
    with pytest.raises(gp.ShapeError):
        gp.evaluate(model, x=np.zeros((4, 2)))


@pytest.mark.parametrize("name", ["paper-arm", "puma560", "ur5", "panda"])
def test_frames_end_at_fk(name, rng):
    robot = gp.Robot.preset(name)
    q = random_q(robot, 20, rng)
    F = robot.frames(q)
    assert F.shape == (20, robot.dof + 1, 4, 4)
    np.testing.assert_allclose(F[:, 0], np.broadcast_to(robot.base, (20, 4, 4)), atol=1e-15)
    np.testing.assert_allclose(F[:, -1] @ robot.tool, robot.fk(q), atol=1e-12)
    assert robot.frames(q[0]).shape == (robot.dof + 1, 4, 4)
    np.testing.assert_array_equal(robot.frames(q[0]), F[0])


def test_frames_paper_arm_joints():
    robot = gp.Robot.preset("paper-arm")
    F = robot.frames([0.0, 0.0, 0.0])
    np.testing.assert_allclose(F[:, :3, 3], [[0, 0, 0], [0, 0, 0.03], [0.06, 0, 0.03], [0.15, 0, 0.03]], atol=1e-12)


@pytest.mark.parametrize("name", ["paper-arm", "ur5"])
def test_capsules_shapes_and_values(name, rng):
    robot = gp.Robot.preset(name)
    q = random_q(robot, 7, rng)
    c = robot.capsules(q)
    s = len(c["radius"])
    assert c["a"].shape == c["b"].shape == (7, s, 3) and len(c["body"]) == s
    assert set(c["body"]) <= set(robot.bodies)
    radii = dict(zip(robot.bodies, robot.body_radii))
    # A body's radius is its largest capsule's (fitted presets have one radius per capsule).
    assert all(0 < r <= radii[b] for b, r in zip(c["body"], c["radius"]))
    if name == "paper-arm":
        assert [radii[b] for b in c["body"]] == list(c["radius"])
    one = robot.capsules(q[0])
    assert one["a"].shape == (s, 3)
    np.testing.assert_array_equal(one["a"], c["a"][0])
    # Every capsule end is a point fixed in some joint frame: distances to its frame stay put.
    F = robot.frames(q)
    if name == "paper-arm":  # the links run joint to joint
        ends = np.concatenate([c["a"], c["b"]], axis=1)
        tip = F[:, -1, :3, 3]
        assert (np.linalg.norm(ends - tip[:, None], axis=2).min(axis=1) < 1e-12).all()


def test_capsules_follow_radius_changes():
    robot = gp.Robot.preset("paper-arm")
    body = robot.bodies[-1]
    robot.set_radius(body, 0.004)
    c = robot.capsules([0.1, 0.2, 0.3])
    assert all(r == 0.004 for r, b in zip(c["radius"], c["body"]) if b == body)


@pytest.mark.parametrize("width", [3, 6])
def test_joint_velocities_batch_equals_rows(width, rng):
    robot = gp.Robot.preset("puma560")
    q = random_q(robot, 40, rng)
    xdot = rng.normal(scale=0.05, size=(40, width))
    batch = robot.joint_velocities(q, xdot)
    rows = np.stack([robot.joint_velocities(qi, xi) for qi, xi in zip(q, xdot)])
    np.testing.assert_array_equal(batch, rows)
    with pytest.raises(gp.ShapeError):
        robot.joint_velocities(q, xdot[:-1])


def test_check_limits_batch(rng):
    robot = gp.Robot.preset("paper-arm")
    q = random_q(robot, 100, rng)
    robot.check_limits(q)
    q[40, 1] = 10.0
    q[70, 0] = 10.0
    with pytest.raises(gp.JointLimitError, match="joint 1"):
        robot.check_limits(q)


def test_paper_recipe_and_structure():
    c = gp.TrainConfig.paper()
    assert (c.mode, c.codes, c.wta_weight, c.fk_weight, c.pull_weight, c.refine_fraction) == ("gan-pso", 0, 0.0, 0.0, 10.0, 1.0)
    assert gp.TrainConfig.paper("gan").mode == "gan"
    assert c.replace(epochs=7).epochs == 7 and c.epochs == gp.TrainConfig().epochs
    with pytest.raises(gp.InvalidValueError, match="mode"):
        gp.TrainConfig.paper("wgan")
    assert gp.Robot.preset("paper-arm").is_paper_arm
    assert not gp.Robot.preset("ur5").is_paper_arm
    # The structure counts, not the name.
    arm = gp.Robot.preset("paper-arm")
    assert gp.Robot.from_dh(arm.dh, joint_limits=arm.joint_limits, name="other").is_paper_arm


def test_config_kwargs_are_the_fields():
    c = gp.TrainConfig(refine={"pso": {"particles": 7}}, lr_d=0.002)
    assert c.pso.particles == 7 and c.lr_d == 0.002
    assert gp.TrainConfig(pso={"particles": 7}) == c.replace(lr_d=None)
    with pytest.raises(gp.ConfigError, match='"refine"'):
        gp.TrainConfig(refine={"psoo": {}})


def test_progress_bar_is_tqdm_on_stderr(capsys):
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 300, seed=0)
    gp.train(robot, ds, gp.TrainConfig(epochs=3, mode="gan"), progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "epoch" in err and "100%" in err
    gp.train(robot, ds, gp.TrainConfig(epochs=2, mode="gan"), progress=False)
    assert capsys.readouterr().err == ""


def test_pickling_round_trips(model):
    robot = gp.Robot.preset("ur5")
    robot.add_sphere([0.3, 0.0, 0.2], 0.05, name="ball")
    robot.set_ground(-0.1)
    r2 = pickle.loads(pickle.dumps(robot))
    assert r2.obstacles == ["ball"] and r2.ground == -0.1
    q = np.zeros((2, 6))
    np.testing.assert_array_equal(r2.clearance(q), robot.clearance(q))
    ds = gp.generate_dataset(gp.Robot.preset("paper-arm"), 50, seed=4)
    d2 = pickle.loads(pickle.dumps(ds))
    assert (d2.robot, d2.seed, d2.collision_free, len(d2)) == (ds.robot, 4, True, 50)
    np.testing.assert_array_equal(d2.q, ds.q)
    np.testing.assert_array_equal(d2.x, ds.x)
    c = gp.TrainConfig(epochs=3, pso=gp.PsoConfig(particles=9))
    assert pickle.loads(pickle.dumps(c)) == c
    p = gp.PsoConfig(particles=9, seed=3)
    assert pickle.loads(pickle.dumps(p)) == p
    s = gp.Swarm(([-1.0, -1.0], [1.0, 1.0]), particles=4, iterations=3, seed=1)
    s.tell((s.ask() ** 2).sum(axis=1))
    s2 = pickle.loads(pickle.dumps(s))
    np.testing.assert_array_equal(s2.ask(), s.ask())
    with pytest.raises(gp.ConfigError, match="Robot state"):
        gp.Robot._from_state("{}")
