"""Smoke tests of the plot functions on a short closed-loop run (NAO preset, 2 s) and on synthetic data."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from ismpc_jax import config, ismpc, plots


@pytest.fixture(scope="module")
def run():
    cfg = config.override(config.preset("nao"), {"simulation.duration": 2.0})
    return cfg, ismpc.to_numpy(ismpc.run(cfg))


def _patches(ax, gid):
    return [p for p in ax.patches if p.get_gid() == gid]


def test_footstep_list_two_initial_feet_then_alternating_steps(run):
    cfg, data = run
    poses, sides = plots.footstep_list(data)
    # 0.5 s initial double support, then T_s = 0.5 s at v = 0.15 m/s (5.1): supports switch at 0.5, 1.0, 1.5 s,
    # so the two initial feet and two new footsteps
    assert poses.shape == (4, 3)
    np.testing.assert_array_equal(sides, [1.0, -1.0, 1.0, -1.0])  # the right foot supports first (nao preset)
    np.testing.assert_allclose(poses[0, 1] - poses[1, 1], float(cfg.gait.coronal_distance), atol=1e-9)
    assert np.all(np.diff(poses[1:, 0]) > 0)  # walking forward


def test_top_view_draws_one_rectangle_per_footstep(run):
    cfg, data = run
    ax = plots.top_view(data, cfg, boxes=True, title="nao")
    feet = _patches(ax, plots.FOOT_GID)
    assert len(feet) == 4
    poses, sides = plots.footstep_list(data)
    for patch, pose, side in zip(feet, poses, sides):
        np.testing.assert_allclose(patch.get_corners().mean(axis=0), pose[:2], atol=1e-9)  # centred on the foot
        assert patch.get_width() == pytest.approx(float(cfg.robot.foot_length))
        assert patch.get_height() == pytest.approx(float(cfg.robot.foot_width))
        expected = plots.COLORS["left"] if side > 0 else plots.COLORS["right"]
        np.testing.assert_allclose(patch.get_edgecolor()[:3], plots._rgba(expected)[:3])
    assert len(_patches(ax, plots.BOX_GID)) >= 3  # initial double-support box and single-support boxes
    colors = {line.get_label(): line.get_color() for line in ax.get_lines()}
    assert colors["ZMP"] == plots.COLORS["zmp"] and colors["CoM"] == plots.COLORS["com"]


def test_rotated_footstep_rectangle_is_centred_and_turned():
    fig, axes = plots.new_figure()
    ax = axes[0, 0]
    (patch,) = plots.draw_footsteps(ax, np.array([[1.0, 2.0, np.pi / 2]]), np.array([1.0]), 0.2, 0.1)
    corners = patch.get_corners()
    np.testing.assert_allclose(corners.mean(axis=0), [1.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(np.ptp(corners, axis=0), [0.1, 0.2], atol=1e-12)  # long side along y


def test_time_series_zmp_within_bounds(run, tmp_path):
    cfg, data = run
    fig = plots.time_series(data, cfg)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    lo, hi = plots.zmp_bounds_xy(data)
    assert np.all(data["zmp"] >= lo - 1e-6) and np.all(data["zmp"] <= hi + 1e-6)
    for ax in fig.axes:
        assert len(ax.get_lines()) == 4  # two bounds, ZMP, CoM
    path = plots.save(fig, tmp_path / "ts.png")
    assert path.stat().st_size > 0


def test_zmp_bounds_of_a_rotated_box_are_its_extent():
    traj = {"box_center": np.array([[0.0, 0.0]]), "box_angle": np.array([np.pi / 2]), "box_half": np.array([[0.1, 0.02]])}
    lo, hi = plots.zmp_bounds_xy(traj)
    np.testing.assert_allclose(hi, [[0.02, 0.1]], atol=1e-12)
    np.testing.assert_allclose(lo, [[-0.02, -0.1]], atol=1e-12)


def test_time_series_marks_a_failure():
    K = 50
    t = 0.01 * np.arange(K)
    traj = {"time": np.where(t > 0.3, 0.3, t), "zmp": np.zeros((K, 2)), "com": np.zeros((K, 3)),
            "box_center": np.zeros((K, 2)), "box_angle": np.zeros(K), "box_half": np.full((K, 2), 0.02),
            "failed_step": np.array(30)}
    fig = plots.time_series(traj)
    ax = fig.axes[0]
    assert len(ax.get_lines()) == 5  # bounds, ZMP, CoM and the failure line
    assert ax.get_xlim()[1] == pytest.approx(0.49)  # the nominal span, not the frozen time
    assert any("infeasible at t = 0.30 s" in text.get_text() for text in ax.texts)


def test_footstep_plan_and_template():
    cfg = config.preset("hrp4")
    poses = np.array([[0.0, 0.09, 0.0], [0.0, -0.09, 0.0], [0.12, 0.09, 0.1]])
    sides = np.array([1.0, -1.0, 1.0])
    template = np.column_stack([np.linspace(0, 0.3, 20), np.zeros(20), np.zeros(20)])
    ax = plots.footstep_plan(poses, sides, cfg, template=template, title="plan")
    assert len(_patches(ax, plots.FOOT_GID)) == 3
    (line,) = ax.get_lines()
    assert line.get_color() == plots.COLORS["template"]


def test_feasibility_styles():
    t = np.linspace(0, 1, 11)
    ax = plots.feasibility(t, -0.02 + 0 * t, 0.02 + 0 * t, -0.016 + 0 * t, 0.016 + 0 * t, 0 * t)
    lines = ax.get_lines()
    assert len(lines) == 5
    assert [line.get_color() for line in lines[:2]] == [plots.COLORS["bounds"]] * 2
    assert [line.get_linestyle() for line in lines[:2]] == ["-", "-"]
    assert [line.get_linestyle() for line in lines[2:4]] == ["--", "--"]
    assert [line.get_color() for line in lines[2:4]] == [plots.COLORS["region"]] * 2


def test_gait_figure_rows(run):
    cfg, data = run
    fig = plots.gait_figure([("a", data), ("b", data)], cfg)
    assert len(fig.axes) == 6
    assert len(_patches(fig.axes[0], plots.FOOT_GID)) == 4
