"""Automatic footstep placement (Ch. 6): the footsteps in the control horizon become decision variables.

The QP of Sect. 6.2: min ‖Ẋ_z‖² + ‖Ẏ_z‖² + β(‖X_f − X̂_f‖² + ‖Y_f − Ŷ_f‖²) (½-scaled: ½‖u‖² + ½β‖f − f̂‖²)
subject to the ZMP constraints (5.10)/(5.12) with the footstep positions as variables, the
kinematic constraint (5.3) in the MPC, and the stability constraint (5.19) (unchanged: its tail
uses the candidates). The candidates X̂_f, Ŷ_f come from the generator of Sect. 5.1.

With ``footstep_placement.orientations`` (Sect. 6.3) the orientations are variables too: the
ZMP boxes shrink to d/√2 and keep the current support's orientation, the kinematic constraint
is linearized with the ℓθ term, and |θ^j − θ^{j−1}| ≤ θ_max enters the QP. ``objective = "goal"``
replaces the candidate tracking by the distance of the footsteps to a goal pose (walk-to).

Variables v = (f_x/δ (M), f_y/δ (M)[, θ (M)]) for footstep slots 1…M of the plan (M static,
``footstep_placement.max_moving``). A slot is fixed when its foot is already on the ground: the
first support foot during the initial double support, and the landing foot of the current step
after touchdown. Fixed slots are eliminated (their terms move into the bounds), not held by
equality rows.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import Config
from ismpc_jax.footsteps import Plan
from ismpc_jax.qp import structured
from ismpc_jax.qp.bordered import BorderedZmpOperator, bordered_operator
from ismpc_jax.timeline import Timeline, wrap_angle

__all__ = ["PlacementQP", "footstep_weights", "build", "chosen_footsteps", "variables", "variable_units", "fixed_slots",
           "goal_heading", "sizes"]

_LOOSE = 1e-6  # relative ρ of rows that are switched off (infinite bounds)


@pytree_dataclass
class PlacementQP:
    """The assembled QP (unscaled q, l, u; operator in scaled form) and its reference point."""

    op: BorderedZmpOperator
    q: Array
    l: Array
    u: Array
    reference: Array  # (n_v,) the footstep part of x_ref (the candidates, in the QP's units: ``variables``)


def footstep_weights(tl: Timeline, C: int, M: int) -> tuple[Array, Array]:
    """W (C, M): weight of footstep slot m+1 in the box centre of sample i = 1…C; and the weight (C,) of p_0."""
    j = tl.index[1:C + 1]
    s = tl.fraction[1:C + 1]
    slots = jnp.arange(1, M + 1)
    W = (1 - s)[:, None] * (j[:, None] == slots[None, :]) + s[:, None] * ((j + 1)[:, None] == slots[None, :])
    w0 = (1 - s) * (j == 0)
    return W.astype(s.dtype), w0.astype(s.dtype)


def fixed_slots(plan: Plan, virtual: Array, t: Array, M: int, tolerance: float = 1e-9) -> Array:
    """(M,) bool: slots whose foot is on the ground (first support foot while virtual; p_1 after touchdown)."""
    landed = t >= plan.ds_start[0] - tolerance
    m = jnp.arange(1, M + 1)
    return (m == 1) & (virtual | landed)


def build(cfg: Config, plan: Plan, tl: Timeline, zmp: Array, weights: Array, stability_rhs: Array, rho: Array,
          t: Array, previous: Array, goal_heading: Array | None = None, shrink: Array | None = None,
          offset: Array | None = None, tolerance: float = 1e-9, centre_weights: Array | None = None,
          half_scale: Array | None = None) -> PlacementQP:
    """Assemble the automatic-placement QP at t_k.

    Args:
        plan: candidate plan (Sect. 5.1); its poses are X̂_f, Ŷ_f, Θ̂_f.
        tl: its timeline; zmp: x_z^k (2,).
        weights: (C,) stability-row coefficients; stability_rhs: (2,) b.
        rho: ρ to start from; t: current time; previous: (M, 3) footsteps chosen at the last step
            (the value of slots that are fixed because their foot has landed).
        shrink: (C, 2) ZMP restriction (Ch. 7), or None.
        offset: (C, 2) world-frame offset of the box centres (``zmp_geometry.ZmpBox.offset``), or None.
        tolerance: [s] of the touchdown test (``timeline.switch_tolerance`` in the closed loop).
        centre_weights: (C, M) weights of slots 1…M in the centres of the constrained boxes, where the
            centre is another affine function of the footsteps than (5.12)'s (the two-mass scheme of
            Ch. 9: ``schemes.two_mass_placement``); then ``tl.center[1:C+1]`` + ``offset`` must be its
            value at the candidates. None: ``footstep_weights``.
        half_scale: (C,) factor on the box half sizes before ``shrink`` is subtracted, or None (1).
    """
    fp, g, mpc = cfg.footstep_placement, cfg.gait, cfg.mpc
    C, delta, M = mpc.control_samples, mpc.sampling_time, fp.max_moving
    orient = fp.orientations
    dtype = zmp.dtype
    virtual = plan.side[0] == 0
    cand = plan.pose[1:M + 1]  # (M, 3)
    side = plan.side[1:M + 1]
    theta0 = plan.pose[0, 2]
    # ZMP rows: orientation from the candidates (Sect. 6.2), or the current support's with reduced boxes (6.3)
    half = tl.half_size[1:C + 1]
    if orient:
        reduced = jnp.stack([jnp.where(fp.reduced_zmp_box_x > 0, fp.reduced_zmp_box_x, cfg.robot.zmp_box_x / math.sqrt(2)),
                             jnp.where(fp.reduced_zmp_box_y > 0, fp.reduced_zmp_box_y, cfg.robot.zmp_box_y / math.sqrt(2))]) / 2
        initial = tl.index[1:C + 1] == 0
        half = jnp.where((initial & virtual)[:, None], half, jnp.broadcast_to(reduced, half.shape))
        angles = jnp.full((C,), theta0, dtype)
    else:
        angles = tl.angle[1:C + 1]
    if half_scale is not None:
        half = half * half_scale[:, None]
    if shrink is not None:
        half = jnp.maximum(half - shrink, 0.0)
    W, w0 = footstep_weights(tl, C, M)
    if centre_weights is not None:
        W = centre_weights.astype(W.dtype)
    fixed = fixed_slots(plan, virtual, t, M, tolerance)
    # a fixed slot keeps the foot where it stands: the candidate (the first support foot) while p_0 is the
    # initial midpoint, else the landing spot chosen at the previous step. Fixed slots are eliminated:
    # their part of the box centres goes into the bounds (no equality rows, which slow ADMM down).
    previous = jnp.where(virtual, cand, previous)
    fixed_pose = jnp.where(fixed[:, None], previous, cand)
    W_var = W * (~fixed)[None, :]
    # the box centre is w0 p_0 + W f + (slots beyond M, at their candidates): keep all but the free W f in the bounds
    fixed_centre = tl.center[1:C + 1] - W @ cand[:, :2] + (W * fixed[None, :]) @ fixed_pose[:, :2]
    if offset is not None:
        fixed_centre = fixed_centre + offset
    c, s = jnp.cos(angles), jnp.sin(angles)
    rel = fixed_centre - zmp
    rx, ry = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    l_zmp = jnp.concatenate([rx - half[:, 0], ry - half[:, 1]])
    u_zmp = jnp.concatenate([rx + half[:, 0], ry + half[:, 1]])
    base = structured.zmp_operator(angles, delta, weights, cfg.solver, rho=rho)

    ell = g.coronal_distance
    n_v = 3 * M if orient else 2 * M
    inf = jnp.full((M,), jnp.inf, dtype)
    rows, lo, hi, scale, rel_rho = [], [], [], [], []

    def add(block, lower, upper, row_scale, active, eq=False):
        rows.append(block)
        lo.append(jnp.where(active, lower, -jnp.inf))
        hi.append(jnp.where(active, upper, jnp.inf))
        scale.append(jnp.full(lower.shape, row_scale, dtype))
        strength = cfg.solver.rho_eq_scale if eq else 1.0
        rel_rho.append(jnp.where(active, strength, _LOOSE).astype(dtype))

    eye, diff = jnp.eye(M, dtype=dtype), jnp.eye(M, dtype=dtype) - jnp.eye(M, k=-1, dtype=dtype)
    zero = jnp.zeros((M, M), dtype)
    e1 = jnp.zeros(M, dtype).at[0].set(1.0)
    prev_theta = jnp.concatenate([plan.pose[:1, 2], cand[:-1, 2]])  # θ^{j−1} of the candidates
    kin_active = jnp.ones(M, bool).at[0].set(~virtual) & ~fixed
    box = jnp.stack([g.kinematic_box_x, g.kinematic_box_y])
    if not orient:
        # (5.3): R_{j−1}ᵀ(f^j − f^{j−1}) in the box centred at (0, ±ℓ); f^0 fixed moves to the bounds
        cr, sr = jnp.cos(prev_theta), jnp.sin(prev_theta)
        p0 = plan.pose[0, :2]
        shift_x = e1 * (cr * p0[0] + sr * p0[1])
        shift_y = e1 * (-sr * p0[0] + cr * p0[1])
        add(jnp.concatenate([cr[:, None] * diff, sr[:, None] * diff], 1), -box[0] / 2 + shift_x, box[0] / 2 + shift_x,
            1 / delta, kin_active)
        add(jnp.concatenate([-sr[:, None] * diff, cr[:, None] * diff], 1), side * ell - box[1] / 2 + shift_y,
            side * ell + box[1] / 2 + shift_y, 1 / delta, kin_active)
    else:
        # (6.3): in the frame of the current support, R_0ᵀ(f^j − f^{j−1}) + sℓ(θ^{j−1} − θ^0) e_x in the reduced box
        rbox = jnp.stack([jnp.where(fp.reduced_kinematic_box_x > 0, fp.reduced_kinematic_box_x, g.kinematic_box_x),
                          jnp.where(fp.reduced_kinematic_box_y > 0, fp.reduced_kinematic_box_y, g.kinematic_box_y)])
        c0, s0 = jnp.cos(theta0), jnp.sin(theta0)
        p0 = plan.pose[0, :2]
        shift_x = e1 * (c0 * p0[0] + s0 * p0[1])
        shift_y = e1 * (-s0 * p0[0] + c0 * p0[1])
        lag = jnp.eye(M, k=-1, dtype=dtype)  # θ^{j−1} for j ≥ 2 (θ^0 is fixed and enters only as an offset)
        theta_term = side[:, None] * ell * lag
        theta_offset = side * ell * theta0 * (1 - e1)  # −sℓθ^0 for j ≥ 2 moved to the bounds
        add(jnp.concatenate([c0 * diff, s0 * diff, theta_term], 1), -rbox[0] / 2 + shift_x + theta_offset,
            rbox[0] / 2 + shift_x + theta_offset, 1 / delta, kin_active)
        add(jnp.concatenate([-s0 * diff, c0 * diff, zero], 1), side * ell - rbox[1] / 2 + shift_y,
            side * ell + rbox[1] / 2 + shift_y, 1 / delta, kin_active)
        # |θ^j − θ^{j−1}| ≤ θ_max, θ^0 fixed
        rot_active = jnp.ones(M, bool) & ~fixed
        add(jnp.concatenate([zero, zero, diff], 1), -g.max_step_rotation + e1 * theta0, g.max_step_rotation + e1 * theta0,
            1.0, rot_active)
    A_e = jnp.concatenate(rows, 0)
    lo_e, hi_e = jnp.concatenate(lo), jnp.concatenate(hi)
    # eliminate the fixed slots from the extra rows too
    fixed_v = jnp.concatenate([fixed, fixed] + ([fixed] if orient else []))
    value_v = jnp.concatenate([fixed_pose[:, 0], fixed_pose[:, 1]] + ([fixed_pose[:, 2]] if orient else []))
    known = A_e @ jnp.where(fixed_v, value_v, 0.0)
    lo_e, hi_e = lo_e - known, hi_e - known
    A_e = A_e * (~fixed_v)[None, :]
    E_e = jnp.concatenate(scale)
    # the QP's footstep variables are f/δ (``variable_units``); below, A_e, the costs and the reference are in
    # those units. Column scaling in metres: positions in units of δ (ZMP rows then have O(1) entries), which
    # in the QP's units is 1; orientations so that their scaled cost weight is 1, which keeps ADMM balanced for
    # any orientation weight
    unit = variable_units(cfg, dtype)
    A_e = A_e * unit[None, :]
    theta_scale = 1.0 / jnp.sqrt(jnp.maximum(fp.orientation_weight, 1.0))
    D_v = jnp.concatenate([jnp.full((2 * M,), delta, dtype)] + ([jnp.full((M,), theta_scale, dtype)] if orient else []))
    D_v = D_v / unit
    extra = E_e[:, None] * A_e * D_v[None, :]
    # costs: ½β‖f − f̂‖² (candidates) or ½β‖f − goal‖² (walk-to), ½β_θ‖θ − θ̂‖²
    beta = fp.weight
    if fp.objective == "goal":
        # distance to the goal, with the goal seen from each footstep no farther than it can reach in j steps:
        # a far goal then pulls with a bounded force instead of pressing every row of the QP at once
        p0 = plan.pose[0, :2]
        to_goal = fp.goal[:2] - p0
        dist = jnp.maximum(jnp.hypot(to_goal[0], to_goal[1]), 1e-9)
        reach = jnp.arange(1, M + 1, dtype=dtype) * g.kinematic_box_x / 2
        target_xy = p0 + to_goal[None, :] * jnp.minimum(1.0, reach / dist)[:, None]
        heading = goal_heading if goal_heading is not None else jnp.full((M,), fp.goal[2])
        target_theta = heading
    else:
        target_xy, target_theta = cand[:, :2], cand[:, 2]
    # a fixed slot is decoupled from every row: its cost alone pins it at its value
    target_xy = jnp.where(fixed[:, None], fixed_pose[:, :2], target_xy)
    target_theta = jnp.where(fixed, fixed_pose[:, 2], target_theta)
    cost_f = jnp.full((2 * M,), beta, dtype)
    q_f = -beta * jnp.concatenate([target_xy[:, 0], target_xy[:, 1]])
    if orient:
        cost_v = jnp.concatenate([cost_f, jnp.full((M,), fp.orientation_weight, dtype)])
        q_v = jnp.concatenate([q_f, -fp.orientation_weight * target_theta])
    else:
        cost_v, q_v = cost_f, q_f
    cost_v, q_v = cost_v * unit**2, q_v * unit
    cost_scaled = base.c * D_v * cost_v * D_v
    op = bordered_operator(base, W_var, extra, cost_scaled, M, D_v, E_e, jnp.concatenate(rel_rho))
    q = jnp.concatenate([jnp.zeros(2 * C, dtype), q_v])
    l = jnp.concatenate([l_zmp, stability_rhs, lo_e])
    u = jnp.concatenate([u_zmp, stability_rhs, hi_e])
    return PlacementQP(op, q, l, u, variables(cfg, fixed_pose))


def sizes(cfg: Config) -> tuple[int, int]:
    """(n_v, m_e): footstep variables and extra rows of the placement QP."""
    M = cfg.footstep_placement.max_moving
    return (3 * M, 3 * M) if cfg.footstep_placement.orientations else (2 * M, 2 * M)


def variable_units(cfg: Config, dtype) -> Array:
    """(n_v,) unit of each footstep variable of the QP: δ [s] for positions (they enter as f/δ [m/s]), 1 for θ.

    In these units a footstep moved by δε shifts the ZMP rows as a ZMP velocity changed by ε over one sample
    does, so the solver's unscaled tolerances (one ε for every entry of the dual residual) weigh the two
    kinds of variable alike. In metres the footstep entries of the dual residual, β(f − f̂) + Aᵀy, would be
    held 1/δ times tighter than the ZMP velocities' (an accuracy of ε/β m in f, far below what the ZMP rows
    resolve): configs/nao.toml took 42.9 ADMM iterations per MPC step so (float32), 21.7 in these units (basic: 19.5).
    """
    M = cfg.footstep_placement.max_moving
    delta = cfg.mpc.sampling_time
    theta = [jnp.ones((M,), dtype)] if cfg.footstep_placement.orientations else []
    return jnp.concatenate([jnp.full((2 * M,), delta, dtype)] + theta)


def variables(cfg: Config, poses: Array) -> Array:
    """The QP's footstep variables (n_v,) for footstep poses (M, 3) of slots 1…M (inverse of ``chosen_footsteps``)."""
    parts = [poses[:, 0], poses[:, 1]] + ([poses[:, 2]] if cfg.footstep_placement.orientations else [])
    return jnp.concatenate(parts) / variable_units(cfg, poses.dtype)


def chosen_footsteps(cfg: Config, plan: Plan, x: Array) -> Array:
    """Footstep poses (M, 3) of slots 1…M from a solution x = (u, v)."""
    C, M = cfg.mpc.control_samples, cfg.footstep_placement.max_moving
    v = x[2 * C:] * variable_units(cfg, x.dtype)
    xy = v[: 2 * M].reshape(2, M).T
    theta = v[2 * M:3 * M] if cfg.footstep_placement.orientations else plan.pose[1:M + 1, 2]
    return jnp.concatenate([xy, theta[:, None]], axis=-1)


def goal_heading(cfg: Config, support: Array, M: int) -> Array:
    """Orientation targets (M,) for walk-to: face the goal while far from it, then take its orientation."""
    goal = cfg.footstep_placement.goal
    d = goal[:2] - support[:2]
    far = jnp.hypot(d[0], d[1]) > 2 * cfg.footstep_placement.goal_tolerance
    face = jnp.arctan2(d[1], d[0])
    target = jnp.where(far, face, goal[2])
    # unwrap toward the support's orientation so that the cost does not pull the long way round
    return jnp.full((M,), support[2] + wrap_angle(target - support[2]))
