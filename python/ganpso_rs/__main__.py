"""Command line of the Python package: ``python -m ganpso_rs <command>``.

Commands:
  demo        forward/inverse kinematics and collision checks of paper-arm, as a table
  reproduce   the paper's experiments (GAN vs GAN-PSO 50/100, 3 600 / 7 200 samples):
              results.md, results.json and figures into --out; prints the table
"""

import argparse
import sys
import time

import numpy as np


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


def reproduce(args) -> int:
    from .reproduce import run

    kind = "tiny" if args.tiny else ("quick" if args.quick else "full")
    res = run(args.out, kind=kind, seed=args.seed, progress=not args.no_progress)
    print(res["table"])
    print(f"\n{res['schedule']} run: {res['wall_time_s']:.1f} s; results in {args.out}/results.md")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m ganpso_rs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="kinematics and collision table of paper-arm")
    d.add_argument("--n", type=int, default=200_000)
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(fn=demo)
    r = sub.add_parser("reproduce", help="the paper's experiments, tables and figures")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--quick", action="store_true", help="short schedule (about 3 minutes on 2 cores)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    r.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # a few seconds, for tests
    r.set_defaults(fn=reproduce)
    args = p.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
