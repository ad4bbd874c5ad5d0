"""Random QP families for tests and benchmarks (NumPy, float64): dense, equality-only, infeasible, IS-MPC-shaped.

Each generator returns ``dict(P=..., q=..., A=..., l=..., u=...)``. The IS-MPC-shaped family
mirrors the condensed IS-MPC QP in the ZMP velocities: rotated cumulative-sum ZMP rows
(5.10)/(5.12) and two exponential stability rows (5.21), with a walking footstep sequence.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dense", "equality_only", "with_infinite_bounds", "degenerate", "primal_infeasible", "dual_infeasible",
           "ismpc_shaped", "ismpc_infeasible"]


def _psd(rng: np.random.Generator, n: int, strict: bool = True) -> np.ndarray:
    M = rng.normal(size=(n, n))
    P = M @ M.T / n
    return P + (0.1 * np.eye(n) if strict else 0.0)


def dense(rng: np.random.Generator, n: int, m: int) -> dict:
    """Strictly convex dense QP with a feasible box around a random interior point."""
    P = _psd(rng, n)
    A = rng.normal(size=(m, n))
    x0 = rng.normal(size=n)
    center = A @ x0
    width = rng.uniform(0.1, 2.0, size=m)
    return dict(P=P, q=rng.normal(size=n), A=A, l=center - width * rng.uniform(0, 1, m), u=center + width * rng.uniform(0, 1, m))


def equality_only(rng: np.random.Generator, n: int, m: int) -> dict:
    """Strictly convex QP with m < n equality rows only."""
    P = _psd(rng, n)
    A = rng.normal(size=(m, n))
    b = A @ rng.normal(size=n)
    return dict(P=P, q=rng.normal(size=n), A=A, l=b.copy(), u=b.copy())


def with_infinite_bounds(rng: np.random.Generator, n: int, m: int) -> dict:
    """Dense QP where some rows have one or both bounds infinite, some rows inactive."""
    prob = dense(rng, n, m)
    kind = rng.integers(0, 4, size=m)
    prob["l"] = np.where(kind == 1, -np.inf, prob["l"])
    prob["u"] = np.where(kind == 2, np.inf, prob["u"])
    prob["l"] = np.where(kind == 3, -np.inf, prob["l"])
    prob["u"] = np.where(kind == 3, np.inf, prob["u"])
    loose = rng.uniform(size=m) < 0.3  # far-away bounds: inactive rows
    prob["l"] = np.where(loose & np.isfinite(prob["l"]), prob["l"] - 100.0, prob["l"])
    prob["u"] = np.where(loose & np.isfinite(prob["u"]), prob["u"] + 100.0, prob["u"])
    return prob


def degenerate(rng: np.random.Generator, n: int, m: int) -> dict:
    """Dense QP with duplicated constraint rows (linearly dependent A)."""
    prob = dense(rng, n, m)
    k = max(1, m // 4)
    idx = rng.integers(0, m - k, size=k)
    prob["A"][-k:] = prob["A"][idx]
    prob["l"][-k:] = prob["l"][idx]
    prob["u"][-k:] = prob["u"][idx]
    return prob


def primal_infeasible(rng: np.random.Generator, n: int, m: int, gap: float) -> dict:
    """A dense QP made infeasible by its last row: a positive combination of two rows, bounded ``gap`` beyond their reach.

    With a = w₀a₀ + w₁a₁ (w > 0) the rows force aᵀx ≥ w₀l₀ + w₁l₁; the last row asks aᵀx ≤ that − gap·‖w‖₁,
    so ``gap`` is the (row-normalized) distance to feasibility. m ≥ 3.
    """
    prob = dense(rng, n, m)
    w = rng.uniform(0.2, 1.0, 2)
    A, lo = prob["A"], prob["l"]
    A[-1] = w[0] * A[0] + w[1] * A[1]
    reach = w[0] * lo[0] + w[1] * lo[1]
    prob["u"][-1] = reach - gap * (w[0] + w[1])
    prob["l"][-1] = -np.inf if rng.uniform() < 0.5 else prob["u"][-1] - rng.uniform(0.1, 2.0)
    return prob


def dual_infeasible(rng: np.random.Generator, n: int, m: int) -> dict:
    """A feasible QP unbounded below along a direction d: Pd = 0, every row of A orthogonal to d, qᵀd < 0."""
    d = rng.normal(size=n)
    d /= np.linalg.norm(d)
    project = np.eye(n) - np.outer(d, d)
    M = project @ rng.normal(size=(n, n))
    P = M @ M.T / n
    A = rng.normal(size=(m, n)) @ project
    x0 = rng.normal(size=n)
    center = A @ x0
    width = rng.uniform(0.1, 2.0, size=m)
    q = rng.normal(size=n)
    q -= (q @ d + rng.uniform(0.5, 2.0)) * d  # qᵀd < 0: the cost falls without bound along d
    return dict(P=(P + P.T) / 2, q=q, A=A, l=center - width, u=center + width)


def _walk(rng: np.random.Generator, count: int, length: float, width: float, turn: float) -> np.ndarray:
    """Footstep centres and orientations (count, 3) of a walk with alternating feet."""
    theta = np.cumsum(np.concatenate([[0.0], rng.uniform(-turn, turn, count - 1)]))
    steps = np.zeros((count, 3))
    for j in range(1, count):
        side = 1.0 if j % 2 else -1.0
        c, s = np.cos(theta[j - 1]), np.sin(theta[j - 1])
        dx, dy = length * rng.uniform(0.5, 1.0), side * width
        steps[j, :2] = steps[j - 1, :2] + np.array([c * dx - s * dy, s * dx + c * dy])
    steps[:, 2] = theta
    return steps


def ismpc_shaped(rng: np.random.Generator, C: int, *, delta: float = 0.01, com_height: float = 0.78,
                 box: float = 0.04, step_samples: int = 50, ds_samples: int = 10, tail: str = "truncated",
                 turn: float = 0.2) -> dict:
    """An IS-MPC QP in u = (ẋ_z (C), ẏ_z (C)): min ½‖u‖², rotated cumsum ZMP boxes, two stability rows.

    The ZMP box slides between footsteps during double support (5.12) and the stability
    rows are (5.21) (``tail="truncated"``) or (5.26) (``tail="periodic"``). The initial
    state is drawn inside the feasibility region, so the problem is feasible.
    """
    eta = np.sqrt(9.81 / com_height)
    steps = _walk(rng, C // step_samples + 3, 0.1, 0.2, turn)
    # per-sample box centre and angle for samples 1..C
    centers = np.zeros((C + 1, 2))
    angles = np.zeros(C + 1)
    offset = int(rng.integers(0, step_samples))
    for i in range(C + 1):
        k = i + offset
        j, phase = divmod(k, step_samples)
        ss = step_samples - ds_samples
        if phase < ss:
            centers[i], angles[i] = steps[j, :2], steps[j, 2]
        else:
            s = (phase - ss + 1) / (ds_samples + 1)
            centers[i] = (1 - s) * steps[j, :2] + s * steps[j + 1, :2]
            angles[i] = (1 - s) * steps[j, 2] + s * steps[j + 1, 2]
    zmp0 = centers[0] + rng.uniform(-box / 4, box / 4, 2)
    L = np.tril(np.ones((C, C)))
    n = 2 * C
    c, s = np.cos(angles[1:]), np.sin(angles[1:])
    rel = centers[1:] - zmp0
    cum = delta * L
    # rows in the layout of qp.structured: rotated x rows, rotated y rows, stability x, stability y
    rows_x = np.hstack([c[:, None] * cum, s[:, None] * cum])
    rows_y = np.hstack([-s[:, None] * cum, c[:, None] * cum])
    r_x = c * rel[:, 0] + s * rel[:, 1]
    r_y = -s * rel[:, 0] + c * rel[:, 1]
    weights = np.exp(-np.arange(C) * eta * delta)
    gain = eta / (1 - np.exp(-eta * delta))
    if tail == "periodic":
        gain *= 1 - np.exp(-eta * delta * C)
    # a feasible x_u: that of a ZMP path through the box centres
    u_path = np.diff(np.vstack([np.zeros(2), rel]), axis=0) / delta
    xu = zmp0 + (weights @ u_path) / gain
    stab = np.zeros((2, n))
    stab[0, :C] = weights
    stab[1, C:] = weights
    b = gain * (xu - zmp0)
    A = np.vstack([rows_x, rows_y, stab])
    lo = np.concatenate([r_x - box / 2, r_y - box / 2, b])
    hi = np.concatenate([r_x + box / 2, r_y + box / 2, b])
    structure = dict(angles=angles[1:], weights=weights, delta=delta)
    return dict(P=np.eye(n), q=np.zeros(n), A=A, l=lo, u=hi, structure=structure)


def ismpc_infeasible(rng: np.random.Generator, C: int, **kwargs) -> dict:
    """An IS-MPC QP whose stability rows cannot be met inside the ZMP boxes (x_u far outside the region)."""
    prob = ismpc_shaped(rng, C, **kwargs)
    shift = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
    prob["l"][-2] += shift * 200
    prob["u"][-2] += shift * 200
    return prob
