"""Drawings of a footstep plan (Figs 8.4–8.5): the top view with the exploration tree, the side view with the swings."""

from __future__ import annotations

import dataclasses

import numpy as np

from ismpc_jax.planner.swing import swing_trajectory

__all__ = ["FOOT_COLOURS", "plan_record", "sole_corners", "top_view", "side_view"]

FOOT_COLOURS = {True: "magenta", False: "cyan"}  # left, right: the thesis's colours


def plan_record(world, heights, result, seed=None) -> dict:
    """A plan as plain NumPy (what the views draw and ``plan.npz`` holds): its footsteps, apexes, status and tree
    up to count and tree size, with the world's boxes (k, 5), map heights (n_x, n_y), origin, size and goal [m]."""
    one = {f.name: np.asarray(getattr(result, f.name)) for f in dataclasses.fields(result) if f.name != "tree"}
    n, size = int(one["count"]), int(np.asarray(result.tree.size))
    tree = result.tree
    return {"seed": -1 if seed is None else int(seed), "success": bool(one["success"]), "status": int(one["status"]),
            "count": n, "footsteps": one["footsteps"][:n], "is_left": one["is_left"][:n], "apex": one["apex"][:n],
            "iterations": int(one["iterations"]), "tree_size": size,
            "tree_support": np.asarray(tree.support)[:size], "tree_swing": np.asarray(tree.swing)[:size],
            "tree_parent": np.asarray(tree.parent)[:size], "tree_apex": np.asarray(tree.apex)[:size],
            "boxes": np.asarray(world.boxes), "heights": np.asarray(heights), "origin": np.asarray(world.origin),
            "size": np.asarray(world.size), "goal": np.asarray(world.goal)}


def sole_corners(pose, length, width):
    """Corners (4, 2) of a sole at (x, y, ·, θ)."""
    c, s = np.cos(pose[3]), np.sin(pose[3])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return pose[:2] + local @ np.array([[c, s], [-s, c]])


def top_view(ax, data, settings, title, tree: bool = True):
    """Map heights, tree (midpoints and edges; ``tree`` False: none), footsteps and goal disc, seen from above."""
    from matplotlib.patches import Circle, Polygon

    lo, hi = data["origin"], data["origin"] + data["size"]
    image = ax.imshow(data["heights"].T, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="Greys",
                      vmin=min(-0.3, data["heights"].min()), vmax=max(0.4, data["heights"].max()))
    mid = 0.5 * (data["tree_support"][:, :2] + data["tree_swing"][:, :2])
    for v, p in enumerate(data["tree_parent"] if tree else ()):
        if p >= 0:
            ax.plot(*np.stack([mid[p], mid[v]]).T, color="tab:orange", lw=0.3, alpha=0.5)
    for pose, left in zip(data["footsteps"], data["is_left"]):
        ax.add_patch(Polygon(sole_corners(pose, settings.foot_length, settings.foot_width), closed=True, fill=False,
                             edgecolor=FOOT_COLOURS[bool(left)], lw=1.0))
    ax.add_patch(Circle(data["goal"], settings.goal_radius, fill=False, edgecolor="green", lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    return image


def side_view(ax, data, settings, title):
    """Boxes projected on the x–z plane, the soles and every swing trajectory (s sampled at 201 points)."""
    from matplotlib.patches import Rectangle

    for x0, _, x1, _, top in data["boxes"]:  # raised boxes filled; every box's top drawn (ditch levels overlap)
        if top > 0:
            ax.add_patch(Rectangle((x0, 0.0), x1 - x0, top, color="0.8", zorder=0))
        ax.plot([x0, x1], [top, top], color="0.4", lw=1.0, zorder=0)
    steps, apex = data["footsteps"], data["apex"]
    s = np.linspace(0, 1, 201)
    for j in range(2, len(steps)):
        traj = np.asarray(swing_trajectory(steps[j - 2], steps[j], apex[j], s))
        ax.plot(traj[:, 0], traj[:, 2], color=FOOT_COLOURS[bool(data["is_left"][j])], lw=0.8)
    for pose, left in zip(steps, data["is_left"]):
        half = 0.5 * settings.foot_length * abs(np.cos(pose[3]))
        ax.plot([pose[0] - half, pose[0] + half], [pose[2], pose[2]], color=FOOT_COLOURS[bool(left)], lw=2.5)
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(title)
