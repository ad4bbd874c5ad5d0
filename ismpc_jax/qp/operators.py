"""Linear-algebra back ends of the ADMM iteration.

An operator holds the *scaled* problem data P̄ = c D P D, Ā = E A D, the per-row step ρ and
a factorization of the ADMM matrix K = P̄ + σI + Āᵀ diag(ρ) Ā. ``Operator`` states what the
iteration in ``admm.py`` and the solves use: ``matvec`` (Āx), ``rmatvec`` (Āᵀy), ``pmatvec``
(P̄x), ``kkt_solve`` (K⁻¹r), ``with_rho`` (ρ adaptation), ``dense`` (implicit
differentiation) and the scalings D, E, c, σ, ρ; so structured problems (IS-MPC's cumulative
sums and shared factors) plug in with their own operator. An operator built outside ``jax.vmap`` and passed with
``in_axes=None`` is shared by the batch: its mat-vecs become matrix-matrix products.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import jax
import jax.numpy as jnp
from jax import Array

from ismpc_jax._pytree import pytree_dataclass, replace, static_field
from ismpc_jax.qp.settings import Settings
from ismpc_jax.qp.problem import INFINITY, full_precision

__all__ = ["Operator", "StructuredOperator", "DenseOperator", "factor", "row_steps", "ruiz_equilibration"]

# OSQP's limits on scaling factors and on ρ.
_MIN_SCALING, _MAX_SCALING = 1e-4, 1e4
RHO_MIN, RHO_MAX = 1e-6, 1e6


@runtime_checkable
class Operator(Protocol):
    """A scaled QP ½x̄ᵀP̄x̄ + q̄ᵀx̄ s.t. l̄ ≤ Āx̄ ≤ ū (P̄ = c D P D, Ā = E A D) as the ADMM iteration uses it."""

    @property
    def D(self) -> Array:
        """(n,) column scaling."""

    @property
    def E(self) -> Array:
        """(m,) row scaling."""

    @property
    def c(self) -> Array:
        """() cost scaling."""

    @property
    def sigma(self) -> float:
        """Proximal weight σ (static)."""

    @property
    def rho(self) -> Array:
        """(m,) per-row ADMM step ρ (scaled space)."""

    def matvec(self, x: Array) -> Array:
        """Āx: (n,) → (m,)."""

    def rmatvec(self, y: Array) -> Array:
        """Āᵀy: (m,) → (n,)."""

    def pmatvec(self, x: Array) -> Array:
        """P̄x: (n,) → (n,)."""

    def kkt_solve(self, rhs: Array) -> Array:
        """K⁻¹r with K = P̄ + σI + Āᵀ diag(ρ) Ā: (n,) → (n,)."""

    def with_rho(self, rho: Array) -> "Operator":
        """The same problem with a new per-row ρ (m,), refactored as needed (traceable)."""

    def dense(self) -> tuple[Array, Array]:
        """Unscaled dense (P (n, n), A (m, n)), for implicit differentiation."""


@runtime_checkable
class StructuredOperator(Operator, Protocol):
    """An IS-MPC operator (``structured``, ``bordered``): one ρ on its ZMP rows, which a receding-horizon loop carries."""

    @property
    def step(self) -> Array:
        """() ρ on the ZMP rows (scaled space); the other rows keep fixed ratios to it."""


def _limit(norms: Array) -> Array:
    """Norms used as divisors: tiny ones become 1 (empty rows/columns), huge ones are clipped."""
    return jnp.where(norms < _MIN_SCALING, 1.0, jnp.minimum(norms, _MAX_SCALING))


def ruiz_equilibration(P: Array, A: Array, iterations: int) -> tuple[Array, Array, Array]:
    """Modified Ruiz equilibration of the KKT matrix [[P, Aᵀ], [A, 0]] with cost scaling, as in OSQP.

    Returns D (n,), E (m,) and c (scalar) with P̄ = c D P D, Ā = E A D. The cost scale uses P
    only (not q), so that a factor can be shared by problems that differ in q.
    """
    n, m = P.shape[0], A.shape[0]
    dtype = P.dtype
    D, E, c = jnp.ones(n, dtype), jnp.ones(m, dtype), jnp.asarray(1.0, dtype)

    def body(_, carry):
        D, E, c = carry
        Ps = c * D[:, None] * P * D[None, :]
        As = E[:, None] * A * D[None, :]
        col = jnp.maximum(jnp.max(jnp.abs(Ps), axis=0, initial=0.0), jnp.max(jnp.abs(As), axis=0, initial=0.0))
        d = 1.0 / jnp.sqrt(_limit(col))
        e = 1.0 / jnp.sqrt(_limit(jnp.max(jnp.abs(As), axis=1, initial=0.0)))
        D, E = D * d, E * e
        Ps = c * D[:, None] * P * D[None, :]
        mean_col = jnp.mean(jnp.max(jnp.abs(Ps), axis=0, initial=0.0)) if n else jnp.asarray(0.0, dtype)
        c = c / _limit(mean_col)
        return D, E, c

    if iterations > 0:
        D, E, c = jax.lax.fori_loop(0, iterations, body, (D, E, c))
    return D, E, c


def row_steps(l: Array | None, u: Array | None, m: int, rho: float, rho_eq_scale: float, dtype, equality: Array | None = None) -> Array:
    """Per-row ρ (m,): ρ on inequalities, ρ_eq = rho_eq_scale·ρ on equalities (l = u), RHO_MIN on free rows."""
    steps = jnp.full((m,), rho, dtype)
    if equality is None and l is not None and u is not None:
        equality = (l == u) & (jnp.abs(u) < INFINITY)
    if equality is not None:
        steps = jnp.where(equality, rho * rho_eq_scale, steps)
    if l is not None and u is not None:
        free = (l <= -INFINITY) & (u >= INFINITY)
        steps = jnp.where(free, RHO_MIN, steps)
    return steps


@pytree_dataclass
class DenseOperator:
    """Dense scaled data and a factorization of K = P̄ + σI + Āᵀ diag(ρ) Ā."""

    P: Array  # (n, n) scaled
    A: Array  # (m, n) scaled
    D: Array  # (n,)
    E: Array  # (m,)
    c: Array  # ()
    rho: Array  # (m,) in scaled space
    factor: Array  # (n, n): K⁻¹ (linear_solver = "inverse") or the lower Cholesky factor of K
    sigma: float = static_field(1e-6)
    linear_solver: str = static_field("cholesky")
    refinement_steps: int = static_field(0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.A.shape

    def matvec(self, x: Array) -> Array:
        return self.A @ x

    def rmatvec(self, y: Array) -> Array:
        return self.A.T @ y

    def pmatvec(self, x: Array) -> Array:
        return self.P @ x

    def kkt_matvec(self, x: Array) -> Array:
        return self.P @ x + self.sigma * x + self.A.T @ (self.rho * (self.A @ x))

    def _apply(self, rhs: Array) -> Array:
        if self.linear_solver == "inverse":
            return self.factor @ rhs
        return jax.scipy.linalg.cho_solve((self.factor, True), rhs)

    def kkt_solve(self, rhs: Array) -> Array:
        x = self._apply(rhs)
        for _ in range(self.refinement_steps):  # iterative refinement: mends a float32 inverse
            x = x + self._apply(rhs - self.kkt_matvec(x))
        return x

    def dense(self) -> tuple[Array, Array]:
        """Unscaled (P, A), for implicit differentiation."""
        P = self.P / (self.c * self.D[:, None] * self.D[None, :])
        A = self.A / (self.E[:, None] * self.D[None, :])
        return P, A

    def with_rho(self, rho: Array) -> "DenseOperator":
        """Same data, new ρ (m,): refactors K."""
        return replace(self, rho=rho, factor=_factorize(self.P, self.A, rho, self.sigma, self.linear_solver))


def _factorize(P: Array, A: Array, rho: Array, sigma: float, linear_solver: str) -> Array:
    n = P.shape[0]
    K = P + sigma * jnp.eye(n, dtype=P.dtype) + A.T @ (rho[:, None] * A)
    K = (K + K.T) / 2
    L = jnp.linalg.cholesky(K)
    if linear_solver == "inverse":
        return jax.scipy.linalg.cho_solve((L, True), jnp.eye(n, dtype=P.dtype))
    return L


@full_precision
def factor(P: Array, A: Array, l: Array | None = None, u: Array | None = None, settings: Settings | None = None,
           *, equality: Array | None = None) -> DenseOperator:
    """Scale the data (Ruiz) and factor the ADMM matrix once; reuse it with ``solve_factored``.

    Args:
        P: (n, n) symmetric positive semidefinite cost matrix.
        A: (m, n) constraint matrix.
        l, u: (m,) bounds, used only to classify rows (equality rows get ρ_eq); or give ``equality`` (m,) bool.
        settings: solver settings (``qp.Settings``, the [solver] section of a config); defaults if None.
    """
    settings = settings or Settings()
    P, A = jnp.asarray(P), jnp.asarray(A)
    dtype = jnp.result_type(P, A, jnp.float32)
    P, A = P.astype(dtype), A.astype(dtype)
    D, E, c = ruiz_equilibration(P, A, settings.scaling_iterations)
    Ps = c * D[:, None] * P * D[None, :]
    As = E[:, None] * A * D[None, :]
    if l is not None:
        l, u = jnp.asarray(l, dtype), jnp.asarray(u, dtype)
    rho = row_steps(l, u, A.shape[0], settings.rho, settings.rho_eq_scale, dtype, equality)
    method = settings.linear_solver
    steps = settings.refinement_steps
    if steps < 0:  # an explicit float32 inverse is not backward stable: one refinement pass mends it
        steps = 1 if method == "inverse" and jnp.dtype(dtype) == jnp.float32 else 0
    return DenseOperator(Ps, As, D, E, c, rho, _factorize(Ps, As, rho, settings.sigma, method),
                         sigma=settings.sigma, linear_solver=method, refinement_steps=steps)
