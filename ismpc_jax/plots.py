"""Matplotlib figures in one style: the thesis colours (magenta left foot, cyan right foot, black ZMP, red CoM).

Every function takes NumPy data (the dict of ``ismpc.to_numpy``, or plain arrays), so nothing here
imports JAX. Figures are built as ``matplotlib.figure.Figure`` objects with the Agg canvas: no
pyplot state, no display, nothing to close. Pass ``ax=`` (or ``axes=``) to draw into an existing
figure; otherwise a new one is made. ``save(fig, path)`` writes a PNG.

The configuration argument ``cfg`` is only read for sizes (``cfg.robot.foot_length``,
``foot_width``, ``zmp_box_x``, ``zmp_box_y``, ``cfg.gait.*``); a ``config.Config`` or the nested
dict of ``config.to_dict`` both work.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

__all__ = [
    "COLORS",
    "footstep_list",
    "constraint_boxes",
    "draw_footsteps",
    "draw_boxes",
    "new_figure",
    "top_view",
    "time_series",
    "zmp_bounds_xy",
    "gait_figure",
    "footstep_plan",
    "feasibility",
    "mark_failure",
    "save",
]

COLORS = {
    "left": "magenta",
    "right": "cyan",
    "midpoint": "0.4",  # the initial double-support box around both feet
    "zmp": "black",
    "com": "red",
    "bounds": "magenta",  # ZMP constraint in the time series and in Fig. 5.7
    "region": "black",  # feasibility region (dashed)
    "unstable": "tab:blue",  # x_u
    "template": "black",  # template model (5.2) path
    "failure": "0.3",
}
FOOT_GID = "footstep"  # gid of every footstep rectangle (tests count them)
BOX_GID = "zmp_box"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def _get(cfg: Any, section: str, key: str) -> float:
    sec = cfg[section] if isinstance(cfg, Mapping) else getattr(cfg, section)
    value = sec[key] if isinstance(sec, Mapping) else getattr(sec, key)
    return float(np.asarray(value))


def _side_color(side: float) -> str:
    if side > 0:
        return COLORS["left"]
    if side < 0:
        return COLORS["right"]
    return COLORS["midpoint"]


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _rectangle(center: np.ndarray, theta: float, length: float, width: float, **kw) -> Rectangle:
    """A rectangle of size length × width centred at ``center`` and rotated by θ (about its centre)."""
    corner = np.asarray(center, float)[:2] - _rot(theta) @ np.array([length / 2, width / 2])
    return Rectangle(tuple(corner), length, width, angle=float(np.degrees(theta)), **kw)


def _runs(values: np.ndarray, tol: float = 1e-7) -> list[tuple[int, int]]:
    """(start, stop) index ranges over which the rows of ``values`` stay constant."""
    values = np.asarray(values, float).reshape(len(values), -1)
    if len(values) == 0:
        return []
    change = np.any(np.abs(np.diff(values, axis=0)) > tol, axis=1)
    starts = np.concatenate([[0], np.nonzero(change)[0] + 1])
    stops = np.concatenate([starts[1:], [len(values)]])
    return list(zip(starts.tolist(), stops.tolist()))


def new_figure(rows: int = 1, cols: int = 1, size: tuple[float, float] | None = None, **kw) -> tuple[Figure, np.ndarray]:
    """A Figure on the Agg canvas and its axes array (rows, cols)."""
    size = size or (5.0 * cols, 3.6 * rows)
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def save(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write the figure (PNG by the suffix) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def failure_time(traj: Mapping[str, np.ndarray]) -> float | None:
    """Time [s] of the first failed MPC step of a trajectory dict, or None if it stayed feasible."""
    k = int(np.asarray(traj.get("failed_step", -1)))
    if k < 0:
        return None
    return float(np.asarray(traj["time"])[k])


def _time_span(t: np.ndarray, n: int) -> tuple[float, float]:
    """Nominal time span of a run: after a failure the state (and its time) is frozen, so extrapolate."""
    if len(t) == 0:
        return 0.0, 1.0
    dt = float(np.median(np.diff(t[:n]))) if n > 1 else 0.0
    end = float(t[0] + dt * (len(t) - 1)) if dt > 0 else float(t[-1])
    return float(t[0]), max(end, float(t[0]) + 1e-9)


def _valid_steps(traj: Mapping[str, np.ndarray]) -> int:
    """Steps to draw: all of them, or up to and including the failing one."""
    k = int(np.asarray(traj.get("failed_step", -1)))
    return len(np.asarray(traj["time"])) if k < 0 else k + 1


# --------------------------------------------------------------------------------------
# footsteps and boxes from a trajectory
# --------------------------------------------------------------------------------------
def footstep_list(traj: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The feet the robot stood on during a run: poses (N, 3) (x, y, θ) and sides (N,) (+1 left, −1 right).

    The two initial feet come first (the foot that swings first, then the first support foot, read
    from the swing foot and from p_1 while p_0 is the initial midpoint), then every new support in
    order. A support that recurs later (e.g. Sim. 4 stepping back onto the same footprints) is listed
    again: one entry per step.
    """
    support = np.asarray(traj["support"], float)
    side = np.asarray(traj["support_side"], float)
    poses: list[np.ndarray] = []
    sides: list[float] = []
    if len(side) and side[0] == 0:
        origin = np.asarray(traj["swing"], float)[0][[0, 1, 3]]
        first = np.asarray(traj["next_footstep"], float)[0]
        nonzero = side[side != 0]
        if nonzero.size:
            s1 = float(nonzero[0])
        else:  # still in the initial double support: the side of p_1 from the geometry
            local = _rot(origin[2]).T @ (first[:2] - origin[:2])
            s1 = 1.0 if local[1] > 0 else -1.0
        poses += [origin, first]
        sides += [-s1, s1]
    skip_first = len(poses) == 2  # the first support foot is already listed as an initial foot
    for start, _ in _runs(np.column_stack([support, side])):
        if side[start] == 0:
            continue
        if skip_first:
            skip_first = False
            if sides[1] == side[start] and np.allclose(poses[1], support[start], atol=1e-6):
                continue
        poses.append(support[start])
        sides.append(float(side[start]))
    return np.asarray(poses).reshape(-1, 3), np.asarray(sides)


def constraint_boxes(traj: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The distinct ZMP admissible regions of single support (and the initial double support) in a run.

    Returns centres (N, 2), angles (N,), half sizes (N, 2) and sides (N,). Boxes that slide during
    double support (5.12) change every sample and are left out.
    """
    c = np.asarray(traj["box_center"], float)
    a = np.asarray(traj["box_angle"], float)
    h = np.asarray(traj["box_half"], float)
    side = np.asarray(traj["support_side"], float)
    out = []
    for start, stop in _runs(np.column_stack([c, a, h])):
        if stop - start >= 2:
            out.append((c[start], a[start], h[start], side[start]))
    if not out:
        return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0)
    cs, as_, hs, ss = zip(*out)
    return np.asarray(cs), np.asarray(as_), np.asarray(hs), np.asarray(ss)


def draw_footsteps(ax, poses: np.ndarray, sides: np.ndarray, length: float, width: float, *, fill: bool = True,
                   alpha: float = 0.25, lw: float = 1.0) -> list[Rectangle]:
    """Footsteps as rectangles of the sole size, rotated by θ: magenta left, cyan right. Returns the patches."""
    patches = []
    for pose, side in zip(np.asarray(poses, float), np.asarray(sides, float)):
        color = _side_color(side)
        rect = _rectangle(pose[:2], pose[2], length, width, facecolor=color if fill else "none", edgecolor=color,
                          alpha=None, lw=lw, gid=FOOT_GID)
        if fill:
            rect.set_facecolor((*_rgba(color)[:3], alpha))
        ax.add_patch(rect)
        patches.append(rect)
    return patches


def _rgba(color: str) -> tuple[float, float, float, float]:
    from matplotlib.colors import to_rgba

    return to_rgba(color)


def draw_boxes(ax, centres: np.ndarray, angles: np.ndarray, halves: np.ndarray, sides: np.ndarray, *, lw: float = 1.0,
               ls: str = "-") -> list[Rectangle]:
    """ZMP admissible regions (5.10) as outlines, in the colour of the support foot."""
    patches = []
    for c, a, h, s in zip(centres, angles, halves, sides):
        rect = _rectangle(c, a, 2 * h[0], 2 * h[1], facecolor="none", edgecolor=_side_color(s), lw=lw, ls=ls,
                          gid=BOX_GID)
        ax.add_patch(rect)
        patches.append(rect)
    return patches


def mark_failure(ax, t_fail: float | None, label: bool = True) -> None:
    """Vertical line at the time the QP became infeasible (nothing if None)."""
    if t_fail is None:
        return
    ax.axvline(t_fail, color=COLORS["failure"], ls="-.", lw=1.2)
    if label:
        lo, hi = ax.get_xlim()
        right = t_fail > (lo + hi) / 2  # put the text on the side with room
        ax.annotate(f"infeasible at t = {t_fail:.2f} s", xy=(t_fail, 0.0), xycoords=("data", "axes fraction"),
                    xytext=(-4 if right else 4, 5), textcoords="offset points", fontsize=8, color=COLORS["failure"],
                    ha="right" if right else "left")


def _limits(points: np.ndarray, margin: float) -> tuple[tuple[float, float], tuple[float, float]]:
    points = np.asarray(points, float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


# --------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------
def top_view(traj: Mapping[str, np.ndarray], cfg: Any, ax=None, *, boxes: bool = False, title: str | None = None,
             legend: bool = True, unique: bool = True):
    """Top view of a run: footsteps (rotated sole rectangles, magenta left / cyan right), ZMP black, CoM red.

    Args:
        traj: ``ismpc.to_numpy`` dict.
        boxes: also outline the ZMP admissible regions of single support and the initial double support
            (the "given footstep sequence" of Figs 5.8-5.12).
        unique: draw a footprint stepped on several times (Sim. 4) once.
    The view is framed on the footsteps and the ZMP: a diverging CoM leaves the frame, and a note
    says when. A failure is marked at the ZMP where it happened.
    Returns the axes.
    """
    if ax is None:
        _, axes = new_figure(size=(7.0, 4.0))
        ax = axes[0, 0]
    poses, sides = footstep_list(traj)
    if unique and len(poses):
        keys = np.round(np.column_stack([poses, sides]), 9)
        _, first = np.unique(keys, axis=0, return_index=True)
        poses, sides = poses[np.sort(first)], sides[np.sort(first)]
    length, width = _get(cfg, "robot", "foot_length"), _get(cfg, "robot", "foot_width")
    draw_footsteps(ax, poses, sides, length, width)
    pts = [poses[:, :2]] if len(poses) else []
    if boxes:
        c, a, h, s = constraint_boxes(traj)
        draw_boxes(ax, c, a, h, s)
        pts += [c - h, c + h]
    zmp = np.asarray(traj["zmp"], float)[:, :2]  # a 3-D run's (K, 3): its top view is x, y
    com = np.asarray(traj["com"], float)[:, :2]
    ok = np.zeros(len(zmp), bool)
    ok[:_valid_steps(traj)] = True  # up to and including the failing step; the frozen rest is not drawn
    ax.plot(zmp[ok, 0], zmp[ok, 1], color=COLORS["zmp"], lw=1.2, label="ZMP")
    ax.plot(com[ok, 0], com[ok, 1], color=COLORS["com"], lw=1.2, label="CoM")
    t_fail = failure_time(traj)
    if t_fail is not None:
        k = _valid_steps(traj) - 1
        ax.plot(zmp[k, 0], zmp[k, 1], marker="X", ms=9, color=COLORS["failure"], ls="none",
                label=f"infeasible at t = {t_fail:.2f} s")
        ax.annotate(f"infeasible at t = {t_fail:.2f} s", xy=(zmp[k, 0], zmp[k, 1]), xytext=(6, -14),
                    textcoords="offset points", fontsize=8, color=COLORS["failure"])
    pts.append(zmp[ok])
    xlim, ylim = _limits(np.concatenate(pts), margin=max(length, width))
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    outside = (com[ok, 0] < xlim[0]) | (com[ok, 0] > xlim[1]) | (com[ok, 1] < ylim[0]) | (com[ok, 1] > ylim[1])
    if np.any(outside):
        k = int(np.argmax(outside))
        ax.annotate(f"CoM leaves the view at t = {float(traj['time'][ok][k]):.2f} s", xy=(0.02, 0.04),
                    xycoords="axes fraction", fontsize=8, color=COLORS["com"])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=10)
    if legend:
        handles = [Line2D([], [], color=COLORS["zmp"], label="ZMP"), Line2D([], [], color=COLORS["com"], label="CoM"),
                   Rectangle((0, 0), 1, 1, facecolor=(*_rgba(COLORS["left"])[:3], 0.25), edgecolor=COLORS["left"], label="left"),
                   Rectangle((0, 0), 1, 1, facecolor=(*_rgba(COLORS["right"])[:3], 0.25), edgecolor=COLORS["right"], label="right")]
        ax.legend(handles=handles, fontsize=7, loc="upper left", ncols=2)
    return ax


def zmp_bounds_xy(traj: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World-frame x and y bounds (K, 2) of the ZMP box at each step: centre ∓ the extent of the rotated box.

    For a box at angle θ with half sizes (h_x, h_y) the extent along x is |cos θ| h_x + |sin θ| h_y (and
    |sin θ| h_x + |cos θ| h_y along y): exact for θ = 0 (Assumption 4, all of Ch. 5's simulations); for a
    rotated box it is the axis-aligned box around it, an outer bound of the constraint (5.10).
    Returns (lower, upper), columns x and y.
    """
    c = np.asarray(traj["box_center"], float)
    a = np.asarray(traj["box_angle"], float)
    h = np.asarray(traj["box_half"], float)
    ca, sa = np.abs(np.cos(a)), np.abs(np.sin(a))
    ext = np.stack([ca * h[:, 0] + sa * h[:, 1], sa * h[:, 0] + ca * h[:, 1]], axis=-1)
    return c - ext, c + ext


def time_series(traj: Mapping[str, np.ndarray], cfg: Any = None, axes=None, *, title: str | None = None,
                legend: bool = True, clip: float | None = 0.25):
    """x(t) and y(t) of the ZMP (black) and CoM (red) against the ZMP constraint bounds (magenta).

    The bounds come from ``box_center``/``box_half``/``box_angle`` (see ``zmp_bounds_xy``: exact for
    axis-aligned boxes, the bounding extent of a rotated one, stated in the legend then). A failure
    is marked with a vertical line; samples after it (the frozen state) are not drawn.

    Args:
        axes: two axes (x, y); default a new figure with two rows.
        clip: the y-range is the bounds' range plus this margin [m], so that a diverging CoM runs off
            the plot instead of flattening everything (None: autoscale).
    Returns the figure.
    """
    if axes is None:
        fig, grid = new_figure(2, 1, size=(7.0, 4.6), sharex=True)
        axes = grid[:, 0]
    t = np.asarray(traj["time"], float)
    zmp = np.asarray(traj["zmp"], float)
    com = np.asarray(traj["com"], float)[:, :2]
    lo, hi = zmp_bounds_xy(traj)
    t_fail = failure_time(traj)
    n = _valid_steps(traj)
    rotated = np.any(np.abs(np.sin(np.asarray(traj["box_angle"], float))) > 1e-9)
    bound_label = "ZMP bounds" + (" (extent of the rotated box)" if rotated else "")
    for i, (ax, name) in enumerate(zip(axes, ("x", "y"))):
        ax.plot(t[:n], lo[:n, i], color=COLORS["bounds"], lw=1.0, label=bound_label)
        ax.plot(t[:n], hi[:n, i], color=COLORS["bounds"], lw=1.0)
        ax.plot(t[:n], zmp[:n, i], color=COLORS["zmp"], lw=1.2, label="ZMP")
        ax.plot(t[:n], com[:n, i], color=COLORS["com"], lw=1.2, label="CoM")
        if clip is not None and n:
            ax.set_ylim(float(np.min(lo[:n, i])) - clip, float(np.max(hi[:n, i])) + clip)
        ax.set_ylabel(f"{name} [m]")
        ax.set_xlim(*_time_span(t, n))
        mark_failure(ax, t_fail, label=(i == 0))
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title, fontsize=10)
    if legend:
        axes[0].legend(fontsize=7, loc="upper left", ncols=3)
    return axes[0].figure


def gait_figure(runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], cfg: Any, *, boxes: bool = True) -> Figure:
    """One row per run: top view (footsteps, ZMP boxes, ZMP, CoM), x(t) and y(t) against the bounds.

    This is the layout of Figs 5.8-5.12 (one scheme or tail per row). ``cfg`` gives the foot size
    (one config, or a sequence with one per run).
    """
    cfgs = list(cfg) if isinstance(cfg, (list, tuple)) else [cfg] * len(runs)
    fig, axes = new_figure(len(runs), 3, size=(17.0, 3.2 * len(runs)), width_ratios=[1.6, 1.0, 1.0])
    for row, ((title, traj), c) in enumerate(zip(runs, cfgs)):
        top_view(traj, c, ax=axes[row, 0], boxes=boxes, title=title, legend=(row == 0))
        time_series(traj, c, axes=[axes[row, 1], axes[row, 2]], legend=(row == 0))
        axes[row, 1].set_title(f"{title}: x(t)", fontsize=10)
        axes[row, 2].set_title(f"{title}: y(t)", fontsize=10)
        axes[row, 1].set_xlabel("t [s]")
    return fig


def footstep_plan(poses: np.ndarray, sides: np.ndarray, cfg: Any, template: np.ndarray | None = None, ax=None, *,
                  title: str | None = None):
    """A footstep plan (Fig. 5.5): sole rectangles (magenta left, cyan right) and the template path (5.2) in black.

    Args:
        poses: (N, 3) footstep poses (x, y, θ); sides (N,) +1 left, −1 right.
        template: (M, ≥2) path of the template model under the reference velocities.
    Returns the axes.
    """
    if ax is None:
        _, axes = new_figure(size=(7.0, 5.0))
        ax = axes[0, 0]
    length, width = _get(cfg, "robot", "foot_length"), _get(cfg, "robot", "foot_width")
    draw_footsteps(ax, poses, sides, length, width)
    pts = [np.asarray(poses, float)[:, :2]]
    if template is not None:
        template = np.asarray(template, float)
        ax.plot(template[:, 0], template[:, 1], color=COLORS["template"], lw=1.2, label="template (5.2)")
        pts.append(template[:, :2])
    xlim, ylim = _limits(np.concatenate(pts), margin=max(length, width))
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def feasibility(time: np.ndarray, zmp_lo: np.ndarray, zmp_hi: np.ndarray, region_lo: np.ndarray, region_hi: np.ndarray,
                unstable: np.ndarray | None = None, ax=None, *, zmp: np.ndarray | None = None, title: str | None = None,
                axis: str = "x", legend: bool = True):
    """Feasibility region along a run (Fig. 5.7): ZMP bounds magenta solid, region of Prop. 4 black dashed, x_u blue.

    Args:
        time: (K,) [s]; zmp_lo, zmp_hi: (K,) ZMP constraint at t_k; region_lo, region_hi: (K,) x_u^{k,m}, x_u^{k,M};
        unstable: (K,) the closed loop's x_u (optional); zmp: (K,) the closed loop's ZMP (optional, black).
    Returns the axes.
    """
    if ax is None:
        _, axes = new_figure(size=(7.0, 3.4))
        ax = axes[0, 0]
    ax.plot(time, zmp_lo, color=COLORS["bounds"], lw=1.2, label="ZMP constraint")
    ax.plot(time, zmp_hi, color=COLORS["bounds"], lw=1.2)
    ax.plot(time, region_lo, color=COLORS["region"], ls="--", lw=1.2, label="feasibility region")
    ax.plot(time, region_hi, color=COLORS["region"], ls="--", lw=1.2)
    if unstable is not None:
        ax.plot(time, unstable, color=COLORS["unstable"], lw=1.0, label=f"${axis}_u$ (closed loop)")
    if zmp is not None:
        ax.plot(time, zmp, color=COLORS["zmp"], lw=0.8, alpha=0.6, label="ZMP")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{axis} [m]")
    ax.set_xlim(float(time[0]), float(time[-1]))
    if title:
        ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(fontsize=7, loc="upper left")
    return ax
