"""Figures of an MJX rollout in the thesis colours (magenta left foot, cyan right foot, black ZMP, red CoM).

Input: the flat dict of ``rollout.to_numpy`` (``record_*`` arrays and the summary). Matplotlib ``Figure``
objects on the Agg canvas: no pyplot state, nothing to close.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

__all__ = ["COLORS", "top_view", "time_series", "push_map", "save"]

COLORS = {"left": "#d62ad0", "right": "#17becf", "zmp": "black", "ideal": "#2ca02c", "com": "red", "fall": "0.4"}


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).reshape(rows, cols)


def save(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def _footsteps(traj: Mapping[str, np.ndarray]) -> list[tuple[np.ndarray, float]]:
    """Distinct support footsteps (pose, side) of the run, in order."""
    poses, sides = traj["record_support"], traj["record_support_side"]
    out: list[tuple[np.ndarray, float]] = []
    for pose, side in zip(poses, sides):
        if side != 0 and (not out or np.any(np.abs(out[-1][0] - pose) > 1e-9)):
            out.append((pose, float(side)))
    return out


def _fall(traj: Mapping[str, np.ndarray]) -> float | None:
    t = float(np.asarray(traj.get("fall_time", -1.0)))
    return t if t >= 0 else None


def top_view(traj: Mapping[str, np.ndarray], foot_length: float, foot_width: float, ax=None, title: str | None = None):
    """Footsteps, measured and nominal ZMP, measured CoM and p_c* in the xy plane."""
    fig = None
    if ax is None:
        fig, axes = _figure(1, 1, (9, 4))
        ax = axes[0, 0]
    valid = traj["record_valid"].astype(bool)
    for pose, side in _footsteps(traj):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        corner = pose[:2] - np.array([[c, -s], [s, c]]) @ np.array([foot_length, foot_width]) / 2
        ax.add_patch(Rectangle(tuple(corner), foot_length, foot_width, angle=np.degrees(pose[2]), fill=False, lw=1.2,
                               ec=COLORS["left" if side > 0 else "right"]))
    zmp, zref = traj["record_zmp"][valid], traj["record_zmp_reference"]
    com, cref = traj["record_com"][valid], traj["record_com_reference"]
    ax.plot(zmp[:, 0], zmp[:, 1], color=COLORS["zmp"], lw=0.6, alpha=0.6, label="measured ZMP")
    ax.plot(zref[:, 0], zref[:, 1], color=COLORS["zmp"], lw=1.2, ls="--", label="nominal ZMP")
    ax.plot(com[:, 0], com[:, 1], color=COLORS["com"], lw=1.2, label="measured CoM")
    ax.plot(cref[:, 0], cref[:, 1], color=COLORS["com"], lw=1.0, ls="--", label="p_c*")
    fall = _fall(traj)
    if fall is not None and valid.any():
        ax.plot(*com[-1, :2], "x", color=COLORS["fall"], ms=10, mew=2, label=f"fall at {fall:.2f} s")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=7, ncols=3)
    if title:
        ax.set_title(title)
    return fig if fig is not None else ax


def time_series(traj: Mapping[str, np.ndarray], title: str | None = None) -> Figure:
    """x and y of ZMP (measured, ideal multibody, nominal, the MPC's box) and CoM (measured, p_c*), sole forces, tilt."""
    fig, axes = _figure(4, 1, (10, 10))
    t, valid = traj["record_time"], traj["record_valid"].astype(bool)
    lo = traj["record_box_center"] - traj["record_box_half"]
    hi = traj["record_box_center"] + traj["record_box_half"]
    for k, name in enumerate("xy"):
        ax = axes[k, 0]
        ax.fill_between(t, lo[:, k], hi[:, k], color="0.85", step="post", label="ZMP box (frame-aligned)")
        ax.plot(t[valid], traj["record_zmp"][valid, k], color=COLORS["zmp"], lw=0.6, label="measured ZMP")
        if "record_ideal_zmp" in traj and np.any(traj["record_ideal_zmp"]):
            ax.plot(t[valid], traj["record_ideal_zmp"][valid, k], color=COLORS["ideal"], lw=0.9,
                    label="ideal multibody ZMP of the commanded motion")
        ax.plot(t, traj["record_zmp_reference"][:, k], color=COLORS["zmp"], lw=1.2, ls="--", label="nominal ZMP")
        ax.plot(t[valid], traj["record_com"][valid, k], color=COLORS["com"], lw=1.2, label="measured CoM")
        ax.plot(t, traj["record_com_reference"][:, k], color=COLORS["com"], lw=1.0, ls="--", label="p_c*")
        ax.set_ylabel(f"{name} [m]")
    axes[0, 0].legend(loc="upper left", fontsize=7, ncols=3)
    force = traj["record_foot_force"]
    axes[2, 0].plot(t, force[:, 0], color=COLORS["left"], label="left sole")
    axes[2, 0].plot(t, force[:, 1], color=COLORS["right"], label="right sole")
    axes[2, 0].set_ylabel("normal force [N]")
    axes[2, 0].legend(loc="upper left", fontsize=7)
    axes[3, 0].plot(t, traj["record_tilt"], color="k", label="torso tilt [rad]")
    axes[3, 0].plot(t, traj["record_zmp_margin"], color="0.5", lw=0.8, label="ZMP margin to the polygon [m] (> 0 outside)")
    axes[3, 0].axhline(0.0, color="0.7", lw=0.5)
    axes[3, 0].legend(loc="upper left", fontsize=7)
    axes[3, 0].set_xlabel("t [s]")
    fall = _fall(traj)
    for ax in axes[:, 0]:
        if fall is not None:
            ax.axvline(fall, color=COLORS["fall"], ls=":", lw=1.5)
    if title:
        fig.suptitle(title)
    return fig


def push_map(directions: np.ndarray, phases: np.ndarray, largest: Mapping[str, np.ndarray], unit: str = "N s") -> Figure:
    """Polar plot of the largest survivable push (radius) against its direction, one curve per (scheme, phase).

    ``largest[scheme]`` has shape (len(phases), len(directions)).
    """
    fig = Figure(figsize=(6.5, 6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="polar")
    styles = ["-", "--", ":", "-."]
    closed = np.r_[directions, directions[:1]]
    for s, (scheme, values) in enumerate(largest.items()):
        for p, phase in enumerate(phases):
            v = np.asarray(values)[p]
            ax.plot(closed, np.r_[v, v[:1]], ls=styles[s % len(styles)], marker="o", ms=3,
                    color=f"C{p}", label=f"{scheme}, phase {phase:.2f}")
    ax.set_title(f"largest survivable push impulse [{unit}] against direction")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=7)
    return fig


def summary_text(summary: Mapping[str, Any]) -> str:
    """Plain-text summary of a rollout's ``Summary`` fields."""
    rows = []
    for key, value in summary.items():
        arr = np.asarray(value)
        rows.append(f"{key:26s} {np.array2string(arr, precision=4) if arr.ndim else (bool(arr) if arr.dtype == bool else f'{float(arr):.6g}')}")
    return "\n".join(rows)
