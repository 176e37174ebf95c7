"""ganpso_rs: learned, collision-free inverse kinematics (GAN + PSO) with a Rust core.

Quick start::

    >>> import numpy as np, ganpso_rs as gp
    >>> robot = gp.Robot.preset("paper-arm")
    >>> x = robot.position(np.array([0.3, 0.5, -0.4]))
    >>> branches = robot.analytic_ik(x)          # (4, 3), NaN rows for absent branches
    >>> bool(np.allclose(robot.position(branches[0]), x))
    True
"""

from . import errors
from ._core import Dataset, Robot, generate_dataset, __version__
from .errors import (
    CallbackError,
    ConfigError,
    ConvergenceError,
    GanpsoError,
    GanpsoIOError,
    InvalidValueError,
    JointLimitError,
    ModelFileError,
    ShapeError,
)

__all__ = [
    "__version__",
    "Robot",
    "Dataset",
    "generate_dataset",
    "errors",
    "GanpsoError",
    "InvalidValueError",
    "ShapeError",
    "JointLimitError",
    "ModelFileError",
    "GanpsoIOError",
    "ConfigError",
    "ConvergenceError",
    "CallbackError",
]
