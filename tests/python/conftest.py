import numpy as np
import pytest

import ganpso_rs as gp


@pytest.fixture(scope="session")
def arm():
    return gp.Robot.preset("paper-arm")


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def random_q(robot, n, rng):
    lim = robot.joint_limits
    return rng.uniform(lim[:, 0], lim[:, 1], size=(n, robot.dof))
