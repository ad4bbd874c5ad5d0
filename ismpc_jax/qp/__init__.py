"""Our QP solver: OSQP-style ADMM, dense or structured, jit-compiled, batched and differentiable.

Solves  min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u  with P ⪰ 0. Rows with l = u are equalities;
bounds may be ±inf.

* ``solve(P, q, A, l, u, settings, warm_start)``: one call, differentiable in (P, q, A, l, u).
* ``factor(P, A, l, u, settings)`` then ``solve_factored(factor, q, l, u, settings, warm_start)``:
  factor once, solve many times. A factor built outside ``vmap`` and passed with
  ``in_axes=None`` is shared by the batch, which turns each mat-vec into a matrix product.
  ``solve_factored`` is differentiable in (q, l, u).

Accuracy: in float64 the solver reaches whatever ``eps_abs``/``eps_rel`` asks (tests use
1e-9 against OSQP). In float32 the residuals bottom out near 1e-5 relative to the data
scale with ``linear_solver = "cholesky"``; an explicit inverse in float32 needs
``refinement_steps = 1`` to reach the default 1e-4 on ill-conditioned problems.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import replace as _replace
from ismpc_jax.qp import admm, diff
from ismpc_jax.qp.operators import DenseOperator, Operator, StructuredOperator, factor, ruiz_equilibration, row_steps
from ismpc_jax.qp.problem import (
    INFINITY,
    Solution,
    Status,
    WarmStart,
    check_shapes,
    check_values,
    check_warm_start,
    full_precision,
    input_status,
    is_concrete,
)
from ismpc_jax.qp.settings import Settings

__all__ = [
    "Settings",
    "Solution",
    "Status",
    "WarmStart",
    "Operator",
    "StructuredOperator",
    "DenseOperator",
    "factor",
    "solve",
    "solve_factored",
    "solve_operator",
    "objective",
    "ruiz_equilibration",
    "row_steps",
]


def objective(P: Array, q: Array, x: Array) -> Array:
    """½xᵀPx + qᵀx."""
    return 0.5 * x @ (P @ x) + q @ x


def _clean_bounds(l: Array, u: Array) -> tuple[Array, Array]:
    """Bounds beyond ±INFINITY become ±inf (OSQP's convention)."""
    l = jnp.where(l <= -INFINITY, -jnp.inf, l)
    u = jnp.where(u >= INFINITY, jnp.inf, u)
    return l, u


def _warm(warm: WarmStart | None, n: int, m: int, dtype) -> tuple[Array, Array, Array]:
    warm = warm or WarmStart()
    vals = []
    for v, size in ((warm.x, n), (warm.z, m), (warm.y, m)):
        v = jnp.zeros(size, dtype) if v is None else jnp.asarray(v, dtype)
        vals.append(jnp.where(jnp.isfinite(v), v, 0.0))
    return tuple(vals)


@full_precision
def solve_operator(op: Operator, q: Array, l: Array, u: Array, settings: Settings, warm_start: WarmStart | None = None,
                   status0: Array | None = None, return_operator: bool = False, shift: Array | None = None):
    """Run ADMM on any ``Operator`` (see ``operators.py``); unscaled in, unscaled out. Not differentiable.

    Args:
        shift: a reference point x_ref (n,). ADMM then runs on x' = x − x_ref (q' = q + P x_ref,
            bounds minus A x_ref). The iterates are the same in exact arithmetic; in float32 the
            shifted quantities are small, which removes the cancellation that limits accuracy when
            the constraint values are large (IS-MPC: ZMP displacements over the horizon).
        return_operator: also return the operator after ρ adaptation, so that a receding-horizon
            loop can start its next solve from the adapted ρ.
    """
    n = op.D.shape[0]
    m = op.E.shape[0]
    check_warm_start(warm_start, n, m)
    dtype = q.dtype
    l, u = _clean_bounds(l, u)
    x0, z0, y0 = _warm(warm_start, n, m, dtype)
    if warm_start is not None and warm_start.x is not None and warm_start.z is None:
        z0 = op.matvec(x0 / op.D) / op.E  # as OSQP: a warm x alone starts z at Ax
    if shift is not None:
        # unscaled A x_ref and P x_ref through the scaled operator: A = E⁻¹ Ā D⁻¹, P = c⁻¹ D⁻¹ P̄ D⁻¹
        a_ref = op.matvec(shift / op.D) / op.E
        p_ref = op.pmatvec(shift / op.D) / (op.c * op.D)
        q = q + p_ref
        l, u = l - a_ref, u - a_ref
        x0, z0 = x0 - shift, z0 - a_ref
    qs, ls, us = op.c * op.D * q, op.E * l, op.E * u
    it, op_final = admm.run(op, qs, ls, us, settings, x0 / op.D, op.E * z0, op.c * y0 / op.E, status0)
    x = op.D * it.x
    z = it.z / op.E
    y = op.E * it.y / op.c
    if shift is not None:
        x, z = x + shift, z + a_ref
    finite = lambda v: jnp.where(jnp.isfinite(v), v, 0.0)  # noqa: E731
    sol = Solution(finite(x), finite(y), finite(z), it.status, it.iterations, it.primal_residual, it.dual_residual)
    return (sol, op_final) if return_operator else sol


# ----------------------------------------------------------------------------------------
# dense solve, differentiable in (P, q, A, l, u)
# ----------------------------------------------------------------------------------------
@full_precision
def _solve_dense(P, q, A, l, u, settings: Settings, warm: WarmStart | None) -> Solution:
    dtype = jnp.result_type(P, q, A, l, u, jnp.float32)
    P, q, A, l, u = (jnp.asarray(v, dtype) for v in (P, q, A, l, u))
    status0 = input_status(P, q, A, l, u)
    ok = status0 == Status.UNSOLVED
    # invalid input never reaches the factorization as NaN: substitute a harmless problem
    n, m = q.shape[0], l.shape[0]
    P_ = jnp.where(ok, P, jnp.eye(n, dtype=dtype))
    A_ = jnp.where(ok, A, jnp.zeros_like(A))
    q_ = jnp.where(ok, q, 0.0)
    l_ = jnp.where(ok, l, -jnp.inf)
    u_ = jnp.where(ok, u, jnp.inf)
    op = factor(P_, A_, l_, u_, settings)
    # a non-finite factor is an overflow when the ADMM matrix itself overflows, else an indefinite P
    k_diag = jnp.diag(op.P) + op.sigma + jnp.sum(op.rho[:, None] * op.A**2, axis=0)
    overflow = ~jnp.all(jnp.isfinite(k_diag)) | ~jnp.all(jnp.isfinite(op.P)) | ~jnp.all(jnp.isfinite(op.A))
    broken = ok & ~jnp.all(jnp.isfinite(op.factor))
    status0 = jnp.where(broken, jnp.where(overflow, Status.NON_FINITE, Status.INVALID_INPUT), status0).astype(jnp.int32)
    op = jax.tree.map(lambda v: jnp.where(jnp.isfinite(v), v, 0.0) if jnp.issubdtype(v.dtype, jnp.floating) else v, op)
    return solve_operator(op, q_, l_, u_, settings, warm, status0)


@partial(jax.custom_vjp)
def _solve_dense_diff(P, q, A, l, u, settings, warm):
    return _solve_dense(P, q, A, l, u, settings, warm)


def _fwd(P, q, A, l, u, settings, warm):
    sol = _solve_dense(P, q, A, l, u, settings, warm)
    return sol, (P, q, A, l, u, settings, warm, sol)


@full_precision
def _bwd(res, g: Solution):
    P, q, A, l, u, settings, warm, sol = res
    dtype = sol.x.dtype
    lc, uc = _clean_bounds(jnp.asarray(l, dtype), jnp.asarray(u, dtype))
    grads = diff.kkt_vjp(jnp.asarray(P, dtype), jnp.asarray(A, dtype), lc, uc, sol.x, sol.y, sol.z, sol.status,
                         g.x, g.y, g.z, settings.diff_regularization, settings.diff_refinement_steps)
    grads = tuple(gr.astype(jnp.result_type(v)) for gr, v in zip(grads, (P, q, A, l, u)))
    zeros = jax.tree.map(jnp.zeros_like, (settings, warm))
    return grads + zeros


_solve_dense_diff.defvjp(_fwd, _bwd)


def solve(P: Array, q: Array, A: Array, l: Array, u: Array, settings: Settings | None = None,
          warm_start: WarmStart | tuple | None = None) -> Solution:
    """Solve one QP (dense P (n, n), A (m, n)); jit/vmap-able, differentiable in P, q, A, l, u.

    Called eagerly, bad input raises ValueError (shapes, l > u, NaN, inf outside l/u, |P|, |q| or |A| entries
    at or beyond ``INFINITY``, asymmetric P beyond ``symmetry_tolerance``). Under jit the same problems give
    ``Status.INVALID_INPUT`` at iteration 0 and the warm start (zeros without one) as the solution. Shapes,
    the warm start's included, are checked under jit too (they are static).
    """
    settings = settings or Settings()
    n, m = check_shapes(P, q, A, l, u)
    if is_concrete(P, q, A, l, u):
        check_values(P, q, A, l, u)
    if warm_start is not None and not isinstance(warm_start, WarmStart):
        warm_start = WarmStart(*warm_start)
    check_warm_start(warm_start, n, m)  # shapes are static: checked under jit too
    return _solve_dense_diff(P, q, A, l, u, settings, warm_start)


# ----------------------------------------------------------------------------------------
# factored solve, differentiable in (q, l, u)
# ----------------------------------------------------------------------------------------
@full_precision
def _solve_factored(op, q, l, u, settings, warm):
    if isinstance(op, DenseOperator) and settings.adaptive_rho:
        # a factor is fixed by construction: adapting ρ would refactor (and unshare it under vmap)
        settings = _replace(settings, adaptive_rho=False)
    dtype = op.D.dtype
    q, l, u = (jnp.asarray(v, dtype) for v in (q, l, u))
    bad = ~jnp.all(jnp.isfinite(q)) | jnp.any(jnp.abs(q) >= INFINITY) | jnp.any(jnp.isnan(l)) | jnp.any(jnp.isnan(u))
    bad |= jnp.any(l > u)
    bad |= jnp.any(l == jnp.inf) | jnp.any(u == -jnp.inf)
    status0 = jnp.where(bad, Status.INVALID_INPUT, Status.UNSOLVED).astype(jnp.int32)
    q_ = jnp.where(bad, 0.0, q)
    l_ = jnp.where(bad, -jnp.inf, l)
    u_ = jnp.where(bad, jnp.inf, u)
    return solve_operator(op, q_, l_, u_, settings, warm, status0)


@partial(jax.custom_vjp)
def _solve_factored_diff(op, q, l, u, settings, warm):
    return _solve_factored(op, q, l, u, settings, warm)


def _ffwd(op, q, l, u, settings, warm):
    sol = _solve_factored(op, q, l, u, settings, warm)
    return sol, (op, l, u, settings, warm, sol)


@full_precision
def _fbwd(res, g: Solution):
    op, l, u, settings, warm, sol = res
    (P, A), dense_vjp = jax.vjp(lambda o: o.dense(), op)
    dtype = sol.x.dtype
    lc, uc = _clean_bounds(jnp.asarray(l, dtype), jnp.asarray(u, dtype))
    dP, dq, dA, dl, du = diff.kkt_vjp(P, A, lc, uc, sol.x, sol.y, sol.z, sol.status, g.x, g.y, g.z,
                                      settings.diff_regularization, settings.diff_refinement_steps)
    # the operator's cotangent through its dense (P, A): what enters the rows or the cost (e.g. the two-mass
    # scheme's footstep columns, which depend on the mass fraction) is differentiated too, not only q, l, u
    (d_op,) = dense_vjp((dP.astype(P.dtype), dA.astype(A.dtype)))
    zeros = jax.tree.map(jnp.zeros_like, (settings, warm))
    return (d_op, dq, dl, du, zeros[0], zeros[1])


_solve_factored_diff.defvjp(_ffwd, _fbwd)


def solve_factored(op: Operator, q: Array, l: Array, u: Array, settings: Settings | None = None,
                   warm_start: WarmStart | tuple | None = None) -> Solution:
    """Solve with a factor from ``factor`` (or any ``Operator``); differentiable in q, l, u and in the operator's
    data that its dense (P, A) depends on.

    The settings' ρ, σ and scaling must be those the factor was built with; ``factor`` stores them.
    """
    settings = settings or Settings()
    n, m = op.D.shape[0], op.E.shape[0]
    for name, v, size in (("q", q, n), ("l", l, m), ("u", u, m)):
        if tuple(jnp.shape(v)) != (size,):
            raise ValueError(f"{name} has shape {list(jnp.shape(v))}; the factor is for n={n}, m={m}: expected [{size}]")
    if is_concrete(q, l, u):
        check_values(jnp.zeros((n, n)), q, jnp.zeros((m, n)), l, u)
    if warm_start is not None and not isinstance(warm_start, WarmStart):
        warm_start = WarmStart(*warm_start)
    check_warm_start(warm_start, n, m)
    return _solve_factored_diff(op, q, l, u, settings, warm_start)
