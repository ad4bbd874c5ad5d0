"""The ideal multibody ZMP (sim/dynamics.py) against MuJoCo's own inverse and forward dynamics."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from ismpc_jax.sim import dynamics, model, zmp
from sim_helpers import ROBOTS, float64, standing_posture


def _random_motion(mj_model, seed):
    rng = np.random.default_rng(seed)
    qpos = mj_model.qpos0.copy()
    qpos[:3] = rng.normal(size=3) * 0.05 + [0, 0, 0.3]
    quat = rng.normal(size=4) * 0.1 + [1, 0, 0, 0]
    qpos[3:7] = quat / np.linalg.norm(quat)
    qpos[7:] = rng.uniform(-0.5, 0.5, mj_model.nq - 7)
    return qpos, rng.normal(size=mj_model.nv), rng.normal(size=mj_model.nv) * 3


@pytest.mark.parametrize("robot", ROBOTS)
def test_free_joint_wrench_is_mujocos_inverse_dynamics_with_contacts_off(robot):
    mj_model = model.load_mj_model(robot)
    mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(mj_model)
    with float64():
        mx = model.load_mjx_model(mj_model)
        wrench = jax.jit(lambda q, v, a: dynamics.free_joint_wrench(mx, mujoco.mjx.make_data(mx), q, v, a))
        for seed in range(3):
            qpos, qvel, qacc = _random_motion(mj_model, seed)
            data.qpos[:], data.qvel[:], data.qacc[:] = qpos, qvel, qacc
            mujoco.mj_inverse(mj_model, data)
            force, torque = wrench(qpos, qvel, qacc)
            np.testing.assert_allclose(force, data.qfrc_inverse[:3], rtol=1e-9, atol=1e-9)
            # MuJoCo's free-joint rotation rows are the torque in the root body's frame
            np.testing.assert_allclose(torque, data.xmat[1].reshape(3, 3) @ data.qfrc_inverse[3:6], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_ideal_zmp_of_the_simulated_motion_is_its_measured_cop(robot):
    """MuJoCo's forward dynamics with contacts: the ZMP of (q, q̇, q̈) it computes equals the CoP of its contact forces."""
    mj_model = model.load_mj_model(robot)
    layout = model.sensor_layout(mj_model)
    data = mujoco.MjData(mj_model)
    with float64():
        geometry = jax.tree.map(jnp.asarray, model.leg_geometry(mj_model))
        posture = standing_posture(geometry, robot)
        mx = model.load_mjx_model(mj_model)
        ideal = jax.jit(jax.vmap(lambda q, v, a: dynamics.ideal_zmp(mx, mujoco.mjx.make_data(mx), q, v, a, jnp.array([0.0, 0, 1]))))
        data.qpos[:] = np.asarray(posture.qpos)
        data.qpos[2] -= 1e-4
        samples, cops = [], []
        for i in range(600):
            # sway the robot: hip roll / ankle roll and hip / ankle pitch, so the CoP moves in x and y
            s = np.sin(2 * np.pi * 2.0 * i * mj_model.opt.timestep)
            data.ctrl[:] = np.asarray(posture.qpos[7:])
            data.ctrl[[1, 7]] += 0.08 * s
            data.ctrl[[5, 11]] -= 0.08 * s
            data.ctrl[[2, 8]] += 0.1 * s
            data.ctrl[[4, 10]] -= 0.1 * s
            mujoco.mj_step(mj_model, data)
            if i % 50 == 49:
                mujoco.mj_forward(mj_model, data)
                samples.append((data.qpos.copy(), data.qvel.copy(), data.qacc.copy()))
                cops.append(np.asarray(zmp.measured_zmp(data.sensordata, layout).zmp))
        q, v, a = (np.stack(x) for x in zip(*samples))
        got = np.asarray(ideal(q, v, a))
    cops = np.stack(cops)
    assert np.ptp(cops[:, 0]) > 0.005 and np.ptp(cops[:, 1]) > 0.005  # the CoP moved
    # contact points lie at half the penetration (~0.1 mm) below the plane: friction forces' moment arm
    np.testing.assert_allclose(got[:, :2], cops[:, :2], atol=2e-4)


def test_static_zmp_is_the_com_ground_projection_in_float32():
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", False)
    try:
        mj_model = model.load_mj_model("nao")
        mx = model.load_mjx_model(mj_model)
        geometry = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), model.leg_geometry(mj_model))
        posture = standing_posture(geometry, "nao", com_xy=(0.01, -0.02))
        zero = jnp.zeros(mj_model.nv, jnp.float32)
        got = jax.jit(lambda q: dynamics.ideal_zmp(mx, mujoco.mjx.make_data(mx), q, zero, zero, jnp.array([0.0, 0, 1])))(posture.qpos)
    finally:
        jax.config.update("jax_enable_x64", previous)
    assert got.dtype == jnp.float32
    np.testing.assert_allclose(got, [0.01, -0.02, 0.0], atol=1e-5)


def test_no_vertical_force_gives_zeros_not_nan():
    z = dynamics.plane_zmp(jnp.zeros(3), jnp.array([1.0, 2.0, 0.0]), jnp.ones(3), jnp.array([0.0, 0, 1]))
    np.testing.assert_array_equal(z, 0.0)
    grad = jax.grad(lambda f: dynamics.plane_zmp(f, jnp.ones(3), jnp.ones(3), jnp.array([0.0, 0, 1])).sum())(jnp.zeros(3))
    assert np.all(np.isfinite(grad))
