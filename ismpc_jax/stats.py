"""Exact binomial confidence intervals (Clopper–Pearson) and distribution-free quantile intervals.

Every rate the sweeps and the verification report carries an interval from here. The
Clopper–Pearson interval inverts the binomial tails exactly through the regularized incomplete
beta function I_x(a, b): for k successes in n trials at confidence 1 − α,

    lower = B⁻¹(α/2; k, n − k + 1),   upper = B⁻¹(1 − α/2; k + 1, n − k)

(lower = 0 when k = 0, upper = 1 when k = n). One-sided bounds use α instead of α/2. It is
conservative: its coverage is at least 1 − α for every true rate. No SciPy needed: I_x(a, b)
is evaluated by its continued fraction (modified Lentz) and inverted by bisection, which is
monotone and exact to ~1e-15; tests compare with ``scipy.stats.beta.ppf``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Rate", "betainc", "beta_ppf", "clopper_pearson", "rate", "upper_bound", "quantile_ci", "median_ci"]


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of I_x(a, b) (Numerical Recipes 6.4, modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 100000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularized incomplete beta function I_x(a, b), a, b > 0, x ∈ [0, 1]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    front = math.exp(log_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def beta_ppf(q: float, a: float, b: float) -> float:
    """Quantile of the Beta(a, b) distribution: the x with I_x(a, b) = q (bisection, 200 halvings)."""
    if q <= 0.0:
        return 0.0
    if q >= 1.0:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if betainc(a, b, mid) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def clopper_pearson(k: int, n: int, confidence: float = 0.95, side: str = "two") -> tuple[float, float]:
    """Clopper–Pearson interval (lower, upper) for k successes in n trials.

    Args:
        side: "two" (central interval, α/2 in each tail), "upper" (lower = 0, one-sided upper
            bound at 1 − α) or "lower" (upper = 1).
    Returns (nan, nan) for n = 0.
    """
    k, n = int(k), int(n)
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"clopper_pearson: need 0 <= k <= n, got k = {k}, n = {n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"clopper_pearson: confidence = {confidence!r} must be in (0, 1)")
    if side not in ("two", "upper", "lower"):
        raise ValueError(f"clopper_pearson: side = {side!r} must be 'two', 'upper' or 'lower'")
    if n == 0:
        return float("nan"), float("nan")
    alpha = 1.0 - confidence
    tail = alpha / 2 if side == "two" else alpha
    lower = 0.0 if (k == 0 or side == "upper") else beta_ppf(tail, k, n - k + 1)
    upper = 1.0 if (k == n or side == "lower") else beta_ppf(1.0 - tail, k + 1, n - k)
    return lower, upper


@dataclasses.dataclass(frozen=True)
class Rate:
    """k events in n trials with a Clopper–Pearson interval [lower, upper] at ``confidence``."""

    k: int
    n: int
    lower: float
    upper: float
    confidence: float = 0.95
    side: str = "two"

    @property
    def value(self) -> float:
        return self.k / self.n if self.n else float("nan")

    def __str__(self) -> str:
        if self.n == 0:
            return "n/a (0 trials)"
        if self.side == "upper":
            return f"{self.value:.4g} (≤ {self.upper:.3g} at {self.confidence:.0%}; {self.k}/{self.n})"
        return f"{self.value:.4g} [{self.lower:.3g}, {self.upper:.3g}] ({self.k}/{self.n})"

    def as_dict(self) -> dict:
        return {"k": self.k, "n": self.n, "rate": self.value, "lower": self.lower, "upper": self.upper,
                "confidence": self.confidence, "side": self.side}


def rate(events, trials: int | None = None, confidence: float = 0.95, side: str = "two") -> Rate:
    """Rate of ``events``: a boolean array (its sum over its size), or a count with ``trials``."""
    if trials is None:
        arr = np.asarray(events, dtype=bool).ravel()
        k, n = int(arr.sum()), int(arr.size)
    else:
        k, n = int(events), int(trials)
    lo, hi = clopper_pearson(k, n, confidence, side)
    return Rate(k, n, lo, hi, confidence, side)


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper–Pearson upper bound on a rate (k = 0 gives 1 − (1 − confidence)^{1/n})."""
    return clopper_pearson(k, n, confidence, "upper")[1]


def quantile_ci(x, q: float = 0.5, confidence: float = 0.95) -> tuple[float, float, float]:
    """Distribution-free interval for the q-quantile of the population behind the sample ``x``.

    The number of samples below the true quantile is Binomial(n, q); the order statistics
    x_(l), x_(u) with P(l ≤ B < u) ≥ confidence bound it (NaNs dropped). Returns (estimate,
    lower, upper); lower/upper are ±inf when n is too small for the confidence asked.
    """
    arr = np.sort(np.asarray(x, dtype=float).ravel())
    arr = arr[np.isfinite(arr)]
    n = arr.size
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    est = float(np.quantile(arr, q))
    alpha = 1.0 - confidence
    # binomial CDF F(j) = P(B ≤ j) = 1 − I_q(j + 1, n − j)
    cdf = np.array([1.0 - betainc(j + 1, n - j, q) if j < n else 1.0 for j in range(n + 1)])
    # 1-based order statistics: x_(l) ≤ ξ ≤ x_(u) iff l ≤ B ≤ u − 1. Take the largest l with
    # F(l − 1) ≤ α/2 and the smallest u with F(u − 1) ≥ 1 − α/2.
    l_ord = int(np.searchsorted(cdf, alpha / 2, side="right"))
    u_ord = int(np.searchsorted(cdf, 1.0 - alpha / 2, side="left")) + 1
    lower = float(arr[l_ord - 1]) if l_ord >= 1 else -math.inf
    upper = float(arr[u_ord - 1]) if u_ord <= n else math.inf
    return est, lower, upper


def median_ci(x, confidence: float = 0.95) -> tuple[float, float, float]:
    """``quantile_ci`` at q = 0.5: (median, lower, upper)."""
    return quantile_ci(x, 0.5, confidence)
