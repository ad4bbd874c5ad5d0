"""Typed, frozen configuration: sections as pytrees, TOML loading, validation and presets.

A :class:`Config` holds one section per concern. In each section, *static* fields (sample
counts, horizons, option names, solver caps) live in the pytree metadata and select the
compiled program; *traced* fields (heights, sizes, gains, r, disturbances) are leaves that
can be vmapped and differentiated. Every value is checked when a config is built from
user input, before anything is traced; the error names the field, the value and the rule.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import dataclasses
import difflib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ismpc_jax._pytree import field, is_static, pytree_dataclass, static_field
from ismpc_jax.errors import ConfigError  # defined there so that qp.settings raises it without importing config
from ismpc_jax.qp.settings import Settings as Solver  # the [solver] section: the QP solver's own settings

__all__ = [
    "ConfigError",
    "Robot",
    "Gait",
    "Mpc",
    "Solver",
    "Reference",
    "Footsteps",
    "Simulation",
    "FootstepPlacement",
    "Robust",
    "Disturbance",
    "Terrain",
    "TwoMass",
    "Config",
    "load",
    "loads",
    "preset",
    "preset_names",
    "preset_path",
    "find_config",
    "read_toml",
    "read_text",
    "check_footstep_capacity",
    "PRESET_KINDS",
    "from_dict",
    "to_dict",
    "to_toml",
    "override",
    "stack",
    "cast",
    "SECTIONS",
    "toml_value",
]


# True while ``override(..., batch=True)`` builds sections whose fields carry one leading batch axis
_BATCHED: contextvars.ContextVar[bool] = contextvars.ContextVar("ismpc_config_batched", default=False)
_SCALAR_TYPES = ("float", "int")  # annotations of the fields that hold one number


# --------------------------------------------------------------------------------------
# rules: each returns None when the value is valid, otherwise the rule it breaks
# --------------------------------------------------------------------------------------
Rule = Callable[[Any], "str | None"]


def _concrete(value: Any) -> np.ndarray | None:
    """Value as a float array, or None when it is a tracer (no check is possible then)."""
    try:
        return np.asarray(value, dtype=float)
    except Exception:  # jax tracers, abstract values
        return None


def _example(rule: Rule, violation: Any) -> Rule:
    """Attach a value that breaks the rule (the config tests exercise every rule with it)."""
    rule.violation = violation  # type: ignore[attr-defined]
    return rule


def _numeric(pred: Callable[[np.ndarray], np.ndarray], text: str, violation: Any) -> Rule:
    def rule(value: Any) -> str | None:
        if isinstance(value, bool):
            return f"must be a number ({text}), not a boolean"
        if isinstance(value, str):
            return f"must be a number ({text}), not a string"
        arr = _concrete(value)
        if arr is None:
            return None
        if not np.all(np.isfinite(arr)):
            return "must be finite" if text == "finite" else f"must be finite and {text}"
        return None if np.all(pred(arr)) else f"must be {text}"

    return _example(rule, violation)


positive = _numeric(lambda a: a > 0, "> 0", 0.0)
nonnegative = _numeric(lambda a: a >= 0, ">= 0", -1.0)
finite = _numeric(lambda a: np.ones_like(a, bool), "finite", float("nan"))
open_unit = _numeric(lambda a: (a > 0) & (a < 1), "in (0, 1)", 1.0)
unit_closed = _numeric(lambda a: (a >= 0) & (a <= 1), "in [0, 1]", 1.5)
half_turn = _numeric(lambda a: (a > 0) & (a <= math.pi), "in (0, pi] rad", 4.0)
negative = _numeric(lambda a: a < 0, "< 0", 1.0)


def _integer(minimum: int) -> Rule:
    def rule(value: Any) -> str | None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            return f"must be an integer >= {minimum}"
        return None if value >= minimum else f"must be an integer >= {minimum}"

    return _example(rule, minimum - 1)


positive_int = _integer(1)
nonnegative_int = _integer(0)


def choice(*options: str) -> Rule:
    def rule(value: Any) -> str | None:
        if value in options:
            return None
        near = difflib.get_close_matches(str(value), options, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        return f"must be one of {', '.join(repr(o) for o in options)}{hint}"

    return _example(rule, options[0][:-1] + "x")


def _boolean(value: Any) -> str | None:
    return None if isinstance(value, (bool, np.bool_)) else "must be true or false"


boolean = _example(_boolean, "yes")


def _name(value: Any) -> str | None:
    return None if isinstance(value, str) and value else "must be a non-empty string"


name_rule = _example(_name, "")


def vector(length: int | None = None, elem: Rule = finite, min_length: int = 1) -> Rule:
    def rule(value: Any) -> str | None:
        arr = _concrete(value)
        if arr is None:
            return None
        if arr.ndim != 1:
            return f"must be a 1-D list of numbers, got shape {arr.shape}"
        if length is not None and arr.shape[0] != length:
            return f"must have exactly {length} entries, got {arr.shape[0]}"
        if arr.shape[0] < min_length:
            return f"must have at least {min_length} entr{'y' if min_length == 1 else 'ies'}, got {arr.shape[0]}"
        msg = elem(arr)
        return None if msg is None else f"entries {msg}"

    bad = [elem.violation] * (length or max(min_length, 1))  # type: ignore[attr-defined]
    return _example(rule, bad)


def _param(default: Any, rule: Rule, doc: str, *, static: bool = False) -> Any:
    meta = {"rule": rule, "doc": doc}
    if isinstance(default, (list, np.ndarray)):
        arr = np.asarray(default, dtype=float)
        factory = lambda arr=arr: arr.copy()  # noqa: E731
        if static:
            raise TypeError("static fields must be hashable")
        return field(default_factory=factory, metadata=meta)
    if static:
        return static_field(default, metadata=meta)
    return field(default, metadata=meta)


def _traced(default: Any, rule: Rule, doc: str) -> Any:
    return _param(default, rule, doc)


def _static(default: Any, rule: Rule, doc: str) -> Any:
    return _param(default, rule, doc, static=True)


class _Section:
    """Base of every config section: validates its fields at construction."""

    section: str = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in _SCALAR_TYPES:
                self._check_scalar(f, value)
            if isinstance(value, (list, tuple)) and not is_static(f):
                value = np.asarray(value, dtype=float)
                object.__setattr__(self, f.name, value)
            if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and not is_static(f):
                # traced numbers are floats; integers from TOML are promoted
                if f.metadata.get("rule") not in (positive_int, nonnegative_int):
                    value = float(value)
                    object.__setattr__(self, f.name, value)
            rule = f.metadata.get("rule")
            if rule is not None:
                msg = rule(value)
                if msg is not None:
                    raise ConfigError(f"{self.section}.{f.name} = {_show(value)}: {msg}")
        self._check()

    def _check_scalar(self, f: dataclasses.Field, value: Any) -> None:
        """A field of one number given a list: rejected (a batch is built with ``stack``, not by lists)."""
        if isinstance(value, (str, bool)) or _concrete(value) is None and not isinstance(value, (list, tuple)):
            return
        try:
            ndim = np.ndim(value)
        except Exception:  # noqa: BLE001 - ragged lists
            ndim = 2
        allowed = 1 if (_BATCHED.get() and not is_static(f)) else 0
        if ndim > allowed:
            raise ConfigError(f"{self.section}.{f.name} = {_show(value)}: must be a single number, not a list "
                              f"(to run several values, batch configs with config.stack or sweep over the field)")

    def _check(self) -> None:
        """Cross-field rules of this section."""

    def _fail(self, name: str, msg: str) -> None:
        raise ConfigError(f"{self.section}.{name} = {_show(getattr(self, name))}: {msg}")


def _show(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"  # as TOML spells it
    if isinstance(value, np.ndarray):  # one line, also for a batch (errors are one line)
        return " ".join(np.array2string(value, separator=", ", threshold=8).split())
    return repr(value)


def _is_multiple(value: float, step: float, tol: float = 1e-9) -> bool:
    ratio = value / step
    return abs(ratio - round(ratio)) <= tol * max(1.0, abs(ratio))


# Public names of the section-building helpers for modules that declare config sections of their own
# (sim/options); this module keeps its private spellings so that its many definitions stay unchanged.
Section = _Section
traced_param = _traced
static_param = _static
numeric_rule = _numeric
is_multiple = _is_multiple


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
@pytree_dataclass
class Robot(_Section):
    """Physical parameters of the LIP and of the feet."""

    section = "robot"
    name: str = _static("hrp4", name_rule, "robot name")
    com_height: float = _traced(0.78, positive, "constant CoM height z̄_c [m]")
    gravity: float = _traced(9.81, positive, "gravity g [m/s²]")
    mass: float = _traced(39.0, positive, "total mass m [kg], converts forces into w = F/m")
    zmp_box_x: float = _traced(0.04, positive, "ZMP admissible region d_{x,z} [m], sagittal")
    zmp_box_y: float = _traced(0.04, positive, "ZMP admissible region d_{y,z} [m], coronal")
    foot_length: float = _traced(0.22, positive, "sole length [m] (simulation, plots)")
    foot_width: float = _traced(0.12, positive, "sole width [m] (simulation, plots)")

    def _check(self) -> None:
        for box, foot in (("zmp_box_x", "foot_length"), ("zmp_box_y", "foot_width")):
            b, f = _concrete(getattr(self, box)), _concrete(getattr(self, foot))
            if b is not None and f is not None and np.any(b > f + 1e-12):  # also for batched values
                self._fail(box, f"must not exceed robot.{foot} = {_show(getattr(self, foot))}")


@pytree_dataclass
class Gait(_Section):
    """Footstep timing (5.1), support split and kinematic limits (5.3)."""

    section = "gait"
    timing: str = _static("rule", choice("rule", "fixed"), "step timing: rule (5.1) or fixed duration")
    cruise_velocity: float = _traced(0.15, positive, "cruise velocity v̄ [m/s]")
    cruise_step_duration: float = _traced(0.8, positive, "cruise step duration T̄_s [s]")
    cruise_step_length: float = _traced(0.12, positive, "cruise step length L̄_s [m] (= v̄ T̄_s)")
    timing_alpha: float = _traced(0.1, positive, "timing rule constant α [m/s], ΔL = α ΔT")
    step_duration: float = _traced(0.8, positive, "step duration T_s [s] when timing = 'fixed'")
    single_support_fraction: float = _traced(0.6, open_unit, "fraction of each step in single support")
    initial_double_support: float = _traced(0.0, nonnegative, "initial double support [s] before the first step; 0: one step's double support")
    coronal_distance: float = _traced(0.18, positive, "reference coronal distance ℓ between the feet [m]")
    kinematic_box_x: float = _traced(0.3, positive, "kinematically admissible region d_{k,x} [m]")
    kinematic_box_y: float = _traced(0.07, positive, "kinematically admissible region d_{k,y} [m]")
    max_step_rotation: float = _traced(math.pi / 8, half_turn, "θ_max, largest rotation between consecutive footsteps [rad]")
    step_height: float = _traced(0.05, nonnegative, "swing-foot apex height [m]")
    first_support: str = _static("right", choice("left", "right"), "foot that supports the first step")
    footstep_solver: str = _static("closed_form", choice("closed_form", "qp"),
                                   "the Sect. 5.1.2 QPs separate by footstep: solve them in closed form, or with our QP solver")

    def _check(self) -> None:
        v, t, length = (_concrete(x) for x in (self.cruise_velocity, self.cruise_step_duration, self.cruise_step_length))
        if v is not None and t is not None and length is not None and np.any(np.abs(v * t - length) > 1e-6 * np.maximum(1.0, length)):
            self._fail(
                "cruise_step_length",
                f"must equal cruise_velocity × cruise_step_duration = {float(np.ravel(v * t)[0]):.6g} (v̄ = L̄_s / T̄_s)",
            )
        ell, dky = _concrete(self.coronal_distance), _concrete(self.kinematic_box_y)
        if ell is not None and dky is not None and np.any(dky / 2 >= ell):
            self._fail("kinematic_box_y", f"must be < 2 ℓ = {2 * float(np.ravel(ell)[0]):.6g}, or the feet may cross")


@pytree_dataclass
class Mpc(_Section):
    """Sampling, horizons and the tail of the stability constraint (static: they fix shapes)."""

    section = "mpc"
    scheme: str = _static("ismpc", choice("ismpc", "standard"), "IS-MPC, or the standard MPC baseline of Sect. 5.6.4")
    sampling_time: float = _static(0.01, positive, "MPC sampling time δ [s]")
    control_horizon: float = _static(1.6, positive, "control horizon T_c [s], a multiple of δ")
    preview_horizon: float = _static(3.2, positive, "preview horizon T_p [s], a multiple of δ, ≥ T_c")
    tail: str = _static("anticipative", choice("truncated", "periodic", "anticipative", "anticipative_velocity"),
                        "tail of the stability constraint; 'anticipative' is the position form (5.29) of Props. 4-5")
    residual_tail: str = _static("truncated", choice("truncated", "periodic"), "tail after T_p for the anticipative tail")
    max_footsteps: int = _static(8, positive_int, "largest number of footsteps in the preview horizon")
    resolve_period: float = _static(0.0, nonnegative, "re-solve period [s]; 0: every δ")
    jerk_weight: float = _traced(1.0, positive, "weight of ‖CoM jerk‖² in the standard MPC baseline")

    def _check(self) -> None:
        d = self.sampling_time
        for name in ("control_horizon", "preview_horizon"):
            value = getattr(self, name)
            if not _is_multiple(value, d):
                self._fail(name, f"must be a positive multiple of mpc.sampling_time = {d}")
        if self.preview_horizon < self.control_horizon - 1e-12:
            self._fail("preview_horizon", f"must be >= mpc.control_horizon = {self.control_horizon}")
        if self.resolve_period > 0:
            if self.resolve_period > d + 1e-12:
                self._fail("resolve_period", f"must be <= mpc.sampling_time = {d}")

    @property
    def control_samples(self) -> int:
        """C, samples in the control horizon."""
        return int(round(self.control_horizon / self.sampling_time))

    @property
    def preview_samples(self) -> int:
        """P, samples in the preview horizon."""
        return int(round(self.preview_horizon / self.sampling_time))

    @property
    def period(self) -> float:
        """Re-solve period [s]."""
        return self.resolve_period if self.resolve_period > 0 else self.sampling_time


@pytree_dataclass
class Reference(_Section):
    """High-level reference velocities (v_x, v_y, ω), piecewise constant from each time on."""

    section = "reference"
    times: np.ndarray = _traced([0.0], vector(elem=nonnegative), "start times of the pieces [s], increasing, first = 0")
    vx: np.ndarray = _traced([0.2], vector(), "sagittal velocity v_x [m/s] per piece (robot frame)")
    vy: np.ndarray = _traced([0.0], vector(), "coronal velocity v_y [m/s] per piece (robot frame)")
    omega: np.ndarray = _traced([0.0], vector(), "angular velocity ω [rad/s] per piece")

    def _check(self) -> None:
        arrs = [_concrete(getattr(self, n)) for n in ("times", "vx", "vy", "omega")]
        if any(a is None for a in arrs):
            return
        n = arrs[0].shape[-1]
        for name, arr in zip(("vx", "vy", "omega"), arrs[1:]):
            if arr.shape[-1] != n:
                self._fail(name, f"must have one entry per reference.times entry ({n}), got {arr.shape[-1]}")
        t = arrs[0]
        if np.any(np.abs(t[..., 0]) > 0):
            self._fail("times", "must start at 0")
        if np.any(np.diff(t, axis=-1) <= 0):
            self._fail("times", "must be strictly increasing")


@pytree_dataclass
class Footsteps(_Section):
    """Where footsteps come from: the generator of Sect. 5.1, or a given sequence."""

    section = "footsteps"
    mode: str = _static("generated", choice("generated", "given", "planned"),
                        "generated from the reference, given, or planned on the terrain's map (needs terrain.enabled)")
    x: np.ndarray = _traced([], vector(min_length=0), "given footstep x positions [m] (mode = 'given')")
    y: np.ndarray = _traced([], vector(min_length=0), "given footstep y positions [m] (mode = 'given')")
    theta: np.ndarray = _traced([], vector(min_length=0), "given footstep orientations [rad]; empty: all 0")

    def _check(self) -> None:
        x, y, th = (_concrete(v) for v in (self.x, self.y, self.theta))
        if x is None or y is None or th is None:
            return
        if self.mode == "given":
            if x.shape[-1] == 0:
                self._fail("x", "must list at least one footstep when footsteps.mode = 'given'")
        if y.shape[-1] != x.shape[-1]:
            self._fail("y", f"must have as many entries as footsteps.x ({x.shape[-1]}), got {y.shape[-1]}")
        if th.shape[-1] not in (0, x.shape[-1]):
            self._fail("theta", f"must be empty or have as many entries as footsteps.x ({x.shape[-1]}), got {th.shape[-1]}")


@pytree_dataclass
class Simulation(_Section):
    """Closed-loop run: duration and initial state."""

    section = "simulation"
    duration: float = _static(10.0, positive, "simulated time [s]")
    initial_com: np.ndarray = _traced([0.0, 0.0], vector(2), "initial CoM (x_c, y_c) [m]")
    initial_com_velocity: np.ndarray = _traced([0.0, 0.0], vector(2), "initial CoM velocity [m/s]")
    initial_zmp: np.ndarray = _traced([0.0, 0.0], vector(2), "initial ZMP (x_z, y_z) [m]")
    seed: int = _static(0, nonnegative_int, "random seed for anything stochastic")


@pytree_dataclass
class FootstepPlacement(_Section):
    """Automatic footstep placement (Ch. 6)."""

    section = "footstep_placement"
    automatic: bool = _static(False, boolean, "footsteps in the control horizon are decision variables")
    orientations: bool = _static(False, boolean, "orientations are decision variables too (Sect. 6.3)")
    objective: str = _static("candidates", choice("candidates", "goal"), "track candidate footsteps, or walk to a goal")
    weight: float = _traced(1e4, positive, "β, weight of footstep deviation (or goal distance) in the cost")
    orientation_weight: float = _traced(1e2, nonnegative, "weight of orientation deviation when orientations are variables [1/rad²]")
    max_moving: int = _static(3, positive_int, "footstep slots that are decision variables (those landing within T_c)")
    goal: np.ndarray = _traced([0.0, 0.0, 0.0], vector(3), "goal pose (x, y, θ) for objective = 'goal'")
    goal_tolerance: float = _traced(0.05, positive, "radius of the goal region [m]")
    goal_time: float = _traced(0.0, nonnegative, "deadline by which an experiment checks that the goal region is reached [s] "
                                                "(experiments/fig6_afp_walks.py); the controller does not use it; 0: none")
    reduced_zmp_box_x: float = _traced(0.0, nonnegative, "d̃_{x,z} of Sect. 6.3 [m]; 0: d_{x,z}/√2")
    reduced_zmp_box_y: float = _traced(0.0, nonnegative, "d̃_{y,z} of Sect. 6.3 [m]; 0: d_{y,z}/√2")
    reduced_kinematic_box_x: float = _traced(0.0, nonnegative, "d̃_{x,f} of Sect. 6.3 [m]; 0: d_{k,x}")
    reduced_kinematic_box_y: float = _traced(0.0, nonnegative, "d̃_{y,f} of Sect. 6.3 [m]; 0: d_{k,y}")


@pytree_dataclass
class Robust(_Section):
    """Robust IS-MPC (Ch. 7): compensation, ZMP restriction and observer."""

    section = "robust"
    compensation: str = _static("none", choice("none", "known", "observer"), "disturbance compensation in (7.3)-(7.4)")
    restriction: str = _static("none", choice("none", "linear", "saturated"), "ZMP restriction R(t), (7.8)")
    restriction_slope: float = _traced(0.0, nonnegative, "r, slope of R(t) = r t [m/s]")
    restriction_margin: float = _traced(0.0, nonnegative, "saturated R(t) = min(r t, d/2 - margin) [m]")
    disturbance_range: float = _traced(0.0, nonnegative, "Δ_max, bound on |w - w_m| [m/s²]")
    observer_poles: np.ndarray = _traced([-20.0, -21.0, -22.0, -23.0, -24.0], vector(5, elem=negative),
                                         "observer poles [1/s] (continuous time; the first four on (x_c, ẋ_c, w, ẇ), the last on x_z)")
    observer_rate: bool = _static(False, boolean,
                                  "also compensate the estimated ẇ: w in (7.3) becomes ŵ + ŵ̇/η, the bounded solution (4.17) for a ramp")
    slope_rule: str = _static("given", choice("given", "prop7", "corollary1"),
                              "r from restriction_slope, from (7.11) (Prop. 7), or from (7.21) (Corollary 1) with Δ_max = disturbance_range")
    tail_velocity_max: float = _traced(0.0, nonnegative, "v_z^max of the tail error bound (7.19) [m/s]; 0: 𝒯_max = 0")


@pytree_dataclass
class Disturbance(_Section):
    """Disturbance on the CoM of the perturbed LIP (3.13) in the closed loop, and what the controller sees (Ch. 7).

    The components add up (``disturbances.from_config``); forces become w = F/m with robot.mass.
    """

    section = "disturbance"
    force: np.ndarray = _traced([0.0, 0.0], vector(2), "constant force (F_x, F_y) [N] from onset on")
    onset: float = _traced(0.0, nonnegative, "time the constant and the sinusoidal force start [s]")
    ramp: float = _traced(0.0, nonnegative, "time over which they fade in [s]; 0: a step")
    sinusoid_force: np.ndarray = _traced([0.0, 0.0], vector(2), "amplitude of a sinusoidal force per axis [N]")
    sinusoid_frequency: float = _traced(0.0, nonnegative, "its angular frequency [rad/s]")
    sinusoid_phase: np.ndarray = _traced([0.0, 0.0], vector(2), "its phase per axis [rad]")
    slope_angle: float = _traced(0.0, finite, "ground inclination [rad]; w = g sin(angle) along slope_heading (downhill)")
    slope_heading: float = _traced(0.0, finite, "downhill direction in the world frame [rad]")
    push_time: float = _traced(0.0, nonnegative, "time of an impulsive push [s]")
    push_angle: float = _traced(0.0, finite, "direction of the push in the world frame [rad]")
    push_velocity: float = _traced(0.0, nonnegative, "CoM velocity change of the push [m/s] (impulse / mass); 0: none")
    random: str = _static("none", choice("none", "constant", "walk"),
                          "bounded random variation (7.1): none, about a constant mid-range, or a mid-range random walk obeying (7.2)")
    random_range: float = _traced(0.0, nonnegative, "Δ_max of the random variation [m/s²]: |w − w_m| and |w_m^{k+1} − w_m^k| ≤ Δ_max")
    random_bias: float = _traced(0.5, unit_closed, "share of Δ_max drawn once per run (a persistent offset, and the trend of the walk)")
    random_limit: float = _traced(1.0, nonnegative, "bound on the random walk's mid-range |w_m| [m/s²] (it reflects there)")
    seen: str = _static("true", choice("true", "midrange", "affine", "none"),
                        "what the controller is told: the true w, the mid-range w_m^k (7.1), gain·w + bias, or nothing")
    seen_gain: np.ndarray = _traced([1.0, 1.0], vector(2), "gain per axis of seen = 'affine'")
    seen_bias: np.ndarray = _traced([0.0, 0.0], vector(2), "bias per axis of seen = 'affine' [m/s²]")

    def _check(self) -> None:
        if self.random == "walk":
            limit, delta = _concrete(self.random_limit), _concrete(self.random_range)
            if limit is not None and delta is not None and np.any(limit < delta):
                self._fail("random_limit", f"must be >= disturbance.random_range = {_show(self.random_range)} (the walk reflects there)")


def _matrix_rule(columns: int, rows: int | None, what: str) -> Rule:
    def rule(value: Any) -> str | None:
        arr = _concrete(value)
        if arr is None or arr.size == 0:
            return None
        if arr.ndim != 2 or arr.shape[1] != columns or (rows is not None and arr.shape[0] != rows):
            return f"must be {what}, got shape {arr.shape}"
        return None if np.all(np.isfinite(arr)) else "entries must be finite"

    return _example(rule, [[float("nan")] * columns] * (rows or 1))


_boxes_rule = _matrix_rule(5, None, "a list of rows [x_min, y_min, x_max, y_max, top]")
_start_rule = _matrix_rule(4, 2, "two rows [x, y, z, θ], the left foot then the right")


@pytree_dataclass
class Terrain(_Section):
    """Uneven ground (Ch. 8): box ZMP constraint and the tree footstep planner."""

    section = "terrain"
    enabled: bool = _static(False, boolean, "3D LIP on a world of stairs")
    vertical_zmp_box: float = _traced(0.03, positive, "d_{z,z} [m]")
    height_weight: float = _traced(1.0, nonnegative, "β on (z_z - z_f)² in the 3D cost")
    planner_alpha: float = _traced(1.0, nonnegative, "α in the planner metric γ")
    max_height_step: float = _traced(0.08, positive, "Δz_max [m]")
    swing_height_min: float = _traced(0.02, positive, "h_min [m]")
    swing_height_max: float = _traced(0.12, positive, "h_max [m]")
    swing_height_increment: float = _traced(0.02, positive, "Δh [m]")
    map_resolution: float = _traced(0.02, positive, "elevation-map cell size [m]")
    goal_radius: float = _traced(0.5, positive, "goal region radius [m]")
    max_iterations: int = _static(5000, positive_int, "planner iteration cap i_max")
    planner_step_lengths: np.ndarray = _traced([-0.1, 0.0, 0.1, 0.2, 0.3, 0.35], vector(),
                                               "sagittal displacements [m] of the planner's primitives U from the support "
                                               "foot (Fig. 8.1), each at three coronal distances and three rotations")
    footstep_heights: np.ndarray = _traced([], vector(min_length=0),
                                           "z_f of the given footsteps [m], one per footsteps.x entry; empty: all 0")
    swing_apexes: np.ndarray = _traced([], vector(min_length=0, elem=nonnegative),
                                       "apex h [m] of the swing onto each given footstep, above the higher end (the planner's "
                                       "choice, Sect. 8.1), one per footsteps.x entry; empty: gait.step_height")
    com_displacement: float = _traced(0.0, nonnegative, "Δx_c, largest expected CoM offset from the support foot's centre [m] (d̃ of (8.1))")
    min_com_height: float = _traced(0.0, nonnegative, "z_c^min, least expected CoM height above the ZMP box [m] (d̃ of (8.1)); 0: robot.com_height")
    vertical_tail: str = _static("anticipative", choice("anticipative", "truncated", "periodic"),
                                 "tail of the z stability constraint (8.2); 'periodic' is refused (Sect. 8.2)")
    world: str = _static("", choice("", "stairs", "ditch"),
                         "a named world of Sect. 8.3 for footsteps.mode = 'planned' (its map, start, goal); '': the boxes below")
    boxes: np.ndarray = _traced([], _boxes_rule, "the map's boxes, rows [x_min, y_min, x_max, y_max, top] [m] (world = '')")
    map_origin: np.ndarray = _traced([0.0, 0.0], vector(2), "the map's lower corner (x, y) [m] (world = '')")
    map_size: np.ndarray = _traced([1.0, 1.0], vector(2, elem=positive), "the map's extent (x, y) [m] (world = '')")
    start: np.ndarray = _traced([], _start_rule, "initial feet [[x, y, z, θ] left, [x, y, z, θ] right] [m, rad] (world = '')")
    goal: np.ndarray = _traced([0.0, 0.0], vector(2), "centre (x, y) of the planner's goal disc [m] (world = '')")

    def _check(self) -> None:
        boxes = _concrete(self.boxes)
        if boxes is not None and boxes.size:
            for i, row in enumerate(boxes.reshape(-1, 5)):
                if row[2] <= row[0] or row[3] <= row[1]:
                    raise ConfigError(f"terrain.boxes[{i}] = {row.tolist()}: must have x_max > x_min and y_max > y_min "
                                      "(a box of positive size)")
        if self.vertical_tail == "periodic":
            # Sect. 8.2: the periodic tail assumes a cyclic motion, which the CoM height does not have
            self._fail("vertical_tail", "the periodic tail is not allowed for z: the vertical CoM motion, unlike the "
                                        "horizontal one, cannot be expected to be cyclic (Sect. 8.2); use 'anticipative' "
                                        "(the default) or 'truncated'")


@pytree_dataclass
class TwoMass(_Section):
    """Two-mass model (Ch. 9): IS-MPC on a primary mass at robot.com_height and the swing leg (fixed or placed footsteps)."""

    section = "two_mass"
    enabled: bool = _static(False, boolean, "use the two-mass model")
    secondary_mass_fraction: float = _traced(0.3, _numeric(lambda a: (a >= 0) & (a < 1), "in [0, 1)", 1.0),
                                             "m / (m + M), the swing leg's share of the total mass")
    velocity_gain: float = _traced(10.0, nonnegative, "k_v on (ẋ_M - v_x)²")
    swing_apex: float = _traced(0.02, nonnegative, "z_m^max [m] of the secondary mass's parabola (9.2)")


SECTIONS: dict[str, type] = {
    "robot": Robot,
    "gait": Gait,
    "mpc": Mpc,
    "solver": Solver,
    "reference": Reference,
    "footsteps": Footsteps,
    "simulation": Simulation,
    "footstep_placement": FootstepPlacement,
    "robust": Robust,
    "terrain": Terrain,
    "two_mass": TwoMass,
    "disturbance": Disturbance,
}


@pytree_dataclass
class Config:
    """The whole configuration; each attribute is a section."""

    robot: Robot = field(default_factory=Robot)
    gait: Gait = field(default_factory=Gait)
    mpc: Mpc = field(default_factory=Mpc)
    solver: Solver = field(default_factory=Solver)
    reference: Reference = field(default_factory=Reference)
    footsteps: Footsteps = field(default_factory=Footsteps)
    simulation: Simulation = field(default_factory=Simulation)
    footstep_placement: FootstepPlacement = field(default_factory=FootstepPlacement)
    robust: Robust = field(default_factory=Robust)
    terrain: Terrain = field(default_factory=Terrain)
    two_mass: TwoMass = field(default_factory=TwoMass)
    disturbance: Disturbance = field(default_factory=Disturbance)

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name}: must be a {cls.__name__} section")
        self._check()

    def _check(self) -> None:
        g, m = self.gait, self.mpc
        d = m.sampling_time
        if g.timing == "fixed" and _concrete(g.step_duration) is not None:
            ts = np.asarray(g.step_duration, float)
            if np.any(ts < d - 1e-12):
                raise ConfigError(f"gait.step_duration = {_show(g.step_duration)}: must be >= mpc.sampling_time = {d}")
            tss = ts * np.asarray(g.single_support_fraction, float)
            if np.any(tss < d - 1e-12) or np.any(ts - tss < d - 1e-12):
                raise ConfigError(
                    f"gait.single_support_fraction = {_show(g.single_support_fraction)}: single and double support "
                    f"must each last at least mpc.sampling_time = {d} (step_duration = {_show(g.step_duration)})"
                )
        if g.timing == "rule" and _concrete(g.cruise_step_duration) is not None:
            if np.any(np.asarray(g.cruise_step_duration, float) < d - 1e-12):
                raise ConfigError(f"gait.cruise_step_duration = {_show(g.cruise_step_duration)}: must be >= mpc.sampling_time = {d}")
        if self.simulation.duration < d - 1e-12:
            raise ConfigError(f"simulation.duration = {self.simulation.duration!r}: must be >= mpc.sampling_time = {d}")
        self._check_two_mass()
        if self.footsteps.mode == "planned" and not self.terrain.enabled:
            raise ConfigError("footsteps.mode = 'planned': needs terrain.enabled = true (the footstep planner of "
                              "Sect. 8.1 plans on the terrain's map, for the 3-D IS-MPC)")
        if not self.solver.warm_start:  # read nowhere: the closed loop always warm-starts (ismpc's warm start)
            raise ConfigError("solver.warm_start = false: not implemented, the closed loop always warm-starts each "
                              "MPC step from the shifted previous solution; remove the setting (cold starts are "
                              "available through qp.solve without a warm_start argument)")
        duration, period = self.simulation.duration, m.period
        if not _is_multiple(duration, period):
            below = math.floor(duration / period) * period
            raise ConfigError(
                f"simulation.duration = {duration!r}: must be a whole number of MPC periods of {period:g} s "
                f"({'mpc.resolve_period' if m.resolve_period > 0 else 'mpc.sampling_time'}); the nearest valid "
                f"durations are {_round_g(below)} and {_round_g(below + period)} s")
        check_footstep_capacity(self)

    def speed_limit(self) -> float | None:
        """Largest reference speed [m/s] whose shortest step (5.1) leaves mpc.max_footsteps enough for T_p.

        None with traced values or fixed timing (the speed does not change the steps then); +inf when no
        speed is too fast.
        """
        g, m = self.gait, self.mpc
        vals = [_concrete(v) for v in (g.cruise_step_duration, g.cruise_velocity, g.timing_alpha)]
        if g.timing != "rule" or any(v is None for v in vals):
            return None
        if m.max_footsteps <= 2:
            return 0.0
        t_bar, v_bar, alpha = (float(np.min(v)) for v in vals)
        # ceil(T_p / T_s) + 2 <= M  ⇔  T_s >= T_p / (M − 2), with T_s rounded to δ (footsteps_in_preview)
        d = m.sampling_time
        samples = math.ceil(m.preview_horizon / (m.max_footsteps - 2) / d - 1e-9)
        shortest_allowed = (samples - 0.5) * d  # the shortest T_s that rounds to `samples` samples
        if shortest_allowed <= 0:
            return math.inf
        return max(0.0, t_bar * (alpha + v_bar) / shortest_allowed - alpha)

    def _check_two_mass(self) -> None:
        """The two-mass scheme is planar IS-MPC (fixed or placed footsteps); its parabola must keep z̈_m + g > 0."""
        tm = self.two_mass
        if not tm.enabled:
            return
        for name, value, bad, why in (
                ("terrain.enabled", self.terrain.enabled, True, "the two-mass scheme is planar"),
                ("mpc.scheme", self.mpc.scheme, "standard", "the two-mass scheme is IS-MPC (mpc.scheme = 'ismpc')")):
            if value == bad:
                raise ConfigError(f"two_mass.enabled = true with {name} = {value!r}: {why}")
        shortest, apex = self.shortest_step(), _concrete(tm.swing_apex)
        frac, gravity = _concrete(self.gait.single_support_fraction), _concrete(self.robot.gravity)
        if shortest is not None and apex is not None and frac is not None and gravity is not None:
            t_ss = shortest * float(np.min(frac))
            if np.any(8 * apex / t_ss**2 >= gravity):
                raise ConfigError(f"two_mass.swing_apex = {_show(tm.swing_apex)}: must be < g t_ss²/8 = "
                                  f"{float(np.min(gravity)) * t_ss**2 / 8:.6g} m (t_ss = {t_ss:.6g} s), "
                                  f"so that z̈_m + g > 0 on the parabola (9.2)")

    def shortest_step(self) -> float | None:
        """Shortest step duration [s] this config can produce, or None when traced."""
        g = self.gait
        if g.timing == "fixed":
            ts = _concrete(g.step_duration)
            return None if ts is None else float(np.min(ts))
        vals = [_concrete(v) for v in (g.cruise_step_duration, g.cruise_velocity, g.timing_alpha,
                                        self.reference.vx, self.reference.vy)]
        if any(v is None for v in vals):
            return None
        t_bar, v_bar, alpha, vx, vy = vals
        v_max = float(np.max(np.hypot(vx, vy)))
        return float(np.min(t_bar * (alpha + v_bar) / (alpha + v_max)))

    def footsteps_in_preview(self) -> int | None:
        """Footstep slots the preview window needs: ceil(T_p / shortest step) + 2."""
        shortest = self.shortest_step()
        if shortest is None:
            return None
        d = self.mpc.sampling_time
        shortest = max(d, round(shortest / d) * d)
        return int(math.ceil(self.mpc.preview_horizon / shortest - 1e-9)) + 2


def _round_g(x: float) -> str:
    return f"{round(x, 9):g}"


def check_footstep_capacity(cfg: Config) -> None:
    """mpc.max_footsteps must hold the footsteps of the preview; when the reference speed causes the
    shortage (the timing rule (5.1) shortens the steps), the error names the reference velocity first."""
    m = cfg.mpc
    needed = cfg.footsteps_in_preview()
    if needed is None or needed <= m.max_footsteps:
        return
    ref = cfg.reference
    speeds = np.hypot(np.asarray(ref.vx, float), np.asarray(ref.vy, float))
    limit = cfg.speed_limit()
    cruise = _concrete(cfg.gait.cruise_velocity)
    if limit is not None and limit >= float(np.max(cruise)) and np.max(speeds) > limit:  # fine at cruise speed
        name = "vx" if np.max(np.abs(np.asarray(ref.vx, float))) >= np.max(np.abs(np.asarray(ref.vy, float))) else "vy"
        kinematic = float(np.min(_concrete(cfg.gait.kinematic_box_x))) / 2
        raise ConfigError(
            f"reference.{name} = {_show(getattr(ref, name))}: a reference speed of {float(np.max(speeds)):.6g} m/s is "
            f"too fast for this gait: the timing rule (5.1) makes its steps {cfg.shortest_step():.4g} s long, so the "
            f"preview horizon of {m.preview_horizon:g} s holds {needed} footsteps and mpc.max_footsteps = "
            f"{m.max_footsteps} allows at most {limit:.4g} m/s (raise mpc.max_footsteps to {needed} to keep this "
            f"speed). Note that the kinematic constraint (5.3) lets a footstep advance at most "
            f"gait.kinematic_box_x / 2 = {kinematic:.4g} m per step.")
    raise ConfigError(
        f"mpc.max_footsteps = {m.max_footsteps}: too small, a preview horizon of {m.preview_horizon} s "
        f"can hold {needed} footsteps (current support, previous swing origin and the steps that start "
        f"in T_p) with the shortest step of this config; set it to >= {needed}"
    )


# --------------------------------------------------------------------------------------
# dict / TOML conversion
# --------------------------------------------------------------------------------------
def _field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _unknown(kind: str, key: str, valid: list[str]) -> ConfigError:
    near = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return ConfigError(f"unknown {kind} {key!r}{hint} Valid: {', '.join(valid)}")


unknown_key = _unknown  # public name (sim/options reports its unknown keys the same way)


def from_dict(data: Mapping[str, Any], *, base: Config | None = None) -> Config:
    """Build a validated Config from nested dicts (as parsed from TOML), over ``base``."""
    base = base or Config()
    sections = {}
    for key in data:
        if key == "extends":
            continue
        if key not in SECTIONS:
            raise _unknown("section", key, list(SECTIONS))
        if not isinstance(data[key], Mapping):
            raise ConfigError(f"{key}: must be a table of settings, got {_show(data[key])}")
    for name, cls in SECTIONS.items():
        current = getattr(base, name)
        values = {f: getattr(current, f) for f in _field_names(cls)}
        given = data.get(name, {})
        for key, value in given.items():
            if key not in values:
                raise _unknown(f"key in [{name}]:", key, _field_names(cls))
            values[key] = _from_toml_value(value)
        sections[name] = cls(**values) if given else current
    return Config(**sections)


def _from_toml_value(value: Any) -> Any:
    if isinstance(value, list):
        return np.asarray(value, dtype=float)
    return value


def to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    """Nested plain-Python dict of every setting (arrays become lists)."""
    out: dict[str, dict[str, Any]] = {}
    for name in SECTIONS:
        section = getattr(cfg, name)
        entries = {}
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if isinstance(value, np.ndarray) or hasattr(value, "shape"):
                arr = np.asarray(value)
                value = arr.tolist() if arr.ndim else arr.item()
            entries[f.name] = value
        out[name] = entries
    return out


def toml_value(value: Any) -> str:
    """One value in TOML syntax (bool, int, float, str, or a list of them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def to_toml(cfg: Config) -> str:
    """The resolved config as TOML text; ``loads(to_toml(cfg))`` rebuilds ``cfg``."""
    lines = ["# resolved ismpc-jax configuration"]
    for name, entries in to_dict(cfg).items():
        lines.append("")
        lines.append(f"[{name}]")
        for key, value in entries.items():
            lines.append(f"{key} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


def _deep_merge(base: dict, top: Mapping) -> dict:
    out = copy.deepcopy(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _resolve(data: dict, origin: Path | None, seen: tuple[str, ...] = ()) -> dict:
    parent = data.get("extends")
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise ConfigError(f"extends = {parent!r}: must be a preset name or a path to a TOML file")
    if parent in seen:
        raise ConfigError(f"extends = {parent!r}: circular chain {' -> '.join(seen + (parent,))}")
    if parent in preset_names():
        parent_origin = preset_path(parent)
    else:
        path = Path(parent)
        if not path.is_absolute() and origin is not None:
            path = origin.parent / path
        if not path.exists():
            raise ConfigError(f"extends = {parent!r}: neither a preset ({', '.join(preset_names())}) nor an existing file")
        if not path.is_file():
            raise ConfigError(f"extends = {parent!r}: {path} is a folder, not a TOML file")
        parent_origin = path
    try:
        parent_data = read_toml(parent_origin)
    except ConfigError as exc:
        raise ConfigError(f"extends = {parent!r}: {exc}") from None
    parent_data = _resolve(parent_data, parent_origin, seen + (parent,))
    child = {k: v for k, v in data.items() if k != "extends"}
    return _deep_merge({k: v for k, v in parent_data.items() if k != "extends"}, child)


def read_text(path: str | Path) -> str:
    """The text of a config-like file; missing, unreadable or not UTF-8 is a ConfigError naming the file (and line)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{path}: not UTF-8 text (byte {raw[exc.start]:#04x} at line {line}); "
                          "save the file as UTF-8") from None
    return text


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; any failure (missing, unreadable, not UTF-8, bad TOML) is a ConfigError
    naming the file, and the line where the parser gives one."""
    path = Path(path)
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends with "(at line L, column C)"
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def loads(text: str, *, origin: Path | None = None) -> Config:
    """Parse TOML text into a validated Config (``extends`` names a preset or a file)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f"{origin}: " if origin else ""
        raise ConfigError(f"{where}invalid TOML: {exc}") from None
    return from_dict(_resolve(data, origin))


def load(path: str | Path) -> Config:
    """Load and validate a TOML config file, or a preset given by name (``load("nao")``)."""
    path = find_config(path)
    data = read_toml(path)
    try:
        return from_dict(_resolve(data, path))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


_PRESETS = "presets"  # package folder of the shipped configs: robots at the top, mjx/, sweeps/, tune/ below
PRESET_KINDS = ("", "mjx", "sweeps", "tune")


def preset_names(kind: str = "") -> list[str]:
    """Names of the presets shipped in the package: core configs (``kind = ""``), or those of
    ``"mjx"`` experiments, ``"sweeps"`` specs or ``"tune"`` specs."""
    if kind not in PRESET_KINDS:
        raise ConfigError(f"preset kind {kind!r}: must be one of {', '.join(repr(k) for k in PRESET_KINDS)}")
    folder = resources.files("ismpc_jax") / _PRESETS
    if kind:
        folder = folder / kind
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_path(name: str) -> Path:
    """File of a shipped preset: ``"nao"``, ``"sweeps/verify_prop7"``, ``"mjx/mjx_nao_walk"``, ``"tune/…"``.

    The presets are installed as plain files (``pip install .`` unpacks them), so the path can be read and
    used as the origin of relative ``extends``/``base`` paths.
    """
    kind, _, stem = name.rpartition("/")
    names = preset_names(kind)
    if stem not in names:
        raise _unknown(f"{kind + ' ' if kind else ''}preset", stem, names)
    return Path(str(resources.files("ismpc_jax") / _PRESETS / kind / f"{stem}.toml"))


def find_config(name: str | Path, kind: str = "") -> Path:
    """The file of a config argument: an existing file, else a shipped preset of ``kind`` (an MJX
    experiment may also be a core preset); else a ConfigError listing the presets."""
    path = Path(name)
    if path.is_file():
        return path
    if path.exists():
        raise ConfigError(f"config {str(name)!r}: is a folder, not a TOML file")
    kinds = [kind, ""] if kind == "mjx" else [kind]
    for k in kinds:
        if str(name) in preset_names(k):
            return preset_path(f"{k}/{name}" if k else str(name))
    names = [n for k in kinds for n in preset_names(k)]
    raise ConfigError(f"config file {str(name)!r} does not exist, and it is not the name of a preset "
                      f"({', '.join(names) or 'none shipped'})")


def preset(name: str) -> Config:
    """An embedded preset by name, e.g. ``preset("hrp4")``."""
    path = preset_path(name)
    return from_dict(_resolve(read_toml(path), path))


def override(cfg: Config, changes: Mapping[str, Any], *, batch: bool = False) -> Config:
    """Apply dotted-key changes (``{"mpc.control_horizon": 1.0}``) with full validation.

    ``batch``: the changed traced fields may carry one leading batch axis (a field of one number takes a
    1-D array), to validate a batch of values in one call; the rules apply elementwise.
    """
    data: dict[str, dict[str, Any]] = {}
    for dotted, value in changes.items():
        section, _, key = dotted.partition(".")
        if not key:
            raise ConfigError(f"override {dotted!r}: expected 'section.key'")
        data.setdefault(section, {})[key] = value
    if not batch:
        return from_dict(data, base=cfg)
    with _batched():
        return from_dict(data, base=cfg)


@contextlib.contextmanager
def _batched():
    token = _BATCHED.set(True)
    try:
        yield
    finally:
        _BATCHED.reset(token)


def stack(configs: list[Config], what: str = "config") -> Config:
    """Stack configs (or any config-like pytrees, named ``what`` in errors) that share every static field (leading axis)."""
    import jax

    if not configs:
        raise ConfigError(f"stack: need at least one {what}")
    structure = jax.tree_util.tree_structure(configs[0])
    for i, c in enumerate(configs[1:], start=1):
        if jax.tree_util.tree_structure(c) != structure:
            raise ConfigError(f"stack: {what} {i} differs from {what} 0 in a static field; batch only traced fields")
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x, dtype=float) for x in xs]), *configs)


def cast(cfg: Config, dtype=None) -> Config:
    """Traced leaves as JAX arrays of one floating dtype (default: float64 with x64 enabled, else float32)."""
    import jax
    import jax.numpy as jnp

    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    return jax.tree.map(lambda v: jnp.asarray(v, dtype=dtype), cfg)


def describe(cls: type) -> list[tuple[str, str, bool]]:
    """(name, doc, static) for each field of a section class."""
    return [(f.name, f.metadata.get("doc", ""), is_static(f)) for f in dataclasses.fields(cls)]
