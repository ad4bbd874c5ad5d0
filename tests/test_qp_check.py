"""The termination check's shortcuts (qp/admm.py, docs/architecture.md#cheaper-check): they change no result."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import admm, families, structured
from ismpc_jax.qp.problem import INFINITY, Status


def _batch(dtype, count=3, C=16):
    rng = np.random.default_rng(11)
    probs = [families.ismpc_shaped(rng, C) for _ in range(count)]
    st = [p["structure"] for p in probs]
    arrays = dict(angles=np.stack([s["angles"] for s in st]), weights=np.stack([s["weights"] for s in st]),
                  q=np.stack([p["q"] for p in probs]), l=np.stack([p["l"] for p in probs]), u=np.stack([p["u"] for p in probs]))
    return {k: jnp.asarray(v, dtype) for k, v in arrays.items()}, st[0]["delta"]


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_skipping_the_dual_certificate_of_a_strictly_convex_qp_changes_nothing(dtype):
    """The IS-MPC operator (identity cost) skips it; forcing it back (cost_floor 0) gives bitwise the same solve."""
    data, delta = _batch(dtype)
    settings = qp.Settings()

    def solve(floor):
        def one(angles, weights, q, l, u):
            op = structured.zmp_operator(angles, delta, weights, settings)
            op = dataclasses.replace(op, cost_floor=floor) if floor is not None else op
            return qp.solve_operator(op, q, l, u, settings)
        return jax.jit(jax.vmap(one))(data["angles"], data["weights"], data["q"], data["l"], data["u"])

    op = structured.zmp_operator(data["angles"][0], delta, data["weights"][0], settings)
    assert op.cost_floor == 1.0 and not admm.dual_infeasibility_possible(op, settings.resolve(dtype))
    skipped, computed = solve(None), solve(0.0)
    assert np.all(np.asarray(skipped.status) == Status.SOLVED)
    for a, b in zip(jax.tree.leaves(skipped), jax.tree.leaves(computed)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_the_certificate_stays_where_the_cost_may_be_singular():
    """cost0 = 0 (an LP in the ZMP velocities) or traced: kept, and an unbounded problem is still certified."""
    C, delta = 20, 0.01
    settings = qp.Settings()
    lp = structured.zmp_operator(jnp.zeros(C), delta, jnp.ones(C), settings, cost0=0.0)
    assert lp.cost_floor == 0.0 and admm.dual_infeasibility_possible(lp, settings.resolve(jnp.float64))
    traced = jax.jit(lambda c0: structured.zmp_operator(jnp.zeros(C), delta, jnp.ones(C), settings, cost0=c0).cost_floor
                     * jnp.ones(()))(1.0)
    assert float(traced) == 0.0  # a traced h0 is unknown at build time: the certificate stays
    tiny = structured.zmp_operator(jnp.zeros(C), delta, jnp.ones(C), settings, cost0=1e-6)
    assert admm.dual_infeasibility_possible(tiny, settings.resolve(jnp.float64))  # 1e-6 < 10·ε·√n
    # unbounded: free ZMP rows, stability rows at 0, a cost pulling the velocities apart
    m = lp.E.shape[0]
    l = jnp.concatenate([jnp.full((2 * C,), -INFINITY), jnp.zeros(2)])
    u = jnp.concatenate([jnp.full((2 * C,), INFINITY), jnp.zeros(2)])
    q = jnp.asarray(np.random.default_rng(3).normal(size=2 * C))
    assert m == l.shape[0]
    sol = qp.solve_operator(lp, q, l, u, settings)
    assert int(sol.status) == Status.DUAL_INFEASIBLE


def test_the_cost_floor_bounds_the_certificate_as_stated():
    """‖P̄δx‖∞ ≥ c·h·‖δx‖∞/√n for the vertical ZMP cost (h0 I + h1 δ² LᵀL), the bound the skip relies on."""
    rng = np.random.default_rng(5)
    C, delta = 25, 0.01
    op = structured.zmp_operator(jnp.zeros(C), delta, jnp.ones((3, C)), qp.Settings(), cost0=0.5, cost1=40.0,
                                 coordinates=3)
    assert op.cost_floor == 0.5
    n = op.D.shape[0]
    worst = np.inf
    for _ in range(200):
        dx = jnp.asarray(rng.normal(size=n) * rng.uniform(0, 1, n) ** 4)
        ratio = float(jnp.max(jnp.abs(op.pmatvec(dx))) / (op.c * jnp.max(jnp.abs(dx))))
        worst = min(worst, ratio * np.sqrt(n))
    assert worst >= op.cost_floor * (1 - 1e-12)


def test_the_accelerator_reductions_give_bitwise_the_cpu_result(monkeypatch, dtype=jnp.float32):
    """Off the CPU the check's ∞-norms and finiteness test are one reduction per vector, not one stacked reduction;
    ∞-norms and "all finite" are exact, so the solve is the same (traced here with the backend reported as "gpu")."""
    data, delta = _batch(dtype, C=20)
    settings = qp.Settings()

    def solve():
        def one(angles, weights, q, l, u):
            op = structured.zmp_operator(angles, delta, weights, settings)
            return qp.solve_operator(op, q, l, u, settings)
        return jax.jit(jax.vmap(one))(data["angles"], data["weights"], data["q"], data["l"], data["u"])

    cpu = solve()
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    gpu_paths = solve()
    assert np.all(np.asarray(cpu.status) == Status.SOLVED)
    for a, b in zip(jax.tree.leaves(cpu), jax.tree.leaves(gpu_paths)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
