"""The ``ganpso`` command of the Python package (console script and ``python -m ganpso_rs``):
the same Rust command line as the standalone binary, plus the Python-implemented commands."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ganpso_rs as gp

ROOT = Path(__file__).resolve().parents[2]
COMMANDS = ["dataset", "train", "eval", "solve", "trajectory", "reproduce", "sweep", "tune", "robot"]
PYTHON_COMMANDS = ["demo", "panda", "pose-report", "reproduce", "sweep"]
SMALL = 'robot = "paper-arm"\n[dataset]\nn = 600\n[train]\nepochs = 2\nmode = "gan"\nval_samples = 50\n'


def console_script():
    exe = Path(sys.executable).parent / "ganpso"
    found = str(exe) if exe.exists() else shutil.which("ganpso")
    if found is None:
        pytest.skip("the ganpso console script is not installed (pip install . / maturin develop)")
    return [found]


def module():
    return [sys.executable, "-m", "ganpso_rs"]


def binary():
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    exe = target / "release" / "ganpso"
    if not exe.exists():
        pytest.skip("the standalone binary is not built (cargo build --release --features cli)")
    return [str(exe)]


def run(cmd, *args, **kw):
    return subprocess.run([*cmd, *map(str, args)], capture_output=True, text=True, timeout=600, **kw)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "cfg.toml").write_text(SMALL)
    out = run(module(), "--quiet", "--json", "train", "--config", d / "cfg.toml", "--out", d / "m.safetensors")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["epochs"] == 2
    return d / "m.safetensors"


@pytest.mark.parametrize("how", [console_script, module])
@pytest.mark.parametrize("args", [["--help"], ["-h"], ["help"], []])
def test_help_lists_every_command(how, args):
    out = run(how(), *args)
    assert out.returncode == (0 if args else 2), out.stderr  # no command at all: a usage error
    rust, _, python = out.stdout.partition("Implemented in Python")
    assert "Usage: ganpso" in rust
    for c in COMMANDS:
        assert f"  {c} " in rust, (c, out.stdout)
    # The section after the Rust help: every Python-implemented command with a description.
    lines = python.splitlines()[1:]
    assert [ln.split()[0] for ln in lines] == PYTHON_COMMANDS, python
    assert all(len(ln.split()) >= 4 for ln in lines), python


def test_binary_help_is_the_rust_help_alone():
    out = run(binary(), "--help")
    assert out.returncode == 0 and "Usage: ganpso" in out.stdout
    assert "Implemented in Python" not in out.stdout and "  pose-report " not in out.stdout


def test_eval_and_solve_json_equal_the_binary(model):
    args = ["--json", "eval", "--model", model, "--n", "60"]
    a, b = run(console_script(), *args), run(binary(), *args)
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    ja, jb = json.loads(a.stdout), json.loads(b.stdout)
    ja.pop("solve_seconds"), jb.pop("solve_seconds")  # wall time, the one field that differs
    assert ja == jb
    args = ["--json", "solve", "--model", model, "--x", "0.08,0.02,0.06", "--x", "1,0,0"]
    a, b = run(console_script(), *args), run(binary(), *args)
    assert a.returncode == 0 and a.stdout == b.stdout  # byte-identical


def test_trajectory_and_delegated_sweep(model, tmp_path):
    out = run(module(), "--json", "trajectory", "--model", model, "--from", "0.08,-0.03,0.08",
              "--to", "0.08,0.03,0.08", "--steps", "12")
    assert out.returncode == 0, out.stderr
    tr = json.loads(out.stdout)
    assert len(tr["q"]) == len(tr["qdot"]) == 12 and isinstance(tr["switches"], list)
    sweep_file = tmp_path / "sweep.toml"
    sweep_file.write_text(SMALL.replace("epochs = 2", "epochs = 1") + '[eval]\nn = 20\n'
                          '[[trial]]\nname = "a"\n[[trial]]\nname = "b"\nlr = 0.002\n')
    out = run(console_script(), "sweep", sweep_file, "--out", tmp_path / "sw", "--no-progress")
    assert out.returncode == 0, out.stderr
    rows = json.loads((tmp_path / "sw" / "summary.json").read_text())
    rows = rows["rows"] if isinstance(rows, dict) else rows
    assert [r["status"] for r in rows] == ["done", "done"]
    assert json.loads((tmp_path / "sw" / "b" / "trial.json").read_text())["n_data"] == 600
    assert "| a | done" in out.stdout


def test_reproduce_without_matplotlib_fails_before_training(tmp_path):
    # None in sys.modules makes "import matplotlib" fail as if it were not installed.
    code = ("import sys; sys.modules['matplotlib'] = None; from ganpso_rs.cli import main; "
            f"sys.exit(main(['reproduce', '--tiny', '--out', {str(tmp_path / 'r')!r}]))")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert "pip install 'ganpso_rs[plots]'" in out.stderr, out.stderr
    assert "schedule" not in out.stderr  # nothing was trained
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "r" / "results.json").exists()


def test_a_bad_config_key_is_named_with_its_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "paper-arm"\n[train]\nepoch = 3\n')
    out = run(console_script(), "train", "--config", bad, "--out", tmp_path / "m")
    assert out.returncode == 2
    assert "epoch" in out.stderr and "bad.toml" in out.stderr, out.stderr
    with pytest.raises(gp.ConfigError, match=r"epoch.*bad\.toml"):
        gp._core.load_run_config(str(bad))
    bad.write_text('[dataset]\nn = "many"\n')
    with pytest.raises(gp.ConfigError, match=r"\"dataset\.n\".*bad\.toml"):
        gp._core.load_run_config(str(bad))


def test_one_schema_one_checkpoint_rule(tmp_path, model):
    d = gp._core.run_config_defaults()
    assert (d["robot"], d["dataset"]["n"], d["eval"]["n"], d["eval"]["seed"]) == ("paper-arm", 7200, 1000, 999)
    assert gp._core.load_run_config(str(ROOT / "configs" / "quick.toml"))["train"]["epochs"] == 200
    import inspect

    sig = inspect.signature(gp.sweep).parameters
    assert sig["n_data"].default == 7200 and sig["test_seed"].default == 999
    # A second training to the same OUT without --resume is refused, naming the checkpoint.
    (tmp_path / "cfg.toml").write_text(SMALL)
    args = ["--quiet", "train", "--config", tmp_path / "cfg.toml", "--out", tmp_path / "m.safetensors"]
    assert run(module(), *args).returncode == 0
    again = run(module(), *args)
    assert again.returncode == 2 and "m.safetensors.ckpt" in again.stderr and "resume" in again.stderr
    assert run(module(), *args, "--resume", "--epochs", "3").returncode == 0
    assert len(gp.IkModel.load(str(tmp_path / "m.safetensors")).history["val_error"]) == 3


def test_demo_is_still_a_command():
    out = run(module(), "demo", "--n", "1000")
    assert out.returncode == 0 and "paper-arm" in out.stdout


def test_ctrl_c_saves_a_checkpoint_and_exits_130(tmp_path):
    import signal

    (tmp_path / "long.toml").write_text(SMALL.replace("epochs = 2", "epochs = 100000"))
    p = subprocess.Popen([*console_script(), "--quiet", "--json", "train", "--config", str(tmp_path / "long.toml"),
                          "--out", str(tmp_path / "m.safetensors"), "--checkpoint-every", "0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         # A child of a background job inherits SIGINT ignored, and Python then
                         # leaves it ignored (the run would go on to its 100 000 epochs): the
                         # child starts with the default action, so Python installs its handler.
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(4)  # the interpreter and a few epochs
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert json.loads(out)["interrupted"] is True
    assert (tmp_path / "m.safetensors.ckpt").exists() and not (tmp_path / "m.safetensors").exists()


def test_panda_demo_solves_poses_and_rejects_a_bad_count():
    out = run(module(), "panda", 12)
    assert out.returncode == 0, out.stderr
    table = dict(line.rsplit("  ", 1) for line in out.stdout.splitlines() if "  " in line)
    table = {k.strip(): v.strip() for k, v in table.items()}
    assert table["poses"] == "12"
    assert table["colliding among returned"] == "0"
    assert float(table["largest position error"].split()[0]) <= 1e-6
    for bad in (["zero"], ["0"], ["3", "4"]):
        out = run(module(), "panda", *bad)
        assert out.returncode == 2 and "expected one positive count" in out.stderr, (bad, out.stderr)
