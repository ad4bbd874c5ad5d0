"""Per-sample constraint geometry over the control and preview horizons (Sect. 5.3).

For each sample time t_{k+i} = t_k + iδ, i = 0…P: the support index j, the double-support
fraction s, and the ZMP box (centre, orientation, half sizes). In single support the box is
that of p_j (5.10). In double support it slides from p_j to p_{j+1} (5.12): at the n-th of D
double-support samples the centre is ((D+1−n) p_j + n p_{j+1})/(D+1). (5.12) prints the
weights the other way round; docs/errata.md: the box must move from the current support to the
next.) The orientation is interpolated the same way, so the box turns with the feet.

Phase switches compare sample times with the plan's transition times. Both lie on a grid (the
gait rounds durations to multiples of δ; the closed loop's t_k is k·period), so the comparison
tolerates half its spacing (:func:`switch_tolerance`): float32 rounding of t or of the
transition times then never moves a switch by a sample, while no time off the grid by a full
spacing is mistaken for a switch.
"""

from __future__ import annotations

from fractions import Fraction

import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.footsteps import Plan

__all__ = ["Timeline", "timeline", "wrap_angle", "time_grid", "switch_tolerance"]


@pytree_dataclass
class Timeline:
    """Constraint geometry at samples i = 0…N−1 of the horizon."""

    time: Array  # (N,) [s]
    index: Array  # (N,) int: support point j
    fraction: Array  # (N,) double-support fraction s ∈ [0, 1) (0 in single support)
    double_support: Array  # (N,) bool
    center: Array  # (N, 2) ZMP box centre [m] (the "midpoint of the ZMP constraints")
    angle: Array  # (N,) box orientation [rad]
    half_size: Array  # (N, 2) half sizes in the box frame [m]


def wrap_angle(a: Array) -> Array:
    """Angle in (−π, π]."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def time_grid(delta: float, period: float | None = None) -> float:
    """Spacing [s] of the grid that sample times t_k + iδ and transition times (multiples of δ) share: gcd(δ, period).

    Static (Python floats); δ and the period are read as fractions with denominators up to 10⁹.
    """
    d = Fraction(delta).limit_denominator(10**9)
    if period is None:
        return float(d)
    p = Fraction(period).limit_denominator(10**9)
    den = d.denominator * p.denominator // _gcd(d.denominator, p.denominator)
    return _gcd(int(d * den), int(p * den)) / den


def _gcd(a: int, b: int) -> int:
    while b:
        a, b = b, a % b
    return a


def switch_tolerance(delta: float, period: float | None = None) -> float:
    """Half the spacing of ``time_grid``: the tolerance [s] of a time comparison between grid points."""
    return 0.5 * time_grid(delta, period)


def timeline(plan: Plan, t: Array, delta: float, samples: int, tolerance: float | None = None) -> Timeline:
    """Geometry at t + iδ, i = 0…samples (samples + 1 entries).

    ``tolerance`` [s] of the phase-switch comparisons: ``switch_tolerance(δ, period)`` in the closed loop;
    None keeps 1e-6·δ, which is exact only where t and the transition times carry no rounding (float64).
    """
    times = t + delta * jnp.arange(samples + 1)
    F = plan.pose.shape[0]
    tol = 1e-6 * delta if tolerance is None else tolerance
    # j: transitions completed by time τ
    done = times[:, None] >= plan.ds_end[None, :] - tol
    j = jnp.clip(jnp.sum(done, axis=1), 0, F - 1)
    start, end = plan.ds_start[j], plan.ds_end[j]
    in_ds = (times >= start - tol) & (times < end - tol) & (end > start + tol)
    # (5.12) with the slide from p_j to p_{j+1}: n/(D+1) at the n-th double-support sample
    span = jnp.where(in_ds, end - start, 1.0)
    s = jnp.where(in_ds, (times - start + delta) / (span + delta), 0.0)
    nxt = jnp.clip(j + 1, 0, F - 1)
    p, q = plan.pose[j], plan.pose[nxt]
    center = (1 - s)[:, None] * p[:, :2] + s[:, None] * q[:, :2]
    angle = p[:, 2] + s * wrap_angle(q[:, 2] - p[:, 2])
    half = (1 - s)[:, None] * plan.half_size[j] + s[:, None] * plan.half_size[nxt]
    return Timeline(times, j.astype(jnp.int32), s, in_ds, center, angle, half)
