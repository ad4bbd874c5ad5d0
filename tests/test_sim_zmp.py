"""Measured ZMP readout on synthetic sensor data: weighting, feet in the air, batch rejection."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax.sim import model, zmp

LAYOUT = model.sensor_layout(model.load_mj_model("nao"))


def _sensordata(contacts):
    """sensordata (59,) from {foot index: [(normal force, (x, y, z)), ...]}, as the contact sensor fills it."""
    data = np.zeros(3 + 2 * LAYOUT.contact_slots * model.SensorLayout.SLOT_SIZE)
    data[:3] = [0.01, 0.02, 0.25]  # the CoM
    for foot, points in contacts.items():
        for k, (force, pos) in enumerate(points):
            slot = LAYOUT.contact[foot] + k * model.SensorLayout.SLOT_SIZE
            # found = number of contacts in every filled slot; tangential forces must not count
            data[slot : slot + 7] = [len(points), force, 3.0, -2.0, *pos]
    return jnp.asarray(data)


def test_cop_is_the_normal_force_weighted_mean():
    data = _sensordata({
        0: [(10.0, (0.1, 0.05, 0.0)), (30.0, (0.2, 0.05, 0.0))],
        1: [(20.0, (0.0, -0.05, 0.0)), (20.0, (0.0, -0.15, 0.0)), (20.0, (0.1, -0.10, 0.0))],
    })
    out = zmp.measured_zmp(data, LAYOUT)
    np.testing.assert_allclose(out.foot_force, [40.0, 60.0], rtol=1e-6)
    np.testing.assert_allclose(out.foot_cop[0], [0.175, 0.05, 0.0], atol=1e-7)
    np.testing.assert_allclose(out.foot_cop[1], [0.1 / 3, -0.1, 0.0], atol=1e-7)
    np.testing.assert_allclose(out.zmp, (40 * out.foot_cop[0] + 60 * out.foot_cop[1]) / 100, atol=1e-7)
    assert out.loaded.tolist() == [True, True]
    np.testing.assert_allclose(zmp.measured_com(data, LAYOUT), [0.01, 0.02, 0.25])


def test_a_foot_in_the_air_is_masked_and_finite():
    data = _sensordata({1: [(50.0, (0.02, -0.05, 0.0)), (50.0, (0.04, -0.05, 0.0))]})
    out = zmp.measured_zmp(data, LAYOUT, min_force=1.0)
    assert out.loaded.tolist() == [False, True]
    np.testing.assert_array_equal(out.foot_cop[0], 0.0)
    np.testing.assert_allclose(out.zmp, [0.03, -0.05, 0.0], atol=1e-7)
    # a barely touching foot does not count as loaded, but does not disturb the combined CoP either
    touch = _sensordata({0: [(0.5, (0.3, 0.05, 0.0))], 1: [(50.0, (0.02, -0.05, 0.0)), (50.0, (0.04, -0.05, 0.0))]})
    out = zmp.measured_zmp(touch, LAYOUT, min_force=1.0)
    assert out.loaded.tolist() == [False, True]
    assert float(out.zmp[0]) == pytest.approx((0.5 * 0.3 + 100 * 0.03) / 100.5, rel=1e-5)


def test_nothing_touching_gives_zeros_and_finite_gradients():
    data = _sensordata({})
    out = zmp.measured_zmp(data, LAYOUT)
    assert not out.loaded.any()
    np.testing.assert_array_equal(out.zmp, 0.0)
    grad = jax.grad(lambda d: zmp.measured_zmp(d, LAYOUT).zmp.sum())(data)
    assert np.all(np.isfinite(grad))


def test_readout_is_one_instance_and_vmaps():
    data = jnp.stack([_sensordata({0: [(10.0, (0.1, 0.05, 0.0))]}), _sensordata({1: [(10.0, (0.0, -0.05, 0.0))]})])
    with pytest.raises(ValueError, match="vmap"):
        zmp.measured_zmp(data, LAYOUT)
    out = jax.vmap(lambda d: zmp.measured_zmp(d, LAYOUT))(data)
    np.testing.assert_allclose(out.zmp, [[0.1, 0.05, 0.0], [0.0, -0.05, 0.0]], atol=1e-7)
