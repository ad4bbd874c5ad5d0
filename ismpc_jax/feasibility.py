"""Feasibility regions (Sect. 5.6): Proposition 4, its width (5.44) and the preview bound (5.48).

Proposition 4: the QP at t_k is feasible iff x_u^{k,m} ≤ x_u^k ≤ x_u^{k,M}. ``region`` computes the
bounds *exactly for the discrete QP this package solves* (piecewise-linear ZMP, constraints at
the samples, the configured tail), under Assumption 4 (footstep orientations 0, so x and y
decouple). The stability row reads aᵀU = g x_u + b₀ with U the ZMP velocities; in ZMP samples,
aᵀU = (1/δ)[Σ_{i=1}^{C−1}(a_{i−1} − a_i) z_i + a_{C−1} z_C − a_0 z_0], and every coefficient is
≥ 0, so its range over the ZMP boxes is reached at their lower and upper bounds.

The width: with the position-form anticipative tail (the form Prop. 4 analyses) the region is
d(1 − e^{−ηT_c}) (5.44), less the share e^{0}(α − β)d ≈ dηδ/2 of the current sample z_0, which
the discrete QP does not choose. With the velocity-form tails (5.21)/(5.26) the tail's positions
start from z_C, which then carries the weight e^{−ηT_c}: the region is wider (≈ d for truncated,
≈ d/(1 − e^{−ηT_c}) for periodic). ``region_width`` is the thesis's (5.44).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax import constraints, zmp_geometry
from ismpc_jax.config import Config
from ismpc_jax.timeline import Timeline, switch_tolerance, timeline

__all__ = ["region", "region_at", "region_width", "discrete_width", "min_preview_horizon", "stability_affine"]


def region_width(eta: Array, d: Array, T_c: Array) -> Array:
    """Width d(1 − e^{−ηT_c}) [m] of the feasibility region, (5.44)."""
    return d * (1 - jnp.exp(-eta * T_c))


def min_preview_horizon(eta: Array, T_c: Array, d: Array, v_max: Array) -> Array:
    """Sufficient preview horizon (5.48) for recursive feasibility with the anticipative tail [s].

    T_p ≥ T_c + (1/η) log(2 v_max / (η d)), v_max the largest tail ZMP velocity [m/s], d the box size [m].
    """
    return T_c + jnp.log(2 * v_max / (eta * d)) / eta


def stability_affine(tl: Timeline, zmp: Array, eta: Array, delta: float, C: int, P: int, tail: str, residual: str,
                     disturbance: Array | None = None) -> tuple[Array, Array]:
    """The stability rhs as an affine function of x_u: b = g x_u + b₀; returns (g (), b₀ (2,))."""
    zero = jnp.zeros_like(zmp)
    b0 = constraints.stability_rhs(zero, zmp, tl, eta, delta, C, P, tail, residual, disturbance)
    b1 = constraints.stability_rhs(jnp.ones_like(zmp), zmp, tl, eta, delta, C, P, tail, residual, disturbance)
    return (b1 - b0)[0], b0


def discrete_width(eta: Array, delta: float, C: int, tail: str, d: Array) -> Array:
    """Width [m] of the exact discrete region for constant box size d (see the module docstring)."""
    a = constraints.stability_weights(eta, delta, C, tail)
    span = (jnp.sum(a[:-1] - a[1:]) + a[-1]) / delta  # Σ of the z_1…z_C coefficients
    gain = constraints.stability_gain(eta, delta)
    if tail == "truncated" or tail == "anticipative_velocity":
        g = gain
    elif tail == "periodic":
        g = gain * (1 - jnp.exp(-eta * delta * C))
    else:
        g = 1.0
    return span * d / g


def region(tl: Timeline, zmp: Array, eta: Array, delta: float, C: int, P: int, tail: str, residual: str = "truncated",
           disturbance: Array | None = None, shrink: Array | None = None) -> tuple[Array, Array]:
    """Feasibility region [x_u^m, x_u^M] (each (2,): x and y) of Proposition 4 at t_k, exact for the discrete QP.

    Args:
        tl: timeline of the plan at t_k (box orientations must be 0: Assumption 4).
        zmp: current ZMP x_z^k (2,).
        disturbance: the w compensated in (7.3), giving the modified region (7.9).
        shrink: (C, 2) ZMP restriction R(t) subtracted from the half sizes, (7.8)–(7.9).
    """
    a = constraints.stability_weights(eta, delta, C, tail)
    half = tl.half_size[1:C + 1]
    if shrink is not None:
        half = jnp.maximum(half - shrink, 0.0)
    lo_box = tl.center[1:C + 1] - half  # (C, 2)
    hi_box = tl.center[1:C + 1] + half
    coef = jnp.concatenate([a[:-1] - a[1:], a[-1:]]) / delta  # (C,) on z_1 … z_C
    base = -a[0] * zmp / delta
    s_lo = coef @ lo_box + base
    s_hi = coef @ hi_box + base
    g, b0 = stability_affine(tl, zmp, eta, delta, C, P, tail, residual, disturbance)
    return (s_lo - b0) / g, (s_hi - b0) / g


def region_at(cfg: Config, eta: Array, time: Array, zmp: Array, plan, w_known: Array | None = None) -> tuple[Array, Array, Array]:
    """Prop. 4's region (lo (2,), hi (2,)) [m] at t_k = ``time`` for the step's ``plan`` and ZMP x_z^k (2,), with
    (7.9)'s compensation ``w_known`` and the configured restriction R; and the largest |box orientation| [rad]
    over the control horizon (the region is exact when it is 0, Assumption 4)."""
    C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    tl = timeline(plan, time, delta, P, switch_tolerance(delta, cfg.mpc.period))
    shrink = zmp_geometry.restriction(cfg, tl, eta, C)  # the R of the step's QP
    lo, hi = region(tl, zmp, eta, delta, C, P, cfg.mpc.tail, cfg.mpc.residual_tail, w_known, shrink)
    return lo, hi, jnp.max(jnp.abs(tl.angle[:C + 1]))
