"""Implicit differentiation of the QP solution through the KKT conditions on the active set.

At a solution (x, y) with active rows 𝒜 (bound b_𝒜 = u where y > 0, l where y < 0) the
KKT conditions F = (Px + q + A_𝒜ᵀ y_𝒜, A_𝒜 x − b_𝒜) = 0 hold. The implicit function
theorem gives the vector-Jacobian product from one solve with the symmetric KKT matrix
J = [[P, A_𝒜ᵀ], [A_𝒜, 0]]: with (v_x, v_y) = J⁻¹(x̄, ȳ_𝒜),

    q̄ = −v_x,   b̄_𝒜 = v_y,   P̄ = −½(v_x xᵀ + x v_xᵀ),   Ā_𝒜 = −(y_𝒜 v_xᵀ + v_y xᵀ).

This is the approach of OptNet and dQP. The active set follows OSQP's polishing rule
(lower active if z − l < −y, upper active if u − z < y). A small regularization
J_ε = J + ε diag(I, −I) keeps the factored matrix invertible on degenerate active sets (duplicate
rows, singular P); iterative refinement, v ← v + J_ε⁻¹((x̄, ȳ_𝒜) − J v), then removes the bias that
ε alone leaves on ill-conditioned J (each pass multiplies it by ε‖J_ε⁻¹‖; docs/deviations.md#kkt-refinement).
Instances that did not reach SOLVED get zero gradients.
"""

from __future__ import annotations

import jax.numpy as jnp
import jax.scipy.linalg as jsl
from jax import Array

from ismpc_jax.qp.problem import INFINITY, Status

__all__ = ["active_set", "kkt_vjp"]


def active_set(l: Array, u: Array, y: Array, z: Array) -> tuple[Array, Array]:
    """Masks (m,) of rows active at their upper and lower bound, OSQP's polishing rule."""
    upper = (u - z < y) & (u < INFINITY)
    lower = (z - l < -y) & (l > -INFINITY) & ~upper
    return upper, lower


def kkt_vjp(P: Array, A: Array, l: Array, u: Array, x: Array, y: Array, z: Array, status: Array,
            gx: Array, gy: Array, gz: Array, regularization: float,
            refinement_steps: int) -> tuple[Array, Array, Array, Array, Array]:
    """Cotangents (P̄, q̄, Ā, l̄, ū) of a solution's (x, y, z = Ax) cotangents (gx, gy, gz); ``refinement_steps``
    passes of iterative refinement against the unregularized KKT matrix."""
    m, n = A.shape
    dtype = x.dtype
    upper, lower = active_set(l, u, y, z)
    a = (upper | lower).astype(dtype)
    gx_total = gx + A.T @ gz  # z = Ax at the solution
    scale = 1.0 + jnp.max(jnp.abs(P), initial=0.0) + jnp.max(jnp.abs(A), initial=0.0) ** 2
    eps = max(regularization, float(jnp.finfo(dtype).eps) * 10) * scale
    # J: the inactive rows' block is −I (their v_y is 0); J_ε = J + ε diag(I, −I) is what is factored
    J = jnp.concatenate([jnp.concatenate([P, A.T * a[None, :]], axis=1),
                         jnp.concatenate([A * a[:, None], -jnp.diag(1 - a)], axis=1)], axis=0)
    J_eps = J + eps * jnp.diag(jnp.concatenate([jnp.ones(n, dtype), -jnp.ones(m, dtype)]))
    rhs = jnp.concatenate([gx_total, a * gy])
    lu = jsl.lu_factor(J_eps)
    v = jsl.lu_solve(lu, rhs)
    for _ in range(refinement_steps):  # v → J⁻¹ rhs: the error is multiplied by ε J_ε⁻¹ diag(I, −I) per pass
        v = v + jsl.lu_solve(lu, rhs - J @ v)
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
