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
