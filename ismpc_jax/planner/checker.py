"""An independent check of R1–R3 for a plan, in NumPy, against the boxes themselves rather than the grid.

It shares nothing with the planner's requirement code but the definition of the swing trajectory: soles are
sampled as dense point grids, heights come from the boxes (open sets, the highest box wins, the ground 0
elsewhere), and the swing is sampled at many values of s. The planner is conservative (cells, swept soles),
so a plan it accepts must pass; sampled soles are shrunk by 0.1 mm so that an edge the planner lets touch
a patch's edge is not counted as on it.
"""

from __future__ import annotations

import numpy as np

from ismpc_jax.planner.swing import swing_trajectory

__all__ = ["terrain_height", "sole_points", "check_plan"]

_SHRINK = 1e-4  # [m]
_TOL = 1e-5  # [m]


def terrain_height(boxes: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Height [m] at points xy (n, 2) from boxes (k, 5): the highest box whose open interior holds the point, else 0."""
    boxes = np.asarray(boxes, float).reshape(-1, 5)
    x, y = xy[:, 0:1], xy[:, 1:2]
    inside = (x > boxes[:, 0]) & (x < boxes[:, 2]) & (y > boxes[:, 1]) & (y < boxes[:, 3])
    tops = np.where(inside, boxes[:, 4], -np.inf)
    best = tops.max(axis=1) if boxes.shape[0] else np.full(xy.shape[0], -np.inf)
    return np.where(np.isfinite(best), best, 0.0)


def _sole_grid(length: float, width: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Sole-frame coordinates (n,), (n,) [m] of the sampled grid, edges included, shrunk by 0.1 mm."""
    a, b = 0.5 * length - _SHRINK, 0.5 * width - _SHRINK
    u = np.linspace(-a, a, max(2, int(np.ceil(2 * a / spacing)) + 1))
    v = np.linspace(-b, b, max(2, int(np.ceil(2 * b / spacing)) + 1))
    return tuple(g.ravel() for g in np.meshgrid(u, v, indexing="ij"))


def sole_points(pose: np.ndarray, length: float, width: float, spacing: float = 0.005) -> np.ndarray:
    """Points (n, 2) [m] on a grid of the sole at planar pose (x, y, θ), edges included, shrunk by 0.1 mm;
    poses (m, 3) give (m·n, 2), pose-major."""
    pose = np.asarray(pose, float)
    uu, vv = _sole_grid(length, width, spacing)
    x, y, theta = (pose[..., i, None] for i in range(3))  # one pose per row: the grid broadcast over poses
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([x + c * uu - s * vv, y + s * uu + c * vv], axis=-1).reshape(-1, 2)


def check_plan(boxes, footsteps, apex, count: int, foot_length: float, foot_width: float, max_height_step: float,
               origin, size, swing_samples: int = 1001, spacing: float = 0.005) -> list[str]:
    """Violations of R1–R3 (empty if none) of footsteps (F, 4) (x, y, z, θ) with apexes (F,), the first ``count``.

    Step j ≥ 2 swings from footsteps[j − 2] to footsteps[j] (``PlanResult``'s convention). R1: |z_j − z_{j−1}|
    ≤ Δz_max. R2: every sampled sole point on the map, with terrain height z_j. R3: at every sampled s strictly
    inside (0, 1), no terrain above the swing sole's bottom.
    """
    boxes = np.asarray(boxes, float).reshape(-1, 5)
    steps = np.asarray(footsteps, float)[:count]
    apex = np.asarray(apex, float)[:count]
    lo, hi = np.asarray(origin, float), np.asarray(origin, float) + np.asarray(size, float)
    problems = []
    for j in range(count):
        pts = sole_points(steps[j, [0, 1, 3]], foot_length, foot_width, spacing)
        if np.any(pts < lo) or np.any(pts >= hi):
            problems.append(f"footstep {j}: R2, the sole leaves the map")
        h = terrain_height(boxes, pts)
        if j >= 2 and np.max(np.abs(h - steps[j, 2])) > _TOL:
            problems.append(f"footstep {j}: R2, terrain under the sole spans [{h.min():.4f}, {h.max():.4f}], z_f = {steps[j, 2]:.4f}")
        if j >= 2 and abs(steps[j, 2] - steps[j - 1, 2]) > max_height_step + _TOL:
            problems.append(f"footstep {j}: R1, |Δz| = {abs(steps[j, 2] - steps[j - 1, 2]):.4f} > {max_height_step}")
    s = np.linspace(0.0, 1.0, swing_samples)[1:-1]
    for j in range(2, count):
        traj = np.asarray(swing_trajectory(steps[j - 2], steps[j], apex[j], s))
        pts = sole_points(traj[:, [0, 1, 3]], foot_length, foot_width, 2 * spacing)  # every sample at once
        top = terrain_height(boxes, pts).reshape(len(traj), -1).max(axis=1)
        bad = np.flatnonzero(top > traj[:, 2] + _TOL)
        if bad.size:
            i = bad[0]
            problems.append(f"step {j}: R3, the swing sole at s = {s[i]:.4f}, z = {traj[i, 2]:.4f} meets terrain at {top[i]:.4f}")
    return problems
