"""IS-MPC QP with a few extra decision variables (automatic footstep placement, Ch. 6).

Variables x = (u, v): u the ZMP velocities handled by a ``ZmpOperator`` (shared eigenbasis
factor; or a ``DenseCostZmpOperator``, whose dense cost block the two-mass scheme of Ch. 9 needs),
v a handful of footstep variables (positions, optionally orientations). Rows:

  * ZMP rows: those of the base operator minus the footstep part, R_iᵀ(L_i U − W_i V_f) in scaled
    units, where W (C, M) holds the weights of the footsteps in the box centre of sample i
    ((5.12): (1 − s) on the current support point, s on the next). The same W serves x and y;
  * the base operator's stability rows (on u only);
  * extra rows on v alone (kinematic constraint (5.3) or its linearization (6.3), |Δθ| ≤ θ_max,
    fixed footsteps as equalities), dense and small.

The rotations cancel again in AᵀRA (the same R_i multiplies u and v in each pair), so
K_uu is the base operator's matrix and K_uv = −ρ Lᵀ W per axis. The KKT solve eliminates v by
its Schur complement S = K_vv − K_vu K_uu⁻¹ K_uv (n_v × n_v), built once per QP from n_v base
solves; each iteration then costs one base solve, two products with W and a small solve.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import pytree_dataclass, replace, static_field
from ismpc_jax.qp.problem import full_precision
from ismpc_jax.qp.structured import DenseCostZmpOperator, ZmpOperator, _cumsum, _rcumsum

__all__ = ["BorderedZmpOperator", "bordered_operator"]


def _small(a: Array, b: Array) -> Array:
    """a @ b for the per-instance small factors (W, Z, S⁻¹, the extra rows; one side ≤ n_v wide) as a broadcast
    product and a sum. Under vmap a product with a per-instance matrix becomes a batched GEMV or GEMM call, which on
    an H100 took 27–390 µs each, 24 % of the closed loop with automatic footstep placement; the sum fuses with its
    neighbours (docs/architecture.md#bordered-small-products). (p, q) @ (q, r) or (p, q) @ (q,)."""
    if b.ndim == 1:
        return jnp.sum(a * b[None, :], axis=-1)
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


@pytree_dataclass
class BorderedZmpOperator:
    """Scaled operator for x = (u (kC,), v (n_v,)); see the module docstring."""

    base: ZmpOperator  # or a DenseCostZmpOperator (a dense cost block: the two-mass scheme with placement, Ch. 9)
    W: Array  # (C, M) scaled footstep weights in the ZMP box centres
    extra: Array  # (m_e, n_v) scaled rows on v
    cost_v: Array  # (n_v,) diagonal of the scaled cost on v
    Z: Array  # (C, M) K_uu⁻¹ K_uv for one axis's footstep columns (the same for x and y)
    S_inv: Array  # (n_v, n_v) inverse of the Schur complement (small and well conditioned: a mat-vec per solve)
    D_v: Array  # (n_v,) column scaling of v
    E_extra: Array  # (m_e,) row scaling of the extra rows
    rho_extra: Array  # (m_e,) ρ of the extra rows relative to the base ρ (1, or rho_eq_scale on equalities)
    D_all: Array | None = None  # (n,) D, E and ρ/ρ_base of all rows, concatenated once at assembly: ADMM reads them
    E_all: Array | None = None  # every iteration, and inside its while loop they would be rebuilt each time
    rho_rel: Array | None = None
    ZT: Array | None = None  # (M, C) Zᵀ, stored: the operator is carried by the ADMM loop, where a transpose of a leaf is a copy per iteration
    Zb: Array | None = None  # (C, M) VᵀZ, Z in a ZmpOperator base's eigenbasis (the basis iteration); None otherwise
    ZbT: Array | None = None  # (M, C) its transpose, stored (see ZT)
    M: int = static_field(0)  # footstep positions per axis (the first 2M entries of v are f_x, f_y)

    @property
    def n_u(self) -> int:
        return self.base.k * self.base.C

    @property
    def m_base(self) -> int:
        return self.base.E.shape[0]

    @property
    def sigma(self) -> float:
        return self.base.sigma

    @property
    def step(self) -> Array:
        return self.base.step

    @property
    def D(self) -> Array:
        return self.D_all

    @property
    def E(self) -> Array:
        return self.E_all

    @property
    def c(self) -> Array:
        return self.base.c

    @property
    def rho(self) -> Array:
        return self.base.step * self.rho_rel

    def _footsteps(self, v: Array) -> Array:
        """(2, M) scaled footstep positions (x, y)."""
        return v[: 2 * self.M].reshape(2, self.M)

    # The products in the natural coordinates and in the basis (below) differ only in the cumulative sums, the
    # stability rows' weights, the base's solve and Z: one implementation each, given those.
    def _rows(self, x: Array, cumsum, weights: Array) -> Array:
        """Āx from U's cumulative sums ``cumsum(U)`` (k, C) and the stability rows' ``weights`` (k, C)."""
        u, v = x[: self.n_u], x[self.n_u:]
        b = self.base
        U = u.reshape(b.k, b.C)
        # the footsteps shift the box centres before the rotation: R_iᵀ(L_i U − W_i V_f), one rotation for both
        P = cumsum(U)
        P = jnp.concatenate([P[:2] - _small(self._footsteps(v), self.W.T), P[2:]])
        rows = b._rotate(P).reshape(-1)
        if b.stability:
            rows = jnp.concatenate([rows, jnp.sum(weights * U, axis=-1)])
        return jnp.concatenate([rows, _small(self.extra, v)])

    def _columns(self, y: Array, rcumsum, weights: Array) -> Array:
        """Āᵀy from the reversed cumulative sums ``rcumsum(G)`` (k, C) and the stability rows' ``weights``."""
        b = self.base
        y_base, y_extra = y[: self.m_base], y[self.m_base:]
        G, s = b._split(y_base)
        back = b._rotate_back(G)  # shared by the u and the footstep columns
        g_u = rcumsum(back)
        if b.stability:
            g_u = g_u + weights * s[:, None]
        g_f = -_small(back[:2], self.W).reshape(-1)  # (2M,)
        g_v = _small(self.extra.T, y_extra).at[: 2 * self.M].add(g_f)
        return jnp.concatenate([g_u.reshape(-1), g_v])

    def _solve(self, rhs: Array, base_solve, Z: Array, ZT: Array) -> Array:
        """K⁻¹ rhs from the base's solve, Z (C, M) and Zᵀ: v by its Schur complement, then u."""
        r_u, r_v = rhs[: self.n_u], rhs[self.n_u:]
        b = self.base
        x_u0 = base_solve(r_u)
        # K_vu K_uu⁻¹ r_u = Zᵀ r_u per axis (K_uu is symmetric): a (2, C)·(C, M) product instead of one through L
        R = r_u.reshape(b.k, b.C)[:2]
        kvu = jnp.zeros(self.extra.shape[1], rhs.dtype).at[: 2 * self.M].set(_small(R, Z).reshape(-1))
        x_v = _small(self.S_inv, r_v - kvu)
        corr = _small(self._footsteps(x_v), ZT)  # (2, C): Z x_v per axis
        pad = jnp.zeros((b.k - 2, b.C), corr.dtype)
        return jnp.concatenate([x_u0 - jnp.concatenate([corr, pad]).reshape(-1), x_v])

    def matvec(self, x: Array) -> Array:
        return self._rows(x, _cumsum, self.base.weights)

    def rmatvec(self, y: Array) -> Array:
        return self._columns(y, _rcumsum, self.base.weights)

    def pmatvec(self, x: Array) -> Array:
        u, v = x[: self.n_u], x[self.n_u:]
        return jnp.concatenate([self.base.pmatvec(u), self.cost_v * v])

    def kkt_solve(self, rhs: Array) -> Array:
        return self._solve(rhs, self.base.kkt_solve, self.Z, self.ZT)

    # x̂ = Bᵀx with B = blockdiag(the base's eigenbasis, I on v) (admm.iterates_in_basis,
    # docs/architecture.md#eigenbasis-iteration): a ZmpOperator base only
    @property
    def has_basis(self) -> bool:
        return isinstance(self.base, ZmpOperator)

    def to_basis(self, x: Array) -> Array:
        """Bᵀx: (n,) → (n,)."""
        return jnp.concatenate([self.base.to_basis(x[: self.n_u]), x[self.n_u:]])

    def from_basis(self, xb: Array) -> Array:
        """B x̂: (n,) → (n,)."""
        return jnp.concatenate([self.base.from_basis(xb[: self.n_u]), xb[self.n_u:]])

    def matvec_basis(self, xb: Array) -> Array:
        """Ā B x̂: (n,) → (m,); L U with U = V Û is Û (L V)ᵀ, the stability rows read Vᵀā."""
        return self._rows(xb, lambda Ub: Ub @ self.base.LVT, self.base.weights_v)

    def rmatvec_basis(self, y: Array) -> Array:
        """BᵀĀᵀy: (m,) → (n,)."""
        return self._columns(y, lambda back: back @ self.base.LV, self.base.weights_v)

    def kkt_solve_basis(self, rhs_b: Array) -> Array:
        """Bᵀ K⁻¹ B r̂: the base's diagonal solve and the Schur complement with Z in the eigenbasis (VᵀZ)."""
        return self._solve(rhs_b, self.base.kkt_solve_basis, self.Zb, self.ZbT)

    def iterating(self) -> "BorderedZmpOperator":
        """The base's solve factors computed once (``ZmpOperator.iterating``), for the iterations between two ρ updates."""
        return replace(self, base=self.base.iterating()) if hasattr(self.base, "iterating") else self

    def with_rho(self, rho: Array) -> "BorderedZmpOperator":
        base = self.base.with_rho(rho[: self.m_base])
        return _factor(replace(self, base=base))

    def dense(self) -> tuple[Array, Array]:
        """Unscaled dense (P, A)."""
        P_u, A_u = self.base.dense()
        n_u, n_v = self.n_u, self.extra.shape[1]
        C = self.base.C
        D_v = self.D_v
        # ZMP rows on f: the scaled entries −R_iᵀ W_i, unscaled by the ZMP rows' E and the footstep columns' D
        cos, sin = self.base.cos, self.base.sin
        Wd = self.W / (self.base.E[:C, None] * D_v[None, : self.M])
        A_f = jnp.zeros((self.m_base, n_v), A_u.dtype)
        A_f = A_f.at[:C, : self.M].set(-cos[:, None] * Wd).at[:C, self.M:2 * self.M].set(-sin[:, None] * Wd)
        A_f = A_f.at[C:2 * C, : self.M].set(sin[:, None] * Wd).at[C:2 * C, self.M:2 * self.M].set(-cos[:, None] * Wd)
        A_e = self.extra / (self.E_extra[:, None] * D_v[None, :])
        A = jnp.block([[A_u, A_f], [jnp.zeros((A_e.shape[0], n_u), A_u.dtype), A_e]])
        P = jax.scipy.linalg.block_diag(P_u, jnp.diag(self.cost_v / (self.c * D_v**2)))
        return P, A


def _factor(op: BorderedZmpOperator) -> BorderedZmpOperator:
    """Z = K_uu⁻¹ K_uv and the Schur complement's inverse, for the current ρ.

    K_uu is the same for x and y and K_uv = −ρ Lᵀ W on each axis, so one (C, M) block Z serves
    both; for a ``ZmpOperator`` base it is applied in the base operator's eigenbasis, K_uu⁻¹ =
    V diag(d) Vᵀ minus the stability row's rank-one term; any other base (``DenseCostZmpOperator``)
    solves its M columns with its own ``kkt_solve``.
    """
    base, M = op.base, op.M
    rho = base.step
    K_uv1 = -rho * _rcumsum(op.W.T).T  # (C, M): −ρ Lᵀ W
    if isinstance(base, ZmpOperator):
        d = base._diag()[0]  # (C,) identical rows for x and y
        S_v = base.VT @ K_uv1
        T = d[:, None] * S_v
        if base.stability:
            rho_eq = rho * base.rho_eq_scale
            dv = d * base.weights_v[0]
            gamma = rho_eq / (1.0 + rho_eq * jnp.sum(dv * base.weights_v[0]))
            T = T - gamma * dv[:, None] * (dv @ S_v)[None, :]
        Z = base.V @ T  # (C, M)
        Zb = T  # VᵀZ
    else:
        # any other base (a dense cost block, the two-mass scheme of Ch. 9): M solves with its K_uu on the x axis
        pad = jnp.zeros(((base.k - 1) * base.C,), K_uv1.dtype)
        Z = jax.vmap(lambda col: base.kkt_solve(jnp.concatenate([col, pad]))[: base.C], in_axes=1, out_axes=1)(K_uv1)
        Zb = None
    K_vv = jnp.diag(op.cost_v + op.sigma) + rho * (op.extra.T * op.rho_extra[None, :]) @ op.extra
    block = rho * (op.W.T @ op.W) - K_uv1.T @ Z  # the footstep block of K_vv − K_vu Z, per axis
    S = K_vv.at[:M, :M].add(block).at[M:2 * M, M:2 * M].add(block)
    S = (S + S.T) / 2
    return replace(op, Z=Z, S_inv=jnp.linalg.inv(S), ZT=Z.T, Zb=Zb, ZbT=None if Zb is None else Zb.T)


@full_precision
def bordered_operator(base: ZmpOperator | DenseCostZmpOperator, W: Array, extra: Array, cost_v: Array, M: int, D_v: Array, E_extra: Array,
                      rho_extra: Array) -> BorderedZmpOperator:
    """Assemble and factor (all arguments in scaled units; see the module docstring)."""
    n_v = extra.shape[1]
    dtype = W.dtype
    # ρ per row relative to the base step: ZMP rows 1, stability rows rho_eq_scale (as the base's rho), extra rows rho_extra
    stab = jnp.full((base.k if base.stability else 0,), base.rho_eq_scale, dtype)
    rho_rel = jnp.concatenate([jnp.ones(base.k * base.C, dtype), stab, rho_extra.astype(dtype)])
    op = BorderedZmpOperator(base, W, extra, cost_v, jnp.zeros((base.C, M), dtype), jnp.eye(n_v, dtype=dtype), D_v, E_extra,
                             rho_extra, jnp.concatenate([base.D, D_v]), jnp.concatenate([base.E, E_extra]), rho_rel, M=M)
    return _factor(op)
