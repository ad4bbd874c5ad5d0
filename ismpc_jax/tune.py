"""Gradient tuning of the ZMP restriction slope r (and other traced parameters) with optax: ``ismpc tune``.

Robust IS-MPC (Ch. 7) trades feasibility against conservativeness through r: the restriction
R(t) = r t of (7.8) frees room for the disturbance (Prop. 7), and costs usable ZMP area.
Infeasibility is a discrete event, so the tuner minimizes a soft surrogate over a fixed, seeded
batch of B disturbance draws w^b of the class (7.1)/(7.2) (``disturbances.from_config(cfg, key_b)``):

    J(θ) = μ · (1/B) Σ_b log(1 + V_b(θ)/s_ref)  +  λ · 𝒜(r),     V_b = Σ_k ‖s_k^b(θ)‖₁,

    𝒜(r) = (1/C) Σ_{i=1}^{C} [1 − (1 − R_x(iδ)/h_x)(1 − R_y(iδ)/h_y)],

* θ: r = ``robust.restriction_slope`` (``robust.slope_rule = "given"``) and, optionally, other traced
  scalar config fields (``[tune] params``).
* s_k^b (2,) [m]: the slack of the stability constraint (7.3) at MPC step k of draw b in the
  *slack-relaxed* closed loop: each QP's two stability rows are softened with an exact ℓ1 penalty
  (``qp.soft``, weight ``slack_penalty``, plus ``slack_quadratic`` for ADMM's convergence), so the
  QP stays feasible and s = aᵀU − b is how far x_u lies outside the restricted feasibility region
  (7.9), in the units of the anticipative row (5.29). Exactness of the penalty makes s = 0 and the
  relaxed loop equal to the hard one whenever the hard QP is feasible with multipliers below the
  penalty; so Σ‖s‖₁ vanishes exactly on the draws the controller survives.
* V_b [m]: the total slack of draw b. Once the relaxed loop leaves the region its x_u diverges, and V_b
  grows by orders of magnitude as r falls; the logarithm keeps those draws from swamping the
  gradient while keeping its slope μ/s_ref at V_b = 0, where the kink of J sits. s_ref =
  ``violation_scale`` [m] makes μ = ``violation_weight`` dimensionless, and a draw with V_b > s_ref
  counts as violating in the history (the ADMM tolerance leaves V_b ~ 1e-4 m on surviving draws).
* 𝒜(r): the share of the ZMP box area (half sizes h = robot.zmp_box/2) that the restriction removes,
  averaged over the control horizon's samples: the conservativeness, λ = ``area_weight``.

Gradients go through the ``lax.scan`` of ``ismpc.simulate(..., slack_penalty=...)``: each relaxed
QP is solved by our ADMM (``qp.solve``) and differentiated implicitly on its active set
(``qp.diff.kkt_vjp``); 𝒜 is analytic. Adam (optax) updates θ with a cosine-decayed step
(``learning_rate`` to 5 % of it over ``steps``), so that θ settles at J's kink instead of circling
it, and short memories (β₁ = ``beta1`` = 0.5, β₂ = ``beta2`` = 0.9): below the kink the gradient is
orders of magnitude larger than above it, and Adam's default β₂ = 0.999 would remember that scale
and stall above the kink. r is projected onto r ≥ 0. At the optimum r sits where the batch's last
violation vanishes, i.e. at the empirical minimum of the relaxed loop, as long as μ/s_ref·|dV/dr|
there exceeds λ·d𝒜/dr. The tuned θ is the iterate of least J (J jumps up just below the kink, so
it is the smallest r seen without violations); the last iterate is in the history too.

The tuned r is reported beside Prop. 7's analytic bound (7.11), or (7.21) for a constant
mid-range (``robust.min_restriction_slope``; also the discrete-QP bound
``robust.min_discrete_restriction_slope``), and the *empirical* minimum on the same batch: the
smallest r for which every draw's hard closed loop stays feasible, from a per-draw bisection
(:func:`empirical_min_slope`).

A tune file::

    [tune]
    base = "../nao_robust_prop7.toml"   # a preset or a config TOML (relative to this file)
    seed = 0                            # PRNG seed of the disturbance batch
    batch = 16                          # B, disturbance draws
    steps = 40                          # Adam iterations
    learning_rate = 1e-3                # Adam's step [units of θ]
    beta1 = 0.5                         # Adam's β₁ and β₂
    beta2 = 0.9
    params = ["robust.restriction_slope"]
    initial = [0.0]                     # θ_0 (default: the base config's values)
    violation_weight = 1.0              # μ
    violation_scale = 1e-3              # s_ref [m]
    area_weight = 1.0                   # λ
    slack_penalty = 1e3                 # ℓ1 weight of the softened stability rows
    slack_quadratic = 1e3               # ½·weight·s² added to it
    bisection_iterations = 12
    [config]                            # overrides of the base config (dotted or nested)
    simulation.duration = 3.0
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ismpc_jax import config, robust
from ismpc_jax._pytree import is_static
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.sweep.spec import flatten_table

__all__ = ["TuneError", "TuneSpec", "load_spec", "spec_from_dict", "check_spec", "conservativeness", "objective", "value_and_grad_fn",
           "draw_keys",
           "empirical_min_slope", "analytic_bounds", "tune", "run", "write_results", "SLOPE"]

SLOPE = "robust.restriction_slope"
_TUNE_KEYS = ("base", "seed", "batch", "steps", "learning_rate", "beta1", "beta2", "params", "initial", "violation_weight",
              "violation_scale", "area_weight", "slack_penalty", "slack_quadratic", "bisection_iterations", "description")
_TOP_KEYS = ("tune", "config")


class TuneError(ConfigError):
    """Invalid tune declaration; the message names the field, its value and what is allowed."""


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    """A validated tune declaration (see the module docstring)."""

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
    bisection_iterations: int = 12
    description: str = ""

    def to_toml(self) -> str:
        """The declaration with the resolved base config written next to it (``config.toml``)."""
        lines = ["[tune]", 'base = "config.toml"']
        for f in dataclasses.fields(self):
            if f.name in ("base", "base_source"):
                continue
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                value = list(value)
            lines.append(f"{f.name} = {json.dumps(value)}")
        lines.append(f"# base resolved from {json.dumps(self.base_source)}")
        return "\n".join(lines) + "\n"


def _fail(key: str, value: Any, allowed: str) -> TuneError:
    return TuneError(f"[tune] {key} = {value!r}: {allowed}")


def check_spec(spec: TuneSpec) -> None:
    """Every rule of a tune declaration, before any tracing (raises TuneError)."""
    cfg = spec.base
    for key, minimum in (("batch", 1), ("steps", 1), ("bisection_iterations", 1)):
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
    if not spec.params:
        raise _fail("params", [], f"must list at least one traced config field, e.g. [{SLOPE!r}]")
    if SLOPE not in spec.params:
        raise _fail("params", list(spec.params), f"must include {SLOPE!r} (the tuner reports r against Prop. 7)")
    if len(set(spec.params)) != len(spec.params):
        raise _fail("params", list(spec.params), "lists a field twice")
    for path in spec.params:
        _traced_scalar(cfg, path)
    if spec.initial and len(spec.initial) != len(spec.params):
        raise _fail("initial", list(spec.initial), f"must give one value per params entry ({len(spec.params)})")
    if any(not np.isfinite(v) for v in spec.initial):
        raise _fail("initial", list(spec.initial), "must be finite")
    reason = robust.given_slope_unused(cfg.robust)
    if reason is not None:
        raise TuneError(f"{reason} (the tuner tunes the given r, robust.restriction_slope)")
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


def _traced_scalar(cfg: Config, path: str) -> None:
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
        raise _fail("params", path, "is a static field (it fixes shapes or the program); only traced fields can be tuned")
    if np.shape(getattr(sec, key)) != ():
        raise _fail("params", path, "is a vector; only scalar fields can be tuned")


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
    for key in ("params", "initial"):
        if key in kwargs:
            if not isinstance(kwargs[key], list):
                raise _fail(key, kwargs[key], "must be a list")
            kwargs[key] = tuple(kwargs[key])
    if "initial" in kwargs and not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in kwargs["initial"]):
        raise _fail("initial", list(kwargs["initial"]), "must be a list of numbers")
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


# --------------------------------------------------------------------------------------
# the objective
# --------------------------------------------------------------------------------------
def _with(cfg: Config, params: Sequence[str], values):
    """cfg with the traced fields ``params`` set to ``values`` (traceable)."""
    from ismpc_jax._pytree import replace

    for path, v in zip(params, values):
        section, key = path.split(".")
        cfg = replace(cfg, **{section: replace(getattr(cfg, section), **{key: v})})
    return cfg


def conservativeness(cfg: Config, slope):
    """𝒜(r) (): share of the single-support ZMP box area removed by R(t), averaged over samples 1…C."""
    import jax.numpy as jnp

    from ismpc_jax import constraints

    C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
    half = jnp.stack([jnp.asarray(cfg.robot.zmp_box_x), jnp.asarray(cfg.robot.zmp_box_y)]) / 2
    times = delta * jnp.arange(1, C + 1, dtype=half.dtype)
    R = constraints.restriction(times, slope, jnp.broadcast_to(half, (C, 2)), cfg.robust.restriction,
                                cfg.robust.restriction_margin)
    return jnp.mean(1 - jnp.prod(1 - R / half, axis=-1))


def objective(spec: TuneSpec, cfg: Config, theta, keys):
    """J(θ) () and its parts for the draws ``keys`` (B, 2); traceable and differentiable in θ (P,).

    Returns (J, aux) with aux = {violation (B,) Σ_k ‖s_k‖₁ [m], area 𝒜, status_ok (B,) all QPs solved}.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, ismpc
    from ismpc_jax.qp.problem import Status

    c = _with(cfg, spec.params, [theta[i] for i in range(len(spec.params))])

    def one(key):
        traj = ismpc.simulate(c, disturbances.from_config(c, key), slack_penalty=spec.slack_penalty,
                              slack_quadratic=spec.slack_quadratic)
        v = jnp.sum(jnp.abs(traj.steps.violation))
        return v, jnp.all(traj.steps.status == Status.SOLVED)

    violation, ok = jax.vmap(one)(keys)
    area = conservativeness(c, c.robust.restriction_slope)
    J = spec.violation_weight * jnp.mean(jnp.log1p(violation / spec.violation_scale)) + spec.area_weight * area
    return J, {"violation": violation, "area": area, "status_ok": ok}


def draw_keys(seed: int, batch: int):
    """The batch's PRNG keys (B, 2): one draw of (7.1)/(7.2) each."""
    import jax

    return jax.random.split(jax.random.PRNGKey(seed), batch)


# --------------------------------------------------------------------------------------
# references: the analytic bounds and the empirical minimum
# --------------------------------------------------------------------------------------
def analytic_bounds(cfg: Config) -> dict[str, float]:
    """Prop. 7's smallest r for the sampled class: (7.11), or (7.21) for a constant mid-range, and its discrete-QP form.

    Δ_max = disturbance.random_range (the class the draws come from), 𝒯_max from (7.19) with
    robust.tail_velocity_max and T_p; also r_max = d/(2T_c) of (7.7), d the smaller box side.
    """
    from ismpc_jax import lip

    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    m = cfg.mpc
    delta_max = float(cfg.disturbance.random_range)
    constant = cfg.disturbance.random == "constant"
    tail = float(robust.tail_error_bound(eta, m.sampling_time, m.preview_horizon, cfg.robust.tail_velocity_max))
    d = min(float(cfg.robot.zmp_box_x), float(cfg.robot.zmp_box_y))
    return {
        "analytic": float(robust.min_restriction_slope(eta, m.sampling_time, m.control_horizon, delta_max, tail, constant)),
        "discrete": float(robust.min_discrete_restriction_slope(eta, m.sampling_time, m.control_samples, delta_max,
                                                                tail, constant)),
        "max": float(robust.max_restriction_slope(d, m.control_horizon)),
        "rule": "(7.21)" if constant else "(7.11)",
    }


def empirical_min_slope(cfg: Config, keys, upper: float, iterations: int = 12):
    """Per-draw smallest r [m/s] (B,) whose hard closed loop stays feasible, by bisection on [0, upper].

    ``restriction_search.slope_bisection`` per draw (the one bisection of the package), vmapped over the draws:
    resolution upper/2^iterations. A draw feasible at r = 0 gets 0; one infeasible at ``upper`` gets
    inf. The batch's empirical minimum is the max over draws.
    """
    import jax
    import jax.numpy as jnp

    from ismpc_jax import disturbances, restriction_search

    dtype = jnp.zeros(()).dtype
    probes = jnp.asarray([0.0, upper], dtype)

    def one(key):
        return restriction_search.slope_bisection(cfg, disturbances.from_config(cfg, key), probes, jnp.asarray(upper, dtype),
                                      iterations)

    res = jax.jit(jax.vmap(one))(keys)
    out = np.array(res["high"], float)
    failed = np.asarray(res["failed"])
    out[~failed[:, 0]] = 0.0
    out[failed[:, 1]] = np.inf
    return out


# --------------------------------------------------------------------------------------
# the optimizer
# --------------------------------------------------------------------------------------
def value_and_grad_fn(spec: TuneSpec, cfg: Config, keys):
    """jit(θ ↦ ((J, aux), ∇J)) for fixed draws; reusable across ``tune`` calls that share (cfg, keys) and the weights."""
    import jax

    return jax.jit(jax.value_and_grad(lambda th: objective(spec, cfg, th, keys), has_aux=True))


def tune(spec: TuneSpec, progress=None, value_and_grad=None) -> dict[str, np.ndarray]:
    """Adam on J(θ) over the spec's draws. Returns the history: theta (S+1, P), loss, violation, area, grad (S+1, P), ...

    Row s of theta is θ before step s (the last row: the tuned θ); loss[s] etc. are at theta[s].
    ``value_and_grad``: a ``value_and_grad_fn`` of the same spec's config and draws (skips a compile).
    """
    import jax.numpy as jnp
    import optax

    cfg = config.cast(spec.base)
    keys = draw_keys(spec.seed, spec.batch)
    theta0 = spec.initial or tuple(float(np.asarray(getattr(getattr(cfg, p.split(".")[0]), p.split(".")[1])))
                                   for p in spec.params)
    theta = jnp.asarray(theta0, jnp.zeros(()).dtype)
    slope_index = spec.params.index(SLOPE)
    if value_and_grad is None:
        value_and_grad = value_and_grad_fn(spec, cfg, keys)
    opt = optax.adam(optax.cosine_decay_schedule(spec.learning_rate, spec.steps, alpha=0.05), b1=spec.beta1,
                     b2=spec.beta2)
    state = opt.init(theta)
    hist: dict[str, list] = {k: [] for k in ("theta", "loss", "violation_mean", "violating_draws", "area", "grad",
                                             "solved_draws", "seconds")}
    for step in range(spec.steps + 1):
        t0 = time.perf_counter()
        (J, aux), g = value_and_grad(theta)
        J = float(J)
        hist["theta"].append(np.asarray(theta))
        hist["loss"].append(J)
        hist["violation_mean"].append(float(jnp.mean(aux["violation"])))
        hist["violating_draws"].append(int(jnp.sum(aux["violation"] > spec.violation_scale)))
        hist["area"].append(float(aux["area"]))
        hist["grad"].append(np.asarray(g))
        hist["solved_draws"].append(int(jnp.sum(aux["status_ok"])))
        hist["seconds"].append(time.perf_counter() - t0)
        if progress is not None:
            progress(step, hist)
        if step == spec.steps:
            break
        updates, state = opt.update(g, state, theta)
        theta = optax.apply_updates(theta, updates)
        theta = theta.at[slope_index].set(jnp.maximum(theta[slope_index], 0.0))  # r ≥ 0
    return {k: np.asarray(v) for k, v in hist.items()}


def run(spec: TuneSpec, out: str | Path, progress=None) -> dict[str, Any]:
    """Tune, compute the references on the same batch, and write everything under ``out``. Returns the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(config.to_toml(spec.base))
    (out / "tune.toml").write_text(spec.to_toml())
    t0 = time.perf_counter()
    history = tune(spec, progress)
    t_tune = time.perf_counter() - t0
    cfg = config.cast(spec.base)
    bounds = analytic_bounds(cfg)
    keys = draw_keys(spec.seed, spec.batch)
    upper = 2 * max(bounds["max"], bounds["analytic"])
    t0 = time.perf_counter()
    per_draw = empirical_min_slope(cfg, keys, upper, spec.bisection_iterations)
    t_bisect = time.perf_counter() - t0
    slope_index = spec.params.index(SLOPE)
    best = int(np.argmin(history["loss"]))
    summary = {
        "tuned_r": float(history["theta"][best][slope_index]), "best_step": best,
        "last_r": float(history["theta"][-1][slope_index]),
        "initial_r": float(history["theta"][0][slope_index]),
        "analytic_r": bounds["analytic"], "analytic_rule": bounds["rule"], "discrete_r": bounds["discrete"],
        "max_linear_r": bounds["max"],
        "empirical_r": float(np.max(per_draw)), "empirical_resolution": upper / 2**spec.bisection_iterations,
        "draws_feasible_at_zero": int(np.sum(per_draw == 0)), "batch": spec.batch, "seed": spec.seed,
        "steps": spec.steps, "initial_loss": float(history["loss"][0]), "tuned_loss": float(history["loss"][best]),
        "tuned_violating_draws": int(history["violating_draws"][best]),
        "tune_seconds": t_tune, "bisection_seconds": t_bisect,
        "params": list(spec.params), "tuned_theta": [float(v) for v in history["theta"][best]],
    }
    write_results(out, spec, history, per_draw, summary)
    return summary


def write_results(out: Path, spec: TuneSpec, history: Mapping[str, np.ndarray], per_draw: np.ndarray,
                  summary: Mapping[str, Any]) -> None:
    """history.npz, summary.json, tune.md (table) and tune.png (loss and r over iterations) under ``out``."""
    out = Path(out)
    np.savez(out / "history.npz", **history, params=np.asarray(spec.params), empirical_per_draw=per_draw,
             seed=spec.seed)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "tune.md").write_text(table(summary))
    figure(history, spec, summary, out / "tune.png")


def table(summary: Mapping[str, Any]) -> str:
    """The Markdown table of a tune run: tuned r beside the analytic bound and the empirical minimum."""
    s = summary
    res = s["empirical_resolution"]
    rows = [
        ("tuned r (Adam on J)", f"{s['tuned_r']:.5f}", f"least J, step {s['best_step']} of {s['steps']} from r_0 = "
                                                        f"{s['initial_r']:.5f} (last {s['last_r']:.5f}); B = {s['batch']}, "
                                                        f"seed {s['seed']}; {s['tuned_violating_draws']} draws violate"),
        (f"analytic bound {s['analytic_rule']}", f"{s['analytic_r']:.5f}", "robust.min_restriction_slope"),
        ("discrete-QP bound", f"{s['discrete_r']:.5f}", "robust.min_discrete_restriction_slope"),
        ("empirical minimum r", f"{s['empirical_r']:.5f}", f"bisection on the same B draws, ±{res:.1e}; "
                                                            f"{s['draws_feasible_at_zero']} of {s['batch']} feasible at r = 0"),
        ("largest linear r (7.7)", f"{s['max_linear_r']:.5f}", "d/(2T_c)"),
    ]
    lines = ["| quantity | r [m/s] | note |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


def figure(history: Mapping[str, np.ndarray], spec: TuneSpec, summary: Mapping[str, Any], path: Path) -> None:
    """Loss and r over the iterations, with the analytic bound and the empirical minimum as horizontal lines."""
    from ismpc_jax import plots

    fig, axes = plots.new_figure(1, 2, size=(10.0, 3.6))
    it = np.arange(len(history["loss"]))
    ax = axes.flat[0]
    ax.plot(it, history["loss"], color="black", label="J")
    ax.set_xlabel("Adam iteration")
    ax.set_ylabel("loss J")
    ax.set_yscale("log")
    ax.legend(loc="best")
    ax = axes.flat[1]
    r = np.asarray(history["theta"])[:, spec.params.index(SLOPE)]
    ax.plot(it, r, color="black", marker=".", label="r")
    ax.plot([summary["best_step"]], [summary["tuned_r"]], "o", mfc="none", color="black", ms=10, label="tuned (least J)")
    ax.axhline(summary["analytic_r"], color="tab:red", ls="--", label=f"analytic bound {summary['analytic_rule']}")
    ax.axhline(summary["discrete_r"], color="tab:red", ls=":", label="discrete-QP bound")
    ax.axhline(summary["empirical_r"], color="tab:cyan", ls="-", label="empirical minimum (bisection)")
    ax.set_xlabel("Adam iteration")
    ax.set_ylabel("r [m/s]")
    ax.legend(loc="best", fontsize=8)
    fig.suptitle("ismpc tune: restriction slope r")
    plots.save(fig, path)
