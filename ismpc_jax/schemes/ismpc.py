"""IS-MPC (Sect. 5.5): ZMP rows (5.10)/(5.12) and the stability constraint (5.19) with the configured tail.

The robust variants of Ch. 7 are options around it: the stability row takes the compensated w
of (7.3), the ZMP box the restriction of (7.8) (``zmp_geometry``).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax import constraints, lip
from ismpc_jax.config import Config
from ismpc_jax.qp import structured
from ismpc_jax.schemes.base import QpParts, Scheme, reference_velocities, shifted_warm_start
from ismpc_jax.schemes.registry import register
from ismpc_jax.timeline import Timeline

__all__ = ["IsMpc", "stability_rhs", "zmp_rows"]


def zmp_rows(scheme: Scheme, cfg: Config, model, state, tl: Timeline) -> tuple[Array, Array, Array]:
    """Bounds (l, u) (axes·C,) of the ZMP rows of samples 1…C and their angles (C,), in the scheme's ZMP box."""
    box = scheme.zmp_box(cfg, model, state, tl)
    return constraints.zmp_bounds(tl, state.lip[:, 2], cfg.mpc.control_samples, half_size=box.half_size,
                                  offset=box.offset)


def stability_rhs(cfg: Config, model, state, tl: Timeline, w: Array | None) -> Array:
    """b (axes,) of the stability rows aᵀU = b (5.19)/(5.29) at t_k, with the compensated w of (7.3)."""
    m = cfg.mpc
    eta, x = model.eta, state.lip
    return constraints.stability_rhs(lip.unstable_component(x, eta), x[:, 2], tl, eta, m.sampling_time,
                                     m.control_samples, m.preview_samples, m.tail, m.residual_tail, w)


class IsMpc(Scheme):
    """Intrinsically stable MPC: min ½‖U‖² over the ZMP velocities s.t. ZMP rows and one stability row per axis."""

    name = "ismpc"
    stability_rows = 2  # one per axis, the last rows

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        C = cfg.mpc.control_samples
        return self.axes * C, self.axes * C + self.axes

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        l_z, u_z, angles = zmp_rows(self, cfg, model, state, tl)
        b = stability_rhs(cfg, model, state, tl, w)
        op = structured.zmp_operator(angles, delta, model.weights, cfg.solver, coordinates=self.axes, rho=state.rho)
        ref = reference_velocities(tl, state.lip[:, 2], delta, C)
        q = jnp.zeros(self.axes * C, state.lip.dtype)
        return QpParts(op, q, jnp.concatenate([l_z, b]), jnp.concatenate([u_z, b]), ref,
                       shifted_warm_start(cfg, state, self.axes))


SCHEME = register(IsMpc())
