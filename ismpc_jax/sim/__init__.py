"""MuJoCo MJX bipeds (NAO-like, HRP-4-like), closed-form leg IK, the measured ZMP, and IS-MPC rollouts.

- ``mjcf``: generator of the shipped ``assets/*.xml`` and the per-robot specs;
- ``model``: loading (MjModel, MJX), the leg geometry and sensor layout read from a model;
- ``variations``: mass, friction, servo gain and slope variations, batched for vmap;
- ``ik``: leg IK/FK and whole-body CoM IK;
- ``zmp``: CoP/ZMP from the sole contact sensors;
- ``dynamics``: the ideal multibody ZMP of a motion (inverse dynamics, contacts off);
- ``feedforward``: inverse-dynamics joint torques of the commanded motion, sent through the servo targets;
- ``options``: the ``[mjx]`` table of an experiment config (``Mjx``);
- ``controller``: the kinematic controller (references between MPC samples, whole-body IK);
- ``measure``: CoM velocity, support polygon, tilt;
- ``rollout``: IS-MPC + IK + MJX as one ``lax.scan``, vmappable;
- ``plots``, ``render``, ``cli``: figures, videos, the ``simulate`` and ``render`` commands.

Submodules load on first use, so that importing ``ismpc_jax.sim.cli`` does not import ``mujoco`` (whose
OpenGL backend is fixed at import by ``MUJOCO_GL``).
"""

import importlib

__all__ = ["ik", "mjcf", "model", "variations", "zmp", "dynamics", "feedforward", "options", "controller", "measure", "rollout", "plots", "render", "cli"]


def __getattr__(name):
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
