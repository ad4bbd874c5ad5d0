"""Per-physics-step measurements of an MJX rollout: CoM velocity, support polygon, torso tilt, falls.

Everything reads one instance's ``mjx.Data`` after ``mjx.step``. Its sensors and kinematics
(``sensordata``, ``subtree_com``, ``cvel``, ``site_xpos``) are those MuJoCo computed at the start of
that step (time t), while ``qpos`` is already at t + timestep. Positions [m], world frame.
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
from jax import Array
from mujoco import mjx

__all__ = ["com_position", "com_velocity", "sole_corners", "polygon_margin", "support_corners", "tilt", "PAIRS"]

# pairs (i, j) of the 8 corners of two soles; their normals contain every edge normal of the hull
PAIRS = np.array(list(itertools.combinations(range(8), 2)))


def com_position(data: mjx.Data, mass: Array) -> Array:
    """CoM (3,) [m] of the bodies weighted by ``mass`` (nbody,) [kg]: e.g. the robot's own, a carried pendulum's mass 0."""
    return (mass @ data.xipos) / jnp.sum(mass)


def com_velocity(model: mjx.Model, data: mjx.Data, mass: Array | None = None) -> Array:
    """Whole-body CoM velocity (3,) [m/s] from ``cvel``: MuJoCo's ``subtree_linvel`` of the root body.

    ``cvel`` is each body's spatial velocity (angular, linear) at its tree root's ``subtree_com``; a
    body's CoM moves with v_i = v + ω × (xipos_i − c). ``mass`` (nbody,) [kg]: the bodies' weights (default
    ``model.body_mass``; a carried pendulum's 0 for the robot's own CoM).
    """
    root = data.subtree_com[model.body_rootid]  # (nbody, 3)
    v = data.cvel[:, 3:] + jnp.cross(data.cvel[:, :3], data.xipos - root)
    mass = model.body_mass if mass is None else mass
    return (mass @ v) / jnp.sum(mass)


def sole_corners(site_pos: Array, site_rot: Array, length: Array, width: Array) -> Array:
    """Corners (4, 2) of a sole rectangle (its site at the centre of the sole), projected on the xy plane."""
    signs = jnp.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]], site_pos.dtype)
    local = signs * jnp.stack([length, width]) / 2
    return site_pos[:2] + local @ site_rot[:2, :2].T


def support_corners(corners: Array, support_side: Array, double_support: Array) -> Array:
    """The 8 points whose convex hull is the support polygon: both soles in double support, else the support sole twice.

    ``corners`` (2, 4, 2) of the left and right soles; ``support_side`` +1 left, −1 right.
    """
    single = jnp.where(support_side > 0, corners[0], corners[1])
    return jnp.where(double_support, corners.reshape(8, 2), jnp.concatenate([single, single]))


def polygon_margin(point: Array, points: Array) -> Array:
    """Signed distance-like margin [m] of ``point`` (2,) to the convex hull of ``points`` (8, 2): > 0 outside.

    max over the unit normals n of all point pairs (both signs) of n·p − max_k n·p_k. The hull is the
    intersection of exactly those half-planes, so the sign is exact; inside, the value is minus the
    distance to the boundary, outside it is the distance to the nearest edge line (a lower bound).
    """
    d = points[PAIRS[:, 1]] - points[PAIRS[:, 0]]  # (28, 2)
    length = jnp.linalg.norm(d, axis=1)
    valid = length > 1e-9
    n = jnp.stack([d[:, 1], -d[:, 0]], axis=1) / jnp.where(valid, length, 1.0)[:, None]
    n = jnp.concatenate([n, -n])  # (56, 2)
    valid = jnp.concatenate([valid, valid])
    support = jnp.max(n @ points.T, axis=1)
    return jnp.max(jnp.where(valid, n @ point - support, -jnp.inf))


def tilt(quaternion: Array) -> Array:
    """Angle [rad] between a body's z axis and the world z axis, from its quaternion (w, x, y, z)."""
    q = quaternion
    # cos(tilt) = 1 − 2(x² + y²) = c² − s² for a unit quaternion, i.e. tilt = 2 atan2(s, c)
    s = jnp.sqrt(q[1] ** 2 + q[2] ** 2 + 1e-30)
    c = jnp.sqrt(q[0] ** 2 + q[3] ** 2)
    return 2 * jnp.arctan2(s, c)
