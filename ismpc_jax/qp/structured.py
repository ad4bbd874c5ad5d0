"""Structured operator for IS-MPC QPs in the ZMP velocities (docs/architecture.md, "The QP's structure").

Decision variables: u = (U_0, …, U_{k−1}), U_c ∈ R^C the ZMP velocities of coordinate c over
the control horizon (k = 2 on flat ground, 3 with the vertical ZMP of Ch. 8).

Rows, in this order (m = k·C + k):
  * ZMP rows (5.10)/(5.12)/(8.1): for sample i = 1…C the predicted displacement
    p_i = δ Σ_{j<i} u_j, rotated into the support frame for the planar pair,
    r_0 = cos θ_i p_x + sin θ_i p_y,  r_1 = −sin θ_i p_x + cos θ_i p_y  (and r_2 = p_z);
  * one stability row per coordinate (5.19): a_cᵀ U_c (equality).

Cost: ½ Σ_c U_cᵀ H_c U_c + qᵀu with H_c = h0_c I + h1_c δ² LᵀL (identity for IS-MPC; the
vertical ZMP cost of Ch. 8 adds the LᵀL term).

With the same ρ on both rows of a rotated pair the rotations cancel in AᵀRA, so the ADMM
matrix is blockdiag_c(H̄_c + σI + ρLᵀL + ρ_eq ā_c ā_cᵀ): it depends neither on footstep
orientations nor on the state or the time. LᵀL = V Λ Vᵀ is diagonalized once (V orthogonal,
a constant per C), so

    K_c⁻¹ r = V (d_c ∘ Vᵀr) − γ_c V(d_c ∘ Vᵀā_c) (…)ᵀ r,   d_c = 1/(h̄_c(Λ) + σ + ρΛ),

two products with the shared V plus O(C) per instance. The solve is backward stable (V is
orthogonal, no explicit inverse), so float32 needs no refinement, and ρ can adapt per
instance at O(C) cost while V stays shared by the whole batch. Rows are scaled by 1/δ (ZMP,
entries of L become 1) and 1/‖a_c‖∞ (stability); columns are not scaled.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax._pytree import pytree_dataclass, replace, static_field
from ismpc_jax.qp.settings import Settings
from ismpc_jax.qp.problem import full_precision

__all__ = ["ZmpOperator", "DenseCostZmpOperator", "zmp_operator", "dense_cost_zmp_operator", "cumsum_eigenbasis",
           "cumsum_in_eigenbasis"]


@functools.lru_cache(maxsize=64)
def cumsum_eigenbasis(C: int) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition LᵀL = V diag(λ) Vᵀ (float64), L the C×C lower-triangular ones matrix."""
    L = np.tril(np.ones((C, C)))
    lam, V = np.linalg.eigh(L.T @ L)
    return lam, V


@functools.lru_cache(maxsize=64)
def _ones_lower(C: int) -> np.ndarray:
    return np.tril(np.ones((C, C)))


@functools.lru_cache(maxsize=64)
def cumsum_in_eigenbasis(C: int) -> np.ndarray:
    """L V (C, C) float64: the cumulative sum of a vector given by its coordinates in the eigenbasis V of LᵀL."""
    return _ones_lower(C) @ cumsum_eigenbasis(C)[1]


def _by_product(C: int) -> bool:
    """Cumulative sums as products with L on accelerators and for short horizons, else ``jnp.cumsum``.

    Measured on the 2-core CPU (float32): for C = 100 the product is as fast for one instance
    and 2.5× faster in batches of 64; for C = 320 ``jnp.cumsum`` is 5× faster for one instance
    (XLA lowers it to a reduce-window as wide as the horizon, which loses in batches). GPUs run
    the product on their matrix units.
    """
    return jax.default_backend() != "cpu" or C <= 128


def _cumsum(U: Array) -> Array:
    """Cumulative sum along the last axis: L U per row, L the lower-triangular ones matrix."""
    C = U.shape[-1]
    if _by_product(C):
        return U @ jnp.asarray(_ones_lower(C), U.dtype).T
    return jnp.cumsum(U, axis=-1)


def _rcumsum(G: Array) -> Array:
    """Reversed cumulative sum (Lᵀ G per row) along the last axis."""
    C = G.shape[-1]
    if _by_product(C):
        return G @ jnp.asarray(_ones_lower(C), G.dtype)
    return jnp.flip(jnp.cumsum(jnp.flip(G, -1), axis=-1), -1)


class _ZmpRows:
    """Row operations shared by the structured operators (fields cos, sin, weights, stability)."""

    @property
    def k(self) -> int:
        return self.weights.shape[0]

    @property
    def C(self) -> int:
        return self.cos.shape[-1]

    @property
    def rho(self) -> Array:
        """Per-row ρ (m,)."""
        zmp = jnp.full((self.k * self.C,), self.step)
        if not self.stability:
            return zmp
        return jnp.concatenate([zmp, jnp.full((self.k,), self.step * self.rho_eq_scale)])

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

    def _dense_rows(self) -> Array:
        """Unscaled dense A (m, n)."""
        k, C = self.k, self.C
        n = k * C
        dtype = self.cos.dtype
        L = jnp.tril(jnp.ones((C, C), dtype))
        zero = jnp.zeros((C, C), dtype)
        blocks = [[zero] * k for _ in range(k)]
        blocks[0][0] = self.cos[:, None] * L
        blocks[0][1] = self.sin[:, None] * L
        blocks[1][0] = -self.sin[:, None] * L
        blocks[1][1] = self.cos[:, None] * L
        for c in range(2, k):
            blocks[c][c] = L
        A = jnp.block(blocks)
        if self.stability:
            stab = jnp.zeros((k, n), dtype)
            for c in range(k):
                stab = stab.at[c, c * C:(c + 1) * C].set(self.weights[c])
            A = jnp.concatenate([A, stab], axis=0)
        return A / self.E[:, None]


@pytree_dataclass
class ZmpOperator(_ZmpRows):
    """Scaled IS-MPC QP operator; see the module docstring for the layout."""

    cos: Array  # (C,) rotation of ZMP sample i = 1..C
    sin: Array  # (C,)
    weights: Array  # (k, C) scaled stability rows ā_c = a_c / ‖a_c‖∞
    V: Array  # (C, C) eigenvectors of LᵀL (shared constant)
    VT: Array  # (C, C) Vᵀ, stored: a transpose of a leaf carried through the ADMM loop is a copy in every iteration
    lam: Array  # (C,) eigenvalues of LᵀL
    cost0: Array  # (k,) h0_c
    cost1: Array  # (k,) h1_c δ² (coefficient of LᵀL in H_c)
    weights_v: Array  # (k, C) Vᵀ ā_c
    LV: Array  # (C, C) L V (shared constant): the cumulative sums of the eigenbasis iteration
    LVT: Array  # (C, C) (L V)ᵀ, stored (see VT)
    step: Array  # () ρ on the ZMP rows (scaled space); ρ_eq = rho_eq_scale · ρ
    D: Array  # (n,) column scaling (ones)
    E: Array  # (m,) row scaling
    c: Array  # () cost scaling
    sigma: float = static_field(1e-6)
    rho_eq_scale: float = static_field(1e3)
    stability: bool = static_field(True)
    height_cost: bool = static_field(False)  # H_c has a LᵀL term (the vertical ZMP cost of Ch. 8)
    cost_floor: float = static_field(0.0)  # min h0_c when known at build time, else 0 (admm.dual_infeasibility_possible)

    # eigen-diagonal of K; O(kC), recomputed from ρ
    def _diag(self) -> Array:
        h = self.c * (self.cost0[:, None] + self.cost1[:, None] * self.lam[None, :])
        return 1.0 / (h + self.sigma + self.step * self.lam[None, :])

    def pmatvec(self, x: Array) -> Array:
        U = x.reshape(self.k, self.C)
        out = self.cost0[:, None] * U
        if self.height_cost:
            out = out + self.cost1[:, None] * _rcumsum(_cumsum(U))
        return (self.c * out).reshape(-1)

    def solve_factors(self) -> tuple[Array, Array | None, Array | None]:
        """The ρ-dependent parts of K⁻¹: eigen-diagonal d (k, C) and, with stability rows, Sherman–Morrison's dv (k, C), γ (k,)."""
        d = self._diag()
        if not self.stability:
            return d, None, None
        rho_eq = self.step * self.rho_eq_scale
        dv = d * self.weights_v
        gamma = rho_eq / (1.0 + rho_eq * jnp.sum(dv * self.weights_v, axis=-1))
        return d, dv, gamma

    def solve_with(self, rhs: Array, factors: tuple[Array, Array | None, Array | None]) -> Array:
        """K⁻¹ rhs from ``solve_factors()``: B (Bᵀ K⁻¹ B) Bᵀ rhs."""
        return self.from_basis(self.solve_basis_with(self.to_basis(rhs), factors))

    def kkt_solve(self, rhs: Array) -> Array:
        return self.solve_with(rhs, self.solve_factors())

    # The same operator on x̂ = Bᵀx, B = blockdiag_c(V) (orthogonal): the ADMM iteration's basis
    # (admm.py, docs/architecture.md#eigenbasis-iteration). There K⁻¹ is diagonal plus rank one, and Ā B, BᵀĀᵀ
    # are one product with the constant L V each: two products with a C×C matrix per iteration, not four.
    @property
    def has_basis(self) -> bool:
        """Whether ``to_basis`` and the ``*_basis`` products exist (``admm.iterates_in_basis``)."""
        return True

    def to_basis(self, x: Array) -> Array:
        """Bᵀx: (n,) → (n,)."""
        return (x.reshape(self.k, self.C) @ self.V).reshape(-1)

    def from_basis(self, xb: Array) -> Array:
        """B x̂: (n,) → (n,)."""
        return (xb.reshape(self.k, self.C) @ self.VT).reshape(-1)

    def matvec_basis(self, xb: Array) -> Array:
        """Ā B x̂: (n,) → (m,)."""
        Xb = xb.reshape(self.k, self.C)
        rows = self._rotate(Xb @ self.LVT).reshape(-1)
        if not self.stability:
            return rows
        return jnp.concatenate([rows, jnp.sum(self.weights_v * Xb, axis=-1)])

    def rmatvec_basis(self, y: Array) -> Array:
        """BᵀĀᵀy: (m,) → (n,)."""
        G, st = self._split(y)
        g = self._rotate_back(G) @ self.LV
        if self.stability:
            g = g + self.weights_v * st[:, None]
        return g.reshape(-1)

    def solve_basis_with(self, rhs_b: Array, factors: tuple[Array, Array | None, Array | None]) -> Array:
        """Bᵀ K⁻¹ B r̂ from ``solve_factors()``: O(kC), no product with V."""
        d, dv, gamma = factors
        R = rhs_b.reshape(self.k, self.C)
        T = d * R
        if self.stability:  # Sherman–Morrison for the stability row of each coordinate
            T = T - (gamma * jnp.sum(dv * R, axis=-1))[:, None] * dv
        return T.reshape(-1)

    def kkt_solve_basis(self, rhs_b: Array) -> Array:
        return self.solve_basis_with(rhs_b, self.solve_factors())

    def iterating(self) -> "FactoredZmpOperator":
        """This operator with its ρ-dependent solve factors computed once, for the iterations between two ρ updates."""
        return FactoredZmpOperator(self, self.solve_factors())

    def with_rho(self, rho: Array) -> "ZmpOperator":
        """New per-row ρ: the ZMP-row value is taken (rows keep their ρ_eq/ρ ratio); O(kC)."""
        return replace(self, step=jnp.asarray(rho)[0])

    def dense(self) -> tuple[Array, Array]:
        """Unscaled dense (P (n, n), A (m, n)), for implicit differentiation and tests."""
        k, C = self.k, self.C
        n = k * C
        dtype = self.cos.dtype
        L = jnp.tril(jnp.ones((C, C), dtype))
        LtL = L.T @ L
        P = jnp.zeros((n, n), dtype)
        for c in range(k):
            P = P.at[c * C:(c + 1) * C, c * C:(c + 1) * C].set(self.cost0[c] * jnp.eye(C, dtype=dtype) + self.cost1[c] * LtL)
        return P, self._dense_rows()


@pytree_dataclass
class FactoredZmpOperator:
    """A ``ZmpOperator`` and its ``solve_factors()``: ``kkt_solve`` does not recompute them (one copy per ADMM pass,
    not one per iteration: on the CPU every copy is more kernels to compile). Everything else is the operator's."""

    op: ZmpOperator
    factors: tuple

    def __getattr__(self, name):
        if name in ("op", "factors"):  # not set yet (during unflattening)
            raise AttributeError(name)
        return getattr(self.op, name)

    def kkt_solve(self, rhs: Array) -> Array:
        return self.op.solve_with(rhs, self.factors)

    def kkt_solve_basis(self, rhs_b: Array) -> Array:
        return self.op.solve_basis_with(rhs_b, self.factors)


@pytree_dataclass
class DenseCostZmpOperator(_ZmpRows):
    """The same rows with a dense cost block H shared by the coordinates (the standard-MPC baseline).

    K_c = H̄ + σI + ρLᵀL (+ ρ_eq ā āᵀ) is factored once (Cholesky), typically outside the closed
    loop: H depends on η and δ only. Adapting ρ refactors (O(C³)).
    """

    cos: Array
    sin: Array
    weights: Array  # (k, C) scaled stability rows (zeros when stability is False)
    H: Array  # (C, C) scaled cost block c·H
    chol: Array  # (C, C) lower Cholesky factor of cH + σI + ρLᵀL
    MW: Array  # (k, C) K0⁻¹ ā_c
    gamma: Array  # (k,)
    step: Array  # () ρ
    D: Array
    E: Array
    c: Array
    sigma: float = static_field(1e-6)
    rho_eq_scale: float = static_field(1e3)
    stability: bool = static_field(False)

    def pmatvec(self, x: Array) -> Array:
        U = x.reshape(self.k, self.C)
        return (U @ self.H.T).reshape(-1)

    def kkt_solve(self, rhs: Array) -> Array:
        R = rhs.reshape(self.k, self.C)
        X = jax.scipy.linalg.cho_solve((self.chol, True), R.T).T
        if self.stability:
            X = X - (self.gamma * jnp.sum(self.MW * R, axis=-1))[:, None] * self.MW
        return X.reshape(-1)

    def dense(self) -> tuple[Array, Array]:
        k = self.k
        P = jax.scipy.linalg.block_diag(*([self.H / self.c] * k))
        return P, self._dense_rows()

    def with_angles(self, angles: Array) -> "DenseCostZmpOperator":
        """The same factor for new footstep orientations (the factor does not depend on them)."""
        return replace(self, cos=jnp.cos(angles), sin=jnp.sin(angles))

    def with_rho(self, rho: Array) -> "DenseCostZmpOperator":
        """Refactor for a new ρ (its ZMP-row value; equality rows keep their ratio): O(C³)."""
        step = jnp.asarray(rho)[0]
        chol, MW, gamma = _dense_cost_factor(self.H, step, self.sigma, self.rho_eq_scale, self.weights, self.stability)
        return replace(self, chol=chol, MW=MW, gamma=gamma, step=step)


def _dense_cost_factor(Hs: Array, rho: Array, sigma: float, rho_eq_scale: float, wbar: Array, stability: bool):
    """Cholesky factor of cH + σI + ρLᵀL and the Sherman–Morrison terms of the stability rows."""
    C = Hs.shape[-1]
    dtype = Hs.dtype
    L = jnp.tril(jnp.ones((C, C), dtype))
    K0 = Hs + sigma * jnp.eye(C, dtype=dtype) + rho * (L.T @ L)
    chol = jnp.linalg.cholesky((K0 + K0.T) / 2)
    if not stability:
        return chol, jnp.zeros_like(wbar), jnp.zeros((wbar.shape[0],), dtype)
    MW = jax.scipy.linalg.cho_solve((chol, True), wbar.T).T
    rho_eq = rho * rho_eq_scale
    gamma = rho_eq / (1.0 + rho_eq * jnp.sum(wbar * MW, axis=-1))
    return chol, MW, gamma


@full_precision
def dense_cost_zmp_operator(H: Array, delta: float, weights: Array | None, settings: Settings | None = None,
                            coordinates: int = 2, angles: Array | None = None) -> DenseCostZmpOperator:
    """Factor the structured rows with a dense cost block H (C, C), the same for every coordinate."""
    s = settings or Settings()
    H = jnp.asarray(H)
    dtype = jnp.result_type(H, jnp.float32)
    C, k = H.shape[-1], coordinates
    angles = jnp.zeros(C, dtype) if angles is None else jnp.asarray(angles, dtype)
    col = jnp.max(jnp.abs(H), axis=0)
    mean = jnp.mean(col)
    c = 1.0 / jnp.where(mean < 1e-4, 1.0, jnp.minimum(mean, 1e4))
    Hs = c * H
    stability = weights is not None
    if stability:
        w = jnp.broadcast_to(jnp.asarray(weights, dtype), (k, C))
        row_scale = 1.0 / jnp.max(jnp.abs(w), axis=-1)
        wbar = w * row_scale[:, None]
    else:
        row_scale = jnp.zeros((0,), dtype)
        wbar = jnp.zeros((k, C), dtype)
    chol, MW, gamma = _dense_cost_factor(Hs, jnp.asarray(s.rho, dtype), s.sigma, s.rho_eq_scale, wbar, stability)
    E = jnp.concatenate([jnp.full((k * C,), 1.0 / delta, dtype), row_scale.astype(dtype)])
    return DenseCostZmpOperator(jnp.cos(angles), jnp.sin(angles), wbar, Hs, chol, MW, gamma, jnp.asarray(s.rho, dtype),
                                jnp.ones(k * C, dtype), E, c, sigma=s.sigma, rho_eq_scale=s.rho_eq_scale, stability=stability)


@full_precision
def zmp_operator(angles: Array, delta: float, weights: Array | None, settings: Settings | None = None,
                 cost0: Array | float = 1.0, cost1: Array | float = 0.0, coordinates: int = 2,
                 rho: Array | float | None = None) -> ZmpOperator:
    """Build the structured operator.

    Args:
        angles: (C,) support-frame orientation θ_i [rad] of ZMP samples i = 1…C.
        delta: sampling time δ [s] (static).
        weights: (k, C) or (C,) unscaled stability-row coefficients a_c (e.g. e^{−iηδ}); None: no stability rows.
        settings: ρ, σ, ρ_eq scale.
        cost0, cost1: H_c = cost0_c I + cost1_c δ² LᵀL, scalars or (k,).
        coordinates: k, 2 (planar) or 3 (with the vertical ZMP).
        rho: initial ρ on the ZMP rows (scaled space); default ``settings.rho``. May be traced
            (e.g. carried over from the previous MPC step).
    """
    s = settings or Settings()
    angles = jnp.asarray(angles)
    dtype = jnp.result_type(angles, jnp.float32)
    C, k = angles.shape[-1], coordinates
    if k not in (2, 3):
        raise ValueError(f"coordinates = {k}: must be 2 or 3")
    lam_np, V_np = cumsum_eigenbasis(C)
    V, lam = jnp.asarray(V_np, dtype), jnp.asarray(lam_np, dtype)
    stability = weights is not None
    if stability:
        w = jnp.broadcast_to(jnp.asarray(weights, dtype), (k, C))
        row_scale = 1.0 / jnp.max(jnp.abs(w), axis=-1)
        wbar = w * row_scale[:, None]
    else:
        row_scale = jnp.zeros((0,), dtype)
        wbar = jnp.zeros((k, C), dtype)
    h0 = jnp.broadcast_to(jnp.asarray(cost0, dtype), (k,))
    h1 = jnp.broadcast_to(jnp.asarray(cost1, dtype), (k,)) * delta**2
    # cost scaling: the mean column ∞-norm of H, as OSQP's (here H's largest entries sit on the diagonal)
    col = h0 + h1 * C
    mean = jnp.mean(col)
    c = 1.0 / jnp.where(mean < 1e-4, 1.0, jnp.minimum(mean, 1e4))
    m_zmp = k * C
    E = jnp.concatenate([jnp.full((m_zmp,), 1.0 / delta, dtype), row_scale.astype(dtype)])
    step = jnp.asarray(s.rho if rho is None else rho, dtype)
    height_cost = not (isinstance(cost1, (int, float)) and cost1 == 0)
    LV_np = cumsum_in_eigenbasis(C)
    return ZmpOperator(jnp.cos(angles), jnp.sin(angles), wbar, V, jnp.asarray(V_np.T, dtype), lam, h0, h1, wbar @ V,
                       jnp.asarray(LV_np, dtype), jnp.asarray(LV_np.T, dtype), step,
                       jnp.ones(k * C, dtype), E, c, sigma=s.sigma, rho_eq_scale=s.rho_eq_scale, stability=stability,
                       height_cost=height_cost, cost_floor=_static_floor(cost0, cost1))


def _static_floor(cost0, cost1) -> float:
    """min h0_c when cost0 and cost1 are concrete (Python or NumPy numbers) with cost1 ≥ 0, else 0 (unknown)."""
    if isinstance(cost0, jax.core.Tracer) or isinstance(cost1, jax.core.Tracer):
        return 0.0
    h0, h1 = np.asarray(cost0, float), np.asarray(cost1, float)
    return float(max(0.0, h0.min())) if h1.size and h1.min() >= 0 else 0.0
