"""The 3-D IS-MPC on uneven ground (Sect. 8.2): the 3-D LIP (3.21) with the vertical ZMP velocity ż_z as a third input.

Variables U = (Ẋ_z, Ẏ_z, Ż_z) over the control horizon; rows, in the layout of ``qp.structured``:
the box constraint (8.1) (x and y in the support frame with the sizes d̃ reduced so that the box
stays inside the polyhedral cone, z within ±d_{z,z}/2 of the footstep height z_f), sliding in
double support like (5.12); the stability rows (5.19) for x and y with ``mpc.tail`` and (8.2) for
z with ``terrain.vertical_tail``. (8.2) is the stability row of the perturbed LIP (7.3) with the
constant w = −g, so the z row reuses ``constraints.stability_rhs``. Cost
½ Σ ż_x² + ż_y² + ż_z² + β (z_z − z_f)²: the β term is one more cumulative-sum block
(H_z = I + β δ² LᵀL), so the structured solver keeps its shared factorization.

Footsteps are given and stay fixed (``footsteps.mode = "given"``); their heights z_f are
``terrain.footstep_heights``. ``given_footsteps`` puts a (N, 4) sequence of (x, y, z, θ), e.g. the
planner's footsteps and count, into a config.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax import constraints, lip, swing, zmp_geometry
from ismpc_jax._pytree import pytree_dataclass, replace
from ismpc_jax.config import Config, ConfigError
from ismpc_jax.qp import structured
from ismpc_jax.schemes.base import QpParts, Scheme, reference_velocities, shifted_warm_start
from ismpc_jax.schemes.registry import register
from ismpc_jax.timeline import Timeline

__all__ = ["VerticalData", "IsMpc3d", "check", "given_footsteps", "footstep_heights", "swing_apexes", "swing_ends", "support_heights",
           "height_centers", "reduced_half_size", "min_com_height"]


@pytree_dataclass
class VerticalData:
    """Time-invariant data of the 3-D IS-MPC."""

    weights: Array  # (3, C) stability-row coefficients: x, y with mpc.tail, z with terrain.vertical_tail


def check(cfg: Config) -> None:
    """Eager checks of a config for the 3-D IS-MPC (raises ConfigError naming the field)."""
    if cfg.footsteps.mode == "planned":
        raise ConfigError("footsteps.mode = 'planned': the closed loop walks given footsteps; plan them first "
                          "(ismpc walk does, or terrain_walk.plan_then_walk / walk_config)")
    if cfg.robust.compensation == "observer":
        raise ConfigError("robust.compensation = 'observer': not available with the 3-D IS-MPC (terrain.enabled): "
                          "its observer has no model of gravity on z; use 'none' or 'known'")
    n_a = np.shape(cfg.terrain.swing_apexes)[-1]
    if n_a and (cfg.footsteps.mode != "given" or n_a != np.shape(cfg.footsteps.x)[-1]):
        raise ConfigError(f"terrain.swing_apexes has {n_a} entries: needs footsteps.mode = 'given' (got "
                          f"{cfg.footsteps.mode!r}) and one entry per footsteps.x entry "
                          f"({np.shape(cfg.footsteps.x)[-1]}), or none")
    n_h = np.shape(cfg.terrain.footstep_heights)[-1]
    if n_h:
        if cfg.footsteps.mode != "given":
            raise ConfigError(f"terrain.footstep_heights = {np.asarray(cfg.terrain.footstep_heights).tolist()}: "
                              f"needs footsteps.mode = 'given' (got {cfg.footsteps.mode!r}); leave it empty otherwise")
        n = np.shape(cfg.footsteps.x)[-1]
        if n_h != n:
            raise ConfigError(f"terrain.footstep_heights has {n_h} entries: must have one per footsteps.x entry ({n}) "
                              "or none")


def footstep_heights(cfg: Config) -> Array | None:
    """z_f (N,) of the given footsteps [m] (``terrain.footstep_heights``), or None (flat ground at z = 0)."""
    if cfg.footsteps.mode != "given" or not np.shape(cfg.terrain.footstep_heights)[-1]:
        return None
    return jnp.asarray(cfg.terrain.footstep_heights)


def support_heights(cfg: Config, gait, count: int) -> Array:
    """z_f (count,) [m] of the plan's support points p_0…p_{count−1} (the indexing of ``footsteps.plan``).

    p_j is given entry step_count + j (the last repeats); while p_0 is the initial midpoint its
    height is the mean of the two initial feet's.
    """
    h = footstep_heights(cfg)
    dtype = gait.support.dtype
    if h is None:
        return jnp.zeros(count, dtype)
    h = h.astype(dtype)
    n = h.shape[0]
    z = h[jnp.clip(gait.step_count + jnp.arange(count), 0, n - 1)]
    midpoint = (h[0] + h[min(1, n - 1)]) / 2
    return z.at[0].set(jnp.where(gait.support_side == 0, midpoint, z[0]))


def swing_apexes(cfg: Config) -> Array | None:
    """Apex h (N,) [m] of the swing onto each given footstep (``terrain.swing_apexes``), or None (gait.step_height)."""
    if cfg.footsteps.mode != "given" or not np.shape(cfg.terrain.swing_apexes)[-1]:
        return None
    return jnp.asarray(cfg.terrain.swing_apexes)


def swing_ends(cfg: Config, gait) -> tuple[Array, Array, Array, Array]:
    """The swing of the current support p_0 (given entry k = step_count): z_f [m] of its origin (entry k − 1) and of
    its target p_1 (entry k + 1), its apex h [m] (entry k + 1's, else gait.step_height), and whether entry k + 1
    exists (beyond the last entry nothing swings: the robot stands)."""
    dtype = gait.support.dtype
    k = gait.step_count
    heights, apexes = footstep_heights(cfg), swing_apexes(cfg)
    n = np.shape(cfg.footsteps.x)[-1] if cfg.footsteps.mode == "given" else None
    if heights is None:
        z_origin = z_target = jnp.zeros((), dtype)
    else:
        h = heights.astype(dtype)
        z_origin, z_target = h[jnp.clip(k - 1, 0, h.shape[0] - 1)], h[jnp.clip(k + 1, 0, h.shape[0] - 1)]
    if apexes is None:
        apex = jnp.asarray(cfg.gait.step_height, dtype)
    else:
        apex = apexes.astype(dtype)[jnp.clip(k + 1, 0, apexes.shape[0] - 1)]
    moving = jnp.asarray(True) if n is None else (k + 1 <= n - 1)
    return z_origin, z_target, apex, moving


def height_centers(tl: Timeline, heights: Array) -> Array:
    """Centre z (N,) [m] of the box (8.1) at the timeline's samples: z_f of p_j, sliding to z_f of p_{j+1} in double support."""
    nxt = jnp.clip(tl.index + 1, 0, heights.shape[0] - 1)
    return (1 - tl.fraction) * heights[tl.index] + tl.fraction * heights[nxt]


def min_com_height(cfg: Config) -> Array:
    """z_c^min [m]: ``terrain.min_com_height``, or robot.com_height (= g/η², the 3-D LIP's CoM over its ZMP at rest) when 0."""
    given = jnp.asarray(cfg.terrain.min_com_height)
    return jnp.where(given > 0, given, jnp.asarray(cfg.robot.com_height, given.dtype))


def reduced_half_size(cfg: Config, half: Array) -> Array:
    """d̃/2 (…, 2) [m] of (8.1) from the foot's half sizes d/2: d̃ = d (1 − d_zz/(2 z_c^min)) − (d_zz/z_c^min) Δx_c, ≥ 0."""
    ratio = cfg.terrain.vertical_zmp_box / (2 * min_com_height(cfg))
    return jnp.maximum(half * (1 - ratio) - ratio * cfg.terrain.com_displacement, 0.0)


def given_footsteps(cfg: Config, footsteps, count=None, apex=None) -> Config:
    """``cfg`` walking the footsteps (N, 4) of rows (x, y, z, θ): footsteps.mode = "given" and terrain.footstep_heights;
    with ``apex`` (N,) [m], the planner's swing apexes, terrain.swing_apexes (else it is emptied: gait.step_height).

    Entry 0 is the foot that swings first, entry 1 the first support foot (``gait.first_support``
    names its side), as the planner returns them; with ``count``, rows ≥ count repeat row count − 1.
    Traceable in ``footsteps`` and ``count`` (vmap over plans); NumPy input stays NumPy.
    """
    xp = jnp if isinstance(footsteps, jax.Array) or isinstance(count, jax.Array) else np
    f = xp.asarray(footsteps)
    if f.ndim != 2 or f.shape[-1] != 4 or f.shape[0] < 2:
        raise ConfigError(f"footsteps of shape {f.shape}: must be (N, 4) rows (x, y, z, θ) with N >= 2 "
                          "(the two initial feet first)")
    if apex is not None and xp.shape(apex) != (f.shape[0],):
        raise ConfigError(f"apex of shape {xp.shape(apex)}: must be ({f.shape[0]},), one per footstep")
    if count is not None:
        slots = xp.minimum(xp.arange(f.shape[0]), xp.asarray(count) - 1)
        f = f[slots]
        apex = None if apex is None else xp.where(xp.arange(f.shape[0]) < xp.asarray(count), xp.asarray(apex), 0.0)
    steps = dataclasses.replace(cfg.footsteps, mode="given", x=f[:, 0], y=f[:, 1], theta=f[:, 3])
    apexes = np.zeros(0) if apex is None else xp.asarray(apex)
    terrain = dataclasses.replace(cfg.terrain, footstep_heights=f[:, 2], swing_apexes=apexes)
    return dataclasses.replace(cfg, footsteps=steps, terrain=terrain)


class IsMpc3d(Scheme):
    """IS-MPC on uneven ground (Sect. 8.2): min ½ Σ ż_x² + ż_y² + ż_z² + β(z_z − z_f)² s.t. (8.1), (5.19) and (8.2)."""

    name = "ismpc3d"
    axes = 3
    stability_rows = 3  # x, y (5.19) and z (8.2), the last rows

    def prepare(self, cfg: Config, eta: Array) -> VerticalData:
        check(cfg)
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        planar = constraints.stability_weights(eta, delta, C, cfg.mpc.tail)
        vertical = constraints.stability_weights(eta, delta, C, cfg.terrain.vertical_tail)
        return VerticalData(jnp.stack([planar, planar, vertical]))

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        C = cfg.mpc.control_samples
        return self.axes * C, self.axes * C + self.axes

    def zmp_box(self, cfg: Config, model, state, tl: Timeline) -> zmp_geometry.ZmpBox:
        # (8.1): the x, y sizes reduced to d̃ so that the box stays in the cone, then the robust restriction
        reduced = replace(tl, half_size=reduced_half_size(cfg, tl.half_size))
        return zmp_geometry.box(cfg, reduced, model.eta)

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        m, terrain = cfg.mpc, cfg.terrain
        C, P, delta = m.control_samples, m.preview_samples, m.sampling_time
        x, eta = state.lip, model.eta
        dtype = x.dtype
        z_center = height_centers(tl, support_heights(cfg, state.gait, plan.pose.shape[0]))  # (N,)
        box = self.zmp_box(cfg, model, state, tl)
        l_xy, u_xy, angles = constraints.zmp_bounds(tl, x[:2, 2], C, half_size=box.half_size, offset=box.offset)
        # (8.1) in z: |z_z^{k+i} − z_f^{k+i}| ≤ d_zz/2 with z_z^{k+i} − z_z^k = δ Σ_{j<i} ż_z^{k+j}
        rel_z = z_center[1:C + 1] - x[2, 2]
        half_z = jnp.asarray(terrain.vertical_zmp_box, dtype) / 2
        w3 = jnp.zeros(3, dtype) if w is None else jnp.broadcast_to(jnp.asarray(w, dtype), (3,))
        unstable = lip.unstable_component(x, eta)
        b_xy = constraints.stability_rhs(unstable[:2], x[:2, 2], tl, eta, delta, C, P, m.tail, m.residual_tail,
                                         None if w is None else w3[:2])
        # (8.2): (7.3) with w = −g (+ a vertical w): z_u − g/η² − z_z; the anticipated z_z follows the box centres
        # and stays at the last one after T_p
        tl_z = replace(tl, center=z_center[:, None])
        gravity = jnp.asarray(cfg.robot.gravity, dtype)
        b_z = constraints.stability_rhs(unstable[2:], x[2:, 2], tl_z, eta, delta, C, P, cfg.terrain.vertical_tail, "truncated",
                                        (w3[2] - gravity)[None])
        beta = jnp.asarray(terrain.height_weight, dtype)
        zero = jnp.zeros((), dtype)
        op = structured.zmp_operator(angles, delta, model.scheme.weights, cfg.solver, cost0=1.0,
                                     cost1=jnp.stack([zero, zero, beta]), coordinates=3, rho=state.rho)
        # ½β‖z_z^k − z_f + δ L Ż_z‖²: q_z = β δ Lᵀ(z_z^k − z_f) over samples 1…C
        gap = -rel_z
        q_z = beta * delta * jnp.cumsum(gap[::-1])[::-1]
        q = jnp.concatenate([jnp.zeros(2 * C, dtype), q_z.astype(dtype)])
        tl_3 = replace(tl, center=jnp.concatenate([tl.center, z_center[:, None]], axis=-1))
        ref = reference_velocities(tl_3, x[:, 2], delta, C)
        lo = jnp.concatenate([l_xy, rel_z - half_z, b_xy, b_z])
        hi = jnp.concatenate([u_xy, rel_z + half_z, b_xy, b_z])
        return QpParts(op, q, lo, hi, ref, shifted_warm_start(cfg, state, self.axes))

    def integrate(self, cfg, model, state, u, w, period):
        """The 3-D LIP (3.21) state (3, 3) after one period: x, y by (5.7)/(7.4), z by (3.21) with a vertical w."""
        eta = model.eta
        w = jnp.asarray(w, state.dtype)
        w = jnp.concatenate([w, jnp.zeros(3 - w.shape[0], state.dtype)])  # a planar w (2,): none on z
        xy = jax.vmap(lambda s, v, wi: lip.step(s, v, eta, period, wi))(state[:2], u[:2], w[:2])
        z = lip.vertical_step(state[2], u[2], eta, period, jnp.asarray(cfg.robot.gravity, state.dtype) - w[2])
        return jnp.concatenate([xy, z[None]], axis=0)

    def initial_lip(self, cfg: Config) -> Array:
        """At rest over the initial feet: rows x, y from ``simulation``; z = (z_0 + g/η², 0, z_0), z_0 the feet's mean height."""
        check(cfg)
        xy = super().initial_lip(cfg)
        h = footstep_heights(cfg)
        z0 = jnp.zeros((), xy.dtype) if h is None else ((h[0] + h[min(1, h.shape[0] - 1)]) / 2).astype(xy.dtype)
        com_z = z0 + jnp.asarray(cfg.robot.com_height, xy.dtype)  # g/η²: z̈_c = 0 at z_c − z_z = g/η² (3.21)
        return jnp.concatenate([xy, jnp.stack([com_z, jnp.zeros_like(z0), z0])[None]], axis=0)

    def swing_foot(self, cfg: Config, gait, plan, t: Array) -> Array:
        """Swing foot (4,) (x, y, z, θ) at t on the planner's polynomial from z_f of its origin to z_f of p_1 with the
        plan's apex (``swing_ends``, ``swing.terrain_swing_foot``): the trajectory R3 checked."""
        return swing.terrain_swing_foot(gait, plan, t, *swing_ends(cfg, gait))[0]

    def com(self, cfg: Config, state: Array) -> Array:
        """CoM position (3,) p_c = (x_c, y_c, z_c) [m]."""
        return state[:, 0]


SCHEME = register(IsMpc3d())
