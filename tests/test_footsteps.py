"""Footstep generation (Sect. 5.1): timing rule, template model, kinematic constraint, given sequences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, footsteps
from ismpc_jax.timeline import wrap_angle


# compiled once per static configuration; configs are traced arguments
PLAN = jax.jit(footsteps.plan, static_argnames=("method",))
ADVANCE = jax.jit(footsteps.advance)


def _walk_config(vx=0.2, vy=0.0, omega=0.0, **extra):
    changes = {"reference.times": [0.0, 3.0], "reference.vx": [vx, vx], "reference.vy": [vy, vy],
               "reference.omega": [omega, omega]}
    changes["mpc.max_footsteps"] = 14  # fast references make short steps
    changes.update(extra)
    return config.cast(config.override(config.preset("hrp4"), changes))


def _march(cfg, seconds, dt=0.05):
    """Iterate plan/advance over time; returns the distinct supports (the footsteps actually used) and the plans."""
    state = footsteps.initial_gait_state(cfg)
    given = footsteps.given_sequence(cfg) if cfg.footsteps.mode == "given" else None
    supports, plans = [np.asarray(state.support)], []
    t = 0.0
    while t < seconds:
        plan = PLAN(cfg, state, jnp.asarray(t), given=given)
        plans.append((t, plan))
        state = ADVANCE(state, plan, jnp.asarray(t + dt))
        if not np.allclose(np.asarray(state.support), supports[-1]):
            supports.append(np.asarray(state.support))
        t += dt
    return np.array(supports), plans


@pytest.mark.parametrize("v", [0.0, 0.05, 0.15, 0.3, 0.6])
def test_timing_rule_matches_5_1(v):
    g = config.preset("hrp4").gait
    T = footsteps.step_duration(v, g.cruise_velocity, g.cruise_step_duration, g.timing_alpha)
    assert float(T) == pytest.approx(g.cruise_step_duration * (g.timing_alpha + g.cruise_velocity) / (g.timing_alpha + v))
    # at the cruise speed the cruise duration; faster means shorter steps and longer strides (5.1)
    if v == g.cruise_velocity:
        assert float(T) == pytest.approx(g.cruise_step_duration)


@pytest.mark.parametrize("speed", [0.05, 0.2, 0.4])
def test_planned_durations_follow_the_rule_and_the_split(speed):
    cfg = _walk_config(vx=speed)
    g, d = cfg.gait, cfg.mpc.sampling_time
    _, plans = _march(cfg, 3.0)
    T_rule = float(footsteps.step_duration(speed, g.cruise_velocity, g.cruise_step_duration, g.timing_alpha))
    for _, plan in plans[-5:]:
        ends = np.asarray(plan.ds_end[:-1])
        starts = np.concatenate([[np.nan], ends[:-1]])
        durations = (ends - starts)[1:]
        np.testing.assert_allclose(durations, round(T_rule / d) * d, atol=1e-5)
        ss = np.asarray(plan.ds_start[1:-1]) - starts[1:]
        np.testing.assert_allclose(ss, np.round(durations * float(g.single_support_fraction) / d) * d, atol=1e-5)


def test_template_integration_is_exact_against_fine_integration():
    times = jnp.array([0.0, 0.7, 1.9])
    vx, vy, om = jnp.array([0.3, -0.1, 0.2]), jnp.array([0.05, 0.1, 0.0]), jnp.array([0.4, -0.7, 0.0])
    start = jnp.array([0.1, -0.2, 0.3])
    tau = jnp.array([0.3, 0.7, 1.2, 2.5, 3.0])
    exact = footsteps.integrate_template(start, 0.0, times, vx, vy, om, tau)
    # midpoint (RK2) integration of (5.2) with 1e-4 s steps, in NumPy
    tn, vxn, vyn, omn = (np.asarray(a) for a in (times, vx, vy, om))

    def f(t, pose):
        i = np.searchsorted(tn, t, side="right") - 1
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([c * vxn[i] - s * vyn[i], s * vxn[i] + c * vyn[i], omn[i]])

    h, pose, t, out = 1e-4, np.asarray(start, float), 0.0, []
    for target in np.asarray(tau):
        while t < target - 1e-9:
            pose = pose + h * f(t + h / 2, pose + h / 2 * f(t, pose))
            t += h
        out.append(pose.copy())
    np.testing.assert_allclose(exact, np.array(out), atol=1e-6)


@pytest.mark.parametrize("vx,vy,omega", [(0.2, 0.0, 0.0), (0.3, 0.1, 0.2), (-0.1, 0.15, -0.3), (0.0, 0.0, 0.5), (0.5, -0.3, 0.6)])
def test_plans_satisfy_the_kinematic_constraint_and_theta_max(vx, vy, omega):
    cfg = _walk_config(vx, vy, omega)
    g = cfg.gait
    supports, plans = _march(cfg, 4.5, dt=0.1)
    box = np.array([float(g.kinematic_box_x), float(g.kinematic_box_y)])
    ell, tol = float(g.coronal_distance), 1e-5
    checked = 0
    for _, plan in plans:
        pose, side = np.asarray(plan.pose), np.asarray(plan.side)
        first = 2 if side[0] == 0 else 1  # the first real footstep is fixed; (5.3) applies after it
        for j in range(first, pose.shape[0]):
            prev = pose[j - 1]
            c, s = np.cos(prev[2]), np.sin(prev[2])
            local = np.array([[c, s], [-s, c]]) @ (pose[j, :2] - prev[:2])
            centre = np.array([0.0, side[j] * ell])
            assert np.all(np.abs(local - centre) <= box / 2 + tol), (j, local, centre)
            assert abs(float(wrap_angle(pose[j, 2] - prev[2]))) <= float(g.max_step_rotation) + tol
            checked += 1
    assert checked > 50
    assert len(supports) >= 3


def test_closed_form_equals_our_qp_solver():
    """The two QPs of Sect. 5.1.2 separate by footstep; our ADMM solution must equal the closed form."""
    rng = np.random.default_rng(0)
    for _ in range(6):
        vx, vy, om = rng.uniform(-0.4, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(-0.8, 0.8)
        cfg = _walk_config(vx, vy, om)
        state = footsteps.initial_gait_state(cfg)
        for t in (0.0, 1.3):
            a = PLAN(cfg, state, jnp.asarray(t), method="closed_form")
            b = PLAN(cfg, state, jnp.asarray(t), method="qp")
            np.testing.assert_allclose(a.pose, b.pose, atol=2e-5)
            state = ADVANCE(state, a, jnp.asarray(t + 1.5))


def test_given_sequence_forward_then_back_on_the_same_footprints():
    cfg = config.cast(config.load("configs/sim4_tails.toml"))
    seq = np.asarray(footsteps.given_sequence(cfg))
    supports, _ = _march(cfg, 5.0)
    # after the initial midpoint, the supports are the sequence from entry 1 on, in order
    np.testing.assert_allclose(supports[1:], seq[1:len(supports)], atol=1e-6)
    xs = supports[1:, 0]
    assert np.any(np.diff(xs) < 0) and np.any(np.diff(xs) > 0)  # forward and back


def test_plan_vmaps_over_velocities_and_does_not_recompile():
    base = _walk_config()
    cfgs = [_walk_config(vx=v, omega=w) for v, w in ((0.1, 0.0), (0.3, 0.2), (-0.1, -0.3))]
    batch = config.stack(cfgs)
    fn = jax.jit(lambda c: footsteps.plan(c, footsteps.initial_gait_state(c), 1.3).pose)
    out = jax.vmap(fn)(batch)
    for i, c in enumerate(cfgs):
        np.testing.assert_allclose(out[i], fn(c), atol=1e-6)
    fn(base)
    assert fn._cache_size() == 1  # new traced values, same program
