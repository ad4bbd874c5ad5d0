"""The two-mass model (Sect. 3.5, 9.1): a primary mass M (the body) and a secondary mass m (the swing leg).

Public helpers that anyone can check against their own computation:

* ``swing_position``: the secondary mass on the swing-foot trajectory, the fifth-degree p(t)
  of (9.1) in the plane and the parabola (9.2) in height, with analytic velocities and
  accelerations;
* ``secondary_zmp``: its individual ZMP x_{z,m} = x_m − z_m ẍ_m/(g + z̈_m) (3.25);
* ``total_zmp``: the ZMP of the two masses (3.32), with the ratio m(z̈_m + g)/(M(z̈_M + g)) of
  (3.26) (docs/errata.md, eq-3-27) and z̈_M = 0 for the primary mass at constant height;
* ``whole_body_com``: the CoM of the two masses (3.28);
* ``mass_ratio``: m/M from the secondary-mass fraction m/(m + M).

Every function acts on one instance (broadcasting over leading axes) and composes with jit,
vmap and grad.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = ["quintic", "swing_position", "secondary_zmp", "total_zmp", "zmp_weight", "whole_body_com", "mass_ratio"]


def quintic(tau: ArrayLike) -> tuple[Array, Array, Array]:
    """p(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives in τ on [0, 1] (clipped): (9.1)'s shape, Fig. 9.1."""
    tau = jnp.clip(jnp.asarray(tau), 0.0, 1.0)
    p = tau**3 * (10 - 15 * tau + 6 * tau**2)
    dp = 30 * tau**2 * (1 - tau) ** 2
    ddp = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return p, dp, ddp


def swing_position(origin: ArrayLike, target: ArrayLike, apex: ArrayLike, single_support: ArrayLike,
                   t: ArrayLike) -> tuple[Array, Array, Array]:
    """Secondary mass (x, y, z) (3,) [m], velocity [m/s] and acceleration [m/s²] at t [s] after lift-off.

    (9.1): x_m = x_f^{j−2} + (x_f^j − x_f^{j−2}) p(t/t_ss) from ``origin`` (2,) to ``target`` (2,);
    (9.2): z_m = −4 z_m^max t (t − t_ss)/t_ss² with apex z_m^max = ``apex`` at mid-swing; t_ss =
    ``single_support`` [s]. Outside [0, t_ss] the foot rests on the ground (at the origin before,
    at the target after) with zero velocity and acceleration.
    """
    origin, target = jnp.asarray(origin), jnp.asarray(target)
    t, t_ss, apex = jnp.asarray(t), jnp.asarray(single_support), jnp.asarray(apex)
    swinging = (t >= 0) & (t <= t_ss)
    p, dp, ddp = quintic(t / t_ss)
    step = target - origin
    xy = origin + step * p
    dxy = jnp.where(swinging, step * dp / t_ss, 0.0)
    ddxy = jnp.where(swinging, step * ddp / t_ss**2, 0.0)
    tc = jnp.clip(t, 0.0, t_ss)
    z = -4 * apex * tc * (tc - t_ss) / t_ss**2  # (9.2)
    dz = jnp.where(swinging, -4 * apex * (2 * tc - t_ss) / t_ss**2, 0.0)
    ddz = jnp.where(swinging, -8 * apex / t_ss**2, 0.0)
    return (jnp.concatenate([xy, z[None]]), jnp.concatenate([dxy, dz[None]]), jnp.concatenate([ddxy, ddz[None]]))


def secondary_zmp(position: ArrayLike, acceleration: ArrayLike, gravity: ArrayLike = 9.81) -> Array:
    """x_{z,m} = x_m − z_m ẍ_m/(g + z̈_m) (3.25) for (x, y): shape (..., 2) [m] from (..., 3) position and acceleration."""
    position, acceleration = jnp.asarray(position), jnp.asarray(acceleration)
    lever = position[..., 2] / (gravity + acceleration[..., 2])
    return position[..., :2] - lever[..., None] * acceleration[..., :2]


def zmp_weight(mass_ratio: ArrayLike, secondary_z_acceleration: ArrayLike, gravity: ArrayLike = 9.81) -> Array:
    """The weight of x_{z,m} in (3.32): (m/M)(z̈_m + g)/g, the ratio m(z̈_m + g)/(M(z̈_M + g)) with z̈_M = 0 (eq-3-27)."""
    return jnp.asarray(mass_ratio) * (jnp.asarray(secondary_z_acceleration) + gravity) / gravity


def total_zmp(primary_zmp: ArrayLike, secondary_zmp: ArrayLike, mass_ratio: ArrayLike,
              secondary_z_acceleration: ArrayLike, gravity: ArrayLike = 9.81) -> Array:
    """x_{z,tot} = (x_{z,M} + r x_{z,m})/(1 + r) (3.32), r = ``zmp_weight``; shape of the ZMPs (..., 2) [m]."""
    r = zmp_weight(mass_ratio, secondary_z_acceleration, gravity)[..., None]
    return (jnp.asarray(primary_zmp) + r * jnp.asarray(secondary_zmp)) / (1 + r)


def whole_body_com(primary: ArrayLike, secondary: ArrayLike, mass_ratio: ArrayLike) -> Array:
    """p_c = (M p_M + m p_m)/(M + m) (3.28) of positions (or velocities) (..., k); ``mass_ratio`` = m/M."""
    mu = jnp.asarray(mass_ratio)
    return (jnp.asarray(primary) + mu[..., None] * jnp.asarray(secondary)) / (1 + mu[..., None])


def mass_ratio(fraction: ArrayLike) -> Array:
    """m/M from the secondary-mass fraction f = m/(m + M) ∈ [0, 1): f/(1 − f)."""
    fraction = jnp.asarray(fraction)
    return fraction / (1 - fraction)
