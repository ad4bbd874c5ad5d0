"""Clopper–Pearson intervals against SciPy's beta quantiles, their coverage, and the quantile intervals."""

import numpy as np
import pytest
from scipy import stats as sps

from ismpc_jax import stats


@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (1, 37), (50, 1000), (0, 100000),
                                 (99990, 100000), (500, 1000)])
def test_clopper_pearson_matches_the_beta_quantiles(k, n):
    lo, hi = stats.clopper_pearson(k, n, 0.95)
    ref_lo = sps.beta.ppf(0.025, k, n - k + 1) if k > 0 else 0.0
    ref_hi = sps.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
    assert lo == pytest.approx(ref_lo, abs=1e-12, rel=1e-9)
    assert hi == pytest.approx(ref_hi, abs=1e-12, rel=1e-9)
    up = stats.upper_bound(k, n, 0.95)
    assert up == pytest.approx(sps.beta.ppf(0.95, k + 1, n - k) if k < n else 1.0, abs=1e-12, rel=1e-9)


def test_betainc_against_scipy():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.uniform(0.2, 200, size=2)
        x = rng.uniform()
        assert stats.betainc(a, b, x) == pytest.approx(sps.beta.cdf(x, a, b), abs=1e-12)


def test_zero_events_gives_the_rule_of_three_like_bound():
    # k = 0: the one-sided upper bound is 1 − α^{1/n} (≈ 3/n at 95 %)
    for n in (10, 100, 1000):
        assert stats.upper_bound(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-10)


def test_coverage_is_at_least_the_confidence():
    rng = np.random.default_rng(1)
    n = 40
    for p in (0.02, 0.3, 0.5, 0.9):
        ks = rng.binomial(n, p, size=400)
        covered = [lo <= p <= hi for lo, hi in (stats.clopper_pearson(k, n) for k in ks)]
        assert np.mean(covered) >= 0.93  # exact coverage ≥ 0.95; 400 draws leave sampling slack


def test_rate_object_and_bad_input():
    r = stats.rate(np.array([True, False, True, True]))
    assert (r.k, r.n) == (3, 4) and r.value == 0.75 and r.lower < 0.75 < r.upper
    assert "3/4" in str(r)
    assert np.isnan(stats.clopper_pearson(0, 0)[0])
    with pytest.raises(ValueError, match="0 <= k <= n"):
        stats.clopper_pearson(5, 3)
    with pytest.raises(ValueError, match="confidence"):
        stats.clopper_pearson(1, 3, confidence=1.5)
    with pytest.raises(ValueError, match="side"):
        stats.clopper_pearson(1, 3, side="both")


def test_median_interval_covers_and_orders():
    rng = np.random.default_rng(2)
    hits = 0
    for _ in range(200):
        x = rng.normal(size=51)
        med, lo, hi = stats.median_ci(x)
        assert lo <= med <= hi
        hits += lo <= 0.0 <= hi
    assert hits / 200 >= 0.92
    _, lo, hi = stats.median_ci([1.0, 2.0])  # too few samples for 95 %: unbounded
    assert lo == -np.inf and hi == np.inf
