"""Options of an MJX rollout: the ``[mjx]`` table of an experiment config, as a frozen pytree.

A file for an MJX experiment is an ordinary ismpc-jax config plus one ``[mjx]`` table::

    extends = "hrp4"
    [robot]
    zmp_box_x = 0.04
    [mjx]
    feedback = "none"
    push_force = 40.0

:func:`load` reads it with ``tomllib``, hands everything but ``[mjx]`` to :func:`ismpc_jax.config.loads`
(which rejects unknown sections) and builds :class:`Mjx` from ``[mjx]``. Static fields (timestep,
feedback mode, IK iterations, slope mode, recording) select the compiled program; traced fields
(pushes, forces, slope, model errors, fall thresholds) are leaves that can be vmapped: every one of
them is a sweep axis. The section follows ``config.py``'s conventions so that it can move there.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ismpc_jax import config
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import (
    Config,
    ConfigError,
    Section,
    boolean,
    choice,
    finite,
    is_multiple,
    nonnegative,
    positive,
    positive_int,
    static_param,
    traced_param,
    unit_closed,
    vector,
)

__all__ = ["Mjx", "FEEDBACK_MODES", "INNER_LOOPS", "OBSERVER_ZMPS", "INTEGRATORS", "SLOPE_MODES", "FORCE_POINTS", "load", "loads", "from_dict", "to_toml", "override", "validate",
           "substeps", "stack"]

FEEDBACK_MODES = ("none", "com", "com_zmp")
INNER_LOOPS = ("kinematic", "feedforward")
OBSERVER_ZMPS = ("measured", "model_corrected")
INTEGRATORS = ("euler", "implicitfast")
SLOPE_MODES = ("gravity", "floor")
FORCE_POINTS = ("torso", "com")

_quarter_turn = config.numeric_rule(lambda a: np.abs(a) < math.pi / 4, "in (-pi/4, pi/4) rad", 1.0)
_ratio = config.numeric_rule(lambda a: (a > 0) & (a < 1), "in (0, 1)", 1.0)
_hold = config.numeric_rule(lambda a: (a >= 0) & (a <= 0.2), "in [0, 0.2] s", 1.0)
# shorter than every shipped double support (0.2 s NAO-like, 0.265 s HRP-4-like): the landing ends inside it
_delay = config.numeric_rule(lambda a: (a >= 0) & (a <= 0.05), "in [0, 0.05] s", 1.0)


@pytree_dataclass
class Mjx(Section):
    """MJX rollout options: physics, the kinematic controller, disturbances, model errors, falls.

    Forces are world-frame [N] on the torso (the pelvis body, which carries the lumped trunk), at its
    centre of mass, through ``xfrc_applied``. Directions are azimuths [rad] in the world xy plane
    (0: +x, forward; π/2: +y, to the left).
    """

    section = "mjx"
    # --- physics and controller (static)
    timestep: float = static_param(0.002, positive, "physics timestep [s]; must divide mpc period (substeps = period / timestep)")
    # feedback: what replaces the MPC's own model state (x_c, ẋ_c, x_z) at t_k, blended by feedback_gain g:
    # x ← x_model + g (x_measured − x_model), x_model the MPC's own prediction: a constant-gain state estimate
    # (docs/deviations.md#mjx-feedback-filter). x_c and ẋ_c are the whole-body CoM and its velocity at the current
    # state (kinematics recomputed after the last physics step), x_z the CoP of the sole contacts; 'com' keeps x_z
    # from the model (the MPC's input integral). g = 1 (the raw measurement) loses the QP after about 1 s on the
    # NAO-like walk, whose plan holds the ZMP on the box's edge in single support; the shipped walk configs use
    # g = 0.1 (experiments/results/mjx_realize.md). Record.mpc_state and Record.measured_state hold both.
    feedback: str = static_param("none", choice(*FEEDBACK_MODES),
                            "MPC initial state: 'none' (open loop, the MPC's own LIP), 'com' (measured CoM position and "
                            "velocity, the model's ZMP), 'com_zmp' (measured CoM and ZMP); see the comment above")
    inner_loop: str = static_param("kinematic", choice(*INNER_LOOPS),
                                   "'kinematic': the IK's joint targets to the position servos (Fig. 5.1); 'feedforward': "
                                   "the same plus the inverse-dynamics torques of the commanded motion and kv q̇*, sent as a "
                                   "target offset (sim/feedforward.py)")
    integrator: str = static_param("euler", choice(*INTEGRATORS),
                                   "MuJoCo integrator: 'euler' (explicit servo damping: kv dt / armature < 2) or "
                                   "'implicitfast' (the servo damping implicit: stiff, well damped servos)")
    ik_iterations: int = static_param(2, positive_int, "CoM fixed-point iterations of the whole-body IK per physics step (warm started)")
    slope_mode: str = static_param("gravity", choice(*SLOPE_MODES),
                              "how slope is made: 'gravity' tilts gravity over a flat floor; 'floor' tilts the floor and "
                              "orients the feet to it")
    force_point: str = static_param("torso", choice(*FORCE_POINTS),
                                    "where the pushes and forces act: 'torso' (the pelvis body's centre of mass, above the "
                                    "robot's: the force's moment moves the ZMP too) or 'com' (the same force through the "
                                    "whole-body CoM, as the LIP's w = F/m assumes: the torso also gets the moment arm's torque)")
    # a pendulum hanging from the right hand (Sect. 7.6, Fig. 7.8): static, it changes the model's structure (a body and
    # two passive hinges: rollout.robot_for builds that model, one compiled program per value); the MPC and the IK keep
    # the robot's own model, so the pendulum's pull on the hand is a disturbance they do not know
    # (docs/mjx_models.md#pendulum)
    pendulum_mass: float = static_param(0.0, nonnegative,
                                        "mass [kg] of a pendulum hanging from the right hand by a passive universal "
                                        "joint; 0: none. Static (changes the model's structure: rollout.robot_for)")
    pendulum_length: float = static_param(0.1, positive,
                                          "pivot (the hand) to the pendulum's point mass [m]. Static (model structure)")
    freeze_on_fall: bool = static_param(True, boolean, "stop the physics of an instance once it has fallen (its state stays finite)")
    record: bool = static_param(True, boolean, "record per-MPC-step trajectories; false: the summary only (benchmarks, sweeps)")
    ideal_zmp: bool = static_param(True, boolean,
                                   "compute the ideal multibody ZMP of the commanded motion every physics step (inverse "
                                   "dynamics, sim/dynamics.py) and split the ZMP error into tracking and model error; "
                                   "false: those summary entries read -1")
    # the x_z the observer of Sect. 7.5 corrects from: the measured CoP, or the measured CoP less what the commanded
    # motion's own multibody ZMP adds to the MPC's ZMP (the swing leg's and pelvis's dynamics the LIP lacks; the
    # nominal model's, known to the controller), so that ŵ is what the plant does beyond the commanded motion
    # (docs/mjx_models.md#observer-issue-12)
    observer_zmp: str = static_param("measured", choice(*OBSERVER_ZMPS),
                                     "the observer's x_z measurement: 'measured' (the CoP) or 'model_corrected' (the CoP "
                                     "− (ideal ZMP of the commanded motion − the MPC's ZMP) at the same physics step; "
                                     "needs mjx.ideal_zmp = true)")
    # --- controller (traced)
    feedback_gain: float = traced_param(1.0, unit_closed, "blend of the measurement into the MPC state, 0 (model) … 1 (measured)")
    # around touchdown (docs/mjx_models.md#swing-landing): the swing sole's height h·64τ³(1−τ)³ creeps within 0.05 mm
    # of the floor over its last 10 ms, so a few hundredths of a millimetre of error in the landing sole's lowest
    # corner decide whether it is loaded 5–10 ms before the planned touchdown (in single support, against the ideal
    # ZMP) or after it, and that error is the free-floating pelvis's tilt, which the swing leg's servos carry to the
    # sole. swing_attitude_feedback / swing_position_feedback place the swing sole from the measured pelvis
    # rotation / position; feedback_hold holds the feedback's correction out of the MPC state for the MPC steps within
    # this long of a planned touchdown (its blend gain is 0 there); swing_landing_delay moves the sole's vertical
    # landing this long into the double support (the plane's motion still ends at the planned touchdown)
    feedback_hold: float = traced_param(0.0, _hold,
                                        "with mjx.feedback: no correction at MPC steps t_k with |t_k − planned touchdown| "
                                        "< this [s]; 0: every step")
    swing_attitude_feedback: float = traced_param(0.0, unit_closed,
                                                  "fraction of the measured pelvis rotation's error (an IMU's attitude) "
                                                  "the swing leg's joint targets correct (controller.swing_leg_correction); "
                                                  "0: none")
    swing_position_feedback: float = traced_param(0.0, unit_closed,
                                                  "fraction of the measured pelvis position's error the swing leg's joint "
                                                  "targets correct; 0: none")
    swing_landing_delay: float = traced_param(0.0, _delay,
                                              "the swing sole's vertical profile lands this long [s] after the planned "
                                              "touchdown (swing.swing_height); 0: at it")
    reference_lead: float = traced_param(0.0, nonnegative,
                                    "the joint targets are the IK of the references this far ahead [s]; kv/kp cancels "
                                    "the position servos' ramp lag")
    # --- disturbances (traced)
    push_force: float = traced_param(0.0, nonnegative, "push magnitude [N]")
    push_direction: float = traced_param(0.0, finite, "push azimuth [rad]")
    push_start: float = traced_param(0.0, nonnegative, "push start time [s]")
    push_duration: float = traced_param(0.1, nonnegative, "push duration [s]")
    force_constant: np.ndarray = traced_param([0.0, 0.0], vector(2), "constant world force (x, y) [N] from force_onset")
    force_amplitude: np.ndarray = traced_param([0.0, 0.0], vector(2), "sinusoidal force amplitude (x, y) [N]: A sin(ω t)")
    force_frequency: float = traced_param(0.0, nonnegative, "ω of the sinusoidal force [rad/s]")
    force_onset: float = traced_param(0.0, nonnegative, "time the constant and the sinusoidal force start [s]")
    force_ramp: float = traced_param(0.0, nonnegative, "time over which they fade in linearly after the onset [s]; 0: a step")
    slope: float = traced_param(0.0, _quarter_turn, "ground slope [rad], downhill towards slope_direction")
    slope_direction: float = traced_param(0.0, finite, "azimuth of the downhill direction [rad]")
    # --- model errors (traced): the controller keeps its nominal model
    mass_scale: float = traced_param(1.0, positive, "every body's mass and inertia ×")
    com_height_error: float = traced_param(0.0, finite, "true CoM height − the MPC's z̄_c [m]: the IK tracks z̄_c + this")
    friction_scale: float = traced_param(1.0, positive, "sole friction ×")
    kp_scale: float = traced_param(1.0, positive, "servo stiffness ×")
    kv_scale: float = traced_param(1.0, positive, "servo damping ×")
    # --- measurements (traced)
    fall_height: float = traced_param(0.6, _ratio, "fallen when the pelvis is below this fraction of its initial height above the floor")
    fall_tilt: float = traced_param(0.6, positive, "fallen when the pelvis tilts more than this [rad]")
    polygon_tolerance: float = traced_param(1e-3, nonnegative, "the measured ZMP counts as inside up to this far outside the polygon [m]")
    min_foot_force: float = traced_param(1.0, nonnegative, "a sole is loaded above this normal force [N]")

    def _check(self) -> None:
        if self.timestep > 0.0025 + 1e-12:
            # MuJoCo clamps a contact's time constant to 2 timesteps: a longer step would soften the soles silently
            self._fail("timestep", "must be <= 0.0025 s (the sole contact's time constant is 0.005 s, at least 2 timesteps)")


def substeps(cfg: Config, opts: Mjx) -> int:
    """Physics steps per MPC period, period / timestep (validated by :func:`validate`)."""
    return int(round(cfg.mpc.period / opts.timestep))


def validate(cfg: Config, opts: Mjx) -> None:
    """Cross-checks of an MJX run before tracing (raises ConfigError)."""
    from ismpc_jax.sim import model

    if not is_multiple(cfg.mpc.period, opts.timestep, 1e-6):
        n = max(1, round(cfg.mpc.period / opts.timestep))
        fits = sorted({cfg.mpc.period / k for k in (n, n + 1, max(1, n - 1))})
        raise ConfigError(f"mjx.timestep = {opts.timestep!r}: must divide the MPC period {cfg.mpc.period} s "
                          f"(substeps = period / timestep); e.g. {', '.join(f'{v:.6g}' for v in fits)}")
    if cfg.robot.name not in model.ROBOTS:
        raise ConfigError(f"robot.name = {cfg.robot.name!r}: no MJX model; valid: {', '.join(model.ROBOTS)}")
    if cfg.terrain.enabled and np.any(np.asarray(opts.slope) != 0):
        # a world of stairs (rollout.scene_robot: the [terrain] boxes on the floor) stands on a level floor
        raise ConfigError(f"mjx.slope = {np.asarray(opts.slope).tolist()}: with terrain.enabled = true the boxes "
                          "stand on a level floor; use slope = 0")
    if cfg.robust.compensation == "known" and cfg.disturbance.seen == "midrange":
        # the MJX rollout tells the MPC gain ⊙ w + bias of the true w (seen = 'affine'), w itself ('true') or 0 ('none')
        raise ConfigError("disturbance.seen = 'midrange' with robust.compensation = 'known': the MJX rollout has no "
                          "disturbance range to take the mid-range of; use 'true', 'affine' (gain 0, bias w_m: a fixed "
                          "assumed value) or 'none'")
    for name in ("swing_landing_delay", "swing_attitude_feedback", "swing_position_feedback"):
        if cfg.terrain.enabled and np.any(np.asarray(getattr(opts, name)) != 0):
            # on a world of stairs the swing follows the planner's polynomial (swing.terrain_swing_pose), the path R3
            # checked, and the feet stand on the last footsteps at the end (no swing leg there)
            raise ConfigError(f"mjx.{name} = {np.asarray(getattr(opts, name)).tolist()}: with terrain.enabled = true "
                              "the swing follows the planner's checked path; use 0")
    if opts.observer_zmp == "model_corrected" and cfg.robust.compensation != "observer":
        # the correction changes only what the observer of Sect. 7.5 is fed; without it the option would do nothing
        raise ConfigError(f"mjx.observer_zmp = 'model_corrected' with robust.compensation = "
                          f"{cfg.robust.compensation!r}: it corrects the observer's measurement; use compensation = "
                          "'observer' or observer_zmp = 'measured'")
    if opts.observer_zmp == "model_corrected" and not opts.ideal_zmp:
        raise ConfigError("mjx.observer_zmp = 'model_corrected' with mjx.ideal_zmp = false: the correction is the ideal "
                          "ZMP of the commanded motion; set ideal_zmp = true or observer_zmp = 'measured'")
    if cfg.two_mass.enabled and (opts.feedback != "none" or cfg.robust.compensation == "observer"):
        # the measured CoM and CoP are the whole body's, not the primary mass's state that the two-mass MPC runs on
        raise ConfigError(f"two_mass.enabled = true with mjx.feedback = {opts.feedback!r}, robust.compensation = "
                          f"{cfg.robust.compensation!r}: the MJX rollout runs the two-mass scheme open loop only "
                          "(feedback = 'none', no observer)")


# --------------------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------------------
def from_dict(data: Mapping[str, Any], *, base: Mjx | None = None) -> Mjx:
    """An :class:`Mjx` from the ``[mjx]`` table, over ``base``; unknown keys are errors."""
    base = base or Mjx()
    names = [f.name for f in dataclasses.fields(Mjx)]
    values = {n: getattr(base, n) for n in names}
    for key, value in data.items():
        if key not in names:
            raise config.unknown_key("key in [mjx]:", key, names)
        values[key] = np.asarray(value, dtype=float) if isinstance(value, list) else value
    return Mjx(**values)


def _dumps(data: Mapping[str, Any]) -> str:
    """TOML text of a config dict: top-level keys, then one table per section."""
    lines = [f"{k} = {config.toml_value(v)}" for k, v in data.items() if not isinstance(v, Mapping)]
    for name, table in data.items():
        if isinstance(table, Mapping):
            lines += ["", f"[{name}]"] + [f"{k} = {config.toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _merge(base: dict, top: Mapping) -> dict:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in base.items()}
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def _resolve_files(data: dict, origin: Path | None, seen: tuple[str, ...] = ()) -> dict:
    """Merge ``extends`` chains through files (each may hold ``[mjx]``); a preset parent stays as ``extends``."""
    parent = data.get("extends")
    if not isinstance(parent, str) or parent in config.preset_names():
        return data
    if parent in seen:
        raise ConfigError(f"extends = {parent!r}: circular chain {' -> '.join(seen + (parent,))}")
    path = Path(parent)
    if not path.is_absolute() and origin is not None:
        path = origin.parent / path
    if not path.exists():
        raise ConfigError(f"extends = {parent!r}: neither a preset ({', '.join(config.preset_names())}) nor an existing file")
    parent_data = _resolve_files(tomllib.loads(path.read_text()), path, seen + (parent,))
    child = {k: v for k, v in data.items() if k != "extends"}
    merged = _merge({k: v for k, v in parent_data.items() if k != "extends"}, child)
    if "extends" in parent_data:
        merged = {"extends": parent_data["extends"], **merged}
    return merged


def loads(text: str, *, origin: Path | None = None) -> tuple[Config, Mjx]:
    """(Config, Mjx) from the TOML text of an MJX experiment config."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f"{origin}: " if origin else ""
        raise ConfigError(f"{where}invalid TOML: {exc}") from None
    data = _resolve_files(data, origin)
    table = data.pop("mjx", {})
    if not isinstance(table, Mapping):
        raise ConfigError(f"mjx: must be a table of settings, got {table!r}")
    cfg = config.loads(_dumps(data), origin=origin)
    opts = from_dict(table)
    validate(cfg, opts)
    return cfg, opts


def load(path: str | Path) -> tuple[Config, Mjx]:
    """Load and validate an MJX experiment config file: (Config, Mjx)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    text = config.read_text(path)  # unreadable or not UTF-8: a ConfigError that names the file
    try:
        return loads(text, origin=path)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def to_dict(opts: Mjx) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(opts):
        value = getattr(opts, f.name)
        if isinstance(value, np.ndarray) or hasattr(value, "shape"):
            arr = np.asarray(value)
            value = arr.tolist() if arr.ndim else arr.item()
        out[f.name] = value
    return out


def to_toml(cfg: Config, opts: Mjx) -> str:
    """The resolved config with its ``[mjx]`` table; :func:`loads` rebuilds both."""
    return config.to_toml(cfg) + "\n[mjx]\n" + "".join(f"{k} = {config.toml_value(v)}\n" for k, v in to_dict(opts).items())


def override(cfg: Config, opts: Mjx, changes: Mapping[str, Any]) -> tuple[Config, Mjx]:
    """Dotted-key changes to either part (``{"mjx.push_force": 30, "mpc.control_horizon": 1.0}``)."""
    core = {k: v for k, v in changes.items() if not k.startswith("mjx.")}
    mine = {k[4:]: v for k, v in changes.items() if k.startswith("mjx.")}
    cfg = config.override(cfg, core) if core else cfg
    opts = from_dict(mine, base=opts) if mine else opts
    validate(cfg, opts)
    return cfg, opts


def stack(options: list[Mjx]) -> Mjx:
    """Stack options that share every static field into one batched Mjx (leading axis on traced leaves)."""
    return config.stack(options, what="Mjx")


