"""MuJoCo MJX bipeds (NAO-like, HRP-4-like), closed-form leg IK and the measured ZMP.

- ``mjcf``: generator of the shipped ``assets/*.xml`` and the per-robot specs;
- ``model``: loading (MjModel, MJX), the leg geometry and sensor layout read from a model;
- ``variations``: mass, friction, servo gain and slope variations, batched for vmap;
- ``ik``: leg IK/FK and whole-body CoM IK;
- ``zmp``: CoP/ZMP from the sole contact sensors.
"""

from ismpc_jax.sim import ik, mjcf, model, variations, zmp

__all__ = ["ik", "mjcf", "model", "variations", "zmp"]
