"""Full-pose IK benchmark (issue 13): this solver seeded by its generator, the same polish
seeded uniformly (the ablation without the generator), and — when installed — the peers
roboticstoolbox-python (`Robot.ik_LM`, C++ Levenberg–Marquardt, joint limits on, no collision
checks) on the same random reachable poses, in one run on this machine.

    python benches/bench_pose.py [--robot panda|ur5] [--model FILE] [--n 10000] [--seed 12345]

Reports: success at 1e-6 m / 1e-6 rad (ours: also in limits and collision-free), time to the
first solution of one target (median / p99), batch throughput (targets/s, all cores), time for
1 000 distinct solutions of one target, and whether the peer's results collide (checked with
this project's capsules). Published anchors (cited, not measured): IKFlow raw 5.4 mm / 2.0°,
1 000 solutions 34 ms (GPU), +LM ≈ 0.19 s; PAIK 2.9 mm / 1.5°; TRAC-IK Panda 99.88 % in
0.37 ms mean (1e-5, 5 ms timeout, no collisions); cuRobo v2 ≈ 37 000 collision-free IK/s (GPU).
"""
import argparse
import json
import time

import numpy as np

import ganpso_rs as gp


def pct(v, p):
    return float(np.percentile(np.asarray(v), p)) if len(v) else float("nan")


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
        T0 = poses[0]
        t = time.perf_counter()
        many = model.solve(T0, n_solutions=1000, candidates=4000, explore=8, **kw)
        t_many = time.perf_counter() - t
        out[seeds] = {
            "success": float(sol.reachable.mean()),
            "first_median_us": pct(times, 50),
            "first_p99_us": pct(times, 99),
            "batch_per_s": batch,
            "solutions_of_one_target": int(many.valid.sum()),
            "seconds_for_them": t_many,
        }
    return out


def rtb_peer(robot_name, q, n_timed):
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
        r = peer.ik_LM(T.A, tol=1e-12, joint_limits=True)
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
    return {"peer": f"roboticstoolbox {rtb.__version__} DH {robot_name} ets().ik_LM", "success": ok / len(Ts),
            "first_median_us": pct(times, 50), "first_p99_us": pct(times, 99), "solutions": np.array(sols)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="ur5", choices=["ur5", "panda"])
    ap.add_argument("--model", default=None, help="model file (default: IkModel.pretrained(robot))")
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--timed", type=int, default=500)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    model = gp.IkModel.load(a.model) if a.model else gp.IkModel.pretrained(a.robot)
    robot = model.robot
    q = gp.generate_dataset(robot, a.n, seed=a.seed).q
    poses = robot.fk(q)
    res = {"robot": a.robot, "poses": a.n, "threads": gp.num_threads(), "ours": ours(model, poses, a.timed)}
    ev = gp.evaluate(model, n=min(a.n, 1000), seed=a.seed + 1, n_solutions=8)
    res["raw_generator"] = ev["raw"]
    peer = rtb_peer(a.robot, q[: min(a.n, 2000)], a.timed)
    if peer is not None:
        sols = peer.pop("solutions")
        peer["colliding_share"] = float(robot.in_collision(sols).mean()) if len(sols) else float("nan")
        res["peer"] = peer
    if a.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{a.robot}: {a.n} random reachable poses (seed {a.seed}), {res['threads']} threads")
    r = res["raw_generator"]
    print(f"raw generator: median {r['median_mm']:.1f} mm / {r['median_deg']:.2f} deg, colliding {100 * r['colliding']:.1f} %")
    print("| solver | success | first median µs | first p99 µs | batch /s | 1000 sols of one pose |")
    print("|---|---|---|---|---|---|")
    for k, v in res["ours"].items():
        print(f"| ours, {k} seeds | {100 * v['success']:.2f} % | {v['first_median_us']:.1f} | {v['first_p99_us']:.0f} | "
              f"{v['batch_per_s']:.0f} | {v['solutions_of_one_target']} in {1e3 * v['seconds_for_them']:.1f} ms |")
    if "peer" in res:
        p = res["peer"]
        print(f"| {p['peer']} | {100 * p['success']:.2f} % | {p['first_median_us']:.1f} | {p['first_p99_us']:.0f} | — | — |"
              f"  (colliding: {100 * p['colliding_share']:.1f} % of its solutions)")
        o = res["ours"]["generator"]["first_median_us"]
        print(f"ratio, first-solution median: peer / ours = {p['first_median_us'] / o:.1f}x")


if __name__ == "__main__":
    main()
