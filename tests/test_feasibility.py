"""Proposition 4 in both directions, the width (5.44), and the preview bound (5.48)."""

import jax
import jax.numpy as jnp
import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from ismpc_jax import config, feasibility, footsteps, ismpc, lip, qp
from ismpc_jax._pytree import replace
from ismpc_jax.config import Solver
from ismpc_jax.qp.problem import Status
from ismpc_jax.timeline import timeline

TAILS = ["anticipative", "truncated", "periodic", "anticipative_velocity"]
# compaction_levels 0: the grid's 81 QPs are one vmapped batch (>= compaction_min_batch), which straggler compaction
# would compile as three ADMM loops (81, 21, 6); this file asserts statuses, not compaction (tests/test_qp_compaction.py)
ACCURATE = Solver(eps_abs=1e-8, eps_rel=1e-8, max_iter=20000, eps_primal_infeasible=1e-6, compaction_levels=0)
# grid points are placed at least 3 % of the region's width (≥ 0.3 mm) from its boundary
FRACTIONS = np.array([-0.6, -0.2, -0.03, 0.03, 0.5, 0.97, 1.03, 1.2, 1.6])


def _config(tail):
    """Parameter set feasibility-region (docs/parameters.md#feasibility-region): z̄_c 0.78, d 0.04, T_c 0.5, T_p 1, a sequence of steps."""
    xs = [0.0, 0.0] + [0.1 * (j - 1) for j in range(2, 14)]
    ys = [0.1 if j % 2 == 0 else -0.1 for j in range(14)]
    return config.cast(config.override(config.preset("hrp4"), {
        "robot.zmp_box_x": 0.04, "robot.zmp_box_y": 0.04, "mpc.sampling_time": 0.01, "mpc.control_horizon": 0.5,
        "mpc.preview_horizon": 1.0, "mpc.tail": tail, "mpc.residual_tail": "truncated", "mpc.max_footsteps": 6,
        "gait.timing": "fixed", "gait.step_duration": 0.5, "gait.single_support_fraction": 0.8,
        "gait.initial_double_support": 0.6, "gait.coronal_distance": 0.2,
        "footsteps.mode": "given", "footsteps.x": xs, "footsteps.y": ys, "solver.rho": 0.1,
    }))


PLAN = jax.jit(footsteps.plan, static_argnames=("method",))
ADVANCE = jax.jit(footsteps.advance)


def _setup(cfg, t):
    """Model, a state at time t (gait advanced along the plan), its plan and timeline."""
    model = ismpc.prepare(cfg)
    state = ismpc.initial_state(cfg)
    gait = state.gait
    for tt in np.arange(0.0, t, 0.05):
        gait = ADVANCE(gait, PLAN(cfg, gait, jnp.asarray(tt), given=model.given), jnp.asarray(tt + 0.05))
    state = replace(state, gait=gait, time=jnp.asarray(t))
    plan = PLAN(cfg, gait, jnp.asarray(t), given=model.given)
    tl = timeline(plan, t, cfg.mpc.sampling_time, cfg.mpc.preview_samples)
    return model, state, tl


def _solve_one(xu, com, zmp, cfg, model, state, tl):
    C, d = cfg.mpc.control_samples, cfg.mpc.sampling_time
    lip_state = jnp.stack([com, model.eta * (xu - com), zmp], axis=-1)
    s = replace(state, lip=lip_state)
    op, q, l, u = ismpc.build_qp(cfg, model, s, tl)
    ref = ismpc.reference_velocities(tl, zmp, d, C)
    return qp.solve_operator(op, q, l, u, ACCURATE, shift=ref), (q, l, u)


SOLVE_GRID = jax.jit(jax.vmap(_solve_one, in_axes=(0,) + (None,) * 6))


@pytest.mark.parametrize("tail", TAILS)
@pytest.mark.parametrize("t", [0.7, 1.05, 1.45])  # single support before a step, mid-swing, double support
def test_qp_feasible_exactly_inside_the_analytic_region(tail, t):
    cfg = _config(tail)
    model, state, tl = _setup(cfg, t)
    C, P, d = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    zmp = tl.center[0] + jnp.array([0.004, -0.003])  # the current ZMP, inside its box
    lo, hi = feasibility.region(tl, zmp, model.eta, d, C, P, tail, "truncated")
    width = hi - lo
    gx, gy = np.meshgrid(FRACTIONS, FRACTIONS, indexing="ij")
    xu = np.stack([lo[0] + gx.ravel() * width[0], lo[1] + gy.ravel() * width[1]], axis=-1)  # (N, 2)
    com = zmp + 0.01
    sols, (q, l, u) = SOLVE_GRID(jnp.asarray(xu), com, zmp, cfg, model, state, tl)
    inside = (gx.ravel() > 0) & (gx.ravel() < 1) & (gy.ravel() > 0) & (gy.ravel() < 1)
    status = np.asarray(sols.status)
    assert np.all(status[inside] == Status.SOLVED), status[inside]
    assert np.all(status[~inside] == Status.PRIMAL_INFEASIBLE), status[~inside]
    # OSQP agrees on a subset (independent solver on the same dense QP)
    op, _, _, _ = ismpc.build_qp(cfg, model, state, tl)
    P_d, A_d = (np.asarray(m, float) for m in op.dense())
    for i in (0, 3, 40, 44, 80):
        solver = osqp.OSQP()
        solver.setup(sp.csc_matrix(np.triu(P_d)), np.asarray(q[i], float), sp.csc_matrix(A_d), np.asarray(l[i], float),
                     np.asarray(u[i], float), eps_abs=1e-8, eps_rel=1e-8, max_iter=200000, verbose=False)
        res = solver.solve(raise_error=False)
        assert (res.info.status == "solved") == bool(inside[i]), (i, res.info.status)


def test_width_is_5_44_for_the_position_form_tail():
    """Region width: d(1 − e^{−ηT_c}) less the share of the current sample; other tails are wider."""
    cfg = _config("anticipative")
    model, _, tl = _setup(cfg, 0.7)
    eta, C, d = model.eta, cfg.mpc.control_samples, cfg.mpc.sampling_time
    zmp = tl.center[0]
    lo, hi = feasibility.region(tl, zmp, eta, d, C, cfg.mpc.preview_samples, "anticipative")
    thesis = float(feasibility.region_width(eta, 0.04, cfg.mpc.control_horizon))
    discrete = float(feasibility.discrete_width(eta, d, C, "anticipative", 0.04))
    np.testing.assert_allclose(hi - lo, discrete, rtol=1e-6)
    assert discrete == pytest.approx(thesis, rel=0.05)
    e = np.exp(-float(eta) * d)
    alpha, beta = 1 - e, (1 - e) / (float(eta) * d) - e
    assert discrete == pytest.approx(thesis - 0.04 * (alpha - beta), rel=1e-6)
    for tail in ("truncated", "periodic", "anticipative_velocity"):
        assert float(feasibility.discrete_width(eta, d, C, tail, 0.04)) > thesis


def test_region_width_and_min_preview_horizon_formulas():
    eta = lip.eta(0.78)
    assert float(feasibility.region_width(eta, 0.04, 1.0)) == pytest.approx(0.04 * (1 - np.exp(-float(eta))))
    # (5.48): T_p ≥ T_c + log(2 v_max / (η d)) / η
    tp = feasibility.min_preview_horizon(eta, 1.6, 0.04, 0.3)
    assert float(tp) == pytest.approx(1.6 + np.log(2 * 0.3 / (float(eta) * 0.04)) / float(eta))
    # jit, vmap, grad
    f = jax.jit(jax.vmap(feasibility.min_preview_horizon, in_axes=(0, None, None, None)))
    assert f(jnp.array([3.0, 4.0]), 1.0, 0.04, 0.2).shape == (2,)
    g = jax.grad(lambda z: feasibility.region_width(lip.eta(z), 0.04, 1.0))(0.78)
    eps = 1e-6
    fd = (feasibility.region_width(lip.eta(0.78 + eps), 0.04, 1.0) - feasibility.region_width(lip.eta(0.78 - eps), 0.04, 1.0)) / (2 * eps)
    assert float(g) == pytest.approx(float(fd), rel=1e-6)
