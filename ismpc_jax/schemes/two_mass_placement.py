"""IS-MPC on the two-mass model with automatic footstep placement (Sect. 9.2): the footsteps are QP variables.

With fixed footsteps (``schemes.two_mass``) the secondary mass's ZMP x_{z,m} is known before the
QP and moves the box. Here the footsteps p_1…p_M of the control horizon are decision variables,
and x_{z,m} depends on them, linearly: in single support, (9.1) and (3.25) give

    x_{z,m} = x_f^{j−2} (1 − a) + x_f^j a,   a(t) = p(τ) − z_m(t) p̈(τ) / ((g + z̈_m(t)) t_ss²),

with the weights of (9.1) (docs/errata.md#eq-9-3); a depends on the timing only, because the
height z_m(t) is the known parabola (9.2) and the weight r = (m/M)(z̈_m + g)/g of (3.32) is known
too (docs/errata.md#eq-3-27). In double support x_m rests on the landed foot
(``schemes.two_mass.secondary_zmp_map``), and the lift-offs in the horizon relabel the legs: the primary
mass is shifted by σ = Σ (m/M)(p_{j+1} − p_j), linear in the footsteps too (``relabel_map``;
docs/deviations.md#two-mass-relabel). The box (9.6) on the total ZMP (3.32),
|Rᵀ(x_{z,tot} − c)| ≤ d/2, is then |Rᵀ(x_{z,M} − c')| ≤ (1 + r) d/2 on the primary ZMP with the centre

    c' = (1 + r) c − r x_{z,m} − σ = c'(p̂) + ((1 + r) W − r S − R)(p − p̂),

affine in the footsteps: the placement QP of Ch. 6 (``placement.build``) with these centre weights
instead of (5.12)'s W, the half sizes scaled by 1 + r, and the two-mass cost Σ (ẋ_{z,M})² + k_v
(ẋ_M − v)² on a dense cost block (``qp.bordered`` on a ``DenseCostZmpOperator``) besides β‖p − p̂‖².
The stability constraint (9.7) is on the primary mass, its tail anticipating the primary ZMP at the
candidates p̂ (as the placement scheme's tail uses the candidates). The step outputs are the
whole-body CoM (3.28) and the total ZMP (3.32) at the footsteps the QP chose.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ismpc_jax import placement
from ismpc_jax._pytree import replace
from ismpc_jax.config import Config
from ismpc_jax.qp.bordered import bordered_operator
from ismpc_jax.schemes.base import QpParts
from ismpc_jax.schemes.placement import Placement
from ismpc_jax.schemes.registry import register
from ismpc_jax.schemes.two_mass import TwoMass, primary_centres, relabel_map, secondary_trajectory, secondary_zmp_map
from ismpc_jax.timeline import Timeline

__all__ = ["TwoMassPlacement", "centre_weights"]


def centre_weights(cfg: Config, gait, plan, tl: Timeline) -> tuple[Timeline, Array, Array]:
    """(timeline with the primary box centres c + r(c − x_{z,m}) − σ at the candidates, weights (C, M) of slots 1…M in
    them, (1 + r) (C,)) over samples 1…C (the weights and scale) for the two-mass box (9.6) on x_{z,M}."""
    C, M = cfg.mpc.control_samples, cfg.footstep_placement.max_moving
    sec = secondary_trajectory(cfg, gait, plan, tl)
    S, _ = secondary_zmp_map(cfg, gait, plan, tl)
    R, _ = relabel_map(cfg, gait, plan, tl)
    W, _ = placement.footstep_weights(tl, C, M)
    r = sec.weight[1:C + 1, None]
    weights = (1 + r) * W - r * S[1:C + 1, 1:M + 1] - R[1:C + 1, 1:M + 1]
    return primary_centres(tl, sec), weights, 1 + r[:, 0]


class TwoMassPlacement(Placement, TwoMass):
    """The two-mass scheme whose footsteps in the control horizon are QP variables.

    From ``Placement``: the QP's layout (``qp_size``), reading the chosen footsteps back (``extract``)
    and the dual shift (``next_dual``); from ``TwoMass``: its data (``prepare``), the box on the
    primary ZMP at the candidates (``zmp_box``: its offset and restriction) and the step outputs.
    """

    name = "two_mass_placement"
    stability_rows = 0  # the placement QP's extra rows follow the stability rows: solve = "relaxed" is not offered

    def centre_terms(self, cfg, model, state, plan, tl):
        return centre_weights(cfg, state.gait, plan, tl)

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        C = cfg.mpc.control_samples
        data, x = model.scheme, state.lip
        parts = Placement.build(self, cfg, model, state, plan, tl, w, tolerance)
        op = parts.op
        # the two-mass cost block H = I + k_v GᵀG under the placement rows (the box rotations of this step)
        base = replace(data.operator, cos=op.base.cos, sin=op.base.sin).with_rho(jnp.reshape(state.rho, (1,)))
        cost_v = op.cost_v / op.base.c * base.c  # the footstep cost in the new base's cost scaling
        op = bordered_operator(base, op.W, op.extra, cost_v, op.M, op.D_v, op.E_extra, op.rho_extra)
        v = self.reference_velocity(cfg, tl)
        q_u = (cfg.two_mass.velocity_gain * (x @ data.velocity_map.T - v) @ data.input_map).reshape(-1)
        return replace(parts, op=op, q=parts.q.at[: self.axes * C].set(q_u.astype(parts.q.dtype)))


SCHEME = register(TwoMassPlacement())
