"""Constraint rows (``ismpc_jax.constraints``) and the one ZMP box geometry (``ismpc_jax.zmp_geometry``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, constraints, footsteps, lip, zmp_geometry
from ismpc_jax._pytree import replace
from ismpc_jax.timeline import timeline


def _timeline(cfg, t=0.3):
    plan = footsteps.plan(cfg, footsteps.initial_gait_state(cfg), jnp.asarray(t))
    return timeline(plan, jnp.asarray(t), cfg.mpc.sampling_time, cfg.mpc.preview_samples)


def _robust(restriction="saturated", slope=0.02):
    cfg = config.override(config.preset("nao"), {"robust.restriction": restriction, "robust.slope_rule": "given",
                                                  "robust.restriction_slope": slope})
    return config.cast(cfg)


def test_velocity_weights_are_5_19_and_the_position_form_sums_them():
    eta, d, C = lip.eta(0.26), 0.01, 40
    np.testing.assert_allclose(constraints.stability_weights(eta, d, C, "truncated"), np.exp(-np.arange(C) * eta * d))
    # position form: a_l = δ Σ_{j>l} c_j, and the c_j integrate e^{−ητ} exactly for a constant ZMP
    c = constraints.segment_weights(eta, d, 0, C)
    assert float(jnp.sum(c)) == pytest.approx(1 - np.exp(-eta * d * C), rel=1e-12)
    a = constraints.stability_weights(eta, d, C, "anticipative")
    np.testing.assert_allclose(a, d * np.cumsum(np.asarray(c)[::-1])[::-1][1:], rtol=1e-12)
    with pytest.raises(ValueError, match="tail = 'nope'"):
        constraints.stability_weights(eta, d, C, "nope")


@pytest.mark.parametrize("kind", ["linear", "saturated"])
def test_restriction_is_r_t_clamped(kind):
    times = jnp.linspace(0.0, 1.0, 11)
    half = jnp.full((11, 2), 0.025)
    R = np.asarray(constraints.restriction(times, 0.05, half, kind, 0.005))
    top = 0.025 if kind == "linear" else 0.02
    np.testing.assert_allclose(R, np.minimum(0.05 * np.asarray(times)[:, None], top) * np.ones((1, 2)), atol=1e-15)
    assert np.all(np.asarray(constraints.restriction(times, 0.05, half, "none", 0.0)) == 0)


def test_geometry_is_the_timeline_box_shrunk_by_7_8_with_zero_offset():
    cfg = _robust()
    tl = _timeline(cfg)
    C = cfg.mpc.control_samples
    box = zmp_geometry.box(cfg, tl, lip.eta(cfg.robot.com_height))
    assert box.half_size.shape == box.offset.shape == box.restriction.shape == (C, 2)
    R = constraints.restriction(tl.time[1:C + 1] - tl.time[0], 0.02, tl.half_size[1:C + 1], "saturated",
                                cfg.robust.restriction_margin)
    np.testing.assert_array_equal(box.restriction, R)
    np.testing.assert_array_equal(box.half_size, jnp.maximum(tl.half_size[1:C + 1] - R, 0.0))
    assert np.all(np.asarray(box.offset) == 0)
    # the ZMP rows in that box are those of the shrink given to zmp_bounds
    zmp = jnp.array([0.01, -0.02])
    for a, b in zip(constraints.zmp_bounds(tl, zmp, C, half_size=box.half_size, offset=box.offset),
                    constraints.zmp_bounds(tl, zmp, C, R)):
        np.testing.assert_array_equal(a, b)
    plain = zmp_geometry.box(_robust("none"), tl, lip.eta(cfg.robot.com_height))
    np.testing.assert_array_equal(plain.half_size, tl.half_size[1:C + 1])


def test_an_offset_moves_the_zmp_rows_by_it():
    cfg = _robust("none")
    tl = _timeline(cfg)
    C = cfg.mpc.control_samples
    zmp = jnp.zeros(2)
    offset = jnp.broadcast_to(jnp.array([0.01, 0.0]), (C, 2))
    lo0, hi0, angle = constraints.zmp_bounds(tl, zmp, C)
    lo1, hi1, _ = constraints.zmp_bounds(tl, zmp, C, offset=offset)
    c, s = np.cos(np.asarray(angle)), np.sin(np.asarray(angle))
    np.testing.assert_allclose(np.asarray(lo1 - lo0), np.concatenate([0.01 * c, -0.01 * s]), atol=1e-15)
    np.testing.assert_allclose(np.asarray(hi1 - hi0), np.concatenate([0.01 * c, -0.01 * s]), atol=1e-15)


def test_geometry_jits_vmaps_over_slopes_and_differentiates_in_r():
    cfg = _robust("linear")
    tl = _timeline(cfg)
    eta = lip.eta(cfg.robot.com_height)

    def half(r):
        c = replace(cfg, robust=replace(cfg.robust, restriction_slope=r))
        return zmp_geometry.box(c, tl, eta).half_size

    slopes = jnp.array([0.0, 0.01, 0.02])
    batch = jax.jit(jax.vmap(half))(slopes)
    for i, r in enumerate(slopes):
        np.testing.assert_array_equal(batch[i], half(r))
    # dR/dr = t − t_k wherever R is linear and the box not empty
    C = cfg.mpc.control_samples
    g = jax.grad(lambda r: jnp.sum(half(r)[:5, 0]))(0.01)
    rel = np.asarray(tl.time[1:6] - tl.time[0])
    assert float(g) == pytest.approx(-rel.sum(), rel=1e-9)
    assert C > 5
