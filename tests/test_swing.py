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
