"""Robust IS-MPC (Ch. 7): the bounds, the leaning steady state, robust against nominal, Prop. 7 (reduced), gradients in r."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, disturbances, ismpc, lip, robust
from ismpc_jax._pytree import replace

SIM = jax.jit(ismpc.simulate, static_argnames=("steps", "differentiable"))
ETA = math.sqrt(9.81 / 0.33)  # nao-robust: z̄_c 0.33 m
DELTA, T_C, T_P, D = 0.05, 1.0, 2.0, 0.05


def test_bounds_against_hand_computed_values():
    e = math.exp(ETA * DELTA)
    span = DELTA * (1 - math.exp(-ETA * T_C))
    # (7.11), the push of Sect. 7.6: Δ_max = 0.08 gives the thesis's r = 0.071 m/s
    hand = 0.08 * e / ETA**2 / span
    assert float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.08)) == pytest.approx(hand, rel=1e-12)
    assert hand == pytest.approx(0.0710, abs=5e-5)
    # the slope case, Δ_max = 0.14: (7.21) ≈ 0.030 and (7.11) ≈ 0.124 (docs/errata.md#sect-7-6-slope-r; neither is the printed 0.074)
    assert float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.14, 0.0, True)) == pytest.approx(
        0.14 * (e - 1) / ETA**2 / span, rel=1e-12)
    assert float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.14, 0.0, True)) == pytest.approx(0.0296, abs=5e-5)
    assert float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.14)) == pytest.approx(0.1242, abs=5e-5)
    # the tail error enters additively
    tail = math.exp(-ETA * T_P) * (1 - math.exp(-ETA * DELTA)) * 0.5 / ETA
    assert float(robust.tail_error_bound(ETA, DELTA, T_P, 0.5)) == pytest.approx(tail, rel=1e-12)
    assert float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.08, tail)) == pytest.approx(hand + tail / span, rel=1e-12)
    # (7.7) and where it meets (7.11) / (7.21)
    assert float(robust.max_restriction_slope(D, T_C)) == pytest.approx(0.025)
    for constant in (False, True):
        dmax = float(robust.max_tolerated_disturbance(ETA, DELTA, T_C, D, 0.0, constant))
        assert float(robust.min_restriction_slope(ETA, DELTA, T_C, dmax, 0.0, constant)) == pytest.approx(0.025, rel=1e-12)
    assert float(robust.max_tolerated_disturbance(ETA, DELTA, T_C, D)) == pytest.approx(0.025 * span * ETA**2 / e, rel=1e-12)
    assert float(robust.max_tolerated_disturbance(ETA, DELTA, T_C, D, 1.0)) == 0.0  # the tail error alone exceeds 𝓡


def _room_by_quadrature(r, s, n=200001):
    """𝓡 of (7.17) for R(t) = min(r t, s) by the trapezoidal rule over [0, T_c − δ] (τ − t_{k+1})."""
    tau = np.linspace(0.0, T_C - DELTA, n)
    R = lambda t: np.minimum(r * t, s)  # noqa: E731
    f = ETA * np.exp(-ETA * tau) * (R(tau + DELTA) - R(tau))
    return np.trapezoid(f, tau)


@pytest.mark.parametrize("r,s", [(0.071, 0.025), (0.1, 0.025), (0.03, 0.02)])
def test_saturated_room_matches_its_integral(r, s):
    assert float(robust.saturated_restriction_gain(ETA, DELTA, T_C, r, s)) == pytest.approx(_room_by_quadrature(r, s), rel=1e-6)


def test_saturated_room_reduces_to_7_18_and_its_minimal_slope():
    # no saturation within T_c: (7.18)
    assert float(robust.saturated_restriction_gain(ETA, DELTA, T_C, 0.02, 0.025)) == pytest.approx(
        float(robust.restriction_gain(ETA, DELTA, T_C, 0.02)))
    need = float(robust.disturbance_term(ETA, DELTA, 0.08))
    r = float(robust.min_saturated_restriction_slope(ETA, DELTA, T_C, 0.025, 0.08))
    assert float(robust.saturated_restriction_gain(ETA, DELTA, T_C, r, 0.025)) >= need * (1 - 1e-12)
    assert float(robust.saturated_restriction_gain(ETA, DELTA, T_C, 0.99 * r, 0.025)) < need
    assert r > float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.08))  # saturating costs slope
    # a margin of 5 mm leaves too little room for Δ_max = 0.08 at any slope
    assert math.isinf(float(robust.min_saturated_restriction_slope(ETA, DELTA, T_C, 0.02, 0.08)))


def test_min_restriction_slope_jits_vmaps_and_differentiates():
    f = jax.jit(jax.vmap(robust.min_restriction_slope, in_axes=(0, None, None, 0, None, None)))
    out = f(jnp.array([ETA, 4.0]), DELTA, T_C, jnp.array([0.08, 0.1]), 0.0, True)
    assert out.shape == (2,)
    assert float(out[0]) == pytest.approx(float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.08, 0.0, True)))
    for arg in (0, 3):  # d r / d η and d r / d Δ_max against central differences
        args = [ETA, DELTA, T_C, 0.08]
        g = jax.grad(robust.min_restriction_slope, argnums=arg)(*args)
        h = 1e-6 * args[arg]
        up, dn = list(args), list(args)
        up[arg] += h
        dn[arg] -= h
        fd = (robust.min_restriction_slope(*up) - robust.min_restriction_slope(*dn)) / (2 * h)
        assert float(g) == pytest.approx(float(fd), rel=1e-7)


def test_leaning_steady_state_is_F_over_m_eta2():
    """Fig. 7.2: balancing against a known constant force, x_z − x_c → F/(m η²)."""
    cfg = config.load("configs/nao_robust_leaning.toml")
    traj = SIM(cfg, disturbances.from_config(cfg))
    assert int(traj.final.failed_step) == -1
    state = np.asarray(traj.final.lip)  # (2, 3) at the end of the run
    eta = float(lip.eta(cfg.robot.com_height))
    lean = np.asarray(cfg.disturbance.force) / (cfg.robot.mass * eta**2)
    np.testing.assert_allclose(state[:, 2] - state[:, 0], lean, atol=1e-5)  # 18.7 mm and 11.2 mm
    # and a steady state: the CoM has (almost) stopped (the ZMP then creeps towards the box centre,
    # the anticipative tail's conjecture, with the CoM leaning back from it)
    assert np.all(np.abs(state[:, 1]) < 1e-3)


def test_robust_feasible_where_nominal_is_not_on_a_fixed_seed():
    """The slope of Fig. 7.5, and a random draw of the class (7.1)/(7.2) (seed 32): nominal fails, robust does not."""
    slope = config.override(config.load("configs/nao_robust_slope.toml"), {"simulation.duration": 2.0})
    nominal = config.override(slope, {"robust.restriction": "none"})
    sc = disturbances.from_config(slope)
    assert int(SIM(nominal, sc).final.failed_step) >= 0
    assert int(SIM(slope, sc).final.failed_step) == -1
    draw = config.override(config.load("configs/nao_robust_prop7.toml"), {"simulation.duration": 2.0,
                                                                           "simulation.seed": 32})
    sc = disturbances.from_config(draw)
    # r from (7.21) (the config's corollary1 rule: 0.0212 m/s), given as a value: r is traced, so nominal (r = 0)
    # and robust run one compiled program (the slope case above runs the rule inside the loop)
    r = float(robust.restriction_slope(draw, lip.eta(draw.robot.com_height)))
    assert r == pytest.approx(0.0212, abs=5e-5)
    nominal, robust_ = (config.override(draw, {"robust.slope_rule": "given", "robust.restriction_slope": v})
                        for v in (0.0, r))
    assert int(SIM(nominal, sc).final.failed_step) >= 0
    assert int(SIM(robust_, sc).final.failed_step) == -1


def test_prop7_check_reduced():
    """Prop. 7 / Corollary 1 on 48 draws over 2 s (the base case of configs/nao_robust_prop7.toml).

    Constant mid-range, Δ_max = 0.10 m/s²: (7.21) gives r = 0.0212 ≤ d/(2T_c), a linear restriction.
    With it every draw stays feasible, with r = 0 a clear share fails (one program vmapped over draws and r).
    """
    cfg = config.override(config.load("configs/nao_robust_prop7.toml"), {"simulation.duration": 2.0,
                                                                          "robust.slope_rule": "given"})
    eta = float(lip.eta(cfg.robot.com_height))
    tail = float(robust.tail_error_bound(eta, DELTA, T_P, cfg.robust.tail_velocity_max))
    r = float(robust.min_restriction_slope(eta, DELTA, T_C, 0.10, tail, True))
    assert r == pytest.approx(0.0212, abs=5e-5) and r <= float(robust.max_restriction_slope(D, T_C))
    keys = jax.random.split(jax.random.PRNGKey(2024), 48)
    c = config.cast(cfg)

    def failed_step(key, slope):
        return ismpc.simulate(replace(c, robust=replace(c.robust, restriction_slope=slope)),
                              disturbances.from_config(c, key)).final.failed_step

    # vmapped over the draws and over r: (48, 2) closed loops in one program
    run = jax.jit(jax.vmap(jax.vmap(failed_step, in_axes=(None, 0)), in_axes=(0, None)))
    steps = np.asarray(run(keys, jnp.asarray([r, 0.0])))
    robust_fail, nominal_fail = (steps >= 0).T
    assert not robust_fail.any(), np.flatnonzero(robust_fail)
    assert nominal_fail.mean() >= 0.05, nominal_fail.mean()


def test_discrete_room_and_slope():
    """The room of Prop. 7 in the discrete QP: samples 1…C−1 only, so (1 − e^{−ηT_c}) loses c_0 + c_C."""
    C = 20
    c = np.asarray(robust._sample_weights(ETA, DELTA, C))
    assert c.sum() == pytest.approx(1 - math.exp(-ETA * T_C), rel=1e-12)
    e = math.exp(-ETA * DELTA)
    alpha, beta = 1 - e, (1 - e) / (ETA * DELTA) - e
    assert c[0] == pytest.approx(alpha - beta, rel=1e-12)
    share = c.sum() - c[0] - c[C]
    assert float(robust.discrete_restriction_gain(ETA, DELTA, C, 0.02)) == pytest.approx(0.02 * DELTA * share, rel=1e-12)
    # by hand for a saturated R: R_j = min(0.1 jδ, 0.025) rises by 0.005 up to j = 5
    assert float(robust.discrete_restriction_gain(ETA, DELTA, C, 0.1, 0.025)) == pytest.approx(0.005 * c[1:5].sum(), rel=1e-12)
    for D_max, constant, s in ((0.10, True, np.inf), (0.14, True, 0.025), (0.14, True, 0.02)):
        r = float(robust.min_discrete_restriction_slope(ETA, DELTA, C, D_max, 0.0, constant, s))
        need = float(robust.disturbance_term(ETA, DELTA, D_max, constant))
        assert float(robust.discrete_restriction_gain(ETA, DELTA, C, r, s)) == pytest.approx(need, rel=1e-9)
        assert float(robust.discrete_restriction_gain(ETA, DELTA, C, 0.999 * r, s)) < need
    linear = float(robust.min_discrete_restriction_slope(ETA, DELTA, C, 0.10, 0.0, True))
    assert linear == pytest.approx(float(robust.min_restriction_slope(ETA, DELTA, T_C, 0.10, 0.0, True)) * c.sum() / share)
    # the push case (7.11), Δ_max = 0.08: no saturated restriction at d/2 gives enough room in the discrete QP
    assert math.isinf(float(robust.min_discrete_restriction_slope(ETA, DELTA, C, 0.08, 0.0, False, 0.025)))


def _short_gradient_case():
    cfg = config.override(config.load("configs/nao_robust.toml"), {
        "mpc.resolve_period": 0.05, "simulation.duration": 0.5, "gait.initial_double_support": 0.2,
        "robust.compensation": "known", "robust.restriction": "linear",
        "disturbance.force": [0.0, 2.0], "disturbance.seen": "affine", "disturbance.seen_gain": [0.8, 0.8],
        "solver.eps_abs": 1e-10, "solver.eps_rel": 1e-10, "solver.max_iter": 20000})
    return config.cast(cfg)


def test_closed_loop_gradient_in_r_matches_central_differences():
    """d loss / d r through the loop (implicit differentiation of each QP), float64, active set fixed."""
    cfg = _short_gradient_case()
    sc = disturbances.from_config(cfg)

    def loss(r):
        c = replace(cfg, robust=replace(cfg.robust, restriction_slope=r))
        traj = ismpc.simulate(c, sc, differentiable=True)
        return jnp.sum(traj.steps.com[:, :2] ** 2) + jnp.sum(traj.final.lip[:, 0] ** 2), traj.steps.status

    value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))  # one compile for the values and the gradient
    r0, h = 0.02, 1e-5
    (value, status), g = value_and_grad(r0)
    assert np.all(np.asarray(status) == 1)
    g = float(g)
    fd = float((value_and_grad(r0 + h)[0][0] - value_and_grad(r0 - h)[0][0]) / (2 * h))
    assert abs(g) > 1e-3  # the restriction is active: r matters
    assert g == pytest.approx(fd, rel=1e-5)
    # the differentiable path solves the same QPs as the default one
    plain = SIM(replace(cfg, robust=replace(cfg.robust, restriction_slope=jnp.asarray(r0))), sc)
    plain_loss = jnp.sum(plain.steps.com[:, :2] ** 2) + jnp.sum(plain.final.lip[:, 0] ** 2)
    assert float(plain_loss) == pytest.approx(float(value), rel=1e-8)


def test_a_second_config_does_not_recompile():
    cfg = config.override(config.load("configs/nao_robust_push.toml"), {"simulation.duration": 0.3})
    SIM(cfg, disturbances.from_config(cfg))
    before = SIM._cache_size()
    other = config.override(cfg, {"robust.disturbance_range": 0.05, "disturbance.force": [1.0, 2.0], "robot.mass": 5.3})
    SIM(other, disturbances.from_config(other))
    assert SIM._cache_size() == before


def test_slope_rule_picks_the_bound():
    cfg = config.load("configs/nao_robust_push.toml")
    eta = lip.eta(cfg.robot.com_height)
    tail = robust.tail_error_bound(eta, DELTA, T_P, 0.5)
    assert float(robust.restriction_slope(cfg, eta)) == pytest.approx(
        float(robust.min_restriction_slope(eta, DELTA, T_C, 0.08, tail)))
    slope = config.load("configs/nao_robust_slope.toml")
    assert float(robust.restriction_slope(slope, eta)) == pytest.approx(
        float(robust.min_restriction_slope(eta, DELTA, T_C, 0.14, tail, True)))
    given = config.override(cfg, {"robust.slope_rule": "given", "robust.restriction_slope": 0.03})
    assert float(robust.restriction_slope(given, eta)) == 0.03
