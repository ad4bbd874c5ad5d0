"""Candidate footsteps from the primitive catalogue U (Fig. 8.1), relative to the support foot."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

__all__ = ["catalogue_array", "candidate_pose", "wrap_angle"]


def wrap_angle(angle: Array) -> Array:
    """Angle [rad] wrapped to [−π, π)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


def catalogue_array(catalogue: tuple, dtype) -> Array:
    """U as an array (|U|, 3) of (x, y, θ) for a swinging left foot in the right support foot's frame."""
    return jnp.asarray(catalogue, dtype)


def candidate_pose(support: Array, support_is_left: Array, primitive: Array) -> Array:
    """Planar pose (x, y, θ) of the candidate from the support pose (x, y, z, θ) and a primitive (x, y, θ) of U.

    U is written for a swinging left foot; for a swinging right foot (left support) it is mirrored: (x, −y, −θ).
    """
    sign = jnp.where(support_is_left, -1.0, 1.0).astype(support.dtype)
    dx, dy, dtheta = primitive[0], sign * primitive[1], sign * primitive[2]
    c, s = jnp.cos(support[3]), jnp.sin(support[3])
    return jnp.stack([support[0] + c * dx - s * dy, support[1] + s * dx + c * dy, wrap_angle(support[3] + dtheta)])
