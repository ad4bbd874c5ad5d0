"""Swing-foot trajectories from the footstep plan: quintic in the plane, a smooth bump in height; on uneven ground
(Ch. 8) the planner's polynomial from z_f^j to z_f^{j+1} with its apex (``planner.swing_trajectory``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.footsteps import GaitState, Plan
from ismpc_jax.planner.swing import swing_trajectory
from ismpc_jax.timeline import wrap_angle

__all__ = ["quintic", "landing_term", "swing_height", "swing_pose", "swing_foot", "terrain_swing_pose", "terrain_swing_foot"]


def quintic(tau: Array) -> tuple[Array, Array]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and ds/dτ on τ ∈ [0, 1]: zero velocity and acceleration at both ends."""
    tau = jnp.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2


def landing_term(tau: Array) -> tuple[Array, Array]:
    """p(τ) = τ³(1−τ)(4−3τ) = 4τ³ − 7τ⁴ + 3τ⁵ and dp/dτ on τ ∈ [0, 1]: p = p' = p'' = 0 at τ = 0, p(1) = 0,
    p'(1) = −1, p''(1) = 0; p ≥ 0 with its maximum 0.185 at τ ≈ 0.77 (docs/mjx_models.md#swing-landing)."""
    tau = jnp.clip(tau, 0.0, 1.0)
    return tau**3 * (1 - tau) * (4 - 3 * tau), tau**2 * (12 - 28 * tau + 15 * tau**2)


def swing_height(tau: Array, duration: Array, height: Array, landing_speed: Array = 0.0) -> tuple[Array, Array]:
    """Swing sole height z [m] above the floor and ż [m/s] at phase τ ∈ [0, 1] of a single support ``duration`` [s].

    z = h·64 τ³(1−τ)³ + v T p(τ) (``landing_term``): with v = ``landing_speed`` = 0 the bump of apex h with zero
    vertical velocity at lift-off and touchdown; with v > 0 the sole comes down the last millimetres at v T p(τ)
    ≈ v (t1 − t) and touches the floor at the planned touchdown with downward speed v and zero acceleration, so a
    small downward error of the sole (e) touches down e / v early instead of at the bump's creeping approach
    (docs/mjx_models.md#swing-landing). Lift-off is unchanged to second order. After touchdown (τ = 1) ż = 0.
    """
    tau = jnp.clip(tau, 0.0, 1.0)
    # ds_start is +inf before the first swing is planned (a resting foot): no landing term then (0·inf)
    span = jnp.where(jnp.isfinite(duration), duration, 0.0)
    p, dp = landing_term(tau)
    z = height * 64 * tau**3 * (1 - tau) ** 3 + landing_speed * span * p
    dz = height * 64 * 3 * tau**2 * (1 - tau) ** 2 * (1 - 2 * tau) / jnp.maximum(duration, 1e-9)
    dz = dz + jnp.where((tau > 0) & (tau < 1), landing_speed * dp, 0.0)
    return z, dz


def swing_pose(origin: Array, target: Array, t0: Array, t1: Array, t: Array, height: Array,
               landing_speed: Array = 0.0) -> tuple[Array, Array]:
    """Swing foot (x, y, z, θ) and its velocity (4,) at t, moving from origin to target (poses (3,)) over [t0, t1].

    The height is ``swing_height``: h·64 τ³(1−τ)³ (apex h at mid-swing, zero vertical velocity at lift-off and
    touchdown) plus, with ``landing_speed`` v > 0 [m/s], a landing term that touches down at speed v.
    """
    duration = jnp.maximum(t1 - t0, 1e-9)
    tau = jnp.clip((t - t0) / duration, 0.0, 1.0)
    s, ds = quintic(tau)
    dtheta = wrap_angle(target[2] - origin[2])
    xy = origin[:2] + s * (target[:2] - origin[:2])
    theta = origin[2] + s * dtheta
    z, dz = swing_height(tau, t1 - t0, height, landing_speed)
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
