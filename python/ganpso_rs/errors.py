"""Exception tree of ganpso_rs. Every error raised by the native core is one of these.

``GanpsoError`` is the base; the subclasses also derive from the matching built-in
exception, so ``except ValueError`` keeps working for bad input.
"""


class GanpsoError(Exception):
    """Base class of every ganpso_rs error."""


class InvalidValueError(GanpsoError, ValueError):
    """A value is NaN/inf, out of range, or otherwise invalid (the message names it)."""


class ShapeError(InvalidValueError):
    """An array has the wrong shape or dof."""


class JointLimitError(InvalidValueError):
    """A joint value lies outside the robot's limits."""


class ModelFileError(GanpsoError, ValueError):
    """A model, dataset or checkpoint file is corrupt, truncated or for something else."""


class GanpsoIOError(GanpsoError, OSError):
    """An operating-system I/O failure (missing file, permissions)."""


class ConfigError(InvalidValueError):
    """A configuration key is unknown or has a bad value.

    The rule, the same for every config: a bad field of ``TrainConfig`` or ``PsoConfig``
    (also when given as keywords, e.g. ``pso_minimize(..., inertia=-1)`` or
    ``TrainConfig(pso={...})``) is a ``ConfigError`` naming the field; a bad argument of a
    function or method (solve options, counts, seeds) is an ``InvalidValueError``; a size above
    its stated limit is a ``ResourceLimitError``. All three are ``InvalidValueError``s."""


class ConvergenceError(GanpsoError, RuntimeError):
    """An iterative method did not converge where that was required."""


class CallbackError(GanpsoError, RuntimeError):
    """A user callback failed."""


class ResourceLimitError(InvalidValueError):
    """A size above its stated limit, or a request whose memory would exceed the budget
    (``gp.set_memory_budget``); the message says how much it would need."""


__all__ = [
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
