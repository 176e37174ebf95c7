"""The paper's experiments: plain GAN against GAN-PSO (50 and 100 particles), on 3 600 and
7 200 training samples, evaluated on 1 000 held-out targets, beside the paper's Table 3.

``python -m ganpso_rs reproduce --out DIR [--quick] [--seed S]`` writes ``DIR/results.md``,
``DIR/results.json`` and the figures (``DIR/fig*.png``), and prints the results table.

Epoch schedules (the paper trains 1 000–20 000 epochs; its Table 3 compares at 5 000):
each run has a target number of epochs and a wall-clock cap; a run that reaches its cap
stops early and the epochs actually trained are reported. Errors at intermediate epochs
are read from each run's training history (validation error of the raw generator), so no
run is retrained for another epoch count.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Optional

import numpy as np

from . import analysis

__all__ = ["Run", "Schedule", "schedule", "run", "run_config", "sweep_configs", "motion", "MOTIONS"]


@dataclass
class Run:
    label: str
    mode: str  # "gan" | "gan-pso"
    n_data: int
    epochs: int  # target
    cap_s: float  # wall-clock cap of the training
    particles: Optional[int] = None
    #: "paper": the published recipe (noise-only generator, no FK term; TrainConfig.paper);
    #: "ours": this project's default TrainConfig (mode codes + winner-takes-all + FK term).
    recipe: str = "paper"

    @property
    def slug(self) -> str:
        base = "".join(ch if ch.isalnum() else "_" for ch in self.label.lower()).strip("_")
        return "_".join(p for p in base.split("_") if p) + f"_{self.n_data}"


@dataclass
class Schedule:
    name: str
    runs: list[Run]
    n_test: int = 1000
    n_solutions: int = 8
    n_latency: int = 300
    motion_waypoints: int = 50
    save_models: bool = False
    checkpoints: list[int] = field(default_factory=lambda: [1, 5, 10, 25, 50, 100, 250, 500, 1000, 2000, 5000, 10000, 20000])


def schedule(kind: str) -> Schedule:
    """The run plan of ``kind`` ("full", "quick" or "tiny")."""
    if kind == "full":
        # <= 30 min on 2 busy cores: caps sum to ~25 min of training.
        runs = [
            Run("GAN", "gan", 7200, 5000, 240),
            Run("GAN-PSO 50", "gan-pso", 7200, 2000, 300, 50),
            Run("GAN-PSO 100", "gan-pso", 7200, 1000, 240, 100),
            Run("GAN", "gan", 3600, 5000, 120),
            Run("GAN-PSO 50", "gan-pso", 3600, 2000, 150, 50),
            Run("Ours (GAN-PSO+codes)", "gan-pso", 7200, 5000, 480, 50, recipe="ours"),
        ]
        return Schedule("full", runs, save_models=True)
    if kind == "quick":
        # <= 3 min on 2 cores: <= 122 s of training (caps), ~20-30 s of evaluation and figures.
        runs = [
            Run("GAN", "gan", 7200, 500, 15),
            Run("GAN-PSO 50", "gan-pso", 7200, 60, 22, 50),
            Run("GAN-PSO 100", "gan-pso", 7200, 30, 22, 100),
            Run("GAN", "gan", 3600, 500, 10),
            Run("GAN-PSO 50", "gan-pso", 3600, 60, 14, 50),
            Run("Ours (GAN-PSO+codes)", "gan-pso", 7200, 300, 35, 50, recipe="ours"),
        ]
        return Schedule("quick", runs, n_latency=200)
    if kind == "tiny":
        runs = [
            Run("GAN", "gan", 600, 4, 10),
            Run("GAN-PSO 50", "gan-pso", 600, 2, 10, 50),
            Run("GAN-PSO 100", "gan-pso", 600, 1, 10, 100),
            Run("GAN", "gan", 300, 4, 10),
            Run("GAN-PSO 50", "gan-pso", 300, 2, 10, 50),
            Run("Ours (GAN-PSO+codes)", "gan-pso", 600, 2, 10, 50, recipe="ours"),
        ]
        return Schedule("tiny", runs, n_test=60, n_solutions=4, n_latency=20, motion_waypoints=12)
    raise ValueError(f'unknown schedule {kind!r}: use "full", "quick" or "tiny"')


def _log(msg: str) -> None:
    print(f"[reproduce {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------
# motions (paper Figs. 8, 10, 11)

#: Four straight Cartesian motions of paper-arm (start, end), metres.
MOTIONS: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = [
    ((0.10, -0.05, 0.08), (0.10, 0.05, 0.08)),
    ((0.06, 0.00, 0.05), (0.11, 0.02, 0.11)),
    ((0.00, 0.10, 0.12), (0.08, 0.06, 0.04)),
    ((-0.08, 0.06, 0.06), (-0.02, 0.11, 0.10)),
]


def motion(model, start, end, n: int = 50, duration: float = 2.0, seed: int = 0) -> dict[str, Any]:
    """``model.trajectory`` along the straight line ``start`` → ``end`` (n waypoints over
    ``duration`` s), with what the report shows: ``x`` (n, 3), ``t`` (n,) and ``jumps``
    (waypoints whose joint values differ from the previous one's by > 0.2 rad, not wrapped:
    a step from +π to −π of a joint limited to [−π, π] is a full turn) beside the
    trajectory's ``q``, ``qdot``, ``position_error``, ``collision`` and ``switches``."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    x = np.ascontiguousarray((1 - s) * np.asarray(start, float) + s * np.asarray(end, float))
    dt = duration / max(1, n - 1)
    tr = model.trajectory(x, dt=dt, seed=seed)
    steps = np.abs(np.diff(tr["q"], axis=0)).max(axis=1) if n > 1 else np.zeros(0)
    return {**tr, "x": x, "t": np.arange(n) * dt, "jumps": [int(i + 1) for i in np.flatnonzero(steps > 0.2)],
            "method": "model.trajectory"}


# ----------------------------------------------------------------------------------------
# the experiment

def run_config(r: Run, seed: int = 0) -> dict[str, Any]:
    """The TrainConfig fields of run ``r`` (JSON types): ``TrainConfig.paper(mode)`` for the
    paper's recipe, else the project's default, with the run's epochs, seed and particles."""
    import ganpso_rs as gp

    base = gp.TrainConfig.paper(r.mode) if r.recipe == "paper" else gp.TrainConfig(mode=r.mode)
    kw: dict[str, Any] = dict(epochs=r.epochs, seed=seed)
    if r.particles is not None:
        kw["pso"] = {"particles": r.particles}
    return base.replace(**kw).to_dict()


def sweep_configs(kind: str = "full", seed: int = 0) -> list[dict[str, Any]]:
    """The experiments of schedule ``kind`` as a :func:`ganpso_rs.sweep` list (each with its
    "name" and "n_data"), to run them on Ray::

        from ganpso_rs import reproduce
        gp.sweep(reproduce.sweep_configs("full"), "out/", backend="ray")

    Unlike ``reproduce``, a sweep trains every run for its full epoch target (no wall-clock cap)."""
    return [{"name": r.slug, "n_data": r.n_data, **run_config(r, seed)} for r in schedule(kind).runs]


def _train_one(gp, robot, ds, r: Run, seed: int, progress: bool):
    cfg = gp.TrainConfig(**run_config(r, seed))
    stopped = {"budget": False}

    def cb(rep):
        if rep["elapsed"] > r.cap_s and rep["epoch"] < rep["epochs"]:
            stopped["budget"] = True
            return False
        return True

    t0 = time.perf_counter()
    model = gp.train(robot, ds, cfg, progress=progress, callback=cb)
    wall = time.perf_counter() - t0
    return model, wall, stopped["budget"]


def _machine() -> dict[str, Any]:
    info: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()}
    try:
        info["loadavg_1_5_15"] = list(os.getloadavg())
    except OSError:  # pragma: no cover
        pass
    info["rayon_threads"] = os.environ.get("RAYON_NUM_THREADS")
    return info


def run(out: str, kind: str = "full", seed: int = 0, progress: bool = True, figures: bool = True) -> dict[str, Any]:
    """Runs the experiment plan ``kind`` and writes results.md, results.json and the
    figures into ``out``. Returns the results dict (also written as JSON)."""
    import ganpso_rs as gp

    if figures:
        require_matplotlib()  # before any training, not after it
    t_start = time.perf_counter()
    sch = schedule(kind)
    os.makedirs(out, exist_ok=True)
    robot = gp.Robot.preset("paper-arm")
    load0 = _machine()
    _log(f"schedule {sch.name!r}, seed {seed}, {len(sch.runs)} runs, output {out}")

    sizes = sorted({r.n_data for r in sch.runs}, reverse=True)
    data = {n: gp.generate_dataset(robot, n, seed=seed + i) for i, n in enumerate(sizes)}
    test = gp.generate_dataset(robot, sch.n_test, seed=seed + 10_007)
    test_x = np.ascontiguousarray(test.x)

    models: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    lat_samples: dict[str, np.ndarray] = {}
    for i, r in enumerate(sch.runs):
        key = f"{r.label} / {r.n_data}"
        _log(f"[{i + 1}/{len(sch.runs)}] training {key}: target {r.epochs} epochs, cap {r.cap_s:.0f} s")
        model, wall, capped = _train_one(gp, robot, data[r.n_data], r, seed, progress)
        h = model.history
        n_ep = len(h["val_error"])
        _log(f"  {n_ep} epochs in {wall:.1f} s{' (stopped by the time cap)' if capped else ''}; evaluating on {sch.n_test} targets")
        ev = gp.evaluate(model, x=test_x, n_solutions=sch.n_solutions, seed=seed)
        ev["latency"] = analysis.latency(model, test_x, n=sch.n_latency, seed=seed, samples=True)
        ls = ev["latency"].pop("samples")
        lat_samples[f"{key}: predict"] = ls["predict_us"]
        lat_samples[f"{key}: solve(1)"] = ls["solve_us"]
        row = {
            "label": r.label,
            "key": key,
            "mode": r.mode,
            "particles": r.particles,
            "n_data": r.n_data,
            "epochs": n_ep,
            "epochs_target": r.epochs,
            "stopped_by_time_cap": capped,
            "time_cap_s": r.cap_s,
            "train_time_s": float(h["time"][-1]) if len(h["time"]) else wall,
            "train_wall_s": wall,
            "s_per_epoch": wall / max(1, n_ep),
            **ev,
        }
        rows.append(row)
        models[key] = model
        if sch.save_models:
            mdir = os.path.join(out, "models")
            os.makedirs(mdir, exist_ok=True)
            p = os.path.join(mdir, r.slug + ".safetensors")
            model.save(p)
            row["model_file"] = os.path.relpath(p, out)
        _log(
            f"  raw GRMSE {ev['raw']['grmse_percent']:.3f} %, refined GRMSE {ev['refined']['grmse_percent']:.2e} %, "
            f"coverage {ev['refined']['coverage'] if ev['refined']['coverage'] is not None else float('nan'):.3f}, "
            f"unflagged collisions {ev['unflagged_collisions']}"
        )

    histories = {k: m.history for k, m in models.items()}
    max_ep = max(len(h["val_error"]) for h in histories.values())
    checkpoints = [c for c in sch.checkpoints if c <= max_ep]
    if max_ep not in checkpoints:
        checkpoints.append(max_ep)
    # equal-epoch comparison: the epochs every run reached
    common = min(len(h["val_error"]) for h in histories.values())

    # motions with GAN-PSO 50 on the largest dataset (else the first model)
    main_key = next((k for k in models if k.startswith("Ours")), next((k for k in models if k == f"GAN-PSO 50 / {sizes[0]}"), next(iter(models))))
    main_model = models[main_key]
    motions = []
    _log(f"motions with {main_key}")
    for j, (a, b) in enumerate(MOTIONS):
        mo = motion(main_model, a, b, n=sch.motion_waypoints, seed=seed)
        mo["label"] = f"Motion-{j + 1}"
        motions.append(mo)

    figs: dict[str, str] = {}
    if figures:
        _log("figures")
        figs = _figures(out, robot, data, test, models, rows, histories, motions, lat_samples, main_key, seed)

    total = time.perf_counter() - t_start
    result = {
        "schedule": sch.name,
        "seed": seed,
        "machine_at_start": load0,
        "machine_at_end": _machine(),
        "wall_time_s": total,
        "robot": robot.name,
        "reach_m": robot.reach,
        "test": {"n": sch.n_test, "seed": seed + 10_007},
        "datasets": {str(n): {"seed": seed + i} for i, n in enumerate(sizes)},
        "epochs_used": {row["key"]: row["epochs"] for row in rows},
        "runs": [{k: v for k, v in asdict(r).items()} for r in sch.runs],
        "rows": rows,
        "paper_table3": analysis.PAPER_TABLE3,
        "paper_prediction_ms": list(analysis.PAPER_PREDICTION_MS),
        "paper_20k_epochs_min": analysis.PAPER_20K_EPOCHS_MIN,
        "history_at": {k: analysis.history_at(h, checkpoints) for k, h in histories.items()},
        "equal_epochs": {"epoch": common, "rows": {k: analysis.history_at(h, [common])[0] for k, h in histories.items()}},
        "motions": [
            {
                "label": m["label"],
                "method": m["method"],
                "start": m["x"][0],
                "end": m["x"][-1],
                "waypoints": len(m["x"]),
                "solved": int((~np.isnan(m["q"]).any(axis=1)).sum()),
                "max_error_mm": float(np.nanmax(m["position_error"]) * 1e3) if np.isfinite(m["position_error"]).any() else None,
                "collisions": int(m["collision"].sum()),
                "switches": m["switches"],
                "jumps": m["jumps"],
                "max_abs_qdot": float(np.nanmax(np.abs(m["qdot"]))) if np.isfinite(m["qdot"]).any() else None,
            }
            for m in motions
        ],
        "figures": figs,
    }
    table = analysis.results_table(rows, paper=True)
    etable = analysis.epochs_table(histories, checkpoints)
    eqtable = analysis.epochs_table(histories, [common])
    md = _markdown(result, table, etable, eqtable, figs)
    result["wall_time_s"] = time.perf_counter() - t_start
    analysis.write_json(os.path.join(out, "results.json"), result)
    analysis.write_text(os.path.join(out, "results.md"), md)
    _log(f"done in {result['wall_time_s']:.1f} s: {os.path.join(out, 'results.md')}")
    result["table"] = table
    return result


def _figures(out, robot, data, test, models, rows, histories, motions, lat_samples, main_key, seed) -> dict[str, str]:
    from . import plots

    figs: dict[str, str] = {}
    big = max(data)
    small = min(data)
    real = data[big]
    # Fig. 5: the real data
    gen5 = {f"D(x), {small} samples": data[small].q} if small != big else None
    figs["fig05_real_data"] = plots.plot_distribution(
        os.path.join(out, "fig05_real_data.png"), robot, real.q, gen5,
        title="Fig. 5: real data D(x) (collision-free joint samples and their positions)", real_label=f"D(x), {big} samples",
    )
    # Fig. 7: centroids of G(z) against D(x): noise, then each method at the big dataset
    lim = robot.joint_limits
    rng = np.random.default_rng(seed)
    gen7 = {"z: uniform noise (before training)": rng.uniform(lim[:, 0], lim[:, 1], size=(len(real), robot.dof))}
    for k, m in models.items():
        if k.endswith(f"/ {big}"):
            gen7[f"G(z): {k}"] = m.predict(real.x, 1, seed=seed)[:, 0]
    figs["fig07_centroids"] = plots.plot_distribution(
        os.path.join(out, "fig07_centroids.png"), robot, real.q, gen7,
        title="Fig. 7: centroids of generated G(z) and real D(x)", real_label=f"D(x), {big} samples",
    )
    # Fig. 6 / 9: time and losses
    figs["fig06_training"] = plots.plot_training(os.path.join(out, "fig06_training.png"), histories, title="Fig. 6: training time, losses, validation error")
    figs["fig09_losses"] = plots.plot_training(
        os.path.join(out, "fig09_losses.png"), {main_key: histories[main_key]}, title=f"Fig. 9: G and D losses of {main_key}"
    )
    # Fig. 8: the distinct solutions of one target
    mm = models[main_key]
    sol = mm.solve(test.x, n_solutions=8, seed=seed)
    counts = np.asarray(sol.count)
    i = int(np.argmax(counts))
    qs = np.asarray(sol.q)[i][np.asarray(sol.valid)[i]]
    figs["fig08_solutions"] = plots.plot_arm(
        os.path.join(out, "fig08_solutions.png"), robot, qs, target=test.x[i],
        title=f"Fig. 8: the {len(qs)} distinct collision-free solutions of one target ({main_key})",
    )
    # Fig. 10 / 11: motions
    figs["fig10_motions"] = plots.plot_motions(os.path.join(out, "fig10_motions.png"), robot, motions, title=f"Fig. 10: four motions ({main_key}; {motions[0]['method']})")
    m0 = motions[0]
    figs["fig11_joint_path"] = plots.plot_joint_path(
        os.path.join(out, "fig11_joint_path.png"), m0["q"], m0["qdot"], t=m0["t"], switches=sorted(set(m0["switches"]) | set(m0["jumps"])),
        title=f"Fig. 11: joint values and velocities along {m0['label']}",
    )
    # Fig. 12: latency
    figs["fig12_latency"] = plots.plot_latency(os.path.join(out, "fig12_latency.png"), lat_samples, title="Fig. 12: single-target latency (this machine)")
    # Fig. 13: error vs epochs (and vs time)
    marks = {r["key"]: [(r["epochs"], r["raw"]["mean_mm"] / 1e3)] for r in rows}
    figs["fig13_error_vs_epochs"] = plots.plot_error_vs_epochs(
        os.path.join(out, "fig13_error_vs_epochs.png"), histories, marks=marks, reach=robot.reach,
        title="Fig. 13: mean validation error of G (dots: mean test error of the final model)",
    )
    marks_t = {r["key"]: [(r["train_time_s"] / 60.0, r["raw"]["mean_mm"] / 1e3)] for r in rows}
    figs["fig13b_error_vs_time"] = plots.plot_error_vs_epochs(
        os.path.join(out, "fig13b_error_vs_time.png"), histories, marks=marks_t, reach=robot.reach, x_axis="time",
        title="Mean validation error of G against training time",
    )
    return {k: os.path.basename(v) for k, v in figs.items()}


def _markdown(result, table, etable, eqtable, figs) -> str:
    m0, m1 = result["machine_at_start"], result["machine_at_end"]
    la = lambda m: ", ".join(f"{v:.2f}" for v in m.get("loadavg_1_5_15", [])) or "?"
    lines = [
        f"# GAN vs GAN-PSO on paper-arm ({result['schedule']} schedule, seed {result['seed']})",
        "",
        f"Machine: {m0['cpus']} CPUs, {m0['platform']}; load average {la(m0)} at start, {la(m1)} at the end. "
        f"Test set: {result['test']['n']} held-out targets (seed {result['test']['seed']}).",
        "",
        "Epochs trained: " + "; ".join(f"{k}: {v}" for k, v in result["epochs_used"].items()) + ".",
        "",
    ]
    capped = [r["key"] for r in result["rows"] if r["stopped_by_time_cap"]]
    if capped:
        lines += [f"Stopped by their wall-clock cap before the target epochs: {', '.join(capped)}.", ""]
    lines += [
        "## Results (beside the paper's Table 3)",
        "",
        table,
        "",
        "*raw* = the generator alone (`model.predict`, one sample per target); *refined* = the solver "
        "(`model.solve`: generator samples refined by PSO + polish; errors over valid solutions only). "
        "The paper does not say whether its G_RMSE is of the raw generator or after PSO; its values are put "
        "in the raw column. Coverage: share of each target's collision-free analytic IK branches reached "
        f"within 0.1 rad / 1 mm (raw: of {result['rows'][0]['n_solutions']} samples). "
        "'unflagged' counts returned rows flagged collision-free that collide (must be 0). "
        "Paper times are for an i5-6300HQ + GTX 960M; ours are CPU times on this machine.",
        "",
        f"## Equal-epoch comparison (epoch {result['equal_epochs']['epoch']}, validation set of each run)",
        "",
        eqtable,
        "",
        "## Error at intermediate epochs (from the training histories)",
        "",
        etable,
        "",
        "## Motions (straight Cartesian lines)",
        "",
        "| Motion | method | solved waypoints | max error mm | collisions | branch switches (reported) | joint jumps > 0.2 rad | max abs qdot rad/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mo in result["motions"]:
        me = mo["max_error_mm"]
        mq = mo["max_abs_qdot"]
        lines.append(
            f"| {mo['label']} | {mo['method']} | {mo['solved']}/{mo['waypoints']} | {'—' if me is None else f'{me:.2e}'} | "
            f"{mo['collisions']} | {len(mo['switches'])} | {len(mo['jumps'])} | {'—' if mq is None else f'{mq:.2f}'} |"
        )
    if figs:
        lines += ["", "## Figures", ""]
        for k, v in figs.items():
            lines.append(f"- `{v}`")
    lines += ["", f"Total wall time: {result['wall_time_s']:.1f} s.", ""]
    return "\n".join(lines)


def require_matplotlib() -> None:
    """Fails fast (before any training) when the figures cannot be drawn."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as e:
        raise ImportError(
            "reproduce draws figures with matplotlib, which is not installed: "
            "pip install 'ganpso_rs[plots]'  (or pip install matplotlib)"
        ) from e


def main(argv: Optional[list[str]] = None) -> int:
    """``ganpso reproduce --out DIR [--quick] [--seed S] [--no-progress]``."""
    import argparse

    p = argparse.ArgumentParser(prog="ganpso reproduce", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--quick", action="store_true", help="short schedule (about 3 minutes on 2 cores)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # a few seconds, for tests
    a = p.parse_args(argv)
    try:
        require_matplotlib()
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    kind = "tiny" if a.tiny else ("quick" if a.quick else "full")
    res = run(a.out, kind=kind, seed=a.seed, progress=not a.no_progress)
    print(res["table"])
    print(f"\n{res['schedule']} run: {res['wall_time_s']:.1f} s; results in {a.out}/results.md")
    return 0
