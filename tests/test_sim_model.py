"""Shipped MJCF models: current with the generator, options, contacts, sizes from the presets, layout checks."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from sim_helpers import ROBOTS, coronal_distance

from ismpc_jax.config import preset
from ismpc_jax.sim import mjcf, model, variations


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return request.param


@pytest.fixture(scope="module")
def mj_model(robot):
    return model.load_mj_model(robot)


def test_shipped_assets_equal_the_generator(robot):
    assert mjcf.asset_path(robot).read_text() == mjcf.mjcf(robot), "regenerate with ismpc_jax.sim.mjcf.write_assets()"


def test_options_follow_the_mjx_guidance(mj_model):
    opt = mj_model.opt
    assert opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    assert opt.timestep == 0.002
    assert opt.iterations == 3 and opt.ls_iterations == 5


def test_actuators_are_position_servos_on_the_18_joints(mj_model):
    assert mj_model.nu == 18 and mj_model.njnt == 19
    assert np.all(mj_model.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED)
    assert np.all(mj_model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
    kp = mj_model.actuator_gainprm[:, 0]
    assert np.all(kp > 0)
    np.testing.assert_array_equal(mj_model.actuator_biasprm[:, 1], -kp)  # position servo
    assert np.all(mj_model.actuator_biasprm[:, 2] < 0)  # kv damping
    assert np.all(mj_model.actuator_forcelimited) and np.all(mj_model.actuator_forcerange[:, 1] > 0)
    names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, mj_model.actuator_trnid[i, 0]) for i in range(18)]
    assert tuple(names) == model.JOINT_NAMES


def test_only_sole_floor_pairs_collide(mj_model):
    assert np.all(mj_model.geom_contype == 0) and np.all(mj_model.geom_conaffinity == 0)
    assert mj_model.npair == 2 and np.all(mj_model.pair_dim == 3)
    names = lambda i: mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, i)  # noqa: E731
    pairs = {frozenset((names(g1), names(g2))) for g1, g2 in zip(mj_model.pair_geom1, mj_model.pair_geom2)}
    assert pairs == {frozenset(("left_foot", "floor")), frozenset(("right_foot", "floor"))}
    data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, data)  # zero posture: soles on the floor
    assert data.ncon == 8  # 4 sole corners per foot, nothing else


def test_sizes_and_mass_come_from_the_preset(robot, mj_model):
    cfg = preset(robot).robot
    geometry = model.leg_geometry(mj_model)
    assert float(geometry.foot_length) == pytest.approx(float(cfg.foot_length), abs=1e-12)
    assert float(geometry.foot_width) == pytest.approx(float(cfg.foot_width), abs=1e-12)
    assert mj_model.body_subtreemass[1] == pytest.approx(float(cfg.mass), rel=1e-9)
    assert float(geometry.mass) == pytest.approx(float(cfg.mass), rel=1e-6)  # float32 sum without x64
    np.testing.assert_allclose(geometry.hip_offset[:, 1], [coronal_distance(robot) / 2, -coronal_distance(robot) / 2])


def test_com_sits_near_the_pelvis(mj_model):
    data = mujoco.MjData(mj_model)
    data.qpos[19:] = model.leg_geometry(mj_model).arm_posture  # the arms where the servos hold them
    mujoco.mj_forward(mj_model, data)
    above_hip = data.subtree_com[1, 2] - data.xpos[1, 2]
    assert 0.0 < above_hip < 0.15
    np.testing.assert_allclose(data.subtree_com[1, :2], 0.0, atol=1e-8)  # the MJCF keeps 6 significant digits


def test_sensor_layout(mj_model):
    layout = model.sensor_layout(mj_model)
    assert layout.contact_slots == 4
    assert mj_model.nsensordata == 3 + 2 * 4 * model.SensorLayout.SLOT_SIZE
    assert layout.com == 0 and layout.contact == (3, 31)


def test_layout_check_rejects_a_model_the_ik_cannot_solve():
    # a knee axis moved off the leg line breaks the closed-form IK's assumptions
    text = mjcf.mjcf("nao").replace('<body name="left_shank" pos="0 0 -0.14">', '<body name="left_shank" pos="0.01 0 -0.14">')
    assert text != mjcf.mjcf("nao")
    with pytest.raises(ValueError, match="left_shank"):
        model.leg_geometry(mujoco.MjModel.from_xml_string(text))
    text = mjcf.mjcf("nao").replace('<joint name="right_ankle_roll" axis="1 0 0"/>', '<joint name="right_ankle_roll" axis="0 1 0"/>')
    with pytest.raises(ValueError, match="right_ankle_roll"):
        model.leg_geometry(mujoco.MjModel.from_xml_string(text))


def test_unknown_robot_lists_the_valid_names():
    with pytest.raises(ValueError, match="nao, hrp4"):
        model.load_mj_model("atlas")


def test_mjx_model_is_the_jax_implementation(mj_model):
    mx = model.load_mjx_model(mj_model)
    assert mx.impl.value == "jax"
    assert mx.nu == 18 and mx.npair == 2


def test_variations_apply_and_batch(mj_model):
    mx = model.load_mjx_model(mj_model)
    one = variations.apply(mx, variations.Variation(mass_scale=1.2, friction_scale=0.5, kp_scale=2.0, kv_scale=3.0, slope=0.1, slope_direction=np.pi / 2))
    np.testing.assert_allclose(one.body_mass, 1.2 * mj_model.body_mass, rtol=1e-6)
    np.testing.assert_allclose(one.pair_friction[:, 0], 0.5 * mj_model.pair_friction[:, 0], rtol=1e-6)
    np.testing.assert_allclose(one.actuator_gainprm[:, 0], 2 * mj_model.actuator_gainprm[:, 0], rtol=1e-6)
    np.testing.assert_allclose(one.actuator_biasprm[:, 1:3], [2, 3] * mj_model.actuator_biasprm[:, 1:3], rtol=1e-6)
    g = 9.81
    np.testing.assert_allclose(one.opt.gravity, [0, g * np.sin(0.1), -g * np.cos(0.1)], atol=1e-5)
    assert one.body_mass.dtype == mx.body_mass.dtype

    # the defaults are shared, given arrays are batched; only the varied fields get an axis
    batch, in_axes = variations.batch(mx, variations.Variation(mass_scale=jnp.array([1.0, 2.0, 3.0])))
    assert batch.body_mass.shape == (3, mj_model.nbody) and batch.opt.gravity.shape == (3, 3)
    assert batch.geom_size.shape == (mj_model.ngeom, 3)
    assert in_axes.body_mass == 0 and in_axes.opt.gravity == 0 and in_axes.geom_size is None
    total = jax.vmap(lambda m: m.body_mass.sum(), in_axes=(in_axes,))(batch)
    np.testing.assert_allclose(total, np.array([1.0, 2.0, 3.0]) * mj_model.body_mass.sum(), rtol=1e-6)
    with pytest.raises(ValueError, match="share one shape"):
        variations.batch(mx, variations.Variation(mass_scale=jnp.ones(2), slope=jnp.zeros(3)))
    with pytest.raises(ValueError, match="scalar"):
        variations.apply(mx, variations.Variation(mass_scale=jnp.ones(2)))


@pytest.mark.parametrize("robot", ROBOTS)
def test_arms_have_shoulders_and_elbows_held_by_servos_and_the_ik_lumps_them_with_the_trunk(robot):
    mj_model = model.load_mj_model(robot)
    for side in mjcf.SIDES:
        for joint in mjcf.ARM_JOINTS:
            actuator = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_{joint}")
            assert actuator >= 12 and mj_model.actuator_gainprm[actuator, 0] > 0
    geometry = model.leg_geometry(mj_model)
    np.testing.assert_allclose(geometry.arm_posture, mjcf.arm_posture(robot))
    arms = 2 * sum(mjcf.spec(robot).arm_masses)
    trunk = mj_model.body_mass[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")]
    assert arms > 0.15 * (arms + trunk)  # a realistic share of the upper body, not a token
    assert float(geometry.pelvis_mass) == pytest.approx(trunk + arms, rel=1e-9)
