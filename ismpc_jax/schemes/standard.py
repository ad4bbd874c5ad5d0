"""The standard MPC baseline of Sect. 5.6.4: ZMP rows only, cost ‖CoM jerk‖² (no stability constraint)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax import lip
from ismpc_jax._pytree import pytree_dataclass
from ismpc_jax.config import Config
from ismpc_jax.qp import structured
from ismpc_jax.schemes.base import QpParts, Scheme, reference_velocities, shifted_warm_start
from ismpc_jax.schemes.ismpc import zmp_rows
from ismpc_jax.schemes.registry import register

__all__ = ["StandardData", "Standard", "velocity_map", "velocity_response", "jerk_map"]


@pytree_dataclass
class StandardData:
    """Time-invariant data of the standard MPC."""

    velocity_map: Array  # (C, 3) e2ᵀAⁱ: CoM velocity at sample i from the state
    baseline: object  # DenseCostZmpOperator with H = 2 w_j JᵀJ
    jerk_map: Array  # (C, C) J with jerk = J u + η² Φ s


def velocity_map(eta: Array, delta: float, C: int) -> Array:
    """Φ (C, 3): row i = e2ᵀAⁱ, the CoM velocity at sample i from the state (5.7)."""
    a, _ = lip.discrete_model(eta, delta)

    def body(M, _):
        return M @ a, M[1]

    _, rows = jax.lax.scan(body, jnp.eye(3, dtype=a.dtype), None, length=C)
    return rows


def velocity_response(eta: Array, delta: float, C: int) -> Array:
    """g (C,) [s⁰]: g[n] = e2ᵀAⁿB, the CoM velocity n + 1 samples after a unit ZMP velocity held over one δ (5.7)."""
    a, b = lip.discrete_model(eta, delta)

    def body(v, _):
        return a @ v, v[1]

    _, g = jax.lax.scan(body, b, None, length=C)
    return g


def jerk_map(eta: Array, delta: float, C: int) -> Array:
    """J (C, C): jerk_i = η² (ẋ_c^{k+i} − ẋ_z^{k+i}) = (J u)_i + η² e2ᵀAⁱ s."""
    g = velocity_response(eta, delta, C)  # g[n] = e2ᵀ Aⁿ B
    i = jnp.arange(C)
    lag = i[:, None] - 1 - i[None, :]
    G = jnp.where(lag >= 0, g[jnp.clip(lag, 0, C - 1)], 0.0)
    return eta**2 * (G - jnp.eye(C, dtype=g.dtype))


class Standard(Scheme):
    """min w_j ‖jerk‖² over the ZMP velocities s.t. the ZMP rows (5.10)/(5.12)."""

    name = "standard"

    def prepare(self, cfg: Config, eta: Array) -> StandardData:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        J = jerk_map(eta, delta, C)
        H = 2 * cfg.mpc.jerk_weight * J.T @ J
        baseline = structured.dense_cost_zmp_operator(H, delta, None, cfg.solver, coordinates=self.axes)
        return StandardData(velocity_map(eta, delta, C), baseline, J)

    def qp_size(self, cfg: Config) -> tuple[int, int]:
        C = cfg.mpc.control_samples
        return self.axes * C, self.axes * C

    def build(self, cfg, model, state, plan, tl, w, tolerance) -> QpParts:
        C, delta = cfg.mpc.control_samples, cfg.mpc.sampling_time
        data, x = model.scheme, state.lip
        l_z, u_z, angles = zmp_rows(self, cfg, model, state, tl)
        op = data.baseline.with_angles(angles)
        j0 = model.eta**2 * (x @ data.velocity_map.T)  # (axes, C): η² e2ᵀAⁱ s per axis
        q = (2 * cfg.mpc.jerk_weight * j0 @ data.jerk_map).reshape(-1)
        return QpParts(op, q.astype(x.dtype), l_z, u_z, reference_velocities(tl, x[:, 2], delta, C),
                       shifted_warm_start(cfg, state, self.axes))


SCHEME = register(Standard())
