"""IS-MPC with automatic footstep placement (Ch. 6): the footsteps of the control horizon are QP variables.

The QP is ``ismpc_jax.placement.build``'s; this module is its seam: the ZMP box and stability row
as in IS-MPC, the footsteps chosen read back into the plan, and the per-slot duals moved down a
slot when the support changes.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax import placement
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.qp.problem import Solution, WarmStart
from ismpc_jax.schemes.base import QpParts, Scheme, reference_velocities, shifted_warm_start
from ismpc_jax.schemes.ismpc import stability_rhs
from ismpc_jax.schemes.registry import register
from ismpc_jax.timeline import Timeline

__all__ = ["Placement", "build_qp"]


def build_qp(scheme: Scheme, cfg: Config, model, state, plan, tl, w: Array | None,
             tolerance: float = 1e-9) -> placement.PlacementQP:
    """The automatic-placement QP (Ch. 6) at t_k in the scheme's ZMP box; see ``placement.build``.

    ``scheme.centre_terms`` (a ``Placement``'s) gives the timeline of the stability tail and the box
    centres' dependence on the footsteps; IS-MPC's are those of (5.12).
    """
    stability_tl, centre_weights, half_scale = scheme.centre_terms(cfg, model, state, plan, tl)
    b = stability_rhs(cfg, model, state, stability_tl, w)
    box = scheme.zmp_box(cfg, model, state, tl)
    shrink = None if cfg.robust.restriction == "none" else box.restriction
    heading = None
    if cfg.footstep_placement.objective == "goal":
        heading = placement.goal_heading(cfg, plan.pose[0], cfg.footstep_placement.max_moving)
    return placement.build(cfg, plan, tl, state.lip[:, 2], model.weights, b, state.rho, state.time, state.footsteps,
                           heading, shrink, box.offset, tolerance, centre_weights, half_scale)


class Placement(Scheme):
    """IS-MPC whose footsteps in the control horizon are decision variables (Sect. 6.2, 6.3)."""

    name = "placement"

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        C = cfg.mpc.control_samples
        n_v, m_e = placement.sizes(cfg)
        return self.axes * C + n_v, self.axes * C + self.axes + m_e

    def centre_terms(self, cfg: Config, model, state, plan, tl: Timeline) -> tuple[Timeline, Array | None, Array | None]:
        """(timeline of the stability tail and the solver's reference, footstep weights (C, M) in the box centres or
        None for (5.12)'s, half-size factor (C,) or None): IS-MPC's; the two-mass scheme (Ch. 9) overrides them."""
        return tl, None, None

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        built = build_qp(self, cfg, model, state, plan, tl, w, tolerance)
        ref_tl = self.centre_terms(cfg, model, state, plan, tl)[0]  # traced twice, merged under jit
        ref = jnp.concatenate([reference_velocities(ref_tl, state.lip[:, 2], delta, C), built.reference])
        warm = shifted_warm_start(cfg, state, self.axes)
        # footstep part: the footsteps chosen last time (already moved down a slot if the support changed)
        v0 = jnp.where(state.step > 0, placement.variables(cfg, state.footsteps), built.reference)
        warm = WarmStart(jnp.concatenate([warm.x[: self.axes * C], v0]), None, warm.y)
        return QpParts(built.op, built.q, built.l, built.u, ref, warm)

    def extract(self, cfg, state, plan, solution: Solution, ok: Array):
        # the MPC's footsteps replace the candidates: the swing foot and the next support follow them
        M = cfg.footstep_placement.max_moving
        chosen = placement.chosen_footsteps(cfg, plan, solution.x)
        chosen = jnp.where(ok, chosen, plan.pose[1:M + 1])
        plan = replace(plan, pose=plan.pose.at[1:M + 1].set(chosen))
        u0, _, _ = super().extract(cfg, state, plan, solution, ok)
        return u0, chosen, plan

    def next_dual(self, cfg, solution: Solution, switched: Array) -> Array:
        # the duals of the per-slot rows (kinematic, |Δθ|) move down a slot with the footsteps
        M = cfg.footstep_placement.max_moving
        y = solution.y
        m0 = y.shape[0] - placement.sizes(cfg)[1]
        blocks = y[m0:].reshape(-1, M)
        moved = jnp.concatenate([blocks[:, 1:], jnp.zeros_like(blocks[:, :1])], axis=1).reshape(-1)
        return y.at[m0:].set(jnp.where(switched, moved, y[m0:]))


SCHEME = register(Placement())
