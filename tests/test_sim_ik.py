"""Leg IK/FK against MuJoCo's kinematics, round trips, vmap, unreachable targets, gradients, CoM IK.

Accuracy tests run in float64 (module fixture); MuJoCo's own FK is the reference.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from sim_helpers import ROBOTS, coronal_distance, float64, standing_posture

from ismpc_jax.sim import ik, mjcf, model


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with float64():
        yield


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return request.param


@pytest.fixture(scope="module")
def mj_model(robot):
    return model.load_mj_model(robot)


@pytest.fixture(scope="module")
def geometry(mj_model):
    return model.leg_geometry(mj_model)


# joint sampling ranges [rad]: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll. They keep the
# hip above the ankle along the sole normal (the IK's branch: knee >= 0, |ankle roll| < π/2) for any
# pelvis orientation, since that is a property of the leg's own configuration.
_LOW = np.array([-0.6, -0.4, -1.5, 0.1, -1.2, -0.4])
_HIGH = np.array([0.6, 0.4, 0.6, 2.2, 0.3, 0.4])


def _random_state(rng, n):
    """n random pelvis poses (any orientation) and joint vectors inside the IK's branch."""
    pelvis = rng.normal(scale=0.1, size=(n, 3)) + [0, 0, 0.5]
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    joints = rng.uniform(np.tile(_LOW, 2), np.tile(_HIGH, 2), size=(n, 12))
    return pelvis, quat, joints


@pytest.fixture(scope="module")
def states(mj_model, geometry):
    """Random states (the arms held) and MuJoCo's kinematics of each (stacked over the leading axis)."""
    pelvis, quat, joints = _random_state(np.random.default_rng(7), 64)
    data = mujoco.MjData(mj_model)
    out = {"xpos": [], "xmat": [], "site_xpos": [], "site_xmat": [], "subtree_com": []}
    arms = np.broadcast_to(geometry.arm_posture, (len(pelvis), 6))
    for qpos in np.c_[pelvis, quat, joints, arms]:
        data.qpos[:] = qpos
        mujoco.mj_forward(mj_model, data)
        for key in out:
            out[key].append(getattr(data, key)[:].copy())
    out = {key: np.stack(v) for key, v in out.items()}
    out["xmat"] = out["xmat"].reshape(-1, mj_model.nbody, 3, 3)
    out["site_xmat"] = out["site_xmat"].reshape(-1, mj_model.nsite, 3, 3)
    return pelvis, out["xmat"][:, 1], joints, out


def _leg_ids(mj_model, side):
    bodies = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{link}") for link in mjcf.LEG_LINKS]
    return bodies, mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f"{side}_sole")


# jitted once for the module: geometry is an argument, so both robots share the compiled code
_BATCH = (None, None, 0, 0, 0)
_leg_link_frames = jax.jit(jax.vmap(ik.leg_link_frames, in_axes=_BATCH), static_argnums=1)
_leg_fk = jax.jit(jax.vmap(ik.leg_fk, in_axes=_BATCH), static_argnums=1)
_leg_ik = jax.jit(ik.leg_ik, static_argnums=1)
_leg_ik_batch = jax.jit(jax.vmap(ik.leg_ik, in_axes=_BATCH + (0,)), static_argnums=1)
_com = jax.jit(jax.vmap(ik.com_position, in_axes=(None, 0, 0, 0)))
_whole_body_ik = jax.jit(ik.whole_body_ik)


def _left_knee(geometry, pelvis, sole):
    return ik.leg_ik(geometry, "left", pelvis, jnp.eye(3), sole, jnp.eye(3))[0][3]


_left_knee_grad = jax.jit(jax.grad(_left_knee, argnums=2))
_left_leg_jacobian = jax.jit(jax.jacfwd(lambda g, p, r, s, sr: ik.leg_ik(g, "left", p, r, s, sr)[0], argnums=3))


def test_fk_matches_mujoco_for_every_leg_body(mj_model, geometry, states):
    pelvis, rotation, joints, ref = states
    for i, side in enumerate(mjcf.SIDES):
        bodies, sole = _leg_ids(mj_model, side)
        leg = joints[:, 6 * i : 6 * i + 6]
        pos, rot = _leg_link_frames(geometry, side, pelvis, rotation, leg)
        np.testing.assert_allclose(pos, ref["xpos"][:, bodies], atol=1e-12)
        np.testing.assert_allclose(rot, ref["xmat"][:, bodies], atol=1e-12)
        sole_pos, sole_rot = _leg_fk(geometry, side, pelvis, rotation, leg)
        np.testing.assert_allclose(sole_pos, ref["site_xpos"][:, sole], atol=1e-12)
        np.testing.assert_allclose(sole_rot, ref["site_xmat"][:, sole], atol=1e-12)


def test_com_matches_mujoco_subtree_com(geometry, states):
    pelvis, rotation, joints, ref = states
    com = _com(geometry, pelvis, rotation, joints)
    np.testing.assert_allclose(com, ref["subtree_com"][:, 1], atol=1e-12)


def test_ik_inverts_fk(mj_model, geometry, states):
    """Random sole poses (full 3D orientation) of MuJoCo's FK → IK → the same joints to 1e-9 rad."""
    pelvis, rotation, joints, ref = states
    for i, side in enumerate(mjcf.SIDES):
        _, sole = _leg_ids(mj_model, side)
        sole_pos, sole_rot = ref["site_xpos"][:, sole], ref["site_xmat"][:, sole]
        angles, reachable = _leg_ik_batch(geometry, side, pelvis, rotation, sole_pos, sole_rot)
        assert np.all(reachable)
        np.testing.assert_allclose(angles, joints[:, 6 * i : 6 * i + 6], atol=1e-9)
        # and back: FK of the IK solution reproduces the sole pose
        again_pos, again_rot = _leg_fk(geometry, side, pelvis, rotation, angles)
        np.testing.assert_allclose(again_pos, sole_pos, atol=1e-12)
        np.testing.assert_allclose(again_rot, sole_rot, atol=1e-12)


def test_vmap_equals_a_python_loop(geometry):
    rng = np.random.default_rng(3)
    n = 32
    pelvis = jnp.asarray(rng.normal(scale=0.02, size=(n, 3)) + [0, 0, 0.5])
    rotation = jax.vmap(ik.rotation_from_euler)(*jnp.asarray(rng.uniform(-0.2, 0.2, (3, n))))
    sole = jnp.asarray(np.c_[rng.uniform(-0.05, 0.05, (n, 2)), np.zeros(n)]) + jnp.array([0, 0.05, 0.2])
    sole_rot = jax.vmap(ik.rotation_z)(jnp.asarray(rng.uniform(-0.3, 0.3, n)))
    batched = _leg_ik_batch(geometry, "left", pelvis, rotation, sole, sole_rot)
    for k in range(n):
        one = _leg_ik(geometry, "left", pelvis[k], rotation[k], sole[k], sole_rot[k])
        np.testing.assert_allclose(batched[0][k], one[0], atol=1e-13)
        assert bool(batched[1][k]) == bool(one[1])


def test_single_instance_functions_reject_batches(geometry):
    with pytest.raises(ValueError, match="vmap"):
        ik.leg_ik(geometry, "left", jnp.zeros((2, 3)), jnp.eye(3), jnp.zeros(3), jnp.eye(3))
    with pytest.raises(ValueError, match="side"):
        ik.leg_fk(geometry, "middle", jnp.zeros(3), jnp.eye(3), jnp.zeros(6))


@pytest.mark.parametrize("distance", [0.0, 0.5, 3.0])  # × leg length below the hip: folded, reachable, beyond
def test_unreachable_targets_clip_the_knee_without_nan(geometry, distance):
    leg = float(geometry.thigh_length + geometry.shank_length)
    pelvis = jnp.array([0.0, 0.0, 1.0])
    hip = pelvis + jnp.asarray(geometry.hip_offset[0])
    sole = hip - jnp.array([0.0, 0.0, distance * leg + float(geometry.ankle_height)])

    angles, reachable = _leg_ik(geometry, "left", pelvis, jnp.eye(3), sole, jnp.eye(3))
    assert np.all(np.isfinite(angles))
    assert bool(reachable) == (distance == 0.5)
    lo, hi = np.asarray(geometry.knee_range)
    assert lo - 1e-12 <= float(angles[3]) <= hi + 1e-12
    if distance == 3.0:
        assert float(angles[3]) == pytest.approx(lo, abs=1e-5)  # stretched towards the target
        sole_pos, sole_rot = ik.leg_fk(geometry, "left", pelvis, jnp.eye(3), angles)
        np.testing.assert_allclose(sole_rot, jnp.eye(3), atol=1e-9)  # orientation kept
        np.testing.assert_allclose(sole_pos[:2], sole[:2], atol=1e-9)  # on the hip–target line
    if distance == 0.0:
        assert float(angles[3]) == pytest.approx(hi, abs=1e-9)
    assert np.all(np.isfinite(_left_knee_grad(geometry, pelvis, sole)))  # reverse mode
    assert np.all(np.isfinite(_left_leg_jacobian(geometry, pelvis, jnp.eye(3), sole, jnp.eye(3))))  # forward mode


def test_ik_gradient_matches_finite_differences(geometry):
    pelvis, rotation = jnp.array([0.01, -0.02, 0.5]), ik.rotation_from_euler(0.1, 0.05, -0.03)
    sole = jnp.array([0.03, 0.06, 0.5 - 0.8 * float(geometry.thigh_length + geometry.shank_length + geometry.ankle_height)])
    sole_rot = ik.rotation_from_euler(0.2, 0.1, -0.05)
    f = lambda s: _leg_ik(geometry, "left", pelvis, rotation, s, sole_rot)[0]  # noqa: E731
    jac = _left_leg_jacobian(geometry, pelvis, rotation, sole, sole_rot)
    h = 1e-6
    fd = jnp.stack([(f(sole + h * e) - f(sole - h * e)) / (2 * h) for e in jnp.eye(3)], axis=1)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("com_xy, feet, yaws", [
    ((0.0, 0.0), ((0.0, 0.0), (0.0, 0.0)), (0.0, 0.0, 0.0)),
    ((0.02, 0.01), ((0.04, 0.01), (-0.03, 0.0)), (0.2, -0.1, 0.05)),
    ((-0.01, 0.03), ((0.0, 0.02), (0.05, -0.01)), (-0.3, 0.1, -0.2)),
])
def test_whole_body_ik_reaches_the_target_com(robot, geometry, com_xy, feet, yaws):
    """Over the robot's range of CoM heights: true CoM within 1 mm, both soles exactly at their targets."""
    ell = coronal_distance(robot)
    heights = {"nao": (0.23, 0.28, 0.32), "hrp4": (0.70, 0.74, 0.78)}[robot]
    scale = {"nao": 1.0, "hrp4": 2.0}[robot]  # offsets grow with the robot
    left = jnp.array([scale * feet[0][0], ell / 2 + scale * feet[0][1], 0.0])
    right = jnp.array([scale * feet[1][0], -ell / 2 + scale * feet[1][1], 0.0])
    for height in heights:
        target = jnp.array([scale * com_xy[0], scale * com_xy[1], height])
        posture = _whole_body_ik(geometry, target, left, yaws[0], right, yaws[1], yaws[2])
        assert bool(posture.reachable.all()), height
        assert float(jnp.linalg.norm(posture.com - target)) < 1e-3
        # the reported CoM is the true one of the returned posture
        com = ik.com_position(geometry, posture.pelvis_position, posture.pelvis_rotation, posture.joints)
        np.testing.assert_allclose(posture.com, com, atol=1e-14)
        for i, (side, sole, yaw) in enumerate(zip(mjcf.SIDES, (left, right), yaws[:2])):
            pos, rot = ik.leg_fk(geometry, side, posture.pelvis_position, posture.pelvis_rotation, posture.joints[6 * i : 6 * i + 6])
            np.testing.assert_allclose(pos, sole, atol=1e-9)
            np.testing.assert_allclose(rot, ik.rotation_z(yaw), atol=1e-9)


def test_posture_qpos_matches_mujoco(robot, mj_model, geometry):
    posture = standing_posture(geometry, robot, com_xy=(0.01, -0.005))
    data = mujoco.MjData(mj_model)
    data.qpos[:] = np.asarray(posture.qpos)
    mujoco.mj_forward(mj_model, data)
    np.testing.assert_allclose(data.subtree_com[1], posture.com, atol=1e-12)
    np.testing.assert_allclose(data.xmat[1].reshape(3, 3), posture.pelvis_rotation, atol=1e-12)
    for side in mjcf.SIDES:
        sole = data.site_xpos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f"{side}_sole")]
        assert abs(sole[2]) < 1e-12


def test_whole_body_ik_compiles_once(geometry):
    traces = []

    def traced(com, yaw):
        traces.append(None)
        return ik.whole_body_ik(geometry, com, jnp.array([0.0, 0.05, 0.0]), yaw, jnp.array([0.0, -0.05, 0.0]), -yaw, yaw)

    solve = jax.jit(traced)
    for k in range(4):
        jax.block_until_ready(solve(jnp.array([0.01 * k, 0.0, 0.25 + 0.01 * k]), jnp.asarray(0.1 * k)))
    assert len(traces) == 1


def test_quaternion_to_rotation_matches_mujoco_under_jit_and_vmap():
    """Against MuJoCo's own mju_quat2Mat (w, x, y, z order), batched and compiled."""
    import mujoco

    q = np.random.default_rng(11).normal(size=(16, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    got = np.asarray(jax.jit(jax.vmap(ik.quaternion_to_rotation))(jnp.asarray(q)))
    for qi, r in zip(q, got):
        want = np.zeros(9)
        mujoco.mju_quat2Mat(want, qi)
        np.testing.assert_allclose(r, want.reshape(3, 3), atol=1e-12)
