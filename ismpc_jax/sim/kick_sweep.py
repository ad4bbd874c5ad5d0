"""Sweep plugin (``[sweep] plugins = ["ismpc_jax.sim.kick_sweep"]``): MJX rollouts kicked in CoM velocity.

Family ``kick``: ``kick.vx``, ``kick.vy`` [m/s], the jump of the CoM velocity, at phase ``kick.phase`` ∈ [0, 1)
of step ``kick.step`` ≥ 1 (the share of that step elapsed, single support first; ``gait.timing = "fixed"``, as
the ``push`` family), rounded to the MPC period that starts nearest it. Its fixed settings
(``[family.kick]``) are also the rollout's ``[mjx]`` options (any ``Mjx`` field, e.g. ``feedback``,
``inner_loop``, ``kv_scale``); recording is off.

Task ``mjx_kick``: one MJX rollout (``rollout.rollout(..., kick=...)``) reduced to scalars: ``survived``,
``fallen``, ``mpc_failed``, ``status`` (``rollout.STATUS_BITS``), ``fall_time``, ``mpc_failed_time`` [s] (−1:
none), and the LIP-level
prediction at the kick's period, from the MPC's state there (the kick included): ``xu_margin`` [m], the signed
distance of x_u = x_c + ẋ_c/η to Prop. 4's region (> 0 inside), ``predicted_feasible`` (xu_margin ≥ 0), and
``xu_x``, ``xu_y``, ``region_lo_x``, ``region_lo_y``, ``region_hi_x``, ``region_hi_y`` [m].
``ismpc_jax.sim.feasibility_map`` draws and scores the map.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import jax.numpy as jnp
import numpy as np

from ismpc_jax import lip
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.sim import options, rollout
from ismpc_jax.sweep.base import SweepError
from ismpc_jax.sweep.closed_loop import region_margin
from ismpc_jax.sweep.registry import Family, FamilyBatch, FamilyOutput, Task, register_family, register_task
from ismpc_jax.sweep.standard_families import push_time

__all__ = ["KICK", "MJX_KICK", "kick_time", "mjx_options", "kick_outcome", "bind_rollout"]

_MJX_FIELDS = {f.name: f.default for f in dataclasses.fields(options.Mjx) if f.name != "section"}


def kick_time(cfg: Config, step: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Time [s] of the kick: ``push_time``'s phase of the step, on the MPC period that starts nearest it."""
    period = float(cfg.mpc.period)
    return np.round(push_time(cfg, step, phase) / period) * period


def _kick_apply(b: FamilyBatch) -> FamilyOutput:
    step, phase = b.params["step"], b.params["phase"]
    if b.cfg.gait.timing != "fixed":
        raise SweepError(f"kick.phase: needs gait.timing = 'fixed' (got {b.cfg.gait.timing!r})")
    if np.any(step < 1) or np.any(step != np.round(step)):
        raise SweepError(f"kick.step = {float(step[(step < 1) | (step != np.round(step))][0])!r}: must be an integer >= 1")
    if np.any((phase < 0) | (phase >= 1)):
        raise SweepError(f"kick.phase = {float(phase[(phase < 0) | (phase >= 1)][0])!r}: must lie in [0, 1)")
    t = kick_time(b.cfg, step, phase)
    if np.any(t >= float(b.cfg.simulation.duration)):
        raise SweepError(f"kick at {float(t.max())!r} s: after simulation.duration = {float(b.cfg.simulation.duration)!r} s")
    velocity = np.stack([b.params["vx"], b.params["vy"]], axis=-1)
    return FamilyOutput(inputs={"kick.time": t, "kick.velocity": velocity}, derived={"time": t})


KICK = register_family(Family(
    name="kick",
    params={"vx": 0.0, "vy": 0.0, "step": 1.0, "phase": 0.0},
    apply=_kick_apply,
    settings=_MJX_FIELDS,
    version="1",
    doc="CoM velocity kick (vx, vy) [m/s] at phase ∈ [0, 1) of step j ≥ 1 of an MJX rollout; the settings are its [mjx] options",
))


def mjx_options(settings: Mapping) -> options.Mjx:
    """The rollout's options from ``[family.kick]`` (``Mjx`` fields; recording off)."""
    chosen = {k: v for k, v in settings.items() if k in _MJX_FIELDS}
    return options.from_dict({**chosen, "record": False})


def kick_outcome(result: rollout.Rollout, eta) -> dict:
    """The task's scalars from a kicked rollout (``Rollout.kick`` (2, 5): x_c, ẋ_c, x_z, lo, hi per axis)."""
    s, k = result.summary, result.kick
    xu = lip.unstable_component(k[:, :3], eta)
    margin = region_margin(xu, k[:, 3], k[:, 4])
    return {"survived": s.survived, "fallen": s.fallen, "mpc_failed": s.mpc_failed, "status": s.status,
            "fall_time": s.fall_time, "mpc_failed_time": s.mpc_failed_time, "xu_margin": margin, "predicted_feasible": margin >= 0,
            "xu_x": xu[0], "xu_y": xu[1], "region_lo_x": k[0, 3], "region_lo_y": k[1, 3],
            "region_hi_x": k[0, 4], "region_hi_y": k[1, 4]}


def bind_rollout(spec, family: str, task: str, settings: Mapping) -> tuple[options.Mjx, rollout.Robot]:
    """The rollout's options from ``[family.<family>]``'s ``settings``, validated against every group, and the
    sweep's one robot; a SweepError naming the family or the task otherwise."""
    try:
        opts = mjx_options(settings)
        for g in spec.groups():
            options.validate(g.cfg, opts)
    except ConfigError as exc:
        raise SweepError(f"[family.{family}] as [mjx] options: {exc}") from None
    names = {g.cfg.robot.name for g in spec.groups()}
    if len(names) != 1:
        raise SweepError(f"{task}: one robot per sweep, got {sorted(names)}")
    return opts, rollout.robot(names.pop())


def _bind(spec):
    opts, rb = bind_rollout(spec, "kick", "mjx_kick", spec.family_settings.get("kick", {}))

    def run(cfg: Config, inputs: Mapping, disturbance=None) -> dict:
        if disturbance is not None:
            raise SweepError("mjx_kick: LIP disturbance families (plant, draws) do not reach an MJX rollout")
        kick = (inputs["kick.time"], inputs["kick.velocity"])
        result = rollout.rollout(rb, cfg, opts, kick=kick)
        return kick_outcome(result, lip.eta(cfg.robot.com_height, cfg.robot.gravity))

    return run


def _unbound(cfg, inputs=None, disturbance=None):
    raise SweepError("mjx_kick runs through the sweep engine (its program depends on [family.kick])")


MJX_KICK = register_task(Task(
    name="mjx_kick",
    fn=_unbound,
    bind=_bind,
    version="2",  # 2: mpc_failed_time
    success="survived",
    margins=("xu_margin",),
    doc="MJX rollout with a CoM velocity kick (family kick): survived/fell, and Prop. 4's region at the kick",
))
