"""Structured operator for IS-MPC QPs in the ZMP velocities (DESIGN.md, "The QP's structure").

Decision variables: u = (U_0, …, U_{k−1}), U_c ∈ R^C the ZMP velocities of coordinate c over
the control horizon (k = 2 on flat ground, 3 with the vertical ZMP of Ch. 8).

Rows, in this order (m = k·C + k):
  * ZMP rows (5.10)/(5.12)/(8.1): for sample i = 1…C the predicted displacement
    p_i = δ Σ_{j<i} u_j, rotated into the support frame for the planar pair,
    r_0 = cos θ_i p_x + sin θ_i p_y,  r_1 = −sin θ_i p_x + cos θ_i p_y  (and r_2 = p_z);
  * one stability row per coordinate (5.19): a_cᵀ U_c (equality).

With the same ρ on both rows of a rotated pair, the rotations cancel in AᵀRA, so the ADMM
matrix is blockdiag_c(cH_c + σI + ρ LᵀL + ρ_eq ā_c ā_cᵀ): it does not depend on footstep
orientations, on the state or on time. The part cH_c + σI + ρLᵀL is inverted once (M_c, a
constant when H_c = I), and the stability row enters by a Sherman–Morrison update, so each
iteration costs cumulative sums, 2×2 rotations and one C×C product per coordinate.
Row scaling is fixed (no Ruiz pass): ZMP rows by 1/δ (entries of L become 1), stability
rows by 1/‖a_c‖∞.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax._pytree import pytree_dataclass, static_field
from ismpc_jax.config import Solver

__all__ = ["ZmpOperator", "zmp_operator", "constant_inverse"]


@functools.lru_cache(maxsize=64)
def constant_inverse(C: int, weight: float, rho: float, sigma: float) -> np.ndarray:
    """(weight·I + σI + ρ LᵀL)⁻¹ (C, C) in float64, L the lower-triangular ones matrix."""
    L = np.tril(np.ones((C, C)))
    K = (weight + sigma) * np.eye(C) + rho * L.T @ L
    return np.linalg.inv(K)


def _cumsum(U: Array) -> Array:
    return jnp.cumsum(U, axis=-1)


def _rcumsum(G: Array) -> Array:
    return jnp.flip(jnp.cumsum(jnp.flip(G, -1), axis=-1), -1)


@pytree_dataclass
class ZmpOperator:
    """Scaled IS-MPC QP operator; see the module docstring for the layout."""

    cos: Array  # (C,) rotation of ZMP sample i = 1..C
    sin: Array  # (C,)
    weights: Array  # (k, C) scaled stability rows ā_c = a_c / ‖a_c‖∞
    H: Array  # (k, C, C) scaled cost blocks cH_c (identity blocks are not multiplied, see identity_cost)
    M: Array  # (k, C, C) (cH_c + σI + ρLᵀL)⁻¹
    MW: Array  # (k, C) M_c ā_c
    gamma: Array  # (k,) ρ_eq / (1 + ρ_eq ā_cᵀ M_c ā_c)
    D: Array  # (n,) column scaling (ones)
    E: Array  # (m,) row scaling
    c: Array  # () cost scaling
    rho: Array  # (m,) per-row ρ in scaled space
    sigma: float = static_field(1e-6)
    identity_cost: bool = static_field(True)
    stability: bool = static_field(True)
    refinement_steps: int = static_field(0)

    @property
    def k(self) -> int:
        return self.weights.shape[0]

    @property
    def C(self) -> int:
        return self.cos.shape[-1]

    def _split(self, y: Array) -> tuple[Array, Array]:
        k, C = self.k, self.C
        return y[: k * C].reshape(k, C), y[k * C:]

    def _rotate(self, P: Array) -> Array:
        r0 = self.cos * P[0] + self.sin * P[1]
        r1 = -self.sin * P[0] + self.cos * P[1]
        return jnp.concatenate([jnp.stack([r0, r1]), P[2:]], axis=0)

    def _rotate_back(self, G: Array) -> Array:
        g0 = self.cos * G[0] - self.sin * G[1]
        g1 = self.sin * G[0] + self.cos * G[1]
        return jnp.concatenate([jnp.stack([g0, g1]), G[2:]], axis=0)

    def matvec(self, x: Array) -> Array:
        U = x.reshape(self.k, self.C)
        rows = self._rotate(_cumsum(U)).reshape(-1)
        if not self.stability:
            return rows
        return jnp.concatenate([rows, jnp.sum(self.weights * U, axis=-1)])

    def rmatvec(self, y: Array) -> Array:
        G, s = self._split(y)
        g = _rcumsum(self._rotate_back(G))
        if self.stability:
            g = g + self.weights * s[:, None]
        return g.reshape(-1)

    def pmatvec(self, x: Array) -> Array:
        U = x.reshape(self.k, self.C)
        if self.identity_cost:
            return (self.c * U).reshape(-1)
        return jnp.einsum("kij,kj->ki", self.H, U).reshape(-1)

    def _apply(self, R: Array) -> Array:
        X = jnp.einsum("kij,kj->ki", self.M, R)
        if self.stability:  # Sherman–Morrison for the stability row of each coordinate
            X = X - (self.gamma * jnp.sum(self.MW * R, axis=-1))[:, None] * self.MW
        return X

    def _kkt_matvec(self, X: Array) -> Array:
        """K X per coordinate; the rotations cancel, so ĀᵀRĀ = ρ LᵀL + ρ_eq ā āᵀ."""
        rho_zmp = self.rho[0]
        out = self.pmatvec(X.reshape(-1)).reshape(X.shape) + self.sigma * X + rho_zmp * _rcumsum(_cumsum(X))
        if self.stability:
            rho_eq = self.rho[-1]
            out = out + rho_eq * jnp.sum(self.weights * X, axis=-1, keepdims=True) * self.weights
        return out

    def kkt_solve(self, rhs: Array) -> Array:
        R = rhs.reshape(self.k, self.C)
        X = self._apply(R)
        # the inverse is explicit: refinement restores a backward-stable solve in float32
        for _ in range(self.refinement_steps):
            X = X + self._apply(R - self._kkt_matvec(X))
        return X.reshape(-1)

    def dense(self) -> tuple[Array, Array]:
        """Unscaled dense (P (n, n), A (m, n)), for implicit differentiation and tests."""
        k, C = self.k, self.C
        n = k * C
        L = jnp.tril(jnp.ones((C, C), self.cos.dtype))
        blocks = []
        for c in range(k):
            row = [jnp.zeros((C, C), L.dtype)] * k
            blocks.append(row)
        # rotated pair
        blocks[0][0] = self.cos[:, None] * L
        blocks[0][1] = self.sin[:, None] * L
        blocks[1][0] = -self.sin[:, None] * L
        blocks[1][1] = self.cos[:, None] * L
        for c in range(2, k):
            blocks[c][c] = L
        A = jnp.block(blocks)
        if self.stability:
            stab = jnp.zeros((k, n), L.dtype)
            for c in range(k):
                stab = stab.at[c, c * C:(c + 1) * C].set(self.weights[c])
            A = jnp.concatenate([A, stab], axis=0)
        A = A / self.E[:, None]
        H = jnp.broadcast_to(jnp.eye(C, dtype=L.dtype) * self.c, (k, C, C)) if self.identity_cost else self.H
        P = jax.scipy.linalg.block_diag(*[H[c] for c in range(k)]) / self.c
        return P, A


def zmp_operator(angles: Array, delta: float, weights: Array | None, settings: Solver | None = None,
                 cost: Array | None = None, coordinates: int = 2) -> ZmpOperator:
    """Build the structured operator.

    Args:
        angles: (C,) support-frame orientation θ_i [rad] of ZMP samples i = 1…C.
        delta: sampling time δ [s] (static).
        weights: (k, C) or (C,) unscaled stability-row coefficients a_c (e.g. e^{−iηδ}); None: no stability rows.
        settings: ρ, σ, ρ_eq scale.
        cost: (k, C, C) or (C, C) cost blocks H_c; None: identity (½‖u‖²).
        coordinates: k, 2 (planar) or 3 (with the vertical ZMP).
    """
    s = settings or Solver()
    angles = jnp.asarray(angles)
    dtype = jnp.result_type(angles, jnp.float32)
    C, k = angles.shape[-1], coordinates
    if k not in (2, 3):
        raise ValueError(f"coordinates = {k}: must be 2 or 3")
    stability = weights is not None
    if stability:
        w = jnp.broadcast_to(jnp.asarray(weights, dtype), (k, C))
        row_scale = 1.0 / jnp.max(jnp.abs(w), axis=-1)
        wbar = w * row_scale[:, None]
    else:
        row_scale = jnp.zeros((0,), dtype)
        wbar = jnp.zeros((k, C), dtype)
    if cost is None:
        c = jnp.asarray(1.0, dtype)
        M = jnp.broadcast_to(jnp.asarray(constant_inverse(C, 1.0, s.rho, s.sigma), dtype), (k, C, C))
        H = jnp.zeros((k, 0, 0), dtype)
    else:
        Hc = jnp.broadcast_to(jnp.asarray(cost, dtype), (k, C, C))
        col = jnp.max(jnp.abs(Hc), axis=-2)
        mean = jnp.mean(col)
        c = 1.0 / jnp.where(mean < 1e-4, 1.0, jnp.minimum(mean, 1e4))
        H = c * Hc
        L = jnp.tril(jnp.ones((C, C), dtype))
        K0 = H + s.sigma * jnp.eye(C, dtype=dtype) + s.rho * (L.T @ L)
        chol = jnp.linalg.cholesky(K0)
        M = jax.vmap(lambda Lc: jax.scipy.linalg.cho_solve((Lc, True), jnp.eye(C, dtype=dtype)))(chol)
    rho_eq = s.rho * s.rho_eq_scale
    MW = jnp.einsum("kij,kj->ki", M, wbar)
    gamma = rho_eq / (1.0 + rho_eq * jnp.sum(wbar * MW, axis=-1)) if stability else jnp.zeros((k,), dtype)
    m_zmp = k * C
    E = jnp.concatenate([jnp.full((m_zmp,), 1.0 / delta, dtype), row_scale.astype(dtype)])
    rho = jnp.concatenate([jnp.full((m_zmp,), s.rho, dtype), jnp.full((k if stability else 0,), rho_eq, dtype)])
    return ZmpOperator(jnp.cos(angles), jnp.sin(angles), wbar, H, M, MW, gamma, jnp.ones(k * C, dtype), E, c, rho,
                       sigma=s.sigma, identity_cost=cost is None, stability=stability,
                       refinement_steps=resolve_refinement(s, dtype, explicit_inverse=True))


def resolve_refinement(settings: Solver, dtype, explicit_inverse: bool) -> int:
    """Refinement passes: the setting, or (when -1) one pass for a float32 explicit inverse, else none."""
    if settings.refinement_steps >= 0:
        return settings.refinement_steps
    return 1 if explicit_inverse and jnp.dtype(dtype) == jnp.float32 else 0
