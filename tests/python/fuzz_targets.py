"""Fuzz targets of the Python boundary (issue 14 §7), shared by tests/python/test_fuzz.py
(fixed seed, small budget, CI) and scripts/fuzz.sh (long campaign).

Each target is a hypothesis strategy of cases plus a runner. A worker process
(`python fuzz_targets.py worker TARGET ...`) runs one target's cases and prints one line per
case to stdout: `S <description>` before the call, `O <outcome> [detail]` after it. The driver
(`run_target`) starts the worker, reads those lines, and classifies:

- ok       the call succeeded and its output passed the oracle (finite, right shape, equal to
           a cheap reference where there is one);
- typed    the call raised a subclass of gp.GanpsoError (or a documented TypeError);
- known    an untyped error or unchecked result of a class issue 14 assigns elsewhere (negative
           counts -> OverflowError, metric helpers, diverged training); listed, not failed;
- untyped  any other exception;
- panic    a Rust panic surfaced as pyo3's PanicException;
- wrong    the call succeeded but its output failed the oracle (silently wrong);
- abort    the worker died (signal or non-zero exit) during the case in its last `S` line;
- hang     the worker printed nothing for `hang_s` seconds (the case in its last `S` line);
- harness  the fuzz code itself failed building a case (a bug here, also a failure).

After an abort or a hang the driver restarts the worker with the next seed (campaign mode)
or stops (CI mode, where any of the last five is a failure).
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import zipfile

import numpy as np

OUTCOMES = ("ok", "typed", "known", "untyped", "panic", "wrong", "abort", "hang", "harness")
BAD = ("untyped", "panic", "wrong", "abort", "hang", "harness")

# ---------------------------------------------------------------------------------------------
# worker side
# ---------------------------------------------------------------------------------------------


def _emit(tag, text):
    sys.stdout.write(f"{tag} {text}\n".replace("\r", " "))
    sys.stdout.flush()


class Wrong(AssertionError):
    """The oracle rejected a successful call's output."""


def check(cond, msg):
    if not cond:
        raise Wrong(msg)


def short(v, n=160):
    """A compact description of a case value (arrays by dtype, shape, layout and a few values)."""
    if isinstance(v, np.ndarray):
        flags = "C" if v.flags.c_contiguous else ("F" if v.flags.f_contiguous else "strided")
        try:  # small arrays in full (exact reproducers), large ones by their first values
            vals = repr(v.tolist()) if v.size <= 24 else np.array2string(v.ravel()[:6], precision=3, threshold=6)
        except Exception:
            vals = "?"
        return f"ndarray({v.dtype}, {v.shape}, {flags}, strides={v.strides}, {vals})"
    if isinstance(v, (bytes, bytearray)):
        return f"<{len(v)} bytes>"
    s = repr(v)
    return s if len(s) <= n else s[:n] + "..."


def describe(name, **kw):
    return name + "(" + ", ".join(f"{k}={short(v)}" for k, v in kw.items()) + ")"


def is_known(e):
    """Untyped errors that issue 14 assigns to the hardening branch (not this suite's to fix)."""
    # Negative counts/seeds into a Rust usize/u64: OverflowError until typed (issue 14 §5).
    if isinstance(e, OverflowError):
        return True
    return False


def run_case(desc, call, oracle=None, type_error_ok=True, known_if=None):
    """Runs one case: `call()` then `oracle(out)`; prints the outcome line."""
    import ganpso_rs as gp

    _emit("S", desc)
    try:
        out = call()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as e:  # noqa: BLE001 - classifying is the point
        name = type(e).__name__
        if name == "PanicException":
            _emit("O", f"panic {name}: {short(str(e), 300)}")
        elif isinstance(e, gp.GanpsoError):
            _emit("O", "typed")
        elif type_error_ok and isinstance(e, TypeError):
            _emit("O", "typed")
        elif is_known(e) or (known_if is not None and known_if(e)):
            _emit("O", f"known {name}: {short(str(e), 200)}")
        else:
            _emit("O", f"untyped {name}: {short(str(e), 300)}")
        return
    try:
        if oracle is not None:
            oracle(out)
    except Wrong as w:
        kind = "known" if (known_if is not None and known_if(w)) else "wrong"
        _emit("O", f"{kind} {short(str(w), 400)}")
        return
    except Exception as e:  # the oracle itself failed on a malformed output: also wrong
        _emit("O", f"wrong oracle raised {type(e).__name__}: {short(str(e), 300)}")
        return
    _emit("O", "ok")


# ---------------------------------------------------------------------------------------------
# numpy references
# ---------------------------------------------------------------------------------------------


def dh_fk_ref(robot, q):
    """FK of a DH robot in numpy (standard: Rz Tz Tx Rx; modified: Tx Rx Rz Tz), (N, 4, 4)."""
    dh, base, tool = robot.dh, robot.base, robot.tool
    out = np.empty((len(q), 4, 4))
    for n, row in enumerate(q):
        T = base.copy()
        for (off, d, a, al), qi in zip(dh, row):
            th = qi + off
            ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
            if robot.convention == "standard":
                A = np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                              [0, sa, ca, d], [0, 0, 0, 1.0]])
            else:
                A = np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d],
                              [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1.0]])
            T = T @ A
        out[n] = T @ tool
    return out


def seg_point_dist(a, b, p):
    ab = b - a
    L = float(ab @ ab)
    t = 0.0 if L == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L))
    return float(np.linalg.norm(a + t * ab - p))


def seg_seg_dist(a0, a1, b0, b1, steps=60):
    """Brute force: min over a grid on the first segment, refined by golden search (convex)."""
    f = lambda t: seg_point_dist(b0, b1, a0 + t * (a1 - a0))  # noqa: E731
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if f(m1) <= f(m2):
            hi = m2
        else:
            lo = m1
    return min(f(lo), f(0.0), f(1.0))


def point_box_sd(p, c, R, h):
    """Signed distance from p to the box centre c, rotation R (columns = box axes), half h."""
    local = R.T @ (p - c)
    d = np.abs(local) - h
    outside = np.linalg.norm(np.maximum(d, 0.0))
    inside = min(float(d.max()), 0.0)
    return outside + inside


def seg_box_sd(a, b, c, R, h, steps=80):
    f = lambda t: point_box_sd(a + t * (b - a), c, R, h)  # noqa: E731 - convex in t
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if f(m1) <= f(m2):
            hi = m2
        else:
            lo = m1
    return min(f(lo), f(0.0), f(1.0))


# ---------------------------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------------------------

_ST = None


def strategies():
    """Built lazily so that the driver side needs no hypothesis import."""
    global _ST
    if _ST is not None:
        return _ST
    from hypothesis import strategies as st

    value_classes = st.sampled_from(
        ["normal", "normal", "normal", "nan", "inf", "-inf", "huge", "subnormal", "negzero", "big",
         "zero"]
    )

    def fill(rng, shape, cls, scale):
        v = rng.uniform(-scale, scale, size=shape)
        if v.size == 0 or cls == "normal":
            return v
        special = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf, "huge": 1e300, "subnormal": 5e-324,
                   "negzero": -0.0, "big": 1e8, "zero": 0.0}[cls]
        mask = rng.random(shape) < 0.3
        if not mask.any():
            mask.flat[rng.integers(v.size)] = True
        v[mask] = special
        return v

    @st.composite
    def arrays(draw, width, scale=1.0, rows_max=5, huge=(2000, 20000)):
        """An array argument for an entry point expecting (N, width) or (width,)."""
        seed = draw(st.integers(0, 2**32 - 1))
        rng = np.random.default_rng(seed)
        n = draw(st.integers(0, rows_max))
        shape = draw(st.sampled_from(
            [(width,), (width,), (n, width), (n, width), (n, width), (), (0,), (0, width),
             (n, width + 1), (n, max(width - 1, 0)), (n, width, 1), (1, n, width), (n,), (width, n),
             ("huge",)]))
        if shape == ("huge",):
            shape = (draw(st.sampled_from(huge)), width)
        cls = draw(value_classes)
        v = fill(rng, shape, cls, scale)
        dtype = draw(st.sampled_from(
            ["float64"] * 4 + ["float32", "float16", "int64", "int32", "uint8", "bool", "complex0",
                               "complex", "object", "object_mixed", "str", "bytes", "list",
                               "datetime"]))
        if dtype in ("float64", "float32", "float16"):
            with np.errstate(all="ignore"):
                a = v.astype(dtype)
        elif dtype in ("int64", "int32", "uint8"):
            with np.errstate(all="ignore"):
                a = np.nan_to_num(v * 3, nan=0, posinf=0, neginf=0).clip(-100, 100).astype(dtype)
        elif dtype == "bool":
            a = v > 0
        elif dtype == "complex0":
            a = v.astype(complex)
        elif dtype == "complex":
            a = v + 1j * fill(rng, shape, "normal", 1.0)
        elif dtype == "object":
            a = np.empty(shape, dtype=object)
            a.flat[:] = [float(x) for x in v.ravel()]
        elif dtype == "object_mixed":
            a = np.empty(shape, dtype=object)
            choices = [None, "x", [1.0], {}, 1.0, 2]
            a.flat[:] = [choices[i % len(choices)] for i in range(v.size)]
        elif dtype == "str":
            a = v.astype(str)
        elif dtype == "bytes":
            a = np.full(shape, b"ab")
        elif dtype == "datetime":
            a = np.zeros(shape, dtype="datetime64[s]")
        else:  # nested Python lists
            return v.tolist()
        layout = draw(st.sampled_from(["C", "C", "F", "strided", "reversed", "readonly"]))
        if a.ndim >= 2 and layout == "F":
            a = np.asfortranarray(a)
        elif a.ndim >= 1 and layout == "strided":
            big = np.repeat(a, 2, axis=-1)
            a = big[..., ::2]
        elif a.ndim >= 1 and layout == "reversed":
            a = np.ascontiguousarray(a[::-1])[::-1]  # the same values through negative strides
        elif layout == "readonly":
            a = a.copy()
            a.setflags(write=False)
        return a

    _ST = dict(st=st, arrays=arrays, fill=fill)
    return _ST


def ref_of(a):
    """The float64 C-contiguous cast of a real-valued array argument, or None if there is none."""
    if not isinstance(a, np.ndarray):  # nested lists, or the float of a 0-d array's tolist()
        try:
            return np.ascontiguousarray(np.array(a, dtype=float))
        except (TypeError, ValueError):
            return None
    if a.dtype.kind in "fiub":
        with np.errstate(all="ignore"):
            return np.ascontiguousarray(a, dtype=np.float64)
    if a.dtype.kind == "c" and not np.any(a.imag):
        return np.ascontiguousarray(a.real, dtype=np.float64)
    if a.dtype.kind in "OUS":  # numpy parses numeric strings and float objects: so may we
        try:
            return np.ascontiguousarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            return None
    return None


def must_reject(a):
    """Inputs a successful call would be silently wrong to accept."""
    if isinstance(a, np.ndarray) and a.dtype.kind == "c" and np.any(a.imag):
        return "complex with non-zero imaginary part accepted"
    r = ref_of(a)
    if r is not None and r.size and not np.isfinite(r).all():
        return "non-finite input accepted"
    return None


def same(x, y):
    """Outputs equal (NaN == NaN), recursing into dicts/tuples."""
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
    if isinstance(x, (tuple, list)) and not isinstance(x, np.ndarray):
        return len(x) == len(y) and all(same(a, b) for a, b in zip(x, y))
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.array_equal(np.asarray(x), np.asarray(y), equal_nan=np.asarray(x).dtype.kind == "f")
    return x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))


def all_finite(out):
    if isinstance(out, dict):
        return all(all_finite(v) for v in out.values())
    if isinstance(out, (tuple, list)):
        return all(all_finite(v) for v in out)
    if isinstance(out, np.ndarray) and out.dtype.kind == "f":
        return bool(np.isfinite(out).all())
    if isinstance(out, float):
        return math.isfinite(out)
    return True


# ---------------------------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------------------------

ROBOT_METHODS = ["fk", "position", "jacobian", "frames", "capsules", "clearance", "in_collision",
                 "closest_pair", "check_limits", "joint_velocities", "analytic_ik"]


def _rest_shape(robot, method):
    d = robot.dof
    return {"fk": (4, 4), "position": (3,), "jacobian": (6, d), "frames": (d + 1, 4, 4),
            "clearance": (), "in_collision": (), "joint_velocities": (d,)}.get(method)


def target_robot_arrays(ctx):
    """Every array entry point of Robot, with arrays of every dtype/shape/layout/value class."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    robots = {"paper-arm": gp.Robot.preset("paper-arm"), "panda": gp.Robot.preset("panda")}

    @st.composite
    def case(draw):
        rname = draw(st.sampled_from(sorted(robots)))
        method = draw(st.sampled_from(ROBOT_METHODS))
        r = robots[rname]
        width = 3 if method == "analytic_ik" else r.dof
        a = draw(S["arrays"](width, scale=0.2 if method == "analytic_ik" else 3.0))
        b = draw(S["arrays"](3, scale=0.5)) if method == "joint_velocities" else None
        return rname, method, a, b

    def body(c):
        rname, method, a, b = c
        r = robots[rname]
        args = (a,) if b is None else (a, b)
        fn = getattr(r, method)

        def oracle(out):
            bad = must_reject(a) or (b is not None and must_reject(b))
            if bad and not (method == "check_limits" and False):
                raise Wrong(bad)
            ra = ref_of(a)
            check(ra is not None, f"accepted dtype {getattr(a, 'dtype', type(a))}")
            rb = ref_of(b) if b is not None else None
            ref = fn(ra) if b is None else fn(ra, rb)
            check(same(out, ref), "differs from the float64 C-order call")
            if method == "analytic_ik":  # documented: NaN rows mark absent branches
                sols = np.asarray(out).reshape(-1, 4, 3)
                xs = ra.reshape(-1, 3)
                for i in range(min(len(xs), 3)):
                    for qb in sols[i]:
                        if np.isnan(qb).any():
                            check(np.isnan(qb).all(), "a partly NaN branch")
                            continue
                        check(np.allclose(r.position(qb), xs[i], atol=1e-9), "analytic branch misses x")
                        r.check_limits(qb)
            elif method in ("clearance", "closest_pair") and r.closest_pair(
                    np.zeros(r.dof))[1] == "":
                pass  # nothing is checked: +inf is the documented empty minimum
            else:
                check(all_finite(out) or method == "check_limits", "non-finite output")
            single = ra.ndim == 1
            n = 1 if single else ra.shape[0]
            rest = _rest_shape(r, method)
            if rest is not None:
                want = rest if single else (n,) + rest
                check(np.shape(out) == want, f"shape {np.shape(out)} != {want}")
            q2 = ra.reshape(-1, ra.shape[-1]) if ra.ndim else ra
            if method in ("fk", "position") and r.convention and q2.size:
                T = dh_fk_ref(r, q2[:50])  # the numpy reference loops in Python: 50 rows
                got = np.asarray(out).reshape(len(q2), *((4, 4) if method == "fk" else (3,)))[:50]
                q2 = q2[:50]
                want_v = T if method == "fk" else T[:, :3, 3]
                check(np.allclose(got, want_v, atol=1e-9 * (1 + np.abs(q2).max())),
                      "fk differs from the numpy DH reference")
            if method == "in_collision" and q2.size:
                cl = np.atleast_1d(r.clearance(ra))
                ic = np.atleast_1d(out)
                far = np.abs(cl) > 1e-9
                check(np.array_equal(ic[far], cl[far] < 0), "in_collision disagrees with clearance < 0")
            if method == "jacobian" and q2.size and rname == "paper-arm" and np.abs(q2).max() < 100:
                J = np.asarray(out).reshape(len(q2), 6, r.dof)
                for i in range(min(len(q2), 2)):
                    for j in range(r.dof):
                        e = np.zeros(r.dof)
                        e[j] = 1e-6
                        fd = (r.position(q2[i] + e) - r.position(q2[i] - e)) / 2e-6
                        check(np.allclose(J[i, :3, j], fd, atol=1e-6), "jacobian != finite difference")
            if method == "joint_velocities" and q2.size and rname == "paper-arm" and np.abs(q2).max() < 100:
                xd = rb.reshape(-1, 3) if rb.ndim else rb
                J = np.atleast_3d(r.jacobian(ra)).reshape(-1, 6, r.dof)[:, :3]
                qd = np.asarray(out).reshape(-1, r.dof)
                ok = np.abs(np.linalg.det(J)) > 1e-3
                for i in np.nonzero(ok)[0][:3]:
                    check(np.allclose(J[i] @ qd[i], xd[i if len(xd) > 1 else 0], atol=1e-6),
                          "J qdot != xdot at a regular configuration")

        run_case(describe(f"{rname}.{method}", q=a, **({} if b is None else {"xdot": b})),
                 lambda: fn(*args), oracle)

    ctx.run(case(), body)


def _position_model():
    import ganpso_rs as gp

    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 300, seed=0)
    return gp.train(r, ds, gp.TrainConfig(epochs=1, hidden=[16, 16], seed=0), progress=False)


def _check_solutions(model, targets, sol, n_solutions, tol=1e-6, tol_rot=1e-6):
    r = model.robot
    t = np.asarray(targets, dtype=float)
    single = t.ndim == 1 or (t.ndim == 2 and t.shape == (4, 4))
    n = 1 if single else t.shape[0]
    check(sol.q.shape == ((n_solutions, model.dof) if single else (n, n_solutions, model.dof)),
          f"solution shape {sol.q.shape}")
    # Explicit sizes: an empty batch (n = 0) solves to empty arrays, which -1 cannot reshape.
    q = sol.q.reshape(n, n_solutions, model.dof)
    valid = np.asarray(sol.valid).reshape(n, n_solutions)
    for i in range(n):
        for k in np.nonzero(valid[i])[0][:2]:
            qi = q[i, k]
            check(np.isfinite(qi).all(), "non-finite valid solution")
            lim = r.joint_limits
            check(((qi >= lim[:, 0] - 1e-12) & (qi <= lim[:, 1] + 1e-12)).all(), "valid solution off limits")
            check(not r.in_collision(qi), "valid solution collides")
            T = r.fk(qi)
            if model.target == "position":
                check(np.linalg.norm(T[:3, 3] - t.reshape(n, 3)[i]) <= max(tol, 1e-6) * 1.01 + 1e-12,
                      "valid solution misses the target")


def target_model_arrays(ctx):
    """IkModel.predict/solve/trajectory with position (N,3), pose (N,4,4) and (N,7) targets."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    pos = _position_model()
    pose = gp.IkModel.pretrained("panda")
    # A reachable pose of the Panda, perturbed per case so that some rows are valid poses.
    T0 = pose.robot.fk(np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.5]))

    @st.composite
    def case(draw):
        which = draw(st.sampled_from(["pos.predict", "pos.solve", "pos.trajectory", "pose.predict",
                                      "pose.solve", "pose.solve7", "pos.solve_pose", "pose.solve_pos",
                                      "pos.evaluate"]))
        kind = which.split(".")[1]
        if kind == "trajectory":
            a = draw(S["arrays"](3, scale=0.12, rows_max=6, huge=(200,)))
        elif kind in ("solve7",):
            a = draw(S["arrays"](7, scale=0.5, rows_max=3, huge=(100,)))
        elif which.startswith("pose") and kind in ("predict", "solve"):
            mode = draw(st.sampled_from(["valid", "valid", "random", "array7", "array16"]))
            if mode == "valid":
                n = draw(st.integers(0, 3))
                seed = draw(st.integers(0, 1000))
                rng = np.random.default_rng(seed)
                Ts = np.repeat(T0[None], n, 0)
                Ts[:, :3, 3] += rng.normal(0, 0.05, (n, 3))
                a = Ts if draw(st.booleans()) or n != 1 else Ts[0]
                layout = draw(st.sampled_from(["C", "F", "T"]))
                if layout == "F":
                    a = np.asfortranarray(a)
                elif layout == "T":  # the same values through a transposed copy's view
                    a = np.ascontiguousarray(np.swapaxes(a, -1, -2)).swapaxes(-1, -2)
            elif mode == "array16":
                a = draw(S["arrays"](16, scale=1.0, rows_max=3, huge=(100,)))
                if isinstance(a, np.ndarray) and a.ndim == 2 and a.shape[1] == 16:
                    a = a.reshape(-1, 4, 4)
            elif mode == "array7":
                a = draw(S["arrays"](7, scale=1.0, rows_max=3, huge=(100,)))
            else:
                a = draw(S["arrays"](3, scale=0.5, rows_max=3, huge=(100,)))
        elif which == "pos.solve_pose":  # poses into a position model: a typed error
            a = np.repeat(T0[None], draw(st.integers(1, 3)), 0)
        elif kind == "predict":
            a = draw(S["arrays"](3, scale=0.15, rows_max=4))
        else:  # solving costs ~1 ms a target, an unreachable one more (the wide search)
            a = draw(S["arrays"](3, scale=0.15, rows_max=4, huge=(200,)))
        n = draw(st.sampled_from([1, 1, 2, 3]))
        seed = draw(st.integers(0, 2**64 - 1))
        return which, a, n, seed

    def body(c):
        which, a, n, seed = c
        m = pos if which.startswith("pos.") else pose
        kind = which.split(".")[1]
        if kind == "predict":
            call = lambda: m.predict(a, n_samples=n, seed=seed)  # noqa: E731
        elif kind == "evaluate":
            call = lambda: gp.evaluate(m, x=a, n_solutions=n, explore=1, seed=seed % 2**63)  # noqa: E731
        elif kind == "trajectory":
            call = lambda: m.trajectory(a, seed=seed)  # noqa: E731
        else:
            call = lambda: m.solve(a, n_solutions=n, seed=seed, explore=2)  # noqa: E731

        def oracle(out):
            bad = must_reject(a)
            if bad:
                raise Wrong(bad)
            ra = ref_of(a)
            check(ra is not None, "accepted a non-numeric dtype")
            if kind == "predict":
                ref = m.predict(ra, n_samples=n, seed=seed)
                check(same(out, ref), "differs from the float64 C-order call")
                check(np.isfinite(out).all(), "non-finite prediction")
                lim = m.robot.joint_limits
                q = out.reshape(-1, m.dof)
                check(((q >= lim[:, 0] - 1e-9) & (q <= lim[:, 1] + 1e-9)).all(), "prediction off limits")
            elif kind == "evaluate":
                rows = 1 if ra.ndim == 1 else len(ra)
                check(out["targets"] == rows, f"targets {out['targets']} != {rows}")
                check(0 <= out["reachable_fraction"] <= 1, "reachable fraction")
                check(out["unflagged_collisions"] == 0, "unflagged collisions")
                for key in ("raw", "refined"):
                    v = out[key]
                    vals = [x for x in (v.values() if isinstance(v, dict) else [v]) if isinstance(x, float)]
                    check(all(math.isfinite(x) or math.isnan(x) for x in vals), f"{key} {v}")
            elif kind == "trajectory":
                check(out["q"].shape == (len(ra), m.dof), "trajectory shape")
                # documented: NaN rows (q, qdot, error) where a waypoint has no valid solution
                gap = np.isnan(out["q"]).any(1)
                check(np.isnan(out["q"][gap]).all() and np.isnan(out["position_error"][gap]).all(),
                      "a partly NaN waypoint")
                check(np.isfinite(out["q"][~gap]).all() and np.isfinite(out["qdot"][~gap]).all(),
                      "non-finite solved waypoint")
                check(not gap.all() or len(ra) == 0, "no waypoint solved but no error")
                ok = out["position_error"] <= 1e-6
                if ok.any():
                    x = m.robot.position(out["q"][ok])
                    check(np.allclose(x, ra[ok], atol=2e-6), "trajectory point misses its target")
            else:
                ref = m.solve(ra, n_solutions=n, seed=seed, explore=2)
                check(same(out.q, ref.q) and same(out.valid, ref.valid), "differs from float64 C-order")
                _check_solutions(m, ra, out, n)

        run_case(describe(which, x=a, n=n, seed=seed), call, oracle)

    ctx.run(case(), body)


def target_functions(ctx):
    """Module functions: generate_dataset, pso_minimize, Swarm, metric helpers, tune_decode."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 50, seed=0)
    ints = st.one_of(st.integers(-3, 50), st.sampled_from([-1, 0, 2**31, 2**62, 2**64, 10**12, 10**30]))

    @st.composite
    def case(draw):
        which = draw(st.sampled_from(["generate_dataset", "pso_minimize", "pso_callable", "swarm",
                                      "error_stats", "grmse_percent", "branch_coverage",
                                      "centroid_gap", "collision_rate", "tune_decode"]))
        if which == "generate_dataset":
            return which, dict(n=draw(ints), seed=draw(ints), collision_free=draw(st.booleans()))
        if which in ("pso_minimize", "pso_callable", "swarm"):
            d = draw(st.integers(1, 4))
            lo = draw(S["arrays"](d, scale=2.0, rows_max=2))
            width = draw(st.floats(0, 3, allow_nan=False))
            bounds = draw(st.sampled_from(["pair", "table", "rows"]))
            init = draw(st.one_of(st.none(), S["arrays"](d, scale=1.0, rows_max=3)))
            kw = dict(iterations=draw(st.integers(1, 20)), particles=draw(st.integers(1, 20)))
            return which, dict(d=d, lo=lo, width=width, bounds=bounds, init=init, kw=kw,
                               f=draw(st.sampled_from(["sphere", "rosenbrock", "rastrigin", "nope"])))
        if which in ("error_stats", "grmse_percent"):
            return which, dict(e=draw(S["arrays"](draw(st.integers(1, 5)), scale=1.0)),
                               reach=draw(st.sampled_from([0.15, 0.0, -1.0, np.nan, np.inf, 1e300])))
        if which == "tune_decode":
            return which, dict(p=draw(S["arrays"](2, scale=10.0, rows_max=1)))
        return which, dict(x=draw(S["arrays"](3, scale=0.1)), q=draw(S["arrays"](3, scale=2.0)))

    def body(c):
        which, k = c
        known = None
        oracle = None
        if which == "generate_dataset":
            def call():
                return gp.generate_dataset(r, k["n"], seed=k["seed"], collision_free=k["collision_free"])

            def oracle(out):
                check(len(out) == k["n"] and out.q.shape == (k["n"], 3), "dataset size")
                check(np.allclose(r.position(out.q), out.x, atol=1e-12), "x != fk(q)")
                if k["collision_free"]:
                    check(not r.in_collision(out.q).any(), "collision-free dataset collides")
        elif which in ("pso_minimize", "pso_callable", "swarm"):
            lo = k["lo"]
            rl = ref_of(lo)
            hi = rl + k["width"] if rl is not None else lo
            bounds = {"pair": (lo, hi), "table": np.stack([rl, hi], -1) if rl is not None else lo,
                      "rows": np.stack([rl, hi], -1).tolist() if rl is not None else lo}[k["bounds"]]
            f = k["f"] if which == "pso_minimize" else (lambda x: (np.asarray(x) ** 2).sum(1))

            if which == "swarm":
                def call():
                    sw = gp.Swarm(bounds, init=k["init"], **k["kw"])
                    while (x := sw.ask()) is not None:
                        sw.tell((x ** 2).sum(1))
                    return sw.result()
            else:
                def call():
                    return gp.pso_minimize(f, bounds, init=k["init"], **k["kw"])

            def oracle(out):
                for a in (lo, k["init"]):
                    if a is not None and must_reject(a):
                        raise Wrong(must_reject(a))
                x = np.asarray(out["x"])
                check(rl is not None, f"bounds of dtype {getattr(lo, 'dtype', type(lo))} accepted")
                check(x.shape == (rl.size,) and np.isfinite(x).all(), f"x shape {x.shape}")
                check(((x >= rl.ravel() - 1e-12) & (x <= np.ravel(hi) + 1e-12)).all(), "best x outside the bounds")
                if which != "pso_minimize" or k["f"] == "sphere":  # the objective is sum(x**2)
                    with np.errstate(over="ignore"):
                        want = (x ** 2).sum()  # summation order differs: a few ulps
                        check(math.isclose(out["cost"], want, rel_tol=1e-12, abs_tol=1e-300) or
                              out["cost"] == want, f"cost {out['cost']} != f(x) = {want}")
                ini = k["init"]
                if ini is not None:
                    ri = ref_of(ini)
                    check(ri is not None and ri.ndim in (1, 2) and ri.shape[-1] == rl.size,
                          f"init of shape {np.shape(ini)} accepted for d = {k['d']}")
        elif which in ("error_stats", "grmse_percent"):
            known = lambda e: True  # noqa: E731 - metric helpers: the hardening branch validates
            call = (lambda: gp.error_stats(k["e"])) if which == "error_stats" else \
                (lambda: gp.grmse_percent(k["e"], k["reach"]))

            def oracle(out):
                if must_reject(k["e"]):
                    raise Wrong(must_reject(k["e"]))
                check(all_finite(out if isinstance(out, float) else list(out.values())), "non-finite")
        elif which == "tune_decode":
            def call():
                return gp.tune_decode(k["p"])

            def oracle(out):
                if must_reject(k["p"]):
                    raise Wrong(must_reject(k["p"]))
                lr, w = out
                check(1e-4 * (1 - 1e-9) <= lr <= 1e-2 * (1 + 1e-9) and 16 <= w <= 256, f"decoded {out}")
                lo_, hi_ = gp.tune_bounds()
                p = ref_of(k["p"])
                if (p >= lo_).all() and (p <= hi_).all():
                    check(abs(lr - 10 ** p[0]) <= 1e-12 * lr, "in-range position decoded wrongly")
        else:
            known = lambda e: True  # noqa: E731 - metric helpers validation: hardening branch
            fn = getattr(gp, which)
            call = (lambda: fn(r, k["q"])) if which == "collision_rate" else (lambda: fn(r, k["x"], k["q"]))

            def oracle(out):
                for a in ([k["q"]] if which == "collision_rate" else [k["x"], k["q"]]):
                    if must_reject(a):
                        raise Wrong(must_reject(a))
                check(isinstance(out, float) and math.isfinite(out), f"metric {out!r}")
                if which in ("collision_rate", "branch_coverage"):
                    check(0 <= out <= 1, f"rate {out} outside [0, 1]")

        run_case(describe(which, **k), call, oracle, known_if=known)

    ctx.run(case(), body)


def target_constructors(ctx):
    """Robot.from_dh and the environment mutators; accepted geometry is checked against a
    brute-force clearance (spheres, capsules, boxes) and the documented range."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    coord = st.one_of(st.floats(-0.5, 0.5), st.sampled_from(
        [0.0, -0.0, 1e6, -1e6, 1.0000001e6, 1e7, 1e300, 5e-324, np.nan, np.inf, -np.inf]))
    size = st.one_of(st.floats(1e-4, 0.3), st.sampled_from(
        [0.0, -0.01, 1e5, 3e4, 1e4, 1.0000001e5, 1e100, 1e300, 5e-324, np.nan, np.inf]))

    @st.composite
    def case(draw):
        which = draw(st.sampled_from(["from_dh", "sphere", "box", "capsule", "ground", "radius", "pair"]))
        if which == "pair":
            ref = st.sampled_from([0, 1, 2, 3, -1, 2**40, "base", "forearm", "nope", None, 1.5])
            return which, dict(a=draw(ref), b=draw(ref), allow=draw(st.booleans()))
        if which == "from_dh":
            n = draw(st.integers(1, 4))
            dh = draw(S["arrays"](4, scale=0.3, rows_max=4))
            limits = draw(st.one_of(st.none(), st.just("ok"), S["arrays"](2, scale=4.0, rows_max=4)))
            base = draw(st.sampled_from([None, "eye", "shift", "bad", "scaled", "nan"]))
            conv = draw(st.sampled_from(["standard", "modified", "craig", ""]))
            reach = draw(st.one_of(st.none(), st.sampled_from([0.5, 0.0, -1.0, np.nan, np.inf, 1e300, 5e-324,
                                                                 1e-7])))
            radii = draw(st.one_of(st.none(), st.lists(size, min_size=0, max_size=5)))
            return which, dict(n=n, dh=dh, limits=limits, base=base, conv=conv, reach=reach, radii=radii)
        if which == "ground":
            return which, dict(z=draw(st.one_of(st.none(), coord)))
        if which == "radius":
            return which, dict(body=draw(st.sampled_from([0, 1, 2, 3, -1, "base", "nope"])), r=draw(size))
        c = [draw(coord) for _ in range(3)]
        k = dict(center=np.array(c))
        if which == "sphere":
            k["radius"] = draw(size)
        elif which == "box":
            k["half"] = np.array([draw(size) for _ in range(3)])
            k["rot"] = draw(st.sampled_from([None, "rand", "reflect", "scaled", "nan"]))
            k["seed"] = draw(st.integers(0, 1000))
        else:
            k["b"] = np.array([draw(coord) for _ in range(3)])
            k["radius"] = draw(size)
        k["q"] = np.array([draw(st.floats(-3, 3)) for _ in range(3)])
        return which, k

    def rot_of(kind, seed):
        if kind is None:
            return None
        rng = np.random.default_rng(seed)
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        if np.linalg.det(Q) < 0:
            Q[:, 0] *= -1
        return {"rand": Q, "reflect": -Q, "scaled": 2 * Q, "nan": Q * np.nan}[kind]

    def in_range(v, lim):
        return np.isfinite(v).all() and (np.abs(v) <= lim).all()

    def body(c):
        which, k = c
        r = gp.Robot.preset("paper-arm")
        if which == "from_dh":
            dh = k["dh"]
            rd = ref_of(dh)
            lim = None
            if isinstance(k["limits"], str):
                lim = np.tile([-2.0, 2.0], (rd.shape[0] if rd is not None and rd.ndim == 2 else 1, 1))
            elif k["limits"] is not None:  # an array
                lim = k["limits"]
            base = {None: None, "eye": np.eye(4), "shift": np.array(
                [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1.0]]),
                "bad": np.ones((4, 4)), "scaled": 2 * np.eye(4), "nan": np.full((4, 4), np.nan)}[k["base"]]

            def call():
                return gp.Robot.from_dh(dh, convention=k["conv"], joint_limits=lim, base=base,
                                        reach=k["reach"], link_radii=k["radii"])

            def oracle(rob):
                if must_reject(dh):
                    raise Wrong(must_reject(dh))
                check(rd is not None and rd.ndim == 2 and rd.shape[1] == 4, "bad DH shape accepted")
                check(in_range(rd[:, 1:3], 1e6), "DH d/a outside the documented range accepted")
                check(np.isfinite(rob.reach) and rob.reach >= 1e-6, f"reach {rob.reach}")
                L = rob.joint_limits
                check(in_range(L, 1e6) and (L[:, 0] <= L[:, 1]).all(), f"limits {L.tolist()}")
                if k["radii"] is not None:
                    rr = np.asarray(k["radii"], float)
                    check(np.isfinite(rr).all() and (rr >= 0).all() and (rr <= 1e5).all(),
                          f"link radii {k['radii']} accepted")
                q = (L[:, 0] + L[:, 1]) / 2
                T = rob.fk(q)
                check(np.isfinite(T).all(), "non-finite fk")
                check(np.allclose(T, dh_fk_ref(rob, q[None])[0], atol=1e-9 * (1 + np.abs(T).max())),
                      "fk differs from the numpy DH reference")
                c = rob.clearance(q)
                check(np.isfinite(c) or (c == np.inf and rob.closest_pair(q)[1] == ""), f"clearance {c}")
        elif which == "ground":
            def call():
                r.set_ground(k["z"])
                return r.ground

            def oracle(g):
                z = k["z"]
                check(z is None or in_range(np.array([z]), 1e6), f"ground {z} accepted")
                check(g == z or (z is not None and g == z), "ground not stored")
        elif which == "pair":
            def call():
                before = r.checked_pairs()
                (r.allow_collision if k["allow"] else r.forbid_collision)(k["a"], k["b"])
                return before, r.checked_pairs()

            def oracle(out):
                before, after = out
                names = r.bodies
                idx = [x if isinstance(x, int) else names.index(x) if x in names else None
                       for x in (k["a"], k["b"])]
                check(all(i is not None and 0 <= i < len(names) for i in idx), f"pair {k} accepted")
                pair = tuple(sorted(names[i] for i in idx))
                has = lambda ps: any(tuple(sorted(p)) == pair for p in ps)  # noqa: E731
                if k["allow"]:
                    check(not has(after), "allowed pair still checked")
                elif idx[0] != idx[1]:  # (a body with itself is a no-op)
                    check(has(after), "forbidden pair not checked")
        elif which == "radius":
            def call():
                r.set_radius(k["body"], k["r"])
                return r.body_radii

            def oracle(radii):
                check(math.isfinite(k["r"]) and 0 <= k["r"] <= 1e5, f"radius {k['r']} accepted")
        else:
            q = k["q"]
            base_cl = r.clearance(q)
            caps = r.capsules(q)
            rot = rot_of(k.get("rot"), k.get("seed", 0))

            def call():
                if which == "sphere":
                    r.add_sphere(k["center"], k["radius"])
                elif which == "box":
                    r.add_box(k["center"], k["half"], rotation=rot)
                else:
                    r.add_capsule(k["center"], k["b"], k["radius"])
                return r.clearance(q), r.in_collision(q)

            def oracle(out):
                cl, coll = out
                c = k["center"]
                check(in_range(c, 1e6), "obstacle centre outside the documented range accepted")
                sz = k.get("radius") if which != "box" else k["half"]
                sz = np.atleast_1d(sz)
                check(np.isfinite(sz).all() and (sz > 0).all() and (sz <= 1e5).all(),
                      f"obstacle size {sz} accepted")
                if which == "capsule":
                    check(in_range(k["b"], 1e6), "capsule end outside the documented range accepted")
                if which == "box" and rot is not None:
                    check(np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) and np.linalg.det(rot) > 0,
                          "a non-rotation accepted")
                ds_ = []
                R = rot if rot is not None else np.eye(3)
                for a, b, rad in zip(caps["a"], caps["b"], caps["radius"]):
                    if which == "sphere":
                        ds_.append(seg_point_dist(a, b, c) - rad - k["radius"])
                    elif which == "capsule":
                        ds_.append(seg_seg_dist(a, b, c, k["b"]) - rad - k["radius"])
                    else:
                        ds_.append(seg_box_sd(a, b, c, R, k["half"]) - rad)
                want = min([base_cl] + ds_)
                check(np.isfinite(cl), "non-finite clearance")
                scale = 1e-9 * max(1.0, float(np.abs(c).max()), float(sz.max()))
                if which == "box" and want < 0:
                    # penetration depth (parry's EPA) is not the min signed distance: sign only
                    check(cl < 1e-9, f"box penetrates (reference {want}) but clearance {cl}")
                else:
                    check(abs(cl - want) <= max(1e-7, 1e2 * scale),
                          f"clearance {cl} != brute-force reference {want}")
                if abs(cl) > 1e-9:
                    check(bool(coll) == (cl < 0), "in_collision disagrees with clearance")

        run_case(describe(which, **k), call, oracle)

    ctx.run(case(), body)


def target_configs(ctx):
    """Random TrainConfig / PsoConfig kwargs and solve kwargs of every Python type."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    pos = _position_model()
    train_keys = list(gp.TrainConfig().to_dict())
    pso_keys = list(gp.PsoConfig().to_dict())
    solve_keys = ["n_solutions", "refine", "seed", "candidates", "tol", "distinct", "explore", "tol_rot",
                  "seeds"]
    values = st.one_of(
        st.integers(-5, 300), st.sampled_from([-1, 0, 1, 2**31, 2**53, 2**63, 2**64, 10**30]),
        st.floats(allow_nan=True, allow_infinity=True), st.floats(1e-6, 1.0),
        st.sampled_from(["gan", "gan-pso", "pso", "dls", "none", "generator", "uniform", "position",
                         "pose", "", "x", None, True, False, [], [8], [8, 8], [0], [-1], [2**20], {},
                         {"particles": 3}, {"pso": {"particles": 2}}, {"nope": 1}, b"x", 1j]))

    @st.composite
    def case(draw):
        which = draw(st.sampled_from(["train", "pso", "solve", "replace", "train_run"]))
        keys = {"train": train_keys, "replace": train_keys, "pso": pso_keys, "solve": solve_keys,
                "train_run": ["epochs", "batch_size", "hidden", "mode", "d_steps", "codes", "noise_dim",
                              "refine_fraction", "val_fraction", "val_samples", "grad_clip"]}[which]
        kw = draw(st.dictionaries(st.one_of(st.sampled_from(keys), st.just("bogus")), values, max_size=3))
        return which, kw

    r = pos.robot
    ds = gp.generate_dataset(r, 80, seed=1)
    x = np.array([[0.08, 0.03, 0.06], [0.3, 0.3, 0.3]])

    def body(c):
        which, kw = c
        known = None
        if which == "train":
            def call():
                return gp.TrainConfig(**kw)

            def oracle(cfg):
                d = cfg.to_dict()
                check(gp.TrainConfig(**d).to_dict() == d, "to_dict does not round-trip")
                for key, v in kw.items():
                    if isinstance(v, float) and not math.isfinite(v):
                        raise Wrong(f"{key}={v} accepted")
        elif which == "replace":
            def call():
                return gp.TrainConfig().replace(**kw)

            def oracle(cfg):
                check(cfg.to_dict() == gp.TrainConfig(**kw).to_dict(), "replace != constructor")
        elif which == "pso":
            def call():
                return gp.PsoConfig(**kw)

            def oracle(cfg):
                d = cfg.to_dict()
                check(gp.PsoConfig(**d).to_dict() == d, "to_dict does not round-trip")
                for key, v in kw.items():
                    if isinstance(v, float) and not math.isfinite(v) and key != "target_cost":
                        raise Wrong(f"{key}={v} accepted")
        elif which == "solve":
            def call():
                return pos.solve(x, **{"n_solutions": 2, "explore": 2, **kw})

            def oracle(sol):
                n = kw.get("n_solutions", 2)
                tol = kw.get("tol", 1e-6)
                check(isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0, f"tol {tol!r} accepted")
                _check_solutions(pos, x, sol, n, tol=tol)
        else:  # a short training run with the config: a model that predicts finite joints
            known = lambda e: isinstance(e, Wrong) and "non-finite" in str(e)  # noqa: E731 - ConvergenceError: hardening

            def call():
                cfg = gp.TrainConfig(**{"epochs": 1, "hidden": [8], **kw, "seed": 0})
                if cfg.epochs * len(ds) > 2000 or max(cfg.hidden or [1]) * len(cfg.hidden) > 2048:
                    return None
                return gp.train(r, ds, cfg, progress=False)

            def oracle(m):
                if m is None:
                    return
                p = m.predict(x[:1], n_samples=2)
                check(np.isfinite(p).all(), "non-finite prediction after training")

        run_case(describe(which, **{"kw": kw}), call, oracle, known_if=known)

    ctx.run(case(), body)


# --------------------------- files -----------------------------------------------------------


def _safetensors_split(b):
    n = struct.unpack("<Q", b[:8])[0]
    return json.loads(b[8:8 + n]), b[8 + n:]


def _safetensors_join(header, data):
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    return struct.pack("<Q", len(h)) + h + data


def _npz_rebuild(entries):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, data in entries:
            z.writestr(name, data)
    return buf.getvalue()


def _npy_bytes(arr, header_edit=None):
    b = io.BytesIO()
    np.lib.format.write_array(b, arr)
    raw = b.getvalue()
    if header_edit is None:
        return raw
    hl = struct.unpack("<H", raw[8:10])[0]
    header = raw[10:10 + hl].decode("latin1")
    new = header_edit(header).encode("latin1")
    return raw[:8] + struct.pack("<H", len(new)) + new + raw[10 + hl:]


def _edit_json(meta, rng):
    """A random structural edit of a parsed JSON value (in place where possible)."""
    paths = []

    def walk(v, path):
        paths.append(path)
        if isinstance(v, dict):
            for k in list(v):
                walk(v[k], path + [k])
        elif isinstance(v, list):
            for i in range(min(len(v), 6)):
                walk(v[i], path + [i])

    walk(meta, [])
    path = paths[rng.integers(len(paths))]
    new_vals = [None, -1, 0, 1e300, -1e300, 1e7, 10**12, 2**64, "x", [], {}, [10**9] * 3, 0.5, True, -0.0,
                1e-320, [1.0, 2.0]]
    newv = new_vals[rng.integers(len(new_vals))]
    if not path:
        return newv
    parent = meta
    for p in path[:-1]:
        parent = parent[p]
    op = rng.integers(3)
    if op == 0 and isinstance(parent, dict):
        del parent[path[-1]]
    elif op == 1 and isinstance(parent[path[-1]], (int, float)) and not isinstance(parent[path[-1]], bool):
        parent[path[-1]] = parent[path[-1]] * float(rng.choice([-1, 0, 10, 1e6, 1e300, 1e-300]))
    else:
        parent[path[-1]] = newv
    return meta


def target_files(ctx):
    """Byte flips, truncations and metadata edits of model files, checkpoints and datasets."""
    import ganpso_rs as gp

    st = strategies()["st"]
    tmp = tempfile.mkdtemp(prefix="ganpso-fuzz-")
    r = gp.Robot.preset("paper-arm")
    ds = gp.generate_dataset(r, 200, seed=0)
    cfg = gp.TrainConfig(epochs=2, hidden=[8, 8], seed=0)
    model = gp.train(r, ds, cfg, progress=False)
    mpath = os.path.join(tmp, "m.safetensors")
    model.save(mpath)
    ckpt = os.path.join(tmp, "c.ckpt")
    gp.train(r, ds, cfg.replace(epochs=1), progress=False, checkpoint=ckpt, checkpoint_every=1)
    dpath = os.path.join(tmp, "d.npz")
    ds.save(dpath)
    pose_bytes = None
    originals = {"model": open(mpath, "rb").read(), "ckpt": open(ckpt, "rb").read(),
                 "dataset": open(dpath, "rb").read()}
    x = np.array([[0.08, 0.03, 0.06], [0.05, -0.05, 0.1]])
    ref_pred = model.predict(x, n_samples=2, seed=3)
    with zipfile.ZipFile(dpath) as z:
        npz_entries = [(n, z.read(n)) for n in z.namelist()]

    @st.composite
    def case(draw):
        kind = draw(st.sampled_from(["model", "model", "ckpt", "dataset", "dataset", "pose"]))
        op = draw(st.sampled_from(["flip", "flip", "truncate", "meta", "meta", "append", "header_len"]))
        seed = draw(st.integers(0, 2**32 - 1))
        return kind, op, seed

    def mutate(kind, op, seed):
        nonlocal pose_bytes
        rng = np.random.default_rng(seed)
        if kind == "pose":
            if pose_bytes is None:
                p = os.path.join(tmp, "pose.safetensors")
                gp.IkModel.pretrained("panda").save(p)
                pose_bytes = open(p, "rb").read()
            b = pose_bytes
        else:
            b = originals[kind]
        region = "any"
        if op == "flip":
            b = bytearray(b)
            for _ in range(int(rng.integers(1, 4))):
                i = int(rng.integers(len(b)))
                b[i] ^= 1 << int(rng.integers(8))
            if kind != "dataset":
                src = originals.get(kind) or pose_bytes
                hl = 8 + struct.unpack("<Q", src[:8])[0]
                flipped = [i for i in range(len(b)) if b[i] != src[i]]
                region = "tensors" if flipped and min(flipped) >= hl else "header"
            b = bytes(b)
        elif op == "truncate":
            b = b[: int(rng.integers(len(b)))]
        elif op == "append":
            b = b + bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
        elif op == "header_len":
            b = struct.pack("<Q", int(rng.choice([0, 1, 7, 2**40, 2**63, len(b) - 8, len(b)]))) + b[8:]
            if kind == "dataset":
                b = originals[kind][:30] + bytes(rng.integers(0, 256, 8, dtype=np.uint8)) + originals[kind][38:]
        elif op == "meta":
            if kind == "dataset":
                entries = []
                target = npz_entries[int(rng.integers(len(npz_entries)))][0]
                for name, data in npz_entries:
                    if name == target:
                        arr = np.load(io.BytesIO(data))
                        choice = int(rng.integers(6))
                        if choice == 0:
                            edits = ["(2305843009213693952, 3)", "(0, 3)", "(-1, 3)", "(200,)",
                                     "(200, 3, 1)", "(18446744073709551615, 1)", "(100, 6)", "()"]
                            e = edits[int(rng.integers(len(edits)))]
                            data = _npy_bytes(arr, lambda h: h.replace(str(arr.shape), e))
                        elif choice == 1:
                            dt = ["'<f4'", "'>f8'", "'<i8'", "'|u1'", "'<c16'", "'|O'", "'<U3'", "'zz'"]
                            d = dt[int(rng.integers(len(dt)))]
                            data = _npy_bytes(arr, lambda h: h.replace(repr(arr.dtype.str), d))
                        elif choice == 2:
                            data = _npy_bytes(arr, lambda h: h.replace("False", "True"))
                        elif choice == 3 and arr.dtype == np.uint8:
                            meta = json.loads(arr.tobytes())
                            meta = _edit_json(meta, rng)
                            data = _npy_bytes(np.frombuffer(json.dumps(meta).encode(), np.uint8))
                        elif choice == 4 and arr.dtype == np.float64:
                            a2 = arr.copy()
                            a2.flat[int(rng.integers(a2.size))] = rng.choice([np.nan, np.inf, 1e300, -1e300])
                            data = _npy_bytes(a2)
                        else:
                            continue  # drop the array
                    entries.append((name, data))
                b = _npz_rebuild(entries)
                region = "meta"
            else:
                header, data = _safetensors_split(b)
                meta = header.get("__metadata__", {})
                key = list(meta)[int(rng.integers(len(meta)))]
                choice = int(rng.integers(4))
                if choice == 0 and key not in ("format", "version", "epoch") and meta[key][:1] in "{[":
                    meta[key] = json.dumps(_edit_json(json.loads(meta[key]), rng))
                elif choice == 1:
                    del meta[key]
                elif choice == 2:
                    t = [k for k in header if k != "__metadata__"]
                    tk = t[int(rng.integers(len(t)))]
                    fld = ["dtype", "shape", "data_offsets"][int(rng.integers(3))]
                    vals = {"dtype": ["F64", "F16", "I32", "U8", "BOOL"],
                            "shape": [[], [0], [2**40], [1, 1], [10**9, 10**9]],
                            "data_offsets": [[0, 0], [0, 2**40], [8, 4]]}[fld]
                    header[tk][fld] = vals[int(rng.integers(len(vals)))]
                else:
                    meta[key] = ["", "x", "{}", "[]", "-1", "1e400", "null"][int(rng.integers(7))]
                b = _safetensors_join(header, data)
                region = "meta"
        return b, region

    def body(c):
        kind, op, seed = c
        b, region = mutate(kind, op, seed)
        path = os.path.join(tmp, f"case.{ 'npz' if kind == 'dataset' else 'safetensors'}")
        with open(path, "wb") as f:
            f.write(b)
        orig = originals.get(kind)

        if kind == "dataset":
            def call():
                return gp.Dataset.load(path)

            def oracle(d):
                check(len(d) >= 1 and d.q.shape == (len(d), 3) and d.x.shape == (len(d), 3), "shapes")
                check(np.isfinite(d.q).all() and np.isfinite(d.x).all(), "non-finite dataset loaded")
                try:
                    with np.load(path, allow_pickle=False) as z:
                        nq, nx = z["q"], z["x"]
                except Exception:
                    return  # numpy cannot read it either; ours read something finite and shaped
                check(np.array_equal(d.q, nq) and np.array_equal(d.x, nx),
                      "loaded arrays differ from what numpy reads in the same file")
        else:
            def call():
                m = gp.IkModel.load(path)
                return m, m.predict(x if kind != "pose" else m.robot.fk(np.zeros(m.dof)), n_samples=2,
                                    seed=3)

            def oracle(out):
                m, p = out
                check(np.isfinite(p).all(), "non-finite prediction from a loaded model")
                lim = m.robot.joint_limits
                q = p.reshape(-1, m.dof)
                check(((q >= lim[:, 0] - 1e-9) & (q <= lim[:, 1] + 1e-9)).all(), "prediction off limits")
                if kind == "model" and region == "tensors":
                    check(np.array_equal(p, ref_pred), "corrupted tensor bytes loaded and changed predictions")
                if kind != "pose" and m.target == "position":
                    sol = m.solve(x, n_solutions=1, explore=1)
                    _check_solutions(m, x, sol, 1)

        run_case(describe(f"{kind}.{op}", seed=seed, region=region), call, oracle)

    ctx.run(case(), body)


def target_urdf(ctx):
    """Robot.from_urdf on mutated XML text: typed error or a usable robot."""
    import ganpso_rs as gp

    st = strategies()["st"]
    base = """<robot name="r">
  <link name="base"><collision><geometry><cylinder radius="0.05" length="0.1"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.04 0.04 0.2"/></geometry></collision></link>
  <link name="tip"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="arm"/><child link="tip"/><origin xyz="0 0 0.2" rpy="0 1.5 0"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.3" effort="1" velocity="1"/></joint>
</robot>"""
    numbers = ["0", "-0", "1e308", "-1e308", "1e7", "nan", "inf", "-inf", "1e-320", "0.5", "", "x", "1 2",
               "1e400", "0x10", "  3  "]
    import re

    @st.composite
    def case(draw):
        n = draw(st.integers(1, 3))
        edits = []
        for _ in range(n):
            kind = draw(st.sampled_from(["value", "value", "delete", "dup", "byte", "truncate"]))
            edits.append((kind, draw(st.integers(0, 10**6)), draw(st.sampled_from(numbers))))
        return edits

    def body(edits):
        s = base
        for kind, i, num in edits:
            if kind == "value":
                spans = [m.span() for m in re.finditer(r'"[^"]*"', s)]
                if not spans:
                    continue
                a, b = spans[i % len(spans)]
                inner = s[a + 1:b - 1].split(" ")
                inner[i % len(inner)] = num
                s = s[:a + 1] + " ".join(inner) + s[b - 1:]
            elif kind == "delete":
                tags = [m.span() for m in re.finditer(r"<[^>]*/>", s)]
                if tags:
                    a, b = tags[i % len(tags)]
                    s = s[:a] + s[b:]
            elif kind == "dup":
                tags = [m.span() for m in re.finditer(r"<[^>]*/>", s)]
                if tags:
                    a, b = tags[i % len(tags)]
                    s = s[:b] + s[a:b] + s[b:]
            elif not s:
                continue
            elif kind == "byte":
                j = i % len(s)
                s = s[:j] + chr((ord(s[j]) + 1 + i % 50) % 128) + s[j + 1:]
            else:
                s = s[: i % len(s)]

        def oracle(rob):
            L = rob.joint_limits
            check(np.isfinite(L).all() and (np.abs(L) <= 1e6).all(), f"limits {L.tolist()}")
            check(np.isfinite(rob.reach) and rob.reach > 0, f"reach {rob.reach}")
            q = L.mean(1)
            check(np.isfinite(rob.fk(q)).all() and np.isfinite(rob.clearance(q)), "non-finite fk/clearance")

        run_case(describe("from_urdf", edits=edits), lambda: gp.Robot.from_urdf(s, acm_samples=200), oracle)

    ctx.run(case(), body)


def target_objects(ctx):
    """Pickled state (the `_from_state` JSON of Robot, Dataset, Swarm, configs, IkModel) with
    random edits; Swarm.tell with arrays of every kind; Dataset construction and split."""
    import ganpso_rs as gp

    S = strategies()
    st = S["st"]
    r = gp.Robot.preset("paper-arm")
    r.add_sphere([0.1, 0.0, 0.1], 0.02)
    r.add_box([-0.1, 0.0, 0.1], [0.02, 0.03, 0.04])
    r.add_capsule([0.0, 0.1, 0.0], [0.0, 0.1, 0.2], 0.01)
    ds = gp.generate_dataset(r, 30, seed=0)
    sw = gp.Swarm(([-1.0, -1.0], [1.0, 1.0]), particles=5, iterations=6)
    sw.tell((sw.ask() ** 2).sum(1))
    objs = {"robot": r, "dataset": ds, "swarm": sw, "pso": gp.PsoConfig(particles=7),
            "train": gp.TrainConfig(epochs=3, hidden=[8]), "model": _position_model()}
    states = {k: o.__reduce__() for k, o in objs.items()}

    @st.composite
    def case(draw):
        which = draw(st.sampled_from(["state"] * 4 + ["tell", "dataset", "split"]))
        if which == "state":
            return which, dict(obj=draw(st.sampled_from(sorted(objs))), seed=draw(st.integers(0, 2**32)),
                               op=draw(st.sampled_from(["json", "json", "bytes", "truncate"])))
        if which == "tell":
            return which, dict(costs=draw(S["arrays"](5, scale=10.0, rows_max=2)))
        if which == "dataset":
            return which, dict(q=draw(S["arrays"](3, scale=3.0)), x=draw(S["arrays"](3, scale=0.2)))
        return which, dict(train=draw(st.floats(allow_nan=True)), val=draw(st.floats(allow_nan=True)))

    def body(c):
        which, k = c
        if which == "state":
            fn, (state,) = states[k["obj"]]
            rng = np.random.default_rng(k["seed"])
            if isinstance(state, bytes):  # IkModel: its model-file bytes
                b = bytearray(state)
                if k["op"] == "truncate":
                    b = b[: int(rng.integers(len(b)))]
                else:
                    for _ in range(int(rng.integers(1, 4))):
                        b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
                new = bytes(b)
            elif k["op"] == "json":
                new = json.dumps(_edit_json(json.loads(state), rng))
            elif k["op"] == "bytes":
                b = bytearray(state.encode("latin1", "replace"))
                for _ in range(int(rng.integers(1, 4))):
                    b[int(rng.integers(len(b)))] = int(rng.integers(32, 127))
                new = b.decode("latin1")
            else:
                new = state[: int(rng.integers(len(state)))]

            def call():
                return fn(new)

            def oracle(o):
                kind = k["obj"]
                if kind == "robot":
                    L = o.joint_limits
                    check(np.isfinite(L).all() and (np.abs(L) <= 1e6).all(), f"limits {L.tolist()}")
                    qm = L.mean(1)
                    check(np.isfinite(o.fk(qm)).all(), "non-finite fk")
                    cl = o.clearance(qm)
                    check(np.isfinite(cl) or (cl == np.inf and o.closest_pair(qm)[1] == ""), f"clearance {cl}")
                    check(np.isfinite(o.reach) and o.reach > 0, f"reach {o.reach}")
                elif kind == "dataset":
                    check(len(o) >= 1 and o.q.shape == (len(o), o.q.shape[1]) and o.x.shape == (len(o), 3),
                          "dataset shapes")
                    check(np.isfinite(o.q).all() and np.isfinite(o.x).all(), "non-finite dataset")
                elif kind == "swarm":
                    x = o.ask()
                    if x is not None:
                        check(x.shape == (o.particles, o.dim) and np.isfinite(x).all(), f"ask {x.shape}")
                        o.tell((x ** 2).sum(1))
                elif kind in ("pso", "train"):
                    d = o.to_dict()
                    check(type(o)(**d).to_dict() == d, "state does not round-trip")
                else:
                    p = o.predict(np.array([0.08, 0.03, 0.06]), n_samples=2)
                    check(np.isfinite(p).all(), "non-finite prediction")
        elif which == "tell":
            s2 = gp.Swarm._from_state(states["swarm"][1][0])

            def call():
                x = s2.ask()
                s2.tell(k["costs"])
                return s2, x

            def oracle(out):
                s2, x = out
                if must_reject(k["costs"]):  # NaN costs may be allowed (a failed evaluation)
                    check(ref_of(k["costs"]) is not None, "non-numeric costs accepted")
                ra = ref_of(k["costs"])
                check(ra is not None and ra.shape == (5,), f"costs of shape {np.shape(k['costs'])} accepted")
                res = s2.result()
                if res is not None:
                    check(np.isfinite(res["x"]).all(), "non-finite best x")
        elif which == "dataset":
            def call():
                return gp.Dataset(r, k["q"], k["x"])

            def oracle(d):
                for a in (k["q"], k["x"]):
                    if must_reject(a):
                        raise Wrong(must_reject(a))
                rq, rx = ref_of(k["q"]), ref_of(k["x"])
                check(rq is not None and rx is not None, "non-numeric arrays accepted")
                check(np.array_equal(d.q, rq) and np.array_equal(d.x, rx), "arrays changed")
        else:
            def call():
                return ds.split(k["train"], k["val"])

            def oracle(parts):
                a, b, c3 = parts
                check(len(a) + len(b) + len(c3) == len(ds), "split loses rows")
                check(all(math.isfinite(v) and 0 <= v <= 1 for v in (k["train"], k["val"]))
                      and k["train"] + k["val"] <= 1 + 1e-12, f"fractions {k} accepted")
                check(np.array_equal(np.concatenate([a.q, b.q, c3.q]), ds.q), "split reorders rows")

        run_case(describe(which, **k), call, oracle)

    ctx.run(case(), body)


TARGETS = {
    "robot_arrays": target_robot_arrays,
    "model_arrays": target_model_arrays,
    "functions": target_functions,
    "constructors": target_constructors,
    "configs": target_configs,
    "files": target_files,
    "urdf": target_urdf,
    "objects": target_objects,
}

# Self-tests of the driver (tests/python/test_fuzz.py): a worker that aborts, one that hangs.
SELFTEST = {
    "_selftest_abort": lambda ctx: (run_case("fine", lambda: None), run_case("dies", os.abort)),
    "_selftest_hang": lambda ctx: run_case("stalls", lambda: time.sleep(120)),
}


class Ctx:
    def __init__(self, examples, seed, seconds):
        self.examples, self.seed, self.seconds = examples, seed, seconds

    def run(self, strategy, body):
        from hypothesis import HealthCheck, Phase, given, settings
        from hypothesis import seed as hseed

        deadline = time.monotonic() + self.seconds if self.seconds else None
        rnd = 0
        while True:
            @settings(max_examples=self.examples, deadline=None, database=None, derandomize=False,
                      phases=[Phase.generate], suppress_health_check=list(HealthCheck), print_blob=False)
            @hseed(self.seed + rnd)
            @given(strategy)
            def t(case):
                try:
                    body(case)
                except Exception:  # a bug of the fuzz code, reported as such
                    _emit("O", "harness " + traceback.format_exc().replace("\n", " | ")[-600:])

            t()
            rnd += 1
            if deadline is None or time.monotonic() >= deadline:
                break


def worker(name, examples, seed, seconds):
    import warnings

    warnings.simplefilter("ignore")
    {**TARGETS, **SELFTEST}[name](Ctx(examples, seed, seconds))
    _emit("D", "done")


# ---------------------------------------------------------------------------------------------
# driver side
# ---------------------------------------------------------------------------------------------


def run_target(name, examples=100, seed=0, seconds=None, hang_s=30.0, timeout=None, restart=False,
               log=None):
    """Runs target `name` in worker subprocesses; returns counts and the failing cases.

    `seconds`: keep generating new rounds (seed, seed+1, ...) for that long (campaign);
    `restart`: after an abort/hang start a new worker with a fresh seed (campaign) instead of
    stopping. `timeout` bounds the whole call."""
    counts = dict.fromkeys(OUTCOMES, 0)
    failures, known = [], []
    start = time.monotonic()
    end = start + seconds if seconds else None
    cur_seed = seed
    while True:
        left = None if end is None else max(1.0, end - time.monotonic())
        cmd = [sys.executable, "-u", os.path.abspath(__file__), "worker", name, str(examples), str(cur_seed),
               str(left or 0)]
        env = dict(os.environ, PYTHONFAULTHANDLER="1", RUST_BACKTRACE="0")
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        lines = []
        last = [time.monotonic()]
        err_chunks = []

        def reader():
            for line in p.stdout:
                lines.append(line.rstrip("\n"))
                last[0] = time.monotonic()

        def err_reader():
            for line in p.stderr:
                err_chunks.append(line)
                if len(err_chunks) > 200:
                    del err_chunks[:100]

        th = threading.Thread(target=reader, daemon=True)
        te = threading.Thread(target=err_reader, daemon=True)
        th.start()
        te.start()
        hung = False
        while p.poll() is None:
            time.sleep(0.05)
            now = time.monotonic()
            if now - last[0] > hang_s or (timeout and now - start > timeout):
                hung = True
                p.kill()
                break
        p.wait()
        th.join(5)
        te.join(5)
        pending = None
        done = False
        for line in lines:
            tag, _, rest = line.partition(" ")
            if tag == "S":
                pending = rest
            elif tag == "O":
                outcome, _, detail = rest.partition(" ")
                counts[outcome] += 1
                if outcome in BAD:
                    failures.append(f"{outcome}: {pending} -> {detail}")
                elif outcome == "known":
                    known.append(f"{pending} -> {detail}")
                pending = None
            elif tag == "D":
                done = True
        if log is not None:
            log.write("".join(err_chunks[-20:]) if (pending or not done) else "")
        if pending is not None or not done:
            kind = "hang" if hung else "abort"
            counts[kind] += 1
            stderr = "".join(err_chunks)[-1500:]
            failures.append(f"{kind} (exit {p.returncode}): {pending} -> {stderr.strip()}")
            if restart and (end is None or time.monotonic() < end - 1):
                cur_seed += 7919
                continue
        break
    counts["cases"] = sum(counts[o] for o in OUTCOMES)
    counts["seconds"] = round(time.monotonic() - start, 1)
    return counts, failures, known


def main(argv):
    if argv[0] == "worker":
        name, examples, seed, seconds = argv[1], int(argv[2]), int(argv[3]), float(argv[4])
        worker(name, examples, seed, seconds or None)
        return 0
    if argv[0] == "campaign":
        import argparse

        ap = argparse.ArgumentParser(prog="fuzz_targets.py campaign")
        ap.add_argument("--minutes", type=float, default=10.0)
        ap.add_argument("--seed", type=int, default=int(time.time()) % 100000)
        ap.add_argument("--examples", type=int, default=300, help="examples per hypothesis round")
        ap.add_argument("targets", nargs="*", default=list(TARGETS))
        a = ap.parse_args(argv[1:])
        total_bad = 0
        print(f"seed {a.seed}, {a.minutes} min per target")
        header = ("target", "cases", "ok", "typed", "known", "untyped", "panics", "aborts", "hangs", "wrong",
                  "harness")
        rows = []
        for t in a.targets:
            c, fails, known = run_target(t, examples=a.examples, seed=a.seed, seconds=a.minutes * 60,
                                         restart=True)
            row = (t, c["cases"], c["ok"], c["typed"], c["known"], c["untyped"], c["panic"], c["abort"],
                   c["hang"], c["wrong"], c["harness"])
            rows.append(row)
            print(" ".join(f"{v:>10}" if i else f"{v:<14}" for i, v in enumerate(row)), flush=True)
            for f in fails[:20]:
                print("   ", f[:600])
            for k in sorted(set(k.split(" -> ")[1][:80] for k in known))[:10]:
                print("    known:", k)
            total_bad += len(fails)
        print()
        print(" ".join(f"{v:>10}" if i else f"{v:<14}" for i, v in enumerate(header)))
        for row in rows:
            print(" ".join(f"{v:>10}" if i else f"{v:<14}" for i, v in enumerate(row)))
        return 1 if total_bad else 0
    raise SystemExit("usage: fuzz_targets.py worker NAME EXAMPLES SEED SECONDS | campaign [--minutes M]")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
