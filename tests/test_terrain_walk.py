"""Plan, then walk (Ch. 8): a reduced stairs world planned by Algorithm 1, checked, walked by the 3-D IS-MPC."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, ismpc
from ismpc_jax.config import ConfigError
from ismpc_jax.terrain_scenarios import Scenario
from ismpc_jax.terrain_walk import WalkStatus, plan_then_walk, walk_margins, world_from_config
from terrain_helpers import COM_HEIGHT
import terrain_helpers

RISE = 0.06  # one step up onto a tread, then down again (a stair of Fig. 8.4's staircase)
TOML = terrain_helpers.TOML + "max_iterations = 400\n"  # i_max 400: the fixed keys below plan in far fewer

HALF_WIDTH = 0.6
WORLD = Scenario("one stair", np.array([[0.6, -HALF_WIDTH, 1.2, HALF_WIDTH, RISE]]), np.array([-0.4, -HALF_WIDTH]),
                 np.array([2.8, 2 * HALF_WIDTH]), np.array([[0.0, 0.09, 0.0, 0.0], [0.0, -0.09, 0.0, 0.0]]),
                 np.array([2.0, 0.0]))


@pytest.fixture(scope="module")
def cfg():
    return config.loads(TOML)


def _check_walk(cfg, walk, atol):
    """Feasible throughout, the ZMP inside (8.1), the CoM height following the patches; returns the CoM (K, 3)."""
    assert walk.status == WalkStatus.WALKED and walk.problems == []
    z_steps = walk.plan.footsteps[: int(walk.plan.count), 2]
    assert np.isclose(z_steps, RISE).any()  # the plan does step onto the stair
    out = walk.records.output
    assert not np.any(np.asarray(out.failed))
    assert set(np.unique(np.asarray(out.status)).tolist()) == {int(ismpc.qp.Status.SOLVED)}
    zmp, com = np.asarray(out.zmp, float), np.asarray(out.com, float)
    z_box, half = np.asarray(walk.records.height_center, float), np.asarray(walk.records.half_size, float)
    # (8.1): x, y in the reduced box in the support frame, z within d_zz/2 of the box's z_f
    c, s = np.cos(np.asarray(out.box_angle)), np.sin(np.asarray(out.box_angle))
    rel = zmp[:, :2] - np.asarray(out.box_center)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)
    assert np.all(np.abs(local) <= half + atol)
    assert np.all(np.abs(zmp[:, 2] - z_box) <= cfg.terrain.vertical_zmp_box / 2 + atol)
    # the CoM height follows the patches: z_f + g/η² within 25 mm throughout (measured 20.8 mm, where the
    # anticipative tail moves the CoM towards the next level ahead of the box), it climbs, and it is back at g/η²
    # within 3 mm at rest over the last footsteps
    assert np.all(np.abs(com[:, 2] - z_box - COM_HEIGHT) < 0.025)
    assert com[:, 2].max() > COM_HEIGHT + 0.6 * RISE
    assert np.all(np.abs(com[-5:, 2] - COM_HEIGHT) < 3e-3)
    margins = walk_margins(walk.config, walk.records)
    assert margins["zmp_xy"] == pytest.approx(float(np.max(np.abs(local) - half)), abs=1e-9)
    assert margins["zmp_z"] <= atol
    assert margins["com_height"] == pytest.approx(float(np.max(np.abs(com[:, 2] - z_box - COM_HEIGHT))), abs=1e-9)
    return com


@pytest.mark.parametrize("seed", [0, 2])
def test_a_planned_stair_is_walked_up_and_down(cfg, seed):
    walk = plan_then_walk(cfg, WORLD, jax.random.key(seed))
    assert walk.config.gait.first_support == ("left" if walk.plan.is_left[1] else "right")
    np.testing.assert_array_equal(np.asarray(walk.config.terrain.footstep_heights),
                                  walk.plan.footsteps[: int(walk.plan.count), 2])
    _check_walk(cfg, walk, 1e-3)


def test_float32_plan_then_walk(cfg):
    walk = plan_then_walk(cfg, WORLD, jax.random.key(0), dtype=jnp.float32)
    assert walk.records.output.com.dtype == jnp.float32
    _check_walk(cfg, walk, 2e-3)


def test_unreachable_goal_and_bad_input_are_statuses_and_clear_errors(cfg):
    short = config.override(cfg, {"terrain.max_iterations": 3})
    walk = plan_then_walk(short, WORLD, jax.random.key(0))
    assert walk.status == WalkStatus.NO_PLAN and walk.records is None and not bool(walk.plan.success)
    with pytest.raises(ValueError, match=r"start\[0\] \(left foot\).*must lie on the map"):
        plan_then_walk(cfg, WORLD, jax.random.key(0), start=np.array([[-1.0, 0.09, 0, 0], [0.0, -0.09, 0, 0]]))
    with pytest.raises(ConfigError, match="terrain.enabled = false"):
        plan_then_walk(config.override(cfg, {"terrain.enabled": False}), WORLD, jax.random.key(0))
    with pytest.raises(ConfigError, match="gait.timing = 'rule'"):
        plan_then_walk(config.override(cfg, {"gait.timing": "rule"}), WORLD, jax.random.key(0))


PLANNED = TOML + """world = ""
boxes = [[0.6, -0.6, 1.2, 0.6, 0.06]]
map_origin = [-0.4, -0.6]
map_size = [2.8, 1.2]
start = [[0.0, 0.09, 0.0, 0.0], [0.0, -0.09, 0.0, 0.0]]
goal = [2.0, 0.0]
[footsteps]
mode = "planned"
"""


def test_planned_mode_config_is_validated_before_tracing():
    cfg = config.loads(PLANNED)
    world = world_from_config(cfg)
    for name in ("boxes", "origin", "size", "start", "goal"):
        np.testing.assert_array_equal(getattr(world, name), getattr(WORLD, name))
    again = config.loads(config.to_toml(cfg))  # `ismpc walk` writes the resolved config
    np.testing.assert_array_equal(np.asarray(again.terrain.boxes), np.asarray(cfg.terrain.boxes))
    assert world_from_config(config.loads(TOML + 'world = "stairs"\n')).name == "stairs"
    with pytest.raises(ConfigError, match="footsteps.mode = 'planned': needs terrain.enabled = true"):
        config.loads(PLANNED.replace("enabled = true", "enabled = false"))
    with pytest.raises(ConfigError, match=r"terrain\.boxes\[1\] = \[1\.0, 0\.0, 0\.5.*x_max > x_min"):
        config.loads(PLANNED.replace("boxes = [[0.6, -0.6, 1.2, 0.6, 0.06]]",
                                     "boxes = [[0.0, 0.0, 1.0, 1.0, 0.1], [1.0, 0.0, 0.5, 1.0, 0.1]]"))
    with pytest.raises(ConfigError, match=r"terrain\.boxes = .*must be a list of rows"):
        config.loads(PLANNED.replace("boxes = [[0.6, -0.6, 1.2, 0.6, 0.06]]", "boxes = [[0.6, -0.6, 1.2, 0.6]]"))
    with pytest.raises(ConfigError, match=r"terrain\.start\[1\] \(right foot\) = \[0\.0, -0\.9.*must lie on the map"):
        world_from_config(config.loads(PLANNED.replace("[0.0, -0.09, 0.0, 0.0]]", "[0.0, -0.9, 0.0, 0.0]]")))
    with pytest.raises(ConfigError, match=r"terrain\.start = \[\]"):
        world_from_config(config.loads(PLANNED.replace("start = [[0.0, 0.09, 0.0, 0.0], [0.0, -0.09, 0.0, 0.0]]\n", "")))
    with pytest.raises(ConfigError, match="footsteps.mode = 'planned': the closed loop walks given footsteps"):
        ismpc.prepare(config.cast(cfg))


def test_ismpc_walk_plans_then_walks_a_planned_config(tmp_path, capsys):
    from ismpc_jax import cli

    path = tmp_path / "one_stair.toml"
    path.write_text(PLANNED)
    assert cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "R1–R3 checked; walking them" in printed and "feasible throughout" in printed
    for name in ("walk.npz", "config.toml", "top_view.png", "time_series.png"):
        assert (tmp_path / "out" / name).is_file()
    walked = config.load(tmp_path / "out" / "config.toml")
    assert walked.footsteps.mode == "given" and np.isclose(np.asarray(walked.terrain.footstep_heights), RISE).any()
    path.write_text(PLANNED.replace("max_iterations = 400", "max_iterations = 3"))
    assert cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "none")]) == 1
    assert "no footstep plan reached the goal" in capsys.readouterr().out
    path.write_text(PLANNED.replace("[0.0, 0.09, 0.0, 0.0], [0.0", "[-2.0, 0.09, 0.0, 0.0], [0.0"))
    assert cli.main(["walk", "--config", str(path), "--out", str(tmp_path / "off")]) == 2
    assert "terrain.start[0] (left foot) = [-2.0" in capsys.readouterr().err
