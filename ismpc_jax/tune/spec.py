"""The tune declaration: ``[tune]`` and ``[config]`` of a tune TOML, validated before anything is traced.

The tuned vector θ (P,) is the concatenation of the ``params`` fields (traced config fields, scalars or
vectors such as ``robust.observer_poles``), in order; :func:`parameter_sizes` gives each one's length.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ismpc_jax import config, robust
from ismpc_jax._pytree import is_static
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.sweep.spec import flatten_table

__all__ = ["TuneError", "TuneSpec", "SLOPE", "MARGIN", "POLES", "load_spec", "spec_from_dict", "check_spec",
           "parameter_sizes", "with_params", "initial_theta", "step_scales", "project", "min_certify_draws", "per_round_confidence"]

SLOPE = "robust.restriction_slope"
MARGIN = "robust.restriction_margin"  # the saturated R's level is d/2 − margin
POLES = "robust.observer_poles"
POLE_LIMIT = -1.0  # [1/s] the projection keeps every tuned observer pole at or below this
_TUNE_KEYS = ("base", "seed", "batch", "steps", "learning_rate", "beta1", "beta2", "params", "initial", "violation_weight",
              "violation_scale", "area_weight", "slack_penalty", "slack_quadratic", "bisection_iterations",
              "target_failure", "confidence", "training_fraction", "certify_draws", "certify_rounds", "margin_factor",
              "chunk", "certify_chunk", "step_scale", "description")
_TOP_KEYS = ("tune", "config")


class TuneError(ConfigError):
    """Invalid tune declaration; the message names the field, its value and what is allowed."""


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    """A validated tune declaration (see ``ismpc_jax.tune``)."""

    base: Config  # base config with [config] overrides applied
    base_source: str
    seed: int = 0
    batch: int = 16
    steps: int = 40
    learning_rate: float = 1e-3
    beta1: float = 0.5
    beta2: float = 0.9
    params: tuple[str, ...] = (SLOPE,)
    initial: tuple[float, ...] = ()
    violation_weight: float = 1.0
    violation_scale: float = 1e-3
    area_weight: float = 1.0
    slack_penalty: float = 1e3
    slack_quadratic: float = 1e3
    bisection_iterations: int = 12  # 0: no empirical-minimum reference
    step_scale: tuple[float, ...] = ()  # per params entry: its Adam step is learning_rate × this (default 1)
    # the chance constraint and its certificate (None: the mean surrogate, no certification)
    target_failure: float | None = None  # ε
    confidence: float = 0.95  # 1 − β
    training_fraction: float = 0.5  # the training CVaR's level ε' = training_fraction · ε
    certify_draws: int = 1000  # n, fresh draws per certification round
    certify_rounds: int = 3  # at most this many rounds; β is split evenly over them (Bonferroni)
    margin_factor: float = 1.25  # r ← margin_factor · r after a round that does not certify
    chunk: int = 0  # draws per gradient evaluation (0: the whole batch at once)
    certify_chunk: int = 1024  # draws per certification evaluation
    description: str = ""

    @property
    def chance(self) -> bool:
        """Whether the declaration asks for the chance-constrained objective and a certificate."""
        return self.target_failure is not None

    @property
    def training_level(self) -> float:
        """ε' (): the level of the training CVaR; 1 (the mean) without a target."""
        return 1.0 if self.target_failure is None else self.training_fraction * self.target_failure

    def to_toml(self) -> str:
        """The declaration with the resolved base config written next to it (``config.toml``)."""
        lines = ["[tune]", 'base = "config.toml"']
        for f in dataclasses.fields(self):
            if f.name in ("base", "base_source"):
                continue
            value = getattr(self, f.name)
            if value is None:
                continue  # TOML has no null: an absent key is the default
            if isinstance(value, tuple):
                value = list(value)
            lines.append(f"{f.name} = {json.dumps(value)}")
        lines.append(f"# base resolved from {json.dumps(self.base_source)}")
        return "\n".join(lines) + "\n"


def _fail(key: str, value: Any, allowed: str) -> TuneError:
    return TuneError(f"[tune] {key} = {value!r}: {allowed}")


def per_round_confidence(confidence: float, rounds: int) -> float:
    """1 − β/R: each of at most R certification rounds is tested at β/R, so that all together err with probability ≤ β."""
    return 1.0 - (1.0 - confidence) / rounds


def min_certify_draws(target_failure: float, confidence: float) -> int:
    """Smallest n whose Clopper–Pearson upper bound at ``confidence`` with zero failures is ≤ ε: n ≥ ln β / ln(1 − ε)."""
    from ismpc_jax import stats

    n = max(1, math.ceil(math.log(1.0 - confidence) / math.log1p(-target_failure)))
    while stats.upper_bound(0, n, confidence) > target_failure:  # the ceiling can land one short in floating point
        n += 1
    return n


def check_spec(spec: TuneSpec) -> None:
    """Every rule of a tune declaration, before any tracing (raises TuneError)."""
    cfg = spec.base
    for key, minimum in (("batch", 1), ("steps", 1), ("bisection_iterations", 0), ("certify_draws", 1),
                         ("certify_rounds", 1), ("chunk", 0), ("certify_chunk", 1)):
        v = getattr(spec, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise _fail(key, v, f"must be an integer >= {minimum}")
    if isinstance(spec.seed, bool) or not isinstance(spec.seed, int) or spec.seed < 0:
        raise _fail("seed", spec.seed, "must be an integer >= 0")
    for key in ("learning_rate", "violation_scale", "slack_penalty"):
        v = getattr(spec, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise _fail(key, v, "must be a finite number > 0")
    for key in ("violation_weight", "area_weight", "slack_quadratic"):
        v = getattr(spec, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise _fail(key, v, "must be a finite number >= 0")
    for key in ("beta1", "beta2"):
        v = getattr(spec, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 1:
            raise _fail(key, v, "must be a number in [0, 1)")
    _check_chance(spec)
    if not spec.params:
        raise _fail("params", [], f"must list at least one traced config field, e.g. [{SLOPE!r}]")
    if SLOPE not in spec.params:
        raise _fail("params", list(spec.params), f"must include {SLOPE!r} (the tuner reports r against Prop. 7)")
    if len(set(spec.params)) != len(spec.params):
        raise _fail("params", list(spec.params), "lists a field twice")
    for path in spec.params:
        _traced_field(cfg, path)
    size = sum(parameter_sizes(cfg, spec.params))
    if spec.initial and len(spec.initial) != size:
        raise _fail("initial", list(spec.initial), f"must give one value per params entry, per element for a vector field ({size} in all: "
                                                   f"{', '.join(f'{p} ({n})' for p, n in zip(spec.params, parameter_sizes(cfg, spec.params)))})")
    if any(not np.isfinite(v) for v in spec.initial):
        raise _fail("initial", list(spec.initial), "must be finite")
    if spec.step_scale and (len(spec.step_scale) != len(spec.params)
                            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0
                                       for v in spec.step_scale)):
        raise _fail("step_scale", list(spec.step_scale), f"must give one finite number > 0 per params entry "
                                                         f"({len(spec.params)})")
    reason = robust.given_slope_unused(cfg.robust)
    if reason is not None:
        raise TuneError(f"{reason} (the tuner tunes the given r, robust.restriction_slope)")
    if MARGIN in spec.params and cfg.robust.restriction != "saturated":
        raise _fail("params", list(spec.params), f"{MARGIN!r} only acts with robust.restriction = 'saturated' "
                                                 f"(got {cfg.robust.restriction!r})")
    if POLES in spec.params and cfg.robust.compensation != "observer":
        raise _fail("params", list(spec.params), f"{POLES!r} only acts with robust.compensation = 'observer' "
                                                 f"(got {cfg.robust.compensation!r})")
    if cfg.mpc.scheme != "ismpc" or cfg.footstep_placement.automatic:
        raise TuneError("the tuner's slack-relaxed QP needs mpc.scheme = 'ismpc' and footstep_placement.automatic = false")
    if cfg.disturbance.random == "none":
        raise TuneError("disturbance.random = 'none': the tuner samples disturbances of the class (7.1)/(7.2); "
                        "set 'constant' or 'walk' (with disturbance.random_range = Δ_max > 0)")
    if float(cfg.disturbance.random_range) <= 0:
        raise TuneError(f"disturbance.random_range = {float(cfg.disturbance.random_range)!r}: must be > 0 "
                        "(Δ_max of the sampled disturbances)")
    from ismpc_jax import ismpc

    ismpc.validate(cfg)
    # ADMM leaves slacks of about eps_abs on draws that do not violate: their sum over 2 axes and K steps
    # must stay well below s_ref, or surviving draws look violating (measured: eps 1e-4 fakes 1 mm in 0.5 s)
    floor = 2 * ismpc.steps_in(cfg) * cfg.solver.eps_abs
    if floor > 0.2 * spec.violation_scale:
        raise TuneError(f"solver.eps_abs = {cfg.solver.eps_abs:g}: the slacks' noise floor 2·K·eps_abs = {floor:.2g} m "
                        f"(K = {ismpc.steps_in(cfg)} steps) must be <= 0.2·violation_scale = "
                        f"{0.2 * spec.violation_scale:.2g} m; lower solver.eps_abs (and eps_rel) or raise violation_scale")


def _unit_open(key: str, v: Any, what: str) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
        raise TuneError(f"[tune] {key} = {v!r} (--{key.replace('_', '-')}): must be a number in (0, 1), {what}")


def _check_chance(spec: TuneSpec) -> None:
    """The chance constraint's fields: ε and 1 − β in (0, 1), and enough certification draws to ever certify ε."""
    if spec.target_failure is None:
        return
    _unit_open("target_failure", spec.target_failure, "ε, the failure probability to certify")
    _unit_open("confidence", spec.confidence, "1 − β, the confidence of the certificate")
    v = spec.training_fraction
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1:
        raise _fail("training_fraction", v, "must be a number in (0, 1] (the training CVaR's level is this share of ε)")
    v = spec.margin_factor
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 1:
        raise _fail("margin_factor", v, "must be a finite number > 1 (r is scaled up by it after a failed round)")
    eps, rounds = spec.target_failure, spec.certify_rounds
    level = per_round_confidence(spec.confidence, rounds)
    needed = min_certify_draws(eps, level)
    if spec.certify_draws < needed:
        from ismpc_jax import stats

        best = stats.upper_bound(0, spec.certify_draws, level)
        raise TuneError(
            f"[tune] certify_draws = {spec.certify_draws} (--certify-draws): too few to ever certify target_failure ε = "
            f"{eps:g} at confidence {spec.confidence:g}: each of certify_rounds = {rounds} rounds is tested at "
            f"1 − β/{rounds} = {level:.6g}, where even zero failures give a Clopper–Pearson upper bound of {best:.4g} > ε; "
            f"needs certify_draws >= {needed} (the smallest n with (β/{rounds})^(1/n) >= 1 − ε, "
            f"n >= ln(β/{rounds})/ln(1 − ε))")


def _traced_field(cfg: Config, path: str) -> None:
    section, _, key = path.partition(".")
    if section not in config.SECTIONS or not key:
        near = difflib.get_close_matches(section, list(config.SECTIONS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise _fail("params", path, f"expected 'section.field' with a config section{hint}")
    sec = getattr(cfg, section)
    fields = {f.name: f for f in dataclasses.fields(sec)}
    if key not in fields:
        near = difflib.get_close_matches(key, list(fields), n=1)
        hint = f" (did you mean '{section}.{near[0]}'?)" if near else ""
        raise _fail("params", path, f"[{section}] has no field {key!r}{hint}")
    if is_static(fields[key]):
        raise _fail("params", path, "is a static field (it fixes shapes or the program); only traced fields can be "
                                    "tuned")
    if np.ndim(getattr(sec, key)) > 1:
        raise _fail("params", path, "is a matrix; only scalar and vector fields can be tuned")


def parameter_sizes(cfg: Config, params: Sequence[str]) -> tuple[int, ...]:
    """Length of each tuned field in θ (1 for a scalar)."""
    return tuple(int(np.size(getattr(getattr(cfg, p.split(".")[0]), p.split(".")[1]))) for p in params)


def with_params(cfg: Config, params: Sequence[str], theta) -> Config:
    """cfg with the traced fields ``params`` set from the flat θ (P,) (traceable)."""
    import jax.numpy as jnp

    from ismpc_jax._pytree import replace

    start = 0
    for path, n in zip(params, parameter_sizes(cfg, params)):
        section, key = path.split(".")
        old = getattr(getattr(cfg, section), key)
        value = theta[start] if np.ndim(old) == 0 else jnp.reshape(theta[start:start + n], np.shape(old))
        cfg = replace(cfg, **{section: replace(getattr(cfg, section), **{key: value})})
        start += n
    return cfg


def initial_theta(spec: TuneSpec) -> np.ndarray:
    """θ_0 (P,): ``initial``, or the base config's values of the params."""
    if spec.initial:
        return np.asarray(spec.initial, float)
    return np.concatenate([np.ravel(np.asarray(getattr(getattr(spec.base, p.split(".")[0]), p.split(".")[1]), float))
                           for p in spec.params])


def step_scales(spec: TuneSpec) -> np.ndarray:
    """(P,): each θ entry's factor on the Adam step (its field's ``step_scale``), so that fields of different units
    (r in m/s, poles in 1/s) move at their own pace."""
    scales = spec.step_scale or (1.0,) * len(spec.params)
    return np.concatenate([np.full(n, float(f)) for f, n in zip(scales, parameter_sizes(spec.base, spec.params))])


def project(spec: TuneSpec, theta):
    """θ onto its admissible set: r ≥ 0, 0 ≤ margin ≤ d/2 (a saturation level d/2 − margin ≥ 0), poles ≤ −1/s."""
    import jax.numpy as jnp

    cfg = spec.base
    start = 0
    for path, n in zip(spec.params, parameter_sizes(cfg, spec.params)):
        part = theta[start:start + n]
        if path == SLOPE:
            part = jnp.maximum(part, 0.0)
        elif path == MARGIN:
            part = jnp.clip(part, 0.0, min(float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y)) / 2)
        elif path == POLES:
            part = jnp.minimum(part, POLE_LIMIT)
        theta = theta.at[start:start + n].set(part)
        start += n
    return theta


def spec_from_dict(data: Mapping[str, Any], origin: Path | None = None) -> TuneSpec:
    """Validate a parsed tune TOML; ``origin`` resolves a relative ``base``."""
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise TuneError(f"unknown table [{unknown[0]}]; valid: {', '.join(f'[{k}]' for k in _TOP_KEYS)}")
    table = data.get("tune")
    if not isinstance(table, Mapping):
        raise TuneError("missing [tune] table (base, seed, batch, steps, learning_rate, ...)")
    bad = [k for k in table if k not in _TUNE_KEYS]
    if bad:
        near = difflib.get_close_matches(bad[0], _TUNE_KEYS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise TuneError(f"[tune]: unknown key {bad[0]!r}{hint}; valid: {', '.join(_TUNE_KEYS)}")
    base = table.get("base")
    if not isinstance(base, str) or not base:
        raise _fail("base", base, f"must be a preset ({', '.join(config.preset_names())}) or a config TOML path")
    if base in config.preset_names():
        cfg, source = config.preset(base), base
    else:
        path = Path(base)
        if not path.is_absolute() and origin is not None:
            path = Path(origin).parent / path
        if not path.exists():
            raise _fail("base", base, f"neither a preset ({', '.join(config.preset_names())}) nor a file ({path})")
        cfg, source = config.load(path), str(path)
    overrides = data.get("config", {})
    if not isinstance(overrides, Mapping):
        raise TuneError("[config]: must be a table of config overrides")
    if overrides:
        cfg = config.override(cfg, flatten_table("", overrides))
    kwargs = {k: table[k] for k in _TUNE_KEYS if k in table and k != "base"}
    for key in ("params", "initial", "step_scale"):
        if key in kwargs:
            if not isinstance(kwargs[key], list):
                raise _fail(key, kwargs[key], "must be a list")
            kwargs[key] = tuple(kwargs[key])
    if "initial" in kwargs:  # a vector field's initial value may be given as a nested list
        flat = []
        for v in kwargs["initial"]:
            flat.extend(v if isinstance(v, list) else [v])
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in flat):
            raise _fail("initial", list(kwargs["initial"]), "must be a list of numbers (a nested list for a vector field)")
        kwargs["initial"] = tuple(float(v) for v in flat)
    spec = TuneSpec(base=cfg, base_source=source, **kwargs)
    check_spec(spec)
    return spec


def load_spec(path: str | Path) -> TuneSpec:
    """Load and validate a tune TOML."""
    path = Path(path)
    if not path.exists():
        raise TuneError(f"tune file {str(path)!r} does not exist")
    try:
        data = config.read_toml(path)
    except ConfigError as exc:
        raise TuneError(str(exc)) from None  # names the file (and the line)
    try:
        return spec_from_dict(data, origin=path)
    except ConfigError as exc:
        raise TuneError(f"{path}: {exc}") from None
