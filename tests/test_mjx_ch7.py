"""Ch. 7's MJX figures (experiments/mjx_fig7_*.py) at reduced size: one compiled run per program, shared by the checks.

The figures' own instances (thesis forces scaled to the 5.3 kg model, thesis r values, feedback gain 0.1) with the
walk shortened to 2.5 s and the push and forces from 0.5 s (experiments/mjx_fig7_all.py --reduced): the ``known``
program (the nominal and restricted runs of Figs 7.4, 7.5, the nominal runs of 7.6, 7.7) and the ``observer``
program (also Fig. 7.8's controls without the pendulum), each compiled once, and Fig. 7.8's observer program on the
model carrying the pendulum.
"""

import os
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from ismpc_jax.config import ConfigError
from ismpc_jax.sim import options

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_5_slope as fig5  # noqa: E402
import mjx_fig7_6_observer_constant as fig6  # noqa: E402
import mjx_fig7_7_observer_varying as fig7  # noqa: E402
import mjx_fig7_8_pendulum as fig8  # noqa: E402
import mjx_fig7_all as everything  # noqa: E402
import mjx_fig7_common as common  # noqa: E402


# The fixture compiled two MJX programs and ran 16 rollouts in 432 s of one CI worker (fresh clone, 2 cores,
# 2026-12-21), a third of the whole suite's budget; Fig. 7.8 adds a third program (its pendulum model: 472 s on the
# loaded 2-core CPU, alone). Opt-in, as tests/test_tune_physics.py: ISMPC_MJX_FIGURES=1.
# Fig. 7.4's verdict runs alone (three instances, one program: 84 s on an idle core) are in the default tier, the
# CI check of its REPRODUCED label (docs/testing.md#tiers).
figures = pytest.mark.skipif(not os.environ.get("ISMPC_MJX_FIGURES"),
                             reason="Ch. 7 MJX figures at reduced size (three MJX compiles, ~12 min estimated): set ISMPC_MJX_FIGURES=1")


@pytest.fixture(scope="module")
def runs():
    jax.config.update("jax_enable_x64", True)
    out, walls = common.run(everything.instances(reduced=True), duration=everything.REDUCED_DURATION)
    # two compiled programs for Figs 7.4–7.7 (and Fig. 7.8's controls), a third on the model carrying the pendulum
    assert set(walls) == {"known", "observer", "observer+pendulum(0.2 kg, 0.1 m)"}
    return out


def test_the_mjx_known_scheme_refuses_a_midrange_it_cannot_form():
    cfg, opts = options.load(common.CONFIG)
    with pytest.raises(ConfigError, match="midrange"):
        options.override(cfg, opts, {"robust.compensation": "known", "disturbance.seen": "midrange"})


def _failed_at(d):
    return float(d["mpc_failed_time"]) if bool(d["mpc_failed"]) else None


# Each test asserts the documented measured outcome (experiments/results/mjx_ch7/summary.md), so that a change that
# reproduces a figure (or breaks one further) shows here. configs/mjx_nao_ch7.toml has the swing-sole correction on
# (docs/deviations.md#mjx-ch7-swing). Measured with it on (experiments/mjx_fig7_swing.py): Fig. 7.4's two runs (these
# instances) and the observer's failure at 0.59 s (undisturbed, the forces from 1 s, and with the pendulum; these
# instances' forces start at 0.5 s, 90 ms before it, at a tenth of their size). Fig. 7.5's three runs with it on
# (mjx_fig7_all.py --reduced --figures 7.5; off and on alike): all survive. The nominal runs of 7.6/7.7 and Fig. 7.8's
# slow-pole variant were measured with it off, not yet with it on.
@pytest.fixture(scope="module")
def push_runs():
    jax.config.update("jax_enable_x64", True)
    out, walls = common.run(everything.instances(reduced=True, verdict_only=True, figures=(everything.figure("7.4"),)),
                            duration=everything.REDUCED_DURATION)
    assert set(walls) == {"known"}
    return out


def test_fig7_4_reduced_verdict_in_the_default_tier(push_runs):
    """Fig. 7.4's verdict runs alone (one MJX program, feedback "com"), reduced: the REPRODUCED claim's CI check."""
    v = common.VERDICT
    nominal, robust = push_runs[f"push_nominal/{v}"], push_runs[f"push_robust/{v}"]
    assert _failed_at(nominal) is not None and _failed_at(nominal) < everything.REDUCED_ONSET + 0.7
    assert common.survived(robust)
    assert fig4.verdict(push_runs) == []


@figures
def test_fig7_4_push_nominal_loses_the_mpc_the_restricted_one_survives(runs):
    v = common.VERDICT
    nominal, robust = runs[f"push_nominal/{v}"], runs[f"push_robust/{v}"]
    assert not bool(nominal["fallen"])
    # nominal: within 0.5 s of the push's onset (measured 0.97 s; 0.98 s without the swing correction); the
    # restriction (r = 0.071) survives the reduced walk (without the correction it lost its MPC at 2.33 s)
    assert _failed_at(nominal) is not None and _failed_at(nominal) < everything.REDUCED_ONSET + 0.7
    assert common.survived(robust)
    assert fig4.verdict(runs) == []


@figures
def test_fig7_5_slope_nominal_survives_the_reduced_walk(runs):
    v = common.VERDICT
    assert all(common.survived(runs[f"slope_{n}/{v}"]) for n in ("nominal", "robust", "thesis_r"))
    failures = fig5.verdict(runs)
    assert len(failures) == 1 and failures[0].startswith(f"slope_nominal/{v} survived")


@figures
def test_fig7_6_7_the_observer_loses_its_mpc_at_the_first_single_support(runs):
    """Poles −20 … −24 turn the measured CoP's jump at the first single support (0.5 s) into a ŵ the QP cannot take."""
    v = common.VERDICT
    for prefix, fig in (("constant", fig6), ("varying", fig7)):
        d = runs[f"{prefix}_observer/{v}"]
        t = _failed_at(d)
        assert t is not None and 0.5 < t < 0.8, (prefix, t)
        k = int(np.searchsorted(d["record_time"], t))
        # ŵ_x at the failure far above the true w = F/m there (the force is still fading in)
        true_w = abs(float(d["record_force"][k - 1, 0])) / common.model_mass()
        w_hat = abs(float(d["record_compensation"][k - 1, 0]))
        assert w_hat > 3 * true_w and w_hat > 0.2, (prefix, w_hat, true_w)
        assert any(f.startswith(f"{prefix}_observer/{v} MPC failed") for f in fig.verdict(runs))
    # nominal: survives the constant force's 2 s, loses its MPC under the varying one
    assert common.survived(runs[f"constant_nominal/{v}"])
    assert _failed_at(runs[f"varying_nominal/{v}"]) is not None


@figures
def test_fig7_8_the_observer_sees_the_pendulum_then_loses_its_mpc_as_without_it(runs):
    """Before the first single support the pendulum moves ŵ_y by about −0.2 m/s² against the run without it (its w as
    a point force: −0.14, mostly its weight at the right hand); the QP then fails at the time it fails without the
    pendulum: the CoP's jump, not the pendulum."""
    v = common.VERDICT
    d, control = runs[f"pendulum_observer/{v}"], runs[f"pendulum_0kg_observer/{v}"]
    t = _failed_at(d)
    assert t is not None and 0.5 < t < 0.8, t
    assert _failed_at(control) is not None and abs(_failed_at(control) - t) < 0.05, (_failed_at(control), t)
    before = (d["record_time"] < 0.5) & (d["record_time"] > 0.2)
    motion = fig8.pendulum_motion(d)
    w = motion["w"][(motion["time"] < 0.5) & (motion["time"] > 0.2)].mean(axis=0)
    shift = d["record_compensation"][before].mean(axis=0) - control["record_compensation"][before].mean(axis=0)
    # measured: w_y −0.14, the shift −0.22 (the run's dynamics differ from the control's: summary.md's reasons)
    assert -0.2 < w[1] < -0.1 and 1.0 < shift[1] / w[1] < 2.0, (shift, w)
    assert np.degrees(motion["angle"][d["record_valid"].astype(bool)].max()) < 20  # a swing, not a spin
    assert fig8.verdict(runs) == [f"pendulum_observer/{v} {common.outcome(d)}"]


@figures
def test_fig7_8_the_slow_pole_variant_holds_longer_and_loses_to_the_pendulum_only(runs):
    """The VARIANT (poles −2 … −3.5, −20; not the thesis's): without the pendulum it survives the reduced walk, with it
    it tracks the pendulum's w and keeps its MPC far past the thesis-setting observer's 0.59 s (measured: 2.44 s)."""
    v = common.VERDICT
    control = runs[f"pendulum_0kg_observer_slow/{v}"]
    assert common.survived(control)
    slow = runs[f"pendulum_observer_slow/{v}"]
    assert not bool(slow["fallen"])
    assert _failed_at(slow) is None or _failed_at(slow) > 2.0, _failed_at(slow)
    motion = fig8.pendulum_motion(slow)
    late = (slow["record_time"] > 1.0) & (slow["record_time"] < 2.0)
    w = motion["w"][(motion["time"] > 1.0) & (motion["time"] < 2.0)].mean(axis=0)
    # measured over 1–2 s: ŵ_y −0.20 with the pendulum, −0.000 without; its w as a point force −0.14 (the measured
    # state implies −0.145: the slow observer's estimate is biased by 0.05, experiments/results/mjx_ch7/summary.md)
    assert abs(control["record_compensation"][late].mean(axis=0)[1]) < 0.03
    assert 1.0 < slow["record_compensation"][late].mean(axis=0)[1] / w[1] < 2.0


def test_the_swing_comparison_differs_only_in_the_swing_options():
    """experiments/mjx_fig7_swing.py: each 'on' run is its 'off' run with the swing-sole correction 1 / 0.5."""
    import mjx_fig7_swing as swing

    runs = {i.name: i for i in swing.instances(common.force_scale(), swing.SCENARIOS, swing.SCENARIOS)}
    assert len(runs) == 2 * len(swing.SCENARIOS)
    for scenario in swing.SCENARIOS:
        off, on = runs[f"off_{scenario}/{common.VERDICT}"], runs[f"on_{scenario}/{common.VERDICT}"]
        assert (off.program, off.config) == (on.program, on.config)
        assert {k: v for k, v in off.mjx.items() if not k.startswith("swing_")} == \
            {k: v for k, v in on.mjx.items() if not k.startswith("swing_")}
        assert (off.mjx["swing_attitude_feedback"], on.mjx["swing_attitude_feedback"]) == (0.0, 1.0)
        assert (off.mjx["swing_position_feedback"], on.mjx["swing_position_feedback"]) == (0.0, 0.5)


def test_the_point_mass_zmp_of_a_still_posture_is_the_com():
    """experiments/mjx_fig7_swing.point_mass_zmp: with no accelerations the ZMP is the CoM's x, no body's excess."""
    import mujoco
    import mjx_fig7_swing as swing

    from ismpc_jax.sim import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf.mjcf("nao"))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    com_x = float((m.body_mass * d.xipos[:, 0]).sum() / m.body_mass.sum())
    record = {"record_qpos": np.tile(m.qpos0, (5, 1)), "record_time": np.arange(5) * 0.01}
    pm = swing.point_mass_zmp(record)
    assert np.allclose(pm["zmp"], com_x, atol=1e-12) and np.allclose(pm["excess"], 0.0, atol=1e-12)
    assert np.allclose(pm["com_accel"], 0.0)
