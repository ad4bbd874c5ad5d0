"""Settings of the tree footstep planner (Sect. 8.1), from a Config or given directly, validated at construction."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ismpc_jax._pytree import field, pytree_dataclass, static_field

__all__ = ["PlannerSettings", "default_catalogue"]

DEFAULT_STEP_LENGTHS = (-0.1, 0.0, 0.1, 0.2, 0.3, 0.35)
"""Sagittal displacements [m] of the primitives from the support foot: 0.35 m is the "longer step" over the bar of Sect. 8.3."""


def default_catalogue(coronal_distance: float, kinematic_box_y: float, max_step_rotation: float,
                      step_lengths: tuple[float, ...] = DEFAULT_STEP_LENGTHS) -> tuple[tuple[float, float, float], ...]:
    """The catalogue U of Fig. 8.1 for a swinging *left* foot, in the support (right) foot's frame: (x, y, θ) [m, rad].

    Every sagittal step length, at the coronal distances ℓ − d_{k,y}/2, ℓ, ℓ + d_{k,y}/2 (the edges and centre of
    the kinematic box (5.3)), each with the rotations −θ_max, 0, θ_max; the right foot's catalogue is its mirror.
    """
    lateral = (coronal_distance - kinematic_box_y / 2, coronal_distance, coronal_distance + kinematic_box_y / 2)
    return tuple((float(x), float(y), float(t)) for x in step_lengths for y in lateral
                 for t in (-max_step_rotation, 0.0, max_step_rotation))


def _positive(name: str, value: Any) -> float:
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and value > 0):
        raise ValueError(f"PlannerSettings.{name} = {value!r}: must be a positive finite number")
    return float(value)


def _concrete_float(section: str, name: str, value: Any) -> float:
    try:
        arr = np.asarray(value, dtype=float)
    except Exception as exc:  # a tracer
        raise ValueError(f"{section}.{name}: must be a concrete number to build PlannerSettings, got {value!r}") from exc
    if arr.size != 1:
        raise ValueError(f"{section}.{name} = {value!r}: must be a scalar to build PlannerSettings")
    return float(arr.reshape(()))


def _step_lengths(value: Any) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except Exception as exc:  # a tracer
        raise ValueError(f"terrain.planner_step_lengths: must be concrete numbers to build PlannerSettings, got {value!r}") from exc
    return tuple(float(v) for v in arr)


@pytree_dataclass
class PlannerSettings:
    """Algorithm 1's parameters. Lengths [m], angles [rad]; shape-setting fields are static.

    Attributes:
        alpha: α of the metric γ(v, p) = d(m, p) + α|θ_p| [m/rad].
        max_height_step: Δz_max of R1 [m].
        swing_height_min, swing_height_max, swing_height_increment: h_min, h_max, Δh of R3 [m].
        goal_radius: radius of the goal disc 𝒢 [m].
        exploitation_probability: chance that p_rand is drawn from 𝒢 rather than from the whole map.
        foot_length, foot_width: the sole [m] (static: they set the footprint window).
        catalogue: U, ((x, y, θ), ...) of a swinging left foot relative to the right support foot (static).
        max_iterations: i_max (static).
        capacity: vertex capacity of the tree; 0 means i_max + 1 (static).
        swing_samples: N, intervals of s ∈ [0, 1] checked for R3 (static); see ``requirements.swing_clearance``.
            The sole moves at most (|Δxy| + r|Δθ|)·max q'/(2N) ≈ 0.028 m within an interval for the longest
            catalogue swing at N = 32; a swing that moves more than 1.5 cells is conservatively a collision.
        first_support: "left" or "right", the support foot of the root vertex (static).
        apex_levels: number of apex heights R3 tries, derived (static).
    """

    alpha: float = field(1.0)
    max_height_step: float = field(0.08)
    swing_height_min: float = field(0.02)
    swing_height_max: float = field(0.12)
    swing_height_increment: float = field(0.02)
    goal_radius: float = field(0.5)
    exploitation_probability: float = field(0.2)
    foot_length: float = static_field(0.22)
    foot_width: float = static_field(0.12)
    catalogue: tuple = static_field(default_catalogue(0.18, 0.07, math.pi / 8))
    max_iterations: int = static_field(5000)
    capacity: int = static_field(0)
    swing_samples: int = static_field(32)
    first_support: str = static_field("right")
    apex_levels: int = static_field(0, init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.alpha, (int, float)) and math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"PlannerSettings.alpha = {self.alpha!r}: must be a finite number >= 0")
        for name in ("max_height_step", "swing_height_min", "swing_height_max", "swing_height_increment",
                     "goal_radius", "foot_length", "foot_width"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if self.swing_height_max < self.swing_height_min:
            raise ValueError(f"PlannerSettings.swing_height_max = {self.swing_height_max!r}: must be >= "
                             f"swing_height_min = {self.swing_height_min!r}")
        p = self.exploitation_probability
        if not (isinstance(p, (int, float)) and 0 <= p <= 1):
            raise ValueError(f"PlannerSettings.exploitation_probability = {p!r}: must be in [0, 1]")
        cat = tuple(tuple(float(v) for v in row) for row in self.catalogue)
        if not cat or any(len(row) != 3 or not all(math.isfinite(v) for v in row) for row in cat):
            raise ValueError(f"PlannerSettings.catalogue: must be a non-empty sequence of finite (x, y, θ), got {self.catalogue!r}")
        if any(row[1] <= 0 for row in cat):
            raise ValueError("PlannerSettings.catalogue: every primitive of a swinging left foot must have y > 0 "
                             f"(to the left of the right support foot), got {[r for r in cat if r[1] <= 0][0]}")
        object.__setattr__(self, "catalogue", cat)
        for name, low in (("max_iterations", 1), ("capacity", 0), ("swing_samples", 2)):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= low):
                raise ValueError(f"PlannerSettings.{name} = {v!r}: must be an integer >= {low}")
            object.__setattr__(self, name, int(v))
        if self.capacity == 1:
            raise ValueError("PlannerSettings.capacity = 1: must be 0 (i_max + 1) or >= 2")
        if self.first_support not in ("left", "right"):
            raise ValueError(f"PlannerSettings.first_support = {self.first_support!r}: must be 'left' or 'right'")
        # Number of apex heights h_min, h_min + Δh, … ≤ h_max that R3 tries: static, it sets a shape.
        levels = (self.swing_height_max - self.swing_height_min) / self.swing_height_increment
        object.__setattr__(self, "apex_levels", int(math.floor(levels + 1e-9)) + 1)

    @property
    def vertex_capacity(self) -> int:
        """Vertices the tree can hold: ``capacity``, or i_max + 1 when it is 0."""
        return self.capacity or self.max_iterations + 1

    @classmethod
    def from_config(cls, cfg, **overrides: Any) -> "PlannerSettings":
        """Settings from cfg.terrain, the sole of cfg.robot and the kinematic limits of cfg.gait; ``overrides`` win.

        Needs concrete numbers (a loaded config), not tracers; does not need ``terrain.enabled``.
        """
        t, r, g = cfg.terrain, cfg.robot, cfg.gait
        get = _concrete_float
        kwargs: dict[str, Any] = dict(
            alpha=get("terrain", "planner_alpha", t.planner_alpha),
            max_height_step=get("terrain", "max_height_step", t.max_height_step),
            swing_height_min=get("terrain", "swing_height_min", t.swing_height_min),
            swing_height_max=get("terrain", "swing_height_max", t.swing_height_max),
            swing_height_increment=get("terrain", "swing_height_increment", t.swing_height_increment),
            goal_radius=get("terrain", "goal_radius", t.goal_radius),
            foot_length=get("robot", "foot_length", r.foot_length),
            foot_width=get("robot", "foot_width", r.foot_width),
            catalogue=default_catalogue(get("gait", "coronal_distance", g.coronal_distance),
                                        get("gait", "kinematic_box_y", g.kinematic_box_y),
                                        get("gait", "max_step_rotation", g.max_step_rotation),
                                        _step_lengths(t.planner_step_lengths)),
            max_iterations=int(t.max_iterations),
            first_support=g.first_support,
        )
        kwargs.update(overrides)
        return cls(**kwargs)
