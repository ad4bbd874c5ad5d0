"""The structured IS-MPC operator (qp.structured) against the dense solve and OSQP."""

import jax.numpy as jnp
import numpy as np

from ismpc_jax import qp
from ismpc_jax.qp import families, structured
from ismpc_jax.qp.problem import Status
from qp_helpers import osqp_reference


def test_structured_operator_equals_dense_solve():
    rng = np.random.default_rng(4)
    for C, tail in ((40, "truncated"), (100, "periodic")):
        prob = families.ismpc_shaped(rng, C, tail=tail)
        st = prob["structure"]
        settings = qp.Settings(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, rho=0.03)
        op = structured.zmp_operator(st["angles"], st["delta"], st["weights"], settings)
        P, A = op.dense()
        np.testing.assert_allclose(A, prob["A"], atol=1e-12)
        np.testing.assert_allclose(P, prob["P"], atol=1e-12)
        sol = qp.solve_operator(op, jnp.asarray(prob["q"]), jnp.asarray(prob["l"]), jnp.asarray(prob["u"]), settings)
        x_ref, _ = osqp_reference(prob)
        assert int(sol.status) == Status.SOLVED
        np.testing.assert_allclose(sol.x, x_ref, atol=1e-6)
