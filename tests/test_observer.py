"""Disturbance observer (7.23)–(7.24): model, exact discretization, pole placement, convergence (constant and ramp)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from ismpc_jax import config, disturbances, ismpc, lip, observer

ETA = float(lip.eta(0.33))
POLES = np.array([-20.0, -21.0, -22.0, -23.0, -24.0])
SIM = jax.jit(ismpc.simulate, static_argnames=("steps", "differentiable"))


def test_augmented_model_is_7_23():
    a, b, c = observer.augmented_model(ETA)
    e2 = ETA**2
    expected = np.array([[0, 1, 0, 0, 0], [e2, 0, -e2, 1, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 1], [0, 0, 0, 0, 0]])
    np.testing.assert_allclose(a, expected, rtol=1e-15)
    np.testing.assert_array_equal(b, [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(c, [[1, 0, 0, 0, 0], [0, 0, 1, 0, 0]])
    # observable (Sect. 7.5): the observability matrix has full rank
    obs = np.concatenate([np.asarray(c) @ np.linalg.matrix_power(np.asarray(a), i) for i in range(5)])
    assert np.linalg.matrix_rank(obs) == 5


def test_discretization_is_exact():
    T = 0.01
    a_d, b_d, _ = observer.discretize(ETA, T)
    a, b, _ = (np.asarray(m) for m in observer.augmented_model(ETA))
    np.testing.assert_allclose(a_d, scipy.linalg.expm(a * T), atol=1e-13)
    full = scipy.linalg.expm(np.block([[a, b[:, None]], [np.zeros((1, 6))]]) * T)
    np.testing.assert_allclose(b_d, full[:5, 5], atol=1e-13)
    # with ẇ = 0 the (x_c, ẋ_c, x_z) block is the perturbed LIP step (7.4)
    s, w, u = np.array([0.01, -0.02, 0.005]), 0.7, 0.3
    ref = lip.step(s, u, ETA, T, w)
    np.testing.assert_allclose((np.asarray(a_d) @ np.r_[s, w, 0.0] + np.asarray(b_d) * u)[:3], ref, atol=1e-14)


@pytest.mark.parametrize("period", [0.01, 0.05])
def test_poles_are_placed_exactly(period):
    obs = observer.design(ETA, period, POLES)
    eig = np.sort(np.linalg.eigvals(np.asarray(observer.error_matrix(obs))).real)
    np.testing.assert_allclose(eig, np.sort(np.exp(POLES * period)), rtol=1e-9)
    L, M = observer.place(ETA, period, POLES)
    np.testing.assert_allclose(np.asarray(obs.a) @ np.asarray(M), L, atol=1e-12)


def _true_run(w0, w1, steps=250, T=0.01, seed=0):
    """Exact sampled trajectory of the augmented system with w = w0 + w1 t and a random input; observer alongside."""
    obs = observer.design(ETA, T, POLES)
    u = jnp.asarray(np.random.default_rng(seed).normal(size=steps) * 0.1)
    x0 = jnp.array([0.01, 0.0, 0.0, w0, w1])

    def body(carry, ui):
        x, est = carry
        est = observer.correct(obs, est, observer.measure(x[:3]))
        err = est - x
        return (obs.a @ x + obs.b * ui, observer.predict(obs, est, ui)), err

    _, err = jax.jit(lambda x, u: jax.lax.scan(body, (x, observer.initial_state(x[:3])), u))(x0, u)
    return np.asarray(err)


@pytest.mark.parametrize("w0,w1", [(0.84, 0.0), (0.2, 0.5)])  # a constant force, and a ramp
def test_estimate_converges_for_constant_and_ramp_disturbances(w0, w1):
    err = _true_run(w0, w1)
    assert np.abs(err[0, 3]) > 0.1  # it starts from ŵ = 0
    assert np.abs(err[-1]).max() < 1e-9, err[-1]  # poles −20…−24 over 2.5 s (near-repeated: t³ e^{−20t} transients)
    assert np.abs(err[100:, 3]).max() < np.abs(err[:10, 3]).max() * 1e-3


def test_closed_loop_estimate_converges_to_a_constant_force():
    """Observer-based IS-MPC against an unknown 3.8 N sagittal force (Fig. 7.6): ŵ → F/m, and it stays feasible."""
    cfg = config.load("configs/nao_robust_observer_constant.toml")
    cfg = config.override(cfg, {"simulation.duration": 4.0})
    traj = SIM(cfg, disturbances.from_config(cfg))
    assert int(traj.final.failed_step) == -1
    what = np.asarray(traj.steps.compensation)
    np.testing.assert_allclose(what[-1], [3.8 / 4.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(traj.final.observer)[:, 3], [3.8 / 4.5, 0.0], atol=1e-6)


def test_observer_design_jits_and_vmaps_over_poles():
    f = jax.jit(jax.vmap(lambda p: observer.design(ETA, 0.01, p).gain))
    gains = f(jnp.stack([jnp.asarray(POLES), jnp.asarray(POLES) * 2]))
    assert gains.shape == (2, 5, 2) and np.all(np.isfinite(gains))


def test_closed_loop_at_the_sect_7_6_rates_tracks_a_ramp_force():
    """δ = 0.05 s re-solved every 0.01 s (Sect. 7.6): the observer runs at the re-solve period and tracks a ramp.

    An unknown force rising at 0.38 N/s from t = 0.5 s (w slope 0.0844 m/s³), held over each period on
    the plant: after the transient ŵ follows w to within a few staircase steps and ŵ̇ gives the slope.
    """
    cfg = config.override(config.load("configs/nao_robust_observer_constant.toml"), {
        "simulation.duration": 4.0, "disturbance.force": [0.0, 3.8], "disturbance.onset": 0.5, "disturbance.ramp": 10.0})
    assert cfg.mpc.sampling_time == 0.05 and cfg.mpc.period == 0.01
    model = ismpc.prepare(config.cast(cfg))
    np.testing.assert_allclose(model.observer.a, observer.design(ETA, 0.01, POLES).a, rtol=1e-12)  # not at δ
    traj = SIM(cfg, disturbances.from_config(cfg))  # the shapes of the constant-force test: no new compile
    assert int(traj.final.failed_step) == -1
    t = np.asarray(traj.steps.time)
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-12)
    w, what = np.asarray(traj.steps.disturbance)[:, 1], np.asarray(traj.steps.compensation)[:, 1]
    slope = 0.38 / 4.5
    np.testing.assert_allclose(w[t >= 1.0], slope * (t[t >= 1.0] - 0.5), atol=1e-12)
    late = t >= 2.0
    assert np.abs(what[late] - w[late]).max() < 3 * slope * 0.01, np.abs(what[late] - w[late]).max()
    assert float(np.asarray(traj.final.observer)[1, 4]) == pytest.approx(slope, rel=0.02)
    assert np.abs(what[t < 0.5]).max() < 1e-9  # nothing to estimate before the onset
