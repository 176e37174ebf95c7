"""The correction pass of pose models: the shipped Panda model's, and `IkModel.with_correction`."""
import numpy as np
import pytest

import ganpso_rs as gp


@pytest.fixture(scope="module")
def panda():
    return gp.IkModel.pretrained("panda")


def test_the_shipped_panda_pass_is_reported_beside_the_first_pass(panda):
    cfg = panda.config
    assert cfg.correct_hidden == [128, 128] and cfg.correct_epochs == 25
    curve = panda.correct_val_error_median
    assert curve.shape == (26,) and curve[-1] < 0.8 * curve[0]
    loss = panda.correct_loss
    assert loss.shape == (25,) and np.all(np.isfinite(loss)) and loss[-1] < loss[0]
    ev = gp.evaluate(panda, n=60, seed=4242)
    raw = ev["raw"]
    assert raw["correction_pass"] is True
    assert raw["median_mm"] < raw["first_pass_median_mm"]
    assert raw["median_deg"] < raw["first_pass_median_deg"]
    assert ev["generator"]["unflagged_invalid"] == 0


def test_with_correction_fits_a_new_pass_and_leaves_the_model_alone(panda, tmp_path):
    robot = panda.robot
    data = gp.generate_dataset(robot, 1500, seed=31)
    poses = robot.fk(gp.generate_dataset(robot, 20, seed=32).q)
    before = panda.predict(poses, 8, seed=1)
    m = panda.with_correction(data, hidden=[8], epochs=1, lr=2e-3, lr_decay=1.0)
    np.testing.assert_array_equal(panda.predict(poses, 8, seed=1), before)
    assert m.config.correct_hidden == [8] and m.config.correct_epochs == 1 and m.config.correct_lr == 2e-3
    assert m.correct_val_error_median.shape == (2,) and m.correct_loss.shape == (1,)
    after = m.predict(poses, 8, seed=1)
    assert after.shape == before.shape and not np.array_equal(after, before)
    robot.check_limits(after.reshape(-1, robot.dof))  # raises JointLimitError otherwise
    path = tmp_path / "corrected.safetensors"
    m.save(path)
    np.testing.assert_array_equal(gp.IkModel.load(path).predict(poses, 8, seed=1), after)
    # The solver seeds from the first pass: its solutions are exact whichever pass fitted.
    sol = m.solve(poses[:5], n_solutions=2)
    assert sol.valid[:, 0].all()


def test_with_correction_refuses_bad_settings(panda):
    data = gp.generate_dataset(panda.robot, 300, seed=33)
    with pytest.raises(gp.ConfigError, match="correct_epochs"):
        panda.with_correction(data, epochs=0)
    with pytest.raises(gp.ConfigError, match="correct_hidden"):
        panda.with_correction(data, hidden=[8, 0], epochs=1)
    with pytest.raises(gp.ConfigError, match=r"correct_lr\b"):
        panda.with_correction(data, hidden=[8], epochs=1, lr=float("nan"))
    with pytest.raises(gp.ConfigError, match="correct_lr_decay"):
        panda.with_correction(data, hidden=[8], epochs=1, lr_decay=0.0)
    with pytest.raises(gp.ConfigError, match="correct_margin"):
        panda.with_correction(data, hidden=[8], epochs=1, margin=-1.0)
    with pytest.raises(gp.ConfigError, match="correct_margin"):
        panda.with_correction(data, hidden=[8], epochs=1, margin=1e9)
    with pytest.raises(gp.InvalidValueError, match=">= 0"):
        panda.with_correction(data, hidden=[8, -4], epochs=1)
    with pytest.raises(TypeError):
        panda.with_correction(data, hidden="128", epochs=1)
    # A pass too large for the memory budget is refused before anything is allocated.
    with pytest.raises(gp.ResourceLimitError, match="correct_hidden"):
        panda.with_correction(data, hidden=[16384] * 64, epochs=1)
    with pytest.raises(gp.GanpsoError):
        panda.with_correction(gp.generate_dataset(gp.Robot.preset("paper-arm"), 300, seed=1), hidden=[8], epochs=1)
    arm = gp.Robot.preset("paper-arm")
    pos = gp.train(arm, gp.generate_dataset(arm, 500, seed=2), gp.TrainConfig(epochs=1, mode="gan"), progress=False)
    with pytest.raises(gp.ConfigError, match="pose"):
        pos.with_correction(gp.generate_dataset(arm, 300, seed=3), hidden=[8], epochs=1)
