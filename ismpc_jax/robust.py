"""Bounds of robust IS-MPC (Sect. 7.3–7.4): the restriction slope r, the tolerated disturbance, the tail error.

Plain functions of scalars, usable under ``jit``, ``vmap`` and ``grad``. Notation: η [1/s],
δ the MPC sampling time [s], T_c the control horizon [s], Δ_max the bound on |w − w_m^k|
and on |w_m^{k+1} − w_m^k| [m/s²] (7.1)–(7.2), 𝒯_max the tail error bound [m] (7.19), d the
ZMP box size [m].

Proposition 7 compares, from t_k to t_{k+1}, the room the restriction frees, 𝓡 (7.18), with
what the disturbance and the tail can take, 𝓦 + 𝒯 (7.16):

* 𝓡 = r δ (1 − e^{−ηT_c}) for R(t) = r t (7.18);
* 𝓦 ≤ Δ_max e^{ηδ}/η² (7.20), or Δ_max (e^{ηδ} − 1)/η² when the mid-range is constant
  (7.22, as corrected in docs/errata.md: the printed extra factor e^{ηδ} does not follow from (7.21));
* 𝒯 ≤ e^{−ηT_p} (1 − e^{−ηδ}) v_z^max / η (7.19).

The linear R must also stay within the box, r ≤ d/(2T_c) (7.7). With the nao-robust numbers
(d 0.05 m, T_c 1 s) that is 0.025 m/s, below the r = 0.071 m/s that (7.11) gives for the push
of Sect. 7.6, so :func:`saturated_restriction_gain` gives 𝓡 for the saturated restriction
R(t) = min(r t, s) that ``constraints.restriction`` also implements, and
:func:`min_saturated_restriction_slope` the smallest r for which it satisfies (7.16).

The QP this package solves is discrete: the ZMP is piecewise linear between samples and the
current sample x_z^k is not a decision variable. Repeating the proof on it (shift the plan of t_k
by one sample, and absorb 𝓦 + 𝒯 with the slack the restriction leaves on samples 1…C−1) gives
the room :func:`discrete_restriction_gain`, 𝓡_d = Σ_{j=1}^{C−1} c_j (R_{j+1} − R_j), with c_j the
weight of sample j in η∫_0^{T_c} e^{−ητ} x_z dτ. For the linear R it is r δ (1 − e^{−ηT_c} − c_0 − c_C):
the current sample's share c_0 = 1 − e^{−ηδ} − ((1 − e^{−ηδ})/(ηδ) − e^{−ηδ}) ≈ ηδ/2 is missing,
so the discrete QP needs a slope about 1/(1 − ηδ/2) times (7.11)/(7.21) (14 % more at δ = 0.05 s,
η = 5.45/s). :func:`min_discrete_restriction_slope` gives that slope, for the linear and the
saturated restriction.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ismpc_jax import constraints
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
    "discrete_restriction_gain",
    "min_discrete_restriction_slope",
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


def _sample_weights(eta: ArrayLike, delta: float, C: int) -> Array:
    """c_0 … c_C (C + 1,): weights of the ZMP samples in η∫_0^{Cδ} e^{−ητ} x_z dτ, x_z linear between samples."""
    return constraints.segment_weights(jnp.asarray(eta, float), delta, 0, C)


def discrete_restriction_gain(eta: ArrayLike, delta: float, C: int, slope: ArrayLike,
                              saturation: ArrayLike = jnp.inf) -> Array:
    """𝓡_d = Σ_{j=1}^{C−1} c_j (R((j+1)δ) − R(jδ)) [m] for R(t) = min(r t, s): the room of Prop. 7 in the discrete QP.

    Args:
        delta: MPC sampling time δ [s] (static); C: samples in the control horizon (static).
        saturation: s = d/2 − margin [m]; inf for the linear R.
    """
    c = _sample_weights(eta, delta, C)
    j = jnp.arange(1, C)
    R = lambda t: jnp.minimum(slope * t, saturation)  # noqa: E731
    return jnp.sum(c[1:C] * (R((j + 1) * delta) - R(j * delta)))


def min_discrete_restriction_slope(eta: ArrayLike, delta: float, C: int, delta_max: ArrayLike,
                                   tail_error_max: ArrayLike = 0.0, constant_midrange: ArrayLike = False,
                                   saturation: ArrayLike = jnp.inf) -> Array:
    """Smallest r [m/s] with 𝓡_d ≥ 𝓦 + 𝒯_max (see :func:`discrete_restriction_gain`); inf if no slope suffices.

    𝓡_d is piecewise linear in r, with breaks where R saturates at a sample, r = s/(mδ): the
    smallest crossing is found piece by piece, exactly (no iteration).
    """
    eta = jnp.asarray(eta, float)
    need = disturbance_term(eta, delta, delta_max, constant_midrange) + tail_error_max
    c = _sample_weights(eta, delta, C)
    S = jnp.concatenate([jnp.zeros(1, c.dtype), jnp.cumsum(c[1:C])])  # S[n] = Σ_{j=1}^{n} c_j, n = 0…C−1
    linear = need / (delta * S[C - 1])  # no saturation up to sample C
    s = jnp.asarray(saturation, c.dtype)
    # piece m = 1…C−1: R_j = r jδ for j ≤ m and R_{m+1} = s, i.e. r ∈ [s/((m+1)δ), s/(mδ)]
    m = jnp.arange(1, C)
    lo, hi = s / ((m + 1) * delta), s / (m * delta)
    gain = lambda r: r * delta * S[m - 1] + c[m] * (s - r * m * delta)  # noqa: E731
    g_lo, g_hi = gain(lo), gain(hi)
    cross = lo + (hi - lo) * jnp.clip((need - g_lo) / jnp.where(g_hi != g_lo, g_hi - g_lo, 1.0), 0.0, 1.0)
    ok = (g_lo >= need) | ((g_hi >= need) & (g_hi > g_lo))
    candidate = jnp.where(g_lo >= need, lo, cross)
    pieces = jnp.min(jnp.where(ok, candidate, jnp.inf))
    saturating = jnp.where(jnp.isfinite(s), jnp.minimum(pieces, jnp.where(linear * C * delta <= s, linear, jnp.inf)), linear)
    return saturating


def given_slope_unused(rb) -> str | None:
    """Why the given r (``robust.restriction_slope``) does not reach the closed loop; None when it does.

    r matters only with ``robust.slope_rule = "given"`` (the other rules compute it from the bounds)
    and a restriction (``robust.restriction`` other than "none"). ``rb``: the [robust] section.
    """
    if rb.slope_rule != "given":
        return (f"robust.slope_rule = {rb.slope_rule!r} computes r from the bounds, so the given r is unused; "
                "set robust.slope_rule = 'given'")
    if rb.restriction == "none":
        return "robust.restriction = 'none': r has no effect; set 'linear' or 'saturated'"
    return None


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
