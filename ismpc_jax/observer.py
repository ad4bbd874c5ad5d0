"""Disturbance observer of Sect. 7.5: the perturbed LIP extended with ẅ = 0, (7.23)–(7.24).

State x = (x_c, ẋ_c, x_z, w, ẇ) per axis, input ẋ_z, measurements y = (x_c, x_z). The model is
discretized exactly at the control period T (matrix exponential of the augmented continuous
model, input held over T), and the observer runs in that discrete time:

    correct:  x̂_{k|k} = x̂_{k|k−1} + M (y_k − C x̂_{k|k−1})
    predict:  x̂_{k+1|k} = A_d x̂_{k|k} + B_d ẋ_z^k

so that ŵ_{k|k} (the estimate that uses y_k) enters the stability constraint (7.3) at t_k. The
estimation error obeys e_{k+1|k} = (A_d − L C) e_{k|k−1} with L = A_d M.

Why discrete pole placement: with exact discretization the sampled error dynamics are exactly
A_d − L C whenever w is piecewise linear (ẅ = 0 holds over each period), so placing their
eigenvalues at z_i = e^{p_i T} gives the continuous poles p_i of the config *exactly* at the
samples. Placing poles of the continuous (7.24) and then discretizing would hold y constant over
each period, which the measurements are not, and leave the sampled error dynamics only close to
the design.

Placement: the measured x_z is a pure integrator of the known input, so the x_z innovation is
used to cancel the x_z error's coupling into (x_c, ẋ_c) and to place one pole (the last of the
config) on x_z; the other four are placed on (x_c, ẋ_c, w, ẇ) observed through x_c by
Ackermann's formula. A_d − L C is then block triangular with exactly the requested spectrum.
Ackermann runs in the δ-operator form (A_d − I)/T, which stays well conditioned for small T.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.scipy.linalg import expm
from jax.typing import ArrayLike

from ismpc_jax._pytree import pytree_dataclass

__all__ = ["Observer", "augmented_model", "discretize", "place", "design", "initial_state", "measure", "correct",
           "predict", "error_matrix", "STATE"]

STATE = ("x_c", "ẋ_c", "x_z", "w", "ẇ")
# (x_c, ẋ_c, w, ẇ) inside the augmented state; a NumPy constant, so that importing the package starts no JAX
# backend (jax.distributed.initialize must come first: ismpc_jax.distributed)
_SUB = np.array([0, 1, 3, 4])
_ZMP = 2


@pytree_dataclass
class Observer:
    """Discrete observer at period T: A_d (5, 5), B_d (5,), C (2, 5), correction gain M (5, 2)."""

    a: Array
    b: Array
    c: Array
    gain: Array


def augmented_model(eta: ArrayLike) -> tuple[Array, Array, Array]:
    """(A (5, 5), B (5,), C (2, 5)) of (7.23) for state (x_c, ẋ_c, x_z, w, ẇ), input ẋ_z, outputs (x_c, x_z)."""
    e2 = jnp.asarray(eta, float) ** 2
    a = jnp.zeros((5, 5), e2.dtype)
    a = a.at[0, 1].set(1.0).at[1, 0].set(e2).at[1, 2].set(-e2).at[1, 3].set(1.0).at[3, 4].set(1.0)
    b = jnp.zeros(5, e2.dtype).at[2].set(1.0)
    c = jnp.zeros((2, 5), e2.dtype).at[0, 0].set(1.0).at[1, 2].set(1.0)
    return a, b, c


def discretize(eta: ArrayLike, period: ArrayLike) -> tuple[Array, Array, Array]:
    """Exact discretization over T: (A_d = e^{AT} (5, 5), B_d = ∫₀ᵀ e^{Aτ}dτ B (5,), Γ = ∫₀ᵀ e^{Aτ}dτ (5, 5)).

    One exponential of the block matrix [[A, I], [0, 0]] T gives e^{AT} and Γ together.
    """
    a, b, _ = augmented_model(eta)
    T = jnp.asarray(period, a.dtype)
    block = jnp.zeros((10, 10), a.dtype).at[:5, :5].set(a).at[:5, 5:].set(jnp.eye(5, dtype=a.dtype))
    full = expm(block * T)
    a_d, gamma = full[:5, :5], full[:5, 5:]
    return a_d, gamma @ b, gamma


def _ackermann(a: Array, c: Array, roots: Array) -> Array:
    """Gain l (n,) with eig(a − l cᵀ) = roots, for a single output c (n,): l = φ(a) O⁻¹ e_n."""
    n = a.shape[0]
    rows = [c]
    for _ in range(n - 1):
        rows.append(rows[-1] @ a)
    obs = jnp.stack(rows)  # observability matrix
    coef = jnp.poly(roots).real.astype(a.dtype)  # φ(s) = Σ coef_i s^{n−i}
    phi = jnp.zeros_like(a)
    power = jnp.eye(n, dtype=a.dtype)
    for i in range(n, -1, -1):
        phi = phi + coef[i] * power
        power = power @ a
    e_n = jnp.zeros(n, a.dtype).at[-1].set(1.0)
    return phi @ jnp.linalg.solve(obs, e_n)


def place(eta: ArrayLike, period: ArrayLike, poles: ArrayLike) -> tuple[Array, Array]:
    """Gains (L (5, 2), M (5, 2)) with eig(A_d − L C) = e^{p_i T} for the continuous poles p_i (5,) [1/s].

    poles[:4] go to (x_c, ẋ_c, w, ẇ) through the x_c innovation, poles[4] to x_z; M = A_d⁻¹ L.
    """
    a_d, _, gamma = discretize(eta, period)
    a_c, _, _ = augmented_model(eta)
    T = jnp.asarray(period, a_d.dtype)
    poles = jnp.asarray(poles, a_d.dtype)
    z = jnp.exp(poles * T)
    # δ-operator form of the (x_c, ẋ_c, w, ẇ) block: (A_d − I)/T = A Γ / T, with no cancellation
    a_delta = (a_c @ gamma / T)[_SUB][:, _SUB]
    c1 = jnp.zeros(4, a_d.dtype).at[0].set(1.0)
    l_sub = T * _ackermann(a_delta, c1, (z[:4] - 1) / T)
    gain = jnp.zeros((5, 2), a_d.dtype)
    gain = gain.at[_SUB, 0].set(l_sub)
    gain = gain.at[_SUB, 1].set(a_d[_SUB, _ZMP])  # cancels the x_z error in the other rows
    gain = gain.at[_ZMP, 1].set(1.0 - z[4])
    # A_d⁻¹ = e^{−AT} exactly
    correction = expm(-a_c * T) @ gain
    return gain, correction


def design(eta: ArrayLike, period: ArrayLike, poles: ArrayLike) -> Observer:
    """The observer at control period T [s] with continuous poles (5,) [1/s]."""
    a_d, b_d, _ = discretize(eta, period)
    _, _, c = augmented_model(eta)
    _, correction = place(eta, period, poles)
    return Observer(a_d, b_d, c.astype(a_d.dtype), correction)


def error_matrix(obs: Observer) -> Array:
    """A_d − A_d M C (5, 5): the sampled estimation-error dynamics of the predicted estimate."""
    return obs.a - obs.a @ obs.gain @ obs.c


def initial_state(lip_state: ArrayLike) -> Array:
    """x̂ (…, 5) from a LIP state (…, 3) = (x_c, ẋ_c, x_z), with ŵ = ẇ̂ = 0."""
    s = jnp.asarray(lip_state)
    return jnp.concatenate([s, jnp.zeros(s.shape[:-1] + (2,), s.dtype)], axis=-1)


def measure(lip_state: ArrayLike) -> Array:
    """Measurements y = (x_c, x_z) (…, 2) of a LIP state (…, 3)."""
    s = jnp.asarray(lip_state)
    return jnp.stack([s[..., 0], s[..., 2]], axis=-1)


def correct(obs: Observer, estimate: Array, measurement: Array) -> Array:
    """x̂_{k|k} (5,) from x̂_{k|k−1} (5,) and y_k (2,)."""
    return estimate + obs.gain @ (measurement - obs.c @ estimate)


def predict(obs: Observer, estimate: Array, zmp_velocity: Array) -> Array:
    """x̂_{k+1|k} (5,) from x̂_{k|k} (5,) and the applied ẋ_z^k [m/s] held over the period."""
    return obs.a @ estimate + obs.b * zmp_velocity
