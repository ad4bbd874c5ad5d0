"""``plan``: Algorithm 1 end to end under jit and vmap, with a status per instance, and the path it found."""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax._pytree import field, pytree_dataclass
from ismpc_jax.planner.settings import PlannerSettings
from ismpc_jax.planner.tree import Tree, expand, midpoint, root_tree
from ismpc_jax.terrain import ElevationMap

__all__ = ["PlannerStatus", "PlanResult", "plan", "validate_inputs"]


class PlannerStatus(enum.IntEnum):
    """Outcome of a plan; an int32 array under vmap."""

    SOLVED = 0  # the feet's midpoint entered the goal disc
    MAX_ITER = 1  # i_max iterations without reaching the goal
    INVALID_START = 2  # a start foot is off the map or not finite (found only when traced; eagerly a ValueError)
    TREE_FULL = 3  # the vertex capacity filled up before the i_max-th iteration (only when capacity < i_max + 1)


@pytree_dataclass
class PlanResult:
    """A plan and the tree it came from. Capacity F = V + 1 footstep slots, V the tree's vertex capacity.

    Attributes:
        success: the goal was reached (bool).
        status: a :class:`PlannerStatus` (int32).
        footsteps: (F, 4) poses (x, y, z, θ): [0] the foot that swings first, [1] the other initial foot,
            then the planned footsteps; step j ≥ 2 swings from footsteps[j − 2] to footsteps[j].
            Slots ≥ count repeat footsteps[count − 1]. Unsolved: the path to the vertex nearest the goal.
        is_left: (F,) whether each footstep is a left foot.
        count: footsteps in use (int32), 2 + number of steps.
        apex: (F,) swing apex h [m] of step j (R3's choice); 0 for slots 0, 1 and ≥ count.
        iterations: iterations of Algorithm 1 run (int32).
        tree: the :class:`~ismpc_jax.planner.tree.Tree` for plotting.
    """

    success: Array = field()
    status: Array = field()
    footsteps: Array = field()
    is_left: Array = field()
    count: Array = field()
    apex: Array = field()
    iterations: Array = field()
    tree: Tree = field()


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def validate_inputs(emap: ElevationMap, start, goal) -> None:
    """Clear errors before tracing: shapes of start (2, 4) and goal (2,), and (when concrete) a start on the map."""
    if np.shape(start) != (2, 4):
        raise ValueError(f"start: must be (2, 4), the left and right poses (x, y, z, θ), got shape {np.shape(start)}")
    if np.shape(goal) != (2,):
        raise ValueError(f"goal: must be (2,), the goal centre (x, y), got shape {np.shape(goal)}")
    if emap.heights.ndim != 2:
        raise ValueError(f"emap: plan takes one map (n_x, n_y); vmap over a batch, got heights of shape {emap.heights.shape}")
    if all(_is_concrete(x) for x in (start, emap.heights, emap.origin)):
        start_np = np.asarray(start, float)
        lo = np.asarray(emap.origin, float)
        hi = lo + np.asarray(emap.shape) * emap.resolution
        for i, name in enumerate(("left", "right")):
            xy = start_np[i, :2]
            if not np.all(np.isfinite(start_np[i])) or np.any(xy < lo) or np.any(xy >= hi):
                raise ValueError(f"start[{i}] ({name} foot) = {start_np[i].tolist()}: its (x, y) must lie on the map, "
                                 f"x in [{lo[0]:.6g}, {hi[0]:.6g}), y in [{lo[1]:.6g}, {hi[1]:.6g})")


def _path(tree: Tree, end: Array, dtype) -> tuple[Array, Array, Array, Array]:
    """Footsteps (V+1, 4), is_left, apex along root → end, and their count, by parent pointers."""
    cap = tree.parent.shape[0]

    def climb(node, _):
        return jnp.where(node > 0, tree.parent[node], -1), node

    _, chain = jax.lax.scan(climb, end, None, length=cap)  # end, parent(end), …, root, −1, …
    valid = chain >= 0
    node = jnp.maximum(chain, 0)
    slot = jnp.where(valid & (tree.depth[node] >= 1), tree.depth[node] + 1, cap + 1)  # out of range: dropped
    root_sup, root_swg = tree.support[0], tree.swing[0]
    steps = jnp.zeros((cap + 1, 4), dtype).at[slot].set(tree.support[node], mode="drop")
    steps = steps.at[0].set(root_swg).at[1].set(root_sup)
    left = jnp.zeros(cap + 1, bool).at[slot].set(tree.support_is_left[node], mode="drop")
    left = left.at[0].set(~tree.support_is_left[0]).at[1].set(tree.support_is_left[0])
    apex = jnp.zeros(cap + 1, dtype).at[slot].set(tree.apex[node], mode="drop")
    count = tree.depth[end] + 2
    j = jnp.arange(cap + 1)
    steps = steps[jnp.minimum(j, count - 1)]
    left = left[jnp.minimum(j, count - 1)]
    apex = jnp.where(j < count, apex, 0)
    return steps, left, apex, count


def plan(emap: ElevationMap, start, goal, settings: PlannerSettings, key: Array) -> PlanResult:
    """Algorithm 1: grow the tree from start (2, 4) (left, right poses (x, y, z, θ)) to the goal disc at goal (2,) [m].

    One instance; vmap over keys, maps (of one grid shape), starts or goals. Deterministic for a given key.
    """
    validate_inputs(emap, start, goal)
    dtype = emap.heights.dtype
    start = jnp.asarray(start, dtype)
    goal = jnp.asarray(goal, dtype)
    valid_start = jnp.all(emap.on_map(start[:, :2])) & jnp.all(jnp.isfinite(start))
    tree = root_tree(jnp.where(jnp.isfinite(start), start, 0), settings)

    def reached(t: Tree, index):
        m = midpoint(t.support[index], t.swing[index])
        return jnp.linalg.norm(m[:2] - goal) <= settings.goal_radius

    cap = settings.vertex_capacity
    done0 = valid_start & reached(tree, 0)
    state = (tree, jnp.asarray(0, jnp.int32), done0, jnp.asarray(0, jnp.int32), key)

    def cond(s):
        t, i, done, _, _ = s
        return valid_start & ~done & (i < settings.max_iterations) & (t.size < cap)

    def body(s):
        t, i, _, end, k = s
        k, sub = jax.random.split(k)
        t, added, new = expand(emap, t, goal, settings, sub)
        hit = added & reached(t, new)
        return t, i + 1, hit, jnp.where(hit, new, end).astype(jnp.int32), k

    tree, iterations, done, end, _ = jax.lax.while_loop(cond, body, state)
    slots = jnp.arange(cap)
    m = midpoint(tree.support, tree.swing)
    distance = jnp.where(slots < tree.size, jnp.linalg.norm(m[:, :2] - goal, axis=-1), jnp.inf)
    end = jnp.where(done, end, jnp.argmin(distance)).astype(jnp.int32)
    footsteps, is_left, apex, count = _path(tree, end, dtype)
    # a tree that fills at the i_max-th iteration was stopped by i_max as well: TREE_FULL only when it stopped early
    full_early = (tree.size >= cap) & (iterations < settings.max_iterations)
    status = jnp.where(
        ~valid_start, PlannerStatus.INVALID_START,
        jnp.where(done, PlannerStatus.SOLVED,
                  jnp.where(full_early, PlannerStatus.TREE_FULL, PlannerStatus.MAX_ITER))).astype(jnp.int32)
    return PlanResult(success=done, status=status, footsteps=footsteps, is_left=is_left, count=count.astype(jnp.int32),
                      apex=apex, iterations=iterations, tree=tree)
