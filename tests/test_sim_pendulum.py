"""The carried pendulum of Fig. 7.8 (``mjx.pendulum_mass``, ``pendulum_length``): its MJCF, options and wiring.

Cheap: MuJoCo models and option checks only, no MJX rollout (the figure's run: tests/test_mjx_ch7.py, opt-in).
"""

import sys
from pathlib import Path

import jax
import mujoco
import numpy as np
import pytest

from ismpc_jax.config import ConfigError
from ismpc_jax.sim import mjcf, model, options, rollout

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import mjx_fig7_8_pendulum as fig8  # noqa: E402
import mjx_fig7_all as everything  # noqa: E402
import mjx_fig7_common as common  # noqa: E402

MASS, LENGTH = 0.2, 0.1


@pytest.fixture(scope="module", params=["nao", "hrp4"])
def carried(request):
    """(name, MjModel with the pendulum, MjModel without)."""
    name = request.param
    return (name, mujoco.MjModel.from_xml_string(mjcf.mjcf(name, carried=(MASS, LENGTH))),
            mujoco.MjModel.from_xml_string(mjcf.mjcf(name)))


def _id(m, kind, name):
    return mujoco.mj_name2id(m, kind, name)


def test_the_pendulum_adds_its_mass_and_two_passive_hinges_after_the_robots_joints(carried):
    name, m, bare = carried
    assert model.carries_pendulum(m) and not model.carries_pendulum(bare)
    assert m.body_mass.sum() == pytest.approx(bare.body_mass.sum() + MASS)
    assert (m.nq, m.nv, m.nu) == (bare.nq + 2, bare.nv + 2, bare.nu)  # passive: no actuator
    joints = [_id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in mjcf.PENDULUM_JOINTS]
    assert list(m.jnt_qposadr[joints]) == [bare.nq, bare.nq + 1]
    dofs = m.jnt_dofadr[joints]
    assert np.all(m.dof_armature[dofs] == 0) and np.all(m.dof_damping[dofs] > 0)
    # 5 % of critical for the small swing: c = 2 ζ sqrt(g / L) m L²
    assert m.dof_damping[dofs[0]] == pytest.approx(2 * 0.05 * np.sqrt(9.81 / LENGTH) * MASS * LENGTH ** 2, rel=1e-4)
    body = _id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.PENDULUM_BODY)
    assert m.body_parentid[body] == _id(m, mujoco.mjtObj.mjOBJ_BODY, "right_forearm")
    assert np.all(m.geom_contype[m.geom_bodyid == body] == 0)  # it touches nothing
    # every robot body, site and sensor keeps its id: the rollout's addresses are those of the bare model
    assert body == bare.nbody and m.nsite == bare.nsite and m.nsensordata == bare.nsensordata


def test_the_pendulum_hangs_straight_down_from_the_hand_at_the_held_arm_posture(carried):
    name, m, _ = carried
    d = mujoco.MjData(m)
    d.qpos[3] = 1.0
    d.qpos[7 + 12:7 + 18] = mjcf.arm_posture(name)
    mujoco.mj_kinematics(m, d)
    body = _id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.PENDULUM_BODY)
    hand = d.xpos[_id(m, mujoco.mjtObj.mjOBJ_BODY, "right_forearm")] + d.xmat[
        _id(m, mujoco.mjtObj.mjOBJ_BODY, "right_forearm")].reshape(3, 3) @ [0, 0, -mjcf.spec(name).forearm_length]
    np.testing.assert_allclose(d.xpos[body], hand, atol=1e-9)
    np.testing.assert_allclose(d.xipos[body], hand - [0, 0, LENGTH], atol=1e-6)
    assert d.xpos[body][1] < 0  # the right hand


def test_the_ik_model_of_the_carrying_robot_is_the_robots_own(carried):
    _, m, bare = carried
    a, b = model.leg_geometry(m), model.leg_geometry(bare)
    for f in ("pelvis_mass", "pelvis_com", "link_mass", "hip_offset", "arm_posture"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-12, err_msg=f)
    assert model.sensor_layout(m) == model.sensor_layout(bare)


@pytest.mark.parametrize("changes, match", [
    ({"pendulum_mass": -0.2}, r"mjx.pendulum_mass = -0.2: must be >= 0"),
    ({"pendulum_length": 0.0}, r"mjx.pendulum_length = 0.0: must be > 0"),
    ({"pendulum_length": -0.1}, r"mjx.pendulum_length = -0.1: must be > 0"),
])
def test_bad_pendulum_options_are_clear_errors(changes, match):
    with pytest.raises(ConfigError, match=match):
        options.from_dict(changes)


@pytest.mark.parametrize("mass, length", [(0.0, 0.1), (-1.0, 0.1), (0.2, 0.0), (0.2, float("nan"))])
def test_the_generator_refuses_a_pendulum_it_cannot_build(mass, length):
    with pytest.raises(ValueError, match="pendulum (mass|length)"):
        mjcf.mjcf("nao", carried=(mass, length))


def test_a_rollout_refuses_a_robot_that_does_not_carry_the_options_pendulum():
    jax.config.update("jax_enable_x64", True)
    cfg, opts = options.load(common.CONFIG)
    with_pendulum = options.from_dict({"pendulum_mass": MASS, "pendulum_length": LENGTH}, base=opts)
    rb = rollout.robot_for(cfg, with_pendulum)
    assert rb.carried == (MASS, LENGTH) and rb.bare is not None and rb.ids.pendulum == rb.bare.nbody
    assert rollout.robot_for(cfg, opts) is rollout.robot("nao")
    with pytest.raises(ValueError, match="robot carries no pendulum; build it with rollout.robot_for"):
        rollout.rollout(rollout.robot("nao"), cfg, with_pendulum, steps=1)
    with pytest.raises(ValueError, match=r"robot carries \(0.2, 0.1\)"):
        rollout.rollout(rb, cfg, opts, steps=1)
    other = options.from_dict({"pendulum_length": 0.2}, base=with_pendulum)
    with pytest.raises(ValueError, match="robot carries"):
        rollout.rollout(rb, cfg, other, steps=1)


def test_fig7_8_runs_the_observer_on_the_carrying_model_in_its_own_programs():
    runs = fig8.instances()
    assert {i.name for i in runs} == {f"pendulum_{n}/{fb}" for n in ("observer", "observer_slow", "nominal", "0kg_observer",
                                                                    "0kg_observer_slow") for fb in common.FEEDBACK}
    keys = {common.program_key(i) for i in runs}
    # the controls without the pendulum run in the plain observer program (Figs 7.6, 7.7's in mjx_fig7_all.py)
    assert keys == {"observer+pendulum(0.2 kg, 0.1 m)", "known+pendulum(0.2 kg, 0.1 m)", "observer"}
    assert everything.figure("7.8") is fig8
    reduced = everything.instances(reduced=True, figures=(fig8,))
    assert [i.name for i in reduced] == [f"pendulum_{n}/{common.VERDICT}" for n in ("observer", "observer_slow",
                                                                                  "0kg_observer", "0kg_observer_slow")]
    assert fig8.verdict({f"pendulum_observer/{common.VERDICT}": {"survived": True}}) == []


def test_robot_for_builds_the_world_of_stairs_with_or_without_a_pendulum():
    from ismpc_jax.terrain_walk import world_from_config

    jax.config.update("jax_enable_x64", True)
    cfg, opts = options.load(Path(__file__).resolve().parents[1] / "configs" / "mjx_hrp4_stairs.toml")
    assert cfg.terrain.enabled
    boxes = world_from_config(cfg).boxes
    assert rollout.robot_for(cfg, opts) is rollout.scene_robot(cfg.robot.name, boxes)
    rb = rollout.robot_for(cfg, options.from_dict({"pendulum_mass": 0.3}, base=opts))
    assert rb.carried == (0.3, 0.1) and rb.model.ngeom == rb.bare.ngeom + 2  # the boxes in both, the rod and bob
    assert rb.bare.ngeom == rollout.scene_robot(cfg.robot.name, boxes).model.ngeom


def test_the_diagnosis_reads_the_figures_npz_and_recovers_a_lips_w(tmp_path):
    """experiments/mjx_fig7_8_diagnose.py: its loader inverts common.save, and on an exact LIP trajectory with a
    constant w (x_c = x_z − w/η² + a cosh ηt) the w that the measured state implies is that w."""
    import mjx_fig7_8_diagnose as diagnose

    eta2, w, x_z, a = 9.81 / 0.33, (0.3, -0.15), (0.01, -0.02), 1e-3
    t = np.arange(0.0, 0.5, 0.01)
    eta = np.sqrt(eta2)
    state = np.zeros((len(t), 2, 3))
    for i in range(2):
        state[:, i] = np.stack([x_z[i] - w[i] / eta2 + a * np.cosh(eta * t), a * eta * np.sinh(eta * t),
                                np.full_like(t, x_z[i])], axis=1)
    run = {"record_time": t, "record_measured_state": state, "record_qpos": np.zeros((len(t), 25)),
           "mpc_failed_time": np.asarray(-1.0), "config": "x = 1\n"}
    common.save(tmp_path, "fig", {"pendulum_0kg_observer_slow/com": run, "pendulum_observer/open": run}, "text")
    runs = diagnose.load(tmp_path / "fig.npz")
    assert set(runs) == {"pendulum_0kg_observer_slow/com", "pendulum_observer/open"}
    np.testing.assert_array_equal(runs["pendulum_observer/open"]["record_measured_state"], state)
    implied = diagnose.implied_w(runs["pendulum_observer/open"], eta2)
    np.testing.assert_allclose(implied[1:-1], np.broadcast_to(w, implied[1:-1].shape), atol=2e-3)
    assert not diagnose.carries_pendulum(run)
    assert diagnose.carries_pendulum({"record_qpos": np.zeros((1, 27))})
