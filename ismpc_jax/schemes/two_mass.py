"""IS-MPC on the two-mass model (Sect. 9.2), with the footsteps of the plan (fixed footsteps, Sect. 9.1).

The primary mass M is a LIP at constant height z_M = ``robot.com_height`` with η_M = sqrt(g/z_M)
(9.4)/(9.5); its state is ``MpcState.lip`` and its ZMP velocity ẋ_{z,M} the decision variable.
The secondary mass m (the swing leg) follows the swing-foot trajectory (9.1)/(9.2) of the plan,
so its ZMP x_{z,m} (3.25) and weight r = (m/M)(z̈_m + g)/g are known before the QP. The total
ZMP (3.32) x_{z,tot} = (x_{z,M} + r x_{z,m})/(1 + r) in the support box (9.6) is then a box on
x_{z,M} with centre c + r (c − x_{z,m}) and half sizes (1 + r) d/2: ``zmp_box``'s offset and
half sizes. The stability constraint (9.7) is IS-MPC's on the primary mass, with any tail (an
anticipative tail anticipates the primary ZMP, the box centres moved by that offset). The cost is
Σ (ẋ_{z,M})² + k_v (ẋ_M − v)² per axis (Sect. 9.2), halved: ½ Uᵀ(I + k_v GᵀG)U + k_v (Φ s − v)ᵀ G U.

Where the secondary mass is outside single support (the thesis is silent; docs/deviations.md#two-mass-relabel):
it rests where (9.1) leaves it, on the foot that has just landed, through the double support, and at lift-off the
legs are relabelled: the secondary mass becomes the foot that lifts (x_m jumps by p_0 − p_1 at rest, on the
ground) and the primary mass takes the landed leg, x_M and x_{z,M} shifted by (m/M)(p_1 − p_0), so that the
whole-body CoM (3.28) and the total ZMP (3.32) are continuous (``TwoMass.relabel``; over the horizon the shift σ
of ``relabel_map`` moves the box on x_{z,M}). While p_0 is the initial midpoint the secondary mass rests on the
foot that swings first (no relabelling at that switch). The step outputs report the whole-body CoM (3.28), its
velocity and the total ZMP (3.32); the primary mass is ``MpcState.lip``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax import constraints, footsteps, two_mass, zmp_geometry
from ismpc_jax._pytree import pytree_dataclass, replace
from ismpc_jax.config import Config
from ismpc_jax.qp import structured
from ismpc_jax.schemes.base import QpParts, Scheme, reference_velocities, shifted_warm_start
from ismpc_jax.schemes.ismpc import stability_rhs
from ismpc_jax.schemes.registry import register
from ismpc_jax.schemes.standard import velocity_map, velocity_response
from ismpc_jax.timeline import Timeline, switch_tolerance

__all__ = ["TwoMassData", "Secondary", "TwoMass", "BodyTick", "secondary_trajectory", "secondary_zmp_map",
           "relabel_map", "velocity_input_map", "primary_box", "primary_centres", "body_tick", "secondary_at",
           "body_references"]


@pytree_dataclass
class TwoMassData:
    """Time-invariant data of the two-mass scheme."""

    velocity_map: Array  # (C, 3) Φ: row i = e2ᵀA^{i+1}, the primary velocity at sample i + 1 from the state
    input_map: Array  # (C, C) G: the primary velocity at sample i + 1 from the inputs, ẋ_M = Φ s + G U
    operator: object  # DenseCostZmpOperator with H = I + k_v GᵀG and the stability rows (9.7)


@pytree_dataclass
class Secondary:
    """The secondary mass at the samples of a timeline (N samples)."""

    position: Array  # (N, 3) (x_m, y_m, z_m) [m]
    velocity: Array  # (N, 3) [m/s]
    acceleration: Array  # (N, 3) [m/s²]
    zmp: Array  # (N, 2) x_{z,m} (3.25) [m]
    weight: Array  # (N,) r = (m/M)(z̈_m + g)/g of (3.32)
    relabel: Array  # (N, 2) σ: the shift of the primary mass from t_k to the sample by the relabellings between [m]


def velocity_input_map(eta: Array, delta: float, C: int) -> Array:
    """G (C, C): (G U)_i = Σ_{j≤i} e2ᵀA^{i−j}B u_j, the part of the CoM velocity at sample i + 1 due to the inputs (5.7)."""
    g = velocity_response(eta, delta, C)  # g[n] = e2ᵀ AⁿB
    i = jnp.arange(C)
    lag = i[:, None] - i[None, :]
    return jnp.where(lag >= 0, g[jnp.clip(lag, 0, C - 1)], 0.0)


def secondary_trajectory(cfg: Config, gait: footsteps.GaitState, plan: footsteps.Plan, tl: Timeline) -> Secondary:
    """The secondary mass at the timeline's samples: (9.1)/(9.2) in single support, on the landed foot in double support."""
    F = plan.pose.shape[0]
    j = tl.index
    nxt = jnp.clip(j + 1, 0, F - 1)
    virtual = gait.support_side == 0
    # the foot swinging while p_j supports comes from p_{j−1} (from the gait's swing origin for j = 0, and for
    # j = 1 while p_0 is the initial midpoint) and lands on p_{j+1} over [start of support j, ds_start[j]]
    prev = plan.pose[jnp.clip(j - 1, 0, F - 1), :2]
    origin = jnp.where(((j == 0) | ((j == 1) & virtual))[:, None], gait.swing_origin[:2], prev)
    start = jnp.where(j == 0, gait.step_start, plan.ds_end[jnp.clip(j - 1, 0, F - 1)])
    single = plan.ds_start[j] - start
    lands = jnp.isfinite(single)  # past the plan's last transition (ds_start = +inf) the foot stays at its origin
    pos, vel, acc = jax.vmap(two_mass.swing_position, in_axes=(0, 0, None, 0, 0))(
        origin, plan.pose[nxt, :2], cfg.two_mass.swing_apex, jnp.where(lands, single, 1.0),
        jnp.where(lands, tl.time - start, -1.0))
    # double support from p_j to p_{j+1}: at rest on the landed foot, from its first sample (the parabola (9.2)
    # still has z̈_m ≠ 0 at t = t_ss, which would weigh x_{z,m} as in the air)
    ds = tl.double_support[:, None]
    vel = jnp.where(ds, 0.0, vel)
    acc = jnp.where(ds, 0.0, acc)
    zero = jnp.zeros_like(tl.time)[:, None]
    # nothing swings while p_0 is the initial midpoint: the foot that swings first rests
    rest = (virtual & (j == 0))[:, None]
    pos = jnp.where(rest, jnp.concatenate([jnp.broadcast_to(gait.swing_origin[:2], pos[:, :2].shape), zero], -1), pos)
    vel = jnp.where(rest, 0.0, vel)
    acc = jnp.where(rest, 0.0, acc)
    g = cfg.robot.gravity
    mu = two_mass.mass_ratio(cfg.two_mass.secondary_mass_fraction)
    R, k = relabel_map(cfg, gait, plan, tl)
    relabel = R @ plan.pose[:, :2] + k
    return Secondary(pos, vel, acc, two_mass.secondary_zmp(pos, acc, g), two_mass.zmp_weight(mu, acc[:, 2], g), relabel)


def relabel_map(cfg: Config, gait: footsteps.GaitState, plan: footsteps.Plan, tl: Timeline) -> tuple[Array, Array]:
    """σ = R p + k (N, 2) [m]: the primary mass's shift from t_k to each sample, affine in the footsteps p (F, 2).

    At each lift-off in between, from support p_j to p_{j+1}, the secondary mass jumps at rest from the landed
    foot p_{j+1} to the lifting one p_j and the primary mass by (m/M)(p_{j+1} − p_j) (docs/deviations.md#two-mass-relabel);
    the sum telescopes to σ = (m/M)(p_j − p_s) at a sample of support p_j, s the first relabelled support (1 while
    p_0 is the initial midpoint, whose switch relabels nothing; 0 otherwise), 0 before it. R is (N, F), k zero.
    """
    F = plan.pose.shape[0]
    j = tl.index
    dtype = plan.pose.dtype
    s = jnp.where(gait.support_side == 0, 1, 0)
    slot = jnp.arange(F)
    mu = two_mass.mass_ratio(jnp.asarray(cfg.two_mass.secondary_mass_fraction, dtype))
    R = mu * ((j[:, None] == slot[None, :]).astype(dtype) - (slot == s).astype(dtype)[None, :])
    R = jnp.where((j >= s)[:, None], R, 0.0)
    return R, jnp.zeros((j.shape[0], 2), dtype)


def secondary_zmp_map(cfg: Config, gait: footsteps.GaitState, plan: footsteps.Plan, tl: Timeline) -> tuple[Array, Array]:
    """x_{z,m} = S p + k at the timeline's samples, affine in the plan's footstep positions p = plan.pose[:, :2] (F, 2).

    Returns S (N, F) and k (N, 2) [m]. In single support (9.1) and (3.25) give x_{z,m} = o(1 − a) + x a with
    a = p(τ) − z_m p̈(τ)/((g + z̈_m) t_ss²), o the swing origin and x its target (the weights of (9.1), not of
    (9.3) as printed: docs/errata.md#eq-9-3): the height z_m(t) is the known parabola (9.2), so a depends on
    the timing only. In double support x_{z,m} = x_m = p_{j+1}, the landed foot (a = 1, as
    ``secondary_trajectory``); an origin that is the gait's swing origin (not a plan slot) goes into k.
    """
    F = plan.pose.shape[0]
    j = tl.index
    nxt, prev = jnp.clip(j + 1, 0, F - 1), jnp.clip(j - 1, 0, F - 1)
    virtual = gait.support_side == 0
    from_gait = (j == 0) | ((j == 1) & virtual)
    start = jnp.where(j == 0, gait.step_start, plan.ds_end[prev])
    single = plan.ds_start[j] - start
    lands = jnp.isfinite(single)
    # a from the unit step origin 0 → target 1: x_{z,m} − o = (x − o) a on each axis
    dtype = plan.pose.dtype
    unit_origin, unit_target = jnp.zeros((j.shape[0], 2), dtype), jnp.ones((j.shape[0], 2), dtype)
    pos, _, acc = jax.vmap(two_mass.swing_position, in_axes=(0, 0, None, 0, 0))(
        unit_origin, unit_target, cfg.two_mass.swing_apex, jnp.where(lands, single, 1.0),
        jnp.where(lands, tl.time - start, -1.0))
    a = two_mass.secondary_zmp(pos, acc, cfg.robot.gravity)[:, 0]
    slot = jnp.arange(F)
    onehot = lambda k: (k[:, None] == slot[None, :]).astype(dtype)  # noqa: E731
    S = a[:, None] * onehot(nxt) + ((1 - a) * ~from_gait)[:, None] * onehot(prev)
    known = ((1 - a) * from_gait)[:, None] * gait.swing_origin[:2]
    rest = (virtual & (j == 0))[:, None]  # nothing swings while p_0 is the initial midpoint
    return jnp.where(rest, 0.0, S), jnp.where(rest, gait.swing_origin[:2], known)


def primary_box(box: zmp_geometry.ZmpBox, centre: Array, secondary: Secondary) -> zmp_geometry.ZmpBox:
    """The total-ZMP box (9.6) as a box on x_{z,M} at t_k's labelling (3.32): centre c + r(c − x_{z,m}) − σ,
    half sizes (1 + r)·half."""
    r = secondary.weight[:, None]
    return zmp_geometry.ZmpBox((1 + r) * box.half_size, box.offset + r * (centre - secondary.zmp) - secondary.relabel,
                               (1 + r) * box.restriction)


def primary_centres(tl: Timeline, secondary: Secondary) -> Timeline:
    """The timeline with the box centres moved as ``primary_box`` moves them: the primary ZMP a tail anticipates."""
    r = secondary.weight[:, None]
    return replace(tl, center=tl.center + r * (tl.center - secondary.zmp) - secondary.relabel)


@pytree_dataclass
class BodyTick:
    """The secondary mass over one MPC period from t_k (the current support p_0): what a kinematic controller needs
    to place the whole-body CoM (3.28) and to report the total ZMP (3.32) at any t in it (``body_references``)."""

    mass_ratio: Array  # () m/M
    apex: Array  # () z_m^max [m]
    gravity: Array  # () [m/s²]
    origin: Array  # (2,) the swing foot's origin (the gait's swing origin)
    target: Array  # (2,) where it lands (p_1)
    step_start: Array  # () start of single support [s]
    ds_start: Array  # () start of double support [s] (+inf: not in this plan)
    ds_end: Array  # () its end [s]
    resting: Array  # () bool: p_0 is the initial midpoint (nothing swings)


def body_tick(cfg: Config, gait: footsteps.GaitState, target: Array, ds_start: Array, ds_end: Array) -> BodyTick:
    """The :class:`BodyTick` of an MPC step at t_k: the gait state, the landing point p_1 (2+,) and the double support."""
    dtype = gait.swing_origin.dtype
    cast = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return BodyTick(two_mass.mass_ratio(cast(cfg.two_mass.secondary_mass_fraction)), cast(cfg.two_mass.swing_apex),
                    cast(cfg.robot.gravity), gait.swing_origin[:2], cast(target)[:2],
                    cast(gait.step_start), cast(ds_start), cast(ds_end), gait.support_side == 0)


def secondary_at(b: BodyTick, t: Array) -> tuple[Array, Array, Array]:
    """The secondary mass (3,) [m], its velocity and acceleration at t ∈ [t_k, t_k + period], as
    ``secondary_trajectory`` at sample 0 (single support (9.1)/(9.2), on the landed foot in double support, at rest)."""
    single = b.ds_start - b.step_start
    lands = jnp.isfinite(single)
    pos, vel, acc = two_mass.swing_position(b.origin, b.target, b.apex, jnp.where(lands, single, 1.0),
                                            jnp.where(lands, t - b.step_start, -1.0))
    landed = lands & (t >= b.ds_start)  # at rest from the double support's start on (as ``secondary_trajectory``)
    vel, acc = jnp.where(landed, 0.0, vel), jnp.where(landed, 0.0, acc)
    zero = jnp.zeros((1,), pos.dtype)
    rest = jnp.concatenate([b.origin, zero])
    return jnp.where(b.resting, rest, pos), jnp.where(b.resting, 0.0, vel), jnp.where(b.resting, 0.0, acc)


def body_references(b: BodyTick, primary_com: Array, primary_zmp: Array, t: Array) -> tuple[Array, Array]:
    """(whole-body CoM (3,) [m], total ZMP (2,) [m]) at t from the primary mass's CoM (3,) and ZMP (2,) there.

    Horizontally (3.28) and (3.32). Vertically the primary's height: the point masses' (3.28) height,
    (1 − f) z_M + f z_m, puts the swing leg's mass on the foot's path, and its parabola (9.2) leaves the ground
    with a velocity, which no robot's CoM follows (docs/mjx_models.md#two-mass).
    """
    pos, _, acc = secondary_at(b, t)
    xy = two_mass.whole_body_com(primary_com[:2], pos[:2], b.mass_ratio)
    com = jnp.concatenate([xy, primary_com[2:3]])
    zmp = two_mass.total_zmp(primary_zmp, two_mass.secondary_zmp(pos, acc, b.gravity), b.mass_ratio, acc[2], b.gravity)
    return com, zmp


class TwoMass(Scheme):
    """IS-MPC on the two-mass model with the plan's footsteps: the primary ZMP velocities are the variables."""

    name = "two_mass"
    stability_rows = 2

    def prepare(self, cfg: Config, eta: Array) -> TwoMassData:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        G = velocity_input_map(eta, delta, C)
        H = jnp.eye(C, dtype=G.dtype) + cfg.two_mass.velocity_gain * G.T @ G
        weights = constraints.stability_weights(eta, delta, C, cfg.mpc.tail)  # (9.7): IS-MPC's with η_M
        op = structured.dense_cost_zmp_operator(H, delta, weights, cfg.solver, coordinates=self.axes)
        return TwoMassData(velocity_map(eta, delta, C + 1)[1:], G, op)

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        C = cfg.mpc.control_samples
        return self.axes * C, self.axes * C + self.axes

    def _plan(self, cfg: Config, model, state) -> footsteps.Plan:
        """The plan ``mpc_step`` uses at t_k (the same call; the two are merged under jit)."""
        given = model.given if cfg.footsteps.mode == "given" else None
        return footsteps.plan(cfg, state.gait, state.time, given=given,
                              tolerance=switch_tolerance(cfg.mpc.sampling_time, cfg.mpc.period))

    def _box(self, cfg: Config, model, tl: Timeline, secondary: Secondary) -> zmp_geometry.ZmpBox:
        C = cfg.mpc.control_samples
        sub = jax.tree.map(lambda a: a[1:C + 1], secondary)
        return primary_box(zmp_geometry.box(cfg, tl, model.eta), tl.center[1:C + 1], sub)

    def zmp_box(self, cfg: Config, model, state, tl: Timeline) -> zmp_geometry.ZmpBox:
        """The box (9.6) of the total ZMP as a box on the primary ZMP x_{z,M} (3.32), samples 1…C."""
        return self._box(cfg, model, tl, secondary_trajectory(cfg, state.gait, self._plan(cfg, model, state), tl))

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        data, x = model.scheme, state.lip
        sec = secondary_trajectory(cfg, state.gait, plan, tl)
        box = self._box(cfg, model, tl, sec)
        l_z, u_z, angles = constraints.zmp_bounds(tl, x[:, 2], C, half_size=box.half_size, offset=box.offset)
        # the primary ZMP the anticipative tails anticipate: the box centres moved as the box (3.32)
        primary_tl = primary_centres(tl, sec)
        b = stability_rhs(cfg, model, state, primary_tl, w)
        op = data.operator.with_angles(angles).with_rho(jnp.reshape(state.rho, (1,)))
        v = self.reference_velocity(cfg, tl)  # (axes, C)
        q = (cfg.two_mass.velocity_gain * (x @ data.velocity_map.T - v) @ data.input_map).reshape(-1)
        ref = reference_velocities(primary_tl, x[:, 2], delta, C)
        return QpParts(op, q.astype(x.dtype), jnp.concatenate([l_z, b]), jnp.concatenate([u_z, b]), ref,
                       shifted_warm_start(cfg, state, self.axes))

    def reference_velocity(self, cfg: Config, tl: Timeline) -> Array:
        """(v_x, v_y) (axes, C) [m/s] at samples 1…C: the reference, turned from the robot frame by the box angle."""
        C = cfg.mpc.control_samples
        ref = cfg.reference
        v = footsteps.reference_velocity(ref.times, ref.vx, ref.vy, ref.omega, tl.time[1:C + 1])  # (C, 3)
        c, s = jnp.cos(tl.angle[1:C + 1]), jnp.sin(tl.angle[1:C + 1])
        return jnp.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])

    def relabel(self, cfg: Config, lip: Array, gait: footsteps.GaitState, new_gait: footsteps.GaitState,
                plan: footsteps.Plan) -> Array:
        """The primary mass (axes, 3) after the lift-off that relabels the legs: x_M, x_{z,M} += (m/M)(p_1 − p_0).

        The secondary mass jumps at rest from the landed foot p_1 to the lifting one p_0, so the whole-body CoM (3.28)
        and the total ZMP (3.32) stay where they are (docs/deviations.md#two-mass-relabel); none at the switch
        from the initial midpoint, where the secondary mass already rests on the foot that swings first.
        """
        relabelled = (new_gait.step_count != gait.step_count) & (gait.support_side != 0)
        mu = two_mass.mass_ratio(jnp.asarray(cfg.two_mass.secondary_mass_fraction, lip.dtype))
        shift = jnp.where(relabelled, mu * (plan.pose[1, :2] - plan.pose[0, :2]), 0.0).astype(lip.dtype)
        return lip.at[:, 0].add(shift).at[:, 2].add(shift)

    def body_outputs(self, cfg: Config, model, state, plan, tl: Timeline) -> tuple[Array, Array, Array]:
        """Whole-body CoM (3,) (3.28), its velocity (2,) and the total ZMP (2,) (3.32) at t_k."""
        sec = secondary_trajectory(cfg, state.gait, plan, jax.tree.map(lambda a: a[:1], tl))
        mu = two_mass.mass_ratio(cfg.two_mass.secondary_mass_fraction)
        primary = self.com(cfg, state.lip)
        com = two_mass.whole_body_com(primary, sec.position[0], mu)
        velocity = two_mass.whole_body_com(state.lip[:, 1], sec.velocity[0, :2], mu)
        zmp = two_mass.total_zmp(state.lip[:, 2], sec.zmp[0], mu, sec.acceleration[0, 2], cfg.robot.gravity)
        return com, velocity, zmp


SCHEME = register(TwoMass())
