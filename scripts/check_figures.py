"""Checks a reproduction's output: every figure a real, non-blank PNG; results parse.

Usage: python scripts/check_figures.py OUT_DIR
"""
import json
import pathlib
import sys

import matplotlib.image as mpimg
import numpy as np


def main(out: str) -> int:
    d = pathlib.Path(out)
    pngs = sorted(d.glob("*.png"))
    if len(pngs) < 5:
        print(f"only {len(pngs)} figures in {d}")
        return 1
    bad = []
    for p in pngs:
        img = mpimg.imread(p)
        distinct = len(np.unique(img.reshape(-1, img.shape[-1]) if img.ndim == 3 else img.ravel(), axis=0))
        if p.stat().st_size < 5000 or distinct < 16:
            bad.append(f"{p.name}: {p.stat().st_size} bytes, {distinct} distinct pixel values")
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
