"""How many distinct exact collision-free solutions does a Panda pose have? An independent check
of `solve(T, n_solutions=1000, distinct=d)`'s count (issue 13).

A 7-joint arm's solutions of one pose form curves (the self-motion). This script finds them
without the solver: it sweeps one joint over its range on a fine grid and, at each value,
solves the other six for the pose by a batched damped least-squares in NumPy (FK and Jacobians
from the package; seeds: the previous grid value's solutions, continued, plus fresh uniform
draws), keeping the exact ones (1e-6 m / 1e-6 rad) that are inside the limits and
collision-free; by default joints 3 and 7, one after the other (a curve along which the swept
joint barely moves is sampled sparsely by that sweep: on one pose joint 7 stays within 0.06 rad
while joint 3 turns). From the points of both sweeps it reports

- `packed`: a greedy packing of them at the threshold (pairwise largest wrapped joint
  difference >= d) - a set of that many distinct solutions exists (a lower bound);
- `length/d`: the curves' summed length (largest joint change between neighbouring grid
  values, summed; the larger of the two sweeps) over d, plus one per piece - about the most
  any set could hold;
- `solver`: what `solve` returned for the same pose, and its time.

    python benches/self_motion.py [--poses 20] [--first 0] [--distinct 0.005] [--joints 3,7] [--step 0.002]

The poses are the first ones of `benches/bench_pose.py` (FK of `generate_dataset(robot, 10000,
seed)`). Slow (about two minutes per pose): it is a check, not a benchmark.
"""
import argparse
import time

import numpy as np

import ganpso_rs as gp

TOL = 1e-6


def rot_log(R):
    """Rotation vectors of (N, 3, 3) rotations (base frame), and their angles."""
    tr = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)
    ang = np.arccos(tr)
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    s = np.sin(ang)
    scale = np.where(s > 1e-9, ang / np.maximum(s, 1e-12), 1.0)
    return v * scale[:, None], ang


def residual(robot, T, q):
    """The 6-D residual (position, rotation vector of R_t R^T) of each row, and its angle."""
    F = robot.fk(q)
    dp = T[:3, 3] - F[:, :3, 3]
    w, ang = rot_log(np.einsum("ij,nkj->nik", T[:3, :3], F[:, :3, :3]))
    return np.concatenate([dp, w], 1), ang


def solve_fixed(robot, T, q, lim, j, iters=150):
    """Damped least-squares on the other six joints with joint `j` held; clipped into the limits."""
    q = q.copy()
    free = [k for k in range(q.shape[1]) if k != j]
    lam = 1e-4
    for _ in range(iters):
        e, _ = residual(robot, T, q)
        J = robot.jacobian(q)[:, :, free]
        A = J @ np.transpose(J, (0, 2, 1)) + lam * np.eye(6)
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        big = np.abs(dq).max(1, keepdims=True)
        dq *= np.minimum(1.0, 0.3 / np.maximum(big, 1e-300))
        q[:, free] = np.clip(q[:, free] + dq, lim[free, 0], lim[free, 1])
    e, ang = residual(robot, T, q)
    return q, (np.linalg.norm(e[:, :3], axis=1) <= TOL) & (ang <= TOL)


def wrapped_max(a, b):
    d = np.abs(a - b) % (2 * np.pi)
    return np.minimum(d, 2 * np.pi - d).max(-1)


def dedupe(q, eps=1e-4):
    keep = []
    for x in q:
        if all(wrapped_max(x, k) > eps for k in keep):
            keep.append(x)
    return np.array(keep).reshape(-1, q.shape[1])


def sweep(robot, T, j, step, fresh, rng):
    """Joint `j` over its range in steps of `step`; the exact collision-free solutions at
    each value (a list of arrays)."""
    lim = np.asarray(robot.joint_limits)
    grid = np.arange(lim[j, 0], lim[j, 1] + 1e-12, step)
    rows, prev = [], np.zeros((0, robot.dof))
    for v in grid:
        seeds = rng.uniform(lim[:, 0], lim[:, 1], size=(fresh, robot.dof))
        seeds = np.concatenate([prev, seeds]) if len(prev) else seeds
        seeds[:, j] = v
        q, ok = solve_fixed(robot, T, seeds, lim, j)
        exact = dedupe(q[ok])
        rows.append(exact[~robot.in_collision(exact)] if len(exact) else exact)
        # Every exact solution is continued (colliding ones too, so that a curve crossing a
        # contact is followed beyond it).
        prev = exact
    return rows


def length_estimate(rows, d, step):
    """Sum over neighbouring grid values of the largest joint change between matched points
    (each point to its nearest on the next row, if within a few steps); pieces = unmatched starts."""
    length, pieces = 0.0, 0
    for a, b in zip(rows, rows[1:] + [rows[0][:0]]):
        for x in a:
            if len(b):
                dist = wrapped_max(b, x)
                j = int(np.argmin(dist))
                if dist[j] < 50 * step:
                    length += dist[j]
                    continue
            pieces += 1
    return length / d + pieces


def greedy_pack(points, d):
    kept = np.zeros((0, points.shape[1]))
    for x in points:
        if len(kept) == 0 or wrapped_max(kept, x).min() >= d:
            kept = np.concatenate([kept, x[None]])
    return len(kept)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--first", type=int, default=0, help="index of the first pose")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--distinct", type=float, default=0.005)
    ap.add_argument("--joints", default="3,7", help="the joints swept, one at a time (1-based)")
    ap.add_argument("--step", type=float, default=0.002, help="grid step of a swept joint (rad)")
    ap.add_argument("--fresh", type=int, default=8, help="uniform seeds per grid value")
    a = ap.parse_args()
    model = gp.IkModel.pretrained("panda")
    robot = model.robot
    poses = robot.fk(gp.generate_dataset(robot, 10000, seed=a.seed).q)
    joints = [int(j) - 1 for j in a.joints.split(",")]
    print(f"1 000 solutions asked at distinct = {a.distinct}; sweeps of joints {a.joints} in steps of {a.step} rad")
    print("pose | solver: count (ms) | sweeps: packed | length/d | points")
    for i in range(a.first, a.first + a.poses):
        T = poses[i]
        t = time.perf_counter()
        sol = model.solve(T, n_solutions=1000, distinct=a.distinct)
        ms = 1e3 * (time.perf_counter() - t)
        count = int(np.asarray(sol.valid).sum())
        pts, est = [], 0.0
        for j in joints:
            rows = sweep(robot, T, j, a.step, a.fresh, np.random.default_rng([a.seed, i, j]))
            pts += [r for r in rows if len(r)]
            est = max(est, length_estimate(rows, a.distinct, a.step))
        pts = np.concatenate(pts) if pts else np.zeros((0, robot.dof))
        packed = greedy_pack(pts, a.distinct) if len(pts) else 0
        print(f"{i} | {count} ({ms:.1f}) | {packed} | {est:.0f} | {len(pts)}", flush=True)


if __name__ == "__main__":
    main()
