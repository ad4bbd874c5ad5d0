"""A chunk's batch: the instances' parameters mapped onto a validated, batched config and the task's inputs."""

from __future__ import annotations

import dataclasses

import numpy as np

from ismpc_jax import config
from ismpc_jax._pytree import replace as _replace
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.sweep.base import SweepError
from ismpc_jax.sweep.registry import Family, FamilyBatch, families, tasks
from ismpc_jax.sweep.spec import CONFIG_PATH, Group, SweepSpec

__all__ = ["Batch", "materialize"]


@dataclasses.dataclass(frozen=True)
class Batch:
    """Host-side data of B instances of one group, ready for the device."""

    index: np.ndarray  # (B,) global instance numbers
    params: dict[str, np.ndarray]  # axis -> (B,)
    derived: dict[str, np.ndarray]  # "<family>.<key>" -> (B,)
    cfg: Config  # every traced leaf (B, *leaf), float64
    inputs: dict[str, np.ndarray]  # task inputs (B, ...)


_VALIDATED: dict[tuple, bool] = {}


def _family_params(spec: SweepSpec, fam: Family, params: dict[str, np.ndarray], B: int) -> dict[str, np.ndarray]:
    fixed = spec.family_settings.get(fam.name, {})
    out = {}
    for p, default in fam.params.items():
        name = f"{fam.name}.{p}"
        if name in params:
            out[p] = params[name]
        else:
            out[p] = np.full(B, float(fixed.get(p, default)))
    return out


def _set_path(changes: dict[str, np.ndarray], base: Config, path: str, values: np.ndarray, index: int | None,
              B: int) -> None:
    section, field_ = path.split(".")
    if index is None:
        changes[path] = values
        return
    if path not in changes:
        leaf = np.asarray(getattr(getattr(base, section), field_), dtype=float)
        changes[path] = np.broadcast_to(leaf, (B,) + leaf.shape).copy()
    changes[path][:, index] = values


def _describe(params: dict[str, np.ndarray], i: int) -> str:
    return ", ".join(f"{k} = {float(v[i]):.6g}" for k, v in params.items())


def _validate(spec: SweepSpec, group: Group, changes: dict[str, np.ndarray], params: dict[str, np.ndarray],
              index: np.ndarray) -> None:
    """Validate every instance's config: in one batched call when the rules allow it, else one by one."""
    if not changes:
        return
    task = tasks()[spec.task]
    B = index.shape[0]
    if all(v.ndim == 1 for v in changes.values()):
        try:
            cfg = config.override(group.cfg, changes, batch=True)  # one batch axis on numbers, checked elementwise
            if task.check is not None:
                task.check(cfg)
            return
        except Exception:  # noqa: BLE001 - a failing (or non-elementwise) batched check: look instance by instance
            pass
    flat = np.concatenate([v.reshape(B, -1) for v in changes.values()], axis=1)
    _, first = np.unique(flat, axis=0, return_index=True)
    for i in np.sort(first):
        key = (spec.hash, group.index, tuple(changes), flat[i].tobytes())
        if key in _VALIDATED:
            continue
        one = {p: (v[i].tolist() if v.ndim > 1 else float(v[i])) for p, v in changes.items()}
        try:
            cfg = config.override(group.cfg, one)
            if task.check is not None:
                task.check(cfg)
        except ConfigError as exc:
            raise SweepError(f"instance {int(index[i])} ({_describe(params, i)}): {exc}") from None
        _VALIDATED[key] = True


def _batched_config(cfg: Config, B: int, changes: dict[str, np.ndarray]) -> Config:
    sections = {}
    for name in config.SECTIONS:
        sec = getattr(cfg, name)
        values = {}
        for f in sec._data_fields:
            path = f"{name}.{f}"
            if path in changes:
                values[f] = np.ascontiguousarray(changes[path], dtype=float)
            else:
                leaf = np.asarray(getattr(sec, f), dtype=float)
                values[f] = np.broadcast_to(leaf, (B,) + leaf.shape).copy()
        sections[name] = _replace(sec, **values)
    return _replace(cfg, **sections)


def materialize(spec: SweepSpec, group: Group, index: np.ndarray) -> Batch:
    """Parameters, validated batched config and task inputs of the instances ``index`` of ``group``."""
    index = np.asarray(index, dtype=np.int64)
    B = index.shape[0]
    if B == 0:
        raise SweepError("materialize: a batch of zero instances")
    params = spec.params(group, index)
    changes: dict[str, np.ndarray] = {}
    for a in spec.axes:
        if a.target[0] == "config" and not a.static:
            _set_path(changes, group.cfg, f"{a.target[1]}.{a.target[2]}", params[a.name], a.target[3], B)
    axis_paths = set(changes)
    inputs: dict[str, np.ndarray] = {}
    derived: dict[str, np.ndarray] = {}
    fams = families()
    for fname in spec.active_families:
        fam = fams[fname]
        settings = {**dict(fam.settings), **{k: v for k, v in spec.family_settings.get(fname, {}).items()
                                             if k in fam.settings}}
        out = fam.apply(FamilyBatch(group.cfg, _family_params(spec, fam, params, B), settings, spec.seed, index))
        for path, value in out.changes.items():
            m = CONFIG_PATH.match(path)
            if m is None or m.group(1) not in config.SECTIONS or m.group(3) is not None:
                raise SweepError(f"family {fname!r} changes {path!r}: expected a 'section.field' config path")
            sec = getattr(group.cfg, m.group(1))
            if m.group(2) not in sec._data_fields:
                raise SweepError(f"family {fname!r} changes {path!r}, which is not a traced config field")
            if path in axis_paths:
                raise SweepError(f"family {fname!r} changes {path!r}, which an axis sweeps; drop one of them")
            value = np.asarray(value, dtype=float)
            if value.shape[:1] != (B,):
                raise SweepError(f"family {fname!r}: {path} has shape {value.shape}, expected a leading batch of {B}")
            changes[path] = value
        for key, value in out.inputs.items():
            if not key.startswith(fname + "."):
                raise SweepError(f"family {fname!r}: input {key!r} must be namespaced '{fname}.<key>'")
            inputs[key] = np.asarray(value)
        for key, value in out.derived.items():
            derived[f"{fname}.{key}"] = np.asarray(value, dtype=float).reshape(B)
    _validate(spec, group, changes, params, index)
    return Batch(index, params, derived, _batched_config(group.cfg, B, changes), inputs)
