"""Implicit differentiation (qp.diff) against central finite differences, dense, factored and structured."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import diff, families, structured
from qp_helpers import ACCURATE


# one compile of the accurate dense solve (and one of its gradient) for every draw and every parametrization below
_SOLVE = jax.jit(lambda P, q, A, l, u: qp.solve(P, q, A, l, u, ACCURATE))


def _loss(P, q, A, l, u, weights, dual_weights):
    sol = _SOLVE(P, q, A, l, u)
    return weights @ sol.x + 0.1 * dual_weights @ sol.y


_GRAD = jax.jit(jax.grad(_loss, argnums=(0, 1, 2, 3, 4)))


def _strictly_complementary(rng, n=6, m=9):
    """A random QP solved accurately whose active rows have |y| > 1e-3 and inactive rows slack > 1e-3."""
    while True:
        prob = families.dense(rng, n, m)
        sol = _SOLVE(*(prob[k] for k in "PqAlu"))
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

    def loss(value):
        args = dict(prob)
        args[wrt] = value
        return _loss(*(jnp.asarray(args[k]) for k in "PqAlu"), weights, dual_weights)

    grad = np.asarray(_GRAD(*(jnp.asarray(prob[k]) for k in "PqAlu"), weights, dual_weights)["PqAlu".index(wrt)])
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
    settings = qp.Settings(eps_abs=1e-11, eps_rel=1e-11, max_iter=200000, rho=0.03)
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


@pytest.mark.parametrize("dtype, tilt, biased, refined", [(jnp.float64, 2e-4, 1e-2, 1e-7), (jnp.float32, 1e-2, 5e-2, 5e-5)])
def test_refinement_removes_the_regularization_bias_on_an_ill_conditioned_active_set(dtype, tilt, biased, refined):
    """Two nearly parallel equality rows (σ_min(A) ≈ tilt/√2): the KKT regularization alone (ε = 1e-10 in float64,
    the floor 10·eps ≈ 1.2e-6 in float32, each × scale) biases d(gᵀx)/db, and 3 refinement passes remove it.

    Measured (exact solution, ∞-norm relative error): float64 1.5e-2 unrefined, 4.8e-8 refined; float32 6.6e-2,
    2.0e-5 (each pass multiplies the bias by ε/σ_min² ≈ 0.015 and 0.067).
    """
    P, q = np.eye(2), np.array([-3.0, -1.0])
    A = np.array([[1.0, 0.0], [1.0, tilt]])
    b = np.array([1.0, 1.0 + 0.5 * tilt])
    x = np.linalg.solve(A, b)  # both rows active: l = u = b
    y = -np.linalg.solve(A.T, P @ x + q)  # P x + q + Aᵀ y = 0
    g = np.array([0.7, -0.4])
    exact = np.linalg.solve(A.T, g)  # d(gᵀx)/db, x = A⁻¹ b
    c = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    vjp = jax.jit(diff.kkt_vjp, static_argnums=(11, 12))
    errors = []
    for steps in (0, 3):
        _, _, _, dl, du = vjp(c(P), c(A), c(b), c(b), c(x), c(y), c(A @ x), jnp.int32(qp.Status.SOLVED),
                            c(g), c(np.zeros(2)), c(np.zeros(2)), 1e-10, steps)
        errors.append(np.max(np.abs(np.asarray(dl + du, float) - exact)) / np.max(np.abs(exact)))
    assert errors[0] > biased and errors[1] < refined, errors
