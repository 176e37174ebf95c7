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
from .sweep import sweep, tune
from ._core import (
    Dataset,
    IkModel,
    PsoConfig,
    Robot,
    Solutions,
    Swarm,
    TrainConfig,
    __version__,
    branch_coverage,
    centroid_gap,
    collision_rate,
    error_stats,
    evaluate,
    generate_dataset,
    grmse_percent,
    memory_budget,
    mmd2,
    num_threads,
    pso_minimize,
    set_memory_budget,
    train,
    ur_branch_coverage,
    tune_bounds,
    tune_decode,
    tune_trial,
)
from .errors import (
    CallbackError,
    ConfigError,
    ConvergenceError,
    GanpsoError,
    GanpsoIOError,
    InvalidValueError,
    JointLimitError,
    ModelFileError,
    ResourceLimitError,
    ShapeError,
)

__all__ = [
    "__version__",
    "Robot",
    "Dataset",
    "generate_dataset",
    "TrainConfig",
    "PsoConfig",
    "train",
    "IkModel",
    "Solutions",
    "pso_minimize",
    "num_threads",
    "set_memory_budget",
    "memory_budget",
    "Swarm",
    "tune",
    "tune_bounds",
    "tune_decode",
    "tune_trial",
    "sweep",
    "error_stats",
    "grmse_percent",
    "branch_coverage",
    "mmd2",
    "ur_branch_coverage",
    "centroid_gap",
    "collision_rate",
    "evaluate",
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
    "ResourceLimitError",
]
