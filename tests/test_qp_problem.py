"""Input checks and results (qp.problem): shapes, bad values eagerly and under jit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp.problem import Status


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
    ("asym_P", r"P must be symmetric \(P = Pᵀ\): max \|P − Pᵀ\| = 0.5 > 1e-08"),
    ("huge_q", r"q\[0\] = 1e\+30: must be below 1e\+20 in magnitude"),
    ("huge_A", r"A\[1, 0\] = -1e\+20: must be below 1e\+20 in magnitude"),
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
    elif case == "huge_q":
        q[0] = 1e30  # OSQP solves it; ADMM without cost scaling on q ran to the cap with x = 3e17 outside its box
    elif case == "huge_A":
        A[1, 0] = -1e20
    with pytest.raises(ValueError, match=match):
        qp.solve(P, q, A, l, u)
    sol = jax.jit(qp.solve)(P, q, A, l, u)
    assert int(sol.status) == Status.INVALID_INPUT
    assert int(sol.iterations) == 0
    assert np.all(np.isfinite(np.asarray(sol.x))) and np.all(np.isfinite(np.asarray(sol.y)))


def test_indefinite_cost_is_invalid_input_under_jit():
    P = np.array([[1.0, 0.0], [0.0, -1.0]])
    sol = jax.jit(qp.solve)(P, np.zeros(2), np.eye(2), -np.ones(2), np.ones(2))
    assert int(sol.status) == Status.INVALID_INPUT
    assert np.all(np.isfinite(np.asarray(sol.x)))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_an_asymmetric_cost_is_invalid_input_at_iteration_zero_under_jit(dtype):
    """It ran 4000 iterations to MAX_ITER; rounding-level asymmetry (float32 products) is accepted."""
    solve = jax.jit(qp.solve)
    P = np.array([[1.0, 0.5], [0.0, 1.0]])
    sol = solve(*(jnp.asarray(v, dtype) for v in (P, np.zeros(2), np.eye(2), np.zeros(2), np.ones(2))))
    assert int(sol.status) == Status.INVALID_INPUT and int(sol.iterations) == 0
    rng = np.random.default_rng(0)
    M = jnp.asarray(rng.normal(size=(6, 6)), dtype)
    P = M @ M.T / 6 + 0.1 * jnp.eye(6, dtype=dtype)
    P = P.at[0, 1].add(float(jnp.finfo(dtype).eps) * 4)  # rounding-level asymmetry
    sol = solve(P, jnp.ones(6, dtype), jnp.eye(6, dtype=dtype), -jnp.ones(6, dtype), jnp.ones(6, dtype))
    assert int(sol.status) == Status.SOLVED


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_data_beyond_infinity_is_invalid_input_under_jit(dtype):
    """q = 1e30 ran to MAX_ITER with x = 3e17 (float32) far outside its box [-1, 1]."""
    args = (np.eye(2), np.array([1e30, 1.0]), np.eye(2), -np.ones(2), np.ones(2))
    sol = jax.jit(qp.solve)(*(jnp.asarray(v, dtype) for v in args))
    assert int(sol.status) == Status.INVALID_INPUT and int(sol.iterations) == 0
    assert np.all(np.asarray(sol.x) == 0)
    fac = qp.factor(np.eye(2), np.eye(2))
    sol = jax.jit(lambda q: qp.solve_factored(fac, q, -jnp.ones(2), jnp.ones(2)))(jnp.asarray([1e30, 1.0]))
    assert int(sol.status) == Status.INVALID_INPUT


def test_a_warm_start_of_the_wrong_length_raises_naming_it():
    P, q, A, l, u = np.eye(2), np.zeros(2), np.ones((3, 2)), -np.ones(3), np.ones(3)
    for solve in (qp.solve, jax.jit(qp.solve)):
        with pytest.raises(ValueError, match=r"warm_start.x has shape \[3\]; expected \[2\] \(n = 2\)"):
            solve(P, q, A, l, u, warm_start=qp.WarmStart(np.zeros(3)))
        with pytest.raises(ValueError, match=r"warm_start.y has shape \[2\]; expected \[3\] \(m = 3\)"):
            solve(P, q, A, l, u, warm_start=(None, None, np.zeros(2)))
    fac = qp.factor(P, A)
    with pytest.raises(ValueError, match=r"warm_start.z has shape \[4\]; expected \[3\]"):
        qp.solve_factored(fac, q, l, u, warm_start=qp.WarmStart(None, np.zeros(4)))
    with pytest.raises(ValueError, match=r"warm_start.x has shape \[1\]; expected \[2\]"):
        qp.solve_operator(fac, q, l, u, qp.Settings(), qp.WarmStart(np.zeros(1)))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_skipped_and_invalid_solves_have_finite_documented_fills(dtype):
    """No iteration ran: x, z, y are the warm start (zeros without one), iterations and residuals 0 (they were +inf)."""
    fac = qp.factor(jnp.eye(2, dtype=dtype), jnp.eye(2, dtype=dtype))
    skipped = jnp.asarray(Status.SKIPPED, jnp.int32)
    warm = qp.WarmStart(jnp.asarray([0.5, -0.5], dtype))
    bounds = -jnp.ones(2, dtype), jnp.ones(2, dtype)
    sols = [qp.solve_operator(fac, jnp.zeros(2, dtype), *bounds, qp.Settings(), status0=skipped),
            qp.solve_operator(fac, jnp.zeros(2, dtype), *bounds, qp.Settings(), warm, status0=skipped),
            jax.jit(qp.solve)(jnp.eye(2, dtype=dtype), jnp.asarray([jnp.nan, 0.0], dtype), jnp.eye(2, dtype=dtype), *bounds)]
    for sol, status in zip(sols, (Status.SKIPPED, Status.SKIPPED, Status.INVALID_INPUT)):
        assert int(sol.status) == status
        for leaf in jax.tree.leaves(sol):
            assert np.all(np.isfinite(np.asarray(leaf)))
        assert int(sol.iterations) == 0 and float(sol.primal_residual) == 0 and float(sol.dual_residual) == 0
    np.testing.assert_allclose(sols[1].x, [0.5, -0.5])
    np.testing.assert_allclose(sols[1].z, [0.5, -0.5])  # a warm x alone starts z at Ax, as OSQP
    assert np.all(np.asarray(sols[0].x) == 0)
