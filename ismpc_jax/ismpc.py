"""One MPC step and the closed loop as a ``lax.scan`` (Sect. 5.5), for any registered scheme.

An MPC step at t_k: plan the footsteps over T_p (Sect. 5.1), lay out the constraint geometry
over the horizons, let the scheme (``ismpc_jax.schemes``) build its QP (IS-MPC: ZMP rows
(5.10)/(5.12), stability constraint (5.19) with the configured tail; the standard MPC of
Sect. 5.6.4; automatic footstep placement of Ch. 6), solve it warm-started from the shifted
previous solution by the solve path of ``StepOptions``, apply the first input and integrate the
exact model (5.7) over the re-solve period.

Robust IS-MPC (Ch. 7) is orthogonal to the scheme: the plant is the perturbed LIP (3.13) driven
by the true w (and jumped by impulsive pushes); the stability constraint (7.3) and the
prediction model (7.4) use the w the controller has, per ``robust.compensation``: none, the
known value, or the observer's ŵ (``ismpc_jax.observer``, state carried in ``MpcState.observer``).
The ZMP restriction (7.8) shrinks the scheme's box (``zmp_geometry``).

Everything acts on one instance; vmap over configs (``config.stack``) for batches. An instance
whose QP fails carries ``failed`` and the step it failed at, and stops evolving: its state
stays finite and frozen for the rest of the run. An instance with bad data (a non-finite
state, a CoM height that gives no real η, a non-finite or negative box) fails at its first
step with status NON_FINITE or INVALID_INPUT, and its non-finite outputs read as fill values
(``FILL``); its batch-mates are unaffected.

Time: t_k = k · period, computed from the integer step count (``MpcState.step``), never
accumulated, so float32 runs switch phase at the same samples as float64 ones
(``timeline.switch_tolerance``).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import constraints, disturbances, footsteps, lip, qp, schemes
from ismpc_jax import observer as disturbance_observer
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax._pytree import replace as _replace
from ismpc_jax.config import Config
from ismpc_jax.config import cast as config_cast
from ismpc_jax.footsteps import GaitState, Plan
from ismpc_jax.qp import soft
from ismpc_jax.qp.problem import Status
from ismpc_jax.schemes import StepOptions
from ismpc_jax.schemes.base import reference_velocities, shifted_warm_start
from ismpc_jax.schemes.placement import build_qp as _build_placement
from ismpc_jax.schemes.standard import jerk_map, velocity_map
from ismpc_jax.timeline import Timeline, switch_tolerance, timeline

__all__ = ["MpcState", "StepOutput", "StepDetail", "Trajectory", "Rollout", "Model", "StepOptions", "FILL",
           "prepare", "initial_state", "build_qp", "build_placement_qp", "mpc_step", "rollout", "simulate", "run",
           "validate", "steps_in", "qp_size", "on_axes", "reference_velocities", "compensation", "input_status", "to_numpy"]

# Fill values of the outputs of an instance whose data are not finite (documented in docs/statuses.md):
# every non-finite float reads 0, a residual that was never computed (QP skipped) reads −1.
FILL = {"value": 0.0, "primal_residual": -1.0}


@pytree_dataclass
class Model:
    """Time-invariant data of a run (depends on traced parameters, so built inside the trace)."""

    eta: Array  # () η [1/s]
    weights: Array  # (C,) coefficients of the stability row (5.19)/(5.29)
    given: Array  # (N, 3) given footsteps, or (0, 3)
    observer: object = None  # disturbance_observer.Observer at the re-solve period (robust.compensation = "observer")
    scheme: object = None  # the scheme's own data (``Scheme.prepare``), e.g. the standard MPC's jerk factor


@pytree_dataclass
class MpcState:
    """Closed-loop state of one instance."""

    lip: Array  # (axes, 3) rows (x_c, ẋ_c, x_z) per axis (x, y; and z for the 3-D scheme of Sect. 8.2)
    gait: GaitState
    time: Array  # () t_k = step · period [s]
    warm_x: Array  # (n,) last solution (for the warm start)
    warm_y: Array  # (m,)
    rho: Array  # () last adapted ρ
    failed: Array  # () bool
    failed_step: Array  # () int32, −1 while feasible
    step: Array  # () int32
    footsteps: Array  # (M, 3) footsteps chosen by automatic placement at the last step (Ch. 6)
    observer: Array | None = None  # (axes, 5) predicted observer state x̂_{k|k−1} per axis (Sect. 7.5)


@pytree_dataclass
class StepOutput:
    """What one MPC step reports (stacked over the run in a Trajectory)."""

    time: Array
    com: Array  # (3,) p_c* = (x_c, y_c, z̄_c); the 3-D scheme's z_c; the two-mass scheme's whole-body CoM (3.28)
    com_velocity: Array  # (axes,): (2,) planar, (3,) with the vertical axis
    zmp: Array  # (axes,) x_z; two-mass scheme: the total ZMP (3.32) (the primary mass's is MpcState.lip)
    zmp_velocity: Array  # (axes,) the applied input
    unstable: Array  # (axes,) x_u
    status: Array  # int32 qp.Status
    iterations: Array  # int32
    primal_residual: Array  # −1 when the QP was not attempted
    support: Array  # (3,) current support point p_0
    support_side: Array
    next_footstep: Array  # (3,) p_1
    swing: Array  # (4,) swing foot (x, y, z, θ)
    box_center: Array  # (2,) ZMP box at t_k
    box_angle: Array
    box_half: Array  # (2,)
    failed: Array  # bool, after this step
    disturbance: Array  # (axes,) true w on the plant over this period [m/s²] (0 on z)
    compensation: Array  # (axes,) w used in (7.3)/(7.4): known, ŵ, or 0 [m/s²]
    prediction: Array  # (axes, 3) state at t_k + period by the prediction model (7.4) with that w
    violation: Array  # (axes,) slack of the softened stability rows [m] (solve = "relaxed"), else 0


@pytree_dataclass
class StepDetail:
    """What a step computed besides its output: the next state, the plan it used, the QP solution."""

    next: MpcState
    plan: Plan
    solution: qp.Solution


@pytree_dataclass
class Trajectory:
    """A closed-loop run: per-step outputs (leading axis K) and the final state."""

    steps: StepOutput
    final: MpcState


@pytree_dataclass
class Rollout:
    """A closed loop run by ``rollout``: the final state, the reduction's carry and its per-step records (axis K)."""

    final: MpcState
    carry: object
    records: object


def steps_in(cfg: Config) -> int:
    """Number of MPC steps K in the run (duration / re-solve period)."""
    return int(round(cfg.simulation.duration / cfg.mpc.period))


def _scheme(cfg: Config, options: StepOptions | None):
    return schemes.get(schemes.scheme_name(cfg, None if options is None else options.scheme))


def prepare(cfg: Config, options: StepOptions | None = None) -> Model:
    """Time-invariant data: η, stability weights, given footsteps, the observer, and the scheme's own data."""
    C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
    eta = lip.eta(cfg.robot.com_height, cfg.robot.gravity)
    weights = constraints.stability_weights(eta, delta, C, cfg.mpc.tail)
    dtype = jnp.asarray(eta).dtype
    own = _scheme(cfg, options).prepare(cfg, eta)  # first: a scheme's checks of the config come before any work
    given = jnp.asarray(footsteps.given_sequence(cfg)) if cfg.footsteps.mode == "given" else jnp.zeros((0, 3), dtype)
    obs = None
    if cfg.robust.compensation == "observer":
        obs = disturbance_observer.design(eta, cfg.mpc.period, cfg.robust.observer_poles)
    return Model(eta, weights, given, obs, own)


def _given(cfg: Config, model: Model) -> Array | None:
    return model.given if cfg.footsteps.mode == "given" else None


def initial_state(cfg: Config, options: StepOptions | None = None) -> MpcState:
    """Standing at rest: CoM and ZMP from the config, p_0 the midpoint of the feet."""
    state = _scheme(cfg, options).initial_lip(cfg)  # (axes, 3)
    n, m = qp_size(cfg, options)
    dtype = state.dtype
    M = cfg.footstep_placement.max_moving
    return MpcState(state, footsteps.initial_gait_state(cfg), jnp.asarray(0.0, dtype), jnp.zeros(n, dtype),
                    jnp.zeros(m, dtype), jnp.asarray(cfg.solver.rho, dtype), jnp.asarray(False),
                    jnp.asarray(-1, jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((M, 3), dtype),
                    disturbance_observer.initial_state(state))


def qp_size(cfg: Config, options: StepOptions | None = None) -> tuple[int, int]:
    """(n, m) of the MPC's QP for this config."""
    return _scheme(cfg, options).qp_size(cfg)


def build_qp(cfg: Config, model: Model, state: MpcState, tl: Timeline, known_disturbance: Array | None = None):
    """The condensed QP of ``mpc.scheme`` ("ismpc" or "standard") at t_k: (operator, q, l, u). Layout: qp.structured."""
    parts = schemes.get(cfg.mpc.scheme).build(cfg, model, state, None, tl, known_disturbance, 1e-9)
    return parts.op, parts.q, parts.l, parts.u


def build_placement_qp(cfg: Config, model: Model, state: MpcState, plan: Plan, tl: Timeline,
                       known_disturbance: Array | None = None):
    """The automatic-placement QP (Ch. 6) at t_k; see ``placement.build``."""
    return _build_placement(schemes.get("placement"), cfg, model, state, plan, tl, known_disturbance)


def _warm_start(cfg: Config, state: MpcState) -> qp.WarmStart:
    """Deprecated: ``schemes.base.shifted_warm_start``."""
    return shifted_warm_start(cfg, state, state.lip.shape[0])


def compensation(cfg: Config, model: Model, state: MpcState, known: Array | None,
                 measured: Array | None = None) -> tuple[Array | None, Array | None]:
    """(w for (7.3)/(7.4) or None, corrected observer estimate x̂_{k|k} (axes, 5) or None), per robust.compensation."""
    kind = cfg.robust.compensation
    if kind == "observer":
        obs = model.observer
        # the measured x_c and x_z at t_k: the plant's (state.lip) unless a measurement is given
        y = disturbance_observer.measure(state.lip if measured is None else jnp.asarray(measured, state.lip.dtype))
        est = jax.vmap(lambda e, yi: disturbance_observer.correct(obs, e, yi))(state.observer, y)
        if cfg.robust.observer_rate:
            # the observer's exosystem is a ramp: −(1/η)∫e^{−ητ}(ŵ + ŵ̇τ)dτ = −(ŵ + ŵ̇/η)/η²
            return est[:, 3] + est[:, 4] / model.eta, est
        return est[:, 3], est
    if kind == "known":
        axes = state.lip.shape[0]
        return (jnp.zeros(axes, state.lip.dtype) if known is None else jnp.asarray(known, state.lip.dtype)), None
    return None, None  # nominal IS-MPC ignores whatever it is told


_compensation = compensation  # deprecated name


def input_status(model: Model, state: MpcState, tl: Timeline, parts) -> Array:
    """int32 status of the step's data before solving: NON_FINITE (state or QP data), INVALID_INPUT (η, box), else UNSOLVED.

    INVALID_INPUT: η not a positive real (e.g. a negative CoM height) or a ZMP box that is not finite and ≥ 0.
    NON_FINITE: a non-finite LIP state or observer state, q, or a NaN bound (±inf bounds are allowed).
    """
    bad_model = ~(jnp.isfinite(model.eta) & (model.eta > 0))
    bad_box = ~jnp.all(jnp.isfinite(tl.center)) | ~jnp.all(jnp.isfinite(tl.half_size)) | jnp.any(tl.half_size < 0)
    bad_state = ~jnp.all(jnp.isfinite(state.lip))
    if state.observer is not None:
        bad_state = bad_state | ~jnp.all(jnp.isfinite(state.observer))
    bad_qp = ~jnp.all(jnp.isfinite(parts.q)) | jnp.any(jnp.isnan(parts.l)) | jnp.any(jnp.isnan(parts.u))
    return jnp.where(bad_model | bad_box, Status.INVALID_INPUT,
                     jnp.where(bad_state | bad_qp, Status.NON_FINITE, Status.UNSOLVED)).astype(jnp.int32)


def _finite(tree, fill: float = 0.0):
    """Replace non-finite entries of the floating leaves of ``tree`` by ``fill``."""
    def clean(x):
        if x is None or not jnp.issubdtype(jnp.result_type(x), jnp.inexact):
            return x
        return jnp.where(jnp.isfinite(x), x, jnp.asarray(fill, x.dtype))

    return jax.tree.map(clean, tree)


def _options(options: StepOptions | None, differentiable: bool, slack_penalty: float, slack_quadratic: float) -> StepOptions:
    legacy = StepOptions.from_flags(differentiable, slack_penalty, slack_quadratic)
    if options is None:
        return legacy
    if legacy != StepOptions() and legacy != options:
        raise ValueError(f"options = {options!r} and the flags differentiable = {differentiable!r}, slack_penalty = "
                         f"{slack_penalty!r}, slack_quadratic = {slack_quadratic!r} disagree: give one or the other")
    return options


@qp.full_precision
def mpc_step(cfg: Config, model: Model, state: MpcState, true_disturbance: Array | None = None,
             known_disturbance: Array | None = None, jump: Array | None = None,
             differentiable: bool = False, slack_penalty: float = 0.0, slack_quadratic: float = 0.0,
             measured: Array | None = None, options: StepOptions | None = None
             ) -> tuple[MpcState, StepOutput, Plan, qp.Solution]:
    """One MPC iteration at t_k = state.time of the scheme the config (or ``options.scheme``) names.

    Args:
        true_disturbance: w (2,) [m/s²] acting on the plant over this period (3.13); None: 0. This, the
            known w and the jump are horizontal: a scheme with a vertical axis gets them with zeros on z.
        known_disturbance: w the controller is told; used in (7.3)/(7.4) when robust.compensation = "known".
        jump: (2, 3) increment of the plant state at the end of the period (impulsive pushes); None: 0.
        measured: (2, 3) measured (x_c, ẋ_c, x_z) per axis that the observer corrects from (its x_c and
            x_z; e.g. a physics simulator's measurements); None: ``state.lip``.
        options: static ``StepOptions``: the solve path ("operator"; "factored", ``qp.solve_factored``
            with implicit differentiation in the bounds, so gradients reach r, disturbances and the
            state; "relaxed", the stability rows (7.3) softened with an exact ℓ1 penalty by ``qp.soft``:
            the QP stays feasible, ``StepOutput.violation`` is the slack, and the dense relaxed QP is
            solved by ``qp.solve``, differentiable in every datum; the soft surrogate of infeasibility
            that ``ismpc_jax.tune`` optimizes) and an optional scheme override.
        differentiable, slack_penalty, slack_quadratic: the same options as loose flags (deprecated:
            ``StepOptions.from_flags``); give either these or ``options``.
    """
    opts = _options(options, differentiable, slack_penalty, slack_quadratic)
    scheme = _scheme(cfg, opts)
    # disturbances and pushes are horizontal (x, y): a scheme with a vertical axis sees zero on it
    true_disturbance, known_disturbance, jump = (on_axes(v, scheme.axes) for v in (true_disturbance, known_disturbance, jump))
    P, delta = cfg.mpc.preview_samples, cfg.mpc.sampling_time
    period = cfg.mpc.period
    tol = switch_tolerance(delta, period)
    dtype = state.lip.dtype
    t = state.time
    plan = footsteps.plan(cfg, state.gait, t, given=_given(cfg, model), tolerance=tol)
    tl = timeline(plan, t, delta, P, tol)
    w_comp, estimate = compensation(cfg, model, state, known_disturbance, measured)
    parts = scheme.build(cfg, model, state, plan, tl, w_comp, tol)
    bad = input_status(model, state, tl, parts)
    refused = ~state.failed & (bad != Status.UNSOLVED)
    violation = jnp.zeros(scheme.axes, dtype)
    if opts.solve == "relaxed":
        if not scheme.stability_rows:
            raise ValueError(f"solve = 'relaxed' (slack_penalty > 0) needs a scheme with stability rows to soften: "
                             f"mpc.scheme = 'ismpc' without automatic footstep placement; scheme {scheme.name!r} has none")
        sol, violation = _solve_relaxed(parts.op, parts.q, parts.l, parts.u, cfg.solver, parts.warm, opts.slack_penalty,
                                        opts.slack_quadratic, scheme.stability_rows)
        op_final = parts.op
    elif opts.solve == "factored":
        sol = qp.solve_factored(parts.op, parts.q, parts.l, parts.u, cfg.solver, parts.warm)
        op_final = parts.op
    else:
        # an instance that failed earlier is frozen, one with bad data is refused: skip their QP so that a batch
        # does not wait on them
        skip = jnp.where(state.failed, Status.SKIPPED, bad).astype(jnp.int32)
        sol, op_final = qp.solve_operator(parts.op, parts.q, parts.l, parts.u, cfg.solver, parts.warm, status0=skip,
                                          return_operator=True, shift=parts.reference)
    if opts.solve != "operator":
        sol = _replace(sol, status=jnp.where(refused, bad, sol.status).astype(jnp.int32))
    ok = sol.solved  # SOLVED, or the cap within 10× the tolerances
    u0, chosen, plan = scheme.extract(cfg, state, plan, sol, ok)
    # t_{k+1} from the step count: an accumulated t + period drifts in float32 and moves phase switches
    t_next = (state.step + 1).astype(dtype) * jnp.asarray(period, dtype)
    new_gait = footsteps.advance(state.gait, plan, t_next, tol)
    w = jnp.zeros(scheme.axes, dtype) if true_disturbance is None else jnp.asarray(true_disturbance, dtype)
    new_lip = scheme.integrate(cfg, model, state.lip, u0, w, period)  # the plant (3.13)
    if jump is not None:
        new_lip = new_lip + jnp.asarray(jump, new_lip.dtype)
    w_used = jnp.zeros(scheme.axes, dtype) if w_comp is None else w_comp
    prediction = scheme.integrate(cfg, model, state.lip, u0, w_used, period)  # the prediction model (7.4)
    new_lip = scheme.relabel(cfg, new_lip, state.gait, new_gait, plan)
    prediction = scheme.relabel(cfg, prediction, state.gait, new_gait, plan)
    new_observer = state.observer
    if estimate is not None:
        new_observer = jax.vmap(lambda e, v: disturbance_observer.predict(model.observer, e, v))(estimate, u0)
    switched = new_gait.step_count != state.gait.step_count
    # slots move down by one when the next support takes over
    M = cfg.footstep_placement.max_moving
    next_chosen = jnp.where(switched, jnp.concatenate([chosen[1:], plan.pose[M + 1:M + 2]]), chosen)
    warm_y = scheme.next_dual(cfg, sol, switched)
    failed = state.failed | ~ok
    newly = failed & ~state.failed
    keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(failed, b, a), new, old)  # noqa: E731
    rho = op_final.step  # every scheme's operator is a qp.StructuredOperator: its adapted ρ
    nxt = MpcState(
        keep(new_lip, state.lip), keep(new_gait, state.gait), t_next,  # time runs on; the rest freezes
        keep(sol.x, state.warm_x), keep(warm_y, state.warm_y), keep(jnp.asarray(rho, state.rho.dtype), state.rho),
        failed, jnp.where(newly, state.step, state.failed_step).astype(jnp.int32), state.step + 1,
        keep(next_chosen, state.footsteps),
        keep(new_observer, state.observer),
    )
    swing = scheme.swing_foot(cfg, state.gait, plan, t)
    applied = jnp.where(ok & ~state.failed, u0, 0.0)
    com, com_velocity, zmp = scheme.body_outputs(cfg, model, state, plan, tl)
    out = StepOutput(
        t, com, com_velocity, zmp,
        applied, lip.unstable_component(state.lip, model.eta), sol.status, sol.iterations,
        # no residual was computed for a skipped or refused QP (qp fills 0 there): say so with FILL's −1
        jnp.where(jnp.isfinite(sol.primal_residual) & (sol.status != Status.SKIPPED) & ~refused, sol.primal_residual,
                  FILL["primal_residual"]).astype(dtype),
        plan.pose[0], plan.side[0], plan.pose[1], swing, tl.center[0], tl.angle[0], tl.half_size[0], failed,
        w, w_used, prediction, violation.astype(dtype),
    )
    # a failed instance's outputs and frozen state stay finite (its data may not be): see FILL
    return _finite(nxt, FILL["value"]), _finite(out, FILL["value"]), plan, sol


def on_axes(value: Array | None, axes: int) -> Array | None:
    """A per-axis array (k, …) with k ≤ axes padded with zero rows to (axes, …); None stays None."""
    if value is None:
        return None
    value = jnp.asarray(value)
    extra = axes - value.shape[0] if value.ndim else 0
    if extra <= 0:
        return value
    return jnp.concatenate([value, jnp.zeros((extra,) + value.shape[1:], value.dtype)], axis=0)


def _solve_relaxed(op, q: Array, l: Array, u: Array, settings, warm: qp.WarmStart,
                   penalty: float, quadratic: float, rows: int = 2) -> tuple[qp.Solution, Array]:
    """The QP with its last ``rows`` (stability) rows softened (``qp.soft``): (solution restricted to (U, rows), slack [m])."""
    P, A = op.dense()
    n, m = P.shape[0], A.shape[0]
    Ps, qs, As, ls, us = soft.soften(P, q, A, l, u, rows, penalty, quadratic)
    # kkt_vjp scales its regularization by the largest cost entry, here the slacks' weight; keep it at the
    # level the IS-MPC QP gets (measured: 1e3 × 1e-10 biased d/dr by 0.1 %, 1e-10 matches central differences)
    settings = _replace(settings, diff_regularization=settings.diff_regularization / max(1.0, float(quadratic)))
    pad = lambda v: jnp.concatenate([v, jnp.zeros(2 * rows, v.dtype)])  # noqa: E731  (slacks start at 0)
    full = qp.solve(Ps, qs, As, ls, us, settings, qp.WarmStart(pad(warm.x), None, pad(warm.y)))
    sol = qp.Solution(full.x[:n], full.y[:m], full.z[:m], full.status, full.iterations, full.primal_residual,
                      full.dual_residual)
    return sol, soft.violation(full.x, n, rows)


DisturbanceFn = Callable[[Array, MpcState], tuple[Array, Array]]
Reduce = Callable[[object, MpcState, StepOutput, StepDetail], tuple[object, object]]


def _disturbance_at(disturbance, state: MpcState, period: float, eta: Array) -> tuple[Array | None, Array | None, Array | None]:
    """Deprecated: ``disturbances.sample_at(disturbance, state.time, period, eta, dtype, state=state)``."""
    if disturbance is None:
        return None, None, None
    s = disturbances.sample_at(disturbance, state.time, period, eta, state.lip.dtype, state=state)
    return s.true, s.known, s.jump


def rollout(cfg: Config, scenario=None, steps: int | None = None, options: StepOptions | None = None,
            reduce: Reduce | None = None, init=None, dtype=None) -> Rollout:
    """The closed loop of one instance: ``mpc_step`` under one ``lax.scan`` (traceable: jit and vmap it).

    Args:
        scenario: what ``disturbances.sample_at`` takes: None, a ``disturbances.Scenario`` (a pytree: pass
            it through jit and vmap), a function ``f(t, state) -> (true w (2,), known w (2,))``, or a tuple
            of these (summed).
        steps: number of MPC steps K; default duration / period.
        options: static ``StepOptions`` of every step.
        reduce: ``reduce(carry, state, output, detail) -> (carry, record)`` called after each step with the
            state at t_k, its ``StepOutput`` and ``StepDetail`` (next state, plan, solution); the records are
            stacked over the run (return None to keep none). None: the records are the ``StepOutput``s.
        init: the reduction's initial carry.
        dtype: floating dtype of the run; default float64 with x64 enabled, else float32.
    Returns ``Rollout(final, carry, records)``.
    """
    opts = StepOptions() if options is None else options
    cfg = config_cast(cfg, dtype)
    model = prepare(cfg, opts)
    state0 = initial_state(cfg, opts)
    K = steps_in(cfg) if steps is None else steps
    period = cfg.mpc.period

    def body(carry, _):
        state, acc = carry
        s = disturbances.sample_at(scenario, state.time, period, model.eta, state.lip.dtype, state=state)
        nxt, out, plan, sol = mpc_step(cfg, model, state, s.true, s.known, s.jump, options=opts)
        if reduce is None:
            return (nxt, acc), out
        acc, record = reduce(acc, state, out, StepDetail(nxt, plan, sol))
        return (nxt, acc), record

    (final, carry), records = jax.lax.scan(body, (state0, init), None, length=K)
    return Rollout(final, carry, records)


def simulate(cfg: Config, disturbance=None, steps: int | None = None, dtype=None,
             differentiable: bool = False, slack_penalty: float = 0.0, slack_quadratic: float = 0.0,
             options: StepOptions | None = None) -> Trajectory:
    """Run the closed loop for one instance and keep every step (``rollout`` without a reduction).

    Args:
        disturbance: as ``rollout``'s scenario.
        differentiable, slack_penalty, slack_quadratic: static; the solve path as loose flags
            (``StepOptions.from_flags``); or give ``options``.
    """
    opts = _options(options, differentiable, slack_penalty, slack_quadratic)
    r = rollout(cfg, disturbance, steps, opts, dtype=dtype)
    return Trajectory(r.records, r.final)


_jerk_map, _velocity_map = jerk_map, velocity_map  # deprecated names (``schemes.standard``)


def validate(cfg: Config) -> None:
    """Eager checks of a config before tracing (raises ConfigError)."""
    footsteps.check_inputs(cfg)


def run(cfg: Config, disturbance: DisturbanceFn | None = None) -> Trajectory:
    """Validate, compile and run one instance."""
    validate(cfg)
    return jax.jit(lambda c: simulate(c, disturbance))(cfg)


def to_numpy(traj: Trajectory) -> dict[str, np.ndarray]:
    """Flat dict of NumPy arrays (for .npz files)."""
    out = {}
    for name in traj.steps.__dataclass_fields__:
        out[name] = np.asarray(getattr(traj.steps, name))
    out["failed_step"] = np.asarray(traj.final.failed_step)
    return out
