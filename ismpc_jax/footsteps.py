"""Footstep generation (Sect. 5.1): timing rule (5.1), template model (5.2), orientation and position QPs.

A *plan* is a fixed-size sequence of support points p_0 … p_{F−1} (F = ``mpc.max_footsteps``):
p_0 is the current support (at the start of a walk, the midpoint between the initial feet, with
a box covering both), p_j for j ≥ 1 are the footsteps that follow. The transition from p_j to
p_{j+1} is a double-support phase [ds_start_j, ds_end_j), after which p_{j+1} supports the next
step: single support on p_{j+1} until ds_start_{j+1}. The preview count says how many support
points start within [t_k, t_k + T_p]; the rest are computed the same way and masked.

Conventions: poses are (x, y, θ) [m, m, rad]; ``side`` is +1 for the left foot and −1 for the
right one (0 for the initial midpoint). Everything acts on one instance, has static shapes and
composes with jit and vmap.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import qp
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import Config, ConfigError, Solver, check_footstep_capacity

__all__ = [
    "Plan",
    "GaitState",
    "reference_velocity",
    "step_duration",
    "split_step",
    "integrate_template",
    "plan_orientations",
    "plan_positions",
    "plan",
    "initial_gait_state",
    "advance",
    "given_sequence",
    "check_inputs",
]

# The small footstep QPs use a tight tolerance: footsteps are geometry, not a control signal.
FOOTSTEP_SOLVER = Solver(eps_abs=1e-7, eps_rel=1e-7, max_iter=2000, adaptive_rho=True, adaptive_rho_interval=20)


@pytree_dataclass
class Plan:
    """Support points and their transitions over the preview horizon (F = max_footsteps slots)."""

    pose: Array  # (F, 3) support points p_j (x, y, θ)
    side: Array  # (F,) +1 left, −1 right, 0 the initial midpoint
    half_size: Array  # (F, 2) half sizes of the ZMP box around p_j, in its frame [m]
    ds_start: Array  # (F,) start of the double support from p_j to p_{j+1} [s] (last entry: +inf)
    ds_end: Array  # (F,) end of it: p_{j+1} supports from here [s] (last entry: +inf)
    count: Array  # () int: support points whose support starts before t_k + T_p (p_0 included)
    candidates: Array  # (F, 3) the unconstrained template targets (for automatic placement, Ch. 6)


@pytree_dataclass
class GaitState:
    """What the footstep generator needs to carry between MPC steps."""

    support: Array  # (3,) pose of p_0
    support_side: Array  # () +1/−1; 0 while p_0 is the initial midpoint
    swing_origin: Array  # (3,) where the foot that swings next stands now
    step_start: Array  # () time p_0 became the support [s]
    step_count: Array  # () int: transitions completed
    first_side: Array  # () side of the first support foot (+1/−1)
    first_foot: Array  # (3,) the first support foot while p_0 is the initial midpoint


def reference_velocity(times: Array, vx: Array, vy: Array, omega: Array, t: Array) -> Array:
    """(v_x, v_y, ω) of the piecewise-constant schedule at time(s) t; shape t.shape + (3,)."""
    times, vx, vy, omega = (jnp.asarray(a) for a in (times, vx, vy, omega))
    idx = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, times.shape[0] - 1)
    return jnp.stack([vx[idx], vy[idx], omega[idx]], axis=-1)


def step_duration(v: Array, v_bar: Array, T_bar: Array, alpha: Array) -> Array:
    """Timing rule (5.1): T_s = T̄_s (α + v̄)/(α + v) [s], v the Cartesian reference speed [m/s]."""
    return T_bar * (alpha + v_bar) / (alpha + v)


def _round_to(value: Array, delta: float, minimum: float) -> Array:
    return jnp.maximum(jnp.round(value / delta) * delta, minimum)


def split_step(duration: Array, ss_fraction: Array, delta: float) -> tuple[Array, Array]:
    """(T_ss, T_ds) of a step: multiples of δ, each at least δ [s]."""
    ss = jnp.clip(jnp.round(duration * ss_fraction / delta) * delta, delta, duration - delta)
    return ss, duration - ss


def _arc(theta: Array, v: Array, dt: Array) -> Array:
    """Exact displacement (…, 2) of the template (5.2) over dt under constant (v_x, v_y, ω), from heading θ."""
    vx, vy, w = v[..., 0], v[..., 1], v[..., 2]
    wd = w * dt
    small = jnp.abs(wd) < 1e-6
    safe = jnp.where(small, 1.0, wd)
    sinc = jnp.where(small, 1.0 - wd**2 / 6, jnp.sin(safe) / safe)
    cosc = jnp.where(small, wd / 2 - wd**3 / 24, (1 - jnp.cos(safe)) / safe)
    # displacement in the frame at the start of the interval
    lx = dt * (sinc * vx - cosc * vy)
    ly = dt * (cosc * vx + sinc * vy)
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([c * lx - s * ly, s * lx + c * ly], axis=-1)


def integrate_template(start: Array, t0: Array, times: Array, vx: Array, vy: Array, omega: Array, tau: Array) -> Array:
    """Poses (…, 3) of the template model (5.2) at times τ ≥ t0, from pose ``start`` (3,) at t0.

    Exact for the piecewise-constant schedule: each piece contributes an arc, in closed form,
    so no integration grid is needed and shapes do not depend on the horizon.
    """
    tau = jnp.asarray(tau)
    times, vx, vy, omega = (jnp.asarray(a) for a in (times, vx, vy, omega))
    ends = jnp.concatenate([times[1:], jnp.full((1,), jnp.inf, times.dtype)])
    lo = jnp.maximum(times, t0)  # (N,)
    lengths = jnp.clip(jnp.minimum(ends, tau[..., None]) - lo, 0.0, None)  # (…, N)
    v = jnp.stack([vx, vy, omega], axis=-1)  # (N, 3)
    turn = omega * lengths
    heading = start[2] + jnp.cumsum(turn, axis=-1) - turn  # heading at the start of each piece
    disp = _arc(heading, v, lengths)  # (…, N, 2)
    xy = start[:2] + jnp.sum(disp, axis=-2)
    theta = start[2] + jnp.sum(turn, axis=-1)
    return jnp.concatenate([xy, theta[..., None]], axis=-1)


def _rot(theta: Array) -> Array:
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def plan_orientations(theta0: Array, increments: Array, theta_max: Array, fixed: Array, fixed_theta: Array,
                      method: str = "qp") -> Array:
    """The orientation QP of Sect. 5.1.2: min Σ(θ^j − θ^{j−1} − Δθ^j)² s.t. |θ^j − θ^{j−1}| ≤ θ_max.

    Args:
        theta0: θ^0 of the current support.
        increments: (F−1,) Δθ^j = ∫ ω over step j.
        fixed: (F−1,) bool, footsteps whose orientation is already decided (equality rows).
        fixed_theta: (F−1,) their orientations.
        method: "qp" (our solver) or "closed_form" (the cost and constraints separate in the
            increments, so each increment is clipped; used as an independent check).
    Returns (F−1,) θ^1 … θ^{F−1}.
    """
    n = increments.shape[0]
    if method == "closed_form":
        def body(prev, args):
            inc, fx, ft = args
            nxt = jnp.where(fx, ft, prev + jnp.clip(inc, -theta_max, theta_max))
            return nxt, nxt

        _, out = jax.lax.scan(body, theta0, (increments, fixed, fixed_theta))
        return out
    dtype = increments.dtype
    Dm = jnp.eye(n, dtype=dtype) - jnp.eye(n, k=-1, dtype=dtype)  # θ^j − θ^{j−1}, with θ^0 moved to the right-hand side
    e0 = jnp.zeros(n, dtype).at[0].set(1.0)
    target = increments + e0 * theta0
    P = Dm.T @ Dm
    q = -Dm.T @ target
    A = jnp.concatenate([Dm, jnp.eye(n, dtype=dtype)], axis=0)
    big = jnp.full(n, jnp.inf, dtype)
    # the first row reads θ^1 with θ^0 moved to the bounds
    lo = jnp.concatenate([-theta_max + e0 * theta0, jnp.where(fixed, fixed_theta, -big)])
    hi = jnp.concatenate([theta_max + e0 * theta0, jnp.where(fixed, fixed_theta, big)])
    sol = qp.solve(P + 1e-9 * jnp.eye(n, dtype=dtype), q, A, lo, hi, FOOTSTEP_SOLVER)
    return sol.x


def plan_positions(p0: Array, theta_prev: Array, increments: Array, sides: Array, ell: Array, box: Array,
                   fixed: Array, fixed_xy: Array, free_first: Array, method: str = "qp") -> Array:
    """The position QP of Sect. 5.1.2 with the kinematic constraint (5.3).

    min Σ_j ‖p^j − p^{j−1} − Δ^j‖²  s.t.  ±(0, ℓ) − d_k/2 ≤ R_{j−1}ᵀ(p^j − p^{j−1}) ≤ ±(0, ℓ) + d_k/2,
    the sign being that of the landing foot (+ left, − right).

    Args:
        p0: (2,) the current support position.
        theta_prev: (F−1,) θ^{j−1}, orientation of the support foot of step j.
        increments: (F−1, 2) Δ^j.
        sides: (F−1,) side of footstep j (+1 left, −1 right).
        ell, box: ℓ and (d_{k,x}, d_{k,y}).
        fixed: (F−1,) footsteps already decided; fixed_xy (F−1, 2) their positions.
        free_first: () bool; False drops the kinematic rows of step 1 (p^0 is the initial midpoint).
        method: "qp" or "closed_form" (separable in increments: each increment, in the support
            frame, is clipped to the box).
    Returns (F−1, 2).
    """
    n = increments.shape[0]
    R = _rot(theta_prev)  # (n, 2, 2)
    centre = jnp.stack([jnp.zeros_like(sides), sides * ell], axis=-1)
    lo_box = centre - box / 2
    hi_box = centre + box / 2
    if method == "closed_form":
        def body(prev, args):
            Rj, inc, lo, hi, fx, fxy, active = args
            local = jnp.clip(Rj.T @ inc, lo, hi)
            local = jnp.where(active, local, Rj.T @ inc)
            nxt = jnp.where(fx, fxy, prev + Rj @ local)
            return nxt, nxt

        active = jnp.ones(n, bool).at[0].set(free_first)
        _, out = jax.lax.scan(body, p0, (R, increments, lo_box, hi_box, fixed, fixed_xy, active))
        return out
    # variables (x^1..x^{n}, y^1..y^{n}); increments d = Dm p − e0 p0
    dtype = increments.dtype
    Dm = jnp.eye(n, dtype=dtype) - jnp.eye(n, k=-1, dtype=dtype)
    e0 = jnp.zeros(n, dtype).at[0].set(1.0)
    D2 = jnp.kron(jnp.eye(2, dtype=dtype), Dm)
    offset = jnp.concatenate([e0 * p0[0], e0 * p0[1]])
    target = jnp.concatenate([increments[:, 0], increments[:, 1]]) + offset
    P = D2.T @ D2 + 1e-9 * jnp.eye(2 * n, dtype=dtype)
    q = -D2.T @ target
    # kinematic rows: R_{j-1}ᵀ d_j, rows (local x of each step, local y of each step)
    c, s = R[:, 0, 0], R[:, 1, 0]
    rows_x = jnp.concatenate([c[:, None] * Dm, s[:, None] * Dm], axis=1)
    rows_y = jnp.concatenate([-s[:, None] * Dm, c[:, None] * Dm], axis=1)
    shift_x = c * e0 * p0[0] + s * e0 * p0[1]  # the p0 part moved to the bounds
    shift_y = -s * e0 * p0[0] + c * e0 * p0[1]
    inf = jnp.full(n, jnp.inf, dtype)
    active = jnp.ones(n, bool).at[0].set(free_first)
    lo_k = jnp.concatenate([jnp.where(active, lo_box[:, 0] + shift_x, -inf), jnp.where(active, lo_box[:, 1] + shift_y, -inf)])
    hi_k = jnp.concatenate([jnp.where(active, hi_box[:, 0] + shift_x, inf), jnp.where(active, hi_box[:, 1] + shift_y, inf)])
    A = jnp.concatenate([rows_x, rows_y, jnp.eye(2 * n, dtype=dtype)], axis=0)
    fx2 = jnp.concatenate([fixed, fixed])
    fv = jnp.concatenate([fixed_xy[:, 0], fixed_xy[:, 1]])
    lo = jnp.concatenate([lo_k, jnp.where(fx2, fv, -jnp.inf)])
    hi = jnp.concatenate([hi_k, jnp.where(fx2, fv, jnp.inf)])
    sol = qp.solve(P, q, A, lo, hi, FOOTSTEP_SOLVER)
    return jnp.stack([sol.x[:n], sol.x[n:]], axis=-1)


def _half_sizes(cfg: Config, state: GaitState, count: int) -> Array:
    """ZMP box half sizes (F, 2): the foot's box, or for the initial midpoint a box over both feet."""
    hx, hy = cfg.robot.zmp_box_x / 2, cfg.robot.zmp_box_y / 2
    base = jnp.broadcast_to(jnp.stack([hx, hy]), (count, 2))
    # both initial feet, in the frame of their midpoint: the box spans the two foot boxes
    local = _rot(state.support[2]).T @ (state.first_foot[:2] - state.swing_origin[:2])
    both = jnp.stack([hx, hy]) + jnp.abs(local) / 2
    return base.at[0].set(jnp.where(state.support_side == 0, both, base[0]))


def _timing(cfg: Config, state: GaitState, count: int) -> tuple[Array, Array, Array]:
    """ds_start, ds_end (count,) of transitions j = 0…count−1 and the step starts, from the rule."""
    g, delta = cfg.gait, cfg.mpc.sampling_time
    ref = cfg.reference
    virtual = state.support_side == 0
    t_init = jnp.where(g.initial_double_support > 0, g.initial_double_support,
                       g.step_duration if g.timing == "fixed" else g.cruise_step_duration)
    t_init = _round_to(t_init, delta, delta)

    def duration(t):
        if g.timing == "fixed":
            return _round_to(g.step_duration, delta, 2 * delta)
        v = reference_velocity(ref.times, ref.vx, ref.vy, ref.omega, t)
        speed = jnp.hypot(v[0], v[1])
        return _round_to(step_duration(speed, g.cruise_velocity, g.cruise_step_duration, g.timing_alpha), delta, 2 * delta)

    def body(carry, j):
        start = carry  # time support p_j started
        is_virtual_step = virtual & (j == 0)
        T = jnp.where(is_virtual_step, t_init, duration(start))
        ss, ds = split_step(T, g.single_support_fraction, delta)
        # the initial midpoint box covers both feet: no sliding, p_1 takes over at its end
        ss = jnp.where(is_virtual_step, T, ss)
        return start + T, (start + ss, start + T, start)

    _, (ds_start, ds_end, starts) = jax.lax.scan(body, state.step_start, jnp.arange(count))
    return ds_start, ds_end, starts


def given_sequence(cfg: Config) -> Array:
    """The given footsteps (N, 3): entry 0 the foot that swings first, entry 1 the first support foot."""
    fs = cfg.footsteps
    x, y = jnp.asarray(fs.x), jnp.asarray(fs.y)
    th = jnp.asarray(fs.theta) if np.shape(fs.theta)[-1] else jnp.zeros_like(x)
    return jnp.stack([x, y, th], axis=-1)


def initial_gait_state(cfg: Config) -> GaitState:
    """Standing on both feet at t = 0; p_0 is their midpoint."""
    g = cfg.gait
    first = 1.0 if g.first_support == "left" else -1.0
    if cfg.footsteps.mode == "given":
        seq = jnp.asarray(given_sequence(cfg))
        swing, support = seq[0], seq[min(1, seq.shape[0] - 1)]
    else:
        com = jnp.asarray(cfg.simulation.initial_com)
        ell = jnp.asarray(g.coronal_distance)
        zero = jnp.zeros((), com.dtype)
        support = jnp.stack([com[0], com[1] + first * ell / 2, zero])
        swing = jnp.stack([com[0], com[1] - first * ell / 2, zero])
    mid = (support + swing) / 2
    dtype = mid.dtype
    return GaitState(mid, jnp.asarray(0.0, dtype), swing, jnp.asarray(0.0, dtype), jnp.asarray(0, jnp.int32),
                     jnp.asarray(first, dtype), support)


def plan(cfg: Config, state: GaitState, t: Array, method: str | None = None, given: Array | None = None,
         tolerance: float = 1e-9) -> Plan:
    """The footstep plan at time t (Sect. 5.1), from the gait state.

    ``method``: "qp" (our solver on the two QPs of Sect. 5.1.2) or "closed_form"; default
    ``gait.footstep_solver``. The QPs separate by footstep (cost and constraints involve one
    increment each), so the closed form is their exact solution; tests check the two agree.

    ``given`` (N, 3): a given footstep sequence (``footsteps.mode = "given"``) indexed by the
    step count; beyond its end the last footstep repeats (the robot stands).

    ``tolerance`` [s]: of the preview count's comparison of step starts with t + T_p
    (``timeline.switch_tolerance`` in the closed loop).
    """
    F = cfg.mpc.max_footsteps
    g, delta = cfg.gait, cfg.mpc.sampling_time
    method = method or g.footstep_solver
    ref = cfg.reference
    virtual = state.support_side == 0
    ds_start, ds_end, starts = _timing(cfg, state, F - 1)
    # sides: p_1 is the first support foot while p_0 is the midpoint
    j = jnp.arange(F)
    side0 = jnp.where(virtual, -state.first_side, state.support_side)
    side = side0 * jnp.where(j % 2 == 0, 1.0, -1.0)
    side = side.at[0].set(state.support_side)
    ell = g.coronal_distance
    if given is not None:
        n = given.shape[0]
        # p_j is entry step_count + j (entry 0 swings first; while virtual, p_j is entry j)
        idx = jnp.clip(state.step_count + j, 0, n - 1)
        poses = given[idx]
        poses = poses.at[0].set(state.support)
        candidates = poses
    else:
        # template trajectory from the body centre beside the support foot
        support_foot = jnp.where(virtual, state.first_foot, state.support)
        foot_side = jnp.where(virtual, state.first_side, state.support_side)
        start_time = jnp.where(virtual, ds_end[0], state.step_start)
        R0 = _rot(support_foot[2])
        centre = support_foot[:2] - foot_side * R0[:, 1] * ell / 2
        # footstep j ≥ 1 takes the template pose at ds_end[j−1], when it becomes the support
        pose_t = integrate_template(jnp.concatenate([centre, support_foot[2:]]), start_time, ref.times, ref.vx, ref.vy,
                                    ref.omega, ds_end)  # (F−1, 3)
        lateral = jnp.stack([-jnp.sin(pose_t[:, 2]), jnp.cos(pose_t[:, 2])], -1)
        cand_xy = pose_t[:, :2] + side[1:, None] * lateral * ell / 2
        cand = jnp.concatenate([cand_xy, pose_t[:, 2:]], axis=-1)
        cand = jnp.where(virtual & (j[1:, None] == 1), state.first_foot, cand)
        candidates = jnp.concatenate([state.support[None], cand], axis=0)
        fixed = (j[1:] == 1) & virtual
        theta_prev_support = support_foot[2]
        theta_inc = jnp.diff(jnp.concatenate([support_foot[2:], cand[:, 2]]))
        thetas = plan_orientations(state.support[2], theta_inc,
                                   g.max_step_rotation, fixed, cand[:, 2], method)
        # increments of the position QP: template displacement plus the switch of side
        prev_xy = jnp.concatenate([support_foot[None, :2], cand_xy[:-1]], axis=0)
        increments = cand_xy - prev_xy
        theta_prev = jnp.concatenate([theta_prev_support[None], thetas[:-1]])
        box = jnp.stack([g.kinematic_box_x, g.kinematic_box_y])
        xy = plan_positions(state.support[:2], theta_prev, increments, side[1:], ell, box, fixed,
                            cand[:, :2], ~virtual, method)
        poses = jnp.concatenate([state.support[None], jnp.concatenate([xy, thetas[:, None]], -1)], axis=0)
    inf = jnp.asarray(jnp.inf, ds_start.dtype)
    ds_start = jnp.concatenate([ds_start, inf[None]])
    ds_end = jnp.concatenate([ds_end, inf[None]])
    starts = jnp.concatenate([state.step_start[None], ds_end[:-1]])
    count = jnp.sum(starts <= t + cfg.mpc.preview_horizon + tolerance).astype(jnp.int32)
    return Plan(poses, side, _half_sizes(cfg, state, F), ds_start, ds_end, count, candidates)


def advance(state: GaitState, current: Plan, t_next: Array, tolerance: float = 1e-9) -> GaitState:
    """Move to the next support when its double support has ended by t_next (``tolerance`` [s]: see ``timeline``)."""
    switch = t_next >= current.ds_end[0] - tolerance
    was_virtual = state.support_side == 0
    new_support = current.pose[1]
    new_side = jnp.where(was_virtual, state.first_side, -state.support_side)
    # the foot that swings next is the one that supported until now (for the midpoint: the initial other foot)
    new_origin = jnp.where(was_virtual, state.swing_origin, state.support)
    pick = lambda a, b: jnp.where(switch, a, b)  # noqa: E731
    return GaitState(pick(new_support, state.support), pick(new_side, state.support_side),
                     pick(new_origin, state.swing_origin), pick(current.ds_end[0], state.step_start),
                     state.step_count + switch.astype(jnp.int32), state.first_side, state.first_foot)


def check_inputs(cfg: Config) -> None:
    """Eager checks before tracing: a usable schedule, footsteps that fit, a finite initial state.

    Also for stacked configs (``config.stack`` skips the constructors' checks): the footstep slots against
    the reference speed, which is named first when it is the cause.
    """
    ref = cfg.reference
    if np.size(ref.times) == 0:
        raise ConfigError("reference.times = []: the velocity schedule is empty; give at least one piece")
    check_footstep_capacity(cfg)
    for name in ("initial_com", "initial_com_velocity", "initial_zmp"):
        value = np.asarray(getattr(cfg.simulation, name), float)
        if not np.all(np.isfinite(value)):
            raise ConfigError(f"simulation.{name} = {value.tolist()}: the initial state must be finite")
    shortest = cfg.shortest_step()
    if shortest is not None and shortest < cfg.mpc.sampling_time - 1e-12:
        raise ConfigError(f"the shortest step lasts {shortest:.4g} s < mpc.sampling_time = {cfg.mpc.sampling_time}: "
                          "a step must span at least one sample")
    if cfg.footsteps.mode == "given":
        seq = np.asarray(given_sequence(cfg))
        if seq.shape[0] < 2:
            raise ConfigError(f"footsteps.x = {np.asarray(cfg.footsteps.x).tolist()}: a given sequence needs at least "
                              "the two initial feet (entry 0 swings first, entry 1 supports first)")
