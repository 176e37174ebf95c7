"""The paper's experiments: plain GAN against GAN-PSO (50 and 100 particles), on 3 600 and
7 200 training samples, evaluated on 1 000 held-out targets, beside the paper's Table 3.

``python -m ganpso_rs reproduce --out DIR [--quick] [--seed S]`` writes ``DIR/results.md``,
``DIR/results.json`` and the figures (``DIR/fig*.png``), and prints the results table.

``ganpso pose-report [--model panda|ur5|PATH] [--n N] [--out DIR]`` (:func:`pose_report`)
evaluates a pose model (``ganpso_rs.evaluate``) and writes ``DIR/pose_report.{md,json}`` and
its figures (``DIR/pose_*.png``), the metrics beside the published anchors of the field.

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

__all__ = ["Run", "Schedule", "schedule", "run", "run_config", "sweep_configs", "motion", "MOTIONS", "pose_report", "pose_main"]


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


# ----------------------------------------------------------------------------------------
# the pose report (issue 13 §6)

#: File names of the pose report's figures.
POSE_FIGURES = {
    "raw_errors": "pose_raw_errors.png",
    "first_solution": "pose_first_solution.png",
    "solutions_per_pose": "pose_solutions_per_pose.png",
}


def _pose_model(model):
    """``model``: an IkModel, a shipped name ("panda", "ur5") or a model file path."""
    import ganpso_rs as gp

    if isinstance(model, gp.IkModel):
        m, label = model, "IkModel"
    elif isinstance(model, (str, os.PathLike)):
        s = os.fspath(model)
        looks_like_path = os.sep in s or s.endswith(".safetensors") or os.path.exists(s)
        m = gp.IkModel.load(s) if looks_like_path else gp.IkModel.pretrained(s)
        label = s
    else:
        raise gp.InvalidValueError(f"pose_report: model must be an IkModel, a shipped name or a path, got {type(model).__name__}")
    if m.target != "pose":
        raise gp.InvalidValueError(f"pose_report: {label} is a {m.target} model; the pose report needs a pose model (TrainConfig(target=\"pose\"))")
    return m, label


def _rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle (deg) of Raᵀ·Rb for stacks (N, 3, 3): atan2 of the skew part's norm against the
    symmetric part, accurate near 0 and π (the angle of the rotation vector)."""
    M = np.einsum("nji,njk->nik", Ra, Rb)
    w = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
    c = (np.trace(M, axis1=1, axis2=2) - 1.0) / 2.0
    return np.degrees(np.arctan2(np.linalg.norm(w, axis=1) / 2.0, c))


def _stats(v: np.ndarray) -> dict[str, Any]:
    f = v[np.isfinite(v)]
    if not len(f):
        return {"n": 0, "median": None, "mean": None, "p95": None, "p99": None, "max": None}
    return {"n": int(len(f)), "median": float(np.median(f)), "mean": float(f.mean()), "p95": float(np.percentile(f, 95)),
            "p99": float(np.percentile(f, 99)), "max": float(f.max())}


def pose_report(
    model="panda",
    n: int = 1000,
    n_solutions: Optional[int] = None,
    out_dir: Optional[str] = None,
    seed: int = 999,
    explore: int = 8,
    timed: int = 200,
    thousand: bool = True,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """The pose evaluation report of a pose model (``model``: an IkModel, "panda", "ur5" or a
    model file): ``ganpso_rs.evaluate(model, n, seed, n_solutions, explore)`` (n random
    reachable poses: FK of collision-free in-limit samples drawn with ``seed``), plus, on the
    same poses, the raw generator's per-pose position / rotation errors (``model.predict``
    and ``robot.fk``, the sample ``evaluate`` scores), the time to the first solution of
    ``timed`` poses one by one through ``model.solve(pose, n_solutions=1, explore=0,
    seeds=...)`` (generator vs uniform seeds, wall clock from Python), the distinct valid
    solutions per pose (``solve(poses, n_solutions)``) and, with ``thousand``, the time for
    1 000 solutions of the first pose. ``n_solutions`` defaults to 16 on UR-type robots, else 8.

    With ``out_dir`` writes ``pose_report.md``, ``pose_report.json`` (atomically) and, with
    ``figures``, the PNGs of :data:`POSE_FIGURES`. Returns the report dict; its ``table`` is
    the Markdown table of the measures beside the published anchors (cited, not measured)."""
    import ganpso_rs as gp
    from tqdm.auto import tqdm

    for name, v, lo in (("n", n, 1), ("explore", explore, 0), ("timed", timed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise gp.InvalidValueError(f"pose_report: {name} must be an integer >= {lo}, got {v!r}")
    if n_solutions is not None and (isinstance(n_solutions, bool) or not isinstance(n_solutions, (int, np.integer)) or n_solutions < 1):
        raise gp.InvalidValueError(f"pose_report: n_solutions must be an integer >= 1, got {n_solutions!r}")
    if figures and out_dir is not None:
        require_matplotlib()
    t_start = time.perf_counter()
    m, label = _pose_model(model)
    robot = m.robot
    if n_solutions is None:
        n_solutions = 16 if robot.name.lower().startswith("ur") else 8
    n, n_solutions, seed, timed = int(n), int(n_solutions), int(seed), min(int(timed), int(n))
    machine = _machine()
    steps = 4 + (1 if thousand else 0) + (1 if figures and out_dir is not None else 0)
    bar = tqdm(total=steps, desc="pose report", disable=not progress, file=sys.stderr, leave=False)

    def step(desc: str) -> None:
        bar.set_postfix_str(desc)

    try:
        step(f"evaluate {n} poses")
        ev = gp.evaluate(m, n=n, seed=seed, n_solutions=n_solutions, explore=explore)
        bar.update()

        # the same poses as evaluate (FK of its held-out samples)
        step("raw errors")
        poses = robot.fk(gp.generate_dataset(robot, n, seed=seed).q)
        # evaluate's raw samples (solver seed 0): one per mode code of every pose, pose by pose
        k = ev["raw"]["samples_per_pose"]
        q_raw = m.predict(poses, k, seed=0).reshape(n * k, -1)
        got = robot.fk(q_raw)
        want = np.repeat(poses, k, axis=0)
        pos_mm = np.linalg.norm(got[:, :3, 3] - want[:, :3, 3], axis=1) * 1e3
        rot_deg = _rotation_deg(want[:, :3, :3], got[:, :3, :3])
        bar.update()

        step(f"first solution, {timed} poses x 2 seedings")
        first: dict[str, Any] = {"poses": timed, "rust_timed": min(200, n), "method": "model.solve(pose, n_solutions=1, explore=0, seeds=...), wall clock in Python"}
        for kind in ("generator", "uniform"):
            for i in range(min(3, timed)):  # warm-up
                m.solve(poses[i], n_solutions=1, explore=0, seeds=kind)
            ts = np.full(timed, np.nan)
            for i in tqdm(range(timed), desc=f"first solution ({kind} seeds)", disable=not progress, file=sys.stderr, leave=False):
                t0 = time.perf_counter_ns()
                sol = m.solve(poses[i], n_solutions=1, explore=0, seeds=kind)
                dt = (time.perf_counter_ns() - t0) / 1e3
                if bool(np.asarray(sol.reachable).ravel()[0]):
                    ts[i] = dt  # unsolved poses stay NaN
            st = _stats(ts)
            first[kind] = {"median_us": st["median"], "mean_us": st["mean"], "p99_us": st["p99"],
                           "solved": st["n"], "samples_us": ts}
        bar.update()

        step(f"distinct solutions ({n_solutions} asked)")
        counts: dict[str, np.ndarray] = {}
        for kind in ("generator", "uniform"):
            sol = m.solve(poses, n_solutions=n_solutions, explore=explore, seeds=kind)
            counts[kind] = np.asarray(sol.count, dtype=int).reshape(-1)
        bar.update()

        th = None
        if thousand:
            step("1 000 solutions of one pose")
            m.solve(poses[0], n_solutions=1000, explore=explore)  # warm-up
            t0 = time.perf_counter()
            sol = m.solve(poses[0], n_solutions=1000, explore=explore)
            th = {"asked": 1000, "found": int(np.asarray(sol.count).ravel()[0]), "seconds": time.perf_counter() - t0,
                  "explore": explore}
            bar.update()

        report: dict[str, Any] = {
            "model": label,
            "robot": robot.name,
            "dof": robot.dof,
            "n": n,
            "seed": seed,
            "n_solutions": n_solutions,
            "explore": explore,
            "evaluate": ev,
            "raw_per_pose": {
                "method": "model.predict(poses, codes, seed=0) against robot.fk: one sample per mode code of every pose (the samples evaluate scores)",
                "position_mm": _stats(pos_mm),
                "rotation_deg": _stats(rot_deg),
                "samples": {"position_mm": pos_mm, "rotation_deg": rot_deg},
            },
            "first_solution": first,
            "solutions_per_pose": {
                "asked": n_solutions,
                **{k: {"mean": float(c.mean()), "histogram": np.bincount(np.clip(c, 0, n_solutions), minlength=n_solutions + 1)}
                   for k, c in counts.items()},
                "samples": counts,
            },
            "thousand": th,
            "anchors": analysis.POSE_ANCHORS,
            "machine": machine,
        }
        report["table"] = analysis.pose_table(report)

        figs: dict[str, str] = {}
        if out_dir is not None:
            os.makedirs(out_dir, exist_ok=True)
            if figures:
                step("figures")
                figs = _pose_figures(out_dir, report, pos_mm, rot_deg, first, counts, n_solutions)
                bar.update()
            report["figures"] = figs
            report["wall_time_s"] = time.perf_counter() - t_start
            analysis.write_json(os.path.join(out_dir, "pose_report.json"), report)
            analysis.write_text(os.path.join(out_dir, "pose_report.md"), _pose_markdown(report))
        else:
            report["figures"] = figs
    finally:
        bar.close()
    report["wall_time_s"] = time.perf_counter() - t_start
    return report


def _pose_figures(out, report, pos_mm, rot_deg, first, counts, k) -> dict[str, str]:
    from . import plots

    A = analysis.POSE_ANCHORS
    robot = report["robot"]
    panda = "panda" in robot.lower()
    figs = {}
    figs["raw_errors"] = plots.plot_pose_errors(
        os.path.join(out, POSE_FIGURES["raw_errors"]), pos_mm, rot_deg,
        # IKFlow's and PAIK's raw figures are of the Panda: labelled so on another robot's plot.
        anchors={f"{name}{'' if panda else ' (Panda)'}": (A[key]["position_mm"], A[key]["rotation_deg"])
                 for name, key in (("IKFlow", "ikflow_raw"), ("PAIK", "paik_raw"))},
        title=f"Raw generator error, {robot}, {report['n']} random reachable poses (seed {report['seed']})",
    )
    anchor = ("TRAC-IK Panda 0.37 ms mean", A["tracik_panda"]["mean_ms"] * 1e3) if panda else None
    figs["first_solution"] = plots.plot_first_solution(
        os.path.join(out, POSE_FIGURES["first_solution"]),
        {"generator seeds": first["generator"]["samples_us"], "uniform seeds (ablation)": first["uniform"]["samples_us"]},
        anchor=anchor, title=f"Time to the first exact collision-free solution, {robot}, {first['poses']} poses (this CPU, timed from Python: includes the binding's per-call overhead)",
    )
    figs["solutions_per_pose"] = plots.plot_solution_counts(
        os.path.join(out, POSE_FIGURES["solutions_per_pose"]),
        {"generator seeds": counts["generator"], "uniform seeds": counts["uniform"]}, k,
        title=f"Distinct valid solutions per pose, {robot}, {report['n']} poses",
    )
    return {key: os.path.basename(v) for key, v in figs.items()}


def _pose_markdown(report) -> str:
    m = report["machine"]
    la = ", ".join(f"{v:.2f}" for v in m.get("loadavg_1_5_15", [])) or "?"
    lines = [
        f"# Pose evaluation of {report['model']} ({report['robot']}, {report['dof']} DoF)",
        "",
        f"{report['n']} random reachable poses (FK of collision-free in-limit samples, seed {report['seed']}); "
        f"{report['n_solutions']} solutions asked per pose, explore {report['explore']}. Machine: {m['cpus']} CPUs, "
        f"load average {la} at start.",
        "",
        report["table"],
        "",
        "Ours are measured on this machine's CPU by `ganpso_rs.evaluate` (Rust) and, for the per-pose "
        "figures, by this report from Python. The anchors are the published numbers of other systems, "
        "cited as reported (their hardware, tolerances and protocols differ: TRAC-IK at 1e-5 without "
        "collision checking, IKFlow/cuRobo on a GPU); none of them was run here.",
        "",
    ]
    if report.get("figures"):
        lines += ["## Figures", ""] + [f"- `{v}`" for v in report["figures"].values()] + [""]
    lines += [f"Wall time: {report['wall_time_s']:.1f} s.", ""]
    return "\n".join(lines)


def pose_main(argv: Optional[list[str]] = None) -> int:
    """``ganpso pose-report [--model panda|ur5|PATH] [--n N] [--n-solutions K] [--out DIR]
    [--seed S] [--explore E] [--timed T] [--no-progress]``."""
    import argparse

    import ganpso_rs as gp

    p = argparse.ArgumentParser(prog="ganpso pose-report", description=pose_report.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="panda", help='"panda", "ur5" (shipped) or a model file (default: panda)')
    p.add_argument("--n", type=int, default=1000, help="random reachable poses (default: 1000)")
    p.add_argument("--n-solutions", type=int, default=None, help="solutions asked per pose (default: 8; 16 on UR robots)")
    p.add_argument("--out", default=None, help="output directory for pose_report.{md,json} and the figures")
    p.add_argument("--seed", type=int, default=999, help="seed of the poses (default: 999)")
    p.add_argument("--explore", type=int, default=8, help="exploration rounds of the solver (default: 8)")
    p.add_argument("--timed", type=int, default=200, help="poses timed one by one from Python (default: 200)")
    p.add_argument("--no-thousand", action="store_true", help="skip the 1 000-solutions-of-one-pose timing")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    a = p.parse_args(argv)
    try:
        rep = pose_report(a.model, n=a.n, n_solutions=a.n_solutions, out_dir=a.out, seed=a.seed, explore=a.explore,
                          timed=a.timed, thousand=not a.no_thousand, progress=not a.no_progress, figures=a.out is not None)
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except gp.GanpsoError as e:
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    print(rep["table"])
    where = f"; report in {os.path.join(a.out, 'pose_report.md')}" if a.out else ""
    print(f"\n{rep['robot']}: {rep['n']} poses in {rep['wall_time_s']:.1f} s{where}")
    return 0
