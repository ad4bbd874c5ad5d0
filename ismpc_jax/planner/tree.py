"""The exploration tree of Algorithm 1: fixed-capacity vertex arrays, the metric γ and one expansion attempt."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import field, pytree_dataclass
from ismpc_jax.planner.primitives import candidate_pose, catalogue_array, wrap_angle
from ismpc_jax.planner.requirements import feet_apart, first_free_apex, height_step_ok, sole_on_one_patch
from ismpc_jax.planner.settings import PlannerSettings
from ismpc_jax.terrain import ElevationMap

__all__ = ["Tree", "root_tree", "midpoint", "sagittal_heading", "metric", "sample_point", "expand"]


@pytree_dataclass
class Tree:
    """Vertices v = (f_sup, f_swg) of double supports, capacity V; slots ≥ ``size`` are unused (zeros, parent −1).

    Attributes:
        support, swing: foot poses (V, 4) as (x, y, z, θ) [m, rad].
        support_is_left: whether the support foot is the left one (V,) bool.
        parent: index of the parent vertex (V,) int32; −1 for the root and unused slots.
        apex: apex h [m] of the swing that created the vertex (V,); 0 for the root.
        depth: steps from the root (V,) int32.
        size: number of vertices, int32.
    """

    support: Array = field()
    swing: Array = field()
    support_is_left: Array = field()
    parent: Array = field()
    apex: Array = field()
    depth: Array = field()
    size: Array = field()


def root_tree(start: Array, settings: PlannerSettings) -> Tree:
    """A tree of capacity V rooted at v_ini = (f_L, f_R) ordered by ``settings.first_support``; start (2, 4) left, right."""
    cap = settings.vertex_capacity
    dtype = start.dtype
    left_supports = settings.first_support == "left"
    sup, swg = (start[0], start[1]) if left_supports else (start[1], start[0])
    poses = jnp.zeros((cap, 4), dtype)
    return Tree(
        support=poses.at[0].set(sup),
        swing=poses.at[0].set(swg),
        support_is_left=jnp.zeros(cap, bool).at[0].set(left_supports),
        parent=jnp.full(cap, -1, jnp.int32),
        apex=jnp.zeros(cap, dtype),
        depth=jnp.zeros(cap, jnp.int32),
        size=jnp.asarray(1, jnp.int32),
    )


def midpoint(support: Array, swing: Array) -> Array:
    """Midpoint m (..., 3) [m] between the feet at poses (..., 4)."""
    return 0.5 * (support[..., :3] + swing[..., :3])


def sagittal_heading(support: Array, swing: Array) -> Array:
    """Orientation [rad] of the sagittal axis: the mean of the feet's orientations (on the circle)."""
    return wrap_angle(support[..., 3] + 0.5 * wrap_angle(swing[..., 3] - support[..., 3]))


def metric(support: Array, swing: Array, point: Array, alpha) -> Array:
    """γ(v, p) = d(m, p) + α|θ_p| for vertices (..., 4) and a point p (3,) [m]; θ_p from the sagittal axis to m→p."""
    m = midpoint(support, swing)
    d = point - m
    bearing = jnp.arctan2(d[..., 1], d[..., 0])
    theta_p = wrap_angle(bearing - sagittal_heading(support, swing))
    return jnp.linalg.norm(d, axis=-1) + alpha * jnp.abs(theta_p)


def sample_point(emap: ElevationMap, goal: Array, settings: PlannerSettings, key: Array) -> Array:
    """p_rand (3,) [m]: with probability ``exploitation_probability`` uniform in the goal disc, else on the whole map."""
    k_mode, k_map, k_radius, k_angle = jax.random.split(key, 4)
    dtype = emap.heights.dtype
    exploit = jax.random.uniform(k_mode, (), dtype) < settings.exploitation_probability
    anywhere = emap.origin + jax.random.uniform(k_map, (2,), dtype) * emap.size
    radius = settings.goal_radius * jnp.sqrt(jax.random.uniform(k_radius, (), dtype))
    angle = jax.random.uniform(k_angle, (), dtype, 0.0, 2 * jnp.pi)
    in_goal = goal + radius * jnp.stack([jnp.cos(angle), jnp.sin(angle)])
    xy = jnp.where(exploit, in_goal, anywhere)
    return jnp.concatenate([xy, emap.height(xy)[None]])


def expand(emap: ElevationMap, tree: Tree, goal: Array, settings: PlannerSettings, key: Array) -> tuple[Tree, Array, Array]:
    """One iteration of Algorithm 1 (lines 5–19). Returns the tree, whether a vertex was added, and its index."""
    k_point, k_primitive = jax.random.split(key)
    dtype = emap.heights.dtype
    point = sample_point(emap, goal, settings, k_point)
    slots = jnp.arange(tree.parent.shape[0])
    gamma = metric(tree.support, tree.swing, point, settings.alpha)
    near = jnp.argmin(jnp.where(slots < tree.size, gamma, jnp.inf))
    catalogue = catalogue_array(settings.catalogue, dtype)
    primitive = catalogue[jax.random.randint(k_primitive, (), 0, catalogue.shape[0], jnp.int32)]
    sup, swg, sup_left = tree.support[near], tree.swing[near], tree.support_is_left[near]
    planar = candidate_pose(sup, sup_left, primitive)
    flat, z = sole_on_one_patch(emap, planar, settings)  # R2
    candidate = jnp.stack([planar[0], planar[1], z, planar[2]])
    admissible = flat & height_step_ok(z, sup[2], settings) & feet_apart(sup[jnp.array([0, 1, 3])], planar, settings)
    found, apex = jax.lax.cond(  # R3 only for candidates that pass R1–R2
        admissible,
        lambda: first_free_apex(emap, swg, candidate, settings),
        lambda: (jnp.asarray(False), jnp.asarray(settings.swing_height_max, dtype)),
    )
    added = admissible & found & (tree.size < slots.shape[0])
    new = jnp.minimum(tree.size, slots.shape[0] - 1)

    def put(array, value):
        return array.at[new].set(jnp.where(added, value, array[new]))

    tree = Tree(
        support=put(tree.support, candidate),
        swing=put(tree.swing, sup),
        support_is_left=put(tree.support_is_left, ~sup_left),
        parent=put(tree.parent, near.astype(jnp.int32)),
        apex=put(tree.apex, apex),
        depth=put(tree.depth, tree.depth[near] + 1),
        size=tree.size + added.astype(jnp.int32),
    )
    return tree, added, new
