"""The MJX humanoids realize the MPC's plan (issue 12), at reduced size: one vmapped rollout per robot.

Each robot's walk config (inner loop "feedforward", feedback "com") runs four instances in one compiled batch:
feedback gain 0 (open loop: the MPC propagates its own LIP), the config's gain (the MPC starts from the measured
CoM and CoM velocity, filtered: docs/deviations.md#mjx-feedback-filter), and two commands the robot cannot follow
(a CoM out of the legs' reach; a robot heavier than its model: 4x the NAO-like, 8x the HRP-4-like, see HEAVY), which
must come back as status bits, not NaN.
The NAO-like batch is test_sim_walk.py's (tests/mjx_walks.py: one compile and one run for both files, 3 s, with a
fifth instance, the push, that this file does not look at); the HRP-4-like one is this file's own.
"""

import jax
import mjx_walks
import numpy as np
import pytest
from sim_helpers import ROBOTS

from ismpc_jax.sim import options, rollout

CONFIGS = {"nao": "configs/mjx_nao_walk.toml", "hrp4": "configs/mjx_hrp4_walk.toml"}
DURATION = {"nao": 3.0, "hrp4": 1.5}  # [s]: NAO mjx_walks' walk; HRP-4 the initial double support and 3 single supports
# issue 12's targets for the single-support tracking error rms and its max over every physics step [m], asserted as
# they are: with the swing sole placed from the measured pelvis (the walk configs' mjx.swing_attitude_feedback and
# swing_position_feedback, docs/mjx_models.md#swing-landing) the touchdown spike that made the NAO-like max 10.5 mm
# (and the feedback walks' 12-65 mm) is gone, and both modes meet them over 10 s (experiments/results/mjx_walks_10s/)
TRACKING_SS_RMS = {"nao": 0.003, "hrp4": 0.006}
TRACKING_MAX = {"nao": 0.010, "hrp4": 0.020}
COM_RMS = 0.005  # [m]
# mass_scale of the "heavy" instance, a robot its servos cannot carry through the walk. The NAO-like one is mjx_walks'
# 4x. The HRP-4-like one, measured in one batch of this fixture's program (open loop, 1.5 s): 4x peaks at 84 % of the
# 200 N m limit (left ankle pitch 168.8 N m) and saturates nothing, 5x touches the limit in 0.17 % of the physics steps,
# 6x in 17 %, 8x in 66 % (hips, knees, ankles at 200 N m; it still stands), 10x falls: 8x, far from the threshold
HEAVY = {"nao": 4.0, "hrp4": 8.0}


# the HRP-4-like walk is its own MJX program (~3 min of CI): extended tier; the NAO-like one is mjx_walks' batch
@pytest.fixture(scope="module", params=[pytest.param(r, marks=pytest.mark.extended) if r == "hrp4" else r for r in ROBOTS])
def batch(request):
    robot = request.param
    if robot == "nao":  # the shared batch, in the order of the instances below
        names = ("walk", "feedback", "unreachable", "heavy")
        assert mjx_walks.setup()[1].simulation.duration == DURATION[robot]
        assert mjx_walks.BATCH["heavy"]["mass_scale"] == HEAVY[robot]
        summary = jax.tree.map(lambda x: np.asarray(x)[[mjx_walks.index(n) for n in names]], mjx_walks.batch().summary)
        return robot, summary
    cfg, opts = options.load(CONFIGS[robot])
    cfg, opts = options.override(cfg, opts, {"simulation.duration": DURATION[robot], "mjx.feedback": "com",
                                             "mjx.record": False})
    instances = [
        options.from_dict({"feedback_gain": 0.0}, base=opts),
        opts,  # the config's feedback gain
        options.from_dict({"feedback_gain": 0.0, "com_height_error": 0.2}, base=opts),  # beyond the stretched legs
        options.from_dict({"feedback_gain": 0.0, "mass_scale": HEAVY[robot]}, base=opts),
    ]
    run = jax.jit(jax.vmap(rollout.rollout, in_axes=(None, None, 0)))
    summary = run(rollout.robot(robot), cfg, options.stack(instances)).summary
    return robot, jax.tree.map(np.asarray, summary)


def test_the_open_loop_walk_realizes_the_commanded_zmp(batch):
    robot, s = batch
    assert s.status[0] == 0 and s.survived[0]
    assert s.tracking_error_ss_rms[0] <= TRACKING_SS_RMS[robot]
    assert max(s.tracking_error_ss_max[0], s.tracking_error_ds_max[0]) <= TRACKING_MAX[robot]
    assert s.com_error_rms[0] <= COM_RMS
    # what is left of the ZMP error is the LIP's model error (the swing leg)
    assert s.model_error_ss_rms[0] > s.tracking_error_ss_rms[0]


def test_the_mpc_running_from_the_measured_com_survives(batch):
    robot, s = batch
    assert s.status[1] == 0 and s.survived[1]
    assert s.tracking_error_ss_rms[1] <= TRACKING_SS_RMS[robot]
    assert max(s.tracking_error_ss_max[1], s.tracking_error_ds_max[1]) <= TRACKING_MAX[robot]
    assert s.com_error_rms[1] <= COM_RMS


def test_commands_the_robot_cannot_follow_are_status_bits_not_nan(batch):
    _, s = batch
    assert s.status[2] & rollout.IK_UNREACHABLE
    assert s.status[3] & (rollout.TORQUE_SATURATED | rollout.FELL)
    for name in s.__dataclass_fields__:
        assert np.all(np.isfinite(getattr(s, name))), name
