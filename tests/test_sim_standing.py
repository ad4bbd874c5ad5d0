"""MJX (impl="jax") standing: servos hold the IK posture, the measured CoP is the CoM's ground projection.

One 1 s rollout per robot, jitted once per module; the same rollout in C MuJoCo checks that the
sensor readout means the same on both backends. Tolerances are stated where they are used.
"""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from sim_helpers import ROBOTS, standing_posture

from ismpc_jax.sim import model, zmp

STEPS = 500  # 1 s at dt = 0.002


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return request.param


@pytest.fixture(scope="module")
def standing(robot):
    mj_model, mx = model.load(robot)
    geometry, layout = model.leg_geometry(mj_model), model.sensor_layout(mj_model)
    posture = jax.jit(lambda g: standing_posture(g, robot))(geometry)

    @jax.jit
    def rollout(qpos, ctrl):
        data = mjx.make_data(mx).replace(qpos=qpos, ctrl=ctrl)

        def step(data, _):
            data = mjx.step(mx, data)
            return data, (data.sensordata, data.qpos)

        return jax.lax.scan(step, data, None, length=STEPS)[1]

    sensordata, qpos = rollout(posture.qpos, posture.qpos[7:])
    # the same in C MuJoCo (float64)
    data = mujoco.MjData(mj_model)
    data.qpos[:], data.ctrl[:] = np.asarray(posture.qpos), np.asarray(posture.qpos[7:])
    for _ in range(STEPS):
        mujoco.mj_step(mj_model, data)
    return dict(mj_model=mj_model, layout=layout, posture=posture, sensordata=np.asarray(sensordata), qpos=np.asarray(qpos), c_sensordata=data.sensordata.copy())


def test_servos_hold_the_posture(standing):
    posture, qpos = standing["posture"], standing["qpos"]
    # no fall: the pelvis sinks by servo compliance and contact penetration only (< 5 mm), stays upright
    assert np.all(np.abs(qpos[:, 2] - float(posture.pelvis_position[2])) < 5e-3)
    assert np.all(np.abs(qpos[:, 3]) > np.cos(0.01))  # quaternion w: tilt < 0.02 rad
    np.testing.assert_allclose(qpos[-1, 7:], posture.qpos[7:], atol=0.02)  # servo sag under gravity
    np.testing.assert_allclose(qpos[-1, :2], posture.pelvis_position[:2], atol=3e-3)


def test_both_soles_carry_the_weight(standing):
    mj_model, layout = standing["mj_model"], standing["layout"]
    weight = mj_model.body_subtreemass[1] * 9.81
    out = jax.vmap(lambda d: zmp.measured_zmp(d, layout))(standing["sensordata"][STEPS // 2 :])
    assert np.all(out.loaded)
    np.testing.assert_allclose(out.foot_force.sum(axis=1), weight, rtol=5e-3)  # quasi-static in the 2nd half
    np.testing.assert_allclose(out.foot_force[-1], weight / 2, rtol=0.05)  # symmetric stance


def test_measured_cop_is_the_com_ground_projection(standing):
    """At rest the ZMP equation leaves CoP = CoM (x, y). Tolerance 2 mm: after 1 s the servo-compliant
    sway still moves the CoP by (z̄_c/g)·ẍ_c ≲ 1 mm (HRP-4, measured), contact points are 0.2 mm deep."""
    layout = standing["layout"]
    final = standing["sensordata"][-1]
    cop, com = zmp.measured_zmp(final, layout).zmp, zmp.measured_com(final, layout)
    np.testing.assert_allclose(cop[:2], com[:2], atol=2e-3)
    assert abs(float(cop[2])) < 1e-3  # on the floor
    # and the CoM stayed where the IK put it, up to the servo sag (few mm)
    np.testing.assert_allclose(com, standing["posture"].com, atol=5e-3)


def test_mjx_and_c_mujoco_read_the_same_cop(standing):
    """Same model, state and sensors on both backends: CoP within 0.5 mm, sole forces within 1%."""
    layout = standing["layout"]
    mjx_out = zmp.measured_zmp(standing["sensordata"][-1], layout)
    c_out = zmp.measured_zmp(standing["c_sensordata"], layout)
    np.testing.assert_allclose(mjx_out.zmp, c_out.zmp, atol=5e-4)
    np.testing.assert_allclose(mjx_out.foot_force, c_out.foot_force, rtol=1e-2)
