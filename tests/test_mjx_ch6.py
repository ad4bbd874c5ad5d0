"""Ch. 6 in MJX (issue 13, Figs 6.4-6.6) at reduced size: the checks of experiments/_mjx_ch6.py, and one short MJX
walk-to of the NAO-like model (automatic footstep placement with orientations, the thesis's set nao-walkto).

The full-size runs are experiments/mjx_fig6_4_straight.py, mjx_fig6_5_cusp.py and mjx_fig6_6_walkto.py.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import _mjx_ch6  # noqa: E402
import mjx_fig6_6_walkto  # noqa: E402

DURATION = 1.5  # [s]: the 0.6 s initial double support and three 0.3 s steps


class _Args:
    set = ["mjx.ideal_zmp=false"]  # the checks need no tracking / model error split: a smaller program
    duration = DURATION


@pytest.fixture(scope="module")
def walkto():
    cfg, opts, thesis = _mjx_ch6.load("mjx_nao_walkto.toml", "nao_walkto.toml", _Args)
    flat, _ = _mjx_ch6.run(cfg, opts)
    return cfg, thesis, flat, opts


def test_the_mjx_configs_keep_every_thesis_parameter():
    for mjx_config, thesis_config in [("mjx_hrp4_afp.toml", "hrp4_afp.toml"), ("mjx_hrp4_afp_cusp.toml", "hrp4_afp_cusp.toml"),
                                      ("mjx_nao_walkto.toml", "nao_walkto.toml")]:
        class Full:
            set, duration = None, None

        cfg, opts, thesis = _mjx_ch6.load(mjx_config, thesis_config, Full)
        assert _mjx_ch6.changed_parameters(cfg, thesis) == []
        assert opts.inner_loop == "feedforward" and cfg.footstep_placement.automatic


def test_the_kinematic_check_finds_a_step_outside_the_box():
    from ismpc_jax.config import preset

    cfg = preset("nao")  # d_k 0.1 × 0.05, ℓ 0.1
    sup = np.array([[0.0, 0.0, 0.0], [0.0, 0.05, 0.0], [0.05, -0.05, 0.0], [0.12, 0.05, 0.0]])
    side = np.array([0, 1, -1, 1])
    assert _mjx_ch6.kinematic_excess(sup[:3], side[:3], cfg) == pytest.approx(0.0, abs=1e-12)
    # the last step is 0.07 forward: 0.02 past the box's 0.05 half-length
    assert _mjx_ch6.kinematic_excess(sup, side, cfg) == pytest.approx(0.02, abs=1e-9)
    rotated = sup.copy()
    rotated[3, 2] = 0.5
    assert _mjx_ch6.rotation_max(rotated) == pytest.approx(0.5)


def test_the_short_mjx_walkto_stays_feasible_balanced_and_within_the_kinematic_constraints(walkto):
    cfg, _, flat, _ = walkto
    lines, failures = _mjx_ch6.common_checks(flat, cfg)
    assert failures == [], lines
    assert int(flat["status"]) == 0
    sup, _, _ = _mjx_ch6.supports(flat)
    assert len(sup) >= 4  # the initial double support and at least three chosen footsteps
    assert np.all(np.isfinite(flat["record_com"]))


def test_a_reduced_run_is_never_labelled_reproduced(walkto, capsys, tmp_path):
    cfg, thesis, flat, opts = walkto
    changed = _mjx_ch6.changed_parameters(cfg, thesis)
    assert ("simulation.duration", 20.0, DURATION) in changed
    lines, failures = _mjx_ch6.common_checks(flat, cfg)
    t_goal, closest, _ = mjx_fig6_6_walkto.goal_outcome(flat, cfg.footstep_placement)
    assert t_goal is None and closest > 0.5  # 1.5 s is far too short to reach (1.2, 0.6)
    _mjx_ch6.write(tmp_path, cfg, opts, flat, {"goal_closest_m": closest})
    assert {p.name for p in tmp_path.iterdir()} == {"config.toml", "trajectory.npz", "summary.json"}
    with pytest.raises(SystemExit) as done:
        _mjx_ch6.finish("reduced walk-to", lines, failures, changed)
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "changed: simulation.duration = 1.5 (thesis set 20.0)" in text
    assert "REPRODUCED" not in text.replace("not labelled REPRODUCED", "")
    with pytest.raises(SystemExit) as done:
        _mjx_ch6.finish("reduced walk-to", lines, ["the goal was not reached"], changed)
    assert done.value.code == 1
    assert capsys.readouterr().out.strip().splitlines()[-1] == "NOT REPRODUCED: the goal was not reached"


def test_the_zmp_box_fraction_counts_a_zmp_outside_the_rotated_box():
    # four samples on one support rotated by π/2: box 0.02 × 0.01 half-sizes, so the local x axis is the world's y
    flat = {"record_valid": np.array([1, 1, 1, 0]), "record_double_support": np.array([0, 0, 1, 0]),
            "record_box_center": np.ones((4, 2)), "record_box_angle": np.full(4, np.pi / 2),
            "record_box_half": np.tile([0.02, 0.01], (4, 1)),
            # inside; 0.015 off in world x = local y (outside 0.01); inside in double support; invalid sample
            "record_zmp": np.array([[1.0, 1.019, 0.0], [1.015, 1.0, 0.0], [1.0, 1.0, 0.0], [9.0, 9.0, 0.0]])}
    assert _mjx_ch6.zmp_in_mpc_box(flat) == pytest.approx((2 / 3, 1 / 2))


def test_the_cusp_quarter_turns_count_from_the_first_step():
    # the footsteps turn from the end of the initial double support (one cruise step): the config's switch times
    # must give the robot π/2 at the reversal of v_x and π when ω is zeroed (docs/deviations.md#cusp-quarter-turns)
    import math

    import mjx_fig6_5_cusp
    from ismpc_jax import config

    cfg = config.load(ROOT / "configs" / "hrp4_afp_cusp.toml")
    g, ref = cfg.gait, cfg.reference
    assert float(g.initial_double_support) == 0.0 and g.timing != "fixed"  # the first step: after T̄_s
    first = float(g.cruise_step_duration)
    times, omega = np.asarray(ref.times), np.asarray(ref.omega)
    assert mjx_fig6_5_cusp.reference_turn(times, omega, first, times[1]) == pytest.approx(math.pi / 2)
    assert mjx_fig6_5_cusp.reference_turn(times, omega, first, 1e9) == pytest.approx(math.pi)
    # from t = 0 the reference would turn ω × T̄_s more, a turn the footsteps never take
    assert mjx_fig6_5_cusp.reference_turn(times, omega, 0.0, 1e9) == pytest.approx(math.pi + 0.2 * first)
