"""The presentation layer: tables, latency, JSON, figures and the reproduce pipeline, on top of
the core's gp.evaluate."""
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import ganpso_rs as gp
from ganpso_rs import analysis as an

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402

from ganpso_rs import plots  # noqa: E402
from ganpso_rs import reproduce as rp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def trained():
    robot = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(robot, 2000, seed=0)
    model = gp.train(robot, ds, gp.TrainConfig(epochs=5, seed=0), progress=False)
    test = gp.generate_dataset(robot, 120, seed=77)
    return robot, ds, model, test


@pytest.fixture(scope="module")
def result(trained):
    robot, ds, model, test = trained
    ev = gp.evaluate(model, x=test.x, n_solutions=4, seed=0)
    ev["latency"] = an.latency(model, test.x, n=30, throughput_batch=2000, samples=True)
    return ev


def assert_png(path, min_bytes=5_000):
    path = pathlib.Path(path)
    assert path.exists() and path.suffix == ".png"
    assert path.stat().st_size > min_bytes, f"{path.name} is only {path.stat().st_size} bytes"
    img = mpimg.imread(str(path))
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    flat = img.reshape(-1, img.shape[-1])
    assert len(np.unique(flat[:: max(1, len(flat) // 20000)], axis=0)) > 10, f"{path.name} looks blank"


# ---------------------------------------------------------------------------- evaluate


def test_evaluate_keys_and_values(trained, result):
    robot, ds, model, test = trained
    r = result
    assert r["targets"] == 120 and r["n_solutions"] == 4
    raw, ref, lat = r["raw"], r["refined"], r["latency"]
    for d in (raw, ref):
        assert set(d) == {"mean_mm", "median_mm", "p95_mm", "max_mm", "grmse_percent", "collision_rate",
                          "centroid_gap_mm", "coverage"}
        assert 0 <= d["collision_rate"] <= 1
        assert d["median_mm"] <= d["p95_mm"] <= d["max_mm"]
        assert d["mean_mm"] <= d["max_mm"]
    # raw generator after 5 epochs: finite, sizeable errors within twice the reach
    assert 0 < raw["mean_mm"] < 2 * robot.reach * 1e3
    assert raw["centroid_gap_mm"] >= 0
    assert 0 <= raw["coverage"] <= 1
    # refined solver: exact, collision-free, nothing hidden
    assert ref["max_mm"] <= 1e-3  # solve's tol is 1e-6 m
    assert ref["grmse_percent"] < 1e-3
    assert ref["collision_rate"] == 0.0
    assert r["unflagged_collisions"] == 0
    assert r["reachable_fraction"] == 1.0
    assert 1 <= r["mean_solutions"] <= 4
    assert 0 < ref["coverage"] <= 1
    assert r["solve_seconds"] > 0
    # latency (presentation)
    assert lat["predict_us"] > 0 and lat["solve_us"] > 0 and lat["predict_throughput_per_s"] > 0
    assert lat["predict_us"] <= lat["predict_us_p95"]
    assert lat["samples"]["predict_us"].shape == (30,)
    # serialisable
    json.dumps(an.to_jsonable(r), allow_nan=False)


def test_evaluate_matches_direct_computation(trained, result):
    robot, ds, model, test = trained
    q = model.predict(test.x, 1, seed=0)[:, 0]
    e = np.linalg.norm(robot.position(q) - test.x, axis=1)
    assert result["raw"]["mean_mm"] == pytest.approx(e.mean() * 1e3, rel=1e-9)
    assert result["raw"]["max_mm"] == pytest.approx(e.max() * 1e3, rel=1e-9)
    assert result["raw"]["collision_rate"] == pytest.approx(robot.in_collision(q).mean())
    again = gp.evaluate(model, x=test.x, n_solutions=4, seed=0)
    assert again["raw"] == result["raw"] and again["refined"] == result["refined"]


def test_evaluate_rejects_empty(trained):
    with pytest.raises(gp.InvalidValueError, match="no targets"):
        gp.evaluate(trained[2], x=np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no targets"):
        an.latency(trained[2], np.zeros((0, 3)))


# ---------------------------------------------------------------------------- tables


def test_results_table_contains_rows_and_paper(result):
    rows = [dict(result, label="GAN-PSO 50", n_data=2000, epochs=5, train_time_s=3.5), dict(result, label="GAN", n_data=2000, epochs=5, train_time_s=75.0)]
    t = an.results_table(rows)
    lines = t.splitlines()
    assert len(lines) == 2 + 2 + 2
    assert all(line.startswith("|") and line.endswith("|") for line in lines)
    assert len({line.count("|") for line in lines}) == 1
    assert "paper: GANs-PSO" in t and "0.027475" in t and "6.402591" in t and "19.17 min" in t and "6.43 min" in t
    assert "27.0–28.4" in t
    assert "| GAN-PSO 50 | 2 000 | 5 | 3.5 s |" in t and "1.25 min" in t
    assert f"{result['raw']['grmse_percent']:.4f}" in t
    plain = an.results_table(rows[:1], paper=False)
    assert "paper" not in plain and len(plain.splitlines()) == 3
    assert an.PAPER_TABLE3["GANs"] == {"train_time_min": 6.43, "epochs": 5000, "grmse_percent": 6.402591}
    assert an.PAPER_TABLE3["GANs-PSO"]["train_time_min"] == 19.17
    assert an.PAPER_PREDICTION_MS == (0.0270, 0.0284)


def test_results_table_missing_values():
    t = an.results_table([{"label": "empty"}], paper=False)
    assert "| empty | — | — | — |" in t


def test_history_at_and_epochs_table(trained):
    h = trained[2].history
    rows = an.history_at(h, [1, 3, 5, 50])
    assert [r["epoch"] for r in rows] == [1, 3, 5]
    assert rows[0]["val_error_mm"] == pytest.approx(h["val_error"][0] * 1e3)
    assert rows[2]["time_s"] == pytest.approx(h["time"][4])
    t = an.epochs_table({"run A": h, "run B": h}, [1, 5])
    assert t.count("| run A |") == 2 and t.count("| run B |") == 2


# ---------------------------------------------------------------------------- JSON


def test_write_json_atomic(tmp_path):
    p = tmp_path / "sub" / "r.json"
    data = {"a": np.float64(1.5), "b": np.arange(3), "c": float("nan"), "d": (np.bool_(True), np.int64(4)), "e": {"f": np.inf}}
    assert an.write_json(p, data) == str(p)
    back = json.loads(p.read_text())
    assert back == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": [True, 4], "e": {"f": None}}
    # a failing write leaves the old file intact and no temporary file behind
    with pytest.raises(TypeError):
        an.write_json(p, {"bad": object()})
    assert json.loads(p.read_text()) == back
    assert sorted(os.listdir(p.parent)) == ["r.json"]
    an.write_text(tmp_path / "t.md", "hello\n")
    assert (tmp_path / "t.md").read_text() == "hello\n"


# ---------------------------------------------------------------------------- plots


def test_plot_distribution(tmp_path, trained):
    robot, ds, model, test = trained
    gen = model.predict(ds.x, 1)[:, 0]
    p = plots.plot_distribution(tmp_path / "dist.png", robot, ds.q, {"G": gen, "G2": gen[:100]})
    assert p == str(tmp_path / "dist.png")
    assert_png(p)
    assert_png(plots.plot_distribution(tmp_path / "d1.png", robot, ds.q, gen, max_points=300))
    assert_png(plots.plot_distribution(tmp_path / "d0.png", robot, ds.q))


def test_plot_training_and_error(tmp_path, trained):
    h = trained[2].history
    assert_png(plots.plot_training(tmp_path / "train.png", h))
    assert_png(plots.plot_training(tmp_path / "train2.png", {"a": h, "b": h}))
    assert_png(plots.plot_error_vs_epochs(tmp_path / "err.png", {"a": h, "b": h}, marks={"a": [(5, 0.05)]}, reach=0.15))
    assert_png(plots.plot_error_vs_epochs(tmp_path / "errt.png", {"a": h}, x_axis="time"))
    with pytest.raises(ValueError, match="x_axis"):
        plots.plot_error_vs_epochs(tmp_path / "bad.png", {"a": h}, x_axis="minutes")


def test_plot_arm_and_motions(tmp_path, trained):
    robot, ds, model, test = trained
    sol = model.solve(test.x[:1], n_solutions=8)
    q = sol.q[0]
    assert_png(plots.plot_arm(tmp_path / "arm.png", robot, q, target=test.x[0]))
    assert_png(plots.plot_arm(tmp_path / "arm_ur5.png", gp.Robot.preset("ur5"), np.zeros((1, 6)), capsules=False))
    mo = rp.motion(model, (0.10, -0.05, 0.08), (0.10, 0.05, 0.08), n=15)
    assert_png(plots.plot_motions(tmp_path / "motions.png", robot, [dict(mo, label="M1"), mo]))
    assert_png(plots.plot_joint_path(tmp_path / "joints.png", mo["q"], mo["qdot"], t=mo["t"], switches=[3]))
    assert_png(plots.plot_joint_path(tmp_path / "joints1.png", mo["q"][:, 0], mo["qdot"][:, 0]))


def test_plot_latency(tmp_path, result):
    s = result["latency"]["samples"]
    assert_png(plots.plot_latency(tmp_path / "lat.png", {"predict": s["predict_us"], "solve(1)": s["solve_us"]}))
    assert_png(plots.plot_latency(tmp_path / "lat2.png", {"predict": s["predict_us"]}, paper_ms=None))


def test_plots_need_matplotlib_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match="pip install matplotlib"):
        plots._plt()


# ---------------------------------------------------------------------------- motions


def test_motion(trained):
    robot, ds, model, test = trained
    mo = rp.motion(model, (0.06, 0.0, 0.05), (0.11, 0.02, 0.11), n=20, duration=1.0)
    assert mo["q"].shape == (20, 3) and mo["qdot"].shape == (20, 3) and mo["x"].shape == (20, 3)
    assert mo["method"] == "model.trajectory"
    ok = ~np.isnan(mo["q"]).any(axis=1)
    assert ok.all()
    assert np.nanmax(mo["position_error"]) < 1e-5 and not mo["collision"].any()
    np.testing.assert_allclose(mo["x"][0], [0.06, 0.0, 0.05])
    assert mo["t"][-1] == pytest.approx(1.0)
    # continuity on one branch: consecutive waypoints close in joint space except at switches.
    # The trajectory measures steps wrapped to (-π, π] (a +π → -π step of q1 is not a
    # switch there); `jumps` reports unwrapped steps > 0.2 rad.
    d = np.angle(np.exp(1j * np.diff(mo["q"], axis=0)))
    steps = np.abs(d).max(axis=1)
    others = np.delete(steps, [s - 1 for s in mo["switches"] if 0 < s < 20])
    assert others.max() < 0.25
    raw_steps = np.abs(np.diff(mo["q"], axis=0)).max(axis=1)
    assert mo["jumps"] == [int(i + 1) for i in np.flatnonzero(raw_steps > 0.2)]
    # velocities follow the path: J qdot ≈ xdot away from switches
    xdot = np.gradient(mo["x"], mo["t"][1] - mo["t"][0], axis=0)
    J = robot.jacobian(mo["q"])[:, :3]
    i = 10
    if i not in mo["switches"]:
        np.testing.assert_allclose(J[i] @ mo["qdot"][i], xdot[i], atol=1e-3)


# ---------------------------------------------------------------------------- reproduce


def test_schedules():
    for kind in ("full", "quick", "tiny"):
        s = rp.schedule(kind)
        labels = {(r.label, r.n_data) for r in s.runs}
        assert len(labels) == len(s.runs) == 6
        assert {r.recipe for r in s.runs} == {"paper", "ours"}
        assert {r.mode for r in s.runs} == {"gan", "gan-pso"}
        assert {r.particles for r in s.runs if r.mode == "gan-pso"} == {50, 100}
    assert {r.n_data for r in rp.schedule("full").runs} == {3600, 7200}
    assert {r.n_data for r in rp.schedule("quick").runs} == {3600, 7200}
    assert rp.schedule("full").n_test == rp.schedule("quick").n_test == 1000
    assert sum(r.cap_s for r in rp.schedule("quick").runs) <= 125
    assert sum(r.cap_s for r in rp.schedule("full").runs) <= 26 * 60
    assert sum(r.cap_s for r in rp.schedule("full").runs) < 27 * 60
    with pytest.raises(ValueError, match="unknown schedule"):
        rp.schedule("huge")


def test_reproduce_tiny_end_to_end(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "python") + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, "-m", "ganpso_rs", "reproduce", "--tiny", "--out", str(out), "--seed", "3", "--no-progress"],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "| paper: GANs-PSO |" in proc.stdout and "| GAN-PSO 100 |" in proc.stdout
    assert "[reproduce" in proc.stderr  # progress on stderr
    res = json.loads((out / "results.json").read_text())
    assert res["schedule"] == "tiny" and res["seed"] == 3
    assert len(res["rows"]) == 6
    for row in res["rows"]:
        assert row["epochs"] >= 1 and row["train_time_s"] >= 0
        assert row["unflagged_collisions"] == 0
        assert row["raw"]["grmse_percent"] > 0
        assert "predict_us" in row["latency"]
    assert set(res["epochs_used"]) == {r["key"] for r in res["rows"]}
    assert res["paper_table3"]["GANs-PSO"]["grmse_percent"] == 0.027475
    assert len(res["motions"]) == 4
    figs = res["figures"]
    assert len(figs) >= 9
    for name in figs.values():
        assert_png(out / name)
    md = (out / "results.md").read_text()
    assert "| paper: GANs |" in md and "Epochs trained:" in md
    for name in figs.values():
        assert name in md
    assert not [f for f in os.listdir(out) if f.startswith(".tmp")]


def test_cli_reproduce_needs_out():
    from ganpso_rs.__main__ import main

    with pytest.raises(SystemExit):
        main(["reproduce", "--tiny"])
