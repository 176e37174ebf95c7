"""``python -m ganpso_rs <command>``: the same command line as ``ganpso`` (``ganpso_rs.cli``):
dataset, train, eval, solve, trajectory, tune, reproduce, sweep; plus ``demo`` (forward/inverse
kinematics and collision checks of paper-arm, as a table).
"""

import argparse
import sys
import time

import numpy as np

from .cli import main  # noqa: F401  (the command line; kept importable from here)


def demo(args) -> int:
    import ganpso_rs as gp

    robot = gp.Robot.preset("paper-arm")
    rng = np.random.default_rng(args.seed)
    lim = robot.joint_limits
    q = rng.uniform(lim[:, 0], lim[:, 1], size=(args.n, 3))
    t0 = time.perf_counter()
    x = robot.position(q)
    t_fk = time.perf_counter() - t0
    t0 = time.perf_counter()
    branches = robot.analytic_ik(x)
    t_ik = time.perf_counter() - t0
    coll = robot.in_collision(q)
    present = ~np.isnan(branches[..., 0])
    flat = branches[present]
    err = np.linalg.norm(robot.position(flat) - np.repeat(x[:, None], 4, axis=1)[present], axis=1)
    free_branches = (~robot.in_collision(flat)).astype(float)
    per_target = np.zeros(present.shape)
    per_target[present] = free_branches
    rows = [
        ("configurations", f"{args.n}"),
        ("colliding fraction of the joint box", f"{coll.mean():.3f}"),
        ("FK throughput", f"{args.n / t_fk / 1e6:.1f} M configs/s"),
        ("analytic IK throughput", f"{args.n / t_ik / 1e6:.1f} M targets/s"),
        ("mean branches per target", f"{present.sum(1).mean():.2f}"),
        ("mean collision-free branches per target", f"{per_target.sum(1).mean():.2f}"),
        ("IK round-trip max error", f"{err.max() * 1e3:.2e} mm"),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"| {'paper-arm'.ljust(w)} | value |")
    print(f"|{'-' * (w + 2)}|-------|")
    for k, v in rows:
        print(f"| {k.ljust(w)} | {v} |")
    return 0


def demo_main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="ganpso demo", description="kinematics and collision table of paper-arm")
    p.add_argument("--n", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    return demo(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
