"""QP result types and input checks for ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ismpc_jax._pytree import pytree_dataclass

__all__ = ["Status", "Solution", "WarmStart", "INFINITY", "check_shapes", "check_warm_start", "check_values", "input_status",
           "is_concrete", "full_precision", "symmetry_tolerance"]

def full_precision(fn):
    """Trace ``fn`` with full-precision matrix products.

    GPUs default to TF32-class products for float32 (a 10-bit mantissa); measured on an H200, ADMM
    on IS-MPC QPs then never reaches eps 1e-4 (0 % solved at C = 100), while "highest" solves all.
    """
    import functools

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return wrapped


# Bounds at or beyond this magnitude are infinite (as in OSQP); entries of P, q and A must stay below it.
INFINITY = 1e20


def symmetry_tolerance(dtype) -> float:
    """Largest accepted |P − Pᵀ| relative to max(1, |P|): 1e-8, or 1000 rounding units where the dtype is coarser."""
    return max(1e-8, 1000 * float(np.finfo(np.dtype(dtype)).eps))


class Status(enum.IntEnum):
    """Outcome of a solve; an int32 array under vmap."""

    UNSOLVED = 0  # internal: still iterating
    SOLVED = 1
    MAX_ITER = 2
    PRIMAL_INFEASIBLE = 3
    DUAL_INFEASIBLE = 4
    NON_FINITE = 5
    INVALID_INPUT = 6
    SKIPPED = 7  # not attempted: the caller marked the instance as already failed
    SOLVED_INACCURATE = 8  # iteration cap reached within 10× the tolerances (OSQP's "solved inaccurate")
    PRIMAL_INFEASIBLE_INACCURATE = 9  # iteration cap reached with the primal infeasibility certificate met to 10× its tolerance
    DUAL_INFEASIBLE_INACCURATE = 10  # iteration cap reached with the dual infeasibility certificate met to 10× its tolerance


@pytree_dataclass
class Solution:
    """Primal x (n,), dual y (m,), z = Ax (m,); status and iteration count (int32); ∞-norm residuals."""

    x: Array
    y: Array
    z: Array
    status: Array
    iterations: Array
    primal_residual: Array
    dual_residual: Array

    @property
    def solved(self) -> Array:
        """SOLVED, or SOLVED_INACCURATE (the cap hit within 10× the tolerances)."""
        return (self.status == Status.SOLVED) | (self.status == Status.SOLVED_INACCURATE)


class WarmStart(NamedTuple):
    """Initial iterates (x (n,), z (m,), y (m,)); any may be None (zeros)."""

    x: Array | None = None
    z: Array | None = None
    y: Array | None = None


def is_concrete(*arrays) -> bool:
    """True when no argument is a tracer, i.e. the call is eager and can raise."""
    return not any(isinstance(leaf, jax.core.Tracer) for a in arrays for leaf in jax.tree.leaves(a))


def check_shapes(P, q, A, l, u) -> tuple[int, int]:
    """Raise ValueError naming the shapes unless P (n, n), q (n,), A (m, n), l (m,), u (m,)."""
    shapes = {name: tuple(jnp.shape(v)) for name, v in zip("PqAlu", (P, q, A, l, u))}
    text = ", ".join(f"{k}{list(v)}" for k, v in shapes.items())
    if len(shapes["A"]) != 2 or len(shapes["P"]) != 2:
        raise ValueError(f"P and A must be 2-D matrices; got {text}")
    m, n = shapes["A"]
    expected = {"P": (n, n), "q": (n,), "A": (m, n), "l": (m,), "u": (m,)}
    bad = [k for k in "PqAlu" if shapes[k] != expected[k]]
    if bad:
        want = ", ".join(f"{k}{list(expected[k])}" for k in bad)
        raise ValueError(f"mismatched QP shapes: got {text}; with A of shape (m={m}, n={n}) expected {want}")
    return n, m


def check_warm_start(warm, n: int, m: int) -> None:
    """Raise ValueError naming the argument unless warm.x is (n,) and warm.z, warm.y are (m,) (None allowed)."""
    if warm is None:
        return
    for name, v, size in (("x", warm.x, n), ("z", warm.z, m), ("y", warm.y, m)):
        if v is not None and tuple(jnp.shape(v)) != (size,):
            what = "n" if name == "x" else "m"
            raise ValueError(f"warm_start.{name} has shape {list(jnp.shape(v))}; expected [{size}] ({what} = {size})")


def check_values(P, q, A, l, u) -> None:
    """Eager checks: finite P, q, A below INFINITY in magnitude; l ≤ u; no NaN bounds; P symmetric. Raises ValueError."""
    for name, v in (("P", P), ("q", q), ("A", A)):
        arr = np.asarray(v)
        if not np.all(np.isfinite(arr)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            where = f"[{', '.join(map(str, idx))}]"
            raise ValueError(f"{name}{where} = {arr[idx]}: must be finite (only l and u may be ±inf)")
        if np.any(np.abs(arr) >= INFINITY):
            idx = tuple(int(i) for i in np.argwhere(np.abs(arr) >= INFINITY)[0])
            where = f"[{', '.join(map(str, idx))}]"
            raise ValueError(f"{name}{where} = {arr[idx]:g}: must be below {INFINITY:g} in magnitude (qp.INFINITY; "
                             f"rescale the problem)")
    lo, hi = np.asarray(l), np.asarray(u)
    for name, arr in (("l", lo), ("u", hi)):
        if np.any(np.isnan(arr)):
            i = int(np.argwhere(np.isnan(arr))[0][0])
            raise ValueError(f"{name}[{i}] is NaN: bounds must be numbers or ±inf")
    if np.any(lo == np.inf):
        i = int(np.argwhere(lo == np.inf)[0][0])
        raise ValueError(f"l[{i}] = +inf: a lower bound may be -inf but not +inf")
    if np.any(hi == -np.inf):
        i = int(np.argwhere(hi == -np.inf)[0][0])
        raise ValueError(f"u[{i}] = -inf: an upper bound may be +inf but not -inf")
    if np.any(lo > hi):
        i = int(np.argwhere(lo > hi)[0][0])
        raise ValueError(f"row {i}: l[{i}] = {lo[i]} > u[{i}] = {hi[i]}; need l <= u on every row")
    p = np.asarray(P)
    if p.size:
        scale = max(1.0, float(np.max(np.abs(p))))
        gap = float(np.max(np.abs(p - p.T)))
        tol = symmetry_tolerance(np.result_type(p.dtype, np.float32))
        if gap > tol * scale:
            raise ValueError(f"P must be symmetric (P = Pᵀ): max |P − Pᵀ| = {gap:g} > {tol:g} · max(1, max |P|)")


def input_status(P, q, A, l, u) -> Array:
    """Traced counterpart of ``check_values``: INVALID_INPUT where inputs break the rules, else UNSOLVED."""
    bad = ~jnp.all(jnp.isfinite(P)) | ~jnp.all(jnp.isfinite(q)) | ~jnp.all(jnp.isfinite(A))
    bad |= jnp.any(jnp.abs(P) >= INFINITY) | jnp.any(jnp.abs(q) >= INFINITY)
    bad |= jnp.any(jnp.abs(A) >= INFINITY)
    bad |= jnp.any(jnp.isnan(l)) | jnp.any(jnp.isnan(u)) | jnp.any(l > u)
    bad |= jnp.any(l == jnp.inf) | jnp.any(u == -jnp.inf)
    if P.size:  # a cheap symmetry check: the ADMM iteration would otherwise run to the cap on an asymmetric P
        scale = jnp.maximum(1.0, jnp.max(jnp.abs(P)))
        bad |= jnp.max(jnp.abs(P - P.T)) > symmetry_tolerance(P.dtype) * scale
    return jnp.where(bad, Status.INVALID_INPUT, Status.UNSOLVED).astype(jnp.int32)
