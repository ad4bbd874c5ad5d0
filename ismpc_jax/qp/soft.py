"""Soft equality rows: an exact-penalty (ℓ1) relaxation of a QP's last equality rows with slack variables.

The QP  min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u, whose last k rows are equalities a_jᵀx = b_j, becomes

    min ½xᵀPx + qᵀx + w Σ_j (s_j⁺ + s_j⁻)
    s.t. l ≤ Ax − E(s⁺ − s⁻) ≤ u,  s⁺ ≥ 0,  s⁻ ≥ 0,

with E the (m, k) selection of the last k rows. It is feasible whenever the other rows are, and
s = s⁺ − s⁻ = a_jᵀx − b_j is the violation of the softened rows. The penalty is exact: if the
original QP is feasible with multipliers |y_j| < w on those rows, the relaxed one has the same
solution and s = 0 (Nocedal & Wright, Thm. 17.3). Solved by ``qp.solve`` (our ADMM), so the
relaxed solution, and s, are implicitly differentiable in every datum.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

__all__ = ["soften", "violation"]


def soften(P: Array, q: Array, A: Array, l: Array, u: Array, k: int, penalty: float | Array,
           quadratic: float | Array = 0.0) -> tuple[Array, ...]:
    """Relaxed (P (n+2k, n+2k), q, A (m+2k, n+2k), l, u) with the last k rows of A softened at weight ``penalty``.

    ``quadratic`` adds ½·quadratic·(s⁺² + s⁻²) to the cost: strongly convex in the slacks (ADMM converges
    faster); the penalty stays exact while |y_j| < penalty.
    """
    n, m = P.shape[0], A.shape[0]
    dtype = jnp.result_type(P, A, q, jnp.float32)
    E = jnp.zeros((m, k), dtype).at[m - k:, :].set(jnp.eye(k, dtype=dtype))
    zeros_nk = jnp.zeros((n, 2 * k), dtype)
    P_s = jnp.block([[P.astype(dtype), zeros_nk], [zeros_nk.T, quadratic * jnp.eye(2 * k, dtype=dtype)]])
    q_s = jnp.concatenate([q.astype(dtype), jnp.full((2 * k,), penalty, dtype)])
    slack_rows = jnp.concatenate([jnp.zeros((2 * k, n), dtype), jnp.eye(2 * k, dtype=dtype)], axis=1)
    A_s = jnp.concatenate([jnp.concatenate([A.astype(dtype), -E, E], axis=1), slack_rows], axis=0)
    l_s = jnp.concatenate([l.astype(dtype), jnp.zeros(2 * k, dtype)])
    u_s = jnp.concatenate([u.astype(dtype), jnp.full(2 * k, jnp.inf, dtype)])
    return P_s, q_s, A_s, l_s, u_s


def violation(x: Array, n: int, k: int) -> Array:
    """s = s⁺ − s⁻ (k,): the softened rows' violation a_jᵀx − b_j at a relaxed solution x (n + 2k,)."""
    return x[n:n + k] - x[n + k:n + 2 * k]
