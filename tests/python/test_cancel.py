"""Issue 14 §4: Ctrl-C cancels long calls. Each case runs in a fresh interpreter that sends
itself SIGINT 0.3 s into a call sized to run ≥ 10 s (sizes measured on a 2-core machine:
each is at least 10x the work that took ~1 s there); the call must raise KeyboardInterrupt
well before that (3 s here is a correctness bound, not a speed benchmark — the latency
measured is printed), and the next long call must run normally (the flag was cleared)."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# A process started in the background by a non-interactive shell (`cmd &`, as under CI
# runners or nohup) inherits SIGINT ignored, and Python then leaves it ignored: the children
# would never see the Ctrl-C these tests send. Each child restores the default handler first.
RESTORE_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)"

SETUP = RESTORE_SIGINT + """
import os, signal, sys, threading, time, numpy as np, ganpso_rs as gp
r = gp.Robot.preset("paper-arm")
ds = gp.generate_dataset(r, 400, seed=0)
m = gp.train(r, ds, gp.TrainConfig(epochs=1, hidden=[16, 16], seed=0), progress=False)
"""

# After the interrupt: a long-path call (above the inline threshold) must work again.
AFTER = """
assert len(gp.generate_dataset(r, 5000, seed=3)) == 5000
print("CLEARED")
"""

CHILD = """
{setup}
{prepare}
timer = threading.Timer({delay}, os.kill, (os.getpid(), signal.SIGINT))
timer.daemon = True
timer.start()
t0 = time.perf_counter()
try:
    {call}
except KeyboardInterrupt:
    print(f"INTERRUPTED {{time.perf_counter() - t0:.3f}}", flush=True)
    {after}
    sys.exit(0)
print(f"FINISHED {{time.perf_counter() - t0:.3f}}")
sys.exit(3)
"""

# Waypoints alternating between two far-apart reachable points: every step needs a solve.
ZIGZAG = "np.tile([[0.1, 0.0, 0.06], [-0.1, 0.0, 0.06]], (20000, 1))"

CASES = {
    # 0.56 s for 200 000 panda samples
    "generate_dataset": ("", "gp.generate_dataset(gp.Robot.preset('panda'), 5_000_000, seed=1)"),
    # 1.9 s for 800 reachable targets with this weak generator (unreachable targets beyond
    # the reach bound are answered at once, so they cannot make a long call)
    "solve": ("", "m.solve(np.tile(ds.x, (20, 1)))"),
    # 47 s for 10 000 x 100 samples of a 3x512 generator
    "predict": (
        "big = gp.train(r, ds, gp.TrainConfig(epochs=1, hidden=[512] * 3, seed=0), progress=False)",
        "big.predict(np.tile([[0.05, 0.05, 0.05]], (4000, 1)), n_samples=100)",
    ),
    # 0.15 s per 100 iterations of 2 000 particles
    "pso_minimize_builtin": (
        "",
        "gp.pso_minimize('rastrigin', (np.full(30, -5.0), np.full(30, 5.0)), particles=2000,"
        " iterations=20000, patience=20000)",
    ),
    # 0.05 s per 100 iterations
    "pso_minimize_python": (
        "",
        "gp.pso_minimize(lambda x: (x ** 2).sum(1), (np.full(30, -5.0), np.full(30, 5.0)),"
        " particles=2000, iterations=100000, patience=100000)",
    ),
    # 7 s for 4 trials of 5 epochs
    "tune": (
        "d2 = gp.generate_dataset(r, 2000, seed=0)",
        "gp.tune(r, d2, particles=4, iterations=4, epochs=10)",
    ),
    # one epoch: 0.33 s per 4 000 samples, so Ctrl-C lands inside it
    "train_inside_an_epoch": (
        "big_ds = gp.generate_dataset(r, 200_000, seed=0)",
        "gp.train(r, big_ds, gp.TrainConfig(epochs=1, batch_size=64, seed=0), progress=False)",
    ),
    "trajectory": ("", f"m.trajectory({ZIGZAG})"),
    # 1.06 s for 300 targets
    "evaluate": ("", "gp.evaluate(m, n=5000)"),
}


def run_child(prepare, call, after=AFTER, timeout=120, delay=0.3):
    src = CHILD.format(
        delay=delay,
        setup=SETUP,
        prepare=prepare,
        call=call,
        after=textwrap.indent(textwrap.dedent(after), "    ").strip(),
    )
    return subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=timeout)


def elapsed_of(p):
    for line in p.stdout.splitlines():
        if line.startswith("INTERRUPTED"):
            return float(line.split()[1])
    raise AssertionError((p.returncode, p.stdout, p.stderr[-2000:]))


@pytest.mark.parametrize("name", list(CASES))
def test_ctrl_c_interrupts_long_call(name):
    prepare, call = CASES[name]
    p = run_child(prepare, call)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr[-2000:])
    elapsed = elapsed_of(p)
    print(f"{name}: KeyboardInterrupt {elapsed - 0.3:.3f} s after SIGINT")
    assert elapsed < 3.0, (name, elapsed)
    assert "CLEARED" in p.stdout, p.stdout


def test_ctrl_c_keeps_the_last_whole_epoch_in_the_checkpoint(tmp_path):
    # Ctrl-C right after epoch 2's report, so it lands inside epoch 3 (1.6 s per epoch):
    # the checkpoint holds exactly the two whole epochs, not a half-trained third.
    ck = tmp_path / "run.ckpt"
    prepare = (
        "big_ds = gp.generate_dataset(r, 20_000, seed=0)\n"
        "stop = lambda rep: os.kill(os.getpid(), signal.SIGINT) if rep['epoch'] == 2 else None"
    )
    call = (
        f"gp.train(r, big_ds, gp.TrainConfig(epochs=1000, batch_size=64, seed=0), progress=False,"
        f" callback=stop, checkpoint={str(ck)!r})"
    )
    after = f"""
    c = gp.IkModel.load({str(ck)!r})
    h = c.history["val_error"]
    assert len(h) == 2 and np.isfinite(h).all(), h
    print("EPOCHS", len(h))
    """
    p = run_child(prepare, call, after=after, delay=1000)
    assert p.returncode == 0, (p.returncode, p.stdout, p.stderr[-2000:])
    assert "EPOCHS 2" in p.stdout
    assert sorted(os.listdir(tmp_path)) == ["run.ckpt"]  # no temporary file left


def test_ctrl_c_in_the_console_script_exits_130_and_writes_nothing(tmp_path):
    out = tmp_path / "d.npz"
    src = (
        RESTORE_SIGINT + "; import sys; from ganpso_rs.cli import main; "
        f"sys.exit(main(['dataset', '--robot', 'panda', '--n', '5000000', '--out', {str(out)!r}]))"
    )
    proc = subprocess.Popen([sys.executable, "-c", src], stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)  # interpreter start + import, then into the generation
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    dt = time.perf_counter() - t0
    print(f"ganpso dataset: exit {proc.returncode} {dt:.3f} s after SIGINT")
    assert proc.returncode == 130, err
    assert dt < 3.0
    assert list(tmp_path.iterdir()) == []
