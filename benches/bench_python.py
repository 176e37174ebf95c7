#!/usr/bin/env python3
"""Python-side benchmarks of ganpso_rs, with peers measured in the same script.

Sections (each prints as it finishes; a summary table closes the run):
  1. batch kinematics / collision calls on 100 000 configurations (vs vectorised numpy FK)
  2. capsule distance vs python-fcl                     (skipped if `fcl` is missing)
  3. PSO vs pyswarms                                     (skipped if `pyswarms` is missing)
  4. GAN epoch and single prediction vs PyTorch          (skipped if `torch` is missing)
  5. solve: single-target latency and batch throughput

Optional peers are benchmark-only extras: `pip install python-fcl pyswarms torch`.
Timings use time.perf_counter; every figure is the median of several repeats. The machine
is shared, so absolute numbers are noisy; ratios compare two sides measured back to back.

Usage: python benches/bench_python.py [--quick] [--skip-torch] [--model PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from typing import Callable, List, Optional

import numpy as np

import ganpso_rs as gp

ROWS: List[tuple] = []  # (section, what, ours, peer, ratio, note)


# --------------------------------------------------------------------------- helpers


def timeit(fn: Callable[[], object], repeat: int, warmup: int = 1) -> float:
    """Median wall time (s) of `fn()` over `repeat` calls, after `warmup` calls."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def fmt_time(s: float) -> str:
    if not math.isfinite(s):
        return "-"
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def fmt_rate(r: float) -> str:
    if r >= 1e6:
        return f"{r / 1e6:.2f} M/s"
    if r >= 1e3:
        return f"{r / 1e3:.1f} k/s"
    return f"{r:.1f} /s"


def row(section: str, what: str, ours: str, peer: str = "", ratio: str = "", note: str = "") -> None:
    ROWS.append((section, what, ours, peer, ratio, note))
    parts = [f"  {what:<44} ours {ours:>12}"]
    if peer:
        parts.append(f"peer {peer:>12}")
    if ratio:
        parts.append(f"ratio {ratio:>8}")
    if note:
        parts.append(note)
    print("   ".join(parts), flush=True)


def header(title: str) -> None:
    print(f"\n== {title}", flush=True)


def skip(section: str, why: str) -> None:
    ROWS.append((section, "SKIPPED", "", "", "", why))
    print(f"  skipped: {why}", flush=True)


def random_q(robot: gp.Robot, n: int, seed: int) -> np.ndarray:
    lim = robot.joint_limits
    rng = np.random.default_rng(seed)
    return lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.random((n, robot.dof))


# --------------------------------------------------------------------------- 1. batch calls


def numpy_paper_arm_position(q: np.ndarray, dh: np.ndarray) -> np.ndarray:
    """Vectorised numpy FK of paper-arm (standard DH: d1, alpha1 = 90°, a2, a3): the peer."""
    d1, a2, a3 = dh[0, 1], dh[1, 2], dh[2, 2]
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    r = a2 * np.cos(q2) + a3 * np.cos(q2 + q3)
    out = np.empty((q.shape[0], 3))
    out[:, 0] = np.cos(q1) * r
    out[:, 1] = np.sin(q1) * r
    out[:, 2] = d1 + a2 * np.sin(q2) + a3 * np.sin(q2 + q3)
    return out


def bench_batch(robot: gp.Robot, quick: bool) -> None:
    header("1. batch calls, paper-arm, 100 000 configurations (goal: position >= 10 M/s)")
    n = 100_000
    rep = 5 if quick else 15
    q = random_q(robot, n, 0)
    x = robot.position(q)
    ref = numpy_paper_arm_position(q, robot.dh)
    assert np.allclose(ref, x, atol=1e-12), "numpy FK disagrees with robot.position"
    t_np = timeit(lambda: numpy_paper_arm_position(q, robot.dh), rep)
    calls = [
        ("position", lambda: robot.position(q)),
        ("fk (4x4 poses)", lambda: robot.fk(q)),
        ("jacobian (6x3)", lambda: robot.jacobian(q)),
        ("analytic_ik (4 branches)", lambda: robot.analytic_ik(x)),
        ("in_collision", lambda: robot.in_collision(q)),
        ("clearance", lambda: robot.clearance(q)),
    ]
    for name, fn in calls:
        t = timeit(fn, rep)
        if name == "position":
            row("batch", f"{name} [configs/s]", fmt_rate(n / t), fmt_rate(n / t_np), f"{t_np / t:.1f}x",
                f"peer: vectorised numpy FK; goal 10 M/s: {'met' if n / t >= 1e7 else 'NOT met'}")
        else:
            row("batch", f"{name} [configs/s]", fmt_rate(n / t))


# --------------------------------------------------------------------------- 2. fcl


def _capsule_tf(fcl, a: np.ndarray, b: np.ndarray):
    """fcl capsules are centred on the origin along z: a transform placing one on segment a-b."""
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    xa = np.cross(helper, z)
    xa /= np.linalg.norm(xa)
    ya = np.cross(z, xa)
    rot = np.column_stack([xa, ya, z])
    return fcl.Transform(rot, 0.5 * (a + b)), length


def bench_fcl(robot: gp.Robot, quick: bool) -> None:
    header("2. capsule-capsule distance vs python-fcl (paper-arm base column vs forearm)")
    try:
        import fcl  # type: ignore
    except ImportError:
        skip("fcl", "python-fcl not installed (pip install python-fcl)")
        return
    arm = gp.Robot.preset("paper-arm")
    arm.set_ground(None)  # leaves exactly one checked pair: base column vs forearm
    pairs = arm.checked_pairs()
    if pairs != [("base", "forearm")]:
        skip("fcl", f"unexpected checked pairs {pairs}; the comparison assumes base-forearm only")
        return
    radii = dict(zip(arm.bodies, arm.body_radii))
    r_base, r_fore = radii["base"], radii["forearm"]
    n = 5_000 if quick else 20_000
    q = random_q(arm, n, 1)
    dh = arm.dh
    # Forearm segment O2 -> O3: O2 from the first two DH rows, O3 the end effector.
    two = gp.Robot.from_dh(dh[:2], joint_limits=arm.joint_limits[:2])
    o2 = two.position(q[:, :2])
    o3 = arm.position(q)
    base_a, base_b = np.zeros(3), np.array([0.0, 0.0, dh[0, 1]])

    ours = arm.clearance(q)
    tf_base, len_base = _capsule_tf(fcl, base_a, base_b)
    obj_base = fcl.CollisionObject(fcl.Capsule(r_base, len_base), tf_base)
    tfs = [_capsule_tf(fcl, o2[i], o3[i])[0] for i in range(n)]
    # The forearm length is constant (a3): one fcl object is moved to each pose.
    len_fore = float(np.linalg.norm(o3[0] - o2[0]))
    obj_fore = fcl.CollisionObject(fcl.Capsule(r_fore, len_fore), tfs[0])
    req = fcl.DistanceRequest()

    def fcl_all() -> np.ndarray:
        out = np.empty(n)
        for i in range(n):
            obj_fore.setTransform(tfs[i])
            out[i] = fcl.distance(obj_base, obj_fore, req, fcl.DistanceResult())
        return out

    theirs = fcl_all()
    free = ours > 1e-6  # fcl reports 0 or a solver-specific value when shapes overlap
    diff = np.abs(ours[free] - theirs[free])
    agree = bool(diff.size and diff.max() < 1e-6)
    rep = 3 if quick else 7
    t_fcl = timeit(fcl_all, rep) / n
    t_ours = timeit(lambda: arm.clearance(q), rep * 3) / n
    q1 = q[0].copy()
    t_one = timeit(lambda: arm.clearance(q1), 2000 if quick else 10000)
    note = f"{free.sum()}/{n} separated pairs compared, max |diff| {diff.max() if diff.size else float('nan'):.1e} m"
    row("fcl", "distance per query (batch call)", fmt_time(t_ours), fmt_time(t_fcl), f"{t_fcl / t_ours:.0f}x",
        "ours: FK + capsule clearance, one numpy call; fcl: setTransform + distance, Python loop")
    row("fcl", "distance, single-config call", fmt_time(t_one), fmt_time(t_fcl), f"{t_fcl / t_one:.1f}x",
        "ours incl. Python call overhead")
    row("fcl", "distances agree (< 1e-6 m)", "yes" if agree else "NO", "", "", note)
    if not agree:
        print("  WARNING: distances disagree", file=sys.stderr)


# --------------------------------------------------------------------------- 3. pyswarms


def _np_objective(name: str) -> Callable[[np.ndarray], np.ndarray]:
    if name == "sphere":
        return lambda x: np.sum(x * x, axis=1)
    if name == "rosenbrock":
        return lambda x: np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)
    if name == "rastrigin":
        return lambda x: np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x) + 10.0, axis=1)
    raise ValueError(name)


def bench_pyswarms(quick: bool) -> None:
    header("3. PSO vs pyswarms: 50 particles, 1 000 iterations, w 0.7, c_p 0.5, c_g 0.9, global best (goal >= 20x)")
    try:
        import logging

        import pyswarms  # type: ignore
        from pyswarms.single import GlobalBestPSO  # type: ignore

        logging.getLogger("pyswarms").setLevel(logging.ERROR)
    except ImportError:
        skip("pyswarms", "pyswarms not installed (pip install pyswarms)")
        return
    seeds = [0, 1, 2] if quick else [0, 1, 2, 3, 4]
    particles, iters, clamp = 50, 1000, 0.2
    print(f"  both sides: velocity clamp ±{clamp}·range per dimension, positions clamped to the box "
          f"(pyswarms bh_strategy='nearest'); seeds {seeds}; pyswarms {pyswarms.__version__}")
    for name, half in [("sphere", 5.12), ("rosenbrock", 2.048), ("rastrigin", 5.12)]:
        f = _np_objective(name)
        for d in (10, 30):
            lo, hi = -half * np.ones(d), half * np.ones(d)
            vmax = clamp * (hi - lo)
            t_ours, c_ours, t_cb, c_cb, t_ps, c_ps = [], [], [], [], [], []
            for s in seeds:
                kw = dict(particles=particles, iterations=iters, inertia=0.7, c_p=0.5, c_g=0.9,
                          velocity_clamp=clamp, tol=0.0, seed=s)
                t = time.perf_counter()
                r = gp.pso_minimize(name, (lo, hi), **kw)
                t_ours.append(time.perf_counter() - t)
                c_ours.append(r["cost"])
                t = time.perf_counter()
                r = gp.pso_minimize(f, (lo, hi), **kw)
                t_cb.append(time.perf_counter() - t)
                c_cb.append(r["cost"])
                np.random.seed(s)
                opt = GlobalBestPSO(n_particles=particles, dimensions=d,
                                    options={"c1": 0.5, "c2": 0.9, "w": 0.7}, bounds=(lo, hi),
                                    bh_strategy="nearest", velocity_clamp=(-vmax, vmax))
                t = time.perf_counter()
                cost, _ = opt.optimize(f, iters=iters, verbose=False)
                t_ps.append(time.perf_counter() - t)
                c_ps.append(float(cost))
            mt, mc, mp = statistics.median(t_ours), statistics.median(t_cb), statistics.median(t_ps)
            co, cc, cp = statistics.median(c_ours), statistics.median(c_cb), statistics.median(c_ps)
            verdict = "cost as good or better" if co <= cp * (1 + 1e-9) + 1e-12 else "cost WORSE"
            row("pyswarms", f"{name} {d}d, built-in objective", fmt_time(mt), fmt_time(mp), f"{mp / mt:.0f}x",
                f"median cost ours {co:.3g} vs {cp:.3g} ({verdict})")
            row("pyswarms", f"{name} {d}d, same numpy callable", fmt_time(mc), fmt_time(mp), f"{mp / mc:.1f}x",
                f"median cost ours {cc:.3g}")


# --------------------------------------------------------------------------- 4. torch


def bench_torch(robot: gp.Robot, ds: gp.Dataset, quick: bool) -> None:
    header("4. GAN vs PyTorch: G [6,64,64,64,6], D [9,64,64,64,1], LeakyReLU 0.1, Adam; 7 200 samples, batch 64")
    try:
        import torch  # type: ignore
    except Exception as e:  # ImportError or a broken install
        skip("torch", f"torch not importable ({type(e).__name__})")
        return
    epochs = 3 if quick else 6
    n = len(ds)
    # The paper's plain GAN, the architecture torch runs below: noise-only generator input
    # (no mode codes), adversarial loss only. Older builds lack the newer keys.
    try:
        cfg = gp.TrainConfig(epochs=epochs, mode="gan", val_fraction=0.0, codes=0, wta_weight=0.0, fk_weight=0.0)
    except gp.GanpsoError:
        cfg = gp.TrainConfig(epochs=epochs, mode="gan", val_fraction=0.0, fk_weight=0.0)
    model = gp.train(robot, ds, cfg, progress=False)
    per_epoch = np.diff(np.concatenate([[0.0], model.history["time"]]))
    t_ours = float(np.median(per_epoch))

    torch.manual_seed(0)
    nthreads = torch.get_num_threads()
    act = lambda: torch.nn.LeakyReLU(0.1)  # noqa: E731

    def mlp(sizes):
        layers = []
        for i in range(len(sizes) - 1):
            layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
            if i + 2 < len(sizes):
                layers.append(act())
        return torch.nn.Sequential(*layers)

    G, D = mlp([6, 64, 64, 64, 6]), mlp([9, 64, 64, 64, 1])
    opt_g = torch.optim.Adam(G.parameters(), lr=1e-3, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(D.parameters(), lr=1e-3, betas=(0.5, 0.999))
    bce = torch.nn.BCEWithLogitsLoss()
    scale = 1.0 / robot.reach
    xs = torch.tensor(ds.x * scale, dtype=torch.float32)
    qe = np.stack([np.cos(ds.q), np.sin(ds.q)], axis=-1).reshape(n, 6)
    qs = torch.tensor(qe, dtype=torch.float32)
    ones, zeros = torch.ones(64, 1), torch.zeros(64, 1)

    def torch_epoch() -> None:
        # What our "gan" mode does per minibatch: one G forward (unit-normalised (cos, sin)
        # pairs), D on real and fake, D step, non-saturating G loss through D, a |(c, s)| ≈ 1
        # penalty, gradient-norm clip 10 on each network, G step.
        perm = torch.randperm(n)
        for b in range(0, n, 64):
            idx = perm[b:b + 64]
            m = idx.numel()
            x, q = xs[idx], qs[idx]
            raw = G(torch.cat([x, torch.randn(m, 3)], 1)).view(m, 3, 2)
            nrm = raw.norm(dim=2, keepdim=True).clamp_min(1e-6)
            fake = (raw / nrm).view(m, 6)
            opt_d.zero_grad()
            ld = bce(D(torch.cat([x, q], 1)), ones[:m]) + bce(D(torch.cat([x, fake.detach()], 1)), zeros[:m])
            ld.backward()
            torch.nn.utils.clip_grad_norm_(D.parameters(), 10.0)
            opt_d.step()
            opt_g.zero_grad()
            lg = bce(D(torch.cat([x, fake], 1)), ones[:m]) + 0.1 * ((nrm - 1.0) ** 2).sum() / m
            lg.backward()
            torch.nn.utils.clip_grad_norm_(G.parameters(), 10.0)
            opt_g.step()

    # Torch gets its better thread count: with 64-wide layers one thread is usually faster,
    # and on a loaded 2-core machine its OpenMP pool can be far slower than one thread.
    by_threads = {}
    for th in sorted({1, nthreads}):
        torch.set_num_threads(th)
        if by_threads:
            # Probe once: a pool that is already far slower is not worth the full repeats.
            probe = timeit(torch_epoch, 1, warmup=0)
            if probe > 1.5 * min(by_threads.values()):
                by_threads[th] = probe
                continue
        by_threads[th] = timeit(torch_epoch, epochs)
    best = min(by_threads, key=by_threads.get)
    torch.set_num_threads(best)
    t_torch = by_threads[best]
    tried = ", ".join(f"{th} thr {fmt_time(t)}" for th, t in by_threads.items())
    row("torch", "one epoch, plain GAN", fmt_time(t_ours), fmt_time(t_torch), f"{t_torch / t_ours:.1f}x",
        f"goal >= 10x; medians of {epochs} epochs (ours from history['time']); torch {tried}")

    # Single prediction: target -> (noise, G, decode to angles) -> numpy.
    x1 = ds.x[0].copy()
    lim = robot.joint_limits

    def torch_predict_one() -> np.ndarray:
        with torch.inference_mode():
            inp = torch.cat([torch.tensor(x1 * scale, dtype=torch.float32), torch.randn(3)]).view(1, 6)
            raw = G(inp).view(3, 2)
            qq = torch.atan2(raw[:, 1], raw[:, 0]).double().numpy()
        return np.clip(qq, lim[:, 0], lim[:, 1])

    reps = 2000 if quick else 10000
    t1_ours = timeit(lambda: model.predict(x1), reps, warmup=50)
    t1_torch = timeit(torch_predict_one, reps, warmup=50)
    row("torch", "single prediction (Python call)", fmt_time(t1_ours), fmt_time(t1_torch),
        f"{t1_torch / t1_ours:.1f}x", f"goal >= 20x; paper: 0.028 ms; torch {best} thread(s)")
    xb = ds.x[: min(n, 10_000)]
    nb = xb.shape[0]

    def torch_predict_batch() -> np.ndarray:
        with torch.inference_mode():
            inp = torch.cat([torch.tensor(xb * scale, dtype=torch.float32), torch.randn(nb, 3)], 1)
            raw = G(inp).view(nb, 3, 2)
            return torch.atan2(raw[..., 1], raw[..., 0]).double().numpy()

    tb_ours = timeit(lambda: model.predict(xb), 20 if quick else 50)
    tb_torch = timeit(torch_predict_batch, 20 if quick else 50)
    row("torch", f"batch prediction, {nb} targets [targets/s]", fmt_rate(nb / tb_ours), fmt_rate(nb / tb_torch),
        f"{tb_torch / tb_ours:.1f}x")


# --------------------------------------------------------------------------- 5. solve


def bench_solve(robot: gp.Robot, ds: gp.Dataset, quick: bool, model_path: Optional[str]) -> None:
    header("5. solve (generator + swarm + collision filter), paper-arm")
    if model_path:
        model = gp.IkModel.load(model_path)
        how = f"model {os.path.basename(model_path)}"
    else:
        t = time.perf_counter()
        model = gp.train(robot, ds, gp.TrainConfig(epochs=60), progress=False)
        how = f"trained here: 60 epochs, default recipe, 7 200 samples, {time.perf_counter() - t:.1f} s"
    print(f"  {how}; raw validation error {model.history['val_error'][-1] * 1e3:.2f} mm")
    targets = gp.generate_dataset(robot, 2000, seed=99).x  # reachable, collision-free, unseen
    k = 100 if quick else 256
    times = []
    for rnd in range(2 if quick else 3):
        for i in range(k):
            xi = targets[i].copy()
            t = time.perf_counter()
            model.solve(xi, n_solutions=1)
            times.append(time.perf_counter() - t)
    t1, tm = statistics.median(times), statistics.fmean(times)
    p95 = float(np.percentile(times, 95))
    row("solve", "one target, n_solutions=1, median latency", fmt_time(t1), "", "",
        f"over {k} targets x {len(times) // k} rounds; goal (Rust) <= 50 µs")
    row("solve", "one target, n_solutions=1, mean latency", fmt_time(tm), "", "",
        f"p95 {fmt_time(p95)}: targets the polish alone cannot solve cost the swarm (or its fallback)")
    rep = 3 if quick else 5
    s = model.solve(targets, n_solutions=1)
    solved = float(np.mean(s.reachable))
    tb = timeit(lambda: model.solve(targets, n_solutions=1), rep)
    row("solve", "2 000 targets, n_solutions=1 [targets/s]", fmt_rate(len(targets) / tb), "", "",
        f"goal 20 k/s; {solved:.1%} solved")
    s8 = model.solve(targets, n_solutions=8)
    tb8 = timeit(lambda: model.solve(targets, n_solutions=8), rep)
    row("solve", "2 000 targets, n_solutions=8 [targets/s]", fmt_rate(len(targets) / tb8), "", "",
        f"{np.mean(s8.count):.2f} solutions/target on average")
    # The evaluation `ganpso eval --json` prints (same dict): quality of the timed model.
    ev = gp.evaluate(model, n=200 if quick else 1000)
    row("solve", f"gp.evaluate on {ev['targets']} targets [targets/s]", fmt_rate(ev["targets"] / ev["solve_seconds"]), "", "",
        f"refined GRMSE {ev['refined']['grmse_percent']:.2e} %, {ev['mean_solutions']:.2f} solutions/target, "
        f"coverage {ev['refined']['coverage']:.3f}")


# --------------------------------------------------------------------------- main


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and smaller sizes")
    ap.add_argument("--skip-torch", action="store_true", help="skip the PyTorch comparison")
    ap.add_argument("--model", help="a saved IkModel for the solve section (default: train one, ~10 s)")
    args = ap.parse_args(argv)

    print(f"ganpso_rs {gp.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}, "
          f"{os.cpu_count()} CPUs, RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'unset')}")
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 7200, seed=0)
    t_all = time.perf_counter()
    bench_batch(robot, args.quick)
    bench_fcl(robot, args.quick)
    bench_pyswarms(args.quick)
    if args.skip_torch:
        header("4. GAN vs PyTorch")
        skip("torch", "--skip-torch")
    else:
        bench_torch(robot, ds, args.quick)
    bench_solve(robot, ds, args.quick, args.model)

    print(f"\n== summary ({time.perf_counter() - t_all:.0f} s)")
    widths = [9, 44, 12, 12, 8]
    head = ("section", "figure", "ours", "peer", "ratio", "note")
    print("  ".join(h.ljust(w) for h, w in zip(head, widths + [0])))
    for r in ROWS:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths + [0])).rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
