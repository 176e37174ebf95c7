"""Robots from URDF and full-pose targets through the Python API."""
import os
import pathlib

import numpy as np
import pytest

import ganpso_rs as gp

ERD = os.environ.get("ERD_ROOT")


def test_urdf_from_text_names_and_errors(tmp_path):
    xml = """<robot name="r"><link name="a"/><link name="b"/><link name="c1"/><link name="c2"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
      <joint name="k1" type="fixed"><parent link="b"/><child link="c1"/><origin xyz="0.1 0 0"/></joint>
      <joint name="k2" type="fixed"><parent link="b"/><child link="c2"/><origin xyz="0 0.1 0"/></joint></robot>"""
    with pytest.raises(gp.ConfigError, match="tip_link"):
        gp.Robot.from_urdf(xml)
    r = gp.Robot.from_urdf(xml, tip_link="c1")
    assert r.joint_types == ["continuous"] and r.dof == 1
    np.testing.assert_allclose(r.position([np.pi / 2]), [0.0, 0.1, 0.0], atol=1e-12)
    with pytest.raises(gp.GanpsoError, match="nope.urdf"):
        gp.Robot.from_urdf(str(tmp_path / "nope.urdf"))
    with pytest.raises(gp.GanpsoError):
        gp.Robot.from_urdf("<robot name='x'><link name='a'>")


@pytest.mark.skipif(ERD is None, reason="example-robot-data not installed (ERD_ROOT)")
def test_panda_urdf_equals_preset_and_pickles():
    urdf = pathlib.Path(ERD) / "robots/panda_description/urdf/panda.urdf"
    u = gp.Robot.from_urdf(urdf, base_link="panda_link0", tip_link="panda_link8", package_dirs=[ERD])
    p = gp.Robot.preset("panda")
    q = np.random.default_rng(0).uniform(p.joint_limits[:, 0], p.joint_limits[:, 1], (200, 7))
    np.testing.assert_allclose(u.fk(q), p.fk(q), atol=1e-12)
    assert u.link_names[0] == "panda_link0" and len(u.bodies) >= 8
    import pickle

    back = pickle.loads(pickle.dumps(u))
    assert back.description_hash == u.description_hash
    np.testing.assert_array_equal(back.clearance(q), u.clearance(q))
    same = gp.Robot.from_urdf(urdf, base_link="panda_link0", tip_link="panda_link8", package_dirs={"example-robot-data": ERD})
    assert same.description_hash == u.description_hash


@pytest.fixture(scope="module")
def pose_model():
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 3000, seed=1)
    # All three rotation columns in the input, a one-epoch fine-tuning phase at the end (Adam
    # beta1 0.9 there), and the Gauss-Newton pull in both phases.
    cfg = gp.TrainConfig(
        target="pose",
        mode="gan",
        codes=8,
        epochs=3,
        hidden=[64, 64, 64],
        rot_columns=3,
        finetune_epochs=1,
        newton_weight=1.0,
        finetune_newton_weight=0.5,
        finetune_beta1=0.9,
    )
    return gp.train(ur5, data, cfg, progress=False)


def test_pose_model_options_reach_the_model(pose_model):
    assert pose_model.config.rot_columns == 3 and pose_model.config.finetune_epochs == 1
    assert pose_model.config.newton_weight == 1.0 and pose_model.config.finetune_newton_weight == 0.5
    assert pose_model.config.finetune_beta1 == 0.9
    assert gp.TrainConfig().finetune_beta1 is None
    assert np.isfinite(pose_model.history["g_loss"]).all()
    d = pose_model.history["d_loss"]
    # The discriminator rests in the fine-tuning phase: its loss is recorded as NaN there.
    assert np.isfinite(d[:2]).all() and np.isnan(d[2])
    with pytest.raises(gp.ConfigError, match="rot_columns"):
        gp.TrainConfig(target="pose", mode="gan", rot_columns=4)
    with pytest.raises(gp.ConfigError, match="finetune_epochs"):
        gp.TrainConfig(epochs=3, finetune_epochs=3)
    for key in ("newton_weight", "finetune_newton_weight"):
        with pytest.raises(gp.ConfigError, match=key):
            gp.TrainConfig(**{key: -1.0})
    with pytest.raises(gp.ConfigError, match="finetune_beta1"):
        gp.TrainConfig(finetune_beta1=1.0)


def _quat_xyzw(R):
    """Rotation matrix → unit quaternion (x, y, z, w), Shepperd's method."""
    t = np.trace(R)
    if t > 0:
        w = np.sqrt(1 + t) / 2
        return np.array([(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    v = np.zeros(3)
    v[i] = np.sqrt(1 + R[i, i] - R[j, j] - R[k, k]) / 2
    v[j] = (R[j, i] + R[i, j]) / (4 * v[i])
    v[k] = (R[k, i] + R[i, k]) / (4 * v[i])
    return np.array([*v, (R[k, j] - R[j, k]) / (4 * v[i])])


def test_pose_targets_all_forms_and_kind_errors(pose_model):
    ur5 = pose_model.robot
    q = gp.generate_dataset(ur5, 10, seed=3).q
    T = ur5.fk(q)
    sol = pose_model.solve(T, n_solutions=4)
    assert sol.q.shape == (10, 4, 6) and sol.orientation_error.shape == (10, 4)
    assert sol.reachable.all()
    one = pose_model.solve(T[0], n_solutions=2)
    assert one.q.shape == (2, 6)
    quat = np.array([_quat_xyzw(R) for R in T[:, :3, :3]])
    s7 = pose_model.solve(np.hstack([T[:, :3, 3], quat]), n_solutions=4)
    assert s7.reachable.all()
    assert (s7.position_error[s7.valid] <= 1e-6).all() and (s7.orientation_error[s7.valid] <= 1e-6).all()
    assert pose_model.predict(T, n_samples=3).shape == (10, 3, 6)
    with pytest.raises(gp.InvalidValueError, match="poses"):
        pose_model.solve(T[:, :3, 3])
    bad = T.copy()
    bad[2, 0, 0] += 0.01
    with pytest.raises(gp.InvalidValueError, match="row 2"):
        pose_model.solve(bad)
    # a pose computed in floating point (here through an inverse) has rounding in its bottom row
    inv = np.linalg.inv(np.linalg.inv(T[:2]))
    inv[:, 3, :3] += 1e-17
    assert pose_model.solve(inv, n_solutions=2).reachable.all()
    off = T[:1].copy()
    off[0, 3, 3] = 1.001
    with pytest.raises(gp.InvalidValueError, match="bottom row"):
        pose_model.solve(off)
    zq = np.zeros((1, 7))
    with pytest.raises(gp.InvalidValueError, match="zero"):
        pose_model.solve(zq)
    ev = gp.evaluate(pose_model, n=30, seed=4, n_solutions=4)
    assert ev["generator"]["unflagged_invalid"] == 0 and ev["uniform"]["unflagged_invalid"] == 0
    assert np.isfinite(ev["raw"]["code0_median_mm"]) and np.isfinite(ev["raw"]["code0_median_deg"])
    # the UR5's joints cover +-2 pi: no raw sample is clamped into the limits
    assert 0.0 <= ev["generator"]["success"] <= 1.0 and ev["raw"]["outside_limits"] == 0.0


def test_shipped_pose_models_load_and_solve():
    for name in ["panda"] + (["ur5"] if (pathlib.Path(gp.__file__).parent / "models/ur5-pose.safetensors").exists() else []):
        m = gp.IkModel.pretrained(name)
        assert m.target == "pose" and m.robot.name == name
        assert sorted(m.code_order) == list(range(m.config.codes)), "shipped with order_codes"
        poses = m.robot.fk(gp.generate_dataset(m.robot, 20, seed=77).q)
        sol = m.solve(poses, n_solutions=4)
        assert sol.reachable.mean() >= 0.95
        ok = sol.valid
        assert (sol.position_error[ok] <= 1e-6).all() and not m.robot.in_collision(sol.q[ok]).any()
    with pytest.raises(gp.InvalidValueError, match="shipped"):
        gp.IkModel.pretrained("kuka")


def test_pose_path_trajectory_and_many_solutions_with_the_shipped_panda():
    m = gp.IkModel.pretrained("panda")
    r = m.robot
    start = r.fk(np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.4]))
    path = np.repeat(start[None], 40, axis=0)
    path[:, 1, 3] += np.linspace(0.0, 0.12, 40)  # the hand slides 12 cm sideways, orientation kept
    tr = m.trajectory(path, dt=0.02)
    assert tr["switches"] == [] and tr["max_step"] <= 0.2
    assert (tr["position_error"] <= 1e-6).all() and (tr["orientation_error"] <= 1e-6).all()
    assert not tr["collision"].any() and np.isfinite(tr["qdot"]).all()
    # A position path is refused by the pose model only if it cannot be followed: a pose
    # model given (T, 3) positions is the wrong target kind.
    with pytest.raises(gp.InvalidValueError):
        m.trajectory(path[:, :3, 3])
    # Hundreds of distinct exact solutions of one pose (the self-motion walk).
    sol = m.solve(start, n_solutions=300, distinct=0.01)
    q = sol.q[sol.valid]
    assert len(q) >= 150
    assert (sol.position_error[sol.valid] <= 1e-6).all() and (sol.orientation_error[sol.valid] <= 1e-6).all()
    assert not r.in_collision(q).any()
    diff = np.abs((q[:, None, :] - q[None, :, :] + np.pi) % (2 * np.pi) - np.pi).max(axis=2)
    np.fill_diagonal(diff, np.inf)
    assert diff.min() >= 0.01


def _two_joint_urdf(name, axis1, type2, origin2, axis2, limits2):
    """A two-joint URDF arm: joint 1 revolute about `axis1`, joint 2 of `type2`."""
    return f"""<robot name="{name}"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="{axis1}"/>
        <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="j2" type="{type2}"><parent link="b"/><child link="c"/><origin xyz="{origin2}"/>
        <axis xyz="{axis2}"/><limit lower="{limits2[0]}" upper="{limits2[1]}" effort="1" velocity="1"/></joint></robot>"""


def _assert_joint_1_turns_with_the_target(m, T, a):
    """A UR5 pose model's samples of Rz(a)·T: joint 1 turned by a, the rest as for T (its
    joint 1 covers ±2π: nothing is clamped). Returns the samples of T."""
    Rz = np.array([[np.cos(a), -np.sin(a), 0, 0], [np.sin(a), np.cos(a), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    qa = m.predict(T, n_samples=2, seed=4).reshape(-1, 6)
    qb = m.predict(Rz @ T, n_samples=2, seed=4).reshape(-1, 6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (qb[:, 0] - qa[:, 0] - a))), 0.0, atol=1e-4)
    np.testing.assert_allclose(qb[:, 1:], qa[:, 1:], atol=1e-4)
    return qa


def test_canonical_yaw_turns_joint_1_with_the_target_and_checks_the_robot(tmp_path):
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 600, seed=2)
    # No azimuth input: the generator then sees exactly the same input for a turned target.
    cfg = gp.TrainConfig(target="pose", mode="gan", codes=4, epochs=1, hidden=[32, 32], canonical_yaw=True, azimuth_input=False)
    m = gp.train(ur5, data, cfg, progress=False)
    assert m.config.canonical_yaw and not m.config.azimuth_input
    T = ur5.fk(data.q[:50])
    qa = _assert_joint_1_turns_with_the_target(m, T, 0.8)
    m.save(tmp_path / "yaw.safetensors")
    back = gp.IkModel.load(tmp_path / "yaw.safetensors")
    assert back.config.canonical_yaw
    np.testing.assert_array_equal(back.predict(T, n_samples=2, seed=4).reshape(-1, 6), qa)
    # An arm whose joint 1 turns about the base x axis cannot be canonicalised about z.
    tilt = gp.Robot.from_urdf(_two_joint_urdf("tilt", "1 0 0", "revolute", "0 0 0.3", "0 1 0", (-2, 2)))
    with pytest.raises(gp.ConfigError, match="canonical_yaw"):
        gp.train(tilt, gp.generate_dataset(tilt, 100, seed=0), gp.TrainConfig(epochs=1, canonical_yaw=True), progress=False)


def test_wrist_input_keeps_the_yaw_turn_is_saved_and_checks_the_robot(tmp_path):
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 600, seed=2)
    cfg = gp.TrainConfig(target="pose", mode="gan", codes=4, epochs=1, hidden=[32, 32], canonical_yaw=True, azimuth_input=False)
    assert cfg.wrist_input is False
    plain = gp.train(ur5, data, cfg, progress=False)
    m = gp.train(ur5, data, cfg.replace(wrist_input=True), progress=False)
    assert m.config.wrist_input
    T = ur5.fk(data.q[:50])
    qa = m.predict(T, n_samples=2, seed=4).reshape(-1, 6)
    assert not np.allclose(qa, plain.predict(T, n_samples=2, seed=4).reshape(-1, 6)), "the inputs reach the network"
    # The wrist inputs are taken in the target's canonical frame: turning the target about
    # the base z axis still turns joint 1 alone.
    _assert_joint_1_turns_with_the_target(m, T, -1.3)
    m.save(tmp_path / "wrist.safetensors")
    back = gp.IkModel.load(tmp_path / "wrist.safetensors")
    assert back.config.wrist_input
    np.testing.assert_array_equal(back.predict(T, n_samples=2, seed=4).reshape(-1, 6), qa)
    with pytest.raises(gp.ConfigError, match="wrist_input"):
        gp.TrainConfig(wrist_input=True)  # position targets
    # Two joints: no joint before the last one's to find the wrist point by.
    two = gp.Robot.from_urdf(_two_joint_urdf("two", "0 0 1", "revolute", "0 0 0.3", "0 1 0", (-2, 2)))
    with pytest.raises(gp.ConfigError, match="wrist_input"):
        gp.train(two, gp.generate_dataset(two, 100, seed=0), gp.TrainConfig(epochs=1, target="pose", wrist_input=True), progress=False)
    assert gp.IkModel.pretrained("panda").config.wrist_input, "the shipped Panda model has the wrist inputs"


def test_canonical_roll_turns_the_last_joint_with_the_hand_and_checks_the_robot(tmp_path):
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 600, seed=3)
    cfg = gp.TrainConfig(target="pose", mode="gan", codes=4, epochs=1, hidden=[32, 32],
                         canonical_yaw=True, canonical_roll=True, roll_input=False, azimuth_input=False)
    m = gp.train(ur5, data, cfg, progress=False)
    assert m.config.canonical_roll and not m.config.roll_input
    q = data.q[:50]
    # The hand turned about the last joint's axis by b: the same targets as FK(q + b e6).
    b = -0.9
    q2 = q.copy()
    q2[:, 5] += b
    qa = m.predict(ur5.fk(q), n_samples=2, seed=4).reshape(-1, 6)
    qb = m.predict(ur5.fk(q2), n_samples=2, seed=4).reshape(-1, 6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (qb[:, 5] - qa[:, 5] - b))), 0.0, atol=1e-4)
    np.testing.assert_allclose(np.angle(np.exp(1j * (qb[:, :5] - qa[:, :5]))), 0.0, atol=1e-4)
    m.save(tmp_path / "roll.safetensors")
    back = gp.IkModel.load(tmp_path / "roll.safetensors")
    assert back.config.canonical_roll
    np.testing.assert_array_equal(back.predict(ur5.fk(q), n_samples=2, seed=4).reshape(-1, 6), qa)
    # Position targets have no hand to turn.
    with pytest.raises(gp.ConfigError, match="canonical_roll"):
        gp.TrainConfig(canonical_roll=True)
    # A prismatic last joint does not turn the hand.
    slide = gp.Robot.from_urdf(_two_joint_urdf("slide", "0 0 1", "prismatic", "0.3 0 0", "1 0 0", (0, 0.2)))
    with pytest.raises(gp.ConfigError, match="canonical_roll"):
        gp.train(slide, gp.generate_dataset(slide, 100, seed=0),
                 gp.TrainConfig(epochs=1, target="pose", mode="gan", canonical_roll=True), progress=False)


def test_with_robot_gives_the_shipped_panda_an_obstacle_to_avoid(tmp_path):
    m = gp.IkModel.pretrained("panda")
    r = m.robot  # a copy: adding to it leaves the model as it was
    r.add_sphere([0.35, 0.0, 0.45], 0.12, name="ball")
    assert not m.robot.obstacles and r.obstacles
    scene = m.with_robot(r)
    ds = gp.generate_dataset(m.robot, 40, seed=23)
    poses = m.robot.fk(ds.q)
    plain = m.solve(poses, n_solutions=8)
    hits = r.in_collision(plain.q[plain.valid])
    assert hits.any()  # the scene matters for these poses
    s = scene.solve(poses, n_solutions=8)
    assert s.valid.any(axis=1).sum() >= 30
    assert not r.in_collision(s.q[s.valid]).any()
    # the scene travels with the model file
    scene.save(tmp_path / "scene.safetensors")
    back = gp.IkModel.load(tmp_path / "scene.safetensors")
    assert len(back.robot.obstacles) == 1
    with pytest.raises(gp.InvalidValueError, match="differs from the model's"):
        m.with_robot(gp.Robot.preset("ur5"))


def test_the_shipped_panda_samples_its_most_accurate_code_first():
    m = gp.IkModel.pretrained("panda")
    order, med = m.code_order, m.code_error_median
    assert sorted(order) == list(range(m.config.codes)) and (np.diff(med) >= 0).all()
    # On poses the ranking never saw, code 0 (what predict(pose, 1) returns) is more accurate
    # than the codes taken together.
    poses = m.robot.fk(gp.generate_dataset(m.robot, 400, seed=2024).q)
    k = m.config.codes
    q = m.predict(poses, n_samples=k, seed=5)
    err = np.linalg.norm(m.robot.fk(q.reshape(-1, 7))[:, :3, 3].reshape(len(poses), k, 3) - poses[:, None, :3, 3], axis=-1)
    per_code = np.median(err, axis=0)
    assert per_code[0] < np.median(err), per_code
    assert per_code[0] <= np.sort(per_code)[2], per_code


def test_the_shipped_panda_decodes_joint_1_past_its_limit_by_the_shoulder_flip():
    # Joint 1 is predicted relative to the target's azimuth, so some codes put it in the gap
    # behind the Panda's +-2.8973 rad. Decoding takes (q1 + pi, -q2, q3 + pi) there, the same
    # pose, so few samples end clamped on joint 1 (7.3 % of them before the flip).
    m = gp.IkModel.pretrained("panda")
    r = m.robot
    poses = r.fk(gp.generate_dataset(r, 400, seed=31).q)
    q = m.predict(poses, n_samples=m.config.codes, seed=3).reshape(-1, 7)
    lim = np.asarray(r.joint_limits)
    assert ((q >= lim[:, 0]) & (q <= lim[:, 1])).all()
    at_1 = np.isclose(q[:, 0], lim[0, 0], atol=1e-9) | np.isclose(q[:, 0], lim[0, 1], atol=1e-9)
    assert at_1.mean() < 0.04, at_1.mean()
    # The premise, on this robot: the flip reaches the same hand pose from the other side of
    # the shoulder (what src/gan/canon.rs's euler_flips checks before decoding takes it).
    f = q.copy()
    f[:, 0] += np.pi
    f[:, 1] *= -1
    f[:, 2] += np.pi
    np.testing.assert_allclose(r.fk(f), r.fk(q), atol=1e-9)


def test_a_two_stage_generator_keeps_both_turns_is_saved_and_checks_the_config(tmp_path):
    # lead_hidden: a lead network gives the last joint, the main one the others given where
    # that angle puts the last joint's parent link. The lead features are taken in the
    # canonical frame, so turning the target about the base z axis still turns joint 1 alone,
    # and turning the hand about the last joint's axis turns the last joint alone.
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 600, seed=2)
    cfg = gp.TrainConfig(target="pose", mode="gan", codes=4, epochs=1, hidden=[32, 32], canonical_yaw=True,
                         azimuth_input=False, canonical_roll=True, roll_input=False)
    assert cfg.lead_hidden == []
    assert gp.IkModel.pretrained("panda").config.lead_hidden == [64, 64], "the shipped Panda model has a lead stage"
    plain = gp.train(ur5, data, cfg, progress=False)
    m = gp.train(ur5, data, cfg.replace(lead_hidden=[16]), progress=False)
    assert m.config.lead_hidden == [16]
    T = ur5.fk(data.q[:50])
    qa = _assert_joint_1_turns_with_the_target(m, T, 0.8)
    assert not np.allclose(qa, plain.predict(T, n_samples=2, seed=4).reshape(-1, 6))
    q2 = data.q[:50].copy()
    q2[:, 5] += -0.9
    qb = m.predict(ur5.fk(q2), n_samples=2, seed=4).reshape(-1, 6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (qb[:, 5] - qa[:, 5] + 0.9))), 0.0, atol=1e-4)
    np.testing.assert_allclose(np.angle(np.exp(1j * (qb[:, :5] - qa[:, :5]))), 0.0, atol=1e-4)
    m.save(tmp_path / "lead.safetensors")
    back = gp.IkModel.load(tmp_path / "lead.safetensors")
    np.testing.assert_array_equal(back.predict(T, n_samples=2, seed=4).reshape(-1, 6), qa)
    sol = back.solve(T[:10], n_solutions=2)
    assert (sol.position_error[sol.valid] <= 1e-6).all()
    with pytest.raises(gp.ConfigError, match="lead_hidden"):
        gp.TrainConfig(lead_hidden=[8])  # position targets
    with pytest.raises(gp.ConfigError, match="lead_hidden"):
        gp.TrainConfig(target="pose", lead_hidden=[8, 0])
    two = gp.Robot.from_urdf(_two_joint_urdf("two", "0 0 1", "revolute", "0 0 0.3", "0 1 0", (-2, 2)))
    with pytest.raises(gp.ConfigError, match="lead_hidden"):
        gp.train(two, gp.generate_dataset(two, 100, seed=0),
                 gp.TrainConfig(epochs=1, target="pose", lead_hidden=[8]), progress=False)


def test_the_weight_average_ends_the_run_and_is_checked():
    # ema_decay: the fine-tuning phase keeps a moving average of the generator's weights and
    # a finished run ends on it; the training itself is the same (same losses per epoch).
    ur5 = gp.Robot.preset("ur5")
    data = gp.generate_dataset(ur5, 600, seed=2)
    cfg = gp.TrainConfig(target="pose", mode="gan", codes=2, epochs=3, finetune_epochs=2, hidden=[16, 16])
    assert cfg.ema_decay == 0.0
    plain = gp.train(ur5, data, cfg, progress=False)
    avg = gp.train(ur5, data, cfg.replace(ema_decay=0.9), progress=False)
    assert avg.config.ema_decay == 0.9
    np.testing.assert_array_equal(avg.history["g_loss"], plain.history["g_loss"])
    T = ur5.fk(data.q[:20])
    assert not np.array_equal(avg.predict(T, n_samples=2, seed=1), plain.predict(T, n_samples=2, seed=1))
    for bad in (1.0, -0.5):
        with pytest.raises(gp.ConfigError, match="ema_decay"):
            gp.TrainConfig(target="pose", finetune_epochs=2, epochs=3, ema_decay=bad)
    with pytest.raises(gp.ConfigError, match="ema_decay"):
        gp.TrainConfig(target="pose", ema_decay=0.9)  # no fine-tuning phase
