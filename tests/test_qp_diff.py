"""Implicit differentiation (qp.diff) against central finite differences, dense, factored and structured."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import qp
from ismpc_jax.qp import families, structured
from qp_helpers import ACCURATE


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
