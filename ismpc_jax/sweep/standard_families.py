"""Built-in sweep families: parameters that are not config fields.

``plant``: the plant's CoM height differs from the model's by ``height_error`` [m] (the issue's
"z̄_c error" axis). The true LIP ẍ_c = η_true²(x_c − x_z) is the model's ẍ_c = η²(x_c − x_z) + w
with w = (η_true² − η²)(x_c − x_z), fed to the plant through ``ismpc.simulate``'s disturbance
hook (held over each re-solve period, so exact to O(δ)); the controller is not told (known w = 0).

The disturbances of robust IS-MPC are config fields, so they are axes as they are: the closed-loop
task feeds ``disturbances.from_config(cfg)`` to the plant. Push magnitude ``disturbance.push_velocity``
[m/s] (impulse/mass), direction ``disturbance.push_angle``, time ``disturbance.push_time``; slope
``disturbance.slope_angle`` and ``slope_heading``; a constant w (mid-range) ``disturbance.force[i]``
[N]; Δ ``disturbance.random_range`` with ``disturbance.random`` on; what the controller assumes
``robust.disturbance_range`` and ``disturbance.seen_*``; r ``robust.restriction_slope``. Two families
complete them:

``draws``: each instance draws its own bounded variation (7.1)/(7.2), from a key that depends on
(sweep seed, instance number) only; without it every instance shares ``simulation.seed``'s draw.
Activate it with an empty ``[family.draws]`` table.

``push``: the push's *phase*: ``push.step`` (the j-th step, 1 the first) and ``push.phase`` ∈ [0, 1)
(the share of that step elapsed, single support first) set ``disturbance.push_time``, with
``gait.timing = "fixed"`` (the step start times are then known before the run).
"""

from __future__ import annotations

from typing import Mapping

import jax.numpy as jnp
import numpy as np

from ismpc_jax import lip, robust
from ismpc_jax.config import Config
from ismpc_jax.sweep.base import SweepError
from ismpc_jax.sweep.registry import Family, FamilyBatch, FamilyOutput, register_family, register_spec_check
from ismpc_jax.sweep.streams import random_words

__all__ = ["PLANT", "DRAWS", "PUSH", "TIMING_FIELDS", "plant_disturbance", "push_time", "check_robust_axes",
           "check_push_timing"]


def _plant_apply(b: FamilyBatch) -> FamilyOutput:
    dz = b.params["height_error"]
    if np.any(b.cfg.robot.com_height + dz <= 0):
        raise SweepError("plant.height_error: the plant's CoM height z̄_c + height_error must stay > 0")
    return FamilyOutput(inputs={"plant.height_error": dz})


def plant_disturbance(cfg: Config, inputs: Mapping[str, jnp.ndarray]):
    """w = (η_true² − η²)(x_c − x_z) per axis, η_true from z̄_c + height_error."""
    g, z = cfg.robot.gravity, cfg.robot.com_height
    gain = lip.eta(z + inputs["height_error"], g) ** 2 - lip.eta(z, g) ** 2

    def fn(t, state):
        return gain * (state.lip[:, 0] - state.lip[:, 2]), None

    return fn


PLANT = register_family(Family(
    name="plant",
    params={"height_error": 0.0},
    apply=_plant_apply,
    disturbance=plant_disturbance,
    version="1",
    doc="plant/model mismatch: the true CoM height is z̄_c + height_error [m]",
))


def _draws_apply(b: FamilyBatch) -> FamilyOutput:
    if b.cfg.disturbance.random == "none":
        raise SweepError("[family.draws]: disturbance.random = 'none', so there is nothing to draw; "
                         "set disturbance.random = 'constant' or 'walk' (and disturbance.random_range)")
    return FamilyOutput(inputs={"draws.key": random_words(b.seed, "family:draws", b.index, 2)})


DRAWS = register_family(Family(
    name="draws",
    params={},
    apply=_draws_apply,
    version="1",
    doc="one bounded-variation draw (7.1)/(7.2) per instance, keyed by (sweep seed, instance number)",
))

TIMING_FIELDS = ("gait.timing", "gait.step_duration", "gait.initial_double_support", "mpc.sampling_time")


def push_time(cfg: Config, step: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Time [s] at ``phase`` ∈ [0, 1) of step ``step`` ≥ 1 with fixed timing, as ``footsteps._timing`` lays it out.

    The first step starts when the initial double support ends, at t_init (gait.initial_double_support,
    or one step if 0), and every step lasts T_s (gait.step_duration), both rounded to multiples of δ.
    """
    g, delta = cfg.gait, cfg.mpc.sampling_time
    t_init = float(g.initial_double_support) if float(g.initial_double_support) > 0 else float(g.step_duration)
    t_init = max(round(t_init / delta) * delta, delta)
    T = max(round(float(g.step_duration) / delta) * delta, 2 * delta)
    return t_init + (np.asarray(step) - 1) * T + np.asarray(phase) * T


def _push_apply(b: FamilyBatch) -> FamilyOutput:
    step, phase = b.params["step"], b.params["phase"]
    if b.cfg.gait.timing != "fixed":
        raise SweepError(f"push.phase: needs gait.timing = 'fixed' (got {b.cfg.gait.timing!r}); "
                         "sweep disturbance.push_time instead")
    if np.any(step < 1) or np.any(step != np.round(step)):
        raise SweepError(f"push.step = {float(step[(step < 1) | (step != np.round(step))][0])!r}: must be an integer >= 1")
    if np.any((phase < 0) | (phase >= 1)):
        raise SweepError(f"push.phase = {float(phase[(phase < 0) | (phase >= 1)][0])!r}: must lie in [0, 1)")
    t = push_time(b.cfg, step, phase)
    return FamilyOutput(changes={"disturbance.push_time": t}, derived={"time": t})


PUSH = register_family(Family(
    name="push",
    params={"step": 1.0, "phase": 0.0},
    apply=_push_apply,
    version="1",
    doc="push phase: disturbance.push_time at phase ∈ [0, 1) of step j ≥ 1 (gait.timing = 'fixed')",
))


# --------------------------------------------------------------------------------------
# rules on whole sweeps: axes that the group configs would make ineffective (they would sweep nothing, silently)
# --------------------------------------------------------------------------------------
def check_robust_axes(spec) -> None:
    """r (robust.restriction_slope) is swept only where it reaches the loop; Δ_max (robust.disturbance_range)
    only where a slope rule turns it into r."""
    names = {a.name for a in spec.axes}
    for g in spec.groups():
        rb = g.cfg.robust
        where = ", ".join(f"{k} = {v!r}" for k, v in g.static.items()) or "the base config"
        if "robust.restriction_slope" in names:
            reason = robust.given_slope_unused(rb)
            if reason is not None:
                raise SweepError(f"axis 'robust.restriction_slope' in {where}: {reason}")
        if "robust.disturbance_range" in names and rb.slope_rule == "given":
            raise SweepError(f"axis 'robust.disturbance_range': robust.slope_rule = 'given' in {where}, so Δ_max "
                             "does not reach r; use 'prop7' or 'corollary1' (or sweep disturbance.random_range, the "
                             "plant's Δ)")


def check_push_timing(spec) -> None:
    """The push family places the push by the base timing: the timing fields must not be swept with it."""
    if "push" not in spec.active_families:
        return
    clash = [a.name for a in spec.axes if a.name.split("[")[0] in TIMING_FIELDS]
    if clash:
        raise SweepError(f"axis {clash[0]!r}: the push family places the push by the base timing; "
                         f"do not sweep {', '.join(TIMING_FIELDS)} with push.step/push.phase")


register_spec_check(check_robust_axes)
register_spec_check(check_push_timing)
