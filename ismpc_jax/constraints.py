"""Constraint rows of the condensed IS-MPC QP in the ZMP velocities.

* ZMP constraints (5.10) and (5.12): bounds of the rotated cumulative-sum rows of
  ``qp.structured`` (the matrix part is fixed; only the bounds depend on the footsteps and the
  state), with the optional ZMP restriction R(t) of (7.8).
* The stability constraint, one equality row per axis, aᵀU = b:
  - "truncated" (5.21) and "periodic" (5.26): velocity form, a_i = e^{−iηδ};
  - "anticipative": the form (5.29) that Propositions 4, 5 and 7 analyse. The tail is the
    *position* trajectory of the midpoint of the ZMP constraints up to T_p, then a truncated
    or periodic residual; x_u^k = η∫_{t_k}^{t_{k+C}} e^{−η(τ−t_k)} x_z dτ + η∫_{t_{k+C}}^∞ e^{−η(τ−t_k)} x̃_z dτ,
    exact for the piecewise-linear ZMP (5.6);
  - "anticipative_velocity": the velocity form printed in Sect. 5.4.1, where the tail's ZMP
    velocities are those of the midpoint trajectory, so that its positions start from x_z^{k+C}.
  The known disturbance enters as in (7.3): x_u → x_u + w/η².
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax.timeline import Timeline

__all__ = [
    "TAILS",
    "stability_gain",
    "segment_weights",
    "stability_weights",
    "tail_integral",
    "stability_rhs",
    "restriction",
    "zmp_bounds",
]

TAILS = ("truncated", "periodic", "anticipative", "anticipative_velocity")


def stability_gain(eta: Array, delta: float) -> Array:
    """η / (1 − e^{−ηδ}) [1/s] of (5.18)."""
    return eta / (1 - jnp.exp(-eta * delta))


def segment_weights(eta: Array, delta: float, first: int, last: int) -> Array:
    """Coefficients (last − first + 1,) of z_first … z_last in η∫_{first·δ}^{last·δ} e^{−ητ} x_z(τ) dτ, x_z linear between samples.

    Over sample interval i the integral is e^{−iηδ}((α − β) z_i + β z_{i+1}) with α = 1 − e^{−ηδ},
    β = α/(ηδ) − e^{−ηδ}.
    """
    e = jnp.exp(-eta * delta)
    alpha = 1 - e
    beta = alpha / (eta * delta) - e
    decay = jnp.exp(-jnp.arange(first, last) * eta * delta)
    coef = jnp.zeros(last - first + 1, decay.dtype)
    coef = coef.at[:-1].add(decay * (alpha - beta))
    return coef.at[1:].add(decay * beta)


def stability_weights(eta: Array, delta: float, C: int, tail: str = "truncated") -> Array:
    """Coefficients a (C,) of the stability row aᵀU = b for one axis.

    Velocity forms: a_i = e^{−iηδ} (5.19). Position form ("anticipative"): a_l = δ Σ_{j>l} c_j with
    c_j the coefficient of z_j in η∫_0^{T_c} e^{−ητ} x_z dτ, since z_j = z_0 + δ Σ_{l<j} u_l.
    """
    if tail in ("truncated", "periodic", "anticipative_velocity"):
        return jnp.exp(-jnp.arange(C) * eta * delta)
    if tail == "anticipative":
        coef = segment_weights(eta, delta, 0, C)
        tail_sums = jnp.cumsum(coef[::-1])[::-1]  # Σ_{j≥l} c_j
        return delta * tail_sums[1:]
    raise ValueError(f"tail = {tail!r}: must be one of {TAILS}")


def tail_integral(tl: Timeline, eta: Array, delta: float, C: int, P: int) -> Array:
    """η∫_{t_{k+C}}^{t_{k+P}} e^{−η(τ−t_k)} x̃_z(τ) dτ (2,) for the midpoint trajectory x̃_z (linear between samples)."""
    return segment_weights(eta, delta, C, P) @ tl.center[C:P + 1]


def stability_rhs(unstable: Array, zmp: Array, tl: Timeline, eta: Array, delta: float, C: int, P: int, tail: str,
                  residual: str, disturbance: Array | None = None) -> Array:
    """Right-hand side b (2,) of the stability rows for x and y (see ``stability_weights`` for a).

    Args:
        unstable: x_u^k (2,) = x_c + ẋ_c/η.
        zmp: x_z^k (2,).
        tail: one of TAILS.
        residual: tail after T_p for the anticipative tails: "truncated", or "periodic" with period T_p.
        disturbance: w (2,) [m/s²] the controller accounts for, (7.3); None for none.
    """
    xu = unstable if disturbance is None else unstable + disturbance / eta**2
    gain = stability_gain(eta, delta)
    if tail == "truncated":
        return gain * (xu - zmp)
    if tail == "periodic":
        return gain * (1 - jnp.exp(-eta * delta * C)) * (xu - zmp)
    if tail == "anticipative_velocity":
        centre = tl.center[C:P + 1]
        velocity = jnp.diff(centre, axis=0) / delta
        ant = jnp.exp(-jnp.arange(C, P) * eta * delta) @ velocity
        if residual == "truncated":
            return gain * (xu - zmp) - ant
        return (1 - jnp.exp(-eta * delta * P)) * gain * (xu - zmp) - ant
    if tail == "anticipative":
        decision_zmp = 1 - jnp.exp(-eta * delta * C)  # coefficient of z_0 in the control-horizon integral
        rest = tail_integral(tl, eta, delta, C, P)
        end = jnp.exp(-eta * delta * P)
        if residual == "truncated":  # x̃_z stays at the last midpoint after T_p
            return xu - decision_zmp * zmp - rest - end * tl.center[P]
        # periodic residual: velocities repeat with period T_p, so (1 − e^{−ηT_p}) x_u = I + e^{−ηT_p}(x̃_z(T_p) − z_0)
        return (1 - end) * xu - decision_zmp * zmp - rest - end * (tl.center[P] - zmp)
    raise ValueError(f"tail = {tail!r}: must be one of {TAILS}")


def restriction(times: Array, slope: Array, half_size: Array, kind: str, margin: Array) -> Array:
    """ZMP restriction R(t − t_k) of (7.6)/(7.8) per sample and axis; shape times.shape + (2,).

    "linear": R = r t; "saturated": min(r t, d/2 − margin), so that the box never empties
    (with the thesis's r = 0.071 m/s and d = 0.05 m a linear R(t) empties it after 0.35 s).
    """
    lin = slope * times[..., None]
    if kind == "none":
        return jnp.zeros_like(half_size)
    if kind == "linear":
        return jnp.minimum(lin, half_size)
    if kind == "saturated":
        return jnp.minimum(lin, jnp.maximum(half_size - margin, 0.0))
    raise ValueError(f"restriction = {kind!r}: must be 'none', 'linear' or 'saturated'")


def zmp_bounds(tl: Timeline, zmp: Array, C: int, shrink: Array | None = None, half_size: Array | None = None,
               offset: Array | None = None) -> tuple[Array, Array, Array]:
    """Bounds of the ZMP rows for samples 1…C and their angles.

    Row layout (qp.structured): rotated-x rows for i = 1…C, then rotated-y rows. Row i bounds
    R_iᵀ(p_i) where p_i = x_z^{k+i} − x_z^k, so that −h ≤ R_iᵀ(x_z^{k+i} − c_i) ≤ h becomes
    R_iᵀ(c_i − x_z^k) − h ≤ R_iᵀ p_i ≤ R_iᵀ(c_i − x_z^k) + h.

    Args:
        zmp: x_z^k (2,).
        shrink: (C, 2) restriction subtracted from the half sizes, or None.
        half_size: (C, 2) half sizes to use instead of the timeline's (``zmp_geometry.ZmpBox.half_size``,
            already restricted: then ``shrink`` must be None).
        offset: (C, 2) world-frame offset of the box centres (``zmp_geometry.ZmpBox.offset``), or None.
    Returns (l (2C,), u (2C,), angles (C,)).
    """
    centre = tl.center[1:C + 1]
    if offset is not None:
        centre = centre + offset
    angle = tl.angle[1:C + 1]
    half = tl.half_size[1:C + 1] if half_size is None else half_size
    if shrink is not None:
        half = jnp.maximum(half - shrink, 0.0)
    c, s = jnp.cos(angle), jnp.sin(angle)
    rel = centre - zmp
    rx = c * rel[:, 0] + s * rel[:, 1]
    ry = -s * rel[:, 0] + c * rel[:, 1]
    lo = jnp.concatenate([rx - half[:, 0], ry - half[:, 1]])
    hi = jnp.concatenate([rx + half[:, 0], ry + half[:, 1]])
    return lo, hi, angle
