"""The eigenbasis iteration (solver.iteration_basis = "eigen", docs/architecture.md#eigenbasis-iteration)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import admm, bordered, families, structured
from ismpc_jax.qp.problem import Status



def _operators(rng, C=24):
    angles = jnp.asarray(rng.uniform(-0.6, 0.6, C))
    weights = jnp.asarray(rng.uniform(0.2, 1.0, (2, C)))
    plain = structured.zmp_operator(angles, 0.01, weights)
    free = structured.zmp_operator(angles, 0.01, None)
    vertical = structured.zmp_operator(angles, 0.01, jnp.asarray(rng.uniform(0.2, 1.0, (3, C))), cost0=0.7, cost1=30.0,
                                       coordinates=3, rho=0.3)
    M, n_v = 2, 5
    border = bordered.bordered_operator(plain, jnp.asarray(rng.uniform(0, 1, (C, M))), jnp.asarray(rng.normal(size=(3, n_v))),
                                        jnp.asarray(rng.uniform(0.1, 1, n_v)), M, jnp.ones(n_v), jnp.ones(3), jnp.ones(3))
    return dict(plain=plain, free=free, vertical=vertical, bordered=border)


@pytest.mark.parametrize("name", ["plain", "free", "vertical", "bordered"])
def test_the_basis_products_are_the_natural_ones_in_the_basis(name):
    """B x̂ round trip, Ā B, BᵀĀᵀ and Bᵀ K⁻¹ B against the natural products (float64), before and after iterating()."""
    rng = np.random.default_rng(8)
    op = _operators(rng)[name]
    assert op.has_basis
    n, m = op.D.shape[0], op.E.shape[0]
    x, y, r = (jnp.asarray(rng.normal(size=k)) for k in (n, m, n))
    xb = op.to_basis(x)
    np.testing.assert_allclose(op.from_basis(xb), x, atol=1e-12)
    np.testing.assert_allclose(jnp.linalg.norm(xb), jnp.linalg.norm(x), rtol=1e-12)  # orthogonal
    np.testing.assert_allclose(op.matvec_basis(xb), op.matvec(x), atol=1e-11)
    np.testing.assert_allclose(op.from_basis(op.rmatvec_basis(y)), op.rmatvec(y), atol=1e-11)
    for solver in (op, op.iterating()):
        np.testing.assert_allclose(op.from_basis(solver.kkt_solve_basis(op.to_basis(r))), op.kkt_solve(r), atol=1e-11)


def test_a_dense_cost_base_has_no_basis_and_iterates_naturally():
    """The two-mass scheme's bordered operator (dense cost block): no eigenbasis, so "eigen" leaves it natural."""
    C = 12
    dense = structured.dense_cost_zmp_operator(np.eye(C) * 2.0, 0.01, np.ones(C))
    border = bordered.bordered_operator(dense, np.ones((C, 1)), np.ones((1, 2)), np.ones(2), 1, np.ones(2), np.ones(1),
                                        np.ones(1))
    s = qp.Settings()
    assert not admm.iterates_in_basis(dense, s) and not admm.iterates_in_basis(border, s)
    assert admm.iterates_in_basis(structured.zmp_operator(np.zeros(C), 0.01, np.ones(C)), s)
    assert not admm.iterates_in_basis(structured.zmp_operator(np.zeros(C), 0.01, np.ones(C)),
                                      qp.Settings(iteration_basis="natural"))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_eigenbasis_solve_agrees_with_the_natural_one_under_jit_and_vmap(dtype):
    """Same statuses; solutions within the tolerance's reach of each other and of a tight reference."""
    rng = np.random.default_rng(2)
    probs = [families.ismpc_shaped(rng, 30) for _ in range(4)]
    st = [p["structure"] for p in probs]
    delta = st[0]["delta"]
    data = [jnp.asarray(np.stack(v), dtype) for v in ([s["angles"] for s in st], [s["weights"] for s in st],
                                                      [p["q"] for p in probs], [p["l"] for p in probs], [p["u"] for p in probs])]

    def solve(settings):
        def one(angles, weights, q, l, u):
            return qp.solve_operator(structured.zmp_operator(angles, delta, weights, settings), q, l, u, settings)
        return jax.jit(jax.vmap(one))(*data)

    eigen, natural = solve(qp.Settings()), solve(qp.Settings(iteration_basis="natural"))
    tight = solve(qp.Settings(iteration_basis="natural", eps_abs=1e-8, eps_rel=1e-8, max_iter=20000)) if dtype == jnp.float64 else None
    assert np.all(np.asarray(eigen.status) == Status.SOLVED) and np.all(np.asarray(natural.status) == Status.SOLVED)
    scale = float(jnp.max(jnp.abs(natural.x)))
    np.testing.assert_allclose(eigen.x, natural.x, atol=2e-2 * scale)  # both within eps 1e-4 of x*, at ADMM's accuracy
    if tight is not None:
        err_e = float(jnp.max(jnp.abs(eigen.x - tight.x)))
        err_n = float(jnp.max(jnp.abs(natural.x - tight.x)))
        assert err_e <= 3 * err_n + 1e-9, (err_e, err_n)
