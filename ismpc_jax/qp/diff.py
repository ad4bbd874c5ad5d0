"""Implicit differentiation of the QP solution through the KKT conditions on the active set.

At a solution (x, y) with active rows 𝒜 (bound b_𝒜 = u where y > 0, l where y < 0) the
KKT conditions F = (Px + q + A_𝒜ᵀ y_𝒜, A_𝒜 x − b_𝒜) = 0 hold. The implicit function
theorem gives the vector-Jacobian product from one solve with the symmetric KKT matrix
J = [[P, A_𝒜ᵀ], [A_𝒜, 0]]: with (v_x, v_y) = J⁻¹(x̄, ȳ_𝒜),

    q̄ = −v_x,   b̄_𝒜 = v_y,   P̄ = −½(v_x xᵀ + x v_xᵀ),   Ā_𝒜 = −(y_𝒜 v_xᵀ + v_y xᵀ).

This is the approach of OptNet and dQP. The active set follows OSQP's polishing rule
(lower active if z − l < −y, upper active if u − z < y). A small regularization keeps J
invertible on degenerate active sets (duplicate rows, singular P). Instances that did not
reach SOLVED get zero gradients.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax.qp.problem import INFINITY, Status

__all__ = ["active_set", "kkt_vjp"]


def active_set(l: Array, u: Array, y: Array, z: Array) -> tuple[Array, Array]:
    """Masks (m,) of rows active at their upper and lower bound, OSQP's polishing rule."""
    upper = (u - z < y) & (u < INFINITY)
    lower = (z - l < -y) & (l > -INFINITY) & ~upper
    return upper, lower


def kkt_vjp(P: Array, A: Array, l: Array, u: Array, x: Array, y: Array, z: Array, status: Array,
            gx: Array, gy: Array, gz: Array, regularization: float) -> tuple[Array, Array, Array, Array, Array]:
    """Cotangents (P̄, q̄, Ā, l̄, ū) of a solution's (x, y, z = Ax) cotangents (gx, gy, gz)."""
    m, n = A.shape
    dtype = x.dtype
    upper, lower = active_set(l, u, y, z)
    a = (upper | lower).astype(dtype)
    gx_total = gx + A.T @ gz  # z = Ax at the solution
    scale = 1.0 + jnp.max(jnp.abs(P), initial=0.0) + jnp.max(jnp.abs(A), initial=0.0) ** 2
    eps = max(regularization, float(jnp.finfo(dtype).eps) * 10) * scale
    top = jnp.concatenate([P + eps * jnp.eye(n, dtype=dtype), A.T * a[None, :]], axis=1)
    bottom = jnp.concatenate([A * a[:, None], -jnp.diag((1 - a) + eps)], axis=1)
    J = jnp.concatenate([top, bottom], axis=0)
    rhs = jnp.concatenate([gx_total, a * gy])
    v = jnp.linalg.solve(J, rhs)
    vx, vy = v[:n], v[n:] * a
    ya = y * a
    dq = -vx
    dP = -0.5 * (jnp.outer(vx, x) + jnp.outer(x, vx))
    dA = -(jnp.outer(ya, vx) + jnp.outer(vy, x)) + jnp.outer(gz, x)
    du = jnp.where(upper, vy, 0.0)
    dl = jnp.where(lower, vy, 0.0)
    ok = (status == Status.SOLVED) & jnp.all(jnp.isfinite(v))
    zero = lambda g: jnp.where(ok, g, jnp.zeros_like(g))  # noqa: E731
    return zero(dP), zero(dq), zero(dA), zero(dl), zero(du)
