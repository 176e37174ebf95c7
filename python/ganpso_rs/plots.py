"""Figures of the paper's results section (Figs. 5–13) and of the pose report
(``ganpso pose-report``), drawn with matplotlib (Agg).

matplotlib is an optional dependency (``pip install matplotlib`` or the ``plots`` extra);
it is imported only when a plot function is called. Every function writes one PNG and
returns its path. Lengths are drawn in mm.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

__all__ = [
    "plot_distribution",
    "plot_training",
    "plot_arm",
    "plot_motions",
    "plot_joint_path",
    "plot_latency",
    "plot_error_vs_epochs",
    "plot_pose_errors",
    "plot_first_solution",
    "plot_solution_counts",
]

PathLike = Union[str, "os.PathLike[str]"]

_COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan"]


def _plt():
    try:
        import matplotlib
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "ganpso_rs.plots needs matplotlib: pip install matplotlib  (or pip install 'ganpso_rs[plots]')"
        ) from e
    if matplotlib.get_backend().lower() != "agg":
        try:
            matplotlib.use("Agg", force=True)
        except Exception:  # pragma: no cover
            pass
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: PathLike, dpi: int = 110) -> str:
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, f".tmp-{os.getpid()}-{os.path.basename(path)}")
    fig.savefig(tmp, dpi=dpi, format="png")
    os.replace(tmp, path)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------
# the arm's geometry, from the core (robot.frames / robot.capsules)

def _arm(robot, q):
    """Joint origins (dof + 1, 3), the flange-with-tool point (3,) and the world-space
    capsules (``a``, ``b`` (S, 3), ``radius`` (S,)) of one configuration, in metres."""
    q = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1))
    frames = robot.frames(q)
    tip = (frames[-1] @ robot.tool)[:3, 3]
    return frames[:, :3, 3], tip, robot.capsules(q)


def _capsule_mesh(p0: np.ndarray, p1: np.ndarray, r: float, n: int = 14):
    """Surface (X, Y, Z) of a capsule p0→p1 of radius r (cylinder + two hemispheres)."""
    axis = p1 - p0
    L = np.linalg.norm(axis)
    w = axis / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    phi = np.linspace(0, 2 * np.pi, n)
    # profile along the axis: hemisphere at p0, cylinder, hemisphere at p1
    ang = np.linspace(-np.pi / 2, 0, n // 2)
    s = np.concatenate([r * np.sin(ang), [L * 0.5], L + r * np.sin(-ang[::-1])])
    rad = np.concatenate([r * np.cos(ang), [r], r * np.cos(-ang[::-1])])
    S, PHI = np.meshgrid(s, phi, indexing="ij")
    R = np.repeat(rad[:, None], len(phi), axis=1)
    pts = p0[None, None, :] + S[..., None] * w + R[..., None] * (np.cos(PHI)[..., None] * u + np.sin(PHI)[..., None] * v)
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _draw_arm_3d(ax, robot, q, color: str, capsules: bool = True, alpha: float = 0.35, label: Optional[str] = None):
    joints, tip, caps = _arm(robot, q)
    for i, (a, b, r) in enumerate(zip(caps["a"], caps["b"], caps["radius"])):
        seg = np.stack([a, b]) * 1e3
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color=color, lw=2.0, label=label if i == 0 else None)
        if capsules and r > 0:
            X, Y, Z = _capsule_mesh(a, b, r)
            ax.plot_surface(X * 1e3, Y * 1e3, Z * 1e3, color=color, alpha=alpha, linewidth=0, shade=True)
    if np.linalg.norm(tip - joints[-1]) > 1e-12:  # the tool is no collision body
        seg = np.stack([joints[-1], tip]) * 1e3
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color=color, lw=1.2)
    Pm = np.vstack([joints, tip[None], caps["a"], caps["b"]]) * 1e3
    ax.scatter(joints[:, 0] * 1e3, joints[:, 1] * 1e3, joints[:, 2] * 1e3, color="k", s=10, depthshade=False)
    return Pm


def _ground_3d(ax, robot):
    """The ground plane over the current x/y limits (call after the limits are set)."""
    z = getattr(robot, "ground", None)
    if z is None:
        return
    xl, yl, zl = ax.get_xlim(), ax.get_ylim(), ax.get_zlim()
    X, Y = np.meshgrid(np.array(xl), np.array(yl))
    ax.plot_surface(X, Y, np.full_like(X, z * 1e3), color="0.6", alpha=0.18, linewidth=0)
    ax.set_xlim(xl)
    ax.set_ylim(yl)
    ax.set_zlim(zl)


def _set_equal_3d(ax, pts_mm: np.ndarray, pad: float = 10.0):
    lo = np.nanmin(pts_mm, axis=0) - pad
    hi = np.nanmax(pts_mm, axis=0) + pad
    c = (lo + hi) / 2
    h = (hi - lo).max() / 2
    ax.set_xlim(c[0] - h, c[0] + h)
    ax.set_ylim(c[1] - h, c[1] + h)
    ax.set_zlim(c[2] - h, c[2] + h)
    try:
        ax.set_box_aspect((1, 1, 1))
    except Exception:  # pragma: no cover
        pass
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")


def _stadium(p0: np.ndarray, p1: np.ndarray, r: float, n: int = 24) -> np.ndarray:
    """Outline (M, 2) of a 2-D capsule p0→p1 (a stadium)."""
    d = p1 - p0
    L = np.linalg.norm(d)
    base = np.arctan2(d[1], d[0]) if L > 1e-12 else 0.0
    a1 = np.linspace(base + np.pi / 2, base + 3 * np.pi / 2, n)
    a2 = np.linspace(base - np.pi / 2, base + np.pi / 2, n)
    arc0 = p0 + r * np.stack([np.cos(a1), np.sin(a1)], 1)
    arc1 = p1 + r * np.stack([np.cos(a2), np.sin(a2)], 1)
    return np.vstack([arc0, arc1, arc0[:1]])


# ----------------------------------------------------------------------------------------
# Figs. 5 / 7: data distribution

def plot_distribution(
    path: PathLike,
    robot,
    real_q,
    generated: Union[np.ndarray, Mapping[str, np.ndarray], None] = None,
    title: str = "Data distribution: real D(x) vs generated G(z)",
    max_points: int = 4000,
    real_label: str = "real D(x)",
) -> str:
    """Real joint samples ``real_q`` (N, dof) against generated ones (an array, or a dict
    label -> array, each (M, dof)), in workspace (FK positions, 3-D and xy/xz projections)
    and in joint space (3-D of the first three joints and q1–q2 / q2–q3 projections),
    each set's centroid marked by a star (paper Figs. 5 and 7)."""
    plt = _plt()
    real_q = np.asarray(real_q, dtype=float).reshape(-1, robot.dof)
    if generated is None:
        gens: dict[str, np.ndarray] = {}
    elif isinstance(generated, Mapping):
        gens = {k: np.asarray(v, dtype=float).reshape(-1, robot.dof) for k, v in generated.items()}
    else:
        gens = {"generated G(z)": np.asarray(generated, dtype=float).reshape(-1, robot.dof)}
    rng = np.random.default_rng(0)

    def thin(a):
        a = a[~np.isnan(a).any(axis=1)]
        return a[rng.choice(len(a), max_points, replace=False)] if len(a) > max_points else a

    sets = [(real_label, thin(real_q), "0.25")] + [(k, thin(v), _COLORS[i % len(_COLORS)]) for i, (k, v) in enumerate(gens.items())]
    fig = plt.figure(figsize=(15, 9.5))
    axw = fig.add_subplot(2, 3, 1, projection="3d")
    axxy = fig.add_subplot(2, 3, 2)
    axxz = fig.add_subplot(2, 3, 3)
    axq = fig.add_subplot(2, 3, 4, projection="3d")
    axq12 = fig.add_subplot(2, 3, 5)
    axq23 = fig.add_subplot(2, 3, 6)
    dof = robot.dof
    j = [0, min(1, dof - 1), min(2, dof - 1)]
    allx = []
    for k, (label, q, color) in enumerate(sets):
        if len(q) == 0:
            continue
        x = robot.position(np.ascontiguousarray(q)) * 1e3
        allx.append(x)
        cx, cq = x.mean(0), q.mean(0)
        # the real set is drawn on top of the generated ones, finer and more transparent
        s, a, z = (2, 0.3, 3) if k == 0 else (3, 0.35, 2)
        sc = dict(s=s, alpha=a, color=color, zorder=z)
        axw.scatter(x[:, 0], x[:, 1], x[:, 2], label=label, depthshade=False, **sc)
        axxy.scatter(x[:, 0], x[:, 1], label=label, **sc)
        axxz.scatter(x[:, 0], x[:, 2], label=label, **sc)
        axq.scatter(q[:, j[0]], q[:, j[1]], q[:, j[2]], depthshade=False, **sc)
        axq12.scatter(q[:, j[0]], q[:, j[1]], **sc)
        axq23.scatter(q[:, j[1]], q[:, j[2]], **sc)
        mk = dict(marker="*", s=260, color=color, edgecolor="k", linewidth=1.0, zorder=5)
        axw.scatter([cx[0]], [cx[1]], [cx[2]], depthshade=False, **mk)
        axxy.scatter([cx[0]], [cx[1]], **mk)
        axxz.scatter([cx[0]], [cx[2]], **mk)
        axq.scatter([cq[j[0]]], [cq[j[1]]], [cq[j[2]]], depthshade=False, **mk)
        axq12.scatter([cq[j[0]]], [cq[j[1]]], label=f"centroid {label}", **mk)
        axq23.scatter([cq[j[1]]], [cq[j[2]]], **mk)
    if allx:
        _set_equal_3d(axw, np.vstack(allx), pad=5)
    axw.set_title("workspace (FK)")
    axxy.set(xlabel="x (mm)", ylabel="y (mm)", title="workspace, top view")
    axxz.set(xlabel="x (mm)", ylabel="z (mm)", title="workspace, side view")
    for ax in (axxy, axxz):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axq.set(xlabel=f"q{j[0] + 1} (rad)", ylabel=f"q{j[1] + 1} (rad)", zlabel=f"q{j[2] + 1} (rad)", title="joint space")
    axq12.set(xlabel=f"q{j[0] + 1} (rad)", ylabel=f"q{j[1] + 1} (rad)", title="joint space projection")
    axq23.set(xlabel=f"q{j[1] + 1} (rad)", ylabel=f"q{j[2] + 1} (rad)", title="joint space projection")
    for ax in (axq12, axq23):
        ax.grid(alpha=0.3)
    leg = axxy.legend(loc="upper right", fontsize=8, markerscale=4)
    for h in leg.legend_handles if hasattr(leg, "legend_handles") else leg.legendHandles:
        h.set_alpha(1)
    axq12.legend(loc="upper right", fontsize=7, markerscale=0.5)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# Figs. 6 / 9: training time and losses

def _histories(h) -> dict[str, Mapping[str, Any]]:
    if isinstance(h, Mapping) and "val_error" in h:
        return {"model": h}
    return dict(h)


def plot_training(path: PathLike, histories, title: str = "Training: time and losses") -> str:
    """Training time, D/G losses and validation error against epochs (paper Figs. 6, 9)
    for one history (``model.history``) or a dict label -> history."""
    plt = _plt()
    runs = _histories(histories)
    fig, axs = plt.subplots(1, 4, figsize=(19, 4.6))
    for i, (label, h) in enumerate(runs.items()):
        c = _COLORS[i % len(_COLORS)]
        n = len(h["val_error"])
        ep = np.arange(1, n + 1)
        if "time" in h:
            axs[0].plot(ep, np.asarray(h["time"]) / 60.0, color=c, label=label)
        axs[1].plot(ep, h["d_loss"], color=c, label=f"{label}: D loss")
        axs[2].plot(ep, h["g_loss"], color=c, label=f"{label}: G loss")
        axs[3].plot(ep, np.asarray(h["val_error"]) * 1e3, color=c, label=f"{label}: raw G (mean)")
        if "refined_error" in h:
            r = np.asarray(h["refined_error"], dtype=float) * 1e3
            if np.isfinite(r).any() and np.nanmax(r) > 0:
                axs[3].plot(ep, r, color=c, ls="--", label=f"{label}: refined W(G(z))")
    axs[0].set(xlabel="epoch", ylabel="elapsed (min)", title="training time")
    axs[1].set(xlabel="epoch", ylabel="loss", title="discriminator loss")
    axs[2].set(xlabel="epoch", ylabel="loss", title="generator loss")
    axs[3].set(xlabel="epoch", ylabel="validation error (mm)", title="validation position error")
    axs[3].set_yscale("log")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# Figs. 8 / 10: the arm

def plot_arm(
    path: PathLike,
    robot,
    q,
    target=None,
    trace=None,
    title: str = "Arm configurations",
    capsules: bool = True,
    labels: Optional[Sequence[str]] = None,
) -> str:
    """Draws the arm, with its collision capsules, for configurations ``q`` (K, dof):
    a 3-D view with the ground and, for a 3-joint arm whose links stay in one vertical
    plane (paper-arm), a side view in each configuration's own arm plane with the exact
    capsule outlines. ``target`` (3,) or (T, 3) positions are marked, ``trace`` (T, 3)
    drawn as a path (metres)."""
    plt = _plt()
    q = np.asarray(q, dtype=float).reshape(-1, robot.dof)
    q = q[~np.isnan(q).any(axis=1)]
    fig = plt.figure(figsize=(13, 6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    pts = [np.zeros((1, 3))]
    for k, qk in enumerate(q):
        c = _COLORS[k % len(_COLORS)]
        lab = labels[k] if labels is not None and k < len(labels) else f"q = [{', '.join(f'{v:+.2f}' for v in qk)}]"
        pts.append(_draw_arm_3d(ax, robot, qk, c, capsules=capsules, label=lab))
        # side view in the plane of joint 1 (exact for planar-after-q1 arms)
        joints, tip, caps = _arm(robot, qk)
        phi = qk[0] + float(np.asarray(robot.dh)[0, 0])
        side = lambda P: np.stack([P[..., 0] * np.cos(phi) + P[..., 1] * np.sin(phi), P[..., 2]], -1) * 1e3
        for a, b, r in zip(side(caps["a"]), side(caps["b"]), caps["radius"]):
            ax2.plot([a[0], b[0]], [a[1], b[1]], "-", color=c, lw=1.6)
            if capsules:
                o = _stadium(a, b, r * 1e3)
                ax2.fill(o[:, 0], o[:, 1], color=c, alpha=0.18)
                ax2.plot(o[:, 0], o[:, 1], color=c, lw=0.8)
        P2 = side(np.vstack([joints, tip[None]]))
        ax2.plot(P2[:, 0], P2[:, 1], "o", color="k", ms=3)
    if trace is not None:
        tr = np.asarray(trace, dtype=float).reshape(-1, 3) * 1e3
        ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], "k--", lw=1.2, label="path")
        pts.append(tr)
    if target is not None:
        tg = np.asarray(target, dtype=float).reshape(-1, 3) * 1e3
        ax.scatter(tg[:, 0], tg[:, 1], tg[:, 2], marker="x", color="red", s=60, depthshade=False, label="target")
        pts.append(tg)
    allp = np.vstack(pts)
    _set_equal_3d(ax, allp, pad=15)
    _ground_3d(ax, robot)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("3-D view (capsules, ground)")
    g = getattr(robot, "ground", None)
    if g is not None:
        ax2.axhspan(g * 1e3 - 30, g * 1e3, color="0.8", alpha=0.6, zorder=0)
        ax2.axhline(g * 1e3, color="0.3", lw=1)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set(xlabel="distance along the arm plane (mm)", ylabel="z (mm)", title="side view in each arm plane")
    ax2.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_motions(
    path: PathLike,
    robot,
    motions: Sequence[Mapping[str, Any]],
    n_poses: int = 6,
    title: str = "Motions along Cartesian paths",
    capsules: bool = True,
) -> str:
    """A grid of 3-D views, one per motion (paper Fig. 10). Each motion is a dict with
    ``q`` (T, dof) joint values and ``x`` (T, 3) path positions (metres), optionally
    ``label``; the arm is drawn at ``n_poses`` waypoints, the path and the reached
    end-effector trace on top."""
    plt = _plt()
    m = len(motions)
    cols = min(2, max(1, m))
    rows = int(np.ceil(m / cols)) if m else 1
    fig = plt.figure(figsize=(6.5 * cols, 5.5 * rows))
    for k, mo in enumerate(motions):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        q = np.asarray(mo["q"], dtype=float).reshape(-1, robot.dof)
        x = np.asarray(mo["x"], dtype=float).reshape(-1, 3)
        ok = ~np.isnan(q).any(axis=1)
        idx = np.flatnonzero(ok)
        pts = [x * 1e3, np.zeros((1, 3))]
        if len(idx):
            sel = idx[np.linspace(0, len(idx) - 1, min(n_poses, len(idx))).round().astype(int)]
            cmap = plt.get_cmap("viridis")
            for j, t in enumerate(sel):
                c = cmap(j / max(1, len(sel) - 1))
                pts.append(_draw_arm_3d(ax, robot, q[t], c, capsules=capsules, alpha=0.25))
            reached = robot.position(np.ascontiguousarray(q[ok])) * 1e3
            ax.plot(reached[:, 0], reached[:, 1], reached[:, 2], "-", color="red", lw=1.5, label="end effector")
        ax.plot(x[:, 0] * 1e3, x[:, 1] * 1e3, x[:, 2] * 1e3, "k--", lw=1.0, label="path")
        _set_equal_3d(ax, np.vstack(pts), pad=15)
        _ground_3d(ax, robot)
        ax.set_title(mo.get("label", f"Motion-{k + 1}"))
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# Fig. 11: joint values and velocities

def plot_joint_path(path: PathLike, q, qdot, t=None, title: str = "Joint values and velocities", switches=None) -> str:
    """Joint values ``q`` (T, dof) and joint velocities ``qdot`` (T, dof) against time
    ``t`` (T,) or the waypoint index (paper Fig. 11): one column per joint, values on
    top, velocities below. ``switches``: waypoint indices of branch switches (marked)."""
    plt = _plt()
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if qdot.ndim == 1:
        qdot = qdot[:, None]
    T, dof = q.shape
    tt = np.arange(T) if t is None else np.asarray(t, dtype=float)
    fig, axs = plt.subplots(2, dof, figsize=(4.6 * dof, 6.5), squeeze=False)
    for j in range(dof):
        c = _COLORS[j % len(_COLORS)]
        axs[0, j].plot(tt, q[:, j], color=c)
        axs[0, j].set(title=f"({chr(97 + j)}) joint {j + 1}", ylabel="θ (rad)")
        axs[1, j].plot(tt, qdot[:, j], color=c)
        axs[1, j].set(title=f"({chr(97 + dof + j)}) joint {j + 1} velocity", ylabel="θ̇ (rad/s)", xlabel="time (s)" if t is not None else "waypoint")
        for ax in axs[:, j]:
            ax.grid(alpha=0.3)
            for s in switches or []:
                ax.axvline(tt[min(int(s), T - 1)], color="red", lw=0.8, ls=":")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# Fig. 12: latency

def plot_latency(path: PathLike, samples: Mapping[str, Sequence[float]], paper_ms: Optional[tuple[float, float]] = (0.0270, 0.0284), title: str = "Single-target latency") -> str:
    """Latency samples in µs (dict label -> samples) as box plots (log scale) beside bars
    of their medians; the paper's single-prediction range (``paper_ms``, ms) is shaded."""
    plt = _plt()
    labels = list(samples)
    data = [np.asarray(samples[k], dtype=float) for k in labels]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, max(3.5, 0.45 * len(labels) + 2)))
    try:  # matplotlib >= 3.10
        a1.boxplot(data, orientation="horizontal", showfliers=True, flierprops=dict(markersize=2))
    except TypeError:
        a1.boxplot(data, vert=False, showfliers=True, flierprops=dict(markersize=2))
    a1.set_yticks(np.arange(1, len(labels) + 1))
    a1.set_yticklabels(labels, fontsize=8)
    a1.set_xscale("log")
    a1.set(xlabel="latency (µs)", title="distribution")
    med = [float(np.median(d)) if len(d) else np.nan for d in data]
    y = np.arange(len(labels))
    a2.barh(y, med, color=[_COLORS[i % len(_COLORS)] for i in range(len(labels))])
    for yi, m in zip(y, med):
        a2.text(m, yi, f" {m:.1f} µs", va="center", fontsize=8)
    a2.set_yticks(y)
    a2.set_yticklabels(labels, fontsize=8)
    a2.set_xscale("log")
    a2.set(xlabel="median latency (µs)", title="median")
    if paper_ms is not None:
        for ax in (a1, a2):
            ax.axvspan(paper_ms[0] * 1e3, paper_ms[1] * 1e3, color="red", alpha=0.25, label="paper: G prediction 27.0–28.4 µs")
        a2.legend(fontsize=7, loc="lower right")
    for ax in (a1, a2):
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# Fig. 13: error vs epochs

def plot_error_vs_epochs(
    path: PathLike,
    histories,
    key: str = "val_error",
    title: str = "Validation error of G against training epochs",
    marks: Optional[Mapping[str, Sequence[tuple[float, float]]]] = None,
    reach: Optional[float] = None,
    x_axis: str = "epoch",
) -> str:
    """Validation error (mm, log y) of several runs (dict label -> history) against epochs
    (paper Fig. 13), or against training time with ``x_axis="time"`` (minutes). ``marks``:
    label -> [(epoch or minutes, error_m)] points drawn on top (e.g. test errors of the
    final models). With ``reach`` a right axis shows the error in % of it."""
    if x_axis not in ("epoch", "time"):
        raise ValueError(f'x_axis must be "epoch" or "time", got {x_axis!r}')
    plt = _plt()
    runs = _histories(histories)
    fig, ax = plt.subplots(figsize=(9, 5.5))
    for i, (label, h) in enumerate(runs.items()):
        c = _COLORS[i % len(_COLORS)]
        e = np.asarray(h[key], dtype=float) * 1e3
        ep = np.arange(1, len(e) + 1) if x_axis == "epoch" else np.asarray(h["time"], dtype=float) / 60.0
        ax.plot(ep, e, color=c, lw=1.2, label=label)
        if marks and label in marks:
            pe = np.array(marks[label], dtype=float).reshape(-1, 2)
            ax.scatter(pe[:, 0], pe[:, 1] * 1e3, color=c, edgecolor="k", zorder=5, s=40)
    ax.set_yscale("log")
    ax.set(xlabel="epoch" if x_axis == "epoch" else "training time (min)", ylabel="position error (mm)", title=title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if reach:
        sec = ax.secondary_yaxis("right", functions=(lambda mm: mm / (reach * 1e3) * 100, lambda p: p * reach * 1e3 / 100))
        sec.set_ylabel("% of reach")
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------------------
# the pose report (``ganpso pose-report``)

def _log_bins(v: np.ndarray, n: int = 40) -> np.ndarray:
    v = v[np.isfinite(v) & (v > 0)]
    lo, hi = (float(v.min()), float(v.max())) if len(v) else (1e-3, 1.0)
    if hi <= lo:
        hi = lo * 10
    return np.geomspace(lo, hi, n + 1)


def plot_pose_errors(
    path: PathLike,
    position_mm,
    rotation_deg,
    anchors: Optional[Mapping[str, tuple[float, float]]] = None,
    title: str = "Raw generator error over the evaluated poses",
) -> str:
    """Histograms (log x) of the raw generator's per-sample position error (mm) and rotation
    error (deg; a pose model's samples: one per code of each pose), medians marked; ``anchors``: label -> (mm, deg) published values, drawn as
    dashed lines (cited, not measured)."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(13, 4.6))
    for ax, v, unit, k in ((axs[0], position_mm, "mm", 0), (axs[1], rotation_deg, "deg", 1)):
        v = np.asarray(v, dtype=float).ravel()
        fin = v[np.isfinite(v)]
        pts = np.concatenate([fin, [a[k] for a in (anchors or {}).values()]])
        ax.hist(np.clip(fin, 1e-9, None), bins=_log_bins(pts), color=_COLORS[k], alpha=0.8, label=f"ours, raw ({len(fin)} samples)")
        if len(fin):
            med = float(np.median(fin))
            ax.axvline(med, color="k", lw=1.4, label=f"ours, median {med:.2f} {unit}")
        for i, (label, a) in enumerate((anchors or {}).items()):
            ax.axvline(a[k], color=_COLORS[(i + 2) % len(_COLORS)], lw=1.4, ls="--", label=f"{label}: {a[k]:g} {unit} (published)")
        ax.set_xscale("log")
        ax.set(xlabel=f"{'position' if k == 0 else 'rotation'} error ({unit})", ylabel="samples",
               title="position error" if k == 0 else "rotation error")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_first_solution(
    path: PathLike,
    samples_us: Mapping[str, Sequence[float]],
    anchor: Optional[tuple[str, float]] = None,
    title: str = "Time to the first solution of one pose",
) -> str:
    """Per-pose times to the first valid solution (µs; dict label -> samples, NaN = not
    solved) as box plots and empirical CDFs (log x). ``anchor``: (label, µs) of a published
    value, drawn dashed (cited, not measured)."""
    plt = _plt()
    labels = list(samples_us)
    data = [np.asarray(samples_us[k], dtype=float) for k in labels]
    fin = [d[np.isfinite(d)] for d in data]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.6))
    try:  # matplotlib >= 3.10
        a1.boxplot(fin, orientation="horizontal", showfliers=True, flierprops=dict(markersize=2))
    except TypeError:
        a1.boxplot(fin, vert=False, showfliers=True, flierprops=dict(markersize=2))
    a1.set_yticks(np.arange(1, len(labels) + 1))
    a1.set_yticklabels(labels, fontsize=8)
    a1.set(xlabel="time to the first solution (µs)", title="distribution")
    for i, (label, d) in enumerate(zip(labels, fin)):
        if len(d):
            x = np.sort(d)
            y = np.arange(1, len(x) + 1) / len(data[i])  # unsolved poses keep the CDF below 1
            a2.step(x, y, where="post", color=_COLORS[i % len(_COLORS)],
                    label=f"{label}: median {np.median(d):.0f} µs, p99 {np.percentile(d, 99):.0f} µs")
    a2.set(xlabel="time to the first solution (µs)", ylabel="share of poses solved", title="CDF", ylim=(0, 1.02))
    for ax in (a1, a2):
        ax.set_xscale("log")
        ax.grid(alpha=0.3, which="both", axis="x")
        if anchor is not None:
            ax.axvline(anchor[1], color="red", ls="--", lw=1.2, label=f"{anchor[0]} (published)")
    a2.grid(alpha=0.3, axis="y")
    a2.legend(fontsize=7, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_solution_counts(
    path: PathLike,
    counts: Mapping[str, Sequence[int]],
    asked: int,
    title: str = "Distinct valid solutions per pose",
) -> str:
    """Histogram of the distinct valid solutions per pose (0..``asked``), one bar group per
    seeding (dict label -> per-pose counts)."""
    plt = _plt()
    labels = list(counts)
    fig, ax = plt.subplots(figsize=(9, 4.6))
    k = np.arange(asked + 1)
    w = 0.8 / max(1, len(labels))
    for i, label in enumerate(labels):
        c = np.asarray(counts[label], dtype=int).ravel()
        h = np.bincount(np.clip(c, 0, asked), minlength=asked + 1)
        ax.bar(k + (i - (len(labels) - 1) / 2) * w, h, width=w, color=_COLORS[i % len(_COLORS)],
               label=f"{label}: mean {c.mean() if len(c) else float('nan'):.2f} of {asked}")
    ax.set_xticks(k)
    ax.set(xlabel=f"distinct valid solutions (of {asked} asked)", ylabel="poses", title=title)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
