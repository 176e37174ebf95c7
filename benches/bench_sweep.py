"""Sweep and tuner wall time: the local backend vs Ray on this machine, and the overhead per
trial that Ray adds.

Runs a sweep of N short trainings (default 8) three ways, each in a fresh output directory:
  local            trials one after the other, each training on every core (rayon)
  ray 2 CPU/trial  Ray tasks, one at a time with both cores: same work as local, so the
                   difference is Ray's overhead
  ray 1 CPU/trial  Ray tasks, two at a time with one core each (the usual cluster setting)
and the PSO tuner (Algorithm 2) locally and on Ray Tune with the same number of trials.
Ray is started once in this script (local instance, all CPUs); its start-up time is listed
separately. Needs ``pip install "ganpso_rs[ray]"``.

    python benches/bench_sweep.py                 # 8 trials of 40 epochs on 2 400 samples
    python benches/bench_sweep.py --trials 4 --epochs 10 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # local throw-away instance

import ganpso_rs as gp  # noqa: E402


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--n-data", type=int, default=2400)
    ap.add_argument("--json", help="also write the figures here")
    a = ap.parse_args()

    import ray

    cfgs = [{"name": f"t{i}", "epochs": a.epochs, "mode": "gan", "seed": i} for i in range(a.trials)]
    kw = dict(n_data=a.n_data, n_test=200, checkpoint_every=10)
    root = tempfile.mkdtemp(prefix="bench-sweep-")
    res: dict[str, float] = {}
    try:
        res["local_s"], rows = timed(lambda: gp.sweep(cfgs, os.path.join(root, "local"), **kw))
        res["trial_train_s_median"] = sorted(r["train_time_s"] for r in rows)[len(rows) // 2]
        res["ray_init_s"], _ = timed(lambda: ray.init(address="local", include_dashboard=False, log_to_driver=False))
        cpus = int(ray.cluster_resources().get("CPU", 1))
        res["ray_cpus"] = cpus
        res["ray_seq_s"], _ = timed(lambda: gp.sweep(cfgs, os.path.join(root, "ray-seq"), backend="ray",
                                                     cpus_per_trial=cpus, **kw))
        res["ray_par_s"], _ = timed(lambda: gp.sweep(cfgs, os.path.join(root, "ray-par"), backend="ray",
                                                     cpus_per_trial=1, **kw))
        res["ray_overhead_per_trial_s"] = (res["ray_seq_s"] - res["local_s"]) / a.trials

        robot = gp.Robot.preset("paper-arm")
        data = gp.generate_dataset(robot, a.n_data, seed=0)
        base = gp.TrainConfig(mode="gan", val_samples=200)
        particles, iterations = max(a.trials // 2, 1), 1  # particles × (iterations + 1) trials
        tk = dict(particles=particles, iterations=iterations, epochs=a.epochs, seed=0)
        res["tune_trials"] = particles * (iterations + 1)
        res["tune_local_s"], loc = timed(lambda: gp.tune(robot, data, base, **tk))
        res["tune_ray_s"], rem = timed(lambda: gp.tune(robot, data, base, backend="ray", resume=False,
                                                       storage_path=os.path.join(root, "tune"), **tk))
        res["tune_same_result"] = rem["trials"] == loc["trials"] and rem["best"] == loc["best"]
        res["tune_overhead_per_trial_s"] = (res["tune_ray_s"] - res["tune_local_s"]) / res["tune_trials"]
    finally:
        if ray.is_initialized():
            ray.shutdown()
        shutil.rmtree(root, ignore_errors=True)

    n = a.trials
    print(f"\nSweep of {n} trainings ({a.epochs} epochs, {a.n_data} samples, gan mode); "
          f"median training {res['trial_train_s_median']:.2f} s; {os.cpu_count()} cores\n")
    print("| run | wall s | vs local |\n|---|---|---|")
    print(f"| local backend (rayon, all cores per trial) | {res['local_s']:.2f} | 1.00 |")
    print(f"| Ray, {res['ray_cpus']} CPU/trial (one at a time) | {res['ray_seq_s']:.2f} | "
          f"{res['ray_seq_s'] / res['local_s']:.2f} |")
    print(f"| Ray, 1 CPU/trial ({res['ray_cpus']} at a time) | {res['ray_par_s']:.2f} | "
          f"{res['ray_par_s'] / res['local_s']:.2f} |")
    print(f"| tuner, local ({res['tune_trials']} trials) | {res['tune_local_s']:.2f} | 1.00 |")
    print(f"| tuner, Ray Tune ({res['tune_trials']} trials) | {res['tune_ray_s']:.2f} | "
          f"{res['tune_ray_s'] / res['tune_local_s']:.2f} |")
    print(f"\nRay start-up {res['ray_init_s']:.2f} s (once); overhead per sweep trial "
          f"{res['ray_overhead_per_trial_s'] * 1e3:.0f} ms; per Tune trial "
          f"{res['tune_overhead_per_trial_s'] * 1e3:.0f} ms; Tune result = local: {res['tune_same_result']}")
    if a.json:
        gp.analysis.write_json(a.json, res)


if __name__ == "__main__":
    main()
