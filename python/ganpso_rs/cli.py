"""The ``ganpso`` command (console script of ``pip install .``; also ``python -m ganpso_rs``).

It runs the Rust command line (``ganpso_rs.cli`` of the crate, the same code as the standalone
binary) through ``_core.cli_main``; ``reproduce`` and ``sweep`` are implemented in Python
(``ganpso_rs.reproduce.main`` / ``ganpso_rs.sweep.main``), ``pose-report`` (the pose
evaluation report with figures, ``ganpso_rs.reproduce.pose_main``), and ``demo`` (a kinematics
table, Python only) and ``panda`` are handled here. ``ganpso --help`` (``-h``, ``help``, or no
arguments) prints the Rust help followed by a section naming these Python-implemented commands.
"""

from __future__ import annotations

import sys
from typing import Optional

#: The commands implemented in Python, as the help lists them (the Rust help names only
#: ``reproduce`` and ``sweep``, which it hands to Python).
PYTHON_COMMANDS = (
    ("demo", "Kinematics and collision table of paper-arm (ganpso demo [--n N] [--seed S])"),
    ("panda", "Full-pose IK on the Franka Panda with the shipped model, N random poses (ganpso panda [N])"),
    ("pose-report", "Evaluation report of a pose model, with figures (ganpso pose-report --help)"),
    ("reproduce", "The paper's experiments, tables and figures (ganpso reproduce --help)"),
    ("sweep", "Many trainings from a JSON/TOML list of configs, locally or on Ray (ganpso sweep --help)"),
)


def python_commands_help() -> str:
    """The help section naming the Python-implemented commands, one line each."""
    w = max(len(c) for c, _ in PYTHON_COMMANDS)
    lines = ["Implemented in Python (this package; the standalone binary does not run them):"]
    lines += [f"  {c:<{w}}  {d}" for c, d in PYTHON_COMMANDS]
    return "\n".join(lines)


def main(argv: Optional[list[str]] = None) -> int:
    """Runs ``ganpso ARGS`` (default: ``sys.argv[1:]``) and returns the exit status."""
    from . import _core

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv in ([], ["-h"], ["--help"], ["help"]):
        # The Rust help (printed by the extension on the process's stdout), then ours.
        sys.stdout.flush()
        _core.cli_main(["--help"])
        print()
        print(python_commands_help())
        return 0 if argv else 2  # no command at all is a usage error
    if argv[:1] == ["demo"]:
        from .__main__ import demo_main

        return demo_main(argv[1:])
    if argv[:1] == ["panda"]:
        return panda_demo(argv[1:])
    if argv[:1] == ["pose-report"]:
        from .reproduce import pose_main

        try:
            return pose_main(argv[1:])
        except KeyboardInterrupt:
            return 130
    sys.stdout.flush()
    try:
        out = _core.cli_main(argv)
    except KeyboardInterrupt:
        return 130
    if isinstance(out, int):
        return out
    command, args = out
    if command == "reproduce":
        from .reproduce import main as run
    else:
        from .sweep import main as run
    return run(args)


def panda_demo(argv: list[str]) -> int:
    """``ganpso panda [N]``: full-pose IK on the Franka Panda with the shipped model — N
    random reachable poses, solved exactly and collision-free; prints a small table."""
    import time

    import numpy as np

    import ganpso_rs as gp

    try:
        n = int(argv[0]) if argv else 200
        if n < 1 or len(argv) > 1:
            raise ValueError
    except ValueError:
        print(f"ganpso panda: expected one positive count N, got {' '.join(argv)!r}", file=sys.stderr)
        return 2
    model = gp.IkModel.pretrained("panda")
    robot = model.robot
    # The dataset carries every sample's FK pose (collision-free, in-limit configurations).
    poses = gp.generate_dataset(robot, n, seed=2026).pose
    t = time.perf_counter()
    sol = model.solve(poses, n_solutions=8)
    dt = time.perf_counter() - t
    ok = sol.valid
    rows = [
        ("poses", f"{n}"),
        ("solved (<= 1e-6 m, 1e-6 rad, in limits, collision-free)", f"{100 * sol.reachable.mean():.2f} %"),
        ("distinct solutions per pose (of 8)", f"{sol.count.mean():.2f}"),
        ("largest position error", f"{np.nanmax(sol.position_error[ok]):.2e} m"),
        ("largest orientation error", f"{np.nanmax(sol.orientation_error[ok]):.2e} rad"),
        ("colliding among returned", f"{int(robot.in_collision(sol.q[ok]).sum())}"),
        ("time, all poses x 8 solutions", f"{dt * 1e3:.1f} ms"),
    ]
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
