"""MJX on a world of stairs (Ch. 8): the [terrain] boxes in the scene, the ZMP on the stance sole's plane, and the
HRP-4-like robot stepping up onto a low box with the 3-D IS-MPC's z_c and the 3-D swing (configs/mjx_hrp4_stairs.toml,
reduced: one box, given footsteps, float64). One MJX compile for the module."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from ismpc_jax import config
from ismpc_jax.planner.checker import check_plan
from ismpc_jax.qp.problem import Status
from ismpc_jax.sim import dynamics, mjcf, options, rollout
from ismpc_jax.terrain_walk import walk_config

CONFIG = "configs/mjx_hrp4_stairs.toml"
RISE = 0.04
BOX = [0.4, -0.75, 1.5, 0.75, RISE]  # a low box ahead of the feet, its edge 0.29 m ahead of the heels
# the right foot swings first; two steps on the ground, then both feet onto the box
FOOTSTEPS = np.array([[0.0, -0.09, 0.0, 0.0], [0.0, 0.09, 0.0, 0.0], [0.15, -0.09, 0.0, 0.0], [0.28, 0.09, 0.0, 0.0],
                      [0.55, -0.09, RISE, 0.0], [0.55, 0.09, RISE, 0.0]])
IS_LEFT = np.array([False, True, False, True, False, True])
# swing apexes: R3 needs 0.08 m for the left foot's step onto the box (its toe passes the edge early in the swing,
# checked below); 0.10 m leaves 2 cm for the inner loop's tracking
APEX = np.array([0.0, 0.0, 0.10, 0.10, 0.10, 0.10])


def test_the_footsteps_meet_r1_r3():
    foot = config.preset("hrp4").robot
    args = (6, float(foot.foot_length), float(foot.foot_width), 0.08, np.array([-0.5, -0.75]), np.array([3.0, 1.5]))
    assert check_plan(np.array([BOX]), FOOTSTEPS, APEX, *args) == []
    assert check_plan(np.array([BOX]), FOOTSTEPS, np.minimum(APEX, 0.06), *args) != []  # a lower swing hits the edge


def test_scene_boxes_collide_with_the_soles_and_bad_boxes_are_refused():
    m = mujoco.MjModel.from_xml_string(mjcf.mjcf("hrp4", [BOX, [2.0, -0.5, 2.4, 0.5, 0.1]]))
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "terrain_1")
    np.testing.assert_allclose(m.geom_size[box], [0.2, 0.5, 0.05], atol=1e-9)
    np.testing.assert_allclose(m.geom_pos[box], [2.2, 0.0, 0.05], atol=1e-9)
    assert m.npair == 2 * 3  # each sole with the floor and the two boxes
    with pytest.raises(ValueError, match=r"terrain.boxes\[0\] = .*top = -0.1 must be > 0 in the MJX scene"):
        mjcf.mjcf("hrp4", [[0.0, 0.0, 1.0, 1.0, -0.1]])
    assert mjcf.mjcf("hrp4") == mjcf.asset_path("hrp4").read_text()  # the shipped scene is unchanged


def test_ideal_zmp_on_a_raised_plane():
    """A force f at point p with no moment about p: its ZMP on the plane z = c is where the line of f meets the plane."""
    force, point = jnp.array([3.0, -2.0, 300.0]), jnp.array([0.4, 0.1, 0.8])
    normal = jnp.array([0.0, 0.0, 1.0])
    for c in (0.0, 0.18):
        z = dynamics.plane_zmp(force, jnp.zeros(3), point, normal, c)
        np.testing.assert_allclose(z, point - (point[2] - c) / force[2] * force, atol=1e-12)


@pytest.fixture(scope="module")
def step_up():
    cfg, opts = options.load(CONFIG)
    cfg = config.override(cfg, {"terrain.boxes": [BOX]})
    walk = walk_config(cfg, FOOTSTEPS, IS_LEFT, len(FOOTSTEPS), APEX)
    options.validate(walk, opts)
    rb = rollout.scene_robot("hrp4", [BOX])
    return walk, jax.jit(rollout.rollout)(rb, walk, opts)


# the HRP-4-like walk on a scene with a box is its own MJX program (~2 min of CI): extended tier
@pytest.mark.extended
def test_one_step_up_onto_a_low_box(step_up):
    walk, result = step_up
    s, r = result.summary, result.record
    assert int(s.status) == 0 and not bool(s.fallen)  # no fall, no MPC failure, IK in reach, no torque saturation
    assert np.all(np.asarray(r.mpc_status) == Status.SOLVED)
    z0 = float(walk.robot.com_height)
    com, ref = np.asarray(r.com), np.asarray(r.com_reference)
    # the 3-D LIP's z_c is the IK's CoM height: at rest on the box it is z̄_c above it, and the robot follows it
    assert ref[-1, 2] == pytest.approx(z0 + RISE, abs=2e-3) and ref[0, 2] == pytest.approx(z0, abs=1e-6)
    assert np.max(np.abs(com[:, 2] - ref[:, 2])) < 5e-3
    # both soles stand on the box and the CoP is measured on it: the ZMP on the stance sole's plane
    soles, cop, ideal = np.asarray(r.soles)[-1], np.asarray(r.zmp), np.asarray(r.ideal_zmp)
    np.testing.assert_allclose(soles[:, 2], RISE, atol=2e-3)
    assert soles[:, 0].min() > BOX[0] + 0.11 - 2e-3
    assert cop[-1, 2] == pytest.approx(RISE, abs=2e-3) and ideal[-1, 2] == pytest.approx(RISE, abs=1e-9)
    assert float(s.tracking_error_ss_rms) < 0.01 and float(s.zmp_inside_fraction) > 0.95
