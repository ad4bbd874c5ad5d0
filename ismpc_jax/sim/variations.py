"""Model variations for batched sweeps: mass, friction, servo gains and slope (tilted gravity or floor).

:func:`apply` changes one MJX model by one :class:`Variation`. :func:`batch` applies a batch of
variations (leading axis on every leaf) and returns the batched model with the ``in_axes`` tree that
``jax.vmap`` needs, batching only the fields that vary (the MuJoCo Playground pattern)::

    models, in_axes = variations.batch(mx, Variation(mass_scale=jnp.array([0.9, 1.0, 1.1]), ...))
    data = jax.vmap(mjx.step, in_axes=(in_axes, 0))(models, data)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from mujoco import mjx

from ismpc_jax._pytree import field, pytree_dataclass
from ismpc_jax.sim import ik

__all__ = ["Variation", "VARIED_FIELDS", "apply", "batch", "slope_gravity", "floor_rotation", "floor_quaternion"]

# every field :func:`apply` may change; batch() batches exactly these
VARIED_FIELDS = (
    "body_mass",
    "body_inertia",
    "body_invweight0",
    "geom_friction",
    "pair_friction",
    "actuator_gainprm",
    "actuator_biasprm",
    "opt.gravity",
    "geom_quat",
)


@pytree_dataclass
class Variation:
    """Changes to a nominal model; the defaults change nothing. All fields are traced scalars."""

    mass_scale: float = field(1.0)  # every body's mass and inertia ×; the CoM (and the IK) is unchanged
    friction_scale: float = field(1.0)  # sliding, torsional and rolling friction of every geom and pair ×
    kp_scale: float = field(1.0)  # position-servo stiffness ×
    kv_scale: float = field(1.0)  # position-servo damping ×
    slope: float = field(0.0)  # ground slope [rad] emulated by tilting gravity
    slope_direction: float = field(0.0)  # azimuth [rad] of the downhill direction in the world xy plane
    floor_slope: float = field(0.0)  # tilt [rad] of the floor plane itself, downhill towards slope_direction


def slope_gravity(magnitude: Array, slope: Array, direction: Array) -> Array:
    """Gravity (3,) [m/s²] of a floor sloping down by ``slope`` [rad] towards azimuth ``direction`` [rad].

    The floor stays the plane z = 0; gravity gains the horizontal component g sin(slope) downhill.
    """
    horizontal = magnitude * jnp.sin(slope)
    return jnp.stack([horizontal * jnp.cos(direction), horizontal * jnp.sin(direction), -magnitude * jnp.cos(slope)])


def floor_rotation(slope: Array, direction: Array) -> Array:
    """Rotation (3, 3) taking world z to the normal of a floor sloping down by ``slope`` towards azimuth ``direction``.

    R = R_z(d) R_y(s) R_z(−d): a rotation by s about the horizontal axis (−sin d, cos d, 0). The floor
    through the origin is then z = −tan(s) (x cos d + y sin d).
    """
    rz = ik.rotation_z(direction)
    return rz @ ik.rotation_y(slope) @ rz.T


def floor_quaternion(slope: Array, direction: Array) -> Array:
    """Quaternion (w, x, y, z) of :func:`floor_rotation`: angle s about (−sin d, cos d, 0)."""
    half = 0.5 * jnp.asarray(slope)
    return jnp.stack([jnp.cos(half), -jnp.sin(half) * jnp.sin(direction), jnp.sin(half) * jnp.cos(direction), 0 * half])


def apply(model: mjx.Model, variation: Variation, floor_geom: int = 0) -> mjx.Model:
    """One model changed by one variation (position actuators: gain kp, bias (0, −kp, −kv)).

    ``floor_geom`` is the id of the floor plane that ``floor_slope`` tilts (0 in the shipped models).
    """
    v = variation
    for name in ("mass_scale", "friction_scale", "kp_scale", "kv_scale", "slope", "slope_direction", "floor_slope"):
        if jnp.ndim(getattr(v, name)) != 0:
            raise ValueError(f"Variation.{name} must be a scalar for apply(); use batch() for a batch")
    gain = model.actuator_gainprm.at[:, 0].multiply(v.kp_scale)
    bias = model.actuator_biasprm.at[:, 1].multiply(v.kp_scale).at[:, 2].multiply(v.kv_scale)
    changes = {
        "body_mass": model.body_mass * v.mass_scale,
        "body_inertia": model.body_inertia * v.mass_scale,
        # contact softness is scaled by the bodies' inverse weights; without this a heavier robot would
        # sink deeper than the same robot compiled heavier (close to mj_setConst's values, not exact:
        # the armature does not scale)
        "body_invweight0": model.body_invweight0 / v.mass_scale,
        "geom_friction": model.geom_friction * v.friction_scale,
        "pair_friction": model.pair_friction * v.friction_scale,
        "actuator_gainprm": gain,
        "actuator_biasprm": bias,
        "opt.gravity": slope_gravity(jnp.linalg.norm(model.opt.gravity), v.slope, v.slope_direction),
        "geom_quat": model.geom_quat.at[floor_geom].set(floor_quaternion(v.floor_slope, v.slope_direction)),
    }
    # keep each field's dtype (float32 models stay float32 whatever the variation's dtype)
    return model.tree_replace({k: jnp.asarray(x).astype(_get(model, k).dtype) for k, x in changes.items()})


def _get(model: mjx.Model, path: str) -> Array:
    for part in path.split("."):
        model = getattr(model, part)
    return model


def batch(model: mjx.Model, variations: Variation) -> tuple[mjx.Model, mjx.Model]:
    """Batched model for ``variations`` (leaves of shape (B,) or scalars) and its vmap ``in_axes`` tree.

    Only :data:`VARIED_FIELDS` get a leading batch axis; every other field stays shared.
    """
    shapes = {jnp.shape(leaf) for leaf in jax.tree.leaves(variations)} - {()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise ValueError(f"Variation fields must be scalars or share one shape (B,), got shapes {sorted(shapes)}")
    # scalars (e.g. the defaults) are shared by every instance
    variations = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, next(iter(shapes))), variations)
    values = jax.vmap(lambda v: [_get(apply(model, v), f) for f in VARIED_FIELDS])(variations)
    batched = model.tree_replace(dict(zip(VARIED_FIELDS, values)))
    in_axes = jax.tree.map(lambda _: None, model).tree_replace({f: 0 for f in VARIED_FIELDS})
    return batched, in_axes
