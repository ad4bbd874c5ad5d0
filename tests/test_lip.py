"""LIP models against independent references: matrix exponential and fine-step ODE integration."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import lip


def _augmented_expm(eta, delta, with_disturbance=False):
    """expm of [[A_c, B_c, E_c], [0, 0, 0], [0, 0, 0]] δ: the exact zero-order-hold discretization."""
    a, b, e = lip.continuous_model(eta)
    cols = 5 if with_disturbance else 4
    M = jnp.zeros((cols, cols))
    M = M.at[:3, :3].set(a).at[:3, 3].set(b)
    if with_disturbance:
        M = M.at[:3, 4].set(e)
    Phi = jax.scipy.linalg.expm(M * delta)
    return Phi[:3, :3], Phi[:3, 3], (Phi[:3, 4] if with_disturbance else None)


@pytest.mark.parametrize("com_height", [0.23, 0.33, 0.78, 1.6])
@pytest.mark.parametrize("delta", [0.005, 0.01, 0.05])
def test_discrete_model_is_matrix_exponential(com_height, delta):
    eta = lip.eta(com_height)
    A, B = lip.discrete_model(eta, delta)
    A_ref, B_ref, E_ref = _augmented_expm(eta, delta, with_disturbance=True)
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(B, B_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(lip.disturbance_input(eta, delta), E_ref, rtol=0, atol=1e-14)


def test_appendix_typos_are_not_reproduced():
    """(A.1) prints δ + sinh(ηδ)/η; the exact term is δ − sinh(ηδ)/η (docs/errata.md#eq-a-1)."""
    eta, delta = lip.eta(0.78), 0.05
    _, B = lip.discrete_model(eta, delta)
    assert float(B[0]) == pytest.approx(float(delta - np.sinh(eta * delta) / eta), abs=1e-15)
    assert B[0] < 0  # the printed sign would make it positive


def _rk4(f, x, t0, t1, steps):
    h = (t1 - t0) / steps
    t = t0
    for _ in range(steps):
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return x


def test_exact_integration_matches_fine_ode_integration():
    """A piecewise-linear ZMP over 40 steps with a disturbance: exact steps vs RK4 at 1/200 of δ."""
    rng = np.random.default_rng(3)
    eta, delta = float(lip.eta(0.78)), 0.01
    x = np.array([0.01, -0.05, 0.0])
    inputs = rng.normal(scale=0.3, size=40)
    w = 0.4
    exact = jnp.asarray(x)
    ref = x.copy()
    for i, v in enumerate(inputs):
        exact = lip.step(exact, v, eta, delta, w)
        f = lambda t, s, v=v: np.array([s[1], eta**2 * (s[0] - s[2]) + w, v])  # noqa: E731
        ref = _rk4(f, ref, i * delta, (i + 1) * delta, 200)
    np.testing.assert_allclose(exact, ref, rtol=0, atol=1e-11)


def test_decoupled_coordinates_round_trip_and_dynamics():
    eta = lip.eta(0.5)
    xu, xs = lip.to_decoupled(0.3, -0.2, eta)
    xc, vc = lip.from_decoupled(xu, xs, eta)
    assert float(xc) == pytest.approx(0.3) and float(vc) == pytest.approx(-0.2)
    # (3.12): ẋ_u = η (x_u − x_z) along the exact flow with a fixed ZMP
    state, xz, h = jnp.array([0.3, -0.2, 0.05]), 0.05, 1e-6
    nxt = lip.step(state, 0.0, eta, h)
    dxu = (lip.unstable_component(nxt, eta) - lip.unstable_component(state, eta)) / h
    assert float(dxu) == pytest.approx(float(eta * (lip.unstable_component(state, eta) - xz)), rel=1e-5)


def test_vertical_lip_equilibrium():
    """(3.21): at rest the CoM sits g/η² above the vertical ZMP."""
    eta, g = lip.eta(0.8), 9.81
    state = jnp.array([0.8 + 0.1, 0.0, 0.1])
    for _ in range(100):
        state = lip.vertical_step(state, 0.0, eta, 0.01, g)
    np.testing.assert_allclose(state, [0.9, 0.0, 0.1], atol=1e-12)


def test_zmp_from_com_inverts_the_lip():
    eta = lip.eta(0.78)
    assert float(lip.zmp_from_com(0.1, eta**2 * (0.1 - 0.04) + 0.3, eta, 0.3)) == pytest.approx(0.04)


def test_jit_vmap_grad():
    heights = jnp.linspace(0.2, 1.0, 7)
    A, B = jax.vmap(lambda z: lip.discrete_model(lip.eta(z), 0.01))(heights)
    for i, z in enumerate(heights):
        Ai, Bi = lip.discrete_model(lip.eta(z), 0.01)
        np.testing.assert_allclose(A[i], Ai, atol=1e-15)
        np.testing.assert_allclose(B[i], Bi, atol=1e-15)
    f = jax.jit(lambda z: lip.step(jnp.array([0.0, 0.1, 0.02]), 0.3, lip.eta(z), 0.01)[0])
    g = jax.grad(f)(0.78)
    eps = 1e-6
    assert float(g) == pytest.approx(float((f(0.78 + eps) - f(0.78 - eps)) / (2 * eps)), rel=1e-6)
