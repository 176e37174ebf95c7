"""Sweeps: many training configurations, each trial writing its model file and a metrics
JSON atomically under ``out_dir``. Re-running a sweep skips finished trials and resumes
unfinished ones from their checkpoint. ``backend="local"`` runs the trials one after the
other in this process (each training uses all cores through rayon); ``backend="ray"`` runs
them as Ray tasks (``pip install "ganpso_rs[ray]"``), one CPU each by default, with
``RAYON_NUM_THREADS`` set to the task's CPU allotment and Ray's task retries.

    >>> import ganpso_rs as gp, tempfile
    >>> out = tempfile.mkdtemp()
    >>> rows = gp.sweep([{"name": "a", "epochs": 2, "mode": "gan"}], out, n_data=600, n_test=50)
    >>> rows[0]["status"]
    'done'
"""

from __future__ import annotations

import json
import os
from typing import Any, Iterable, Optional, Union

from . import analysis
from ._core import run_config_defaults

#: The run-config schema's defaults (robot, dataset, eval), from the Rust core (one schema for
#: the CLI and the sweeps).
_RUN = run_config_defaults()

__all__ = ["sweep", "trial_name"]


def trial_name(cfg: dict[str, Any], index: int) -> str:
    """The trial's directory name: its "name" key, else ``trial{index:03d}``. A name that is
    not one directory name (empty, ".", "..", or containing "/", "\\" or NUL) is a
    ``ConfigError``; ``sweep`` reports it in that trial's row."""
    import ganpso_rs as gp

    name = str(cfg.get("name") or f"trial{index:03d}")
    if not name or any(c in name for c in "/\\\0") or name in (".", ".."):
        raise gp.ConfigError(f'config "name": bad trial name {name!r} (must be one directory name)')
    return name


def _read_json(path: str) -> Any:
    """The JSON in ``path``, or None when it is missing or not valid JSON (e.g. truncated by a
    crash of an older version: the trial is then treated as unfinished and re-run)."""
    try:
        with open(path) as f:
            return json.load(f)
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def _prepare_out_dir(out_dir: str) -> None:
    """Creates ``out_dir`` (and parents); a path that is a file or not writable is the
    package's ``GanpsoIOError`` naming it."""
    import tempfile

    import ganpso_rs as gp

    try:
        os.makedirs(out_dir, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out_dir, prefix=".write-test-")
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        raise gp.GanpsoIOError(f"out_dir {out_dir!r}: {e.strerror or e}") from e


def _remove_dead_temp_files(trial_dir: str) -> None:
    """Removes temporary files of writers that died (a worker killed mid-write; the targets are
    never half-written since writes are atomic): the Rust writers' ``.NAME.tmpPID`` whose
    process is gone, and Python's ``.tmp-*`` older than 10 minutes."""
    import re
    import time

    for f in os.listdir(trial_dir):
        path = os.path.join(trial_dir, f)
        m = re.fullmatch(r"\..+\.tmp(\d+)", f)
        try:
            if m:
                if _alive(int(m.group(1))):
                    continue  # someone is still writing it
                os.remove(path)
            elif f.startswith(".tmp-") and time.time() - os.path.getmtime(path) > 600:
                os.remove(path)
        except OSError:
            pass


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a killed, not yet reaped zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


#: Keys of a sweep config that are not TrainConfig fields.
_TRIAL_KEYS = ("name", "n_data")


def _run_trial(cfg: dict[str, Any], trial_dir: str, robot_name: str, n_data: int, data_seed: int,
               n_test: int, test_seed: int, checkpoint_every: int) -> dict[str, Any]:
    """Trains and evaluates one trial (runs in the worker). Returns its metrics dict."""
    import time

    import ganpso_rs as gp

    os.makedirs(trial_dir, exist_ok=True)
    metrics_path = os.path.join(trial_dir, "metrics.json")
    kw = {k: v for k, v in cfg.items() if k not in _TRIAL_KEYS}
    try:
        n_data = cfg.get("n_data", n_data)
        if not isinstance(n_data, int) or isinstance(n_data, bool) or n_data < 1:
            raise gp.ConfigError(f'"n_data": must be an integer >= 1, got {n_data!r}')
        tc = gp.TrainConfig(**kw)
    except (gp.GanpsoError, TypeError, ValueError) as e:  # reported per trial; the sweep goes on
        return {"status": "invalid", "error": f"{type(e).__name__}: {e}", "config": kw}
    # What this trial is; a directory holding another one (same name, other config or data) is
    # reported, never resumed from or overwritten.
    stamp = {"config": tc.to_dict(), "robot": robot_name, "n_data": n_data, "data_seed": data_seed,
             "n_test": n_test, "test_seed": test_seed}
    stamp_path = os.path.join(trial_dir, "trial.json")
    old = _read_json(stamp_path)
    if old is not None:
        diff = analysis.changed_keys(old, stamp)
        if diff:
            return {"status": "failed", "config": tc.to_dict(),
                    "error": f"{trial_dir} holds a different trial ({', '.join(diff)} differ): "
                             "use another name or remove that directory"}
    done = _read_json(metrics_path)
    if isinstance(done, dict):
        return done
    analysis.write_json(stamp_path, stamp)
    robot = gp.Robot.preset(robot_name)
    data = gp.generate_dataset(robot, n_data, seed=data_seed)
    test = gp.generate_dataset(robot, n_test, seed=test_seed)
    _remove_dead_temp_files(trial_dir)
    ck = os.path.join(trial_dir, "checkpoint.safetensors")
    resumed_from = 0
    if os.path.exists(ck):  # an earlier attempt died mid-training: resume from it
        try:
            resumed_from = len(gp.IkModel.load(ck).history["val_error"])
        except gp.GanpsoError:
            resumed_from = 0  # train() reports an unusable checkpoint itself
    t0 = time.perf_counter()
    try:
        model = gp.train(robot, data, tc, progress=False, checkpoint=ck, checkpoint_every=checkpoint_every,
                         resume=os.path.exists(ck))
        wall = time.perf_counter() - t0
        model.save(os.path.join(trial_dir, "model.safetensors"))
        ev = gp.evaluate(model, x=test.x, n_solutions=8, seed=0)
    except gp.GanpsoError as e:
        # E.g. a checkpoint left by a different config under the same name. Reported in this
        # trial's row; nothing is recorded as finished, so a later run tries it again.
        return {"status": "failed", "error": f"{type(e).__name__}: {e}", "config": tc.to_dict()}
    res = {
        "status": "done",
        "config": tc.to_dict(),
        "n_data": n_data,
        "epochs": len(model.history["val_error"]),
        "train_time_s": float(model.history["time"][-1]),
        "wall_s": wall,
        "val_error_mm": float(model.history["val_error"][-1] * 1e3),
        "raw_grmse_percent": ev["raw"]["grmse_percent"],
        "refined_grmse_percent": ev["refined"]["grmse_percent"],
        "coverage": ev["refined"]["coverage"],
        "unflagged_collisions": ev["unflagged_collisions"],
        "rayon_threads": gp.num_threads(),
        "resumed_from_epoch": resumed_from,
    }
    analysis.write_json(metrics_path, res)
    return res


def sweep(configs: Iterable[Union[dict[str, Any], Any]], out_dir: str, backend: str = "local",
          robot: str = _RUN["robot"], n_data: int = _RUN["dataset"]["n"],
          data_seed: int = _RUN["dataset"]["seed"], n_test: int = _RUN["eval"]["n"],
          test_seed: int = _RUN["eval"]["seed"], checkpoint_every: int = 50, address: Optional[str] = None,
          cpus_per_trial: int = 1, max_retries: int = 3, progress: bool = True) -> list[dict[str, Any]]:
    """Runs every configuration (dicts of TrainConfig keywords, optionally with a "name" and an
    "n_data" overriding the sweep's, or TrainConfig objects) and returns one row per trial (also written to
    ``out_dir/summary.json`` and ``summary.md``). Finished trials are skipped on a re-run;
    unfinished ones resume from ``checkpoint.safetensors`` in their directory. With
    ``progress``, one line per finished trial goes to stderr."""
    import ganpso_rs as gp

    cfgs, bad = [], {}
    for i, c in enumerate(configs):
        d = c.to_dict() if hasattr(c, "to_dict") else dict(c)
        try:
            cfgs.append((trial_name(d, i), d))
        except gp.ConfigError as e:  # reported in its row; the other trials run
            cfgs.append((str(d.get("name")), d))
            bad[len(cfgs) - 1] = {"status": "invalid", "error": f"ConfigError: {e}", "config": d}
    names = [n for n, _ in cfgs]
    if len(set(names)) != len(names):
        raise gp.ConfigError(f'config "name": trial names must be unique, got {names}')
    if backend not in ("local", "ray"):
        raise gp.InvalidValueError(f'backend: unknown backend {backend!r}; valid: "local", "ray"')
    _prepare_out_dir(out_dir)
    args = dict(robot_name=robot, n_data=n_data, data_seed=data_seed, n_test=n_test,
                test_seed=test_seed, checkpoint_every=checkpoint_every)
    report = _Progress(len(cfgs)) if progress else (lambda name, res: None)
    if backend == "local":
        results = []
        for i, (n, c) in enumerate(cfgs):
            results.append(bad[i] if i in bad else _run_trial(c, os.path.join(out_dir, n), **args))
            report(n, results[-1])
    else:
        ray = require_ray()
        started = _connect(ray, address)
        try:
            task = ray.remote(num_cpus=cpus_per_trial, max_retries=max_retries,
                              runtime_env={"env_vars": {"RAYON_NUM_THREADS": str(cpus_per_trial)}})(_run_trial)
            good = [(i, n, c) for i, (n, c) in enumerate(cfgs) if i not in bad]
            refs = [task.remote(c, os.path.abspath(os.path.join(out_dir, n)), **args) for _, n, c in good]
            names = {r: n for r, (_, n, _) in zip(refs, good)}
            out: dict[Any, dict[str, Any]] = {}
            pending = list(refs)
            try:
                while pending:  # report trials as they finish, in any order
                    done, pending = ray.wait(pending, num_returns=1)
                    try:
                        out[done[0]] = ray.get(done[0])
                    except ray.exceptions.RayError as e:  # retries used up, OOM, lost node...
                        out[done[0]] = {"status": "failed", "error": f"{type(e).__name__}: {e}"[:2000]}
                    report(names[done[0]], out[done[0]])
            except KeyboardInterrupt:
                for r in pending:
                    ray.cancel(r, force=True)
                raise
            by_index = {i: out[r] for r, (i, _, _) in zip(refs, good)}
            results = [bad[i] if i in bad else by_index[i] for i in range(len(cfgs))]
        finally:
            if started:
                ray.shutdown()
    rows = [{"name": n, **r} for (n, _), r in zip(cfgs, results)]
    analysis.write_json(os.path.join(out_dir, "summary.json"), rows)
    analysis.write_text(os.path.join(out_dir, "summary.md"), summary_table(rows))
    return rows


def require_ray(tune: bool = False):
    """The ``ray`` module (with Ray Tune importable if ``tune``), or an ImportError saying what
    to install."""
    try:
        import ray

        if tune:
            import ray.tune  # noqa: F401
            import ray.tune.search  # noqa: F401
    except ImportError as e:
        what = "Ray with Tune" if tune else "Ray"
        raise ImportError(f'backend="ray" needs {what}: pip install "ganpso_rs[ray]" (or pip install "ray[tune]")') from e
    return ray


class _Progress:
    """One stderr line per finished trial: count, name, status, error and time."""

    def __init__(self, total: int):
        import time

        self.total, self.done, self.t0, self.time = total, 0, time.perf_counter(), time

    def __call__(self, name: str, res: dict[str, Any]) -> None:
        import sys

        self.done += 1
        what = res.get("status")
        if what == "done":
            what += f", val {res['val_error_mm']:.2f} mm, {res['epochs']} epochs in {res['train_time_s']:.1f} s"
        else:
            what += f": {res.get('error', '')}"
        el = self.time.perf_counter() - self.t0
        print(f"[sweep {el:7.1f} s] {self.done}/{self.total} {name}: {what}", file=sys.stderr, flush=True)


def _connect(ray, address: Optional[str]) -> bool:
    """Connects to (or starts) Ray unless already connected; True if this call started it.
    A host:port that does not answer fails fast with GanpsoError instead of Ray's long retries."""
    import ganpso_rs as gp

    if ray.is_initialized():
        return False
    if address and address not in ("auto", "local") and not address.startswith("ray://"):
        _check_reachable(gp, address)
    try:
        # None → a private instance ("local"), never Ray's guess of a cluster started earlier on
        # this machine (a stale /tmp/ray/ray_current_cluster would hang the call); "auto" opts in.
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False)
    except Exception as e:  # ConnectionError and friends
        raise gp.GanpsoError(f"cannot reach the Ray cluster at {address!r}: {e}") from e
    return True


def _check_reachable(gp, address: str, timeout: float = 2.0) -> None:
    """Fails fast (instead of Ray's long retry loop) when host:port does not answer."""
    import socket

    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as e:
        raise gp.GanpsoError(f"cannot reach the Ray cluster at {address!r}: {e}") from e


def summary_table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of a sweep's rows."""
    head = "| trial | status | epochs | train s | val mm | raw GRMSE % | refined GRMSE % | coverage |\n|---|---|---|---|---|---|---|---|\n"
    body = []
    for r in rows:
        if r.get("status") != "done":
            body.append(f"| {r['name']} | {r.get('status')}: {r.get('error', '')} | | | | | | |")
            continue
        cov = r.get("coverage")
        body.append(
            f"| {r['name']} | done | {r['epochs']} | {r['train_time_s']:.1f} | {r['val_error_mm']:.2f} | "
            f"{r['raw_grmse_percent']:.3f} | {r['refined_grmse_percent']:.2e} | {'' if cov is None else f'{cov:.3f}'} |"
        )
    return head + "\n".join(body) + "\n"


def tune(robot, dataset, config=None, particles: int = 8, iterations: int = 4, epochs: int = 20,
         lr_min: float = 1e-4, lr_max: float = 1e-2, width_min: int = 16, width_max: int = 256,
         seed: int = 0, backend: str = "local", **ray_options) -> dict[str, Any]:
    """The paper's Algorithm 2: tunes the learning rate and hidden width of ``config`` by a
    swarm whose particles are short trainings. Returns a dict: best {lr, width, val_error (m)},
    trials (in evaluation order), history (best per iteration).

    ``backend="local"`` trains the particles of an iteration in parallel on this machine
    (rayon, GIL released). ``backend="ray"`` runs each training as a Ray Tune trial with the
    project's swarm as the Tune searcher (:mod:`ganpso_rs.ray_tune`); same seed → same result.
    ``ray_options`` (Ray only): address, cpus_per_trial, storage_path, name, max_failures, resume.
    """
    import ganpso_rs as gp

    common = dict(particles=particles, iterations=iterations, epochs=epochs, lr_min=lr_min, lr_max=lr_max,
                  width_min=width_min, width_max=width_max, seed=seed)
    if backend == "local":
        if ray_options:
            raise gp.InvalidValueError(f"tune: options {sorted(ray_options)} apply only to backend=\"ray\"")
        return gp._core.tune(robot, dataset, config, **common)
    if backend == "ray":
        from .ray_tune import tune_on_ray

        return tune_on_ray(robot, dataset, config, **common, **ray_options)
    raise gp.InvalidValueError(f'backend: unknown backend {backend!r}; valid: "local", "ray"')


def main(argv: Optional[list[str]] = None) -> int:
    """``ganpso sweep CONFIGS.json|toml --out DIR [--backend local|ray]``: a JSON list of
    sweep configs, or a TOML run config (robot, [dataset], [eval], a base [train]) with
    ``[[trial]]`` tables. Prints the summary table; exit status 1 if a trial did not finish."""
    import argparse

    p = argparse.ArgumentParser(prog="ganpso sweep", description=main.__doc__)
    p.add_argument("configs", help="a .json list of configs or a .toml run config with [[trial]] tables")
    p.add_argument("--out", required=True, help="output directory (shared by all hosts on Ray)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray address (backend ray)")
    p.add_argument("--cpus-per-trial", type=int, default=1)
    p.add_argument("--checkpoint-every", type=int, default=50)
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    kw: dict[str, Any] = {}
    if a.configs.endswith(".toml"):
        from ._core import load_sweep_file

        f = load_sweep_file(a.configs)
        run, configs = f["run"], f["trials"]
        kw = dict(robot=run["robot"], n_data=run["dataset"]["n"], data_seed=run["dataset"]["seed"],
                  n_test=run["eval"]["n"], test_seed=run["eval"]["seed"])
    else:
        with open(a.configs) as fh:
            configs = json.load(fh)
        if not isinstance(configs, list):
            raise SystemExit(f"error: {a.configs}: expected a JSON list of config objects")
    rows = sweep(configs, a.out, backend=a.backend, address=a.address, cpus_per_trial=a.cpus_per_trial,
                 checkpoint_every=a.checkpoint_every, progress=not a.no_progress, **kw)
    print(summary_table(rows))
    return 0 if all(r.get("status") == "done" for r in rows) else 1
