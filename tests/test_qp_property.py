"""Property test: random feasible, primal-infeasible and dual-infeasible QPs, float32 and float64, against OSQP.

Each example is one QP of a fixed shape (n = 4, m = 6: one compile per dtype) drawn by hypothesis as
(kind, seed, distance): ``families.dense`` (feasible), ``families.primal_infeasible`` at a row-normalized
distance to feasibility of 10^-2 … 1, ``families.dual_infeasible`` (unbounded below). OSQP (float64, our
default tolerances, no polishing) is the reference. Properties:

* no NaN or inf in any output field;
* the status class agrees with OSQP's: solved (SOLVED, SOLVED_INACCURATE), primal infeasible (with or without
  _INACCURATE), dual infeasible (likewise). Tolerated: nothing is compared when OSQP itself reaches its cap
  (MAX_ITER: no reference verdict); no other disagreement is tolerated, in float32 either;
* infeasible problems are certified (PRIMAL_INFEASIBLE / DUAL_INFEASIBLE, not at the cap) within
  ``INFEASIBLE_BUDGET`` iterations. Measured over 2,000 such draws per dtype: at most 1,145 (float64) and
  1,125 (float32). Below a distance of 1e-2 float32 may need the cap (1.4 % at 1e-3 … 1e-2, reported
  PRIMAL_INFEASIBLE_INACCURATE), and below ~1e-4 a problem is feasible to within the tolerances, where
  SOLVED is a true answer.

Before the float32 fixes (eps_primal_infeasible 1e-5 in float32, per-iteration certificates) 20 % of the
primal-infeasible draws here ran to MAX_ITER in float32.
"""

import jax
import jax.numpy as jnp
import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from ismpc_jax import qp
from ismpc_jax.qp import families
from ismpc_jax.qp.problem import Status

N, M = 4, 6
INFEASIBLE_BUDGET = 2000  # iterations (the cap is 4000)
SOLVE = {dtype: jax.jit(qp.solve) for dtype in (jnp.float32, jnp.float64)}

CLASS = {Status.SOLVED: "solved", Status.SOLVED_INACCURATE: "solved",
         Status.PRIMAL_INFEASIBLE: "primal infeasible", Status.PRIMAL_INFEASIBLE_INACCURATE: "primal infeasible",
         Status.DUAL_INFEASIBLE: "dual infeasible", Status.DUAL_INFEASIBLE_INACCURATE: "dual infeasible"}
OSQP_CLASS = {"solved": "solved", "solved inaccurate": "solved", "primal infeasible": "primal infeasible",
              "primal infeasible inaccurate": "primal infeasible", "dual infeasible": "dual infeasible",
              "dual infeasible inaccurate": "dual infeasible"}


def _problem(kind: str, seed: int, log_distance: float) -> dict:
    rng = np.random.default_rng(seed)
    if kind == "feasible":
        return families.dense(rng, N, M)
    if kind == "primal infeasible":
        return families.primal_infeasible(rng, N, M, 10.0 ** log_distance)
    return families.dual_infeasible(rng, N, M)


def _osqp_class(prob: dict) -> str | None:
    s = qp.Settings().resolve(jnp.float64)
    solver = osqp.OSQP()
    solver.setup(P=sp.csc_matrix(np.triu(prob["P"])), q=prob["q"], A=sp.csc_matrix(prob["A"]), l=prob["l"], u=prob["u"],
                 eps_abs=s.eps_abs, eps_rel=s.eps_rel, eps_prim_inf=s.eps_primal_infeasible,
                 eps_dual_inf=s.eps_dual_infeasible, max_iter=s.max_iter, polishing=False, check_termination=s.check_every,
                 verbose=False)
    return OSQP_CLASS.get(solver.solve(raise_error=False).info.status)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64], ids=["float32", "float64"])
@settings(max_examples=100, deadline=None, derandomize=True)
@given(kind=st.sampled_from(["feasible", "primal infeasible", "dual infeasible"]), seed=st.integers(0, 2**32 - 1),
       log_distance=st.floats(-2.0, 0.0))
def test_statuses_agree_with_osqp_and_infeasibility_is_certified_in_budget(dtype, kind, seed, log_distance):
    prob = _problem(kind, seed, log_distance)
    sol = SOLVE[dtype](*(jnp.asarray(prob[k], dtype) for k in "PqAlu"))
    for name, leaf in zip(("x", "y", "z", "status", "iterations", "primal_residual", "dual_residual"), jax.tree.leaves(sol)):
        assert np.all(np.isfinite(np.asarray(leaf))), name
    status = Status(int(sol.status))
    reference = _osqp_class(prob)
    expected = "solved" if kind == "feasible" else kind
    assert reference in (None, expected), (kind, reference)  # the families are what they claim (OSQP's cap aside)
    if reference is not None:
        assert CLASS.get(status) == reference, (status.name, reference, int(sol.iterations))
    if kind != "feasible":
        assert status in (Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE), status.name
        assert int(sol.iterations) <= INFEASIBLE_BUDGET, int(sol.iterations)
