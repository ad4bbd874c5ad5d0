"""`ismpc plan --config C --out D`: the plan, its tree and the views of a [terrain] world; exit codes."""

import numpy as np

from ismpc_jax import cli, config
from ismpc_jax.planner import PlannerStatus
from ismpc_jax.planner.checker import check_plan
import terrain_helpers

ONE_STAIR = terrain_helpers.TOML + """max_iterations = 400
boxes = [[0.6, -0.6, 1.2, 0.6, 0.06]]
map_origin = [-0.4, -0.6]
map_size = [2.8, 1.2]
start = [[0.0, 0.09, 0.0, 0.0], [0.0, -0.09, 0.0, 0.0]]
goal = [2.0, 0.0]
"""


def test_plan_writes_the_plan_tree_and_views(tmp_path, capsys):
    path = tmp_path / "one_stair.toml"
    path.write_text(ONE_STAIR)
    out = tmp_path / "out"
    assert cli.main(["plan", "--config", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "planner SOLVED" in printed and "R1–R3 by the independent checker: met" in printed
    for name in ("plan.npz", "config.toml", "top_view.png", "side_view.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    data = np.load(out / "plan.npz")
    n = int(data["count"])
    assert bool(data["success"]) and int(data["status"]) == PlannerStatus.SOLVED and data["problems"].size == 0
    assert data["footsteps"].shape == (n, 4) and data["apex"].shape == (n,) and n >= 3
    assert np.isclose(data["footsteps"][:, 2], 0.06).any()
    size = int(data["tree_size"])
    assert data["tree_support"].shape == (size, 4) and data["tree_parent"][0] == -1 and size > n - 2
    # the written plan passes the independent checker, and the goal disc holds the last feet's midpoint
    assert check_plan(data["boxes"], data["footsteps"], data["apex"], n, 0.22, 0.12, 0.08, data["origin"],
                      data["size"]) == []
    assert np.linalg.norm(data["footsteps"][-2:, :2].mean(axis=0) - [2.0, 0.0]) <= 0.5
    assert config.load(out / "config.toml").terrain.boxes.shape == (1, 5)


def test_plan_short_of_the_goal_exits_1_with_the_results_written(tmp_path, capsys):
    path = tmp_path / "short.toml"
    path.write_text(ONE_STAIR.replace("max_iterations = 400", "max_iterations = 3"))
    out = tmp_path / "out"
    assert cli.main(["plan", "--config", str(path), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    data = np.load(out / "plan.npz")
    # 3 iterations fill a tree of capacity i_max + 1 = 4 when each one adds a vertex: TREE_FULL, else MAX_ITER
    assert not bool(data["success"]) and int(data["status"]) in (PlannerStatus.MAX_ITER, PlannerStatus.TREE_FULL)
    assert f"planner {PlannerStatus(int(data['status'])).name} after 3 iterations" in printed
    assert (out / "top_view.png").is_file() and (out / "side_view.png").is_file()


def test_plan_start_off_the_map_and_bad_boxes_exit_2(tmp_path, capsys):
    path = tmp_path / "off.toml"
    path.write_text(ONE_STAIR.replace("[0.0, -0.09, 0.0, 0.0]]", "[0.0, -0.09, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]"))
    assert cli.main(["plan", "--config", str(path), "--out", str(tmp_path / "a")]) == 2
    assert "terrain.start" in capsys.readouterr().err
    path.write_text(ONE_STAIR.replace("goal = [2.0, 0.0]", "").replace("[0.0, 0.09, 0.0, 0.0], [0.0",
                                                                       "[0.0, 0.09, 0.0, 0.0], [9.0"))
    assert cli.main(["plan", "--config", str(path), "--out", str(tmp_path / "b")]) == 2
    assert "terrain.start[1] (right foot) = [9.0" in capsys.readouterr().err
    path.write_text(ONE_STAIR.replace("[0.6, -0.6, 1.2, 0.6, 0.06]", "[0.6, 0.6, 1.2, -0.6, 0.06]"))
    assert cli.main(["plan", "--config", str(path), "--out", str(tmp_path / "c")]) == 2
    assert "terrain.boxes[0] = [0.6, 0.6, 1.2, -0.6, 0.06]: must have x_max > x_min and y_max > y_min" in \
        capsys.readouterr().err
