"""Issue 13 §6: the pose evaluation report (``ganpso pose-report`` / ``reproduce.pose_report``)
of the shipped pose models: the table, the JSON and the figures, and its typed errors."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ganpso_rs as gp
from ganpso_rs import reproduce

pytest.importorskip("matplotlib")
ROOT = Path(__file__).resolve().parents[2]
N = 60


def check_figures():
    spec = importlib.util.spec_from_file_location("check_figures", ROOT / "scripts" / "check_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def panda_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("pose-report")
    rep = reproduce.pose_report("panda", n=N, out_dir=str(out), timed=30, progress=False)
    return rep, out


def finite(v):
    return isinstance(v, (int, float)) and math.isfinite(v)


def test_panda_report_fields_are_finite_and_sensible(panda_report):
    rep, out = panda_report
    ev = rep["evaluate"]
    assert ev["targets"] == N and ev["n_solutions"] == 8 and rep["robot"] == "panda"
    for kind in ("generator", "uniform"):
        s = ev[kind]
        assert 0.0 <= s["success"] <= 1.0
        assert s["unflagged_invalid"] == 0
        assert 0.0 <= s["mean_solutions"] <= 8.0
        for key in ("first_median_us", "first_p99_us", "batch_per_s"):
            assert finite(s[key]) and s[key] > 0, (kind, key, s[key])
    assert ev["generator"]["success"] > 0.9
    raw = ev["raw"]
    for key in ("median_mm", "mean_mm", "median_deg", "mean_deg"):
        assert finite(raw[key]) and raw[key] > 0
    assert 0.0 <= raw["outside_limits"] <= 1.0 and 0.0 <= raw["colliding"] <= 1.0
    assert ev["branch_coverage"] is None  # Panda is no UR-structured arm
    assert ev["branch_coverage_generator"] is None
    # the per-sample errors of the figure are the samples evaluate scores (same poses, same
    # draw: one per mode code of every pose)
    pp = rep["raw_per_pose"]
    k = raw["samples_per_pose"]
    assert k == 8  # the shipped Panda model's codes
    assert pp["position_mm"]["n"] == N * k and pp["rotation_deg"]["n"] == N * k
    assert pp["position_mm"]["median"] == pytest.approx(raw["median_mm"], rel=1e-6)
    assert pp["rotation_deg"]["median"] == pytest.approx(raw["median_deg"], rel=1e-6)
    assert pp["position_mm"]["mean"] == pytest.approx(raw["mean_mm"], rel=1e-6)
    # distinct solutions per pose: the generator-seeded counts are evaluate's
    spp = rep["solutions_per_pose"]
    assert spp["generator"]["mean"] == pytest.approx(ev["generator"]["mean_solutions"])
    assert int(np.sum(spp["generator"]["histogram"])) == N
    ft = rep["first_solution"]
    for kind in ("generator", "uniform"):
        assert ft[kind]["solved"] >= 1 and finite(ft[kind]["median_us"]) and ft[kind]["median_us"] > 0
    assert 0 < rep["thousand"]["found"] <= 1000 and rep["thousand"]["seconds"] > 0


def test_panda_report_table_cites_anchors(panda_report):
    rep, _ = panda_report
    t = rep["table"]
    assert t.startswith("| measure | ours (measured here, CPU) | published anchor (cited, not measured here) |")
    for s in ("IKFlow 5.4 mm", "its evaluation script reports the mean", "PAIK 2.9 mm", "IKFlow 2.0°", "PAIK 1.5°", "TRAC-IK Panda 99.88 %",
              "0.37 ms mean", "cuRobo v2 ≈ 37 000", "IKFlow + LM ≈ 0.19 s"):
        assert s in t, s
    assert "UR5 99.17" not in t


def test_panda_report_files(panda_report):
    rep, out = panda_report
    assert check_figures().main(str(out)) == 0
    assert set(rep["figures"]) == set(reproduce.POSE_FIGURES)
    for name in reproduce.POSE_FIGURES.values():
        assert (out / name).stat().st_size > 5000
    js = json.loads((out / "pose_report.json").read_text())
    assert js["evaluate"]["generator"]["unflagged_invalid"] == 0
    assert js["anchors"]["tracik_panda"]["success_percent"] == 99.88
    assert rep["table"] in (out / "pose_report.md").read_text()
    assert not list(out.glob(".tmp-*"))  # atomic writes leave no temporaries


def test_ur5_report_defaults_to_16_solutions_and_branch_coverage():
    rep = reproduce.pose_report("ur5", n=20, timed=5, thousand=False, progress=False)
    ev = rep["evaluate"]
    assert ev["n_solutions"] == 16 and 0.0 <= ev["branch_coverage"] <= 1.0
    # The generator's seeds alone are the first stage of the same solve: never more.
    assert 0.0 < ev["branch_coverage_generator"] <= ev["branch_coverage"] + 1e-12
    assert ev["generator"]["unflagged_invalid"] == 0 and ev["uniform"]["unflagged_invalid"] == 0
    assert "TRAC-IK UR5 99.17 %" in rep["table"] and "UR branch coverage" in rep["table"]
    assert "generator's seeds alone" in rep["table"]
    assert rep["figures"] == {}


@pytest.mark.parametrize(
    "kw, cls",
    [
        (dict(n=0), gp.InvalidValueError),
        (dict(n=-5), gp.InvalidValueError),
        (dict(n_solutions=0), gp.InvalidValueError),
        (dict(model="no-such-robot"), gp.GanpsoError),
        (dict(model="/nonexistent/dir/m.safetensors"), gp.GanpsoIOError),
    ],
)
def test_bad_arguments_are_typed_errors(kw, cls):
    args = dict(model="panda", n=5, timed=1, thousand=False, progress=False, figures=False)
    args.update(kw)
    with pytest.raises(cls):
        reproduce.pose_report(**args)


def test_position_model_is_rejected(tmp_path):
    robot = gp.Robot.preset("paper-arm")
    m = gp.train(robot, gp.generate_dataset(robot, 200, seed=1), gp.TrainConfig(mode="gan", epochs=1, val_samples=20), progress=False)
    with pytest.raises(gp.InvalidValueError, match="pose model"):
        reproduce.pose_report(m, n=5, progress=False)


def test_cli_pose_report_prints_the_table():
    # the files (--out) are checked through the Python function above, the same code
    out = subprocess.run(
        [sys.executable, "-m", "ganpso_rs", "pose-report", "--model", "panda", "--n", "10", "--timed", "3",
         "--no-thousand", "--no-progress"],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "| measure |" in out.stdout and "TRAC-IK Panda 99.88 %" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "ganpso_rs", "pose-report", "--model", "nope", "--n", "5"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "error:" in bad.stderr
