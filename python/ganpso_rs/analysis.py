"""Presentation of evaluations: result tables, latency sampling and JSON output.

The metrics themselves are computed in Rust (``ganpso_rs.evaluate``, the same dict as
``ganpso eval --json``): errors in millimetres, GRMSE in percent of the robot's reach (the
paper's ``G_RMSE``). Latencies here are in microseconds.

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
    "POSE_ANCHORS",
    "pose_table",
    "measure_latency",
    "latency",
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


#: Published anchors of full-pose IK, cited (never measured here): each entry's ``text`` is
#: what the report prints beside the measured value; ``source`` says whose number it is.
POSE_ANCHORS: dict[str, dict[str, Any]] = {
    "ikflow_raw": {"position_mm": 5.4, "rotation_deg": 2.0, "hardware": "GPU", "source": "IKFlow (published)"},
    "paik_raw": {"position_mm": 2.9, "rotation_deg": 1.5, "source": "PAIK (published)"},
    "ikflow_raw_colliding": {"percent": [3.0, 6.0], "source": "IKFlow (published, as cited in issue 13)"},
    "tracik_panda": {"success_percent": 99.88, "mean_ms": 0.37, "poses": 10000, "tol": 1e-5,
                     "collision_checking": False, "source": "TRAC-IK (published)"},
    "tracik_ur5": {"success_percent": 99.17, "poses": 10000, "tol": 1e-5, "collision_checking": False,
                   "source": "TRAC-IK (published)"},
    "curobo_v2": {"collision_free_ik_per_s": 37000, "hardware": "GPU", "source": "cuRobo v2 (published)"},
    "ikflow_lm_1000": {"seconds": 0.19, "solutions": 1000, "hardware": "GPU", "source": "IKFlow + LM (published)"},
}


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


def latency(model, x: np.ndarray, n: int = 200, throughput_batch: int = 10_000, seed: int = 0,
            samples: bool = False) -> dict[str, Any]:
    """Wall-clock latency on this machine: median / p95 single-target ``predict_us`` and
    ``solve_us`` (``solve(n_solutions=1)``, ``max(10, n // 4)`` samples) and
    ``predict_throughput_per_s`` over a batch of ``throughput_batch`` targets. With
    ``samples`` the raw samples (µs) are added as ``samples`` (``predict_us``, ``solve_us``)."""
    x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 3))
    if len(x) == 0:
        raise ValueError("latency: x has no targets")
    lat = measure_latency(model, x, n_predict=n, n_solve=max(10, n // 4), seed=seed)
    big = np.ascontiguousarray(np.resize(x, (throughput_batch, 3)))
    model.predict(big[:100], 1, seed=seed)
    t0 = time.perf_counter()
    model.predict(big, 1, seed=seed)
    dt = time.perf_counter() - t0
    out: dict[str, Any] = {
        "predict_us": float(np.median(lat["predict_us"])),
        "predict_us_p95": float(np.percentile(lat["predict_us"], 95)),
        "solve_us": float(np.median(lat["solve_us"])),
        "solve_us_p95": float(np.percentile(lat["solve_us"], 95)),
        "predict_throughput_per_s": throughput_batch / dt if dt > 0 else float("inf"),
        "throughput_batch": throughput_batch,
    }
    if samples:
        out["samples"] = lat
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
    ("coverage raw / refined", "raw.coverage|refined.coverage", 3),
    ("collision raw / refined", "raw.collision_rate|refined.collision_rate", 3),
    ("unflagged", "unflagged_collisions", 0),
    ("sol./target", "mean_solutions", 2),
    ("centroid gap mm", "raw.centroid_gap_mm", 2),
    ("predict µs", "latency.predict_us", 1),
    ("solve µs", "latency.solve_us", 1),
]


def results_table(rows: Sequence[Mapping[str, Any]], paper: bool = True) -> str:
    """A Markdown table of evaluation rows. Each row is a ``ganpso_rs.evaluate`` result,
    optionally with ``latency`` (a :func:`latency` dict), ``label`` (method name), ``n_data``
    (dataset size), ``epochs`` and ``train_time_s``. With ``paper`` the paper's Table 3 rows come first."""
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


def _us(v: Any) -> str:
    if v is None or not math.isfinite(float(v)):
        return "—"
    v = float(v)
    return f"{v / 1e3:.2f} ms" if v >= 1e3 else f"{v:.0f} µs"


def _pct(v: Any, nd: int = 2) -> str:
    return "—" if v is None or not math.isfinite(float(v)) else f"{100 * float(v):.{nd}f} %"


def pose_table(report: Mapping[str, Any]) -> str:
    """The Markdown table of a pose report (:func:`ganpso_rs.reproduce.pose_report`): each
    measure of ``report["evaluate"]`` (a pose model's ``ganpso_rs.evaluate`` dict) and of the
    report's own per-pose measurements, beside the published anchors (:data:`POSE_ANCHORS`),
    which are cited, never measured here."""
    ev = report["evaluate"]
    raw, g, u, div = ev["raw"], ev["generator"], ev["uniform"], ev["diversity"]
    name = str(report.get("robot", "")).lower()
    panda, ur5 = "panda" in name, "ur5" in name
    A = POSE_ANCHORS
    n, k = ev["targets"], ev["n_solutions"]
    tr = A["tracik_panda"] if panda else A["tracik_ur5"] if ur5 else None
    ft = report.get("first_solution", {})
    th = report.get("thousand")
    rows: list[tuple[str, str, str]] = [
        (f"raw generator position error, median / mean ({raw.get('samples_per_pose', 1)} samples per pose: one per mode code)",
         f"{raw['median_mm']:.1f} / {raw['mean_mm']:.1f} mm",
         f"IKFlow {A['ikflow_raw']['position_mm']} mm (GPU-trained; its evaluation script reports the mean); "
         f"PAIK {A['paik_raw']['position_mm']} mm (both Panda)"),
        ("raw generator rotation error, median / mean", f"{raw['median_deg']:.1f} / {raw['mean_deg']:.1f}°",
         f"IKFlow {A['ikflow_raw']['rotation_deg']}°; PAIK {A['paik_raw']['rotation_deg']}°"),
        ("raw generator, code 0 alone (what predict(pose, 1) returns), median", f"{raw.get('code0_median_mm', float('nan')):.1f} mm / {raw.get('code0_median_deg', float('nan')):.1f}°", "—"),
    ]
    if raw.get("correction_pass"):
        rows.append(("raw generator before its correction pass (the first pass alone), median / mean",
                     f"{raw['first_pass_median_mm']:.1f} / {raw['first_pass_mean_mm']:.1f} mm, "
                     f"{raw['first_pass_median_deg']:.1f} / {raw['first_pass_mean_deg']:.1f}°, "
                     f"{_pct(raw['first_pass_colliding'])} colliding",
                     "the rows above are after the pass: one FK and one small network more per sample"))
    rows += [
        ("raw samples outside the joint limits after decoding's turn and Euler flip (clamped onto them)", _pct(raw["outside_limits"]), "—"),
        ("raw samples colliding (self, ground, obstacles)", _pct(raw["colliding"]), "IKFlow 3–6 % self-colliding"),
        (f"success, generator seeds ({n} poses; 1e-6 m, 1e-6 rad, in limits, collision-free)", _pct(g["success"]),
         (f"TRAC-IK {'Panda' if panda else 'UR5'} {tr['success_percent']} % (10 000 poses, 1e-5, no collision checking)" if tr else "—")),
        ("success, uniform seeds (ablation, same polish)", _pct(u["success"]), "—"),
        (f"first solution, generator seeds, median / p99 (Rust-timed, first {ft.get('rust_timed', '?')} poses)",
         f"{_us(g['first_median_us'])} / {_us(g['first_p99_us'])}",
         f"TRAC-IK Panda {A['tracik_panda']['mean_ms']} ms mean (no collision checking)" if panda else "—"),
        ("first solution, uniform seeds, median / p99 (Rust-timed)", f"{_us(u['first_median_us'])} / {_us(u['first_p99_us'])}", "—"),
    ]
    if ft.get("generator") and ft.get("uniform"):
        fg, fu = ft["generator"], ft["uniform"]
        rows.append((f"first solution via Python `solve(seeds=...)`, median, generator / uniform ({ft['poses']} poses; "
                     "includes the binding's per-call overhead)",
                     f"{_us(fg['median_us'])} / {_us(fu['median_us'])}", "—"))
    rows += [
        ("batch, one exact collision-free solution per pose, all cores, generator / uniform",
         f"{_fmt(round(g['batch_per_s']))} / {_fmt(round(u['batch_per_s']))} poses/s",
         f"cuRobo v2 ≈ {_fmt(A['curobo_v2']['collision_free_ik_per_s'])} collision-free IK/s (GPU)"),
        (f"distinct valid solutions per pose (of {k}), generator / uniform", f"{g['mean_solutions']:.2f} / {u['mean_solutions']:.2f}", "—"),
    ]
    if th:
        rows.append(("1 000 distinct solutions asked of one pose: found, time",
                     f"{th['found']} in {th['seconds'] * 1e3:.1f} ms",
                     f"IKFlow + LM ≈ {A['ikflow_lm_1000']['seconds']} s for 1 000 exact solutions (GPU)"))
    rows.append((f"diversity: MMD² raw vs reference solutions (σ = {div['kernel_sigma']} rad, {div['targets']} poses × {div['samples']})",
                 f"{div['mmd2_raw']:.4f} (floor {div['mmd2_floor']:.4f})", "—"))
    if ev.get("branch_coverage") is not None:
        rows.append((f"UR branch coverage vs the closed-form branches ({k} solutions)", f"{ev['branch_coverage']:.3f}", "—"))
    if ev.get("branch_coverage_at_distinct") is not None:
        rows.append(("… counting branches closer than the solve's `distinct` as one", f"{ev['branch_coverage_at_distinct']:.3f}", "—"))
    if ev.get("branch_coverage_generator") is not None:
        rows.append(("… by the generator's seeds alone (no exploration)", f"{ev['branch_coverage_generator']:.3f}", "—"))
    rows.append(("returned rows flagged valid that are not (generator / uniform; must be 0)",
                 f"{g['unflagged_invalid']} / {u['unflagged_invalid']}", "—"))
    head = "| measure | ours (measured here, CPU) | published anchor (cited, not measured here) |"
    return "\n".join([head, "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows])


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
