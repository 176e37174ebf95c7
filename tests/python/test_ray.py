"""Sweeps and the PSO tuner on a real Ray cluster: one head node on loopback with 2 CPUs,
started with `ray start --head` as a user would, and reached by its address."""
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest

import ganpso_rs as gp

ray = pytest.importorskip("ray")
pytest.importorskip("ray.tune")
from ray import cloudpickle  # noqa: E402

# The workers cannot import this test file: ship its functions by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

SMALL = dict(n_data=600, n_test=40, checkpoint_every=1)
# A throw-away cluster on loopback: no token authentication (see the README for real clusters).
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_DISABLE_DOCKER_CPU_WARNING": "1", "RAY_AUTH_MODE": "disabled"}


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_cli():
    return os.path.join(os.path.dirname(sys.executable), "ray")


@pytest.fixture(scope="module")
def cluster():
    """A Ray head node on 127.0.0.1 with 2 CPUs, run in the foreground (`ray start --block`)
    so that stopping it stops only this cluster; yields its address."""
    port = _free_port()
    env = {**os.environ, **RAY_ENV}
    cmd = [_ray_cli(), "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}",
           "--num-cpus=2", "--num-gpus=0", "--include-dashboard=false", "--disable-usage-stats"]
    head = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    address = f"127.0.0.1:{port}"
    saved_env = {k: os.environ.get(k) for k in RAY_ENV}
    os.environ.update(RAY_ENV)
    try:
        deadline = time.time() + 180
        while True:
            assert head.poll() is None, "ray start --head exited"
            assert time.time() < deadline, "the Ray head did not come up"
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
        ray.init(address=address, include_dashboard=False, log_to_driver=False)  # wait until usable
        ray.shutdown()
        yield address
    finally:
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if ray.is_initialized():
            ray.shutdown()
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
        # Ray remembers the last cluster started on this machine; forget this one, now gone.
        current = os.path.join(tempfile.gettempdir(), "ray", "ray_current_cluster")
        try:
            if open(current).read().strip().endswith(f":{port}"):
                os.remove(current)
        except OSError:
            pass


def _model_outputs(path, x):
    return gp.IkModel.load(path).predict(x, 2)


def test_ray_sweep_equals_local_and_reports_bad_configs(cluster, tmp_path):
    cfgs = [
        {"name": "gan", "epochs": 3, "mode": "gan", "seed": 1},
        {"name": "gan-pso", "epochs": 2, "seed": 2, "refine_fraction": 0.1},
        {"name": "bad", "epochs": 0},
    ]
    local = gp.sweep(cfgs, str(tmp_path / "local"), **SMALL)
    remote = gp.sweep(cfgs, str(tmp_path / "ray"), backend="ray", address=cluster, **SMALL)
    x = gp.generate_dataset(gp.Robot.preset("paper-arm"), 30, seed=7).x
    for a, b in zip(local, remote):
        assert a["name"] == b["name"] and a["status"] == b["status"]
        if a["status"] != "done":
            assert "epochs" in b["error"]
            continue
        assert b["rayon_threads"] == 1  # the task's CPU allotment (the local run uses every core)
        assert a["rayon_threads"] == gp.num_threads()
        for k in ("epochs", "val_error_mm", "raw_grmse_percent", "refined_grmse_percent", "coverage"):
            assert a[k] == b[k], k
        np.testing.assert_array_equal(_model_outputs(tmp_path / "local" / a["name"] / "model.safetensors", x),
                                      _model_outputs(tmp_path / "ray" / a["name"] / "model.safetensors", x))
    assert "| bad | invalid" in (tmp_path / "ray" / "summary.md").read_text()


def test_ray_tune_equals_local_tuner(cluster, tmp_path):
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 600, seed=0)
    base = gp.TrainConfig(mode="gan", val_samples=50)
    kw = dict(particles=3, iterations=2, epochs=2, seed=4)
    local = gp.tune(robot, data, base, **kw)
    remote = gp.tune(robot, data, base, backend="ray", address=cluster, storage_path=str(tmp_path),
                     name="t", resume=False, **kw)
    assert remote["failed"] == []
    assert remote["threads"] == [1]  # each trial trained on the 1 CPU Ray gave it
    assert remote["trials"] == local["trials"]  # same trials, same order, same errors
    assert remote["best"] == local["best"]
    np.testing.assert_array_equal(remote["history"], local["history"])
    assert len(remote["trials"]) == 3 * 3
    # Tune's own records are there: one directory per trial with its reported result.
    assert sum(1 for e in os.scandir(remote["path"]) if e.is_dir()) >= 9
    # Run again with resume: the finished experiment is restored, not recomputed.
    exp = tmp_path / "t"
    dirs = sorted(p.name for p in exp.iterdir() if p.is_dir())
    again = gp.tune(robot, data, base, backend="ray", address=cluster, storage_path=str(tmp_path), name="t", **kw)
    assert again["trials"] == local["trials"] and again["best"] == local["best"]
    assert sorted(p.name for p in exp.iterdir() if p.is_dir()) == dirs  # no trial ran again
    # Resuming with other arguments is refused, naming what differs.
    with pytest.raises(gp.ConfigError, match="epochs"):
        gp.tune(robot, data, base, backend="ray", address=cluster, storage_path=str(tmp_path), name="t",
                **{**kw, "epochs": 3})


def test_pso_search_drives_tune_for_any_objective(cluster, tmp_path):
    """The searcher on its own with a plain function trainable: equals the local swarm."""
    from ray import tune

    from ganpso_rs.ray_tune import PsoSearch

    ray.init(address=cluster, include_dashboard=False, log_to_driver=False)
    try:
        searcher = PsoSearch(([-3.0, -3.0], [3.0, 3.0]), _as_xy, metric="loss", mode="min",
                             particles=4, iterations=3, seed=11)
        tuner = tune.Tuner(_sphere_trainable,
                           tune_config=tune.TuneConfig(search_alg=searcher, num_samples=16),
                           run_config=tune.RunConfig(storage_path=str(tmp_path), name="s", verbose=0))
        grid = tuner.fit()
    finally:
        ray.shutdown()
    want = gp.pso_minimize("sphere", ([-3.0, -3.0], [3.0, 3.0]), particles=4, iterations=3, seed=11)
    got = min(r.metrics["loss"] for r in grid)
    assert got == want["cost"]
    assert len(grid) == 16


def _as_xy(p):
    return {"x": float(p[0]), "y": float(p[1])}


def _sphere_trainable(config):
    from ray import tune

    tune.report({"loss": config["x"] ** 2 + config["y"] ** 2})


def _trial_pids(name="_run_trial"):
    """PIDs of Ray workers currently executing the sweep's trial task (their title is ray::NAME)."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if cmd.startswith(f"ray::{name}"):
            pids.append(int(d))
    return pids


def _wait_until_no_trial_runs(name="_run_trial", timeout=60):
    deadline = time.time() + timeout
    while _trial_pids(name):
        assert time.time() < deadline, f"Ray workers still run {name} after {timeout} s"
        time.sleep(0.2)


def _kill_trial_after_first_checkpoint(ck):
    deadline = time.time() + 120
    while not ck.exists() and time.time() < deadline:
        time.sleep(0.05)
    assert ck.exists(), "training never wrote a checkpoint"
    pids = _trial_pids()
    assert pids, "no Ray worker running the trial"
    for p in pids:
        os.kill(p, signal.SIGKILL)


def test_worker_killed_without_retries_left_is_a_failed_row(cluster, tmp_path):
    out = tmp_path / "sw"
    result = {}
    th = threading.Thread(target=lambda: result.update(rows=gp.sweep(
        [{"name": "dies", "epochs": 400, "mode": "gan"}], str(out), backend="ray", address=cluster,
        max_retries=0, **SMALL)))
    th.start()
    _kill_trial_after_first_checkpoint(out / "dies" / "checkpoint.safetensors")
    th.join(timeout=120)
    row = result["rows"][0]
    assert row["status"] == "failed" and "Error" in row["error"]
    assert "| dies | failed" in (out / "summary.md").read_text()
    assert not (out / "dies" / "metrics.json").exists()


def test_killed_worker_is_retried_and_no_file_is_half_written(cluster, tmp_path):
    out = tmp_path / "sw"
    cfgs = [{"name": "long", "epochs": 400, "mode": "gan", "seed": 3}]
    ck = out / "long" / "checkpoint.safetensors"
    result = {}

    def run():
        result["rows"] = gp.sweep(cfgs, str(out), backend="ray", address=cluster, max_retries=3, **SMALL)

    th = threading.Thread(target=run)
    th.start()
    _kill_trial_after_first_checkpoint(ck)
    th.join(timeout=300)
    assert not th.is_alive()
    row = result["rows"][0]
    assert row["status"] == "done" and row["epochs"] == 400
    assert row["resumed_from_epoch"] > 0  # the retry picked up the checkpoint
    metrics = json.loads((out / "long" / "metrics.json").read_text())
    assert metrics["epochs"] == 400
    assert not [f for f in os.listdir(out / "long") if ".tmp" in f]
    # The resumed model equals one trained without interruption.
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 600, seed=0)
    full = gp.train(robot, data, gp.TrainConfig(epochs=400, mode="gan", seed=3), progress=False)
    x = data.x[:20]
    np.testing.assert_array_equal(gp.IkModel.load(out / "long" / "model.safetensors").predict(x, 2),
                                  full.predict(x, 2))


TUNE_DRIVER = """
import sys, ganpso_rs as gp
robot = gp.Robot.preset("paper-arm")
data = gp.generate_dataset(robot, 600, seed=0)
gp.tune(robot, data, gp.TrainConfig(mode="gan", val_samples=50), particles=2, iterations=4, epochs=300,
        seed=5, backend="ray", address=sys.argv[2], storage_path=sys.argv[1], name="t")
"""


def test_interrupted_tune_run_is_restored_and_gives_the_local_result(cluster, tmp_path):
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 600, seed=0)
    base = gp.TrainConfig(mode="gan", val_samples=50)
    kw = dict(particles=2, iterations=4, epochs=300, seed=5)
    drv = subprocess.Popen([sys.executable, "-c", TUNE_DRIVER, str(tmp_path), cluster],
                           env={**os.environ, **RAY_ENV}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    exp = tmp_path / "t"

    # Ctrl-C (SIGINT) a few seconds into the run (~25 s here): Tune stops gracefully and saves
    # its state.
    deadline = time.time() + 120
    while not (exp / "tuner.pkl").exists() and time.time() < deadline and drv.poll() is None:
        time.sleep(0.05)
    time.sleep(4.0)
    assert drv.poll() is None, "the tuning finished before it could be interrupted"
    drv.send_signal(signal.SIGINT)
    assert drv.wait(timeout=120) != 0  # the call says it did not finish
    first = [p for p in exp.iterdir() if p.is_dir()]
    assert len(first) < 10, f"not interrupted mid-run: {len(first)} trials"
    state = list(exp.glob("experiment_state*.json"))
    assert state, "Tune wrote no experiment state before the interruption"
    _wait_until_no_trial_runs("ImplicitFunc")
    restored = gp.tune(robot, data, base, backend="ray", address=cluster, storage_path=str(tmp_path),
                       name="t", **kw)
    local = gp.tune(robot, data, base, **kw)
    assert restored["trials"] == local["trials"] and restored["best"] == local["best"]
    assert len(restored["trials"]) == 2 * 5
    # Restored, not restarted: a second session's state, and each trial ran under one id only.
    assert len(list(exp.glob("experiment_state*.json"))) == 2
    assert len([p for p in exp.iterdir() if p.is_dir()]) == 10


DRIVER = """
import sys, ganpso_rs as gp
cfgs = [{"name": "first", "epochs": 2, "mode": "gan"}, {"name": "second", "epochs": 300, "mode": "gan"}]
gp.sweep(cfgs, sys.argv[1], backend="ray", address=sys.argv[2], cpus_per_trial=2,
         n_data=600, n_test=40, checkpoint_every=1)
"""


def test_interrupted_ray_sweep_does_not_redo_finished_trials(cluster, tmp_path):
    out = tmp_path / "sw"
    drv = subprocess.Popen([sys.executable, "-c", DRIVER, str(out), cluster], env={**os.environ, **RAY_ENV})
    # cpus_per_trial=2 on a 2-CPU cluster: one trial at a time. Kill the driver during the second.
    deadline = time.time() + 180
    first, second_ck = out / "first" / "metrics.json", out / "second" / "checkpoint.safetensors"
    while not (first.exists() and second_ck.exists()) and time.time() < deadline and drv.poll() is None:
        time.sleep(0.05)
    assert first.exists() and second_ck.exists(), "the sweep did not reach its second trial"
    drv.kill()
    drv.wait(timeout=60)
    assert not (out / "second" / "metrics.json").exists()
    mtime = first.stat().st_mtime_ns
    cfgs = [{"name": "first", "epochs": 2, "mode": "gan"}, {"name": "second", "epochs": 300, "mode": "gan"}]
    _wait_until_no_trial_runs()  # Ray kills the dead driver's tasks
    rows = gp.sweep(cfgs, str(out), backend="ray", address=cluster, cpus_per_trial=2, **SMALL)
    assert first.stat().st_mtime_ns == mtime  # not redone
    assert [r["status"] for r in rows] == ["done", "done"]
    assert rows[1]["epochs"] == 300 and rows[1]["resumed_from_epoch"] > 0


def test_unreachable_address_fails_fast(tmp_path):
    port = _free_port()
    t0 = time.perf_counter()
    with pytest.raises(gp.GanpsoError, match="cannot reach"):
        gp.sweep([{"epochs": 1}], str(tmp_path), backend="ray", address=f"127.0.0.1:{port}")
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 300, seed=0)
    with pytest.raises(gp.GanpsoError, match="cannot reach"):
        gp.tune(robot, data, backend="ray", address=f"127.0.0.1:{port}", storage_path=str(tmp_path))
    assert time.perf_counter() - t0 < 30


def test_tune_bad_input():
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 300, seed=0)
    with pytest.raises(gp.InvalidValueError, match="backend"):
        gp.tune(robot, data, backend="dask")
    with pytest.raises(gp.InvalidValueError, match="only to backend"):
        gp.tune(robot, data, address="127.0.0.1:1")
    with pytest.raises(gp.ConfigError, match="lr_min"):
        gp.tune(robot, data, backend="ray", lr_min=1.0, lr_max=0.1)


def test_default_address_starts_a_private_instance_despite_a_stale_cluster_file(tmp_path):
    """A cluster that died without `ray stop` leaves /tmp/ray/ray_current_cluster behind; the
    default address must not try (and hang on) it."""
    current = os.path.join(tempfile.gettempdir(), "ray", "ray_current_cluster")
    saved = open(current).read() if os.path.exists(current) else None
    os.makedirs(os.path.dirname(current), exist_ok=True)
    with open(current, "w") as f:
        f.write(f"127.0.0.1:{_free_port()}")
    try:
        t0 = time.perf_counter()
        rows = gp.sweep([{"name": "a", "epochs": 1, "mode": "gan"}], str(tmp_path), backend="ray", **SMALL)
        assert rows[0]["status"] == "done"
        assert time.perf_counter() - t0 < 120
    finally:
        if saved is None:
            if os.path.exists(current):
                os.remove(current)
        else:
            with open(current, "w") as f:
                f.write(saved)
