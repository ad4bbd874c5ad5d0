"""OSQP's ADMM iteration (Stellato et al., 2020), jit-compiled end to end, on any operator.

The problem is ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u, held in scaled form by the operator. One
iteration:

    x̃ = K⁻¹(σx − q̄ + Āᵀ(ρ∘z − y)),  z̃ = Āx̃
    x⁺ = αx̃ + (1−α)x,  ẑ = αz̃ + (1−α)z
    z⁺ = Π_[l̄,ū](ẑ + y/ρ),  y⁺ = y + ρ∘(ẑ − z⁺)

Where the operator has an orthogonal basis B that diagonalizes K (``iterates_in_basis``: the structured IS-MPC
operators) the loop carries x̂ = Bᵀx instead of x, and the checks read x = Bx̂ (docs/architecture.md#eigenbasis-iteration).

Termination (checked every ``check_every`` iterations) uses OSQP's unscaled ∞-norm
criteria; primal and dual infeasibility use OSQP's certificates on the last iterate
differences, with tolerances resolved from the dtype (``Settings.resolve``). At the cap the
last check decides, as in OSQP with its 10× relaxed tolerances: PRIMAL_INFEASIBLE_INACCURATE
or DUAL_INFEASIBLE_INACCURATE when a certificate is met to 10× its tolerance (these win, so a
nearly infeasible problem is never reported solved), else SOLVED_INACCURATE within 10× the
residual tolerances, else MAX_ITER. Under ``vmap`` each instance stops on its own: JAX's
batched while-loop keeps a finished instance's carry unchanged, but runs until the slowest
instance stops; ``Settings.inaccurate_after`` (off by default) lets an instance stop as
SOLVED_INACCURATE from that iteration on instead of only at the cap (not one whose
infeasibility certificate is almost met: that one iterates on).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax.qp import compaction
from ismpc_jax.qp.settings import Settings
from ismpc_jax.qp.operators import RHO_MAX, RHO_MIN, Operator
from ismpc_jax.qp.problem import INFINITY, Status

__all__ = ["Iterate", "run", "rho_ratio", "dual_infeasibility_possible", "iterates_in_basis"]

_DIVISION_TOL = 1e-30
INACCURATE = 10.0  # "solved inaccurate" at the cap within this factor of the tolerances, as OSQP


class Iterate(NamedTuple):
    """Scaled ADMM iterates and bookkeeping; inside the loop x is x̂ = Bᵀx where ``iterates_in_basis``, ``run`` returns x."""

    x: Array
    z: Array
    y: Array
    status: Array  # int32 Status
    iterations: Array  # int32
    primal_residual: Array
    dual_residual: Array
    rho_ratio: Array  # last ρ-update estimate (diagnostic)
    at_cap: Array  # int32: the status the cap would give after the last check (an *_INACCURATE one, or MAX_ITER)


def _inf_norm(v: Array) -> Array:
    return jnp.max(jnp.abs(v), initial=0.0)


def _inf_norms(*vectors: Array) -> tuple[Array, ...]:
    """∞-norms of equal-length vectors: one stacked reduction on the CPU, which compiles each reduction to two
    kernels; one reduction each elsewhere, where the stack is a copy of every vector (an H100's termination check
    went from 971 to 783 µs at B = 32768, docs/architecture.md#cheaper-check). ∞-norms are exact either way."""
    if jax.default_backend() != "cpu":
        return tuple(_inf_norm(v) for v in vectors)
    norms = jnp.max(jnp.abs(jnp.stack(vectors)), axis=-1, initial=0.0)
    return tuple(norms[i] for i in range(len(vectors)))


class _InBasis:
    """An operator seen on x̂ = Bᵀx (``Operator.to_basis``): the products and the solve the iteration uses."""

    def __init__(self, op):
        self.sigma, self.rho = op.sigma, op.rho
        self.rmatvec, self.kkt_solve, self.matvec = op.rmatvec_basis, op.kkt_solve_basis, op.matvec_basis


def iterates_in_basis(op, s: Settings) -> bool:
    """Whether the loop iterates x̂ = Bᵀx (``s.iteration_basis`` "eigen" and an operator whose ``has_basis`` is true); static."""
    return s.iteration_basis == "eigen" and getattr(op, "has_basis", False)


def _step(op, q, l, u, x, z, y, alpha: float):
    sigma = op.sigma
    rhs = sigma * x - q + op.rmatvec(op.rho * z - y)
    xt = op.kkt_solve(rhs)
    zt = op.matvec(xt)
    x_new = alpha * xt + (1 - alpha) * x
    z_hat = alpha * zt + (1 - alpha) * z
    z_new = jnp.clip(z_hat + y / op.rho, l, u)
    y_new = y + op.rho * (z_hat - z_new)
    return x_new, z_new, y_new


def _residuals(op, q, x, z, y, s: Settings):
    """Unscaled primal/dual residuals and their tolerances; also quantities reused by the ρ update."""
    Ax = op.matvec(x)
    Px = op.pmatvec(x)
    ATy = op.rmatvec(y)
    einv, dinv, cinv = 1.0 / op.E, 1.0 / op.D, 1.0 / op.c
    r, g = Ax - z, Px + q + ATy
    # unscaled norms, then the scaled-space ones for the ρ update (as OSQP); ∞-norms are exact, so grouping them is too
    prim, n_Ax, n_z, s_r, s_Ax, s_z = _inf_norms(einv * r, einv * Ax, einv * z, r, Ax, z)
    n_g, n_Px, n_ATy, n_q, s_g, s_Px, s_ATy, s_q = _inf_norms(dinv * g, dinv * Px, dinv * ATy, dinv * q, g, Px, ATy, q)
    dual = cinv * n_g
    prim_scale = jnp.maximum(n_Ax, n_z)
    dual_scale = cinv * jnp.maximum(jnp.maximum(n_Px, n_ATy), n_q)
    eps_prim = s.eps_abs + s.eps_rel * prim_scale
    eps_dual = s.eps_abs + s.eps_rel * dual_scale
    # OSQP's normalized scaled-space residuals, which its ρ update balances
    p_rel = s_r / (jnp.maximum(s_Ax, s_z) + 1e-30)
    d_rel = s_g / (jnp.maximum(jnp.maximum(s_Px, s_ATy), s_q) + 1e-30)
    ratio = rho_ratio(p_rel, d_rel, prim, dual, eps_prim, eps_dual, s)
    return prim, dual, eps_prim, eps_dual, ratio


def rho_ratio(p_rel: Array, d_rel: Array, prim: Array, dual: Array, eps_prim: Array, eps_dual: Array, s: Settings) -> Array:
    """The factor ρ is scaled by at a ρ update (``s.rho_update``); moves ρ only outside [1/tol, tol] (``_adapt_rho``).

    "osqp": √(p_rel / d_rel), OSQP's. "floor_aware": the same, except where OSQP would keep ρ while one residual
    has met its tolerance with its normalized value at its rounding floor (≤ ``rho_update_floor`` · eps(dtype)) and
    the other has not: such a residual no longer falls in this precision, so the ratio would never leave the dead
    band (float32 two-mass QPs: p_rel 4e-5 to 1e-4 for thousands of iterations, ρ never lowered;
    docs/architecture.md#rho-floor). There ρ takes OSQP's smallest step, by the factor tol, towards the unmet
    residual: down when the primal is met (the dual converges faster with a smaller ρ), up when the dual is. In
    float64 the floor is 2.2e-13, so the rule is OSQP's there in practice.
    """
    osqp = jnp.sqrt(p_rel / (d_rel + 1e-30))
    if s.rho_update == "osqp":
        return osqp
    floor = s.rho_update_floor * float(jnp.finfo(p_rel.dtype).eps)
    tol = s.adaptive_rho_tolerance
    kept = (osqp <= tol) & (osqp >= 1.0 / tol)  # OSQP would not move ρ
    primal_floored = kept & (p_rel <= floor) & (prim <= eps_prim) & (dual > eps_dual)
    dual_floored = kept & (d_rel <= floor) & (dual <= eps_dual) & (prim > eps_prim)
    # the nearest ratios outside the dead band (``_adapt_rho`` moves ρ only strictly beyond 1/tol and tol)
    down = jnp.nextafter(jnp.asarray(1.0 / tol, osqp.dtype), jnp.asarray(0.0, osqp.dtype))
    up = jnp.nextafter(jnp.asarray(tol, osqp.dtype), jnp.asarray(jnp.inf, osqp.dtype))
    return jnp.where(primal_floored, down, jnp.where(dual_floored, up, osqp))


def _primal_certificate(op, l, u, dy):
    """OSQP's primal infeasibility quantities (unscaled): ‖δy‖, uᵀδy₊ + lᵀδy₋ and ‖Aᵀδy‖ (each ∞-norm)."""
    upper_inf, lower_inf = u >= INFINITY, l <= -INFINITY
    dy = jnp.where(upper_inf & lower_inf, 0.0, dy)
    dy = jnp.where(upper_inf & ~lower_inf, jnp.minimum(dy, 0.0), dy)
    dy = jnp.where(lower_inf & ~upper_inf, jnp.maximum(dy, 0.0), dy)
    norm = _inf_norm(op.E * dy)
    support = jnp.sum(jnp.where(upper_inf, 0.0, u * jnp.maximum(dy, 0.0))) + jnp.sum(jnp.where(lower_inf, 0.0, l * jnp.minimum(dy, 0.0)))
    ATdy = _inf_norm(op.rmatvec(dy) / op.D)
    return norm, support, ATdy


def _primal_infeasible(certificate, eps: float) -> Array:
    """OSQP certificate: ‖Aᵀδy‖ ≤ ε‖δy‖ and uᵀδy₊ + lᵀδy₋ < −ε‖δy‖."""
    norm, support, ATdy = certificate
    return (norm > _DIVISION_TOL) & (support < -eps * norm) & (ATdy < eps * norm)


def _dual_certificate(op, q, l, u, dx):
    """OSQP's dual infeasibility quantities: ‖δx‖, c·qᵀδx, c‖Pδx‖ (c the cost scale) and the worst recession-cone violation of Aδx."""
    norm, pdx = _inf_norms(op.D * dx, op.pmatvec(dx) / op.D)
    cost = jnp.dot(q, dx)
    adx = op.matvec(dx) / op.E
    upper_inf, lower_inf = u >= INFINITY, l <= -INFINITY
    # how far Aδx leaves the recession cone of [l, u]: 0 on free rows, its wrong-signed part on one-sided rows
    cone = jnp.where(upper_inf & lower_inf, 0.0,
           jnp.where(upper_inf, jnp.maximum(-adx, 0.0), jnp.where(lower_inf, jnp.maximum(adx, 0.0), jnp.abs(adx))))
    return norm, cost, pdx, _inf_norm(cone)


def _dual_infeasible(certificate, c: Array, eps: float) -> Array:
    """OSQP certificate: ‖Pδx‖ ≤ ε‖δx‖, qᵀδx < −ε‖δx‖ and Aδx in the recession cone of [l, u] (to ε‖δx‖); c the cost scale."""
    norm, cost, pdx, cone = certificate
    return (norm > _DIVISION_TOL) & (cost < -c * eps * norm) & (pdx < c * eps * norm) & (cone <= eps * norm)


def _finite(*arrays) -> Array:
    """Whether every entry is finite: one reduction of the concatenation on the CPU, one per array elsewhere (as
    ``_inf_norms``)."""
    if jax.default_backend() != "cpu":
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in arrays]))
    return jnp.all(jnp.isfinite(jnp.concatenate([jnp.ravel(a) for a in arrays])))


def dual_infeasibility_possible(op, s: Settings) -> bool:
    """Whether OSQP's dual infeasibility certificate can be met at all (static, from ``op.cost_floor``).

    An operator may state ``cost_floor`` (static, default 0): an h with ‖D⁻¹P̄δx‖∞ ≥ c·h·‖Dδx‖∞/√n for every δx
    (n the variables). The structured IS-MPC operator has D = I and P̄ = c·H_c, H_c = h0_c I + h1_c δ² LᵀL with
    h1_c ≥ 0, so λ_min(P̄) ≥ c·min h0_c and h = min h0_c. The certificate's ‖D⁻¹P̄δx‖∞ < c·ε·‖Dδx‖∞ then needs
    h < ε√n: with h ≥ 10·ε√n (a margin for rounding) it never passes, and its products (P̄δx, Āδx: a mat-vec and its reductions per check) are skipped
    (docs/architecture.md#cheaper-check). A strictly convex QP is never dual infeasible; this is that fact, made
    exact for the certificate as computed.
    """
    floor = getattr(op, "cost_floor", 0.0)
    n = op.D.shape[-1]
    return not floor >= 10.0 * s.eps_dual_infeasible * math.sqrt(n)


def undecided(it: Iterate, s: Settings) -> Array:
    """Whether the loop goes on with this iterate: no status yet and below the cap."""
    return (it.status == Status.UNSOLVED) & (it.iterations < s.max_iter)


def _body(q: Array, l: Array, u: Array, s: Settings):
    """One pass of the loop on the carry (iterate, operator): check_every iterations, the checks and the ρ update."""
    k = max(1, min(s.check_every, s.max_iter))

    def body(carry):
        it, op_c = carry
        dual_possible = dual_infeasibility_possible(op_c, s)
        # the solve's ρ-dependent factors once per pass (ρ changes only at the pass's end)
        op_i = op_c.iterating() if hasattr(op_c, "iterating") else op_c
        # in the basis (``iterates_in_basis``) it.x holds x̂ = Bᵀx; the checks read x = Bx̂
        basis = iterates_in_basis(op_c, s)
        stepper, q_step = (_InBasis(op_i), op_c.to_basis(q)) if basis else (op_i, q)
        natural = op_c.from_basis if basis else (lambda v: v)

        def inner(_, xzy):
            return _step(stepper, q_step, l, u, *xzy, s.alpha)

        # unrolled: the k steps between checks become one straight-line block (fewer loop launches on GPUs; on the
        # CPU a rolled loop compiled 25 % faster but ran the nao closed loop 14 % slower, docs/architecture.md#compile-time)
        x_new, z_new, y_new = jax.lax.fori_loop(0, k, inner, (it.x, it.z, it.y), unroll=True)
        x_check = natural(x_new)
        prim, dual, eps_p, eps_d, ratio = _residuals(op_c, q, x_check, z_new, y_new, s)
        finite = _finite(x_new, z_new, y_new, prim, dual)
        solved = (prim <= eps_p) & (dual <= eps_d)
        p_cert = _primal_certificate(op_c, l, u, y_new - it.y)
        p_inf = _primal_infeasible(p_cert, s.eps_primal_infeasible)
        if dual_possible:
            d_cert = _dual_certificate(op_c, q, l, u, natural(x_new - it.x))
            d_inf = _dual_infeasible(d_cert, op_c.c, s.eps_dual_infeasible)
            d_near = _dual_infeasible(d_cert, op_c.c, INACCURATE * s.eps_dual_infeasible)
        else:  # neither test can pass (``dual_infeasibility_possible``): skipping them changes no status
            d_inf = d_near = jnp.zeros((), bool)
        close = (prim <= INACCURATE * eps_p) & (dual <= INACCURATE * eps_d)
        # the cap's verdict, as OSQP's, except that an almost-met infeasibility certificate wins over an almost-met
        # solution: a problem within 10× the tolerances of infeasible is never reported solved. A certificate is a property of δy (δx) alone, valid whenever it is met, so it is remembered:
        # in float32 the late iterate differences of a nearly infeasible problem are rounding noise
        p_near = _primal_infeasible(p_cert, INACCURATE * s.eps_primal_infeasible) | (it.at_cap == Status.PRIMAL_INFEASIBLE_INACCURATE)
        d_near = d_near | (it.at_cap == Status.DUAL_INFEASIBLE_INACCURATE)
        at_cap = jnp.where(p_near, Status.PRIMAL_INFEASIBLE_INACCURATE,
                 jnp.where(d_near, Status.DUAL_INFEASIBLE_INACCURATE,
                 jnp.where(close, Status.SOLVED_INACCURATE, Status.MAX_ITER))).astype(jnp.int32)
        undecided = Status.UNSOLVED
        if s.inaccurate_after:
            # early acceptance of an inaccurate solution (a batch stops waiting on its slowest instance); an almost-met
            # certificate is not accepted early: this early it is weak evidence (it stopped feasible float32 IS-MPC
            # QPs), so such an instance iterates on to a strict certificate, a solution or the cap
            undecided = jnp.where((at_cap == Status.SOLVED_INACCURATE) & (it.iterations + k >= s.inaccurate_after),
                                  Status.SOLVED_INACCURATE, Status.UNSOLVED)
        status = jnp.where(~finite, Status.NON_FINITE,
                 jnp.where(solved, Status.SOLVED,
                 jnp.where(p_inf, Status.PRIMAL_INFEASIBLE,
                 jnp.where(d_inf, Status.DUAL_INFEASIBLE, undecided)))).astype(jnp.int32)
        # a non-finite chunk is discarded: keep the last finite iterate, never return NaN
        keep = lambda new, old: jnp.where(finite, new, old)  # noqa: E731
        new = Iterate(keep(x_new, it.x), keep(z_new, it.z), keep(y_new, it.y), status,
                      it.iterations + k, keep(prim, it.primal_residual), keep(dual, it.dual_residual),
                      jnp.where(finite, ratio, it.rho_ratio), jnp.where(finite, at_cap, it.at_cap))
        if s.adaptive_rho:
            interval = k * max(1, -(-s.adaptive_rho_interval // k))
            op_c = _adapt_rho(op_c, new, ratio, s, (new.iterations % interval) == 0)
        return new, op_c

    return body


def _loop(op: Operator, q: Array, l: Array, u: Array, s: Settings, it: Iterate) -> tuple[Iterate, Operator]:
    """Iterate from ``it`` until it is decided or at the cap; ``s`` resolved."""
    return jax.lax.while_loop(lambda carry: undecided(carry[0], s), _body(q, l, u, s), (it, op))


def run(op: Operator, q: Array, l: Array, u: Array, settings: Settings, x0: Array, z0: Array, y0: Array,
        status0: Array | None = None) -> tuple[Iterate, Operator]:
    """Iterate from scaled (x0, z0, y0) until a status is reached; returns the final iterate and operator.

    With ``settings.compaction_levels`` > 0 a vmapped call compacts its stragglers (``compaction``); the
    iterates, statuses and iteration counts are those of the plain loop.
    """
    dtype = q.dtype
    s = settings.resolve(dtype)  # "auto" tolerances for this dtype
    zero = jnp.asarray(0.0, dtype)
    start = jnp.asarray(Status.UNSOLVED, jnp.int32) if status0 is None else status0
    basis = iterates_in_basis(op, s)
    init = Iterate(op.to_basis(x0) if basis else x0, jnp.clip(z0, l, u), y0, start, jnp.asarray(0, jnp.int32),
                   zero, zero, jnp.asarray(1.0, dtype), jnp.asarray(Status.MAX_ITER, jnp.int32))  # residuals: 0 until checked
    if s.compaction_levels == 0:
        final, op_final = _loop(op, q, l, u, s, init)
    else:
        final, op_final = compaction.solve(_body, undecided, op, q, l, u, s, init)
    status = jnp.where(final.status == Status.UNSOLVED, final.at_cap, final.status).astype(jnp.int32)
    x = op_final.from_basis(final.x) if basis else final.x
    return final._replace(x=x, status=status), op_final


def _adapt_rho(op, it: Iterate, ratio: Array, s: Settings, due: Array):
    """OSQP's ρ update: scale every row's ρ by the residual ratio when it moves by more than the tolerance."""
    ratio = jnp.where(jnp.isfinite(ratio) & (ratio > 0), ratio, 1.0)
    # free rows (both bounds infinite) keep RHO_MIN, as in OSQP
    new_rho = jnp.where(op.rho <= RHO_MIN, op.rho, jnp.clip(op.rho * ratio, RHO_MIN, RHO_MAX))
    change = (ratio > s.adaptive_rho_tolerance) | (ratio < 1.0 / s.adaptive_rho_tolerance)
    change &= (it.status == Status.UNSOLVED) & due
    return jax.lax.cond(change, lambda o: o.with_rho(new_rho), lambda o: o, op)
