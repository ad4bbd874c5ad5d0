"""Shared by the QP tests: OSQP as the reference, high-accuracy settings, batched solves of problem families."""

import jax
import jax.numpy as jnp
import numpy as np
import osqp
import scipy.sparse as sp

from ismpc_jax import qp
from ismpc_jax.qp import families
from ismpc_jax.qp.problem import Status

ACCURATE = qp.Settings(eps_abs=1e-10, eps_rel=1e-10, max_iter=50000, adaptive_rho=True, adaptive_rho_interval=50)


# stated tolerances (float64): objective and x against OSQP polished at 1e-10
OBJ_TOL, X_TOL = 1e-6, 1e-5


def osqp_reference(prob, eps=1e-10):
    """OSQP solved to high accuracy with polishing; returns (x, status string)."""
    solver = osqp.OSQP()
    P = sp.csc_matrix(np.triu(prob["P"]))
    l = np.where(np.isinf(prob["l"]), -1e30, prob["l"])
    u = np.where(np.isinf(prob["u"]), 1e30, prob["u"])
    solver.setup(P, prob["q"], sp.csc_matrix(prob["A"]), l, u, eps_abs=eps, eps_rel=eps, polishing=True,
                 max_iter=400000, verbose=False)
    res = solver.solve(raise_error=False)
    return res.x, res.info.status


def obj(prob, x):
    return 0.5 * x @ prob["P"] @ x + prob["q"] @ x


def stack_problems(probs):
    return {k: np.stack([p[k] for p in probs]) for k in "PqAlu"}


def check_against_osqp(probs, sols):
    for i, prob in enumerate(probs):
        x_ref, status = osqp_reference(prob)
        assert status == "solved", status
        x = np.asarray(sols.x[i])
        assert int(sols.status[i]) == Status.SOLVED, (i, int(sols.status[i]), int(sols.iterations[i]))
        f, f_ref = obj(prob, x), obj(prob, x_ref)
        assert abs(f - f_ref) <= OBJ_TOL * (1 + abs(f_ref)), (i, f, f_ref)
        assert np.max(np.abs(x - x_ref)) <= X_TOL * (1 + np.max(np.abs(x_ref))), (i, np.max(np.abs(x - x_ref)))


single_solve = jax.jit(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, ACCURATE))


def solve_all(probs):
    """One compiled solve per shape, called per problem (adaptive ρ refactors only where it is due)."""
    sols = [single_solve(*(p[k] for k in "PqAlu")) for p in probs]
    return qp.Solution(*(jnp.stack([getattr(s, f) for s in sols]) for f in
                         ("x", "y", "z", "status", "iterations", "primal_residual", "dual_residual")))


def infeasible_dense(rng, n=8, m=12):
    prob = families.dense(rng, n, m)
    prob["A"][-1] = prob["A"][0]
    prob["l"][-1] = prob["u"][0] + 1.0  # row 0 and the last row contradict each other
    prob["u"][-1] = prob["u"][0] + 2.0
    return prob


def dot_precisions(jaxpr) -> list:
    """The ``precision`` of every dot_general in ``jaxpr`` and the jaxprs nested in its equations (loops, scans, …)."""
    import jax.extend

    found = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            found.append(eqn.params["precision"])
        for sub in jax.extend.core.jaxprs_in_params(eqn.params):
            found.extend(dot_precisions(sub))
    return found
