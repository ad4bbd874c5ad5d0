"""The ADMM QP solver against OSQP, on random families; status, batching, gradients, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from ismpc_jax import qp
from ismpc_jax.config import Solver
from ismpc_jax.qp import families, structured
from ismpc_jax.qp.problem import Status

ACCURATE = Solver(eps_abs=1e-10, eps_rel=1e-10, max_iter=50000, adaptive_rho=True, adaptive_rho_interval=50)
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


def _obj(prob, x):
    return 0.5 * x @ prob["P"] @ x + prob["q"] @ x


def _batch(probs):
    return {k: np.stack([p[k] for p in probs]) for k in "PqAlu"}


def _check_against_osqp(probs, sols):
    for i, prob in enumerate(probs):
        x_ref, status = osqp_reference(prob)
        assert status == "solved", status
        x = np.asarray(sols.x[i])
        assert int(sols.status[i]) == Status.SOLVED, (i, int(sols.status[i]), int(sols.iterations[i]))
        f, f_ref = _obj(prob, x), _obj(prob, x_ref)
        assert abs(f - f_ref) <= OBJ_TOL * (1 + abs(f_ref)), (i, f, f_ref)
        assert np.max(np.abs(x - x_ref)) <= X_TOL * (1 + np.max(np.abs(x_ref))), (i, np.max(np.abs(x - x_ref)))


single_solve = jax.jit(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, ACCURATE))


def _solve_all(probs):
    """One compiled solve per shape, called per problem (adaptive ρ refactors only where it is due)."""
    sols = [single_solve(*(p[k] for k in "PqAlu")) for p in probs]
    return qp.Solution(*(jnp.stack([getattr(s, f) for s in sols]) for f in
                         ("x", "y", "z", "status", "iterations", "primal_residual", "dual_residual")))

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
    _check_against_osqp(probs, _solve_all(probs))


@pytest.mark.parametrize("C,count", [(50, 20), (100, 8), (160, 4)])
def test_ismpc_shaped_match_osqp(C, count):
    """Cumulative-sum ZMP rows and two exponential stability rows, periodic and truncated tails."""
    rng = np.random.default_rng(C)
    probs = [families.ismpc_shaped(rng, C, tail=("periodic" if i % 2 else "truncated")) for i in range(count)]
    _check_against_osqp(probs, _solve_all(probs))


def test_at_least_200_random_problems_are_covered():
    total = sum(f[3] for f in FAMILIES) + 20 + 8 + 4
    assert total >= 200


def _infeasible_dense(rng, n=8, m=12):
    prob = families.dense(rng, n, m)
    prob["A"][-1] = prob["A"][0]
    prob["l"][-1] = prob["u"][0] + 1.0  # row 0 and the last row contradict each other
    prob["u"][-1] = prob["u"][0] + 2.0
    return prob


def test_primal_infeasible_is_certified_within_the_cap():
    rng = np.random.default_rng(7)
    settings = Solver(max_iter=5000)
    for _ in range(5):
        prob = _infeasible_dense(rng)
        sol = qp.solve(*(prob[k] for k in "PqAlu"), settings)
        assert int(sol.status) == Status.PRIMAL_INFEASIBLE, int(sol.status)
        assert np.all(np.isfinite(sol.x))
    for C in (50, 100):
        prob = families.ismpc_infeasible(rng, C)
        sol = qp.solve(*(prob[k] for k in "PqAlu"), settings)
        assert int(sol.status) == Status.PRIMAL_INFEASIBLE, (C, int(sol.status), int(sol.iterations))
        assert int(sol.iterations) < settings.max_iter


def test_dual_infeasible_linear_program():
    """min −x₁ with x₁ ≥ 0 unbounded above: a dual-infeasibility certificate."""
    P = np.zeros((2, 2))
    q = np.array([-1.0, 0.0])
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    sol = qp.solve(P, q, A, np.array([0.0, -1.0]), np.array([np.inf, 1.0]), Solver(max_iter=5000))
    assert int(sol.status) == Status.DUAL_INFEASIBLE


def test_vmap_equals_loop_and_one_infeasible_instance_leaves_others_correct():
    rng = np.random.default_rng(11)
    probs = [families.dense(rng, 10, 14) for _ in range(6)]
    probs[3] = _infeasible_dense(rng, 10, 14)
    settings = Solver(eps_abs=1e-8, eps_rel=1e-8, max_iter=20000)
    batch = _batch(probs)
    sols = jax.vmap(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, settings))(*(batch[k] for k in "PqAlu"))
    for i, prob in enumerate(probs):
        one = qp.solve(*(prob[k] for k in "PqAlu"), settings)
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
    settings = Solver(rho=0.03)
    cold = qp.solve(*(prob[k] for k in "PqAlu"), settings)
    l2, u2 = prob["l"] + 1e-4, prob["u"] + 1e-4
    warm = qp.solve(prob["P"], prob["q"], prob["A"], l2, u2, settings, qp.WarmStart(cold.x, cold.z, cold.y))
    again = qp.solve(prob["P"], prob["q"], prob["A"], l2, u2, settings)
    assert int(warm.status) == int(again.status) == Status.SOLVED
    assert int(warm.iterations) < int(again.iterations)


def test_factor_shared_by_a_batch_equals_separate_solves():
    rng = np.random.default_rng(9)
    base = families.dense(rng, 10, 14)
    qs = rng.normal(size=(5, 10))
    shift = rng.normal(scale=0.05, size=(5, 14))
    ls, us = base["l"] + shift, base["u"] + shift
    settings = Solver(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    fac = qp.factor(base["P"], base["A"], base["l"], base["u"], settings)
    batched = jax.jit(jax.vmap(lambda q, l, u: qp.solve_factored(fac, q, l, u, settings)))(qs, ls, us)
    for i in range(5):
        ref = qp.solve(base["P"], qs[i], base["A"], ls[i], us[i], settings)
        np.testing.assert_allclose(batched.x[i], ref.x, atol=1e-7)
    # the factor is not batched: vmapping over q, l, u leaves its matrices unmapped
    jaxpr = jax.make_jaxpr(jax.vmap(lambda q, l, u: qp.solve_factored(fac, q, l, u, settings).x))(qs, ls, us)
    assert "cholesky" not in str(jaxpr)


def _strictly_complementary(rng, n=6, m=9):
    """A random QP solved accurately whose active rows have |y| > 1e-3 and inactive rows slack > 1e-3."""
    while True:
        prob = families.dense(rng, n, m)
        sol = qp.solve(*(prob[k] for k in "PqAlu"), ACCURATE)
        slack = np.minimum(np.asarray(sol.z) - prob["l"], prob["u"] - np.asarray(sol.z))
        active = np.abs(np.asarray(sol.y)) > 1e-3
        if np.all(active | (slack > 1e-3)) and np.all(~active | (slack < 1e-8)) and active.any():
            return prob


@pytest.mark.parametrize("wrt", ["q", "l", "u", "P", "A"])
def test_gradients_match_central_finite_differences(wrt):
    rng = np.random.default_rng({"q": 1, "l": 2, "u": 3, "P": 4, "A": 5}[wrt])
    prob = _strictly_complementary(rng)
    weights = rng.normal(size=6)
    dual_weights = rng.normal(size=9)

    @jax.jit
    def loss(value):
        args = dict(prob)
        args[wrt] = value
        sol = qp.solve(*(args[k] for k in "PqAlu"), ACCURATE)
        return weights @ sol.x + 0.1 * dual_weights @ sol.y

    grad = np.asarray(jax.grad(loss)(jnp.asarray(prob[wrt])))
    base = np.asarray(prob[wrt], dtype=float)
    eps = 1e-6
    fd = np.zeros_like(base)
    for idx in np.ndindex(base.shape):
        if wrt == "P" and idx[0] > idx[1]:
            continue
        d = np.zeros_like(base)
        d[idx] = eps
        if wrt == "P":  # keep P symmetric: perturb (i, j) and (j, i) together
            d[idx[::-1]] = eps
        fd[idx] = (loss(base + d) - loss(base - d)) / (2 * eps)
    if wrt == "P":  # the symmetric perturbation measures g_ij + g_ji
        sym = grad + grad.T - np.diag(np.diag(grad))
        grad = np.triu(sym)
        fd = np.triu(fd)
    np.testing.assert_allclose(grad, fd, atol=2e-6, rtol=1e-4)


def test_gradient_of_factored_and_structured_solves():
    """solve_factored differentiates in (q, l, u); the structured IS-MPC operator too."""
    rng = np.random.default_rng(21)
    prob = families.ismpc_shaped(rng, 30, step_samples=20, ds_samples=5)
    st = prob["structure"]
    settings = Solver(eps_abs=1e-11, eps_rel=1e-11, max_iter=200000, rho=0.03)
    op = structured.zmp_operator(st["angles"], st["delta"], st["weights"], settings)
    w = rng.normal(size=prob["q"].shape)

    @jax.jit
    def loss(l, u):
        return w @ qp.solve_factored(op, jnp.asarray(prob["q"]), l, u, settings).x

    gl, gu = jax.grad(loss, argnums=(0, 1))(jnp.asarray(prob["l"]), jnp.asarray(prob["u"]))
    eq = prob["l"] == prob["u"]
    eps = 1e-5  # well above the solver tolerance, well below the smallest inactive slack (7e-4)
    for i in np.flatnonzero(eq):  # moving an equality row moves both bounds
        d = np.zeros_like(prob["l"])
        d[i] = eps
        fd = (loss(prob["l"] + d, prob["u"] + d) - loss(prob["l"] - d, prob["u"] - d)) / (2 * eps)
        assert float(gl[i] + gu[i]) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)
    upper_active = np.flatnonzero(np.asarray(gu) != 0)
    assert upper_active.size >= 2
    for i in upper_active[:4]:
        d = np.zeros_like(prob["l"])
        d[i] = eps
        fd = (loss(prob["l"], prob["u"] + d) - loss(prob["l"], prob["u"] - d)) / (2 * eps)
        assert float(gu[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6)


def test_structured_operator_equals_dense_solve():
    rng = np.random.default_rng(4)
    for C, tail in ((40, "truncated"), (100, "periodic")):
        prob = families.ismpc_shaped(rng, C, tail=tail)
        st = prob["structure"]
        settings = Solver(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, rho=0.03)
        op = structured.zmp_operator(st["angles"], st["delta"], st["weights"], settings)
        P, A = op.dense()
        np.testing.assert_allclose(A, prob["A"], atol=1e-12)
        np.testing.assert_allclose(P, prob["P"], atol=1e-12)
        sol = qp.solve_operator(op, jnp.asarray(prob["q"]), jnp.asarray(prob["l"]), jnp.asarray(prob["u"]), settings)
        x_ref, _ = osqp_reference(prob)
        assert int(sol.status) == Status.SOLVED
        np.testing.assert_allclose(sol.x, x_ref, atol=1e-6)


@pytest.mark.parametrize("linear_solver", ["cholesky", "inverse"])
def test_float32_reaches_the_default_tolerance(linear_solver):
    """float32 reaches the default eps 1e-4 as float64 does, and lands as close to the exact solution.

    At eps 1e-4 the residuals, not x, are controlled: on IS-MPC QPs the stability row's
    multiplier is large and x differs from the exact solution by a few 1e-2 in either
    precision. float32 must not be worse than float64 at the same tolerance (factor 2).
    """
    rng = np.random.default_rng(8)
    prob = families.ismpc_shaped(rng, 100)
    settings = Solver(linear_solver=linear_solver, rho=0.03)
    x_ref, _ = osqp_reference(prob)
    sol64 = qp.solve(*(prob[k] for k in "PqAlu"), settings)
    err64 = np.max(np.abs(np.asarray(sol64.x) - x_ref))
    args32 = [np.asarray(prob[k], np.float32) for k in "PqAlu"]
    sol32 = qp.solve(*args32, settings)
    assert sol32.x.dtype == jnp.float32
    assert int(sol32.status) == int(sol64.status) == Status.SOLVED
    err32 = np.max(np.abs(np.asarray(sol32.x, float) - x_ref))
    assert err32 <= 2 * err64 + 1e-3, (err32, err64)
    viol = np.maximum(prob["l"] - prob["A"] @ np.asarray(sol32.x, float), prob["A"] @ np.asarray(sol32.x, float) - prob["u"])
    assert np.max(viol) < 1e-3
    # the same in the structured operator
    st = prob["structure"]
    op = structured.zmp_operator(np.asarray(st["angles"], np.float32), st["delta"], np.asarray(st["weights"], np.float32), settings)
    sol = qp.solve_operator(op, *(jnp.asarray(a) for a in args32[1:2] + args32[3:]), settings)
    assert sol.x.dtype == jnp.float32 and int(sol.status) == Status.SOLVED
    assert np.max(np.abs(np.asarray(sol.x, float) - x_ref)) <= 2 * err64 + 1e-3


def test_mismatched_shapes_raise_naming_the_shapes():
    P, q, A, l, u = np.eye(3), np.zeros(3), np.zeros((2, 3)), np.zeros(2), np.ones(2)
    with pytest.raises(ValueError, match=r"mismatched QP shapes: got P\[3, 3\], q\[4\].*expected q\[3\]"):
        qp.solve(P, np.zeros(4), A, l, u)
    with pytest.raises(ValueError, match=r"expected l\[2\], u\[2\]"):
        qp.solve(P, q, A, np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="must be 2-D"):
        qp.solve(np.zeros(3), q, A, l, u)
    fac = qp.factor(P, A, l, u)
    with pytest.raises(ValueError, match=r"q has shape \[5\]; the factor is for n=3, m=2"):
        qp.solve_factored(fac, np.zeros(5), l, u)


@pytest.mark.parametrize("case,match", [
    ("l_gt_u", r"row 1: l\[1\] = 2.0 > u\[1\] = 1.0"),
    ("nan_q", r"q\[0\] = nan: must be finite"),
    ("inf_A", r"A\[0, 1\] = inf: must be finite"),
    ("nan_l", r"l\[0\] is NaN"),
    ("plus_inf_l", r"l\[0\] = \+inf"),
    ("asym_P", "P must be symmetric"),
])
def test_bad_values_raise_eagerly_and_give_a_status_under_jit(case, match):
    P, q, A = np.eye(2), np.zeros(2), np.eye(2)
    l, u = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    if case == "l_gt_u":
        l[1] = 2.0
    elif case == "nan_q":
        q[0] = np.nan
    elif case == "inf_A":
        A[0, 1] = np.inf
    elif case == "nan_l":
        l[0] = np.nan
    elif case == "plus_inf_l":
        l[0] = np.inf
    elif case == "asym_P":
        P[0, 1] = 0.5
    with pytest.raises(ValueError, match=match):
        qp.solve(P, q, A, l, u)
    if case == "asym_P":
        return  # asymmetry is a modelling error; under jit the symmetric part is used
    sol = jax.jit(qp.solve)(P, q, A, l, u)
    assert int(sol.status) == Status.INVALID_INPUT
    assert int(sol.iterations) == 0
    assert np.all(np.isfinite(np.asarray(sol.x))) and np.all(np.isfinite(np.asarray(sol.y)))


def test_indefinite_cost_is_invalid_input_under_jit():
    P = np.array([[1.0, 0.0], [0.0, -1.0]])
    sol = jax.jit(qp.solve)(P, np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    assert int(sol.status) == Status.INVALID_INPUT
    assert np.all(np.isfinite(np.asarray(sol.x)))


def test_overflow_gives_non_finite_status_not_nan():
    """float32 data near the overflow limit: the ADMM matrix overflows; a status, never NaN."""
    P = np.eye(2, dtype=np.float32) * 1e30
    q = np.array([3e38, -3e38], np.float32)
    A = np.eye(2, dtype=np.float32) * 1e30
    sol = jax.jit(lambda *a: qp.solve(*a, Solver(scaling_iterations=0)))(P, q, A, np.full(2, -3e38, np.float32), np.full(2, 3e38, np.float32))
    assert int(sol.status) == Status.NON_FINITE
    assert np.all(np.isfinite(np.asarray(sol.x)))


def test_inaccurate_after_stops_early_within_ten_times_the_tolerances():
    """solver.inaccurate_after: from that iteration on, residuals within 10× the tolerances end the solve as
    SOLVED_INACCURATE (what the cap would return); never later than the default, which it leaves unchanged."""
    rng = np.random.default_rng(5)
    eps = 1e-7
    base = Solver(eps_abs=eps, eps_rel=0.0, max_iter=20000)
    early = Solver(eps_abs=eps, eps_rel=0.0, max_iter=20000, inaccurate_after=10)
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
