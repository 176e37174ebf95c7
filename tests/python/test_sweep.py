import json
import os
import sys

import pytest

import ganpso_rs as gp

SMALL = dict(n_data=600, n_test=40, checkpoint_every=1)


def test_local_sweep_writes_results_skips_finished_and_reports_bad_configs(tmp_path):
    out = str(tmp_path / "sw")
    cfgs = [
        {"name": "gan", "epochs": 2, "mode": "gan"},
        {"name": "bad", "epochs": 0},
        {"name": "typo", "epoch": 3},
        gp.TrainConfig(epochs=1, mode="gan", seed=5),
    ]
    rows = gp.sweep(cfgs, out, **SMALL)
    by = {r["name"]: r for r in rows}
    assert by["gan"]["status"] == "done" and by["gan"]["epochs"] == 2
    assert by["bad"]["status"] == "invalid" and "epochs" in by["bad"]["error"]
    assert by["typo"]["status"] == "invalid" and "epoch" in by["typo"]["error"]
    assert by["trial003"]["status"] == "done"
    for n in ("gan", "trial003"):
        d = os.path.join(out, n)
        assert os.path.exists(os.path.join(d, "model.safetensors"))
        json.load(open(os.path.join(d, "metrics.json")))
        gp.IkModel.load(os.path.join(d, "model.safetensors"))
    assert "| gan | done |" in open(os.path.join(out, "summary.md")).read()
    assert not [f for f in os.listdir(out) if ".tmp" in f]
    # A re-run does not retrain: the metrics file is read back as it is.
    mtime = os.path.getmtime(os.path.join(out, "gan", "metrics.json"))
    again = gp.sweep(cfgs, out, **SMALL)
    assert os.path.getmtime(os.path.join(out, "gan", "metrics.json")) == mtime
    assert again[0] == rows[0]


def test_interrupted_trial_resumes_from_its_checkpoint(tmp_path):
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 600, seed=0)
    cfg = gp.TrainConfig(epochs=4, mode="gan")
    ck = tmp_path / "ck.safetensors"
    part = gp.train(robot, data, cfg, progress=False, checkpoint=ck, checkpoint_every=1,
                    callback=lambda r: r["epoch"] < 2)
    assert len(part.history["val_error"]) == 2 and ck.exists()
    with pytest.raises(gp.ModelFileError, match="resume"):  # resumed only when asked to
        gp.train(robot, data, cfg, progress=False, checkpoint=ck, checkpoint_every=1)
    resumed = gp.train(robot, data, cfg, progress=False, checkpoint=ck, checkpoint_every=1, resume=True)
    full = gp.train(robot, data, cfg, progress=False)
    x = data.x[:50]
    assert (resumed.predict(x, 2) == full.predict(x, 2)).all()
    assert len(resumed.history["val_error"]) == 4
    with pytest.raises(gp.ModelFileError, match="different"):
        gp.train(robot, data, cfg.replace(lr=0.01), progress=False, checkpoint=ck, resume=True)
    with pytest.raises(gp.ModelFileError, match="no checkpoint"):
        gp.train(robot, data, cfg, progress=False, checkpoint=tmp_path / "none.safetensors", resume=True)


def test_sweep_bad_input(tmp_path):
    with pytest.raises(gp.InvalidValueError, match="backend"):
        gp.sweep([{"epochs": 1}], str(tmp_path), backend="spark")
    with pytest.raises(gp.ConfigError, match="unique"):
        gp.sweep([{"name": "a"}, {"name": "a"}], str(tmp_path))


def test_ray_backend_without_ray_says_how_to_install(tmp_path, monkeypatch):
    # None in sys.modules makes "import ray" fail as if Ray were not installed.
    for m in ("ray", "ray.tune", "ray.tune.search"):
        monkeypatch.setitem(sys.modules, m, None)
    with pytest.raises(ImportError, match="pip install"):
        gp.sweep([{"epochs": 1}], str(tmp_path), backend="ray")
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 300, seed=0)
    with pytest.raises(ImportError, match=r"ganpso_rs\[ray\]"):
        gp.tune(robot, data, backend="ray")


def test_reproduce_experiments_run_as_a_sweep_with_their_own_dataset_sizes(tmp_path, capsys):
    from ganpso_rs import reproduce

    cfgs = reproduce.sweep_configs("tiny")
    assert len({c["name"] for c in cfgs}) == len(cfgs) == len(reproduce.schedule("tiny").runs)
    picked = [c for c in cfgs if c["name"] in ("gan_300", "gan_pso_100_600")]
    rows = gp.sweep(picked + [{"name": "empty", "n_data": 0}], str(tmp_path), n_test=30)
    by = {r["name"]: r for r in rows}
    assert by["gan_300"]["n_data"] == 300 and by["gan_pso_100_600"]["n_data"] == 600
    assert by["gan_pso_100_600"]["config"]["refine"]["pso"]["particles"] == 100
    assert by["empty"]["status"] == "invalid" and "n_data" in by["empty"]["error"]
    err = capsys.readouterr().err
    assert "3/3 empty: invalid" in err and "gan_300: done" in err


def test_a_failing_trial_is_reported_and_the_sweep_goes_on(tmp_path):
    out = tmp_path / "sw"
    # A checkpoint of another configuration under the trial's name: training refuses it.
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 600, seed=0)
    (out / "clash").mkdir(parents=True)
    gp.train(robot, data, gp.TrainConfig(epochs=2, mode="gan", lr=0.01), progress=False,
             checkpoint=out / "clash" / "checkpoint.safetensors", checkpoint_every=1,
             callback=lambda r: r["epoch"] < 1)
    rows = gp.sweep([{"name": "clash", "epochs": 2, "mode": "gan"}, {"name": "ok", "epochs": 1, "mode": "gan"}],
                    str(out), **SMALL)
    assert rows[0]["status"] == "failed" and "ModelFileError" in rows[0]["error"]
    assert rows[1]["status"] == "done"
    assert not (out / "clash" / "metrics.json").exists()  # not recorded as finished
    assert "| clash | failed: ModelFileError" in (out / "summary.md").read_text()


def test_a_directory_of_another_trial_is_reported_not_reused(tmp_path):
    out = str(tmp_path / "sw")
    first = gp.sweep([{"name": "a", "epochs": 1, "mode": "gan"}], out, **SMALL)
    assert first[0]["status"] == "done"
    # Same name, other config or other data: neither its result nor its checkpoint is reused.
    for changed, what in (({"name": "a", "epochs": 2, "mode": "gan"}, {}), ({"name": "a", "epochs": 1, "mode": "gan"},
                                                                             {"data_seed": 5})):
        row = gp.sweep([changed], out, **{**SMALL, **what})[0]
        assert row["status"] == "failed" and "holds a different trial" in row["error"]
    assert gp.sweep([{"name": "a", "epochs": 1, "mode": "gan"}], out, **SMALL)[0] == first[0]
    bad = gp.sweep([{"name": "b", "n_data": 3.7}], out, **SMALL)[0]
    assert bad["status"] == "invalid" and "n_data" in bad["error"]
