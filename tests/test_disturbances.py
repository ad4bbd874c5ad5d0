"""Disturbance signals: values, the class (7.1)/(7.2), what the controller sees, pushes in the loop, the config section."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, disturbances, ismpc, lip
from ismpc_jax.config import ConfigError

SIM = jax.jit(ismpc.simulate, static_argnames=("steps", "differentiable"))


def test_signal_values():
    t = jnp.asarray(1.3)
    np.testing.assert_allclose(disturbances.Constant(jnp.array([0.2, -0.1]))(t), [0.2, -0.1])
    step = disturbances.Step(jnp.array([1.0, 2.0]), jnp.asarray(1.0), jnp.asarray(0.0))
    np.testing.assert_allclose(step(jnp.asarray(0.99)), [0, 0])
    np.testing.assert_allclose(step(jnp.asarray(1.0)), [1, 2])
    ramp = disturbances.Step(jnp.array([1.0, 2.0]), jnp.asarray(1.0), jnp.asarray(0.5))
    np.testing.assert_allclose(ramp(t), [0.6, 1.2])
    sine = disturbances.Sinusoid(jnp.array([0.1, 0.0]), jnp.array([0.5, 0.2]), jnp.asarray(2.0), jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(sine(t), [0.1 + 0.5 * math.sin(2.6), 0.2 * math.sin(3.6)])
    slope = disturbances.Slope(jnp.deg2rad(2.3), jnp.asarray(math.pi / 2), jnp.asarray(9.81))
    np.testing.assert_allclose(slope(t), [0.0, 9.81 * math.sin(math.radians(2.3))], atol=1e-15)
    env = disturbances.Envelope(sine, jnp.asarray(1.0), jnp.asarray(1.0))
    np.testing.assert_allclose(env(t), 0.3 * np.asarray(sine(t)))
    total = disturbances.Sum((step, sine, slope))
    np.testing.assert_allclose(total(t), np.asarray(step(t)) + np.asarray(sine(t)) + np.asarray(slope(t)))


def test_slope_range_is_the_thesis_slope_case():
    """Sect. 7.6: a slope in 1°–2.6° gives w_m ≈ 0.31 m/s² and Δ_max ≈ 0.14 m/s²."""
    wm, dm = disturbances.slope_range(math.radians(1.0), math.radians(2.6))
    assert float(wm) == pytest.approx(0.31, abs=0.005) and float(dm) == pytest.approx(0.14, abs=0.005)


def test_push_jump_is_the_exact_free_motion_from_the_push_time():
    """A push inside [t0, t1) equals stepping the LIP to the push, adding Δv, and stepping the rest."""
    eta, t0, period = float(lip.eta(0.33)), 1.0, 0.01
    push = disturbances.push_from_impulse(1.004, math.radians(30), 0.45, 4.5)  # 0.1 m/s
    state = jnp.array([[0.01, 0.02, 0.0], [0.0, -0.01, 0.005]])
    u = jnp.array([0.1, -0.2])
    direct = jax.vmap(lambda s, v: lip.step(s, v, eta, period))(state, u) + push.jump(t0, t0 + period, eta)
    mid = jax.vmap(lambda s, v: lip.step(s, v, eta, 0.004))(state, u)
    mid = mid.at[:, 1].add(0.1 * jnp.array([math.cos(math.radians(30)), math.sin(math.radians(30))]))
    split = jax.vmap(lambda s, v: lip.step(s, v, eta, 0.006))(mid, u)
    np.testing.assert_allclose(direct, split, atol=1e-14)
    assert np.all(np.asarray(push.jump(0.99, 1.0, eta)) == 0) and np.all(np.asarray(push.jump(1.01, 1.02, eta)) == 0)



@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_a_past_push_adds_nothing_long_after_it(dtype):
    """Long after a push (or the config's zero push at t = 0), its jump is 0, not inf·0 = NaN from sinh(ητ)."""
    push = disturbances.Push(jnp.asarray(0.0, dtype), jnp.asarray(0.0, dtype), jnp.asarray(0.0, dtype))
    for t in (24.9, 100.0, 400.0):
        jump = push.jump(jnp.asarray(t, dtype), jnp.asarray(t + 0.1, dtype), jnp.asarray(3.6, dtype))
        np.testing.assert_array_equal(np.asarray(jump), np.zeros((2, 3)))
    grad = jax.grad(lambda v: disturbances.Push(jnp.asarray(0.0, dtype), jnp.asarray(0.0, dtype), v).jump(
        jnp.asarray(30.0, dtype), jnp.asarray(30.1, dtype), 3.6).sum())(jnp.asarray(0.1, dtype))
    assert float(grad) == 0.0


@pytest.mark.parametrize("midrange", ["constant", "walk"])
def test_bounded_draws_are_in_the_class_and_reproducible(midrange):
    delta_max, interval, res = 0.08, 0.05, 0.01
    draw = jax.jit(jax.vmap(lambda k: disturbances.bounded(k, 3.0, interval, res, delta_max, midrange, 0.5, 0.3,
                                                           (0.1, -0.2))))
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    sig = draw(keys)
    t = jnp.arange(0.0, 3.0, 0.0025)
    w, wm = jax.jit(jax.vmap(lambda s: (jax.vmap(s)(t), jax.vmap(s.midrange)(t))))(sig)  # (64, T, 2) each
    assert np.all(np.abs(w - wm) <= delta_max + 1e-12)  # (7.1)
    steps = np.diff(np.asarray(sig.midranges), axis=1)
    assert np.all(np.abs(steps) <= delta_max + 1e-12)  # (7.2)
    if midrange == "constant":
        np.testing.assert_allclose(wm, np.broadcast_to([0.1, -0.2], wm.shape))
    else:
        assert np.all(np.abs(np.asarray(sig.midranges)) <= 0.3 + 1e-12) and np.abs(steps).max() > 0.04
    # the mid-range is constant over each interval [kδ, (k+1)δ), the variation over each resolution step
    np.testing.assert_allclose(wm[:, 20], wm[:, 39])  # t = 0.05 and 0.0975
    again = draw(keys)
    np.testing.assert_array_equal(again.variation, sig.variation)
    assert not np.allclose(sig.variation[0], sig.variation[1])


def test_scenario_views():
    sig = disturbances.Sum((disturbances.Constant(jnp.array([0.3, 0.1])),
                            jax.jit(disturbances.bounded, static_argnums=(1, 2, 3))(jax.random.PRNGKey(0), 1.0, 0.05, 0.01, 0.05)))
    t = jnp.asarray(0.33)
    known = jax.jit(lambda s: s.known(t))
    true = np.asarray(jax.jit(sig)(t))
    assert np.allclose(known(disturbances.Scenario(sig, seen="true")), true)
    np.testing.assert_allclose(known(disturbances.Scenario(sig, seen="midrange")), [0.3, 0.1])
    part = disturbances.Scenario(sig, jnp.array([0.9, 0.0]), jnp.array([0.0, 0.31]), seen="affine")
    np.testing.assert_allclose(known(part), [0.9 * true[0], 0.31])
    np.testing.assert_allclose(known(disturbances.Scenario(sig, seen="none")), [0, 0])
    with pytest.raises(ValueError, match="seen = 'all'"):
        disturbances.Scenario(sig, seen="all")


def test_a_batch_of_pushes_in_the_closed_loop():
    """vmap over push magnitudes, directions and times: the state right after each push jumps by exactly Δv."""
    cfg = config.override(config.load("configs/nao_robust.toml"), {"simulation.duration": 0.6, "robust.compensation": "none"})
    eta = float(lip.eta(cfg.robot.com_height))
    base = disturbances.from_config(cfg)
    pushes = disturbances.Push(jnp.array([0.303, 0.303, 0.41]), jnp.array([0.0, 2.0, -1.0]), jnp.array([0.0, 0.05, 0.1]))
    scen = jax.vmap(lambda p: disturbances.Scenario(disturbances.Sum((p,)), base.gain, base.bias, base.seen))(pushes)
    traj = jax.jit(jax.vmap(ismpc.simulate, in_axes=(None, 0)))(cfg, scen)
    vel = np.asarray(traj.steps.com_velocity)  # velocity at the start of each period (K = 60)
    assert np.all(np.asarray(traj.final.failed_step) == -1)
    # up to t_k = 0.30 the runs agree; the push at 0.303 lands in [0.30, 0.31): at 0.31 ẋ_c carries Δv cosh(η·0.007)
    np.testing.assert_allclose(vel[1, :31], vel[0, :31], atol=1e-12)
    jump = vel[1, 31] - vel[0, 31]
    np.testing.assert_allclose(jump, 0.05 * np.cosh(eta * 0.007) * np.array([np.cos(2.0), np.sin(2.0)]), atol=1e-9)
    assert np.allclose(vel[2, :41], vel[0, :41], atol=1e-12) and not np.allclose(vel[2, 42], vel[0, 42])


def _rules():
    for f in dataclasses.fields(config.Disturbance):
        yield pytest.param(f.name, f.metadata["rule"], id=f.name)


@pytest.mark.parametrize("name,rule", list(_rules()))
def test_disturbance_section_rejects_each_violation(name, rule):
    with pytest.raises(ConfigError) as info:
        config.Disturbance(**{name: rule.violation})
    assert str(info.value).startswith(f"disturbance.{name} = ") and "must" in str(info.value)
    assert config.describe(config.Disturbance)  # every field is documented (doc strings checked below)


def test_disturbance_section_docs_and_cross_rule():
    for f in dataclasses.fields(config.Disturbance):
        assert f.metadata.get("doc"), f.name
    with pytest.raises(ConfigError, match=r"disturbance.random_limit = 0.05: must be >= disturbance.random_range"):
        config.loads("[disturbance]\nrandom = 'walk'\nrandom_range = 0.08\nrandom_limit = 0.05")


def test_from_config_converts_forces_with_the_mass():
    cfg = config.override(config.load("configs/nao_robust.toml"), {
        "disturbance.force": [3.2, 0.0], "disturbance.onset": 1.0, "disturbance.sinusoid_force": [0.0, 0.9],
        "disturbance.sinusoid_frequency": 2.0, "disturbance.slope_angle": 0.01, "disturbance.seen": "none"})
    sc = disturbances.from_config(cfg)
    w = np.asarray(sc.signal(jnp.asarray(1.5)))
    g = 9.81 * math.sin(0.01)
    np.testing.assert_allclose(w, [3.2 / 4.5 + g, 0.9 / 4.5 * math.sin(3.0)], rtol=1e-12)
    np.testing.assert_allclose(sc.signal(jnp.asarray(0.5)), [g, 0.0], atol=1e-15)


def test_sample_at_sums_scenarios_and_functions_in_the_dtype_and_zeros_for_none():
    push = disturbances.Push(jnp.asarray(0.105), jnp.asarray(0.0), jnp.asarray(0.1))
    a = disturbances.Scenario(disturbances.Sum((disturbances.Constant(jnp.array([0.1, -0.2])), push)))
    f = lambda t, state: (jnp.array([0.01, 0.02]), None)  # noqa: E731
    eta = jnp.asarray(6.0)
    s = disturbances.sample_at((a, f, None), jnp.asarray(0.1), 0.01, eta, jnp.float32)
    ref = a.sample(jnp.asarray(0.1), 0.01, eta)
    assert s.true.dtype == s.known.dtype == s.jump.dtype == jnp.float32
    np.testing.assert_allclose(s.true, ref.true + jnp.array([0.01, 0.02]), rtol=1e-6)
    np.testing.assert_allclose(s.known, ref.known, rtol=1e-6)  # the function tells nothing
    np.testing.assert_allclose(s.jump, ref.jump, rtol=1e-6)
    assert float(s.jump[0, 1]) > 0  # the push lies in [0.1, 0.11)
    none = disturbances.sample_at(None, jnp.asarray(0.0), 0.01, eta)
    assert not np.any(np.asarray(none.true)) and none.jump.shape == (2, 3)
    batch = jax.jit(jax.vmap(lambda t: disturbances.sample_at(a, t, 0.01, eta).jump))(jnp.array([0.09, 0.1, 0.11]))
    assert np.count_nonzero(np.asarray(batch)[:, 0, 1]) == 1
    with pytest.raises(TypeError, match="scenario = 3"):
        disturbances.sample_at(3, jnp.asarray(0.0), 0.01, eta)
