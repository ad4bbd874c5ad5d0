"""Gradient tuning of r (ismpc_jax.tune): the soft QP, d J / d r against central differences, the tuner, bad specs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import cli, config, qp, tune
from ismpc_jax.config import Solver
from ismpc_jax.qp import soft

# Prop. 7's setting (nao-robust, re-solved every δ), 1 s, Δ_max = 0.15: (7.21) gives r = 0.0318 m/s and one of
# the three draws needs r ≥ 0.022 m/s (< d/(2T_c) = 0.025 m/s)
TINY = {
    "tune": {"base": "configs/nao_robust_prop7.toml", "seed": 4, "batch": 3, "steps": 8, "learning_rate": 3e-3,
             "initial": [0.01], "bisection_iterations": 7, "violation_weight": 10.0},
    "config": {"simulation.duration": 1.0, "robust.slope_rule": "given", "disturbance.random_range": 0.15,
               "disturbance.random_bias": 1.0, "solver.eps_abs": 1e-9, "solver.eps_rel": 1e-9,
               "solver.max_iter": 8000},
}


@pytest.fixture(scope="module")
def problem():
    spec = tune.spec_from_dict(TINY)
    cfg = config.cast(spec.base)
    keys = tune.draw_keys(spec.seed, spec.batch)
    vg = tune.value_and_grad_fn(spec, cfg, keys)
    return spec, cfg, keys, vg


def test_soft_rows_are_exact_when_feasible_and_measure_the_violation_when_not():
    """min ½x² s.t. x = b, 0 ≤ x ≤ 1: the ℓ1-softened equality gives x = b, s = 0 for b = 0.5, and x = 1, s = −1 for b = 2."""
    P, q, A = jnp.eye(1), jnp.zeros(1), jnp.array([[1.0], [1.0]])
    settings = Solver(eps_abs=1e-10, eps_rel=1e-10, max_iter=20000)
    solve = jax.jit(lambda l, u: qp.solve(*soft.soften(P, q, A, l, u, 1, 10.0, 1.0), settings))
    for b, x_star, s_star in ((0.5, 0.5, 0.0), (2.0, 1.0, -1.0)):
        sol = solve(jnp.array([0.0, b]), jnp.array([1.0, b]))
        assert int(sol.status) == qp.Status.SOLVED
        assert float(sol.x[0]) == pytest.approx(x_star, abs=1e-7)
        assert float(soft.violation(sol.x, 1, 1)[0]) == pytest.approx(s_star, abs=1e-7)


def test_soft_qp_vmaps_and_its_violation_has_the_finite_difference_gradient():
    """The softened QP under vmap equals one solve per b, and d s / d b (implicit differentiation) matches central differences."""
    P, q, A = jnp.eye(1), jnp.zeros(1), jnp.array([[1.0], [1.0]])
    settings = Solver(eps_abs=1e-10, eps_rel=1e-10, max_iter=20000)

    def slack(b):
        sol = qp.solve(*soft.soften(P, q, A, jnp.stack([0.0, b]), jnp.stack([1.0, b]), 1, 10.0, 1.0), settings)
        return soft.violation(sol.x, 1, 1)[0]

    bs = jnp.array([0.5, 1.5, 2.0])
    batched = jax.jit(jax.vmap(slack))(bs)
    one = jax.jit(slack)
    np.testing.assert_allclose(batched, [float(one(b)) for b in bs], atol=1e-9)
    grad = jax.jit(jax.grad(slack))
    h = 1e-5
    for b in (1.5, 2.0):  # violating: the slack moves one-for-one with b
        fd = (float(one(b + h)) - float(one(b - h))) / (2 * h)
        assert float(grad(b)) == pytest.approx(fd, abs=1e-4)
        assert abs(fd) == pytest.approx(1.0, abs=1e-4)


def test_gradient_in_r_matches_central_differences(problem):
    """d J / d r through the slack-relaxed loop (implicit differentiation of each QP), float64, at an r where draws violate."""
    spec, cfg, keys, vg = problem
    r0, h = 0.02, 1e-6
    (J, aux), g = vg(jnp.array([r0]))
    assert bool(jnp.all(aux["status_ok"]))
    assert float(jnp.max(aux["violation"])) > spec.violation_scale  # the slack term is active, not only the area
    (Jp, _), _ = vg(jnp.array([r0 + h]))
    (Jm, _), _ = vg(jnp.array([r0 - h]))
    fd = float((Jp - Jm) / (2 * h))
    area_slope = float(jax.grad(lambda r: tune.conservativeness(cfg, r))(r0))
    assert abs(float(g[0]) - spec.area_weight * area_slope) > 1.0  # the violation's gradient is not negligible
    assert float(g[0]) == pytest.approx(fd, rel=5e-4)  # forward and backward differences differ by 3e-4 here


def test_the_tuner_moves_r_between_the_empirical_minimum_and_the_analytic_bound(problem):
    spec, cfg, keys, vg = problem
    bounds = tune.analytic_bounds(cfg)
    upper = 2 * bounds["max"]
    per_draw = tune.empirical_min_slope(cfg, keys, upper, spec.bisection_iterations)
    r_emp, res = float(np.max(per_draw)), upper / 2**spec.bisection_iterations
    assert 0 < r_emp < bounds["analytic"]
    hist = tune.tune(spec, value_and_grad=vg)
    r = hist["theta"][:, 0]
    assert r[0] < 0.85 * r_emp and hist["violating_draws"][0] > 0  # it starts below, where draws fail
    best = int(np.argmin(hist["loss"]))  # the tuned r
    assert 0.85 * r_emp - res <= r[best] <= bounds["analytic"], (r, r_emp, bounds)
    assert 0.85 * r_emp - res <= r[-1] <= bounds["analytic"], (r, r_emp, bounds)
    assert hist["violating_draws"][best] == 0 and hist["loss"][best] < hist["loss"][0]
    # from above the bound it comes down: conservativeness pays, the slack does not
    down = tune.tune(dataclasses.replace(spec, initial=(bounds["analytic"],), steps=3), value_and_grad=vg)
    assert np.all(np.diff(down["theta"][:, 0]) < 0) and down["violating_draws"][-1] == 0


@pytest.mark.parametrize("change, match", [
    ({"tune": {"batch": 0}}, r"batch = 0: must be an integer >= 1"),
    ({"tune": {"learning_rate": -1.0}}, r"learning_rate = -1.0: must be a finite number > 0"),
    ({"tune": {"params": ["robust.restriction_slop"]}}, r"must include 'robust.restriction_slope'"),
    ({"tune": {"params": ["robust.restriction_slope", "mpc.control_horizon"]}}, r"static field"),
    ({"tune": {"params": ["robust.restriction_slope", "robot.zmp_boxx"]}}, r"did you mean 'robot.zmp_box_x'"),
    ({"tune": {"initial": [0.0, 1.0]}}, r"one value per params entry"),
    ({"tune": {"bogus": 1}}, r"unknown key 'bogus'"),
    ({"config": {"robust.slope_rule": "prop7"}}, r"slope_rule = 'prop7' computes r from the bounds.*set "
                                                 r"robust.slope_rule = 'given' \(the tuner tunes the given r"),
    ({"config": {"robust.restriction": "none"}}, r"restriction = 'none': r has no effect"),
    ({"config": {"disturbance.random": "none"}}, r"disturbance.random = 'none'"),
    ({"config": {"footstep_placement.automatic": True}}, r"automatic = false"),
    ({"config": {"solver.eps_abs": 1e-4}}, r"solver.eps_abs = 0.0001: the slacks' noise floor"),
])
def test_bad_tune_configs_are_rejected_with_a_clear_error(change, match):
    data = {"tune": {**TINY["tune"], **change.get("tune", {})}, "config": {**TINY["config"], **change.get("config", {})}}
    with pytest.raises(tune.TuneError, match=match):
        tune.spec_from_dict(data)


def test_cli_reports_a_bad_tune_file_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[tune]\nbase = "nao"\nsteps = 0\n')
    assert cli.main(["tune", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "steps = 0: must be an integer >= 1" in capsys.readouterr().err
