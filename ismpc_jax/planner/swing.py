"""The parametrized swing-foot trajectory of R3 (Algorithm 1's BuildTrajectory): a polynomial in s ∈ [0, 1]."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax.planner.primitives import wrap_angle

__all__ = ["swing_trajectory", "swing_progress", "swing_bump"]


def swing_progress(s: Array) -> Array:
    """q(s) = 35s⁴ − 84s⁵ + 70s⁶ − 20s⁷: monotone from 0 to 1, zero velocity, acceleration and jerk at the ends."""
    s = jnp.clip(s, 0.0, 1.0)
    return s**4 * (35 - 84 * s + 70 * s**2 - 20 * s**3)


def swing_bump(s: Array) -> Array:
    """b(s) = 16 s²(1 − s)²: 0 with zero slope at the ends, 1 at s = 1/2.

    It rises faster than q leaves its ends (∝ ε² against ∝ ε⁴), so the sole lifts before it moves and lands
    after it stops: it clears an obstacle close to either foot (the bar of scenario 1).
    """
    s = jnp.clip(s, 0.0, 1.0)
    return 16 * s**2 * (1 - s) ** 2


def swing_trajectory(f_from: Array, f_to: Array, apex: Array, s: Array) -> Array:
    """Swing sole pose (..., 4) as (x, y, z, θ) at s (...) from f_from to f_to (poses (4,) x, y, z, θ) [m, rad].

    x, y, θ follow q(s); z(s) = z₀ + (z₁ − z₀) q(s) + (max(z₀, z₁) + h − (z₀ + z₁)/2) b(s), so the sole is
    ``apex`` h above the higher end at s = 1/2. z has a single critical point on (0, 1), a maximum: with
    L = max(z₀, z₁) + h − (z₀ + z₁)/2 ≥ h + |z₁ − z₀|/2, z'(s) = s(1−s) g(s) where g(s) = 140 (z₁−z₀) s²(1−s)²
    + 32 L (1 − 2s) falls strictly (|g' − (−64L)| ≤ 27|z₁ − z₀| < 64 L), from 32L to −32L. So on any interval
    of s the minimum of z is at an end; R3's check relies on that.
    """
    f_from, f_to = jnp.asarray(f_from), jnp.asarray(f_to)
    s = jnp.asarray(s, f_from.dtype)
    q, b = swing_progress(s)[..., None], swing_bump(s)
    xy = f_from[:2] + q * (f_to[:2] - f_from[:2])
    theta = f_from[3] + q[..., 0] * wrap_angle(f_to[3] - f_from[3])
    lift = jnp.maximum(f_from[2], f_to[2]) + apex - 0.5 * (f_from[2] + f_to[2])
    z = f_from[2] + (f_to[2] - f_from[2]) * q[..., 0] + lift * b
    return jnp.concatenate([xy, z[..., None], theta[..., None]], axis=-1)
