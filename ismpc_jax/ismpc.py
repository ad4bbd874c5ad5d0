"""One IS-MPC step and the closed loop as a ``lax.scan`` (Sect. 5.5).

An MPC step at t_k: plan the footsteps over T_p (Sect. 5.1), lay out the constraint geometry
over the horizons, build the condensed QP in the ZMP velocities (ZMP rows (5.10)/(5.12),
stability constraint (5.19) with the configured tail), solve it warm-started from the shifted
previous solution, apply the first input and integrate the exact model (5.7) over the re-solve
period. The standard MPC of Sect. 5.6.4 (no stability constraint, ‖CoM jerk‖² cost) runs in
the same loop with ``mpc.scheme = "standard"``.

Robust IS-MPC (Ch. 7): the plant is the perturbed LIP (3.13) driven by the true w (and jumped by
impulsive pushes); the stability constraint (7.3) and the prediction model (7.4) use the w the
controller has, per ``robust.compensation``: none, the known value, or the observer's ŵ
(``ismpc_jax.observer``, state carried in ``MpcState.observer``). The ZMP restriction (7.8) uses
the slope of ``robust.restriction_slope`` (``robust.slope_rule``).

Everything acts on one instance; vmap over configs (``config.stack``) for batches. An instance
whose QP fails carries ``failed`` and the step it failed at, and stops evolving: its state
stays finite and frozen for the rest of the run.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import constraints, footsteps, lip, placement, qp, robust
from ismpc_jax import observer as disturbance_observer
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax._pytree import replace as _replace
from ismpc_jax.config import Config
from ismpc_jax.config import cast as config_cast
from ismpc_jax.footsteps import GaitState, Plan
from ismpc_jax.qp import soft, structured
from ismpc_jax.qp.problem import Status
from ismpc_jax.swing import swing_foot
from ismpc_jax.timeline import Timeline, timeline

__all__ = ["MpcState", "StepOutput", "Trajectory", "Model", "prepare", "initial_state", "build_qp", "mpc_step",
           "simulate", "run", "validate", "steps_in"]


@pytree_dataclass
class Model:
    """Time-invariant data of a run (depends on traced parameters, so built inside the trace)."""

    eta: Array  # () η [1/s]
    weights: Array  # (C,) e^{−iηδ}
    velocity_map: Array  # (C, 3) e2ᵀA^i: CoM velocity at sample i from the state (standard MPC)
    baseline: object  # DenseCostZmpOperator for the standard MPC, or None
    jerk_map: Array  # (C, C) J with jerk = J u + η² Φ s (standard MPC)
    given: Array  # (N, 3) given footsteps, or (0, 3)
    observer: object = None  # disturbance_observer.Observer at the re-solve period (robust.compensation = "observer")


@pytree_dataclass
class MpcState:
    """Closed-loop state of one instance."""

    lip: Array  # (2, 3) rows (x_c, ẋ_c, x_z) for x and y
    gait: GaitState
    time: Array  # () [s]
    warm_x: Array  # (2C,) last solution (for the warm start)
    warm_y: Array  # (m,)
    rho: Array  # () last adapted ρ
    failed: Array  # () bool
    failed_step: Array  # () int32, −1 while feasible
    step: Array  # () int32
    footsteps: Array  # (M, 3) footsteps chosen by automatic placement at the last step (Ch. 6)
    observer: Array | None = None  # (2, 5) predicted observer state x̂_{k|k−1} per axis (Sect. 7.5)


@pytree_dataclass
class StepOutput:
    """What one MPC step reports (stacked over the run in a Trajectory)."""

    time: Array
    com: Array  # (3,) p_c* = (x_c, y_c, z̄_c)
    com_velocity: Array  # (2,)
    zmp: Array  # (2,)
    zmp_velocity: Array  # (2,) the applied input
    unstable: Array  # (2,) x_u
    status: Array  # int32 qp.Status
    iterations: Array  # int32
    primal_residual: Array
    support: Array  # (3,) current support point p_0
    support_side: Array
    next_footstep: Array  # (3,) p_1
    swing: Array  # (4,) swing foot (x, y, z, θ)
    box_center: Array  # (2,) ZMP box at t_k
    box_angle: Array
    box_half: Array  # (2,)
    failed: Array  # bool, after this step
    disturbance: Array  # (2,) true w on the plant over this period [m/s²]
    compensation: Array  # (2,) w used in (7.3)/(7.4): known, ŵ, or 0 [m/s²]
    prediction: Array  # (2, 3) state at t_k + period by the prediction model (7.4) with that w
    violation: Array  # (2,) slack of the softened stability rows [m] (``slack_penalty`` > 0), else 0


@pytree_dataclass
class Trajectory:
    """A closed-loop run: per-step outputs (leading axis K) and the final state."""

    steps: StepOutput
    final: MpcState


def steps_in(cfg: Config) -> int:
    """Number of MPC steps K in the run (duration / re-solve period)."""
    return int(round(cfg.simulation.duration / cfg.mpc.period))


def _velocity_map(eta: Array, delta: float, C: int) -> Array:
    a, _ = lip.discrete_model(eta, delta)

    def body(M, _):
        return M @ a, M[1]

    _, rows = jax.lax.scan(body, jnp.eye(3, dtype=a.dtype), None, length=C)
    return rows  # row i = e2ᵀ A^i


def _jerk_map(eta: Array, delta: float, C: int) -> Array:
    """J (C, C): jerk_i = η² (ẋ_c^{k+i} − ẋ_z^{k+i}) = (J u)_i + η² e2ᵀA^i s."""
    a, b = lip.discrete_model(eta, delta)

    def body(v, _):
        return a @ v, v[1]

    _, g = jax.lax.scan(body, b, None, length=C)  # g[n] = e2ᵀ A^n B
    i = jnp.arange(C)
    lag = i[:, None] - 1 - i[None, :]
    G = jnp.where(lag >= 0, g[jnp.clip(lag, 0, C - 1)], 0.0)
    return eta**2 * (G - jnp.eye(C, dtype=g.dtype))


def prepare(cfg: Config) -> Model:
    """Time-invariant data: η, stability weights, and the standard MPC's factor."""
    C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
    eta = lip.eta(cfg.robot.com_height, cfg.robot.gravity)
    weights = constraints.stability_weights(eta, delta, C, cfg.mpc.tail)
    dtype = jnp.asarray(eta).dtype
    given = jnp.asarray(footsteps.given_sequence(cfg)) if cfg.footsteps.mode == "given" else jnp.zeros((0, 3), dtype)
    if cfg.mpc.scheme == "standard":
        J = _jerk_map(eta, delta, C)
        H = 2 * cfg.mpc.jerk_weight * J.T @ J
        baseline = structured.dense_cost_zmp_operator(H, delta, None, cfg.solver)
        vmap_ = _velocity_map(eta, delta, C)
    else:
        J = jnp.zeros((0, 0), dtype)
        baseline = None
        vmap_ = jnp.zeros((0, 3), dtype)
    obs = None
    if cfg.robust.compensation == "observer":
        obs = disturbance_observer.design(eta, cfg.mpc.period, cfg.robust.observer_poles)
    return Model(eta, weights, vmap_, baseline, J, given, obs)


def _given(cfg: Config, model: Model) -> Array | None:
    return model.given if cfg.footsteps.mode == "given" else None


def initial_state(cfg: Config) -> MpcState:
    """Standing at rest: CoM and ZMP from the config, p_0 the midpoint of the feet."""
    sim = cfg.simulation
    com, vel, zmp = (jnp.asarray(v) for v in (sim.initial_com, sim.initial_com_velocity, sim.initial_zmp))
    state = jnp.stack([com, vel, zmp], axis=-1)  # (2, 3)
    n, m = qp_size(cfg)
    dtype = state.dtype
    M = cfg.footstep_placement.max_moving
    return MpcState(state, footsteps.initial_gait_state(cfg), jnp.asarray(0.0, dtype), jnp.zeros(n, dtype),
                    jnp.zeros(m, dtype), jnp.asarray(cfg.solver.rho, dtype), jnp.asarray(False),
                    jnp.asarray(-1, jnp.int32), jnp.asarray(0, jnp.int32), jnp.zeros((M, 3), dtype),
                    disturbance_observer.initial_state(state))


def qp_size(cfg: Config) -> tuple[int, int]:
    """(n, m) of the MPC's QP for this config."""
    C = cfg.mpc.control_samples
    n, m = 2 * C, 2 * C + (2 if cfg.mpc.scheme == "ismpc" else 0)
    if cfg.footstep_placement.automatic:
        n_v, m_e = placement.sizes(cfg)
        n, m = n + n_v, m + m_e
    return n, m


def reference_velocities(tl: Timeline, zmp: Array, delta: float, C: int) -> Array:
    """ZMP velocities (2C,) that move the ZMP from x_z^k along the box midpoints: the solver's reference point."""
    path = jnp.concatenate([zmp[None], tl.center[1:C + 1]], axis=0)  # (C+1, 2)
    return (jnp.diff(path, axis=0) / delta).T.reshape(-1)


def build_qp(cfg: Config, model: Model, state: MpcState, tl: Timeline, known_disturbance: Array | None = None):
    """The condensed QP at t_k: (operator, q, l, u). Layout: qp.structured."""
    C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    eta = model.eta
    x = state.lip
    zmp = x[:, 2]
    shrink = None
    if cfg.robust.restriction != "none":
        rel_t = tl.time[1:C + 1] - tl.time[0]
        shrink = constraints.restriction(rel_t, robust.restriction_slope(cfg, eta), tl.half_size[1:C + 1],
                                         cfg.robust.restriction, cfg.robust.restriction_margin)
    l_z, u_z, angles = constraints.zmp_bounds(tl, zmp, C, shrink)
    dtype = x.dtype
    if cfg.mpc.scheme == "standard":
        op = model.baseline.with_angles(angles)
        j0 = eta**2 * (x @ model.velocity_map.T)  # (2, C): η² e2ᵀA^i s per axis
        q = (2 * cfg.mpc.jerk_weight * j0 @ model.jerk_map).reshape(-1)
        return op, q.astype(dtype), l_z, u_z
    unstable = lip.unstable_component(x, eta)
    b = constraints.stability_rhs(unstable, zmp, tl, eta, delta, C, P, cfg.mpc.tail, cfg.mpc.residual_tail,
                                  known_disturbance)
    op = structured.zmp_operator(angles, delta, model.weights, cfg.solver, rho=state.rho)
    return op, jnp.zeros(2 * C, dtype), jnp.concatenate([l_z, b]), jnp.concatenate([u_z, b])


def build_placement_qp(cfg: Config, model: Model, state: MpcState, plan: Plan, tl: Timeline,
                       known_disturbance: Array | None = None) -> placement.PlacementQP:
    """The automatic-placement QP (Ch. 6) at t_k; see ``placement.build``."""
    C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    eta, x = model.eta, state.lip
    zmp = x[:, 2]
    b = constraints.stability_rhs(lip.unstable_component(x, eta), zmp, tl, eta, delta, C, P, cfg.mpc.tail,
                                  cfg.mpc.residual_tail, known_disturbance)
    shrink = None
    if cfg.robust.restriction != "none":
        rel_t = tl.time[1:C + 1] - tl.time[0]
        shrink = constraints.restriction(rel_t, robust.restriction_slope(cfg, eta), tl.half_size[1:C + 1],
                                         cfg.robust.restriction, cfg.robust.restriction_margin)
    heading = None
    if cfg.footstep_placement.objective == "goal":
        heading = placement.goal_heading(cfg, plan.pose[0], cfg.footstep_placement.max_moving)
    return placement.build(cfg, plan, tl, zmp, model.weights, b, state.rho, state.time, state.footsteps, heading, shrink)


def _shift(v: Array, C: int, k: int) -> Array:
    """Shift a per-coordinate horizon vector (k·C,) by one sample, repeating the last."""
    V = v.reshape(k, C)
    return jnp.concatenate([V[:, 1:], V[:, -1:]], axis=1).reshape(-1)


def _warm_start(cfg: Config, state: MpcState) -> qp.WarmStart:
    C = cfg.mpc.control_samples
    if abs(cfg.mpc.period - cfg.mpc.sampling_time) > 1e-12:
        return qp.WarmStart(state.warm_x, None, state.warm_y)  # the grid moved by a fraction of δ
    x, y = state.warm_x, state.warm_y
    x_u = _shift(x[: 2 * C], C, 2)
    y_zmp = _shift(y[: 2 * C], C, 2)
    return qp.WarmStart(jnp.concatenate([x_u, x[2 * C:]]), None, jnp.concatenate([y_zmp, y[2 * C:]]))


def _compensation(cfg: Config, model: Model, state: MpcState, known: Array | None,
                  measured: Array | None = None) -> tuple[Array | None, Array | None]:
    """(w for (7.3)/(7.4) or None, corrected observer estimate x̂_{k|k} (2, 5) or None), per robust.compensation."""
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
        return (jnp.zeros(2, state.lip.dtype) if known is None else jnp.asarray(known, state.lip.dtype)), None
    return None, None  # nominal IS-MPC ignores whatever it is told


@qp.full_precision
def mpc_step(cfg: Config, model: Model, state: MpcState, true_disturbance: Array | None = None,
             known_disturbance: Array | None = None, jump: Array | None = None,
             differentiable: bool = False, slack_penalty: float = 0.0, slack_quadratic: float = 0.0,
             measured: Array | None = None) -> tuple[MpcState, StepOutput, Plan, qp.Solution]:
    """One IS-MPC iteration at t_k = state.time; integrates the plant over one re-solve period.

    Args:
        true_disturbance: w (2,) [m/s²] acting on the plant over this period (3.13); None: 0.
        known_disturbance: w the controller is told; used in (7.3)/(7.4) when robust.compensation = "known".
        jump: (2, 3) increment of the plant state at the end of the period (impulsive pushes); None: 0.
        differentiable: solve with ``qp.solve_factored`` (implicit differentiation in the bounds,
            so gradients reach r, disturbances and the state) instead of ``qp.solve_operator``.
        slack_penalty: static; > 0 softens the stability rows (7.3) with an exact ℓ1 penalty of this
            weight (``qp.soft``): the QP stays feasible, ``StepOutput.violation`` is the slack, and the
            dense relaxed QP is solved by ``qp.solve`` (differentiable in every datum). The
            soft surrogate of infeasibility that ``ismpc_jax.tune`` optimizes; IS-MPC without
            automatic placement only.
        measured: (2, 3) measured (x_c, ẋ_c, x_z) per axis that the observer corrects from (its x_c and
            x_z; e.g. a physics simulator's measurements); None: ``state.lip``.
    """
    C, P, delta = cfg.mpc.control_samples, cfg.mpc.preview_samples, cfg.mpc.sampling_time
    period = cfg.mpc.period
    t = state.time
    plan = footsteps.plan(cfg, state.gait, t, given=_given(cfg, model))
    tl = timeline(plan, t, delta, P)
    w_comp, estimate = _compensation(cfg, model, state, known_disturbance, measured)
    ref = reference_velocities(tl, state.lip[:, 2], delta, C)
    automatic = cfg.footstep_placement.automatic
    if automatic:
        built = build_placement_qp(cfg, model, state, plan, tl, w_comp)
        op, q, l, u = built.op, built.q, built.l, built.u
        ref = jnp.concatenate([ref, built.reference])
    else:
        op, q, l, u = build_qp(cfg, model, state, tl, w_comp)
    warm = _warm_start(cfg, state)
    if automatic:
        # footstep part: the footsteps chosen last time (already moved down a slot if the support changed)
        v0 = jnp.where(state.step > 0, placement.variables(cfg, state.footsteps), built.reference)
        warm = qp.WarmStart(jnp.concatenate([warm.x[: 2 * C], v0]), None, warm.y)
    violation = jnp.zeros(2, state.lip.dtype)
    if slack_penalty > 0:
        if automatic or cfg.mpc.scheme != "ismpc":
            raise ValueError("slack_penalty > 0 needs mpc.scheme = 'ismpc' without automatic footstep placement")
        sol, violation = _solve_relaxed(op, q, l, u, cfg.solver, warm, slack_penalty, slack_quadratic)
        op_final = op
    elif differentiable:
        sol = qp.solve_factored(op, q, l, u, cfg.solver, warm)
        op_final = op
    else:
        # an instance that failed earlier is frozen: skip its QP so that a batch does not wait on it
        skip = jnp.where(state.failed, Status.SKIPPED, Status.UNSOLVED).astype(jnp.int32)
        sol, op_final = qp.solve_operator(op, q, l, u, cfg.solver, warm, status0=skip,
                                          return_operator=True, shift=ref)
    ok = sol.solved  # SOLVED, or the cap within 10× the tolerances
    chosen = state.footsteps
    if automatic:
        # the MPC's footsteps replace the candidates: the swing foot and the next support follow them
        M = cfg.footstep_placement.max_moving
        chosen = placement.chosen_footsteps(cfg, plan, sol.x)
        chosen = jnp.where(ok, chosen, plan.pose[1:M + 1])
        plan = _replace(plan, pose=plan.pose.at[1:M + 1].set(chosen))
    u0 = jnp.stack([sol.x[0], sol.x[C]])
    w = jnp.zeros(2, state.lip.dtype) if true_disturbance is None else jnp.asarray(true_disturbance, state.lip.dtype)
    eta = model.eta
    step_all = jax.vmap(lambda s, v, wi: lip.step(s, v, eta, period, wi))
    new_lip = step_all(state.lip, u0, w)  # the plant (3.13)
    if jump is not None:
        new_lip = new_lip + jnp.asarray(jump, new_lip.dtype)
    w_used = jnp.zeros(2, state.lip.dtype) if w_comp is None else w_comp
    prediction = step_all(state.lip, u0, w_used)  # the prediction model (7.4)
    new_observer = state.observer
    if estimate is not None:
        new_observer = jax.vmap(lambda e, v: disturbance_observer.predict(model.observer, e, v))(estimate, u0)
    new_gait = footsteps.advance(state.gait, plan, t + period)
    switched = new_gait.step_count != state.gait.step_count
    # slots move down by one when the next support takes over
    next_chosen = jnp.where(switched, jnp.concatenate([chosen[1:], plan.pose[cfg.footstep_placement.max_moving + 1:
                                                                             cfg.footstep_placement.max_moving + 2]]),
                            chosen)
    warm_y = sol.y
    if automatic:
        # the duals of the per-slot rows (kinematic, |Δθ|) move down a slot with the footsteps
        M = cfg.footstep_placement.max_moving
        m0 = sol.y.shape[0] - placement.sizes(cfg)[1]
        blocks = sol.y[m0:].reshape(-1, M)
        moved = jnp.concatenate([blocks[:, 1:], jnp.zeros_like(blocks[:, :1])], axis=1).reshape(-1)
        warm_y = sol.y.at[m0:].set(jnp.where(switched, moved, sol.y[m0:]))
    failed = state.failed | ~ok
    newly = failed & ~state.failed
    keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(failed, b, a), new, old)  # noqa: E731
    rho = op_final.step if hasattr(op_final, "step") else state.rho
    nxt = MpcState(
        keep(new_lip, state.lip), keep(new_gait, state.gait), t + period,  # time runs on; the rest freezes
        keep(sol.x, state.warm_x), keep(warm_y, state.warm_y), keep(jnp.asarray(rho, state.rho.dtype), state.rho),
        failed, jnp.where(newly, state.step, state.failed_step).astype(jnp.int32), state.step + 1,
        keep(next_chosen, state.footsteps),
        keep(new_observer, state.observer),
    )
    com = state.lip[:, 0]
    swing, _ = swing_foot(state.gait, plan, t, cfg.gait.step_height)
    applied = jnp.where(ok & ~state.failed, u0, 0.0)
    out = StepOutput(
        t, jnp.concatenate([com, jnp.asarray(cfg.robot.com_height, com.dtype)[None]]), state.lip[:, 1], state.lip[:, 2],
        applied, lip.unstable_component(state.lip, eta), sol.status, sol.iterations, sol.primal_residual,
        plan.pose[0], plan.side[0], plan.pose[1], swing, tl.center[0], tl.angle[0], tl.half_size[0], failed,
        w, w_used, prediction, violation.astype(state.lip.dtype),
    )
    return nxt, out, plan, sol


def _solve_relaxed(op, q: Array, l: Array, u: Array, settings, warm: qp.WarmStart,
                   penalty: float, quadratic: float) -> tuple[qp.Solution, Array]:
    """The QP with its 2 stability rows softened (``qp.soft``): (solution restricted to (U, rows), slack (2,) [m])."""
    P, A = op.dense()
    n, m = P.shape[0], A.shape[0]
    Ps, qs, As, ls, us = soft.soften(P, q, A, l, u, 2, penalty, quadratic)
    # kkt_vjp scales its regularization by the largest cost entry, here the slacks' weight; keep it at the
    # level the IS-MPC QP gets (measured: 1e3 × 1e-10 biased d/dr by 0.1 %, 1e-10 matches central differences)
    settings = _replace(settings, diff_regularization=settings.diff_regularization / max(1.0, float(quadratic)))
    pad = lambda v: jnp.concatenate([v, jnp.zeros(4, v.dtype)])  # noqa: E731  (slacks start at 0)
    full = qp.solve(Ps, qs, As, ls, us, settings, qp.WarmStart(pad(warm.x), None, pad(warm.y)))
    sol = qp.Solution(full.x[:n], full.y[:m], full.z[:m], full.status, full.iterations, full.primal_residual,
                      full.dual_residual)
    return sol, soft.violation(full.x, n, 2)


DisturbanceFn = Callable[[Array, MpcState], tuple[Array, Array]]


def _disturbance_at(disturbance, state: MpcState, period: float, eta: Array) -> tuple[Array | None, Array | None, Array | None]:
    """(true w, known w, jump) over the period from t_k, from a ``disturbances.Scenario`` or a function."""
    if disturbance is None:
        return None, None, None
    if hasattr(disturbance, "sample"):  # disturbances.Scenario: a pytree, so it can be a jit/vmap argument
        s = disturbance.sample(state.time, period, eta)
        dtype = state.lip.dtype
        return s.true.astype(dtype), s.known.astype(dtype), s.jump.astype(dtype)
    w_true, w_known = disturbance(state.time, state)
    return w_true, w_known, None


def simulate(cfg: Config, disturbance=None, steps: int | None = None, dtype=None,
             differentiable: bool = False, slack_penalty: float = 0.0, slack_quadratic: float = 0.0) -> Trajectory:
    """Run the closed loop for one instance (traceable: jit and vmap it).

    Args:
        disturbance: optional ``disturbances.Scenario`` (a pytree: pass it through jit and vmap), or a
            function ``f(t, state) -> (true w (2,), known w (2,))``.
        steps: number of MPC steps; default duration / period.
        dtype: floating dtype of the run; default float64 with x64 enabled, else float32.
        differentiable: static; QPs by ``qp.solve_factored`` so that the run can be differentiated.
        slack_penalty, slack_quadratic: static; > 0 runs the slack-relaxed loop of ``mpc_step``
            (``steps.violation`` holds the slacks), differentiable as well.
    """
    cfg = config_cast(cfg, dtype)
    model = prepare(cfg)
    state0 = initial_state(cfg)
    K = steps_in(cfg) if steps is None else steps

    def body(state, _):
        w_true, w_known, jump = _disturbance_at(disturbance, state, cfg.mpc.period, model.eta)
        nxt, out, _, _ = mpc_step(cfg, model, state, w_true, w_known, jump, differentiable, slack_penalty, slack_quadratic)
        return nxt, out

    final, outs = jax.lax.scan(body, state0, None, length=K)
    return Trajectory(outs, final)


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
