"""Full-pose IK benchmark (issue 13): this solver seeded by its generator, the same polish
seeded uniformly (the ablation without the generator), and — when installed — the peers
roboticstoolbox-python (`Robot.ik_LM`, C++ Levenberg–Marquardt, on up to 2 000 poses, and
`Robot.ikine_LM`, its Python Levenberg–Marquardt, on up to 200; joint limits on, no collision
checks) on the same random reachable poses, in one run on this machine.

    python benches/bench_pose.py [--robot panda|ur5] [--model FILE] [--n 10000] [--seed 12345]

Reports: success at 1e-6 m / 1e-6 rad (ours: also in limits and collision-free), time to the
first solution of one target (median / p99), batch throughput (targets/s, all cores), time for
1 000 solutions asked of one target (how many distinct ones exist and are found, how long),
and pyswarms (global-best PSO on the same pose cost), and whether the peer's results collide (checked with
this project's capsules). Published anchors (cited, not measured): IKFlow raw 5.4 mm / 2.0°,
1 000 solutions 34 ms (GPU), +LM ≈ 0.19 s; PAIK 2.9 mm / 1.5°; TRAC-IK Panda 99.88 % in
0.37 ms mean (1e-5, 5 ms timeout, no collisions); cuRobo v2 ≈ 37 000 collision-free IK/s (GPU).
The peers that draw random restarts are seeded from --seed (`ikine_LM` per pose, pyswarms through
NumPy's global generator), so two runs give the same peer rows; the C++ `ik_LM` takes no seed.
"""
import argparse
import json
import time

import numpy as np

import ganpso_rs as gp


def pct(v, p):
    return float(np.percentile(np.asarray(v), p)) if len(v) else float("nan")


# 1 000 solutions asked of each of the first MANY_POSES poses, distinct by these thresholds
# (largest wrapped joint difference, rad).
MANY_DISTINCT = (0.1, 0.005)
MANY_POSES = 20


def pyswarms_peer(robot, poses, seed, length=0.2, particles=50, iters=300):
    """pyswarms' global-best PSO on this solver's pose cost |dp|^2 + (L w)^2 (the cost of
    the polish), FK by this package; success as for ours (1e-6 m / 1e-6 rad, collision-free).
    pyswarms draws from NumPy's global generator: it is seeded with `seed + k` before pose k,
    so two runs give the same swarms."""
    try:
        import pyswarms as ps
    except ImportError:
        return None
    lim = np.asarray(robot.joint_limits)
    ok, times = 0, []
    for k, T in enumerate(poses):
        def cost(x):
            F = robot.fk(x)
            dp = F[:, :3, 3] - T[:3, 3]
            R = np.einsum("ij,njk->nik", T[:3, :3].T, F[:, :3, :3])
            ang = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
            return (dp ** 2).sum(1) + (length * ang) ** 2
        # The constructor draws the initial swarm, so the seed goes before it.
        np.random.seed(seed + k)
        opt = ps.single.GlobalBestPSO(n_particles=particles, dimensions=lim.shape[0],
                                      options={"c1": 1.5, "c2": 1.5, "w": 0.7}, bounds=(lim[:, 0], lim[:, 1]))
        t = time.perf_counter()
        _, q = opt.optimize(cost, iters=iters, verbose=False)
        times.append((time.perf_counter() - t) * 1e6)
        F = robot.fk(q)
        ang = np.arccos(np.clip((np.trace(T[:3, :3].T @ F[:3, :3]) - 1) / 2, -1, 1))
        if np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 1e-6 and ang <= 1e-6 and not robot.in_collision(q):
            ok += 1
    return {"peer": f"pyswarms {ps.__version__} GlobalBestPSO {particles}x{iters} on the pose cost",
            "success": ok / len(poses), "first_median_us": pct(times, 50), "first_p99_us": pct(times, 99),
            "poses": len(poses)}


def ours(model, poses, n_timed):
    out = {}
    for seeds in ["generator", "uniform"]:
        kw = {} if seeds == "generator" else {"seeds": seeds}
        t = time.perf_counter()
        sol = model.solve(poses, n_solutions=1, explore=0, **kw)
        batch = len(poses) / (time.perf_counter() - t)
        times = []
        for T in poses[:n_timed]:
            t = time.perf_counter()
            model.solve(T, n_solutions=1, explore=0, **kw)
            times.append((time.perf_counter() - t) * 1e6)
        many = {}
        for delta in MANY_DISTINCT:
            counts, secs = [], []
            for T in poses[:MANY_POSES]:
                t = time.perf_counter()
                m = model.solve(T, n_solutions=1000, distinct=delta, **kw)
                secs.append(time.perf_counter() - t)
                counts.append(int(m.valid.sum()))
            many[str(delta)] = {"median_count": float(np.median(counts)), "max_count": int(max(counts)),
                                "median_ms": 1e3 * float(np.median(secs)),
                                "ms_per_solution": 1e3 * sum(secs) / max(1, sum(counts))}
        out[seeds] = {
            "success": float(sol.reachable.mean()),
            "first_median_us": pct(times, 50),
            "first_p99_us": pct(times, 99),
            "batch_per_s": batch,
            "many": many,
        }
    return out


def rtb_peer(robot_name, q, n_timed, seed, method="ik_LM"):
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    # The DH models (the URDF ones fetch meshes from GitHub, unreachable here). Their
    # kinematics differ slightly from the presets' (Panda: hand as tool), so each solver gets
    # the poses of its own FK of the same configurations.
    peer = {"panda": rtb.models.DH.Panda, "ur5": rtb.models.DH.UR5}[robot_name]().ets()
    Ts = [peer.fkine(qi) for qi in q]
    ok, times = 0, []
    sols = []
    for i, T in enumerate(Ts):
        t = time.perf_counter()
        # ikine_LM's restarts draw from a generator it is given the seed of (pose i:
        # seed + i); the C++ ik_LM takes no seed.
        kw = {"seed": seed + i} if method == "ikine_LM" else {}
        r = getattr(peer, method)(T.A, tol=1e-12, joint_limits=True, **kw)
        dt = (time.perf_counter() - t) * 1e6
        if i < n_timed:
            times.append(dt)
        qs, success = r.q, r.success
        if success:
            E = np.linalg.inv(T.A) @ peer.fkine(qs).A
            ang = np.arccos(np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1))
            if np.linalg.norm(E[:3, 3]) <= 1e-6 and ang <= 1e-6:
                ok += 1
                sols.append(qs)
    return {"peer": f"roboticstoolbox {rtb.__version__} DH {robot_name} ets().{method}", "success": ok / len(Ts),
            "first_median_us": pct(times, 50), "first_p99_us": pct(times, 99), "solutions": np.array(sols)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="ur5", choices=["ur5", "panda"])
    ap.add_argument("--model", default=None, help="model file (default: IkModel.pretrained(robot))")
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--timed", type=int, default=500)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--pyswarms", type=int, default=50, help="poses given to the pyswarms peer (slow)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    model = gp.IkModel.load(a.model) if a.model else gp.IkModel.pretrained(a.robot)
    robot = model.robot
    q = gp.generate_dataset(robot, a.n, seed=a.seed).q
    poses = robot.fk(q)
    res = {"robot": a.robot, "poses": a.n, "threads": gp.num_threads(), "ours": ours(model, poses, a.timed)}
    ev = gp.evaluate(model, n=min(a.n, 1000), seed=a.seed + 1, n_solutions=8)
    res["raw_generator"] = ev["raw"]
    # The C++ LM on up to 2 000 poses, the Python ikine_LM (ms per pose) on up to 200.
    for key, method, n_peer in [("peer", "ik_LM", 2000), ("peer_ikine", "ikine_LM", 200)]:
        peer = rtb_peer(a.robot, q[: min(a.n, n_peer)], a.timed, a.seed, method)
        if peer is not None:
            sols = peer.pop("solutions")
            peer["colliding_share"] = float(robot.in_collision(sols).mean()) if len(sols) else float("nan")
            peer["poses"] = min(a.n, n_peer)
            res[key] = peer
    swarm = pyswarms_peer(robot, poses[: a.pyswarms], a.seed) if a.pyswarms > 0 else None
    if swarm is not None:
        res["pyswarms"] = swarm
    if a.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{a.robot}: {a.n} random reachable poses (seed {a.seed}), {res['threads']} threads")
    r = res["raw_generator"]
    print(f"raw generator ({r['samples_per_pose']} samples per pose, one per code): median {r['median_mm']:.1f} mm / "
          f"{r['median_deg']:.2f} deg, outside the limits (clamped) {100 * r['outside_limits']:.1f} %, "
          f"colliding {100 * r['colliding']:.1f} %; code 0 alone (predict(pose, 1)) {r['code0_median_mm']:.1f} mm / "
          f"{r['code0_median_deg']:.2f} deg")
    if r.get("correction_pass"):
        print(f"  (after the correction pass; the first pass alone: median {r['first_pass_median_mm']:.1f} mm / "
              f"{r['first_pass_median_deg']:.2f} deg, colliding {100 * r['first_pass_colliding']:.1f} %)")
    print("| solver | success | first median µs | first p99 µs | batch /s |")
    print("|---|---|---|---|---|")
    for k, v in res["ours"].items():
        print(f"| ours, {k} seeds | {100 * v['success']:.2f} % | {v['first_median_us']:.1f} | {v['first_p99_us']:.0f} | "
              f"{v['batch_per_s']:.0f} |")
    for key in ["peer", "peer_ikine"]:
        if key not in res:
            continue
        p = res[key]
        print(f"| {p['peer']} ({p['poses']} poses) | {100 * p['success']:.2f} % | {p['first_median_us']:.1f} | "
              f"{p['first_p99_us']:.0f} | — |  (colliding: {100 * p['colliding_share']:.1f} % of its solutions)")
        o = res["ours"]["generator"]["first_median_us"]
        print(f"ratio, first-solution median: {p['peer'].split()[-1]} / ours = {p['first_median_us'] / o:.1f}x")
    if "pyswarms" in res:
        p = res["pyswarms"]
        print(f"| {p['peer']} ({p['poses']} poses) | {100 * p['success']:.2f} % | {p['first_median_us']:.0f} | "
              f"{p['first_p99_us']:.0f} | — |")
    print(f"1 000 solutions asked of each of {MANY_POSES} poses (distinct = largest wrapped joint difference):")
    for k, v in res["ours"].items():
        for delta, m in v["many"].items():
            print(f"  {k} seeds, distinct >= {delta} rad: median {m['median_count']:.0f} (max {m['max_count']}) "
                  f"solutions in {m['median_ms']:.1f} ms median, {m['ms_per_solution']:.3f} ms per solution")


if __name__ == "__main__":
    main()
