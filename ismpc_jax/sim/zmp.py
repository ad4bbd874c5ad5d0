"""Measured ZMP: the centre of pressure (CoP) of the sole contact forces, per foot and combined.

Read from the sole contact sensors (``<contact geom1=sole geom2=floor data="found force pos"
reduce="mindist" num="4">``, one per foot, see ``mjcf.py``): up to 4 contact points per sole (the
box–plane manifold) with their normal force and world position. On flat ground all contact normals
are the floor normal, and the ZMP is the normal-force-weighted mean of the contact points. One
instance per call (``sensordata`` of shape (nsensordata,)); vmap for batches.

Why contact sensors: MJX 3.17 (impl="jax") computes them, with geom matching, identically to C
MuJoCo (the CoP after a 1 s standing rollout: 4e-12 m apart in float64), and they hold only the
contact forces. The alternative, ankle ``force``/``torque`` sensors (also supported), measure the
foot–shank interaction, which includes the foot's weight and inertia, so a swinging foot would read
as loaded. Not supported by MJX's JAX contact sensor: body, subtree or site matching and the
``netforce`` reduction (NotImplementedError at ``put_model``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ismpc_jax.sim.model import SensorLayout

__all__ = ["MeasuredZmp", "sole_contacts", "measured_zmp", "measured_com"]

# Normal force [N] below which a weighted mean is not taken: it keeps the CoP finite (zero) when a
# foot, or the whole robot, is in the air. Far below any load that matters for a 5 kg robot.
EPSILON = 1e-6


class MeasuredZmp(NamedTuple):
    """CoP readout of one instance; positions [m] in the world frame, forces [N]."""

    zmp: Array  # (3,) combined CoP of both soles; zeros when nothing touches
    foot_cop: Array  # (2, 3) CoP of each sole (left, right); zeros for a sole in the air
    foot_force: Array  # (2,) total normal force on each sole
    loaded: Array  # (2,) bool, sole normal force above ``min_force``


def _check_sensordata(sensordata: ArrayLike, layout: SensorLayout) -> Array:
    data = jnp.asarray(sensordata)
    end = max(layout.contact) + layout.contact_slots * SensorLayout.SLOT_SIZE
    if data.ndim != 1 or data.shape[0] < max(end, layout.com + 3):
        raise ValueError(f"sensordata must have shape (nsensordata,) for one instance (vmap for batches), got {data.shape}")
    return data


def sole_contacts(sensordata: ArrayLike, layout: SensorLayout) -> tuple[Array, Array]:
    """Normal forces (2, slots) [N] and world positions (2, slots, 3) [m] of the sole contact points.

    Empty slots (fewer contacts than ``layout.contact_slots``) read zero force; the sensor zeroes them.
    """
    data = _check_sensordata(sensordata, layout)
    size = layout.contact_slots * SensorLayout.SLOT_SIZE
    slots = jnp.stack([data[adr : adr + size].reshape(layout.contact_slots, SensorLayout.SLOT_SIZE) for adr in layout.contact])
    # the normal is the first axis of the contact frame; pulling (negative) contact forces do not exist
    normal = jnp.maximum(slots[..., 1], 0.0)
    return normal, slots[..., 4:7]


def measured_zmp(sensordata: ArrayLike, layout: SensorLayout, min_force: ArrayLike = 1.0) -> MeasuredZmp:
    """Per-sole and combined CoP from one instance's ``sensordata``; a sole is loaded above ``min_force`` [N]."""
    normal, position = sole_contacts(sensordata, layout)
    moment = jnp.einsum("fk,fki->fi", normal, position)  # Σ f_n p per sole
    force = normal.sum(axis=1)
    foot_cop = moment / jnp.maximum(force, EPSILON)[:, None]
    zmp = moment.sum(axis=0) / jnp.maximum(force.sum(), EPSILON)
    return MeasuredZmp(zmp=zmp, foot_cop=foot_cop, foot_force=force, loaded=force > min_force)


def measured_com(sensordata: ArrayLike, layout: SensorLayout) -> Array:
    """Whole-body CoM (3,) [m] from the root body's ``subtreecom`` sensor."""
    data = _check_sensordata(sensordata, layout)
    return data[layout.com : layout.com + 3]
