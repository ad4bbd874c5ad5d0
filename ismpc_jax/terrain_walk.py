"""Plan, then walk (Ch. 8): the tree planner's footsteps (Sect. 8.1), checked, walked by the 3-D IS-MPC (Sect. 8.2).

``plan_then_walk`` composes three eager stages: ``planner.plan`` under jit, the independent NumPy checker
of R1–R3 (``planner.checker.check_plan``, against the boxes), and ``ismpc.rollout`` of the scheme
``ismpc3d`` on the plan's footsteps under jit. Each stage that cannot go on is a status, not an exception.
"""

from __future__ import annotations

import dataclasses
import enum

import jax
import numpy as np

from ismpc_jax import config, ismpc
from ismpc_jax._pytree import field, pytree_dataclass
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.planner import PlannerSettings, PlanResult, plan, validate_inputs
from ismpc_jax.planner.checker import check_plan
from ismpc_jax.schemes import vertical
from ismpc_jax.terrain_scenarios import SCENARIOS, Scenario
from ismpc_jax.timeline import switch_tolerance, timeline

__all__ = ["WalkStatus", "PlannedWalk", "BoxRecord", "box_records", "walk_duration", "walk_config", "walk_margins", "world_from_config",
           "plan_world", "check_walkable", "plan_then_walk"]

SETTLE_TIME = 1.6
"""Time [s] walked after the last footstep lands, for the CoM to come to rest over it (two HRP-4 steps of 0.8 s)."""


class WalkStatus(enum.IntEnum):
    """Outcome of ``plan_then_walk``."""

    WALKED = 0  # planned to the goal, R1–R3 checked, every QP of the closed loop solved
    NO_PLAN = 1  # the planner did not reach the goal (its status says why); nothing walked
    PLAN_REJECTED = 2  # the independent checker found an R1–R3 violation; nothing walked
    WALK_FAILED = 3  # a QP of the closed loop failed (``records.output.failed``); the trajectory is returned


@pytree_dataclass
class BoxRecord:
    """One record per MPC step: the ``StepOutput``, the box (8.1)'s centre z [m] and its reduced x, y half sizes d̃/2 (2,) [m]."""

    output: ismpc.StepOutput = field()
    height_center: jax.Array = field()
    half_size: jax.Array = field()


def box_records(cfg: Config):
    """A ``rollout`` reduction recording each step's output with the box (8.1) it had to meet at t_k."""
    delta, P, F = cfg.mpc.sampling_time, cfg.mpc.preview_samples, cfg.mpc.max_footsteps
    tolerance = switch_tolerance(delta, cfg.mpc.period)

    def reduce(carry, state, out, detail):
        c = config.cast(cfg, state.lip.dtype)
        tl = timeline(detail.plan, state.time, delta, P, tolerance)
        z = vertical.height_centers(tl, vertical.support_heights(c, state.gait, F))[0]
        return carry, BoxRecord(out, z, vertical.reduced_half_size(c, tl.half_size[0]))

    return reduce


@dataclasses.dataclass(frozen=True)
class PlannedWalk:
    """A plan and its walk.

    Attributes:
        status: a :class:`WalkStatus`.
        plan: the planner's :class:`~ismpc_jax.planner.PlanResult` (NumPy leaves).
        problems: the checker's R1–R3 violations (empty when the plan passed).
        config: the config that walked the plan (None when nothing walked).
        records: the per-step :class:`BoxRecord`, stacked over the run (None when nothing walked).
    """

    status: WalkStatus
    plan: PlanResult
    problems: list[str]
    config: Config | None
    records: BoxRecord | None


def walk_duration(cfg: Config, count: int) -> float:
    """Seconds [s] to walk a plan of ``count`` footsteps: the last lands after count − 1 steps, then SETTLE_TIME."""
    return (count - 1) * float(cfg.gait.step_duration) + SETTLE_TIME


def walk_config(cfg: Config, footsteps, is_left, count: int, apex=None) -> Config:
    """``cfg`` walking a plan's first ``count`` footsteps (F, 4): given footsteps with heights (and, with ``apex`` (F,),
    the plan's swing apexes), gait.first_support the side of footsteps[1], starting at rest over the midpoint of the
    two initial feet, for ``walk_duration``."""
    if count < 3:
        raise ConfigError(f"count = {count}: a plan to walk needs at least one step (count >= 3)")
    f = np.asarray(footsteps, float)[:count]
    first = "left" if bool(np.asarray(is_left)[1]) else "right"
    start = 0.5 * (f[0, :2] + f[1, :2])
    a = None if apex is None else np.asarray(apex, float)[:count]
    cfg = vertical.given_footsteps(cfg, f, apex=a)  # footsteps.mode = "given": the walk no longer plans
    gait = dataclasses.replace(cfg.gait, first_support=first)
    sim = dataclasses.replace(cfg.simulation, initial_com=start, initial_zmp=start,
                              initial_com_velocity=np.zeros(2), duration=walk_duration(cfg, count))
    return dataclasses.replace(cfg, gait=gait, simulation=sim)


def walk_margins(cfg: Config, records: BoxRecord) -> dict[str, float]:
    """Largest excesses [m] over a walk: of the ZMP beyond (8.1) in x, y (support frame) and in z, and of the CoM
    height from the patch under it, |z_c − z_f − z̄_c| with z_f the box centre and z̄_c = robot.com_height."""
    out = records.output
    zmp, com = np.asarray(out.zmp, float), np.asarray(out.com, float)
    angle = np.asarray(out.box_angle, float)
    rel = zmp[:, :2] - np.asarray(out.box_center, float)
    c, s = np.cos(angle), np.sin(angle)
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)
    z_box = np.asarray(records.height_center, float)
    return {"zmp_xy": float(np.max(np.abs(local) - np.asarray(records.half_size, float))),
            "zmp_z": float(np.max(np.abs(zmp[:, 2] - z_box)) - float(cfg.terrain.vertical_zmp_box) / 2),
            "com_height": float(np.max(np.abs(com[:, 2] - z_box - float(cfg.robot.com_height))))}


def world_from_config(cfg: Config) -> Scenario:
    """The world of ``[terrain]``: the named ``world``, else ``boxes``, ``map_origin``, ``map_size``, ``start``, ``goal``.

    Raises ConfigError naming the field when the boxes or the start are missing or a start foot is off the map.
    """
    t = cfg.terrain
    if t.world:
        return SCENARIOS[t.world]()
    boxes, start = np.asarray(t.boxes, float), np.asarray(t.start, float)
    if start.size == 0:
        raise ConfigError("terrain.start = []: footsteps.mode = 'planned' needs the initial feet "
                          "[[x, y, z, θ] left, [x, y, z, θ] right], or a named terrain.world")
    world = Scenario("config", boxes.reshape(-1, 5), np.asarray(t.map_origin, float), np.asarray(t.map_size, float),
                     start, np.asarray(t.goal, float))
    try:
        validate_inputs(world.elevation_map(float(t.map_resolution)), world.start, world.goal)
    except ValueError as exc:
        raise ConfigError(f"terrain.{exc}") from None
    return world


def plan_world(cfg: Config, world: Scenario, key, start=None, goal=None, dtype=None) -> tuple[PlanResult, list[str]]:
    """Plan ``world`` from start (2, 4) to goal (2,) (default the world's) under jit; the plan (NumPy) and the
    independent checker's R1–R3 violations (empty also when the plan did not reach the goal)."""
    start = world.start if start is None else np.asarray(start, float)
    goal = world.goal if goal is None else np.asarray(goal, float)
    settings = PlannerSettings.from_config(cfg)
    emap = world.elevation_map(float(cfg.terrain.map_resolution), dtype)
    validate_inputs(emap, start, goal)  # a start off the map: a ValueError naming the foot, before tracing
    planned = jax.jit(lambda m, s, g, k: plan(m, s, g, settings, k))(emap, start, goal, key)
    result = jax.tree.map(np.asarray, planned)
    if not bool(result.success):
        return result, []
    return result, check_plan(world.boxes, result.footsteps, result.apex, int(result.count), settings.foot_length,
                              settings.foot_width, settings.max_height_step, world.origin, world.size)


def check_walkable(cfg: Config) -> None:
    """Eager checks of a config to plan then walk: the 3-D scheme and fixed step timing (ConfigError naming the field)."""
    if not cfg.terrain.enabled:
        raise ConfigError("terrain.enabled = false: plan_then_walk walks with the 3-D IS-MPC; set terrain.enabled = true")
    if cfg.gait.timing != "fixed":
        raise ConfigError(f"gait.timing = {cfg.gait.timing!r}: plan_then_walk needs 'fixed' (every planned step lasts "
                          "gait.step_duration)")


def plan_then_walk(cfg: Config, world: Scenario, key, start=None, goal=None, dtype=None) -> PlannedWalk:
    """Plan ``world`` (its boxes and map) from start (2, 4) to goal (2,) (default the world's), check it, walk it.

    ``cfg`` must have terrain.enabled = true (the 3-D scheme) and fixed timing; its [terrain] section gives the
    planner's settings and the map resolution. Eager (the checker is NumPy); the planner and the walk run jitted.
    """
    check_walkable(cfg)
    result, problems = plan_world(cfg, world, key, start, goal, dtype)
    if not bool(result.success):
        return PlannedWalk(WalkStatus.NO_PLAN, result, [], None, None)
    if problems:
        return PlannedWalk(WalkStatus.PLAN_REJECTED, result, problems, None, None)
    walk = walk_config(cfg, result.footsteps, result.is_left, int(result.count), result.apex)
    records = jax.jit(lambda c: ismpc.rollout(c, reduce=box_records(c), dtype=dtype).records)(walk)
    failed = bool(np.any(np.asarray(records.output.failed)))
    return PlannedWalk(WalkStatus.WALK_FAILED if failed else WalkStatus.WALKED, result, [], walk, records)
