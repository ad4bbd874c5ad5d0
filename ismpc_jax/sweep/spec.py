"""Sweep declarations: the TOML format, axes, instance enumeration, reproducible sampling, plugins.

A sweep is a base config, a list of axes and a seed::

    [sweep]
    name = "nao_height_speed"
    base = "nao"                    # a preset, or a config TOML (relative to this file)
    seed = 0
    samples = 8                     # random draws per grid cell (needed when an axis is random)
    chunk_size = 256                # instances per stored chunk (one device's share of a call)
    task = "closed_loop"            # what runs per instance (see TASKS)
    plugins = []                    # modules to import first: they register families and tasks

    [config]                        # overrides of the base config, nested or dotted
    simulation.duration = 4.0

    [axes."robot.com_height"]       # a traced config field: batched in one program
    values = [0.2, 0.23, 0.26]
    [axes."reference.vx[0]"]        # one entry of a vector field
    linspace = [0.05, 0.3, 6]       # start, stop, count
    [axes."mpc.control_horizon"]    # a static field: one compiled program per value
    values = [0.8, 1.0]
    [axes."simulation.initial_com[1]"]
    uniform = [-0.01, 0.01]         # random: one draw per instance
    [axes."footseq.length_max"]     # a parameter of a registered family (not a config field)
    uniform = [0.05, 0.2]

    [family.footseq]                # fixed settings of a family
    count = 12

    [plots]
    heatmaps = [["robot.com_height", "reference.vx[0]"]]
    curves = ["robot.com_height"]

Axis names are dotted config paths (``section.field`` or ``section.field[i]``), or
``family.param`` for a parameter that a *family* maps onto the config and onto the task's
inputs (disturbance parameters, generated footstep sequences, …). Grid axes take ``values``,
``linspace`` or ``logspace``; random axes take ``uniform``, ``loguniform``, ``normal`` or
``choice``. Static fields only take grid values.

Instances are numbered group-major: the static grid outermost (one group, i.e. one compiled
program, per combination), then the traced grid in declaration order, then the ``samples``
random draws. A random value depends only on (seed, axis name, instance number), through
``jax.random.fold_in`` of a threefry key, so it does not change with the chunking, the device
count or the other axes.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import importlib
import itertools
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ismpc_jax import config
from ismpc_jax._pytree import is_static
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.sweep import closed_loop as _closed_loop  # noqa: F401  (registers the closed_loop task)
from ismpc_jax.sweep import standard_families as _standard_families  # noqa: F401  (plant, draws, push)
from ismpc_jax.sweep.base import FORMAT, SweepError
from ismpc_jax.sweep.registry import Family, families, spec_checks, tasks
from ismpc_jax.sweep.streams import uniforms

__all__ = [
    "Axis",
    "Group",
    "SweepSpec",
    "load_spec",
    "loads_spec",
    "spec_from_dict",
    "flatten_table",
    "jsonable",
    "CONFIG_PATH",
    "GRID_KINDS",
    "RANDOM_KINDS",
]

GRID_KINDS = ("values", "linspace", "logspace")
RANDOM_KINDS = ("uniform", "loguniform", "normal", "choice")
_AXIS_KEYS = GRID_KINDS + RANDOM_KINDS + ("label",)
_SWEEP_KEYS = ("name", "base", "seed", "samples", "chunk_size", "task", "dtype", "plugins", "description")
_TOP_KEYS = ("sweep", "config", "axes", "family", "plots")
CONFIG_PATH = re.compile(r"^([a-z_][a-z0-9_]*)\.([a-z_][a-z0-9_]*)(?:\[(\d+)\])?$")

# --------------------------------------------------------------------------------------
# axes
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept parameter.

    ``target`` is ("config", section, field, index or None) or ("family", family, param).
    ``values`` holds the grid points (grid axes; numbers, or strings/bools for static choice
    fields); ``args`` the distribution's arguments (random axes).
    """

    name: str
    kind: str  # one of GRID_KINDS + RANDOM_KINDS
    args: tuple
    target: tuple
    static: bool
    values: tuple = ()
    label: str = ""

    @property
    def random(self) -> bool:
        return self.kind in RANDOM_KINDS

    @property
    def numeric(self) -> bool:
        return not any(isinstance(v, (str, bool, np.bool_)) for v in self.values)

    def canonical(self) -> dict:
        return {"name": self.name, "kind": self.kind, "args": jsonable(self.args), "values": jsonable(self.values)}

    def sample(self, seed: int, index: np.ndarray) -> np.ndarray:
        """Draws (B,) float64 for instance numbers ``index`` (random axes)."""
        u = uniforms(seed, "axis:" + self.name, index, 2)
        if self.kind == "uniform":
            lo, hi = self.args
            return lo + (hi - lo) * u[:, 0]
        if self.kind == "loguniform":
            lo, hi = self.args
            return np.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * u[:, 0])
        if self.kind == "normal":
            mean, std = self.args
            return mean + std * np.sqrt(-2.0 * np.log(u[:, 0])) * np.cos(2.0 * np.pi * u[:, 1])
        if self.kind == "choice":
            opts = np.asarray(self.args, dtype=float)
            return opts[np.minimum((u[:, 0] * len(opts)).astype(np.int64), len(opts) - 1)]
        raise AssertionError(self.kind)


def jsonable(value):
    """``value`` with numpy scalars and arrays turned into Python numbers and lists (for JSON and TOML)."""
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _valid_paths(cfg: Config) -> list[str]:
    out = []
    for section in config.SECTIONS:
        for f in dataclasses.fields(getattr(cfg, section)):
            out.append(f"{section}.{f.name}")
    return out


def _number(name: str, what: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SweepError(f"axis {name!r}: {what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SweepError(f"axis {name!r}: {what} must be finite, got {value!r}")
    return float(value)


def _parse_axis(name: str, table: Any, base: Config, fams: Mapping[str, Family]) -> Axis:
    if not isinstance(table, Mapping):
        raise SweepError(f"axis {name!r}: must be a table such as {{ values = [...] }} or {{ uniform = [lo, hi] }}")
    unknown = [k for k in table if k not in _AXIS_KEYS]
    if unknown:
        near = difflib.get_close_matches(unknown[0], _AXIS_KEYS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise SweepError(f"axis {name!r}: unknown key {unknown[0]!r}{hint}; valid: {', '.join(_AXIS_KEYS)}")
    kinds = [k for k in GRID_KINDS + RANDOM_KINDS if k in table]
    if len(kinds) != 1:
        raise SweepError(f"axis {name!r}: give exactly one of {', '.join(GRID_KINDS + RANDOM_KINDS)}"
                         f" (got {', '.join(kinds) if kinds else 'none'})")
    kind = kinds[0]
    raw = table[kind]
    label = str(table.get("label", ""))
    # --- what the axis targets
    m = CONFIG_PATH.match(name)
    if m is None:
        raise SweepError(f"axis {name!r}: expected 'section.field', 'section.field[i]' or 'family.param'")
    head, key, idx = m.group(1), m.group(2), m.group(3)
    if head in config.SECTIONS:
        section = getattr(base, head)
        fields = {f.name: f for f in dataclasses.fields(section)}
        if key not in fields:
            valid = _valid_paths(base)
            near = difflib.get_close_matches(f"{head}.{key}", valid, n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise SweepError(f"unknown axis {name!r}: [{head}] has no field {key!r}{hint} "
                             f"Valid in [{head}]: {', '.join(fields)}")
        static = is_static(fields[key])
        current = getattr(section, key)
        shape = np.shape(current) if not isinstance(current, str) else ()
        if idx is not None:
            if static or len(shape) != 1:
                raise SweepError(f"axis {name!r}: {head}.{key} is not a vector; drop the index [{idx}]")
            if int(idx) >= shape[0]:
                raise SweepError(f"axis {name!r}: index {idx} out of range, {head}.{key} has {shape[0]} entries "
                                 "in the base config")
        elif len(shape) > 0:
            raise SweepError(f"axis {name!r}: {head}.{key} is a vector of {shape[0]} entries; sweep one entry "
                             f"({head}.{key}[i]) or generate the whole vector with a family")
        target = ("config", head, key, None if idx is None else int(idx))
    elif head in fams:
        fam = fams[head]
        if idx is not None:
            raise SweepError(f"axis {name!r}: family parameters are scalars; drop the index [{idx}]")
        if key not in fam.params:
            near = difflib.get_close_matches(key, list(fam.params), n=1)
            hint = f"; did you mean {head}.{near[0]}?" if near else ""
            raise SweepError(f"unknown axis {name!r}: family {head!r} has no parameter {key!r}{hint} "
                             f"Valid: {', '.join(f'{head}.{p}' for p in fam.params)}")
        static = False
        target = ("family", head, key)
    else:
        valid = list(config.SECTIONS) + list(fams)
        near = difflib.get_close_matches(head, valid, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise SweepError(f"unknown axis {name!r}: {head!r} is neither a config section nor a registered family{hint} "
                         f"(sections: {', '.join(config.SECTIONS)}; families: {', '.join(fams) or 'none'}; "
                         "a family comes from a module listed in [sweep] plugins)")
    # --- its values
    if kind in RANDOM_KINDS and static:
        raise SweepError(f"axis {name!r}: {head}.{key} is static (it fixes the compiled program); "
                         "sweep it with values/linspace/logspace, not a random distribution")
    if not isinstance(raw, (list, tuple)):
        raise SweepError(f"axis {name!r}: {kind} must be a list, got {raw!r}")
    values: tuple = ()
    args: tuple = ()
    if kind == "values":
        if len(raw) == 0:
            raise SweepError(f"axis {name!r}: empty range (values = []); give at least one value")
        if static:
            values = tuple(raw)
        else:
            values = tuple(_number(name, "each value", v) for v in raw)
        if len(set(map(repr, values))) != len(values):
            raise SweepError(f"axis {name!r}: values repeat ({list(values)}); each grid point must be distinct")
    elif kind in ("linspace", "logspace"):
        if len(raw) != 3:
            raise SweepError(f"axis {name!r}: {kind} = [start, stop, count], got {list(raw)}")
        a, b = _number(name, "start", raw[0]), _number(name, "stop", raw[1])
        n = raw[2]
        if isinstance(n, bool) or not isinstance(n, int):
            raise SweepError(f"axis {name!r}: {kind} count must be an integer, got {n!r}")
        if n < 1:
            raise SweepError(f"axis {name!r}: empty range ({kind} count = {n}); the count must be >= 1")
        if kind == "logspace" and (a <= 0 or b <= 0):
            raise SweepError(f"axis {name!r}: logspace needs start, stop > 0, got {a}, {b}")
        pts = np.linspace(a, b, n) if kind == "linspace" else np.geomspace(a, b, n)
        if n > 1 and a == b:
            raise SweepError(f"axis {name!r}: {kind} start = stop = {a} with count {n} repeats one value")
        values = tuple(float(v) for v in pts)
        args = (a, b, n)
    else:
        if kind == "choice":
            if len(raw) == 0:
                raise SweepError(f"axis {name!r}: empty range (choice = []); give at least one option")
            args = tuple(_number(name, "each option", v) for v in raw)
        else:
            if len(raw) != 2:
                what = "[mean, std]" if kind == "normal" else "[low, high]"
                raise SweepError(f"axis {name!r}: {kind} = {what}, got {list(raw)}")
            a, b = _number(name, "the first bound", raw[0]), _number(name, "the second bound", raw[1])
            if kind == "normal":
                if b < 0:
                    raise SweepError(f"axis {name!r}: normal std = {b} must be >= 0")
            elif a > b:
                raise SweepError(f"axis {name!r}: empty range ({kind} = [{a}, {b}], low > high)")
            elif kind == "loguniform" and a <= 0:
                raise SweepError(f"axis {name!r}: loguniform needs low > 0, got {a}")
            args = (a, b)
    if kind in ("values",):
        args = values
    return Axis(name, kind, args, target, static, values, label)


# --------------------------------------------------------------------------------------
# the spec
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Group:
    """Instances sharing every static value: one compiled program. Instances [start, stop)."""

    index: int
    static: dict[str, Any]  # axis name -> value
    cfg: Config
    start: int
    stop: int
    chunk_size: int

    @property
    def size(self) -> int:
        return self.stop - self.start

    @property
    def chunks(self) -> int:
        return -(-self.size // self.chunk_size)

    def chunk_range(self, c: int) -> tuple[int, int]:
        a = self.start + c * self.chunk_size
        return a, min(a + self.chunk_size, self.stop)


def flatten_table(prefix: str, table: Mapping) -> dict[str, Any]:
    """Nested TOML tables as dotted keys under ``prefix``, e.g. {"a": {"b": 1}} -> {"a.b": 1} (config overrides)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, Mapping):
            out.update(flatten_table(key, v))
        else:
            out[key] = v
    return out


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep declaration (see the module docstring)."""

    name: str
    base: Config  # base config with [config] overrides applied
    base_source: str
    seed: int
    samples: int
    chunk_size: int
    task: str
    dtype: str
    plugins: tuple[str, ...]
    axes: tuple[Axis, ...]
    family_settings: dict[str, dict[str, Any]]
    plots: dict[str, Any]
    description: str = ""

    # ---- structure
    @property
    def static_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.static)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.static and not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.grid_axes)

    @property
    def group_size(self) -> int:
        return int(np.prod(self.grid_shape, dtype=np.int64)) * self.samples

    @property
    def active_families(self) -> tuple[str, ...]:
        names = [a.target[1] for a in self.axes if a.target[0] == "family"] + list(self.family_settings)
        return tuple(dict.fromkeys(names))

    def groups(self) -> list[Group]:
        """The static groups with their validated configs (cached)."""
        cached = self.__dict__.get("_groups")
        if cached is not None:
            return cached
        out = []
        combos = list(itertools.product(*[a.values for a in self.static_axes])) or [()]
        size = self.group_size
        task = tasks()[self.task]
        for g, combo in enumerate(combos):
            static = {a.name: v for a, v in zip(self.static_axes, combo)}
            try:
                cfg = config.override(self.base, static) if static else self.base
                if task.check is not None:
                    task.check(cfg)
            except ConfigError as exc:
                where = ", ".join(f"{k} = {v!r}" for k, v in static.items()) or "the base config"
                raise SweepError(f"group {g} ({where}): {exc}") from None
            out.append(Group(g, static, cfg, g * size, (g + 1) * size, self.chunk_size))
        object.__setattr__(self, "_groups", out)
        return out

    @property
    def n_instances(self) -> int:
        n = self.group_size
        for a in self.static_axes:
            n *= len(a.values)
        return n

    @property
    def n_chunks(self) -> int:
        return sum(g.chunks for g in self.groups())

    # ---- identity
    def canonical(self) -> dict:
        task = tasks()[self.task]
        fams = families()
        return {
            "format": FORMAT,
            "task": [task.name, task.version],
            "families": [[n, fams[n].version, jsonable(dict(sorted(self.family_settings.get(n, {}).items())))]
                         for n in self.active_families],
            "base": config.to_dict(self.base),
            "axes": [a.canonical() for a in self.axes],
            "samples": self.samples,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "dtype": self.dtype,
        }

    @property
    def hash(self) -> str:
        """16 hex digits of SHA-256 over ``canonical()``: what identifies the results."""
        cached = self.__dict__.get("_hash")
        if cached is None:
            text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"), allow_nan=True)
            cached = hashlib.sha256(text.encode()).hexdigest()[:16]
            object.__setattr__(self, "_hash", cached)
        return cached

    def to_toml(self, base_path: str) -> str:
        """The spec as TOML, with ``base`` pointing at ``base_path`` (the resolved base config)."""
        lines = ["# resolved sweep (the results folder's own copy; base = the resolved base config)", "[sweep]"]
        sweep = {"name": self.name, "base": base_path, "seed": self.seed, "samples": self.samples,
                 "chunk_size": self.chunk_size, "task": self.task, "dtype": self.dtype,
                 "plugins": list(self.plugins), "description": self.description}
        for k, v in sweep.items():
            lines.append(f"{k} = {config.toml_value(v)}")
        for a in self.axes:
            lines.append("")
            lines.append(f'[axes."{a.name}"]')
            value = list(a.args) if a.kind != "values" else list(a.values)
            lines.append(f"{a.kind} = {config.toml_value(jsonable(value))}")
            if a.label:
                lines.append(f"label = {config.toml_value(a.label)}")
        for fam, settings in self.family_settings.items():
            lines.append("")
            lines.append(f"[family.{fam}]")
            for k, v in settings.items():
                lines.append(f"{k} = {config.toml_value(jsonable(v))}")
        if self.plots:
            lines.append("")
            lines.append("[plots]")
            for k, v in self.plots.items():
                lines.append(f"{k} = {config.toml_value(jsonable(v))}")
        return "\n".join(lines) + "\n"

    # ---- instances
    def params(self, group: Group, index: np.ndarray) -> dict[str, np.ndarray]:
        """Axis values (B,) for global instance numbers ``index`` of ``group``.

        Static axes give their group value (numbers as float, strings as the position in the
        axis's values); grid axes their grid point; random axes their draws.
        """
        index = np.asarray(index, dtype=np.int64)
        local = index - group.start
        if np.any(local < 0) or np.any(local >= group.size):
            raise SweepError(f"instances {index.min()}..{index.max()} are not in group {group.index}")
        out: dict[str, np.ndarray] = {}
        for a in self.static_axes:
            v = group.static[a.name]
            val = float(a.values.index(v)) if not a.numeric else float(v)
            out[a.name] = np.full(index.shape, val)
        cell = local // self.samples
        if self.grid_axes:
            coords = np.unravel_index(cell, self.grid_shape)
            for a, c in zip(self.grid_axes, coords):
                out[a.name] = np.asarray(a.values, dtype=float)[c]
        for a in self.random_axes:
            out[a.name] = a.sample(self.seed, index)
        return {a.name: out[a.name] for a in self.axes}


def _resolve_base(base: Any, origin: Path | None) -> tuple[Config, str]:
    if not isinstance(base, str) or not base:
        raise SweepError(f"[sweep] base = {base!r}: must be a preset name ({', '.join(config.preset_names())}) "
                         "or the path of a config TOML")
    if base in config.preset_names():
        return config.preset(base), base
    path = Path(base)
    if not path.is_absolute() and origin is not None:
        path = origin.parent / path
    if not path.exists():
        raise SweepError(f"[sweep] base = {base!r}: neither a preset ({', '.join(config.preset_names())}) "
                         f"nor an existing file ({path})")
    return config.load(path), str(path)


def _import_plugins(plugins: Sequence[str]) -> None:
    for name in plugins:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise SweepError(f"[sweep] plugins: cannot import {name!r} ({exc})") from None


def spec_from_dict(data: Mapping[str, Any], origin: Path | None = None) -> SweepSpec:
    """Validate a parsed sweep TOML; ``origin`` resolves relative paths."""
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        near = difflib.get_close_matches(unknown[0], _TOP_KEYS, n=1)
        hint = f" (did you mean [{near[0]}]?)" if near else ""
        raise SweepError(f"unknown table [{unknown[0]}]{hint}; valid: {', '.join(f'[{k}]' for k in _TOP_KEYS)}")
    sweep = data.get("sweep")
    if not isinstance(sweep, Mapping):
        raise SweepError("missing [sweep] table (base, seed, samples, chunk_size, task)")
    bad = [k for k in sweep if k not in _SWEEP_KEYS]
    if bad:
        near = difflib.get_close_matches(bad[0], _SWEEP_KEYS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise SweepError(f"[sweep]: unknown key {bad[0]!r}{hint}; valid: {', '.join(_SWEEP_KEYS)}")
    plugins = sweep.get("plugins", [])
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise SweepError(f"[sweep] plugins = {plugins!r}: must be a list of module names")
    _import_plugins(plugins)

    def integer(key: str, default: int | None, minimum: int, what: str) -> int:
        value = sweep.get(key, default)
        if value is None:
            raise SweepError(f"[sweep] {key}: required ({what})")
        if isinstance(value, bool) or not isinstance(value, int):
            raise SweepError(f"[sweep] {key} = {value!r}: must be an integer ({what})")
        if value < minimum:
            raise SweepError(f"[sweep] {key} = {value}: must be >= {minimum} ({what})")
        return value

    seed = integer("seed", 0, 0, "the random seed")
    chunk_size = sweep.get("chunk_size", 1024)
    if isinstance(chunk_size, int) and not isinstance(chunk_size, bool) and chunk_size < 1:
        raise SweepError(f"[sweep] chunk_size = {chunk_size}: a batch of zero; a chunk must hold at least one instance")
    chunk_size = integer("chunk_size", 1024, 1, "instances per chunk")
    task_name = sweep.get("task", "closed_loop")
    all_tasks = tasks()
    if task_name not in all_tasks:
        near = difflib.get_close_matches(str(task_name), list(all_tasks), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise SweepError(f"[sweep] task = {task_name!r}: unknown{hint}; registered: {', '.join(all_tasks)}")
    dtype = sweep.get("dtype")
    if dtype is None:
        import jax.numpy as jnp

        dtype = str(jnp.zeros(()).dtype)
    if dtype not in ("float32", "float64"):
        raise SweepError(f"[sweep] dtype = {dtype!r}: must be 'float32' or 'float64'")
    base, source = _resolve_base(sweep.get("base"), origin)
    overrides = data.get("config", {})
    if not isinstance(overrides, Mapping):
        raise SweepError("[config]: must be a table of config overrides")
    if overrides:
        try:
            base = config.override(base, flatten_table("", overrides))
        except ConfigError as exc:
            raise SweepError(f"[config]: {exc}") from None
    fams = families()
    axes_table = data.get("axes", {})
    if not isinstance(axes_table, Mapping):
        raise SweepError('[axes]: must be a table of axes, e.g. [axes."robot.com_height"] values = [...]')
    axes = tuple(_parse_axis(str(name), table, base, fams) for name, table in axes_table.items())
    has_random = any(a.random for a in axes)
    samples = sweep.get("samples")
    if samples is None and has_random:
        raise SweepError("[sweep] samples: required when an axis is random (the number of draws per grid cell)")
    if isinstance(samples, int) and not isinstance(samples, bool) and samples < 1:
        raise SweepError(f"[sweep] samples = {samples}: a batch of zero; need at least one draw per grid cell")
    samples = integer("samples", 1, 1, "draws per grid cell")
    # families: fixed settings
    fam_table = data.get("family", {})
    if not isinstance(fam_table, Mapping):
        raise SweepError("[family]: must hold one table per family, e.g. [family.footseq]")
    family_settings: dict[str, dict[str, Any]] = {}
    for fam_name, settings in fam_table.items():
        if fam_name not in fams:
            near = difflib.get_close_matches(fam_name, list(fams), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise SweepError(f"[family.{fam_name}]: no such family{hint}; registered: {', '.join(fams) or 'none'}")
        fam = fams[fam_name]
        if not isinstance(settings, Mapping):
            raise SweepError(f"[family.{fam_name}]: must be a table of settings")
        valid = list(fam.params) + list(fam.settings)
        for k, v in settings.items():
            if k not in valid:
                near = difflib.get_close_matches(k, valid, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise SweepError(f"[family.{fam_name}]: unknown key {k!r}{hint}; valid: {', '.join(valid)}")
            if k in fam.params:
                _number(f"{fam_name}.{k}", "a fixed family parameter", v)
                if any(a.target == ("family", fam_name, k) for a in axes):
                    raise SweepError(f"[family.{fam_name}] {k}: also swept by axis '{fam_name}.{k}'; keep one")
        family_settings[fam_name] = dict(settings)
    plots = data.get("plots", {})
    if not isinstance(plots, Mapping):
        raise SweepError("[plots]: must be a table (heatmaps, curves)")
    names = {a.name for a in axes}
    for pair in plots.get("heatmaps", []):
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in names for p in pair)):
            raise SweepError(f"[plots] heatmaps: {pair!r} must be a pair of axis names ({', '.join(sorted(names))})")
    for name in plots.get("curves", []):
        if name not in names:
            raise SweepError(f"[plots] curves: {name!r} is not an axis ({', '.join(sorted(names))})")
    name = sweep.get("name") or (origin.stem if origin is not None else "sweep")
    spec = SweepSpec(str(name), base, source, seed, samples, chunk_size, str(task_name), str(dtype),
                     tuple(plugins), axes, family_settings, dict(plots), str(sweep.get("description", "")))
    if spec.n_instances == 0:  # pragma: no cover - excluded by the checks above
        raise SweepError("the sweep has no instances")
    spec.groups()  # validate every static group now
    for check in spec_checks():  # the domains' rules on axes (e.g. an axis the group configs make ineffective)
        check(spec)
    return spec



def loads_spec(text: str, origin: Path | None = None) -> SweepSpec:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f"{origin}: " if origin else ""
        raise SweepError(f"{where}invalid TOML: {exc}") from None
    return spec_from_dict(data, origin)


def load_spec(path: str | Path) -> SweepSpec:
    """Load and validate a sweep TOML."""
    path = Path(path)
    if not path.exists():
        raise SweepError(f"sweep file {str(path)!r} does not exist")
    text = config.read_text(path)  # unreadable or not UTF-8: a ConfigError that names the file
    try:
        return loads_spec(text, origin=path)
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from None


