"""Bounds of robust IS-MPC (Sect. 7.3–7.4): the restriction slope r, the tolerated disturbance, the tail error.

Plain functions of scalars, usable under ``jit``, ``vmap`` and ``grad``. Notation: η [1/s],
δ the MPC sampling time [s], T_c the control horizon [s], Δ_max the bound on |w − w_m^k|
and on |w_m^{k+1} − w_m^k| [m/s²] (7.1)–(7.2), 𝒯_max the tail error bound [m] (7.19), d the
ZMP box size [m].

Proposition 7 compares, from t_k to t_{k+1}, the room the restriction frees, 𝓡 (7.18), with
what the disturbance and the tail can take, 𝓦 + 𝒯 (7.16):

* 𝓡 = r δ (1 − e^{−ηT_c}) for R(t) = r t (7.18);
* 𝓦 ≤ Δ_max e^{ηδ}/η² (7.20), or Δ_max (e^{ηδ} − 1)/η² when the mid-range is constant
  (7.22, as corrected in NOTES.md: the printed extra factor e^{ηδ} does not follow from (7.21));
* 𝒯 ≤ e^{−ηT_p} (1 − e^{−ηδ}) v_z^max / η (7.19).

The linear R must also stay within the box, r ≤ d/(2T_c) (7.7). With the nao-robust numbers
(d 0.05 m, T_c 1 s) that is 0.025 m/s, below the r = 0.071 m/s that (7.11) gives for the push
of Sect. 7.6, so :func:`saturated_restriction_gain` gives 𝓡 for the saturated restriction
R(t) = min(r t, s) that ``constraints.restriction`` also implements, and
:func:`min_saturated_restriction_slope` the smallest r for which it satisfies (7.16).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ismpc_jax.config import Config

__all__ = [
    "restriction_gain",
    "disturbance_term",
    "min_restriction_slope",
    "max_restriction_slope",
    "max_tolerated_disturbance",
    "tail_error_bound",
    "saturated_restriction_gain",
    "min_saturated_restriction_slope",
    "restriction_slope",
]


def restriction_gain(eta: ArrayLike, delta: ArrayLike, T_c: ArrayLike, slope: ArrayLike) -> Array:
    """𝓡 = r δ (1 − e^{−ηT_c}) [m] of the linear restriction over one step, (7.18)."""
    return slope * delta * (1 - jnp.exp(-eta * T_c))


def disturbance_term(eta: ArrayLike, delta: ArrayLike, delta_max: ArrayLike, constant_midrange: ArrayLike = False) -> Array:
    """Bound on 𝓦 [m]: Δ_max e^{ηδ}/η² (7.20), or Δ_max (e^{ηδ} − 1)/η² for a constant mid-range (7.22)."""
    grow = jnp.exp(eta * delta)
    return delta_max * jnp.where(constant_midrange, grow - 1, grow) / eta**2


def min_restriction_slope(eta: ArrayLike, delta: ArrayLike, T_c: ArrayLike, delta_max: ArrayLike,
                          tail_error_max: ArrayLike = 0.0, constant_midrange: ArrayLike = False) -> Array:
    """Smallest slope r [m/s] of R(t) = r t that Proposition 7 allows: (7.11), or (7.21) for a constant mid-range.

    r ≥ (Δ_max e^{ηδ}/η² + 𝒯_max) / (δ (1 − e^{−ηT_c}))   (7.11)
    r ≥ (Δ_max (e^{ηδ} − 1)/η² + 𝒯_max) / (δ (1 − e^{−ηT_c}))   (7.21)
    """
    return (disturbance_term(eta, delta, delta_max, constant_midrange) + tail_error_max) / restriction_gain(eta, delta, T_c, 1.0)


def max_restriction_slope(d: ArrayLike, T_c: ArrayLike) -> Array:
    """Largest slope r = d/(2T_c) [m/s] for which R(t) = r t stays within the box over T_c, (7.7)."""
    return jnp.asarray(d) / (2 * jnp.asarray(T_c))


def max_tolerated_disturbance(eta: ArrayLike, delta: ArrayLike, T_c: ArrayLike, d: ArrayLike,
                              tail_error_max: ArrayLike = 0.0, constant_midrange: ArrayLike = False) -> Array:
    """Largest Δ_max [m/s²] with a linear R: where (7.11) (or (7.21)) meets (7.7); 0 if the tail error alone exceeds it."""
    room = restriction_gain(eta, delta, T_c, max_restriction_slope(d, T_c)) - tail_error_max
    return jnp.maximum(room, 0.0) / disturbance_term(eta, delta, 1.0, constant_midrange)


def tail_error_bound(eta: ArrayLike, delta: ArrayLike, T_p: ArrayLike, v_max: ArrayLike) -> Array:
    """𝒯_max = e^{−ηT_p} (1 − e^{−ηδ}) v_z^max / η [m], (7.19); v_max the largest tail ZMP velocity [m/s]."""
    return jnp.exp(-eta * T_p) * (1 - jnp.exp(-eta * delta)) * v_max / eta


def saturated_restriction_gain(eta: ArrayLike, delta: ArrayLike, T_c: ArrayLike, slope: ArrayLike,
                               saturation: ArrayLike) -> Array:
    """𝓡 [m] of (7.17) for R(t) = min(r t, s), s = d/2 − margin [m].

    With T_s = s/r the saturation time: R(τ + δ) − R(τ) is rδ up to T_s − δ, falls linearly to 0
    at T_s, and the integral gives 𝓡 = r (δ − e^{−ηT_s}(e^{ηδ} − 1)/η). When T_s ≥ T_c the
    restriction is linear over the horizon and 𝓡 is (7.18). 𝓡 is not monotone in r: a steep
    restriction saturates early and frees little room.
    """
    slope = jnp.asarray(slope)
    safe = jnp.where(slope > 0, slope, 1.0)
    t_sat = jnp.where(slope > 0, saturation / safe, jnp.inf)
    early = slope * (delta - jnp.exp(-eta * jnp.minimum(t_sat, T_c)) * jnp.expm1(eta * delta) / eta)
    return jnp.where(t_sat >= T_c, restriction_gain(eta, delta, T_c, slope), early)


def min_saturated_restriction_slope(eta: ArrayLike, delta: ArrayLike, T_c: ArrayLike, saturation: ArrayLike,
                                    delta_max: ArrayLike, tail_error_max: ArrayLike = 0.0,
                                    constant_midrange: ArrayLike = False, iterations: int = 60) -> Array:
    """Smallest r [m/s] with saturated_restriction_gain ≥ 𝓦 + 𝒯_max (Prop. 7's condition (7.16)); inf if none.

    Bisection on [0, r*], r* the slope that maximizes 𝓡: there 𝓡' = 0, i.e. e^{−x}(1 + x) = ηδ/(e^{ηδ} − 1)
    with x = ηs/r (solved by bisection too). Differentiable only through the returned value's
    dependence being piecewise; use it for design, not inside a loss.
    """
    need = disturbance_term(eta, delta, delta_max, constant_midrange) + tail_error_max
    target = eta * delta / jnp.expm1(eta * delta)  # < 1

    def solve_x(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        above = jnp.exp(-mid) * (1 + mid) > target  # g(x) decreases in x
        return jnp.where(above, mid, lo), jnp.where(above, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, solve_x, (jnp.zeros_like(target), 50.0 + jnp.zeros_like(target)))
    r_peak = eta * saturation / (0.5 * (lo + hi))
    # the linear regime (r ≤ s/T_c) is increasing too: search up to the larger of the two
    r_top = jnp.maximum(r_peak, saturation / T_c)
    gain = lambda r: saturated_restriction_gain(eta, delta, T_c, r, saturation)  # noqa: E731

    def solve_r(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        enough = gain(mid) >= need
        return jnp.where(enough, lo, mid), jnp.where(enough, mid, hi)

    lo, hi = jax.lax.fori_loop(0, iterations, solve_r, (jnp.zeros_like(r_top), r_top))
    return jnp.where(gain(r_top) >= need, hi, jnp.inf)


def restriction_slope(cfg: Config, eta: ArrayLike) -> Array:
    """The slope r [m/s] the closed loop uses, per ``robust.slope_rule`` ("given", "prop7" (7.11), "corollary1" (7.21)).

    The bounds use δ = mpc.sampling_time, T_c, Δ_max = robust.disturbance_range and
    𝒯_max from (7.19) with v_z^max = robust.tail_velocity_max and T_p.
    """
    rb, m = cfg.robust, cfg.mpc
    if rb.slope_rule == "given":
        return jnp.asarray(rb.restriction_slope)
    tail = tail_error_bound(eta, m.sampling_time, m.preview_horizon, rb.tail_velocity_max)
    return min_restriction_slope(eta, m.sampling_time, m.control_horizon, rb.disturbance_range, tail,
                                 rb.slope_rule == "corollary1")
