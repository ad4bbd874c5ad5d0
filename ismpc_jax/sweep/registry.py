"""What a sweep can run: families (sweepable parameters that are not config fields), tasks (what runs per
instance) and whole-sweep checks, each registered by the module that defines it.

The built-in families and task (``sweep.standard_families``, ``sweep.closed_loop``) register when ``ismpc_jax.sweep``
is imported; a plugin module listed in ``[sweep] plugins`` registers its own on import.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping

import numpy as np

from ismpc_jax import config
from ismpc_jax.config import Config
from ismpc_jax.sweep.base import SweepError

__all__ = ["Family", "FamilyBatch", "FamilyOutput", "Task", "register_family", "register_task", "families", "tasks",
           "register_spec_check", "spec_checks"]


@dataclasses.dataclass(frozen=True)
class FamilyBatch:
    """What a family's ``apply`` gets for one chunk (B instances of one group)."""

    cfg: Config  # the group's config (static axes applied), unbatched
    params: dict[str, np.ndarray]  # every family parameter, (B,) float64 (swept or fixed)
    settings: dict[str, Any]  # fixed settings of the family
    seed: int
    index: np.ndarray  # (B,) int64 global instance numbers (for ``uniforms``)


@dataclasses.dataclass(frozen=True)
class FamilyOutput:
    """A family's contribution to a chunk; every array has the batch as its leading axis."""

    changes: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # dotted traced config path -> (B, *leaf)
    inputs: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # task inputs (B, ...), namespaced "<family>.<key>"
    derived: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # per-instance scalars (B,) stored with the results


@dataclasses.dataclass(frozen=True)
class Family:
    """A named group of sweepable parameters that are not config fields.

    ``apply`` runs on the host, once per chunk, vectorized over the batch: it maps the
    parameters onto config leaves (``changes``), onto per-instance task inputs, and onto
    derived values to record. ``disturbance`` (optional, traced, one instance) turns the
    inputs into a ``DisturbanceFn`` for ``ismpc.simulate``; the closed-loop task sums the
    disturbances of the active families. Bump ``version`` when the mapping changes: it is
    part of the sweep hash.
    """

    name: str
    params: Mapping[str, float]
    apply: Callable[[FamilyBatch], FamilyOutput]
    settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    disturbance: Callable[[Config, Mapping[str, Any]], Any] | None = None
    version: str = "1"
    doc: str = ""


@dataclasses.dataclass(frozen=True)
class Task:
    """What runs per instance: ``fn(cfg, inputs, disturbance) -> {name: scalar}`` (traced, one instance).

    ``check(cfg)`` runs eagerly on every group config and on instances whose footsteps,
    reference or initial state change (raise ConfigError). ``summary`` names the outcome
    used as the success indicator in tables and heat maps, and ``margins`` the outcomes
    drawn as margin curves.
    """

    name: str
    fn: Callable[..., Mapping[str, Any]]
    version: str = "1"
    check: Callable[[Config], None] | None = None
    success: str = "feasible"
    margins: tuple[str, ...] = ()
    doc: str = ""
    # optional ``bind(spec) -> fn``: for a task whose compiled program depends on the sweep's fixed family
    # settings (e.g. an MJX rollout's static options); the engine then calls bind(spec) instead of using ``fn``
    bind: Callable[[Any], Callable[..., Mapping[str, Any]]] | None = None


_FAMILIES: dict[str, Family] = {}
_TASKS: dict[str, Task] = {}
_SPEC_CHECKS: list[Callable[[Any], None]] = []


def register_family(family: Family) -> Family:
    """Make a family available to sweeps (by the name used as the axis prefix)."""
    if family.name in config.SECTIONS:
        raise SweepError(f"family {family.name!r}: the name is a config section; choose another prefix")
    _FAMILIES[family.name] = family
    return family


def register_task(task: Task) -> Task:
    """Make a task available to sweeps (``[sweep] task = name``)."""
    _TASKS[task.name] = task
    return task


def families() -> dict[str, Family]:
    """The registered families by name (the built-in ones register when ``ismpc_jax.sweep`` is imported)."""
    return dict(_FAMILIES)


def tasks() -> dict[str, Task]:
    """The registered tasks by name."""
    return dict(_TASKS)


def register_spec_check(check: Callable[[Any], None]) -> Callable[[Any], None]:
    """Add a domain's rule on whole sweeps: ``check(spec)`` raises SweepError when the spec's axes cannot do
    what they say (e.g. an axis that the group configs make ineffective). Every check runs on every spec
    once its groups are validated; the module that knows the rule registers it."""
    if check not in _SPEC_CHECKS:
        _SPEC_CHECKS.append(check)
    return check


def spec_checks() -> tuple[Callable[[Any], None], ...]:
    """The registered whole-sweep checks, in registration order."""
    return tuple(_SPEC_CHECKS)
