"""The ADMM iteration (qp.admm through qp.solve): accuracy against OSQP, statuses, batching, warm starts, float32."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import families, structured
from ismpc_jax.qp.problem import Status
from qp_helpers import check_against_osqp, infeasible_dense, osqp_reference, solve_all, stack_problems

# Called eagerly, qp.solve runs ADMM's while_loop on fresh closures: one XLA compile per call, and one per operation
# around it (701 compiles in this file). Jitted, one compile per shape, dtype and Settings (static: no leaves).
SOLVE = jax.jit(qp.solve)
SOLVE_OPERATOR = jax.jit(qp.solve_operator)


FAMILIES = [
    ("dense", families.dense, (12, 18), 40),
    ("dense_tall", families.dense, (30, 12), 30),
    ("equality_only", families.equality_only, (20, 8), 30),
    ("infinite_bounds", families.with_infinite_bounds, (15, 25), 40),
    ("degenerate", families.degenerate, (12, 16), 30),
]


@pytest.mark.parametrize("name,make,shape,count", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_random_families_match_osqp(name, make, shape, count):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    probs = [make(rng, *shape) for _ in range(count)]
    check_against_osqp(probs, solve_all(probs))


@pytest.mark.parametrize("C,count", [(50, 20), (100, 8), (160, 4)])
def test_ismpc_shaped_match_osqp(C, count):
    """Cumulative-sum ZMP rows and two exponential stability rows, periodic and truncated tails."""
    rng = np.random.default_rng(C)
    probs = [families.ismpc_shaped(rng, C, tail=("periodic" if i % 2 else "truncated")) for i in range(count)]
    check_against_osqp(probs, solve_all(probs))


def test_at_least_200_random_problems_are_covered():
    total = sum(f[3] for f in FAMILIES) + 20 + 8 + 4
    assert total >= 200


def test_primal_infeasible_is_certified_within_the_cap():
    rng = np.random.default_rng(7)
    settings = qp.Settings(max_iter=5000)
    for _ in range(5):
        prob = infeasible_dense(rng)
        sol = SOLVE(*(prob[k] for k in "PqAlu"), settings)
        assert int(sol.status) == Status.PRIMAL_INFEASIBLE, int(sol.status)
        assert np.all(np.isfinite(sol.x))
    for C in (50, 100):
        prob = families.ismpc_infeasible(rng, C)
        sol = SOLVE(*(prob[k] for k in "PqAlu"), settings)
        assert int(sol.status) == Status.PRIMAL_INFEASIBLE, (C, int(sol.status), int(sol.iterations))
        assert int(sol.iterations) < settings.max_iter


def test_dual_infeasible_linear_program():
    """min −x₁ with x₁ ≥ 0 unbounded above: a dual-infeasibility certificate."""
    P = np.zeros((2, 2))
    q = np.array([-1.0, 0.0])
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    sol = SOLVE(P, q, A, np.array([0.0, -1.0]), np.array([np.inf, 1.0]), qp.Settings(max_iter=5000))
    assert int(sol.status) == Status.DUAL_INFEASIBLE


def test_vmap_equals_loop_and_one_infeasible_instance_leaves_others_correct():
    rng = np.random.default_rng(11)
    probs = [families.dense(rng, 10, 14) for _ in range(6)]
    probs[3] = infeasible_dense(rng, 10, 14)
    settings = qp.Settings(eps_abs=1e-8, eps_rel=1e-8, max_iter=20000)
    batch = stack_problems(probs)
    sols = jax.jit(jax.vmap(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, settings)))(*(batch[k] for k in "PqAlu"))
    for i, prob in enumerate(probs):
        one = SOLVE(*(prob[k] for k in "PqAlu"), settings)
        assert int(sols.status[i]) == int(one.status)
        assert int(sols.iterations[i]) == int(one.iterations)
        np.testing.assert_allclose(sols.x[i], one.x, rtol=1e-9, atol=1e-9)
    assert int(sols.status[3]) == Status.PRIMAL_INFEASIBLE
    assert all(int(sols.status[i]) == Status.SOLVED for i in range(6) if i != 3)
    assert np.all(np.isfinite(np.asarray(sols.x)))


def test_no_recompilation_on_new_data():
    rng = np.random.default_rng(2)
    f = jax.jit(lambda P, q, A, l, u: qp.solve(P, q, A, l, u))
    for _ in range(3):
        prob = families.dense(rng, 6, 9)
        f(*(prob[k] for k in "PqAlu"))
    assert f._cache_size() == 1


def test_warm_start_from_a_nearby_solution_takes_fewer_iterations():
    rng = np.random.default_rng(5)
    prob = families.ismpc_shaped(rng, 50)
    settings = qp.Settings(rho=0.03)
    # a cold start is the zero warm start (qp._warm): passed as one, all three solves run one compiled program
    zero = qp.WarmStart(np.zeros_like(prob["q"]), np.zeros_like(prob["l"]), np.zeros_like(prob["l"]))
    cold = SOLVE(*(prob[k] for k in "PqAlu"), settings, zero)
    l2, u2 = prob["l"] + 1e-4, prob["u"] + 1e-4
    warm = SOLVE(prob["P"], prob["q"], prob["A"], l2, u2, settings, qp.WarmStart(cold.x, cold.z, cold.y))
    again = SOLVE(prob["P"], prob["q"], prob["A"], l2, u2, settings, zero)
    assert int(warm.status) == int(again.status) == Status.SOLVED
    assert int(warm.iterations) < int(again.iterations)


@pytest.mark.parametrize("linear_solver", ["cholesky", "inverse"])
def test_float32_reaches_the_default_tolerance(linear_solver):
    """float32 reaches the default eps 1e-4 as float64 does, and lands as close to the exact solution.

    At eps 1e-4 the residuals, not x, are controlled: on IS-MPC QPs the stability row's
    multiplier is large and x differs from the exact solution by a few 1e-2 in either
    precision. float32 must not be worse than float64 at the same tolerance (factor 2).
    """
    rng = np.random.default_rng(8)
    prob = families.ismpc_shaped(rng, 100)
    settings = qp.Settings(linear_solver=linear_solver, rho=0.03)
    x_ref, _ = osqp_reference(prob)
    sol64 = SOLVE(*(prob[k] for k in "PqAlu"), settings)
    err64 = np.max(np.abs(np.asarray(sol64.x) - x_ref))
    args32 = [np.asarray(prob[k], np.float32) for k in "PqAlu"]
    sol32 = SOLVE(*args32, settings)
    assert sol32.x.dtype == jnp.float32
    assert int(sol32.status) == int(sol64.status) == Status.SOLVED
    err32 = np.max(np.abs(np.asarray(sol32.x, float) - x_ref))
    assert err32 <= 2 * err64 + 1e-3, (err32, err64)
    viol = np.maximum(prob["l"] - prob["A"] @ np.asarray(sol32.x, float), prob["A"] @ np.asarray(sol32.x, float) - prob["u"])
    assert np.max(viol) < 1e-3
    # the same in the structured operator
    st = prob["structure"]
    op = structured.zmp_operator(np.asarray(st["angles"], np.float32), st["delta"], np.asarray(st["weights"], np.float32), settings)
    sol = SOLVE_OPERATOR(op, *(jnp.asarray(a) for a in args32[1:2] + args32[3:]), settings)
    assert sol.x.dtype == jnp.float32 and int(sol.status) == Status.SOLVED
    assert np.max(np.abs(np.asarray(sol.x, float) - x_ref)) <= 2 * err64 + 1e-3


def test_overflow_gives_non_finite_status_not_nan():
    """float32 data below qp.INFINITY whose ADMM matrix AᵀρA overflows (40 rows of 1e19): a status, never NaN."""
    P = np.eye(2, dtype=np.float32) * 1e19
    q = np.array([1e19, -1e19], np.float32)
    A = np.full((40, 2), 1e19, np.float32)
    bound = np.full(40, 1e19, np.float32)
    sol = jax.jit(lambda *a: qp.solve(*a, qp.Settings(scaling_iterations=0)))(P, q, A, -bound, bound)
    assert int(sol.status) == Status.NON_FINITE
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(sol))


def test_inaccurate_after_stops_early_within_ten_times_the_tolerances():
    """solver.inaccurate_after: from that iteration on, residuals within 10× the tolerances end the solve as
    SOLVED_INACCURATE (what the cap would return); never later than the default, which it leaves unchanged."""
    rng = np.random.default_rng(5)
    eps = 1e-7
    base = qp.Settings(eps_abs=eps, eps_rel=0.0, max_iter=20000)
    early = qp.Settings(eps_abs=eps, eps_rel=0.0, max_iter=20000, inaccurate_after=10)
    solve_base = jax.jit(lambda *a: qp.solve(*a, base))  # one compile each for the four problems
    solve_early = jax.jit(lambda *a: qp.solve(*a, early))
    inaccurate = 0
    for _ in range(4):
        prob = families.dense(rng, 10, 14)
        args = [prob[k] for k in "PqAlu"]
        ref, sol = solve_base(*args), solve_early(*args)
        assert int(ref.status) == Status.SOLVED
        assert int(sol.status) in (Status.SOLVED, Status.SOLVED_INACCURATE) and bool(sol.solved)
        assert int(sol.iterations) <= int(ref.iterations)
        if int(sol.status) == Status.SOLVED_INACCURATE:
            inaccurate += 1
            assert float(sol.primal_residual) <= 10 * eps and float(sol.dual_residual) <= 10 * eps
            assert int(sol.iterations) < int(ref.iterations)
    assert inaccurate > 0


NEARLY_INFEASIBLE = (np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, -np.inf]),
                     np.array([np.inf, 0.997]))  # x₀ ≥ 1 and x₀ ≤ 0.997: infeasible by 3e-3


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_a_nearly_infeasible_qp_is_certified_in_either_dtype(dtype):
    """float32 with eps 1e-5 ran to the cap and called it SOLVED_INACCURATE; OSQP certifies it in 75 iterations."""
    sol = SOLVE(*(jnp.asarray(v, dtype) for v in NEARLY_INFEASIBLE))
    assert int(sol.status) == Status.PRIMAL_INFEASIBLE, Status(int(sol.status)).name
    assert int(sol.iterations) <= 100
    assert not bool(sol.solved)


def test_at_the_cap_an_almost_met_certificate_is_not_reported_solved():
    """The cap's verdict: a certificate met to 10× its tolerance wins over residuals within 10× theirs."""
    settings = qp.Settings(eps_primal_infeasible=1e-6, max_iter=400)  # tighter than float32 certifies in 400
    sol = SOLVE(*(jnp.asarray(v, jnp.float32) for v in NEARLY_INFEASIBLE), settings)
    assert int(sol.iterations) == 400
    assert int(sol.status) == Status.PRIMAL_INFEASIBLE_INACCURATE, Status(int(sol.status)).name
    assert not bool(sol.solved)
    # residuals alone would have passed as SOLVED_INACCURATE: the violation 3e-3 is shared by two rows
    assert float(sol.primal_residual) <= 10 * (settings.eps_abs + settings.eps_rel * 1.0)
