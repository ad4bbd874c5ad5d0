"""Swing-foot trajectories (``ismpc_jax.swing``): lift-off, apex and touchdown; velocity the derivative of position."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import swing


def test_swing_foot_lifts_off_and_lands():
    origin, target = jnp.array([0.0, 0.1, 0.0]), jnp.array([0.3, 0.12, 0.2])
    for t, expect in ((0.0, origin), (0.6, target)):
        pos, vel = swing.swing_pose(origin, target, 0.0, 0.6, t, 0.05)
        np.testing.assert_allclose(np.asarray(pos)[[0, 1, 3]], expect, atol=1e-12)
        assert float(pos[2]) == pytest.approx(0.0) and np.allclose(vel, 0.0, atol=1e-12)
    mid, _ = swing.swing_pose(origin, target, 0.0, 0.6, 0.3, 0.05)
    assert float(mid[2]) == pytest.approx(0.05)
    # velocity is the derivative of the position
    f = lambda t: swing.swing_pose(origin, target, 0.0, 0.6, t, 0.05)[0]  # noqa: E731
    _, vel = swing.swing_pose(origin, target, 0.0, 0.6, 0.2, 0.05)
    np.testing.assert_allclose(vel, jax.jacfwd(f)(0.2), atol=1e-9)


def test_quintic_has_zero_velocity_at_both_ends_and_vmaps():
    s, ds = jax.vmap(swing.quintic)(jnp.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(np.asarray(ds)[[0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda t: swing.quintic(t)[0])(0.3), swing.quintic(0.3)[1], atol=1e-12)


def test_swing_height_lands_a_delay_after_the_planned_touchdown_with_zero_speed():
    t0, t1, h = 0.0, 0.4, 0.05
    t = jnp.linspace(t0, t1 + 0.02, 85)
    tau = jnp.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    z0, dz0 = jax.vmap(lambda s: swing.swing_height(s, t0, t1, h))(t)
    np.testing.assert_array_equal(z0, h * 64 * tau**3 * (1 - tau) ** 3)  # no delay: the bump, landing at t1
    delay = 0.01
    z, dz = jax.vmap(lambda s: swing.swing_height(s, t0, t1, h, delay))(t)
    # clearance at the planned touchdown 64 h τ₁³(1 − τ₁)³, τ₁ = T/(T + Δ); down (z = ż = 0) at t1 + Δ and after it
    at = int(np.argmin(np.abs(np.asarray(t) - t1)))
    tau1 = (t1 - t0) / (t1 - t0 + delay)
    assert float(z[at]) == pytest.approx(64 * h * tau1**3 * (1 - tau1) ** 3, rel=1e-6) and float(z[at]) > 4e-5
    landed = np.asarray(t) >= t1 + delay - 1e-12
    assert np.all(np.asarray(z)[landed] == 0.0) and np.all(np.asarray(dz)[landed] == 0.0)
    assert np.all(np.asarray(z) >= 0.0) and float(jnp.max(z)) == pytest.approx(h, rel=1e-3)
    # ż is the time derivative of z (continuous, zero at lift-off and landing); zero acceleration at both ends
    height = lambda s: swing.swing_height(s, t0, t1, h, delay)[0]  # noqa: E731
    inner = np.asarray(t)[(np.asarray(t) > t0) & (np.asarray(t) < t1 + delay)]
    np.testing.assert_allclose(jax.vmap(jax.grad(height))(jnp.asarray(inner)), jax.vmap(lambda s: swing.swing_height(
        s, t0, t1, h, delay)[1])(jnp.asarray(inner)), atol=1e-9)
    for end in (t0 + 1e-6, t1 + delay - 1e-6):
        assert abs(float(jax.grad(height)(end))) < 1e-8 and abs(float(jax.grad(jax.grad(height))(end))) < 1e-2


def test_swing_pose_jits_and_vmaps_over_the_landing_delay():
    origin, target = jnp.array([0.0, 0.1, 0.0]), jnp.array([0.3, 0.12, 0.2])
    delays = jnp.array([0.0, 0.005, 0.02])
    pose = jax.jit(jax.vmap(lambda d: swing.swing_pose(origin, target, 0.0, 0.4, 0.4, 0.05, d)))
    batched, vel = pose(delays)
    for d, row in zip(delays, batched):
        np.testing.assert_allclose(row, swing.swing_pose(origin, target, 0.0, 0.4, 0.4, 0.05, d)[0], atol=1e-12)
    np.testing.assert_allclose(batched[:, [0, 1, 3]], np.tile(np.asarray(target), (3, 1)), atol=1e-12)  # plane: at t1
    assert float(batched[0, 2]) == 0.0 < float(batched[1, 2]) < float(batched[2, 2])  # height left at t1 grows with Δ
    assert float(vel[0, 2]) == 0.0 and float(vel[2, 2]) < 0.0  # still coming down
    # a swing not yet planned (t1 = +inf, the resting foot before the first step) stays finite
    pos, v = swing.swing_pose(origin, target, 0.0, jnp.inf, 0.1, 0.05, 0.01)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(v))
