"""Operators (qp.operators): a factor shared by a batch."""

import jax
import numpy as np

from ismpc_jax import qp
from ismpc_jax.qp import families


def test_factor_shared_by_a_batch_equals_separate_solves():
    rng = np.random.default_rng(9)
    base = families.dense(rng, 10, 14)
    qs = rng.normal(size=(5, 10))
    shift = rng.normal(scale=0.05, size=(5, 14))
    ls, us = base["l"] + shift, base["u"] + shift
    settings = qp.Settings(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    fac = qp.factor(base["P"], base["A"], base["l"], base["u"], settings)
    batched = jax.jit(jax.vmap(lambda q, l, u: qp.solve_factored(fac, q, l, u, settings)))(qs, ls, us)
    for i in range(5):
        ref = qp.solve(base["P"], qs[i], base["A"], ls[i], us[i], settings)
        np.testing.assert_allclose(batched.x[i], ref.x, atol=1e-7)
    # the factor is not batched: vmapping over q, l, u leaves its matrices unmapped
    jaxpr = jax.make_jaxpr(jax.vmap(lambda q, l, u: qp.solve_factored(fac, q, l, u, settings).x))(qs, ls, us)
    assert "cholesky" not in str(jaxpr)


def test_every_operator_satisfies_the_protocol_the_iteration_uses():
    from ismpc_jax.qp import bordered, structured

    dense = qp.factor(np.eye(3), np.ones((2, 3)))
    zmp = structured.zmp_operator(np.zeros(8), 0.01, np.ones(8))
    dense_cost = structured.dense_cost_zmp_operator(np.eye(8), 0.01, np.ones(8))
    border = bordered.bordered_operator(zmp, np.ones((8, 1)), np.ones((1, 2)), np.ones(2), 1, np.ones(2), np.ones(1),
                                        np.ones(1))
    for op in (dense, zmp, dense_cost, border):
        assert isinstance(op, qp.Operator), type(op)
    for op in (zmp, dense_cost, border):  # the IS-MPC operators carry one ρ (``step``) from solve to solve
        assert isinstance(op, qp.StructuredOperator), type(op)
    assert not isinstance(dense, qp.StructuredOperator)
    assert not isinstance(object(), qp.Operator)
