"""The paper's Algorithm 2 on Ray Tune: the project's particle swarm as a Tune searcher.

Each particle of each swarm iteration becomes one Tune trial (a short training); the
validation error it reports is the particle's fitness. When every trial of an iteration has
reported, the swarm moves (the Rust :class:`ganpso_rs.Swarm`, ask/tell) and the next
iteration's trials are suggested. Tune does the scheduling over the cluster, the retries of
failed trials, the logging and the resumption of an interrupted run; the searcher's whole
state (the swarm included) is saved with the experiment.

Because the swarm only moves once a whole iteration is scored, and trial i's training
depends only on its parameters, the result equals :func:`ganpso_rs.tune` (the local,
rayon-parallel tuner) for the same seed — whatever order the trials finish in.

Needs ``pip install "ganpso_rs[ray]"`` (Ray with Tune)::

    import ganpso_rs as gp
    robot = gp.Robot.preset("paper-arm")
    data = gp.generate_dataset(robot, 1200, seed=0)
    res = gp.tune(robot, data, gp.TrainConfig(mode="gan"), particles=4, iterations=2,
                  epochs=5, backend="ray", storage_path="/tmp/ray-results")
    res["best"]          # {"lr": ..., "width": ..., "val_error": ...}, as backend="local"
"""

from __future__ import annotations

import math
import os
import pickle
from typing import Callable, Optional

import numpy as np

from . import _core

__all__ = ["PsoSearch", "tune_on_ray", "assigned_cpus"]


def _import_ray():
    from .sweep import require_ray

    ray = require_ray(tune=True)
    return ray, ray.tune, ray.tune.search.Searcher


def assigned_cpus(default: int = 1) -> int:
    """CPUs Ray assigned to the current task or trial (``default`` outside Ray)."""
    try:
        import ray

        if ray.is_initialized():
            cpu = ray.get_runtime_context().get_assigned_resources().get("CPU")
            if cpu:
                return max(1, int(math.floor(cpu)))
    except Exception:  # not inside a Ray worker
        pass
    return default


class _PsoSearchImpl:
    """Mixin holding the searcher logic; combined with Tune's ``Searcher`` at first use so that
    importing this module does not import Ray."""

    def __init__(self, bounds, decode: Callable[[np.ndarray], dict], *, metric: Optional[str] = None,
                 mode: Optional[str] = None, config: Optional[_core.PsoConfig] = None,
                 swarm_index: int = 0, **pso_kwargs):
        super().__init__(metric=metric, mode=mode)
        self._swarm = _core.Swarm(bounds, config, swarm_index=swarm_index, **pso_kwargs)
        self._decode = decode
        self._batch: Optional[np.ndarray] = None  # positions of the iteration being run
        self._costs: list[Optional[float]] = []
        self._next = 0  # next particle of the batch to hand out
        self._live: dict[str, tuple[int, int]] = {}  # trial id -> (iteration, particle)

    # -- Tune's interface -------------------------------------------------------------------
    def set_search_properties(self, metric, mode, config, **spec):
        for name, given in (("metric", metric), ("mode", mode)):
            mine = getattr(self, f"_{name}")
            if given and mine and given != mine:
                raise ValueError(f"PsoSearch: {name} {mine!r} given to the searcher but {given!r} to Tune")
        self._metric = self._metric or metric
        self._mode = self._mode or mode
        return True

    def suggest(self, trial_id: str):
        if not self._metric:
            raise ValueError("PsoSearch needs a metric (to the searcher or to tune.TuneConfig)")
        if self._swarm.finished:
            return self.FINISHED
        if self._batch is None:
            self._batch = self._swarm.ask()
            self._costs = [None] * self._swarm.particles
            self._next = 0
        if self._next >= len(self._costs):
            return None  # the rest of this iteration is still running
        i = self._next
        it = self._swarm.iteration
        cfg = dict(self._decode(self._batch[i]))  # before recording: a raising decode hands out nothing
        cfg.update({"pso_iteration": it, "pso_particle": i})
        self._next += 1
        self._live[trial_id] = (it, i)
        return cfg

    def on_trial_complete(self, trial_id: str, result: Optional[dict] = None, error: bool = False):
        where = self._live.pop(trial_id, None)
        if where is None or self._batch is None or where[0] != self._swarm.iteration:
            return
        i = where[1]
        cost = math.inf
        if not error and result and self._metric in result:
            v = float(result[self._metric])
            cost = -v if self._mode == "max" else v
        if not math.isfinite(cost):
            cost = math.inf
        self._costs[i] = cost
        if all(c is not None for c in self._costs):
            self._swarm.tell(np.array(self._costs, dtype=float))
            self._batch = None

    # -- Results ----------------------------------------------------------------------------
    def result(self) -> Optional[dict]:
        """The swarm's best so far (as ``pso_minimize``'s dict), None before the first iteration.
        Its "cost" is what the swarm minimised: the metric, negated for ``mode="max"``."""
        return self._swarm.result()

    @property
    def swarm(self) -> _core.Swarm:
        return self._swarm

    # -- Saving: Tune calls these with the experiment's checkpoints --------------------------
    def get_state(self) -> dict:
        return {"swarm": self._swarm.to_json(), "batch": self._batch, "costs": self._costs,
                "next": self._next, "live": self._live, "metric": self._metric, "mode": self._mode}

    def set_state(self, state: dict) -> None:
        self._swarm = _core.Swarm.from_json(state["swarm"])
        self._batch, self._costs, self._next = state["batch"], state["costs"], state["next"]
        self._live = state["live"]
        self._metric, self._mode = state["metric"], state["mode"]

    def save(self, checkpoint_path: str) -> None:
        from .analysis import write_bytes

        write_bytes(checkpoint_path, pickle.dumps({"state": self.get_state(), "decode": self._decode}))

    def restore(self, checkpoint_path: str) -> None:
        with open(checkpoint_path, "rb") as f:
            saved = pickle.load(f)
        self._decode = saved["decode"]
        self.set_state(saved["state"])


_CLASS = None


def _search_class():
    global _CLASS
    if _CLASS is None:
        _CLASS = type("PsoSearch", (_PsoSearchImpl, _import_ray()[2]), {"__module__": __name__})
    return _CLASS


def PsoSearch(bounds, decode: Callable[[np.ndarray], dict], *, metric: Optional[str] = None,
              mode: Optional[str] = None, config: Optional[_core.PsoConfig] = None,
              swarm_index: int = 0, **pso_kwargs):
    """A Ray Tune searcher driven by the project's particle swarm.

    ``bounds``: the box, (lower, upper) or (d, 2). ``decode(position) -> dict``: a particle's
    position as the trial's config (must be picklable; a module-level function). ``config`` /
    keyword arguments: the swarm (:class:`ganpso_rs.PsoConfig` fields: particles, iterations,
    inertia, c_p, c_g, ..., seed). Trials that fail or do not report ``metric`` count as +inf.
    Every trial config also carries ``pso_iteration`` and ``pso_particle``. Use it with
    ``num_samples`` ≥ particles × (iterations + 1); it signals FINISHED when the swarm is done.
    The swarm moves only when every trial of an iteration has completed, so restore an
    interrupted experiment with its unfinished trials (Tune's default ``resume_unfinished``),
    and without re-running errored ones (``resume_errored=False``: they already counted as +inf).
    """
    return _search_class()(bounds, decode, metric=metric, mode=mode, config=config,
                           swarm_index=swarm_index, **pso_kwargs)


class _TunerDecode:
    """Position (log10 lr, log2 width) → {"lr", "width"}, exactly as ``ganpso_rs.tune`` reads it."""

    def __init__(self, lr_min: float, lr_max: float, width_min: int, width_max: int):
        self.space = (lr_min, lr_max, width_min, width_max)

    def __call__(self, position) -> dict:
        lr, width = _core.tune_decode(np.asarray(position, dtype=float), *self.space)
        return {"lr": lr, "width": width}


def _trainable(config: dict, robot=None, dataset=None, base=None, epochs: int = 20) -> None:
    """One tuner trial inside a Ray worker: trains with the CPUs Ray gave it (GIL released)."""
    from ray import tune

    threads = assigned_cpus()
    err = _core.tune_trial(robot, dataset, base, config["lr"], config["width"], epochs, threads=threads)
    tune.report({"val_error": err, "lr": config["lr"], "width": config["width"], "threads": threads})


def tune_on_ray(robot: _core.Robot, dataset: _core.Dataset, config: Optional[_core.TrainConfig] = None,
                particles: int = 8, iterations: int = 4, epochs: int = 20, lr_min: float = 1e-4,
                lr_max: float = 1e-2, width_min: int = 16, width_max: int = 256, seed: int = 0,
                address: Optional[str] = None, cpus_per_trial: int = 1, storage_path: Optional[str] = None,
                name: str = "ganpso-tune", max_failures: int = 2, resume: bool = True) -> dict:
    """Algorithm 2 with each training a Ray Tune trial; returns ``ganpso_rs.tune``'s dict (best,
    trials, history) plus ``path`` (the Tune experiment directory), ``failed`` (trials that
    errored after their retries; they count as +inf) and ``threads`` (the rayon pool sizes the
    trials trained with: the CPUs Ray gave them). With ``resume`` (default), an
    interrupted experiment of the same ``name`` under ``storage_path`` is restored and
    finished instead of started again."""
    from . import errors
    from .sweep import _connect

    ray, tune, _ = _import_ray()
    space = _TunerDecode(lr_min, lr_max, width_min, width_max)
    bounds = _core.tune_bounds(lr_min, lr_max, width_min, width_max)  # typed errors for bad ranges
    pso = _core.PsoConfig(particles=particles, iterations=iterations, seed=seed)
    if epochs < 1:
        raise errors.ConfigError(f"epochs: must be >= 1, got {epochs}")
    base = config if config is not None else _core.TrainConfig()
    started = _connect(ray, address)
    try:
        storage = os.path.abspath(storage_path or os.path.join(os.path.expanduser("~"), "ray_results"))
        path = os.path.join(storage, name)
        trainable = tune.with_resources(
            tune.with_parameters(_trainable, robot=robot, dataset=dataset, base=base, epochs=epochs),
            {"cpu": cpus_per_trial},
        )
        stamp = _fingerprint(robot, dataset, base, pso, epochs, space.space)
        if resume and tune.Tuner.can_restore(path):
            _check_fingerprint(path, stamp)
            # Errored trials already counted as +inf in the swarm: re-running them would change
            # a fitness the swarm has moved on.
            tuner = tune.Tuner.restore(path, trainable, resume_errored=False)
        else:
            searcher = PsoSearch(bounds, space, metric="val_error", mode="min", config=pso)
            tuner = tune.Tuner(
                trainable,
                tune_config=tune.TuneConfig(search_alg=searcher, num_samples=particles * (iterations + 1),
                                            metric="val_error", mode="min", reuse_actors=True),
                run_config=tune.RunConfig(name=name, storage_path=storage, verbose=0,
                                          failure_config=tune.FailureConfig(max_failures=max_failures)),
            )
        os.makedirs(path, exist_ok=True)
        from .analysis import write_json

        write_json(os.path.join(path, "ganpso_tune.json"), stamp)
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    return _replay(grid, bounds, pso, space, path)


def _fingerprint(robot, dataset, base, pso, epochs, space) -> dict:
    """What a tuning depends on, to refuse resuming an experiment started with other arguments."""
    import hashlib

    h = hashlib.sha256()
    for a in (dataset.q, dataset.x):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return {"robot": robot.name, "dataset_sha256": h.hexdigest(), "n": len(dataset), "epochs": epochs,
            "config": base.to_dict(), "pso": pso.to_dict(), "space": list(space)}


def _check_fingerprint(path: str, stamp: dict) -> None:
    import json

    from . import errors
    from .analysis import changed_keys

    try:
        with open(os.path.join(path, "ganpso_tune.json")) as fh:
            old = json.load(fh)
    except (OSError, ValueError):
        old = None
    diff = changed_keys(old, stamp)
    if diff:
        raise errors.ConfigError(
            f"the Tune experiment {path} was started with other arguments ({', '.join(diff)} differ"
            f"{'' if old is not None else '; or it is not a ganpso_rs tuning'}): use another name, or resume=False")


def _replay(grid, bounds, pso: _core.PsoConfig, space: _TunerDecode, path: str) -> dict:
    """The tuning result from Tune's trial results alone: the swarm is replayed with the
    reported costs (each iteration's positions are checked against the trials' configs)."""
    from . import errors

    by = {}
    failed = []
    threads = set()
    for r in grid:
        c = r.config or {}
        if "pso_iteration" not in c:
            continue
        cost = math.inf
        if r.error is None and r.metrics and "val_error" in r.metrics:
            cost = float(r.metrics["val_error"])
            threads.add(r.metrics.get("threads"))
        else:
            failed.append({"iteration": c["pso_iteration"], "particle": c["pso_particle"], "error": str(r.error)})
        by[(c["pso_iteration"], c["pso_particle"])] = (c, cost)
    swarm = _core.Swarm(bounds, pso)
    trials = []
    while (x := swarm.ask()) is not None:
        it = swarm.iteration
        costs = []
        for i, pos in enumerate(x):
            if (it, i) not in by:
                raise errors.GanpsoError(
                    f"tuning on Ray stopped before iteration {it}, particle {i} ran ({len(by)} trials "
                    f"in {path}; interrupted?): make the same call again to resume it")
            c, cost = by[(it, i)]
            want = space(pos)
            if (c["lr"], c["width"]) != (want["lr"], want["width"]):
                raise errors.GanpsoError(f"tuning on Ray: trial config {c} does not match the swarm's {want}")
            costs.append(cost if math.isfinite(cost) else math.inf)
            trials.append({"lr": want["lr"], "width": want["width"], "val_error": cost})
        swarm.tell(np.array(costs))
    res = swarm.result()
    best = space(res["x"])
    return {"best": {**best, "val_error": res["cost"]}, "trials": trials, "history": res["history"],
            "path": path, "failed": failed, "threads": sorted(t for t in threads if t is not None)}
