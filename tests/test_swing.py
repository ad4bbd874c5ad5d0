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


def test_landing_speed_zero_is_the_bump_and_a_landing_speed_keeps_clearance_and_lands_at_it():
    t0, t1, h = 0.0, 0.4, 0.05
    t = jnp.linspace(t0, t1, 81)
    tau = (t - t0) / (t1 - t0)
    z0, _ = swing.swing_height(tau, t1 - t0, h, 0.0)
    np.testing.assert_allclose(z0, h * 64 * tau**3 * (1 - tau) ** 3, atol=1e-12)
    v = 0.05
    z, dz = jax.vmap(lambda s: swing.swing_height(s, t1 - t0, h, v))(tau)
    # never below the bump; in the last 10 ms at least 0.9 v (t1 − t) above the floor (the bump: under 0.05 mm)
    assert np.all(np.asarray(z) >= np.asarray(z0) - 1e-12)
    late = np.asarray(t1 - t) <= 0.0101
    assert np.all(np.asarray(z)[late] >= 0.9 * v * np.asarray(t1 - t)[late] - 1e-9)
    assert float(z0[-3]) < 5e-5 and float(z[-3]) > 4.5e-4  # 10 ms before touchdown: 0.05 mm vs 0.5 mm
    # lift-off unchanged (z = ż = 0), touchdown at z = 0 with ż → −v, zero acceleration there; ż = 0 once landed
    assert float(z[0]) == 0.0 and float(dz[0]) == 0.0 and abs(float(z[-1])) < 1e-12 and float(dz[-1]) == 0.0
    height = lambda s: swing.swing_height(s, t1 - t0, h, v)[0]  # noqa: E731
    end = 1.0 - 1e-6
    assert float(swing.swing_height(end, t1 - t0, h, v)[1]) == pytest.approx(-v, rel=1e-3)
    accel = jax.grad(jax.grad(height))(end) / (t1 - t0) ** 2
    assert abs(float(accel)) < 1e-2  # [m/s²]: the bump's and the landing term's second derivatives vanish at τ = 1
    # ż is the time derivative of z, and the apex grows by at most v T max p = 0.185 v T
    np.testing.assert_allclose(dz[1:-1], jax.vmap(jax.grad(height))(tau[1:-1]) / (t1 - t0), atol=1e-9)
    assert float(jnp.max(z)) <= h + 0.185 * v * (t1 - t0) + 1e-9


def test_swing_pose_with_a_landing_speed_jits_and_vmaps_over_it():
    origin, target = jnp.array([0.0, 0.1, 0.0]), jnp.array([0.3, 0.12, 0.2])
    speeds = jnp.array([0.0, 0.02, 0.1])
    pose = jax.jit(jax.vmap(lambda v: swing.swing_pose(origin, target, 0.0, 0.4, 0.39, 0.05, v)))
    batched, _ = pose(speeds)
    for v, row in zip(speeds, batched):
        np.testing.assert_allclose(row, swing.swing_pose(origin, target, 0.0, 0.4, 0.39, 0.05, v)[0], atol=1e-12)
    assert float(batched[0, 2]) < float(batched[1, 2]) < float(batched[2, 2])  # more clearance with more speed
    # a swing not yet planned (t1 = +inf, the resting foot before the first step) stays finite
    pos, vel = swing.swing_pose(origin, target, 0.0, jnp.inf, 0.1, 0.05, 0.05)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
