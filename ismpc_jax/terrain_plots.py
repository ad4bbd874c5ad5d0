"""Drawings of a planned walk on uneven ground (Figs 8.4–8.5 closed loop): the top view with the CoM and ZMP traces,
the side view of the heights over time (the patch z_f, the terrain under the CoM, z_z, z_c − z̄_c, the swing foot).

Both take plain NumPy: a plan record (``planner.plots.plan_record``) and ``walk_record``'s dict of a walk.
"""

from __future__ import annotations

import numpy as np

from ismpc_jax.planner.checker import terrain_height
from ismpc_jax.planner.plots import top_view

__all__ = ["walk_record", "walk_top_view", "walk_side_view"]


def walk_record(records, com_height: float) -> dict:
    """A walk's per-step arrays (K, …) as NumPy from ``terrain_walk.box_records``: time [s], com (K, 3), zmp (K, 3),
    swing (K, 4), the box (8.1)'s centre z_f (K,) [m], and z̄_c = ``com_height`` [m]."""
    out = records.output
    return {"time": np.asarray(out.time, float), "com": np.asarray(out.com, float), "zmp": np.asarray(out.zmp, float),
            "swing": np.asarray(out.swing, float), "height_center": np.asarray(records.height_center, float),
            "failed": np.asarray(out.failed), "com_height": float(com_height)}


def walk_top_view(ax, plan: dict, walk: dict, settings, title: str):
    """Map heights, the footsteps, the CoM and ZMP (x, y) traces and the goal disc, seen from above."""
    image = top_view(ax, plan, settings, title, tree=False)
    ax.plot(walk["zmp"][:, 0], walk["zmp"][:, 1], color="tab:red", lw=0.8, label="ZMP")
    ax.plot(walk["com"][:, 0], walk["com"][:, 1], color="tab:blue", lw=1.2, label="CoM")
    ax.legend(loc="upper left", fontsize=7)
    return image


def walk_side_view(ax, plan: dict, walk: dict, title: str) -> None:
    """Heights over time: the patch z_f of (8.1), the terrain under the CoM (from the boxes), z_z, z_c − z̄_c and the
    swing sole."""
    t = walk["time"]
    under = terrain_height(plan["boxes"], walk["com"][:, :2])
    bottom = min(0.0, float(under.min())) - 0.02  # fill from below the lowest patch walked over (a ditch is < 0)
    ax.fill_between(t, bottom, under, color="0.85", step="mid", label="terrain under the CoM")
    ax.plot(t, walk["height_center"], color="k", lw=1.0, label="z_f (centre of (8.1))")
    ax.plot(t, walk["zmp"][:, 2], color="tab:red", lw=1.0, label="z_z")
    ax.plot(t, walk["com"][:, 2] - walk["com_height"], color="tab:blue", lw=1.2, label="z_c − z̄_c")
    ax.plot(t, walk["swing"][:, 2], color="tab:purple", lw=0.6, alpha=0.7, label="swing sole z")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("z [m]")
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax.set_title(title)
