"""Kinematic controller, measurements and disturbances, without an MJX rollout (fast; MuJoCo C as reference)."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from sim_helpers import float64

from ismpc_jax import config, ismpc, lip
from ismpc_jax.sim import controller, dynamics, ik, measure, mjcf, model, options, rollout, variations


@pytest.fixture(scope="module", autouse=True)
def _x64():
    with float64():
        yield


def _random_rotations(n, rng):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mats = []
    for qi in q:
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, qi)
        mats.append(m.reshape(3, 3))
    # and rotations by ~π, where the trace formula breaks down
    for axis in np.eye(3):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, np.r_[1e-9, axis])
        mats.append(m.reshape(3, 3))
    return np.array(mats)


def test_rotation_to_quaternion_matches_mujoco():
    for rot in _random_rotations(32, np.random.default_rng(0)):
        ref = np.zeros(4)
        mujoco.mju_mat2Quat(ref, rot.reshape(-1))
        ref = ref if ref[0] >= 0 else -ref
        q = np.asarray(ik.rotation_to_quaternion(jnp.asarray(rot)))
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-9  # same rotation (± at w = 0)


def test_tilted_floor_in_mujoco_matches_the_controllers_plane():
    slope, direction = 0.1, 0.7
    quat = np.asarray(variations.floor_quaternion(slope, direction))
    rot = np.asarray(variations.floor_rotation(slope, direction))
    # C MuJoCo bakes static world geoms at compile time: tilt the floor in the XML
    text = mjcf.mjcf("nao").replace('<geom name="floor" type="plane"', '<geom name="floor" type="plane" quat="{:.17g} {:.17g} {:.17g} {:.17g}"'.format(*quat))
    mj_model = mujoco.MjModel.from_xml_string(text)
    floor_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, data)
    np.testing.assert_allclose(data.geom_xmat[floor_id].reshape(3, 3), rot, atol=1e-12)
    # MJX, unlike C MuJoCo, recomputes world geoms from geom_quat: variations.apply tilts the floor at run time
    mx = variations.apply(model.load_mjx_model(model.load_mj_model("nao")), variations.Variation(floor_slope=slope, slope_direction=direction))
    np.testing.assert_allclose(mx.geom_quat[floor_id], quat, atol=1e-15)
    floor = controller.Floor(jnp.asarray(rot))
    # downhill towards the azimuth, by tan(slope)
    xy = jnp.array([np.cos(direction), np.sin(direction)])
    assert float(floor.height(xy)) == pytest.approx(-np.tan(slope), rel=1e-12)
    p = jnp.array([0.3, -0.2])
    assert float(jnp.dot(rot[:, 2], jnp.r_[p, floor.height(p)])) == pytest.approx(0.0, abs=1e-14)


def test_com_velocity_is_mujocos_subtree_linvel():
    mj_model, mx = model.load("nao")
    data = mujoco.MjData(mj_model)
    rng = np.random.default_rng(1)
    for _ in range(3):
        quat = rng.normal(size=4)
        data.qpos[:] = np.r_[rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(-0.5, 0.5, mj_model.nq - 7)]
        data.qvel[:] = rng.normal(size=mj_model.nv)
        mujoco.mj_forward(mj_model, data)
        mujoco.mj_subtreeVel(mj_model, data)
        np.testing.assert_allclose(measure.com_velocity(mx, mjx.put_data(mj_model, data)), data.subtree_linvel[1], atol=1e-12)


def test_support_polygon_margin():
    left = measure.sole_corners(jnp.array([0.0, 0.05, 0.0]), jnp.eye(3), 0.16, 0.08)
    right = measure.sole_corners(jnp.array([0.1, -0.05, 0.0]), jnp.eye(3), 0.16, 0.08)
    corners = jnp.stack([left, right])
    ss = measure.support_corners(corners, jnp.asarray(1.0), jnp.asarray(False))
    ds = measure.support_corners(corners, jnp.asarray(1.0), jnp.asarray(True))
    margin = lambda p, poly: float(measure.polygon_margin(jnp.asarray(p), poly))  # noqa: E731
    assert margin([0.0, 0.05], ss) == pytest.approx(-0.04)  # sole centre: 4 cm from the long edges
    assert margin([0.0, 0.12], ss) == pytest.approx(0.03)  # 3 cm beside the outer edge
    assert margin([0.05, 0.0], ss) > 0 and margin([0.05, 0.0], ds) < 0  # between the feet: only the hull holds it
    assert margin([-0.08, 0.09], ss) == pytest.approx(0.0, abs=1e-12)  # a corner is on the boundary
    # the hull edge from the left sole's back-right corner to the right sole's back-right corner
    a, b = np.array([-0.08, 0.01]), np.array([0.02, -0.09])
    mid = (a + b) / 2
    normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
    assert margin(mid + 0.01 * normal, ds) == pytest.approx(0.01, abs=1e-12)
    rotated = measure.sole_corners(jnp.zeros(3), ik.rotation_z(np.pi / 2), 0.16, 0.08)
    assert margin([0.0, 0.07], jnp.concatenate([rotated, rotated])) == pytest.approx(-0.01)


def test_tilt():
    for angle in (0.0, 0.3, 1.2):
        for axis in (np.array([1.0, 0, 0]), np.array([0.6, 0.8, 0])):
            q = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
            assert float(measure.tilt(jnp.asarray(q))) == pytest.approx(angle, abs=1e-7)
    yaw = np.r_[np.cos(0.4), 0, 0, np.sin(0.4)]
    assert float(measure.tilt(jnp.asarray(yaw))) == pytest.approx(0.0, abs=1e-7)


def test_disturbance_force_pulse_and_sinusoid():
    opts = options.Mjx(push_force=10.0, push_direction=np.pi / 2, push_start=1.0, push_duration=0.2,
                       force_constant=[1.0, 0.0], force_amplitude=[0.0, 2.0], force_frequency=np.pi)
    f = lambda t: np.asarray(rollout.disturbance_force(opts, jnp.asarray(t)))  # noqa: E731
    np.testing.assert_allclose(f(0.5), [1.0, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f(1.0), [1.0, 10.0 + 2 * np.sin(np.pi), 0.0], atol=1e-9)
    np.testing.assert_allclose(f(1.2), [1.0, 2 * np.sin(1.2 * np.pi), 0.0], atol=1e-9)  # [start, start + duration)


def test_push_times_follow_the_gait_schedule():
    cfg, _ = options.load("configs/mjx_nao_walk.toml")
    s = rollout.step_schedule(cfg, 4)
    # step 0 is the initial double support (one cruise step long), then steps of the timing rule (5.1)
    np.testing.assert_allclose(s["start"][:2], [0.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(s["ds_end"][:-1], s["start"][1:], atol=1e-9)
    assert s["side"].tolist()[:3] == [0.0, -1.0, 1.0]  # the first support foot is the right one
    t = rollout.push_time(cfg, 2, 0.25)
    assert t == pytest.approx(s["start"][2] + 0.25 * (s["ds_end"][2] - s["start"][2]))
    with pytest.raises(ValueError, match="phase"):
        rollout.push_time(cfg, 2, 1.0)


def _tick(cfg, t):
    """The controller's Tick of the open-loop MPC at time t (the closed loop run with the exact LIP)."""
    cfg = config.cast(cfg)
    steps = int(round(t / cfg.mpc.period))
    model_ = ismpc.prepare(cfg)

    @jax.jit
    def run(cfg):
        state = ismpc.simulate(cfg, steps=steps).final
        _, out, plan, _ = ismpc.mpc_step(cfg, model_, state)
        return controller.tick(state, out, plan, model_.eta, cfg.robot.com_height, cfg.gait.step_height)

    return run(cfg)


@pytest.fixture(scope="module")
def mid_swing():
    """(cfg, opts, t, tick): the NAO walk's controller tick 4 ms before t, the middle of step 2's swing."""
    cfg, opts = options.load("configs/mjx_nao_walk.toml")
    schedule = rollout.step_schedule(cfg, 3)
    t = float(schedule["start"][2] + 0.5 * (schedule["ds_start"][2] - schedule["start"][2]))
    return cfg, opts, t, _tick(cfg, t - 0.004)


def test_references_on_a_tilted_floor_and_their_ik(mid_swing):
    cfg, _, t, k = mid_swing
    rb = rollout.robot("nao")
    floor = controller.tilted_floor(jnp.asarray(0.08), jnp.asarray(0.3))
    ref = controller.references(k, jnp.asarray(t), floor)
    assert not bool(ref.double_support) and float(ref.support_side) == 1.0  # left support at step 2
    # the support sole lies on the plane, the swing sole above it by the swing height
    heights = np.asarray(ref.soles[:, 2] - floor.height(ref.soles[:, :2]))
    assert heights[0] == pytest.approx(0.0, abs=1e-12) and heights[1] > 0.5 * float(cfg.gait.step_height)
    # the CoM reference is the LIP from the tick's state, at z̄_c above the floor under it
    eta = float(k.eta)
    x = np.asarray(k.lip[0])
    tau = t - float(k.time)
    expected = x[0] * np.cosh(eta * tau) + x[1] / eta * np.sinh(eta * tau) + x[2] * (1 - np.cosh(eta * tau)) + float(
        k.zmp_velocity[0]) * (tau - np.sinh(eta * tau) / eta)
    assert float(ref.com[0]) == pytest.approx(expected, abs=1e-12)
    assert float(ref.com[2] - floor.height(ref.com[:2])) == pytest.approx(0.26, abs=1e-12)
    # whole-body IK: soles on target with the floor's orientation, true CoM on p_c*
    posture = controller.joint_targets(rb.geometry, ref, floor, None, 8)
    assert bool(np.all(posture.reachable))
    np.testing.assert_allclose(posture.com, ref.com, atol=2e-6)
    for i, side in enumerate(("left", "right")):
        pos, rot = ik.leg_fk(rb.geometry, side, posture.pelvis_position, posture.pelvis_rotation, posture.joints[6 * i:6 * i + 6])
        np.testing.assert_allclose(pos, ref.soles[i], atol=1e-9)
        np.testing.assert_allclose(rot, floor.rotation @ ik.rotation_z(ref.sole_yaws[i]), atol=1e-9)
    # warm-started from the answer, two iterations keep it there
    again = controller.joint_targets(rb.geometry, ref, floor, posture.pelvis_position, 2)
    np.testing.assert_allclose(again.com, ref.com, atol=2e-6)


def test_persistent_forces_fade_in_from_their_onset():
    opts = options.Mjx(force_constant=[2.0, -4.0], force_amplitude=[1.0, 0.0], force_frequency=0.5 * np.pi,
                       force_onset=1.0, force_ramp=2.0)
    f = lambda t: np.asarray(rollout.disturbance_force(opts, jnp.asarray(t)))  # noqa: E731
    np.testing.assert_allclose(f(0.9), [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f(2.0), [0.5 * (2.0 + np.sin(np.pi)), -2.0, 0.0], atol=1e-9)  # half way up the ramp
    np.testing.assert_allclose(f(3.5), [2.0 + np.sin(1.75 * np.pi), -4.0, 0.0], atol=1e-9)
    step = options.Mjx(force_constant=[3.0, 0.0], force_onset=1.0)  # no ramp: a step at the onset
    np.testing.assert_allclose(np.asarray(rollout.disturbance_force(step, jnp.asarray(1.0))), [3.0, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(rollout.disturbance_force(step, jnp.asarray(0.99))), [0.0, 0.0, 0.0])


def test_the_commanded_motion_moves_the_com_with_the_lip_reference(mid_swing):
    # the feed-forward's q̇*, q̈* are the commanded CoM's velocity and acceleration only when the IK's tangents have
    # converged: with the fixed point's own iterations two left the CoM velocity 1.3 % short, a drag through the
    # servos' kv (q̇* − q̇) that the MPC started from the measured CoM saw as a steady drift of x_u
    _, opts, t, k = mid_swing
    rb = rollout.robot("nao")
    mj = model.load_mj_model("nao")
    floor = controller.flat_floor(jnp.float64)
    ref = controller.references(k, jnp.asarray(t), floor)
    pelvis = controller.joint_targets(rb.geometry, ref, floor, None, 8).pelvis_position
    motion = jax.jit(controller.commanded_motion, static_argnums=5)  # compiled: eager, its nested tangents dispatch slowly
    qpos, qvel, qacc = motion(rb.geometry, k, jnp.asarray(t), floor, pelvis, opts.ik_iterations)
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:], d.qacc[:] = np.asarray(qpos), np.asarray(qvel), np.asarray(qacc)
    mujoco.mj_forward(mj, d)
    mujoco.mj_subtreeVel(mj, d)
    state = jax.vmap(lambda s, u: lip.step(s, u, k.eta, jnp.asarray(t) - k.time))(k.lip, k.zmp_velocity)
    velocity = np.asarray(state[:, 1])
    assert np.abs(velocity).max() > 0.05  # a moving CoM
    np.testing.assert_allclose(d.subtree_linvel[1], np.r_[velocity, 0.0], atol=1e-5 * np.abs(velocity).max())
    # the CoM's acceleration from the free joint's wrench (contacts off): F = m (a − g)
    force, _ = jax.jit(dynamics.free_joint_wrench)(rb.model, mjx.make_data(rb.model), qpos, qvel, qacc)
    acceleration = np.asarray(force) / mj.body_mass.sum() + mj.opt.gravity
    expected = float(k.eta) ** 2 * np.asarray(state[:, 0] - state[:, 2])  # (4.5) of the LIP reference
    np.testing.assert_allclose(acceleration, np.r_[expected, 0.0], atol=2e-3 * np.abs(expected).max())


def test_the_swing_leg_correction_places_the_swing_sole_from_the_measured_pelvis(mid_swing):
    _, _, t, k = mid_swing
    rb = rollout.robot("nao")
    floor = controller.flat_floor()
    ref = controller.references(k, jnp.asarray(t), floor)
    posture = controller.joint_targets(rb.geometry, ref, floor, None, 8)
    # a pelvis tilted by a few tenths of a milliradian and moved by a tenth of a millimetre (what the servos leave)
    rot = posture.pelvis_rotation @ ik.rotation_from_euler(2e-4, 3e-4, -4e-4)
    pos = posture.pelvis_position + jnp.array([1e-4, -5e-5, -8e-5])
    np.testing.assert_allclose(ik.quaternion_to_rotation(ik.rotation_to_quaternion(rot)), rot, atol=1e-12)
    # the blend of the commanded and the measured pose: the commanded at gains 0, the measured at 1, attitude apart
    for gains, expect in (((0.0, 0.0), (posture.pelvis_position, posture.pelvis_rotation)), ((1.0, 1.0), (pos, rot)),
                          ((1.0, 0.0), (posture.pelvis_position, rot))):
        blended = controller.blended_pelvis(posture.pelvis_position, posture.pelvis_rotation, pos, rot, *gains)
        np.testing.assert_allclose(blended[0], expect[0], atol=1e-12)
        np.testing.assert_allclose(blended[1], expect[1], atol=1e-12)
    correction = jax.jit(controller.swing_leg_correction, static_argnums=0)(rb.geometry, ref, floor, posture.joints, pos, rot)
    joints = posture.joints + correction
    assert np.all(np.asarray(correction[:6]) == 0.0) and np.abs(np.asarray(correction[6:])).max() > 1e-4  # left supports
    swing, sole_rot = ik.leg_fk(rb.geometry, "right", pos, rot, joints[6:])
    np.testing.assert_allclose(swing, ref.soles[1], atol=1e-9)  # where the references put it, in the world
    np.testing.assert_allclose(sole_rot, ik.rotation_z(ref.sole_yaws[1]), atol=1e-9)
    uncorrected, _ = ik.leg_fk(rb.geometry, "right", pos, rot, posture.joints[6:])
    assert np.abs(np.asarray(uncorrected - ref.soles[1])).max() > 1e-4
    # no error, no correction
    zero = controller.swing_leg_correction(rb.geometry, ref, floor, posture.joints, posture.pelvis_position,
                                           posture.pelvis_rotation)
    np.testing.assert_allclose(zero, 0.0, atol=1e-12)


def _two_pose_correction(geometry, ref, floor, pelvis_position, pelvis_rotation, measured_position, measured_rotation):
    """The correction as it was computed before it reused joint_targets' IK: both legs' IK from the commanded and
    from the measured pelvis, the swing leg's difference."""
    rot = jax.vmap(lambda yaw: floor.rotation @ ik.rotation_z(yaw))(ref.sole_yaws)
    legs = []
    for i, side in enumerate(mjcf.SIDES):
        commanded, _ = ik.leg_ik(geometry, side, pelvis_position, pelvis_rotation, ref.soles[i], rot[i])
        measured, _ = ik.leg_ik(geometry, side, measured_position, measured_rotation, ref.soles[i], rot[i])
        swinging = jnp.where(i == 0, ref.support_side < 0, ref.support_side > 0)
        legs.append(jnp.where(swinging, measured - commanded, 0.0))
    return jnp.concatenate(legs)


def test_the_swing_leg_correction_from_joint_targets_equals_the_two_pose_ik_under_jit_and_vmap(mid_swing):
    """One leg IK on joint_targets' joints (the rollout's path) equals the four-IK computation on random states:
    both support sides and the initial double support, tilted floors, perturbed pelvis poses (float64)."""
    _, opts, t, k = mid_swing
    dtype = jnp.float64
    geometry = rollout.robot("nao").geometry
    rng = np.random.default_rng(12)
    n = 12
    base = controller.references(k, jnp.asarray(t), controller.flat_floor())
    side = jnp.asarray(np.tile([1.0, -1.0, 0.0], n // 3), dtype)
    soles = jnp.asarray(np.asarray(base.soles) + rng.uniform(-0.01, 0.01, (n, 2, 3)), dtype)
    yaws = jnp.asarray(rng.uniform(-0.3, 0.3, (n, 2)), dtype)
    com = jnp.asarray(np.asarray(base.com) + rng.uniform(-0.01, 0.01, (n, 3)), dtype)
    tilt = jnp.asarray(rng.uniform(-0.05, 0.05, (n, 2)), dtype)
    pose = jnp.asarray(rng.uniform(-1e-3, 1e-3, (n, 6)), dtype)

    def both(side, soles, yaws, com, tilt, pose):
        floor = controller.tilted_floor(tilt[0], tilt[1])
        ref = dataclasses.replace(base, com=com, soles=soles, sole_yaws=yaws, support_side=side)
        posture = controller.joint_targets(geometry, ref, floor, com - jnp.array([0.0, 0.0, 0.05], dtype),
                                           opts.ik_iterations)
        rot = posture.pelvis_rotation @ ik.rotation_from_euler(pose[0], pose[1], pose[2])
        pos = posture.pelvis_position + pose[3:]
        new = controller.swing_leg_correction(geometry, ref, floor, posture.joints, pos, rot)
        old = _two_pose_correction(geometry, ref, floor, posture.pelvis_position, posture.pelvis_rotation, pos, rot)
        return new, old

    new, old = (np.asarray(a) for a in jax.jit(jax.vmap(both))(side, soles, yaws, com, tilt, pose))
    assert np.abs(old).max() > 1e-4  # the pelvis errors move the swing leg
    assert np.all(new[2::3] == 0.0) and np.all(new[0::3, :6] == 0.0) and np.all(new[1::3, 6:] == 0.0)
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-12)


def test_the_swing_weight_fades_in_after_lift_off_and_out_over_the_double_support(mid_swing):
    _, _, t, k = mid_swing
    floor = controller.flat_floor()
    start, ds_start, ds_end = float(k.gait.step_start), float(k.ds_start), float(k.ds_end)
    ss = ds_start - start
    times = [start, start + 0.1 * ss, t, ds_start, ds_start + 0.5 * (ds_end - ds_start)]
    w = [float(controller.swing_weight(k, jnp.asarray(s), controller.references(k, jnp.asarray(s), floor))) for s in times]
    assert w[0] == 0.0 and w[1] == pytest.approx(0.5) and w[2] == 1.0 and w[3] == 1.0 and w[4] == pytest.approx(0.5)


def test_blended_pelvis_under_jit_and_vmap_over_the_gains():
    """The blend is exact at gains 0 and 1 for every instance of a batch, and moves monotonically between them."""
    rot = ik.rotation_from_euler(0.01, -0.02, 0.3)
    measured = ik.rotation_from_euler(0.012, -0.015, 0.31)
    pos, mpos = jnp.array([0.0, 0.0, 0.3]), jnp.array([0.002, -0.001, 0.298])
    gains = jnp.array([0.0, 0.25, 0.5, 1.0])
    blend = jax.jit(jax.vmap(lambda g: controller.blended_pelvis(pos, rot, mpos, measured, g, g)))
    p, r = (np.asarray(a) for a in blend(gains))
    np.testing.assert_array_equal(p[0], pos)
    np.testing.assert_allclose(r[0], rot, atol=1e-15)
    np.testing.assert_allclose(p[-1], mpos, atol=1e-15)
    np.testing.assert_allclose(r[-1], measured, atol=1e-12)
    angle = [np.arccos(np.clip((np.trace(np.asarray(rot).T @ ri) - 1) / 2, -1, 1)) for ri in r]
    assert np.all(np.diff(angle) > 0), angle


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_inverse3_is_numpys_inverse_under_jit_vmap_and_grad(dtype):
    """controller.inverse3 (the adjugate) against numpy.linalg.inv on near-identity matrices like ∂CoM/∂p and on
    general well-conditioned ones; its gradient against -A⁻ᵀ Ḡ A⁻ᵀ, the derivative of the inverse."""
    rng = np.random.default_rng(3)
    a = np.concatenate([np.eye(3) + 0.1 * rng.standard_normal((8, 3, 3)),
                        rng.standard_normal((8, 3, 3)) + 3 * np.eye(3)]).astype(dtype)
    got = np.asarray(jax.jit(jax.vmap(controller.inverse3))(a))
    rtol = 1e-5 if dtype == jnp.float32 else 1e-12
    np.testing.assert_allclose(got, np.linalg.inv(a.astype(np.float64)), rtol=rtol, atol=rtol)
    weight = rng.standard_normal((3, 3)).astype(dtype)
    grad = np.asarray(jax.grad(lambda m: jnp.sum(weight * controller.inverse3(m)))(a[0]))
    inv = np.linalg.inv(a[0].astype(np.float64))
    np.testing.assert_allclose(grad, -inv.T @ weight @ inv.T, rtol=10 * rtol, atol=10 * rtol)
