"""The eigenbasis iteration (solver.iteration_basis = "eigen", docs/architecture.md#eigenbasis-iteration)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import admm, bordered, families, structured
from ismpc_jax.qp.problem import Status
from qp_helpers import osqp_reference



def _operator(rng, name, C=12):
    """One of the operators with a basis, built in one program (eagerly every operation would compile on its own)."""
    angles = jnp.asarray(rng.uniform(-0.6, 0.6, C))
    weights = jnp.asarray(rng.uniform(0.2, 1.0, (2, C)))
    weights3 = jnp.asarray(rng.uniform(0.2, 1.0, (3, C)))
    M, n_v = 2, 5
    W, extra, cost_v = jnp.asarray(rng.uniform(0, 1, (C, M))), jnp.asarray(rng.normal(size=(3, n_v))), jnp.asarray(rng.uniform(0.1, 1, n_v))
    builders = dict(
        plain=lambda: structured.zmp_operator(angles, 0.01, weights),
        free=lambda: structured.zmp_operator(angles, 0.01, None),
        vertical=lambda: structured.zmp_operator(angles, 0.01, weights3, cost0=0.7, cost1=30.0, coordinates=3, rho=0.3),
        bordered=lambda: bordered.bordered_operator(structured.zmp_operator(angles, 0.01, weights), W, extra, cost_v, M,
                                                    jnp.ones(n_v), jnp.ones(3), jnp.ones(3)))
    return jax.jit(builders[name])()


@pytest.mark.parametrize("name", ["plain", "free", "vertical", "bordered"])
def test_the_basis_products_are_the_natural_ones_in_the_basis(name):
    """B x̂ round trip, Ā B, BᵀĀᵀ and Bᵀ K⁻¹ B against the natural products (float64), before and after iterating()."""
    rng = np.random.default_rng(8)
    op = _operator(rng, name)
    assert op.has_basis
    n, m = op.D.shape[0], op.E.shape[0]
    x, y, r = (jnp.asarray(rng.normal(size=k)) for k in (n, m, n))

    @jax.jit  # one program, not one compile per operation
    def pairs(op, x, y, r):
        xb = op.to_basis(x)
        out = [(op.from_basis(xb), x), (jnp.linalg.norm(xb), jnp.linalg.norm(x)),  # orthogonal
               (op.matvec_basis(xb), op.matvec(x)), (op.from_basis(op.rmatvec_basis(y)), op.rmatvec(y))]
        for solver in (op, op.iterating()):
            out.append((op.from_basis(solver.kkt_solve_basis(op.to_basis(r))), op.kkt_solve(r)))
        return out

    for got, want in pairs(op, x, y, r):
        np.testing.assert_allclose(got, want, atol=1e-11, rtol=1e-12)
    # batched: a shared operator over a batch of vectors, as the iteration's products run under vmap
    X, Y = (jnp.asarray(rng.normal(size=(3, k))) for k in (n, m))
    batched = jax.jit(lambda op, X, Y: (jax.vmap(lambda x: op.matvec_basis(op.to_basis(x)))(X),
                                        jax.vmap(lambda y: op.from_basis(op.rmatvec_basis(y)))(Y),
                                        jax.vmap(op.matvec)(X), jax.vmap(op.rmatvec)(Y)))(op, X, Y)
    np.testing.assert_allclose(batched[0], batched[2], atol=1e-11)
    np.testing.assert_allclose(batched[1], batched[3], atol=1e-11)


def test_the_eigenbasis_cumulative_sum_is_l_times_v():
    """cumsum_in_eigenbasis(C) = L V, and its columns are the cumulative sums of V's (numpy, float64)."""
    C = 9
    lam, V = structured.cumsum_eigenbasis(C)
    LV = structured.cumsum_in_eigenbasis(C)
    np.testing.assert_allclose(LV, np.cumsum(V, axis=0), atol=1e-14)
    np.testing.assert_allclose(LV.T @ LV, np.diag(lam), atol=1e-12)  # (LV)ᵀ(LV) = Vᵀ LᵀL V = Λ


def test_a_dense_cost_base_has_no_basis_and_iterates_naturally():
    """The two-mass scheme's bordered operator (dense cost block): no eigenbasis, so "eigen" leaves it natural."""
    C = 12
    dense = jax.eval_shape(lambda: structured.dense_cost_zmp_operator(np.eye(C) * 2.0, 0.01, np.ones(C)))
    border = jax.eval_shape(lambda: bordered.bordered_operator(
        structured.dense_cost_zmp_operator(np.eye(C) * 2.0, 0.01, np.ones(C)), np.ones((C, 1)), np.ones((1, 2)), np.ones(2),
        1, np.ones(2), np.ones(1), np.ones(1)))
    s = qp.Settings()
    assert not admm.iterates_in_basis(dense, s) and not admm.iterates_in_basis(border, s)
    zmp = jax.eval_shape(lambda: structured.zmp_operator(np.zeros(C), 0.01, np.ones(C)))
    assert admm.iterates_in_basis(zmp, s) and not admm.iterates_in_basis(zmp, qp.Settings(iteration_basis="natural"))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_eigenbasis_solve_agrees_with_the_natural_one_under_jit_and_vmap(dtype):
    """Same statuses; both solutions as close to OSQP's (eps 1e-9) as ADMM's tolerance allows."""
    rng = np.random.default_rng(2)
    probs = [families.ismpc_shaped(rng, 20) for _ in range(3)]
    st = [p["structure"] for p in probs]
    delta = st[0]["delta"]
    data = [jnp.asarray(np.stack(v), dtype) for v in ([s["angles"] for s in st], [s["weights"] for s in st],
                                                      [p["q"] for p in probs], [p["l"] for p in probs], [p["u"] for p in probs])]

    def solve(settings):
        def one(angles, weights, q, l, u):
            return qp.solve_operator(structured.zmp_operator(angles, delta, weights, settings), q, l, u, settings)
        return jax.jit(jax.vmap(one))(*data)

    eigen, natural = solve(qp.Settings()), solve(qp.Settings(iteration_basis="natural"))
    assert np.all(np.asarray(eigen.status) == Status.SOLVED) and np.all(np.asarray(natural.status) == Status.SOLVED)
    for i, prob in enumerate(probs):
        x_ref, _ = osqp_reference(prob)
        err_e = float(np.max(np.abs(np.asarray(eigen.x[i], float) - x_ref)))
        err_n = float(np.max(np.abs(np.asarray(natural.x[i], float) - x_ref)))
        scale = float(np.max(np.abs(x_ref)))
        assert err_e <= max(3 * err_n, 1e-3 * scale), (i, err_e, err_n)
