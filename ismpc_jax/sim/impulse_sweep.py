"""Sweep plugin (``[sweep] plugins = ["ismpc_jax.sim.impulse_sweep"]``): MJX rollouts under unknown disturbances.

Family ``impulse``: at phase ``impulse.phase`` ∈ [0, 1) of step ``impulse.step`` ≥ 1 (placed as the ``kick``
family's, on the MPC period nearest it) the robot is pushed along the azimuth ``impulse.direction`` [rad] (0: +x,
forward; π/2: +y, left) by

- ``impulse.impulse`` [N s]: a CoM velocity jump Δv = J / m (m the MJX model's total mass), the MPC *not* told
  of it unless ``[family.impulse] known = true`` (with ``feedback = "com"`` it learns of it through the
  measured CoM, docs/deviations.md#mjx-push);
- ``impulse.force`` [N]: a constant force on the torso from that time on (``mjx.force_constant``, faded in over
  ``mjx.force_ramp``), unknown to the MPC unless ``robust.compensation = "known"``;
- ``impulse.slope`` [rad]: the ground tilted downhill along the direction from the start (``mjx.slope``).

Its fixed settings (``[family.impulse]``) are ``known`` and the rollout's ``[mjx]`` options (as ``kick``'s).

Task ``mjx_impulse``: one MJX rollout, reduced to ``kick_sweep.kick_outcome``'s scalars (survived, fallen,
mpc_failed, status, fall and failure times, and Prop. 4's region at the push's period with x_u of the state a
told MPC would solve from) plus ``delta_v`` [m/s], the impulse's velocity jump. ``ismpc_jax.sim.margin_map``
turns a sweep over magnitudes into the largest survivable one per scheme, direction and phase.
"""

from __future__ import annotations

from typing import Mapping

import jax.numpy as jnp
import numpy as np

from ismpc_jax import lip
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.sim import kick_sweep, options, rollout
from ismpc_jax.sweep.base import SweepError
from ismpc_jax.sweep.registry import Family, FamilyBatch, FamilyOutput, Task, register_family, register_task

__all__ = ["IMPULSE", "MJX_IMPULSE", "total_mass"]

_SETTINGS = {"known": False, **{k: v for k, v in kick_sweep.KICK.settings.items()}}


def _impulse_apply(b: FamilyBatch) -> FamilyOutput:
    p = b.params
    for name in ("impulse", "force"):
        if np.any(p[name] < 0):
            raise SweepError(f"impulse.{name} = {float(p[name][p[name] < 0][0])!r}: must be >= 0 (the direction gives the sign)")
    bad = np.abs(p["slope"]) >= np.pi / 4
    if np.any(bad):
        raise SweepError(f"impulse.slope = {float(p['slope'][bad][0])!r}: must lie in (-pi/4, pi/4) rad")
    if not isinstance(b.settings.get("known", False), bool):
        raise SweepError(f"[family.impulse] known = {b.settings['known']!r}: must be true or false")
    # the kick family places (and validates) the time: phase in [0, 1) of step >= 1, before the end
    zero = np.zeros_like(p["phase"])
    placed = kick_sweep.KICK.apply(FamilyBatch(b.cfg, {"vx": zero, "vy": zero, "step": p["step"], "phase": p["phase"]},
                                               {}, b.seed, b.index))
    t = placed.inputs["kick.time"]
    inputs = {"impulse.time": t, "impulse.direction": p["direction"], "impulse.impulse": p["impulse"],
              "impulse.force": p["force"], "impulse.slope": p["slope"]}
    return FamilyOutput(inputs=inputs, derived={"time": t})


IMPULSE = register_family(Family(
    name="impulse",
    params={"direction": 0.0, "impulse": 0.0, "force": 0.0, "slope": 0.0, "step": 1.0, "phase": 0.0},
    apply=_impulse_apply,
    settings=_SETTINGS,
    version="1",
    doc="push along direction [rad] at phase ∈ [0, 1) of step j ≥ 1: impulse [N s] (unknown to the MPC unless "
        "known), constant force [N] from then, slope [rad] from the start; the settings are known and its [mjx] options",
))


def total_mass(rb: rollout.Robot, opts: options.Mjx):
    """m [kg] of the MJX model (every body, ``mjx.mass_scale`` included): Δv = J / m."""
    return jnp.sum(rb.model.body_mass) * opts.mass_scale


def _bind(spec):
    settings = dict(spec.family_settings.get("impulse", {}))
    known = settings.pop("known", False)
    if not isinstance(known, bool):
        raise SweepError(f"[family.impulse] known = {known!r}: must be true or false")
    opts, rb = kick_sweep.bind_rollout(spec, "impulse", "mjx_impulse", settings)

    def run(cfg: Config, inputs: Mapping, disturbance=None) -> dict:
        if disturbance is not None:
            raise SweepError("mjx_impulse: LIP disturbance families (plant, draws) do not reach an MJX rollout")
        t, azimuth = inputs["impulse.time"], inputs["impulse.direction"]
        u = jnp.stack([jnp.cos(azimuth), jnp.sin(azimuth)])
        mine = replace(opts, force_constant=inputs["impulse.force"] * u, force_onset=t,
                       slope=inputs["impulse.slope"], slope_direction=azimuth)
        dv = inputs["impulse.impulse"] / total_mass(rb, mine)
        result = rollout.rollout(rb, cfg, mine, kick=(t, dv * u), kick_known=known)
        out = kick_sweep.kick_outcome(result, lip.eta(cfg.robot.com_height, cfg.robot.gravity))
        return {**out, "delta_v": dv}

    return run


def _unbound(cfg, inputs=None, disturbance=None):
    raise SweepError("mjx_impulse runs through the sweep engine (its program depends on [family.impulse])")


MJX_IMPULSE = register_task(Task(
    name="mjx_impulse",
    fn=_unbound,
    bind=_bind,
    version="1",
    success="survived",
    margins=("xu_margin",),
    doc="MJX rollout pushed by an impulse, a constant force or a slope (family impulse): survived/fell, Prop. 4's region",
))
