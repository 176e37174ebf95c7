"""Checks a reproduction's output: every figure a real, non-blank PNG; results parse.

Usage: python scripts/check_figures.py OUT_DIR

OUT_DIR is a ``ganpso reproduce`` output (results.json, results.md, >= 5 figures) or a
``ganpso pose-report`` output (pose_report.json, pose_report.md, its 3 figures).
"""
import json
import math
import pathlib
import sys

import matplotlib.image as mpimg
import numpy as np


def _distinct_pixels(img: np.ndarray) -> int:
    """Distinct pixel values (colours at 8 bits per channel, as stored in the PNG), packed
    into one integer per pixel (np.unique(axis=0) on rows is far slower)."""
    a = np.asarray(img)
    if a.dtype.kind == "f":
        a = np.round(a * 255.0)
    a = a.astype(np.uint64)
    if a.ndim == 2:
        return len(np.unique(a))
    packed = np.zeros(a.shape[:2], dtype=np.uint64)
    for c in range(a.shape[-1]):
        packed = (packed << np.uint64(16)) | a[..., c]
    return len(np.unique(packed))


def check_pngs(pngs) -> list:
    """Problems of the PNGs: too small a file or too few distinct pixel values (blank)."""
    bad = []
    for p in pngs:
        img = mpimg.imread(p)
        distinct = _distinct_pixels(img)
        if p.stat().st_size < 5000 or distinct < 16:
            bad.append(f"{p.name}: {p.stat().st_size} bytes, {distinct} distinct pixel values")
    return bad


def check_pose_report(d: pathlib.Path) -> list:
    res = json.loads((d / "pose_report.json").read_text())
    bad = []
    figs = res.get("figures", {})
    if len(figs) < 3:
        bad.append(f"pose_report.json lists {len(figs)} figures")
    for name in figs.values():
        if not (d / name).exists():
            bad.append(f"{name} is listed but missing")
    ev = res.get("evaluate", {})
    for kind in ("generator", "uniform"):
        s = ev.get(kind, {}).get("success")
        if not (isinstance(s, (int, float)) and 0.0 <= s <= 1.0):
            bad.append(f"evaluate.{kind}.success = {s!r}")
    for key in ("median_mm", "median_deg"):
        v = ev.get("raw", {}).get(key)
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            bad.append(f"evaluate.raw.{key} = {v!r}")
    if not (d / "pose_report.md").read_text().strip():
        bad.append("pose_report.md is empty")
    return bad


def main(out: str) -> int:
    d = pathlib.Path(out)
    pose = (d / "pose_report.json").exists() and not (d / "results.json").exists()
    pngs = sorted(d.glob("pose_*.png" if pose else "*.png"))
    need = 3 if pose else 5
    if len(pngs) < need:
        print(f"only {len(pngs)} figures in {d}")
        return 1
    bad = check_pngs(pngs)
    if pose:
        bad += check_pose_report(d)
    else:
        res = json.loads((d / "results.json").read_text())
        if len(res.get("rows", [])) < 6:
            bad.append(f"results.json has {len(res.get('rows', []))} rows")
        if not (d / "results.md").read_text().strip():
            bad.append("results.md is empty")
    for line in bad:
        print("BAD", line)
    print(f"{len(pngs)} figures checked, {len(bad)} problems")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
