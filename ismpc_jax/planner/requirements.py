"""The feasibility requirements R1–R3 of a candidate footstep (Sect. 8.1), on one instance."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.planner.settings import PlannerSettings
from ismpc_jax.planner.swing import swing_progress, swing_trajectory
from ismpc_jax.planner.primitives import wrap_angle
from ismpc_jax.terrain import ElevationMap, footprint_window, highest_under_sole, rectangles_overlap, sole_flatness

__all__ = ["HEIGHT_TOLERANCE", "SWING_MARGIN_CELLS", "height_step_ok", "sole_on_one_patch", "feet_apart", "swing_clearance",
           "first_free_apex"]

HEIGHT_TOLERANCE = 1e-5
"""Heights [m] closer than this are equal (R2) and a sole this close above the terrain does not collide (R3)."""


SWING_MARGIN_CELLS = 1.5
"""Largest inflation δ_i of the swept sole, in cells, that the footprint window holds (R3)."""


def height_step_ok(z_candidate: Array, z_support: Array, settings: PlannerSettings) -> Array:
    """R1: |z_f^j − z_f^{j−1}| ≤ Δz_max, the candidate against the support foot (the previous footstep)."""
    return jnp.abs(z_candidate - z_support) <= settings.max_height_step + HEIGHT_TOLERANCE


def sole_on_one_patch(emap: ElevationMap, pose: Array, settings: PlannerSettings) -> tuple[Array, Array]:
    """R2 at a planar pose (x, y, θ): every cell under the sole on the map and of one height; and that height z_f."""
    window = footprint_window(settings.foot_length, settings.foot_width, emap.resolution)
    return sole_flatness(emap, pose, settings.foot_length, settings.foot_width, window, HEIGHT_TOLERANCE)


def feet_apart(support: Array, candidate: Array, settings: PlannerSettings) -> Array:
    """Kinematic admissibility beyond U: the candidate sole must not overlap the support sole (planar poses)."""
    return ~rectangles_overlap(support, candidate, settings.foot_length, settings.foot_width)


def swing_clearance(emap: ElevationMap, f_from: Array, f_to: Array, settings: PlannerSettings) -> tuple[Array, Array]:
    """Terrain under the sole swept over each of N intervals of s (N = settings.swing_samples).

    Interval [s_i, s_{i+1}] is covered by the sole at the pose of its mid s, inflated on every side by δ_i, the
    farthest any sole point moves from there within the interval, (|Δxy| + r |Δθ|) max|q(s_end) − q(s_mid)|
    with r the sole's half-diagonal (q is monotone). Returns the highest terrain under each inflated sole
    (N,) [m], +inf where δ_i exceeds 1.5 cells (the footprint window's margin: a conservative collision).
    """
    n = settings.swing_samples
    dtype = f_from.dtype
    res = emap.resolution
    nodes = jnp.linspace(0.0, 1.0, n + 1, dtype=dtype)
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    q_nodes, q_mid = swing_progress(nodes), swing_progress(mids)
    travel = jnp.maximum(jnp.abs(q_nodes[:-1] - q_mid), jnp.abs(q_nodes[1:] - q_mid))
    half_diagonal = 0.5 * jnp.hypot(settings.foot_length, settings.foot_width)
    reach = jnp.linalg.norm(f_to[:2] - f_from[:2]) + half_diagonal * jnp.abs(wrap_angle(f_to[3] - f_from[3]))
    delta = reach * travel
    poses = swing_trajectory(f_from, f_to, 0.0, mids)[:, jnp.array([0, 1, 3])]
    window = footprint_window(settings.foot_length, settings.foot_width, res, margin=SWING_MARGIN_CELLS * res)

    def top(pose, d):
        return highest_under_sole(emap, pose, settings.foot_length + 2 * d, settings.foot_width + 2 * d, window)



    tops = jax.vmap(top)(poses, delta)
    return jnp.where(delta <= SWING_MARGIN_CELLS * res, tops, jnp.inf)


def first_free_apex(emap: ElevationMap, f_from: Array, f_to: Array, settings: PlannerSettings) -> tuple[Array, Array]:
    """R3 by Algorithm 1's search: the lowest apex h ∈ {h_min, h_min + Δh, …} ≤ h_max whose swing is collision-free.

    The sole over interval i collides when the terrain under it rises above min(z(s_i), z(s_{i+1})) (z is
    unimodal, see ``swing_trajectory``). Returns (found, h [m]); h = h_max where none is found.
    """
    tops = swing_clearance(emap, f_from, f_to, settings)
    n = settings.swing_samples
    dtype = f_from.dtype
    nodes = jnp.linspace(0.0, 1.0, n + 1, dtype=dtype)
    levels = settings.swing_height_min + settings.swing_height_increment * jnp.arange(settings.apex_levels, dtype=dtype)

    def free(h):
        z = swing_trajectory(f_from, f_to, h, nodes)[:, 2]
        return jnp.all(tops <= jnp.minimum(z[:-1], z[1:]) + HEIGHT_TOLERANCE)



    ok = jax.vmap(free)(levels)
    found = jnp.any(ok)
    first = jnp.argmax(ok)
    return found, jnp.where(found, levels[first], jnp.asarray(settings.swing_height_max, dtype))
