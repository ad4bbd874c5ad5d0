"""The tree footstep planner (Algorithm 1): R1–R3 by an independent checker, determinism, jit/vmap, statuses."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings as hsettings, strategies as st

from ismpc_jax import config
from ismpc_jax.planner import PlannerSettings, PlannerStatus, plan, swing_trajectory
from ismpc_jax.planner.checker import check_plan
from ismpc_jax.terrain import ElevationMap
from ismpc_jax.terrain_scenarios import ditch_scenario, stairs_scenario
from xla_env import RUN_BOUND

START = np.array([[0.0, 0.09, 0.0, 0.0], [0.0, -0.09, 0.0, 0.0]])
ORIGIN, SIZE = np.array([-0.4, -0.8]), np.array([3.2, 1.6])
GOAL = np.array([2.2, 0.0])
SMALL = PlannerSettings(max_iterations=400, goal_radius=0.4)


def check(boxes, result, s, origin=ORIGIN, size=SIZE):
    return check_plan(boxes, result.footsteps, result.apex, int(result.count), s.foot_length, s.foot_width,
                      s.max_height_step, origin, size)


# run-bound (24 plans of 400 iterations in the random-maps test): LLVM level 2 (RUN_BOUND)
_plan_batch = jax.jit(jax.vmap(lambda emap, key: plan(emap, START, GOAL, SMALL, key), in_axes=(None, 0)),
                      compiler_options=RUN_BOUND)


def _box(draw):
    x0 = draw(st.integers(30, 100)) * 0.02 - 0.4  # in front of the start, clear of the feet
    y0 = draw(st.integers(0, 70)) * 0.02 - 0.8
    dx, dy = draw(st.integers(1, 25)) * 0.02, draw(st.integers(1, 40)) * 0.02
    top = draw(st.sampled_from([-0.1, -0.05, 0.02, 0.04, 0.06, 0.1, 0.3]))
    return [x0, y0, x0 + dx, y0 + dy, top]


@st.composite
def random_boxes(draw):
    return np.array([_box(draw) for _ in range(4)])


@hsettings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_boxes())
def test_every_step_of_every_plan_meets_r1_r3_on_random_maps(boxes):
    emap = ElevationMap.from_boxes(boxes, ORIGIN, SIZE, 0.02)
    result = _plan_batch(emap, jax.random.split(jax.random.key(3), 4))
    for i in range(4):
        r = jax.tree.map(lambda x: x[i], result)
        assert not np.any(np.isnan(np.asarray(r.footsteps)))
        if bool(r.success):
            assert check(boxes, r, SMALL) == []


def test_plan_on_a_fixed_map_succeeds_and_the_checker_can_fail():
    boxes = np.array([[0.6, -0.8, 0.62, 0.8, 0.03],  # a bar across the map
                      [1.2, -0.8, 1.6, 0.8, 0.06]])  # a step up
    emap = ElevationMap.from_boxes(boxes, ORIGIN, SIZE, 0.02)
    result = _plan_batch(emap, jax.random.split(jax.random.key(0), 4))
    solved = [jax.tree.map(lambda x: x[i], result) for i in range(4) if bool(result.success[i])]
    assert solved, np.asarray(result.status)
    r = solved[0]
    assert check(boxes, r, SMALL) == []
    n = int(r.count)
    steps = np.asarray(r.footsteps)
    assert np.any(np.isclose(steps[:n, 2], 0.06))  # climbed the step
    # The checker catches a swing too low over the bar, a footstep across a patch edge and a height step.
    over = next(j for j in range(2, n) if steps[j - 2, 0] < 0.6 < steps[j, 0])
    low = np.asarray(r.apex).copy()
    low[over] = 0.0
    assert any("R3" in p for p in check_plan(boxes, r.footsteps, low, n, 0.22, 0.12, 0.08, ORIGIN, SIZE))
    moved = steps.copy()
    moved[over, 0] = 0.61
    assert any("R2" in p for p in check_plan(boxes, moved, r.apex, n, 0.22, 0.12, 0.08, ORIGIN, SIZE))
    assert any("R1" in p for p in check_plan(boxes, r.footsteps, r.apex, n, 0.22, 0.12, 0.02, ORIGIN, SIZE))


def test_deterministic_for_a_key_and_different_keys_differ():
    emap = ElevationMap.from_boxes(np.zeros((0, 5)), ORIGIN, SIZE, 0.02)
    # four keys: the batch size of the tests above, whose compiled _plan_batch this one reuses (3 would compile anew)
    keys = jnp.stack([jax.random.key(5), jax.random.key(5), jax.random.key(6), jax.random.key(7)])
    r = _plan_batch(emap, keys)
    for a, b in zip(jax.tree.leaves(jax.tree.map(lambda x: x[0], r)), jax.tree.leaves(jax.tree.map(lambda x: x[1], r))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(np.asarray(r.tree.support[0]), np.asarray(r.tree.support[2]))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_vmap_over_maps_and_failed_plans_have_fill_values(dtype):
    wall = np.array([[1.0, -0.8, 1.4, 0.8, 0.5]])  # a wall across the map: the goal is unreachable
    maps = [ElevationMap.from_boxes(b, ORIGIN, SIZE, 0.02, dtype) for b in (np.zeros((0, 5)), wall)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *maps)
    s = PlannerSettings(max_iterations=300, goal_radius=0.4)
    fn = jax.jit(jax.vmap(lambda m, k: plan(m, jnp.asarray(START, dtype), jnp.asarray(GOAL, dtype), s, k)))
    r = fn(batch, jax.random.split(jax.random.key(1), 2))
    assert r.footsteps.dtype == dtype
    status = np.asarray(r.status)
    assert status[1] == PlannerStatus.MAX_ITER and not bool(r.success[1]) and int(r.iterations[1]) == 300
    for leaf in jax.tree.leaves(r):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert np.all(np.isfinite(np.asarray(leaf)))
    n = int(r.count[1])
    steps = np.asarray(r.footsteps[1])
    np.testing.assert_array_equal(steps[n:], np.repeat(steps[n - 1:n], steps.shape[0] - n, axis=0))  # fill: last
    assert np.all(np.asarray(r.apex[1])[n:] == 0)
    assert np.all(steps[:n, 0] < 1.0 + 1e-6)  # the best effort stops at the wall
    assert check(wall, jax.tree.map(lambda x: x[1], r), s) == []  # and is still a feasible sequence


def test_start_off_the_map():
    emap = ElevationMap.from_boxes(np.zeros((0, 5)), ORIGIN, SIZE, 0.02)
    bad = START.copy()
    bad[1, 0] = -3.0
    with pytest.raises(ValueError, match=r"start\[1\] \(right foot\) = \[-3.0, .*must lie on the map, x in \[-0.4, 2.8\)"):
        plan(emap, bad, GOAL, SMALL, jax.random.key(0))
    starts = jnp.stack([jnp.asarray(START), jnp.asarray(bad)])
    r = jax.jit(jax.vmap(lambda st_, k: plan(emap, st_, GOAL, SMALL, k)))(starts, jax.random.split(jax.random.key(0), 2))
    assert list(np.asarray(r.status)) == [PlannerStatus.SOLVED, PlannerStatus.INVALID_START]
    assert int(r.iterations[1]) == 0 and not bool(r.success[1])
    with pytest.raises(ValueError, match=r"start: must be \(2, 4\)"):
        plan(emap, START[:, :3], GOAL, SMALL, jax.random.key(0))


def test_no_recompilation_for_another_map_or_key():
    traces = []

    def counted(emap, key):
        traces.append(1)
        return plan(emap, START, GOAL, SMALL, key)

    fn = jax.jit(counted)
    for boxes in (np.zeros((0, 5)), np.array([[1.0, 0.0, 1.2, 0.4, 0.04]])):
        jax.block_until_ready(fn(ElevationMap.from_boxes(boxes, ORIGIN, SIZE, 0.02), jax.random.key(len(traces))))
    assert len(traces) == 1


def test_swing_trajectory_ends_apex_and_clearance():
    a, b = jnp.array([0.0, 0.0, 0.06, 0.0]), jnp.array([0.4, 0.1, 0.0, 0.3])
    p = swing_trajectory(a, b, 0.05, jnp.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(np.asarray(p[0]), np.asarray(a), atol=1e-12)
    np.testing.assert_allclose(np.asarray(p[2]), np.asarray(b), atol=1e-12)
    assert float(p[1, 2]) == pytest.approx(0.06 + 0.05)
    s = jnp.linspace(0, 1, 2001)
    z = np.asarray(swing_trajectory(a, b, 0.05, s)[:, 2])
    assert np.sum(np.diff(np.sign(np.diff(z))) != 0) == 1  # one maximum: R3's interval check relies on it
    dz = jax.grad(lambda h: swing_trajectory(a, b, h, 0.5)[2])(0.05)
    assert float(dz) == pytest.approx(1.0)


def test_settings_from_config_and_validation():
    cfg = config.preset("hrp4")
    s = PlannerSettings.from_config(cfg)
    assert s.max_iterations == cfg.terrain.max_iterations and s.foot_length == pytest.approx(0.22)
    assert s.apex_levels == 6 and s.vertex_capacity == s.max_iterations + 1
    assert len(s.catalogue) == 6 * 3 * 3 and all(0.145 - 1e-9 <= p[1] <= 0.215 + 1e-9 for p in s.catalogue)
    assert max(abs(p[2]) for p in s.catalogue) == pytest.approx(math.pi / 8)
    with pytest.raises(ValueError, match=r"PlannerSettings.swing_height_max = 0.01: must be >= swing_height_min = 0.02"):
        PlannerSettings(swing_height_max=0.01)
    with pytest.raises(ValueError, match=r"PlannerSettings.exploitation_probability = 1.5: must be in \[0, 1\]"):
        PlannerSettings(exploitation_probability=1.5)
    with pytest.raises(ValueError, match=r"PlannerSettings.goal_radius = -1"):
        PlannerSettings(goal_radius=-1)
    with pytest.raises(ValueError, match=r"catalogue: every primitive of a swinging left foot must have y > 0"):
        PlannerSettings(catalogue=((0.1, -0.2, 0.0),))


def _solve_scenario(scenario, seeds, iterations, dtype=jnp.float64):
    emap = scenario.elevation_map(dtype=dtype)
    s = PlannerSettings.from_config(config.preset("hrp4"), max_iterations=iterations)
    # run-bound (up to 5000 iterations): LLVM level 2 (RUN_BOUND)
    fn = jax.jit(jax.vmap(lambda k: plan(emap, scenario.start, scenario.goal, s, k)), compiler_options=RUN_BOUND)
    return fn(jnp.stack([jax.random.key(k) for k in seeds])), s


def test_stairs_scenario_plan_meets_r1_r3():
    sc = stairs_scenario()
    boxes = sc.boxes
    # By construction: the bar is narrower than the sole, the box higher than Δz_max, the rises within it.
    assert boxes[0, 2] - boxes[0, 0] < 0.12 and boxes[6, 4] > 0.08 and np.all(np.abs(np.diff(boxes[1:6, 4])) <= 0.08)
    r, s = _solve_scenario(sc, [0], 5000)
    r = jax.tree.map(lambda x: x[0], r)
    assert bool(r.success), int(r.status)
    assert check(boxes, r, s, sc.origin, sc.size) == []
    steps = np.asarray(r.footsteps)[: int(r.count)]
    assert np.any(np.isclose(steps[:, 2], 0.18))  # up the staircase
    assert not np.any(np.isclose(steps[:, 2], 0.03)) and not np.any(np.isclose(steps[:, 2], 0.40))  # never on bar or box
    same_foot = [(steps[j - 2, 0], steps[j, 0]) for j in range(2, len(steps))]
    assert any(x0 < 0.8 and x1 > 0.82 for x0, x1 in same_foot)  # a step over the bar


def test_ditch_scenario_by_construction_and_a_plan():
    sc = ditch_scenario()
    platform, entry, exit_ = sc.boxes[1], sc.boxes[2], sc.boxes[3]
    assert abs(platform[4]) > 0.08  # the direct route ground → platform violates R1
    assert abs(entry[4]) <= 0.08 and abs(entry[4] - platform[4]) <= 0.08 and abs(exit_[4]) <= 0.08
    assert entry[3] > 0 and exit_[1] < 0  # entered from the left, left from the right
    assert abs(sc.boxes[0, 4] - entry[4]) > 0.08  # the ditch floor is out of reach
    r, s = _solve_scenario(sc, [0], 5000, jnp.float32)  # in float32, seed 0 solves in about 3100 iterations (12 of seeds 0-31 in 5000)
    solved = [jax.tree.map(lambda x: x[i], r) for i in range(1) if bool(r.success[i])]
    assert solved, np.asarray(r.status)
    for p in solved:
        assert check(sc.boxes, p, s, sc.origin, sc.size) == []
        steps = np.asarray(p.footsteps)[: int(p.count)]
        z = steps[:, 2]
        first_low = np.argmax(np.isclose(z, -0.12))
        assert np.isclose(z, -0.12).any()
        entered = steps[:first_low][np.isclose(z[:first_low], -0.06)]
        assert len(entered) and np.all(entered[:, 1] > 0)  # through the left step
        last_low = len(z) - 1 - np.argmax(np.isclose(z[::-1], -0.12))
        left = steps[last_low:][np.isclose(z[last_low:], -0.06)]
        assert len(left) and np.all(left[:, 1] < 0)  # out through the right step


def test_a_tree_that_fills_at_i_max_is_max_iter_not_tree_full():
    wall = np.array([[1.0, -0.8, 1.4, 0.8, 0.5]])  # the goal is unreachable: the tree only grows
    emap = ElevationMap.from_boxes(wall, ORIGIN, SIZE, 0.02)
    s = PlannerSettings(max_iterations=14, capacity=12, goal_radius=0.4)
    r = jax.jit(jax.vmap(lambda k: plan(emap, START, GOAL, s, k)))(jax.random.split(jax.random.key(5), 16))
    iterations, size, status = (np.asarray(a) for a in (r.iterations, r.tree.size, r.status))
    early = (size == 12) & (iterations < 14)  # the capacity filled before i_max
    at_limit = (size == 12) & (iterations == 14)  # it filled at the i_max-th iteration: i_max stopped it as well
    assert early.any() and at_limit.any() and (size < 12).any()  # all three cases among these keys
    assert np.all(status[early] == PlannerStatus.TREE_FULL)
    assert np.all(status[~early] == PlannerStatus.MAX_ITER)
