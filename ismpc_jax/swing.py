"""Swing-foot trajectories from the footstep plan: quintic in the plane, a smooth bump in height; on uneven ground
(Ch. 8) the planner's polynomial from z_f^j to z_f^{j+1} with its apex (``planner.swing_trajectory``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.footsteps import GaitState, Plan
from ismpc_jax.planner.swing import swing_trajectory
from ismpc_jax.timeline import wrap_angle

__all__ = ["quintic", "swing_height", "swing_pose", "swing_foot", "terrain_swing_pose", "terrain_swing_foot"]


def quintic(tau: Array) -> tuple[Array, Array]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and ds/dτ on τ ∈ [0, 1]: zero velocity and acceleration at both ends."""
    tau = jnp.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2


def swing_height(t: Array, t0: Array, t1: Array, height: Array, delay: Array = 0.0) -> tuple[Array, Array]:
    """Swing sole height z [m] above the floor and ż [m/s] at t, lifting off at t0 with the touchdown planned at t1.

    z = h·64 τ³(1−τ)³, τ = (t − t0)/(t1 + Δ − t0) clipped to [0, 1]: apex h, zero vertical velocity and acceleration
    at lift-off and landing. With Δ = ``delay`` = 0 it lands at the planned touchdown t1; with Δ > 0 [s] it lands Δ
    into the double support, 64 h τ₁³(1−τ₁)³ ≈ 64 h (Δ/(t1 + Δ − t0))³ above the floor at t1, τ₁ = (t1 − t0)/(t1 + Δ − t0)
    (docs/mjx_models.md#swing-landing).
    """
    duration = jnp.maximum(t1 + delay - t0, 1e-9)
    tau = jnp.clip((t - t0) / duration, 0.0, 1.0)
    z = height * 64 * tau**3 * (1 - tau) ** 3
    dz = height * 64 * 3 * tau**2 * (1 - tau) ** 2 * (1 - 2 * tau) / duration
    return z, dz


def swing_pose(origin: Array, target: Array, t0: Array, t1: Array, t: Array, height: Array,
               landing_delay: Array = 0.0) -> tuple[Array, Array]:
    """Swing foot (x, y, z, θ) and its velocity (4,) at t, moving from origin to target (poses (3,)) over [t0, t1].

    The height is ``swing_height``: h·64 τ³(1−τ)³, apex h at mid-swing, zero vertical velocity at lift-off and
    touchdown; the touchdown ``landing_delay`` [s] after t1 (0: at t1, the plane's motion's end).
    """
    duration = jnp.maximum(t1 - t0, 1e-9)
    tau = jnp.clip((t - t0) / duration, 0.0, 1.0)
    s, ds = quintic(tau)
    dtheta = wrap_angle(target[2] - origin[2])
    xy = origin[:2] + s * (target[:2] - origin[:2])
    theta = origin[2] + s * dtheta
    z, dz = swing_height(t, t0, t1, height, landing_delay)
    pos = jnp.concatenate([xy, z[None], theta[None]])
    vel = jnp.concatenate([(target[:2] - origin[:2]) * ds / duration, dz[None], (dtheta * ds / duration)[None]])
    return pos, vel


def swing_foot(state: GaitState, plan: Plan, t: Array, height: Array) -> tuple[Array, Array]:
    """Pose (x, y, z, θ) and velocity of the swing foot at t: from its origin to p_1 during single support.

    Before the swing and in double support it rests; while p_0 is the initial midpoint nothing swings.
    """
    pos, vel = swing_pose(state.swing_origin, plan.pose[1], state.step_start, plan.ds_start[0], t, height)
    resting = state.support_side == 0
    dtype = state.swing_origin.dtype
    still = jnp.concatenate([state.swing_origin[:2], jnp.zeros(1, dtype), state.swing_origin[2:]])
    pos = jnp.where(resting, still, pos)
    vel = jnp.where(resting, jnp.zeros(4, dtype), vel)
    return pos, vel


def terrain_swing_pose(origin: Array, target: Array, apex: Array, t0: Array, t1: Array, t: Array) -> tuple[Array, Array]:
    """Swing foot (x, y, z, θ) and its velocity (4,) at t on ``planner.swing_trajectory`` from origin to target
    (poses (4,) x, y, z, θ) with ``apex`` h [m] above the higher end, s = (t − t0)/(t1 − t0) clipped to [0, 1].

    The path R3 checked (Sect. 8.1), timed over the single support [t0, t1]; zero velocity at both ends.
    """
    duration = jnp.maximum(t1 - t0, 1e-9)

    def at(time):
        return swing_trajectory(origin, target, apex, jnp.clip((time - t0) / duration, 0.0, 1.0))

    t = jnp.asarray(t, origin.dtype)
    return jax.jvp(at, (t,), (jnp.ones_like(t),))


def terrain_swing_foot(state: GaitState, plan: Plan, t: Array, z_origin: Array, z_target: Array, apex: Array,
                       moving: Array) -> tuple[Array, Array]:
    """Pose (x, y, z, θ) and velocity of the swing foot at t on uneven ground: from its origin at height z_origin
    to p_1 at z_target [m] during single support, by ``terrain_swing_pose`` with ``apex`` [m].

    It rests at its origin (at z_origin) while p_0 is the initial midpoint and where ``moving`` is False (no
    footstep left to swing to).
    """
    dtype = state.swing_origin.dtype
    origin = jnp.concatenate([state.swing_origin[:2], jnp.asarray(z_origin, dtype)[None], state.swing_origin[2:]])
    target = jnp.concatenate([plan.pose[1, :2], jnp.asarray(z_target, dtype)[None], plan.pose[1, 2:]])
    pos, vel = terrain_swing_pose(origin, target, jnp.asarray(apex, dtype), state.step_start, plan.ds_start[0], t)
    resting = (state.support_side == 0) | ~moving
    return jnp.where(resting, origin, pos), jnp.where(resting, jnp.zeros(4, dtype), vel)
