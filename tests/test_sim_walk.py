"""IS-MPC + IK + MJX rollouts of the NAO-like model (configs/mjx_nao_walk.toml, 3 s, float64).

Two compiled functions, shared with test_sim_realize.py (tests/mjx_walks.py; MJX compile dominates): the
single-instance rollout, shared by the walk and the push, and its vmap over the instances of mjx_walks.BATCH.
The static option feedback = "com" at gain 0 is the open loop of the config's feedback = "none".
"""

import jax
import mjx_walks
import numpy as np
import pytest

from ismpc_jax.qp.problem import Status
from ismpc_jax.sim import options, rollout

PUSH_START = mjx_walks.PUSH_START


@pytest.fixture(scope="module")
def setup():
    rb, cfg, opts, _ = mjx_walks.setup()
    return rb, cfg, opts


@pytest.fixture(scope="module")
def walk():
    return mjx_walks.single("walk")


@pytest.fixture(scope="module")
def pushed():
    # 40 N for 0.15 s on a 5.3 kg robot: 6 N s, a 1.1 m/s change of the CoM velocity, sideways (on a 0.02 slope)
    return mjx_walks.single("pushed")


def test_short_walk_does_not_fall_and_its_zmp_stays_in_the_support_polygon(setup, walk):
    _, cfg, _ = setup
    s, r = walk.summary, walk.record
    assert not bool(s.fallen) and float(s.fall_time) == -1.0
    assert not bool(s.mpc_failed) and np.all(np.asarray(r.mpc_status) == Status.SOLVED)
    assert float(s.measured_fraction) == 1.0 and float(s.ik_unreachable_fraction) == 0.0
    assert float(s.zmp_inside_fraction) >= ZMP_INSIDE
    # it walked (0.15 m/s after the 0.5 s initial double support, starting from rest), following p_c*
    assert float(s.final_com[0]) > 0.5 * 0.15 * (cfg.simulation.duration - 0.5)
    np.testing.assert_allclose(s.final_com[:2], np.asarray(r.com_reference)[-1, :2], atol=0.01)
    assert float(s.com_error_rms) < 0.01
    assert float(s.zmp_error_ss_rms) < ZMP_ERROR_RMS and float(s.zmp_error_ds_rms) < ZMP_ERROR_RMS
    # both phases occur, with loaded soles as planned: SS has one loaded foot
    ds = np.asarray(r.double_support)
    assert 0.2 < ds.mean() < 0.8
    loaded = (np.asarray(r.foot_force) > 1.0).sum(axis=1)
    assert np.mean(loaded[~ds] == 1) > 0.8
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(walk))


def test_the_record_holds_the_state_the_mpc_solved_from_and_the_measured_one(walk):
    r = walk.record
    mpc, measured = np.asarray(r.mpc_state), np.asarray(r.measured_state)
    assert mpc.shape == measured.shape == (300, 2, 3)
    # open loop: p_c*(t_k) starts from the MPC's own state; at t_0 the measurement is that state
    np.testing.assert_allclose(np.asarray(r.com_reference)[:, :2], mpc[:, :, 0], atol=1e-12)
    np.testing.assert_array_equal(measured[0], mpc[0])
    # the measured CoM is the sensor CoM at t_k (one timestep old, moved on by its velocity)
    np.testing.assert_allclose(measured[1:, :, 0], np.asarray(r.com)[1:, :2], atol=5e-4)
    np.testing.assert_allclose(measured[1:, :, 1], np.asarray(r.com_velocity)[1:, :2], atol=0.05)


def test_a_strong_push_makes_it_fall_and_the_fall_is_detected(pushed):
    s, r = pushed.summary, pushed.record
    assert bool(s.fallen) and not bool(s.survived)
    t_fall = float(s.fall_time)
    assert PUSH_START < t_fall < PUSH_START + 1.0
    # nothing is NaN; measurements stop at the fall, the physics is frozen one period later
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(pushed))
    t, valid = np.asarray(r.time), np.asarray(r.valid)
    assert np.all(valid[t < t_fall - 0.011]) and not np.any(valid[t > t_fall])
    assert float(s.measured_fraction) < 1.0
    qpos = np.asarray(r.qpos)[t > t_fall + 0.02]
    np.testing.assert_array_equal(qpos, np.broadcast_to(qpos[0], qpos.shape))
    # the MPC of a fallen instance skips its QPs
    assert np.all(np.asarray(r.mpc_status)[t > t_fall + 0.02] == Status.SKIPPED)
    # and the fall is real: the torso tilted past the threshold or dropped
    assert np.max(np.asarray(r.tilt)) > 0.3 or np.min(np.asarray(r.pelvis_height)) < 0.2


def test_vmap_over_pushes_and_slopes_equals_running_them_one_by_one(walk, pushed):
    batched = mjx_walks.batch()
    for name, one in (("walk", walk), ("pushed", pushed)):  # the pushed instance is also on a gravity slope
        k = mjx_walks.index(name)
        b = jax.tree.map(lambda x: np.asarray(x)[k], batched)
        # the same program: equal to rounding (measured: qpos within 4e-15 after 3 s; the rollout starts the
        # soles 0.1 mm deep, since contact activation at exactly zero depth is decided by rounding)
        for field in one.summary.__dataclass_fields__:
            np.testing.assert_allclose(getattr(b.summary, field), np.asarray(getattr(one.summary, field)),
                                       rtol=1e-9, atol=1e-12, err_msg=f"{name}: summary.{field}")
        for field in one.record.__dataclass_fields__:
            np.testing.assert_allclose(getattr(b.record, field), np.asarray(getattr(one.record, field)),
                                       rtol=1e-9, atol=1e-11, err_msg=f"{name}: record.{field}")
    fallen = np.asarray(batched.summary.fallen)
    assert not fallen[mjx_walks.index("walk")] and fallen[mjx_walks.index("pushed")]


def test_the_single_instance_rollout_compiled_once(setup, walk, pushed):
    # walk and push, and other traced options (traced only: lower() would trace again on a static change)
    rb, cfg, opts = setup
    changed = options.from_dict(dict(push_force=1.0, slope=0.01, mass_scale=1.05, kp_scale=0.9, com_height_error=0.005,
                                     feedback_gain=0.3), base=opts)
    mjx_walks.SINGLE.lower(rb, cfg, changed)
    assert len(mjx_walks.TRACES) == 1


def test_rollout_rejects_a_batch(setup):
    rb, cfg, opts = setup
    with pytest.raises(ValueError, match="vmap"):
        rollout.rollout(rb, cfg, options.stack([opts, opts]), steps=1)


ZMP_INSIDE = 0.9
ZMP_ERROR_RMS = 0.06


def test_plots_of_a_rollout(setup, walk, pushed, tmp_path):
    from ismpc_jax.sim import plots

    _, cfg, _ = setup
    for name, result in (("walk", walk), ("pushed", pushed)):
        arrays = rollout.to_numpy(result)
        assert arrays["record_qpos"].shape == (300, 25) and arrays["fallen"].shape == ()
        assert arrays["record_ideal_zmp"].shape == (300, 3) and arrays["status"].dtype == np.int32
        top = plots.top_view(arrays, float(cfg.robot.foot_length), float(cfg.robot.foot_width), title=name)
        assert plots.save(top, tmp_path / f"{name}_top.png").stat().st_size > 1000
        assert plots.save(plots.time_series(arrays), tmp_path / f"{name}_ts.png").stat().st_size > 1000
        assert "zmp_inside_fraction" in plots.summary_text({k: v for k, v in arrays.items() if not k.startswith("record_")})


@pytest.mark.parametrize("core, mjx_", [
    ({"robust.compensation": "known"}, {"push_force": 3.0}),  # the true w = F/m (+ g sin slope) goes to (7.3)
    ({}, {"slope_mode": "floor", "slope": 0.05}),
    ({}, {"feedback": "com_zmp", "feedback_gain": 0.5, "record": False}),
])
def test_other_static_options_trace(setup, core, mjx_):
    """Every static branch traces to the same output structure (eval_shape: no compile, no run)."""
    from ismpc_jax import config

    rb, cfg, opts = setup
    cfg = config.override(cfg, core) if core else cfg
    out = jax.eval_shape(lambda c, o: rollout.rollout(rb, c, o, steps=2), cfg, options.from_dict(mjx_, base=opts))
    assert out.summary.fallen.shape == () and out.summary.final_com.shape == (3,)
    assert (out.record is None) == (mjx_.get("record") is False)
