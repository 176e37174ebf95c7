"""Evaluation of trained models, result tables and JSON output.

All errors are reported in millimetres (the API works in metres); GRMSE in percent of the
robot's reach (the paper's ``G_RMSE``); latencies in microseconds.

    >>> import ganpso_rs.analysis as an
    >>> an.PAPER_TABLE3["GANs-PSO"]["grmse_percent"]
    0.027475
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

__all__ = [
    "PAPER_TABLE3",
    "PAPER_PREDICTION_MS",
    "evaluate",
    "position_errors",
    "measure_latency",
    "history_at",
    "results_table",
    "epochs_table",
    "write_json",
    "to_jsonable",
]

#: The paper's Table 3 (training on 7 200 samples; an i5-6300HQ CPU and a GTX 960M GPU).
PAPER_TABLE3: dict[str, dict[str, float]] = {
    "GANs": {"train_time_min": 6.43, "epochs": 5000, "grmse_percent": 6.402591},
    "GANs-PSO": {"train_time_min": 19.17, "epochs": 5000, "grmse_percent": 0.027475},
}
#: Range of the paper's single-prediction latency of the generator (ms), Fig. 12.
PAPER_PREDICTION_MS: tuple[float, float] = (0.0270, 0.0284)
#: Training times the paper quotes for 20 000 epochs (minutes), section "Training".
PAPER_20K_EPOCHS_MIN: dict[str, float] = {"GANs": 15.26, "GANs-PSO 50": 63.17, "GANs-PSO 100": 149.78}


def _gp():
    import ganpso_rs as gp

    return gp


def position_errors(robot, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Euclidean position errors (m) of configurations ``q`` (N, dof) or (N, k, dof) for
    targets ``x`` (N, 3); NaN rows give NaN errors."""
    x = np.asarray(x, dtype=float)
    q = np.asarray(q, dtype=float)
    dof = q.shape[-1]
    flat = q.reshape(-1, dof)
    ok = ~np.isnan(flat).any(axis=1)
    err = np.full(len(flat), np.nan)
    if ok.any():
        xs = np.broadcast_to(x[:, None, :], q.shape[:-1] + (3,)).reshape(-1, 3) if q.ndim == 3 else x
        err[ok] = np.linalg.norm(robot.position(np.ascontiguousarray(flat[ok])) - xs[ok], axis=1)
    return err.reshape(q.shape[:-1])


def _stats_mm(gp, errors: np.ndarray) -> dict[str, Any]:
    e = np.asarray(errors, dtype=float).ravel()
    e = e[np.isfinite(e)]
    if len(e) == 0:
        nan = float("nan")
        return {"count": 0, "mean_mm": nan, "median_mm": nan, "p95_mm": nan, "max_mm": nan, "rmse_mm": nan}
    s = gp.error_stats(e.tolist())
    return {
        "count": int(s["count"]),
        "mean_mm": s["mean"] * 1e3,
        "median_mm": s["median"] * 1e3,
        "p95_mm": s["p95"] * 1e3,
        "max_mm": s["max"] * 1e3,
        "rmse_mm": s["rmse"] * 1e3,
    }


def _grmse(gp, errors: np.ndarray, reach: float) -> float:
    e = np.asarray(errors, dtype=float).ravel()
    e = e[np.isfinite(e)]
    return float(gp.grmse_percent(e.tolist(), reach)) if len(e) else float("nan")


def _is_paper_arm(robot) -> bool:
    return robot.name == "paper-arm"


def measure_latency(model, x: np.ndarray, n_predict: int = 200, n_solve: int = 50, seed: int = 0) -> dict[str, np.ndarray]:
    """Wall-clock latency samples (µs) of single-target calls: ``predict`` (1 sample) and
    ``solve(n_solutions=1)``, cycling through the targets ``x``. Returns arrays
    ``predict_us`` and ``solve_us``."""
    x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 3))
    # warm up (first calls touch fresh memory)
    for i in range(min(5, len(x))):
        model.predict(x[i], 1, seed=seed)
        model.solve(x[i], n_solutions=1, seed=seed)
    pred = np.empty(n_predict)
    for i in range(n_predict):
        xi = x[i % len(x)]
        t0 = time.perf_counter_ns()
        model.predict(xi, 1, seed=seed)
        pred[i] = (time.perf_counter_ns() - t0) / 1e3
    sol = np.empty(n_solve)
    for i in range(n_solve):
        xi = x[i % len(x)]
        t0 = time.perf_counter_ns()
        model.solve(xi, n_solutions=1, seed=seed)
        sol[i] = (time.perf_counter_ns() - t0) / 1e3
    return {"predict_us": pred, "solve_us": sol}


def evaluate(
    model,
    test_x,
    n_solutions: int = 8,
    seed: int = 0,
    latency: bool = True,
    n_latency: int = 200,
    throughput_batch: int = 10_000,
    latency_samples: bool = False,
) -> dict[str, Any]:
    """Metrics of a trained model on held-out targets ``test_x`` (N, 3), in mm / % / µs.

    Returns a JSON-serialisable dict with

    - ``raw``: the generator alone (``model.predict``, one sample per target): error stats
      (``mean_mm``, ``median_mm``, ``p95_mm``, ``max_mm``, ``rmse_mm``), ``grmse_percent``,
      ``collision_rate``, ``centroid_gap_mm`` (paper Fig. 7); for paper-arm also the branch
      coverage of ``n_solutions`` raw samples per target, strict (``branch_coverage``: within
      0.1 rad and 1 mm of a collision-free analytic branch) and loose
      (``branch_coverage_loose``: 0.3 rad, 10 mm).
    - ``refined``: the solver (``model.solve``, generator + PSO + polish): error stats over
      valid solutions, ``grmse_percent``, ``collision_rate`` of returned rows,
      ``unflagged_collisions`` (rows flagged collision-free that do collide; must be 0),
      ``reachable_fraction``, ``solutions_per_target``, ``branch_coverage`` (paper-arm),
      ``seconds`` and ``targets_per_s``.
    - ``latency`` (if ``latency``): median single-target ``predict_us`` and ``solve_us``
      (``solve(n_solutions=1)``), ``predict_throughput_per_s`` (a batch of
      ``throughput_batch`` targets). With ``latency_samples`` the raw samples (numpy arrays,
      µs) are added as ``latency_samples`` (``predict_us``, ``solve_us``).
    """
    gp = _gp()
    robot = model.robot
    dof = model.dof
    reach = robot.reach
    x = np.ascontiguousarray(np.asarray(test_x, dtype=float).reshape(-1, 3))
    n = len(x)
    if n == 0:
        raise ValueError("evaluate: test_x has no targets")
    paper_arm = _is_paper_arm(robot)

    # --- raw generator -------------------------------------------------------------------
    q1 = np.ascontiguousarray(model.predict(x, n_samples=1, seed=seed)[:, 0, :])
    e1 = position_errors(robot, x, q1)
    raw: dict[str, Any] = _stats_mm(gp, e1)
    raw["grmse_percent"] = _grmse(gp, e1, reach)
    raw["collision_rate"] = float(gp.collision_rate(robot, q1))
    raw["centroid_gap_mm"] = float(gp.centroid_gap(robot, x, q1)) * 1e3
    qk = None
    if n_solutions > 0:
        qk = np.ascontiguousarray(model.predict(x, n_samples=n_solutions, seed=seed + 1))
        raw["collision_rate_k"] = float(gp.collision_rate(robot, qk))
        if paper_arm:
            raw["branch_coverage"] = float(gp.branch_coverage(robot, x, qk))
            raw["branch_coverage_loose"] = float(gp.branch_coverage(robot, x, qk, tol_q=0.3, tol_x=0.01))

    # --- refined solver ------------------------------------------------------------------
    t0 = time.perf_counter()
    sol = model.solve(x, n_solutions=max(1, n_solutions), seed=seed)
    t_solve = time.perf_counter() - t0
    sq = np.asarray(sol.q, dtype=float).reshape(n, -1, dof)
    valid = np.asarray(sol.valid).reshape(n, -1)
    perr = np.asarray(sol.position_error, dtype=float).reshape(n, -1)
    flagged = np.asarray(sol.collision).reshape(n, -1)
    present = ~np.isnan(sq).any(axis=2)
    ref: dict[str, Any] = _stats_mm(gp, perr[valid])
    ref["grmse_percent"] = _grmse(gp, perr[valid], reach)
    rows = np.ascontiguousarray(sq[present])
    if len(rows):
        ref["collision_rate"] = float(gp.collision_rate(robot, rows))
        truly = np.asarray(robot.in_collision(rows), dtype=bool)
        ref["unflagged_collisions"] = int(np.sum(truly & ~flagged[present]))
    else:
        ref["collision_rate"] = float("nan")
        ref["unflagged_collisions"] = 0
    ref["reachable_fraction"] = float(np.mean(np.asarray(sol.reachable, dtype=bool)))
    ref["solutions_per_target"] = float(np.mean(np.asarray(sol.count)))
    ref["valid_fraction"] = float(valid.any(axis=1).mean())
    if paper_arm:
        ref["branch_coverage"] = float(gp.branch_coverage(robot, x, np.ascontiguousarray(sq)))
    ref["seconds"] = t_solve
    ref["targets_per_s"] = n / t_solve if t_solve > 0 else float("inf")

    out: dict[str, Any] = {
        "robot": robot.name,
        "n_targets": n,
        "n_solutions": n_solutions,
        "seed": seed,
        "raw": raw,
        "refined": ref,
    }

    # --- latency -------------------------------------------------------------------------
    if latency:
        lat = measure_latency(model, x, n_predict=n_latency, n_solve=max(10, n_latency // 4), seed=seed)
        big = np.ascontiguousarray(np.resize(x, (throughput_batch, 3)))
        model.predict(big[:100], 1, seed=seed)
        t0 = time.perf_counter()
        model.predict(big, 1, seed=seed)
        dt = time.perf_counter() - t0
        out["latency"] = {
            "predict_us": float(np.median(lat["predict_us"])),
            "predict_us_p95": float(np.percentile(lat["predict_us"], 95)),
            "solve_us": float(np.median(lat["solve_us"])),
            "solve_us_p95": float(np.percentile(lat["solve_us"], 95)),
            "predict_throughput_per_s": throughput_batch / dt if dt > 0 else float("inf"),
            "throughput_batch": throughput_batch,
        }
        if latency_samples:
            out["latency_samples"] = lat
    return out


def history_at(history: Mapping[str, Sequence[float]], epochs: Iterable[int]) -> list[dict[str, float]]:
    """Rows of a training history at the given epochs (1-based; epochs past the end are
    skipped): ``epoch``, ``time_s``, ``val_error_mm``, ``val_error_median_mm``,
    ``refined_error_mm``, ``d_loss``, ``g_loss``."""
    h = {k: np.asarray(v, dtype=float) for k, v in history.items()}
    n = len(h.get("val_error", []))
    rows = []
    for e in epochs:
        if not 1 <= e <= n:
            continue
        i = e - 1
        row = {"epoch": int(e)}
        if "time" in h:
            row["time_s"] = float(h["time"][i])
        for key, name in (("val_error", "val_error_mm"), ("val_error_median", "val_error_median_mm"), ("refined_error", "refined_error_mm")):
            if key in h:
                row[name] = float(h[key][i]) * 1e3
        for key in ("d_loss", "g_loss"):
            if key in h:
                row[key] = float(h[key][i])
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------------------
# tables

def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}".replace(",", " ")
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞"
        a = abs(v)
        if a != 0 and (a < 10 ** -nd or a >= 1e6):
            return f"{v:.{nd - 1}e}"
        return f"{v:.{nd}f}" if a < 100 else f"{v:.1f}"
    return str(v)


def _get(d: Mapping[str, Any], path: str) -> Any:
    cur: Any = d
    for part in path.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _time_str(seconds: Optional[float]) -> str:
    if seconds is None or (isinstance(seconds, float) and math.isnan(seconds)):
        return "—"
    if seconds >= 60:
        return f"{seconds / 60:.2f} min"
    return f"{seconds:.1f} s"


_COLUMNS: list[tuple[str, str, int]] = [
    # header, key path in a row, decimals
    ("GRMSE raw %", "raw.grmse_percent", 4),
    ("GRMSE refined %", "refined.grmse_percent", 6),
    ("raw mean / max mm", "raw.mean_mm|raw.max_mm", 2),
    ("refined mean / max mm", "refined.mean_mm|refined.max_mm", 5),
    ("coverage raw (loose) / refined", "raw.branch_coverage_loose|refined.branch_coverage", 3),
    ("collision raw / refined", "raw.collision_rate|refined.collision_rate", 3),
    ("unflagged", "refined.unflagged_collisions", 0),
    ("sol./target", "refined.solutions_per_target", 2),
    ("centroid gap mm", "raw.centroid_gap_mm", 2),
    ("predict µs", "latency.predict_us", 1),
    ("solve µs", "latency.solve_us", 1),
]


def results_table(rows: Sequence[Mapping[str, Any]], paper: bool = True) -> str:
    """A Markdown table of evaluation rows. Each row is an ``evaluate`` result, optionally
    with ``label`` (method name), ``n_data`` (dataset size), ``epochs`` and
    ``train_time_s``. With ``paper`` the paper's Table 3 rows come first."""
    head = ["Method", "Data", "Epochs", "Train time"] + [c[0] for c in _COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    if paper:
        lo, hi = PAPER_PREDICTION_MS
        for name, v in PAPER_TABLE3.items():
            cells = [f"paper: {name}", "7 200", _fmt(int(v["epochs"])), f"{v['train_time_min']:.2f} min"]
            for h, key, nd in _COLUMNS:
                if key == "raw.grmse_percent":
                    cells.append(f"{v['grmse_percent']:.6f}")
                elif key == "latency.predict_us":
                    cells.append(f"{lo * 1e3:.1f}–{hi * 1e3:.1f}")
                else:
                    cells.append("—")
            lines.append("| " + " | ".join(cells) + " |")
    for r in rows:
        cells = [
            str(r.get("label", "model")),
            _fmt(r.get("n_data")),
            _fmt(r.get("epochs")),
            _time_str(r.get("train_time_s")),
        ]
        for h, key, nd in _COLUMNS:
            parts = [_fmt(_get(r, k), nd) for k in key.split("|")]
            cells.append(" / ".join(parts))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def epochs_table(runs: Mapping[str, Mapping[str, Sequence[float]]], epochs: Sequence[int]) -> str:
    """A Markdown table of validation error at intermediate epochs, read from each run's
    training history (``runs``: label -> ``model.history``)."""
    head = ["Method", "Epoch", "Time", "val mean mm", "val median mm", "refined mm", "D loss", "G loss"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for label, h in runs.items():
        for row in history_at(h, epochs):
            lines.append(
                "| "
                + " | ".join(
                    [
                        label,
                        _fmt(row["epoch"]),
                        _time_str(row.get("time_s")),
                        _fmt(row.get("val_error_mm"), 2),
                        _fmt(row.get("val_error_median_mm"), 2),
                        _fmt(row.get("refined_error_mm"), 4),
                        _fmt(row.get("d_loss"), 3),
                        _fmt(row.get("g_loss"), 3),
                    ]
                )
                + " |"
            )
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# JSON

def to_jsonable(obj: Any) -> Any:
    """Converts numpy scalars/arrays (and tuples) to plain Python; NaN/inf become None."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def write_json(path: os.PathLike | str, data: Any, indent: int = 2) -> str:
    """Writes ``data`` as JSON atomically (see ``write_text``); NaN/inf become null.
    Returns the path."""
    return write_text(path, json.dumps(to_jsonable(data), indent=indent, allow_nan=False) + "\n", suffix=".json")


def write_text(path: os.PathLike | str, text: str, suffix: str = "") -> str:
    """Writes text (UTF-8) atomically, as ``write_bytes``. Returns the path."""
    return write_bytes(path, text.encode("utf-8"), suffix=suffix)


def write_bytes(path: os.PathLike | str, data: bytes, suffix: str = "") -> str:
    """Writes bytes atomically: a temporary file in the same directory, flushed to disk, then
    ``os.replace``. Returns the path."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def changed_keys(old: Optional[Mapping[str, Any]], new: Mapping[str, Any]) -> list[str]:
    """Keys whose values differ between ``old`` (as read back from ``write_json``) and ``new``
    (compared in its JSON form), keys missing on either side included; every key of ``new`` if
    ``old`` is None. Empty means equal."""
    norm = json.loads(json.dumps(to_jsonable(dict(new))))
    if old is None:
        return sorted(norm)
    return sorted(k for k in set(norm) | set(old) if old.get(k, None) != norm.get(k, None) or (k in old) != (k in norm))
