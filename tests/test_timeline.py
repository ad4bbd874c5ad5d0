"""Constraint geometry over the horizons (``ismpc_jax.timeline``): the sliding box of (5.12), the switch tolerance,
and float32 closed loops that switch phase at the same samples as float64 ones."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, footsteps, ismpc
from ismpc_jax.timeline import switch_tolerance, time_grid, timeline

PLAN = jax.jit(footsteps.plan, static_argnames=("method",))
ADVANCE = jax.jit(footsteps.advance)


def test_double_support_slides_from_the_current_support_to_the_next():
    """(5.12) with the corrected direction: the box starts at p_j and reaches p_{j+1}, n/(D+1) at the n-th sample."""
    cfg = config.cast(config.load("configs/sim3_tails.toml"))
    state = footsteps.initial_gait_state(cfg)
    given = footsteps.given_sequence(cfg)
    plan = PLAN(cfg, state, jnp.asarray(0.0), given=given)
    plan = PLAN(cfg, ADVANCE(state, plan, jnp.asarray(1.01)), jnp.asarray(1.01), given=given)  # p_0 = first support foot
    d = cfg.mpc.sampling_time
    tl = timeline(plan, 1.01, d, cfg.mpc.preview_samples)
    ds = np.asarray(tl.double_support)
    first = np.argmax(ds)
    D = int(round((float(plan.ds_end[0]) - float(plan.ds_start[0])) / d))
    centres = np.asarray(tl.center)[first:first + D]
    p0, p1 = np.asarray(plan.pose[0, :2]), np.asarray(plan.pose[1, :2])
    for n in range(1, D + 1):
        np.testing.assert_allclose(centres[n - 1], ((D + 1 - n) * p0 + n * p1) / (D + 1), atol=1e-6)
    assert np.allclose(np.asarray(tl.center)[first - 1], p0) and np.allclose(np.asarray(tl.center)[first + D], p1)


@pytest.mark.parametrize("delta,period,grid", [(0.01, 0.01, 0.01), (0.05, 0.01, 0.01), (0.05, 0.03, 0.01),
                                               (0.1, None, 0.1), (0.05, 0.02, 0.01)])
def test_time_grid_is_the_gcd_of_delta_and_the_period(delta, period, grid):
    assert time_grid(delta, period) == pytest.approx(grid, rel=1e-12)
    assert switch_tolerance(delta, period) == pytest.approx(grid / 2, rel=1e-12)


def test_a_sample_a_rounding_error_early_counts_as_switched_with_the_tolerance():
    """A sample time 1e-5 s short of ds_end (float32 rounding at t ~ 10 s) is on the switch, not one sample before it."""
    cfg = config.cast(config.preset("nao"))
    plan = PLAN(cfg, footsteps.initial_gait_state(cfg), jnp.asarray(0.0))
    d, P = cfg.mpc.sampling_time, cfg.mpc.preview_samples
    t = plan.ds_end[0] - 1e-5
    exact = timeline(plan, plan.ds_end[0], d, P, switch_tolerance(d))
    early = timeline(plan, t, d, P, switch_tolerance(d))
    legacy = timeline(plan, t, d, P)
    np.testing.assert_array_equal(np.asarray(early.index), np.asarray(exact.index))
    assert int(legacy.index[0]) == int(exact.index[0]) - 1  # the old 1e-6·δ tolerance switches a sample late


def _walk(seconds):
    return config.override(config.preset("nao"), {"simulation.duration": seconds})


def test_float32_switches_phase_at_the_same_samples_as_float64_and_keeps_the_zmp_in_its_box():
    """A straight NAO walk: the support and the box of every sample agree between float32 and float64.

    t_k accumulated as t + δ drifted in float32 (−1.5e-6 s at 2 s) and the switch at t = 0.5 s came a sample late.
    """
    cfg = _walk(1.5)
    run = jax.jit(ismpc.simulate, static_argnames=("dtype",))
    f32, f64 = run(cfg, dtype=jnp.float32), run(cfg, dtype=jnp.float64)
    assert f32.steps.time.dtype == jnp.float32 and f64.steps.time.dtype == jnp.float64
    np.testing.assert_array_equal(np.asarray(f32.steps.support_side), np.asarray(f64.steps.support_side))
    np.testing.assert_allclose(np.asarray(f32.steps.box_center), np.asarray(f64.steps.box_center), atol=1e-5)
    np.testing.assert_allclose(np.asarray(f32.steps.zmp), np.asarray(f64.steps.zmp), atol=2e-4)
    K = f32.steps.time.shape[0]
    np.testing.assert_array_equal(np.asarray(f32.steps.time), (np.arange(K) * np.float32(cfg.mpc.period)).astype(np.float32))
    s = ismpc.to_numpy(f32)
    rel = s["zmp"] - s["box_center"]
    c, sn = np.cos(s["box_angle"]), np.sin(s["box_angle"])
    local = np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]], -1)
    assert np.all(np.abs(local) <= s["box_half"] + 2e-4)  # to the solver's tolerance (eps 1e-4)
