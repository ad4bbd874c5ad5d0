"""Study 3 of `ismpc verify` at reduced size: Prop. 7 / Corollary 1, the empirical minimal r against the bound."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, disturbances, lip, robust, stats, sweep, verify
from ismpc_jax.sweep import SweepError, materialize

PROP7 = verify.DEFAULT_SPECS["prop7"]


def test_prop7_family_needs_the_proposition_setting():
    spec = verify.load_spec_with(PROP7, {**verify.QUICK["prop7"], "config.robust.compensation": "none",
                                         "config.mpc.resolve_period": 0.01})
    with pytest.raises(SweepError, match=r"family prop7: Prop. 7's setting needs robust.compensation = 'known'.*"
                                         r"re-solved every δ"):
        materialize(spec, spec.groups()[0], np.arange(2))


def test_prop7_empirical_minimal_slope_against_the_analytic_bound(tmp_path):
    """Quick check 3: constant mid-range, Δ_max 0.10 (inside Corollary 1: (7.21) r = 0.0212 ≤ 0.025) and 0.14 (beyond)."""
    spec = verify.load_spec_with(PROP7, verify.QUICK["prop7"])
    report, results = verify.prop7(spec, tmp_path / "prop7", progress=False)
    o, dmax = results.outcome, results.params["prop7.delta_max"]
    assert results.index.size == 24
    eta = lip.eta(0.33)
    tail = robust.tail_error_bound(eta, 0.05, 2.0, 0.5)
    np.testing.assert_allclose(o["analytic"], [float(robust.min_restriction_slope(eta, 0.05, 1.0, d, tail, True))
                                               for d in dmax], rtol=1e-12)
    hyp = o["hypotheses"].astype(bool)
    np.testing.assert_array_equal(hyp, dmax < 0.12)
    # Corollary 1: no draw fails with the analytic r inside its hypotheses; without a restriction some do
    assert not o["fail_analytic"][hyp].any()
    assert report.inside.k == 0 and report.inside.n == 12 and 0 < report.inside.upper < 0.25
    # the informative subset: the draws within the hypotheses that fail without restriction
    informative = hyp & o["fail_zero"].astype(bool)
    assert report.inside_informative.n == int(informative.sum()) > 0 and report.inside_informative.k == 0
    assert report.problems() == []
    f0, ftop = o["fail_zero"].astype(bool), o["fail_top"].astype(bool)
    assert f0.sum() >= 3, f0.sum()
    # each draw's critical slope: 0 without a failure at r = 0, else a bisection step of top/2^7 above a failing slope
    crit, low = o["critical"], o["critical_low"]
    np.testing.assert_array_equal(crit[~f0], 0.0)
    b = f0 & ~ftop
    assert b.any() and np.all((crit[b] > 0) & (crit[b] <= o["top"][b]))
    np.testing.assert_allclose(crit[b] - low[b], o["top"][b] / 2**7, rtol=1e-9)
    cells = {c["delta_max"]: c for c in report.cells}
    assert set(cells) == {0.10, 0.14} and cells[0.10]["restriction"] == "linear"
    assert cells[0.10]["empirical"] <= cells[0.10]["analytic"]
    assert cells[0.14]["empirical"] == pytest.approx(float(crit[dmax > 0.12].max()))
    # the bisection's ends, re-run independently: the draw is feasible at its critical slope and fails just below
    i = int(np.argmax(np.where(b, crit, -1.0)))
    group = spec.groups()[0]
    batch = materialize(spec, group, results.index[i:i + 1])
    cfg = jax.tree.map(lambda a: jnp.asarray(a[0]), batch.cfg)
    key = jnp.asarray(batch.inputs["prop7.key"][0])
    run = jax.jit(jax.vmap(lambda c, r: verify.restriction_failure(c, disturbances.from_config(c, key), r)[0],
                           in_axes=(None, 0)))
    steps = np.asarray(run(config.cast(cfg), jnp.asarray([crit[i], low[i]])))
    assert steps[0] == -1 and steps[1] >= 0, steps
    for name in ("report.md", "report.json", "prop7.png"):
        assert (tmp_path / "prop7" / name).exists()
    assert "Corollary 1" in (tmp_path / "prop7" / "report.md").read_text()


def _prop7_results(tmp_path, fail_zero, fail_analytic, hypotheses):
    """Synthetic results of the prop7_slope task for one group of the nao preset (one cell)."""
    n = len(fail_zero)
    (tmp_path / "g.toml").write_text(config.to_toml(config.preset("nao")))
    manifest = {"name": "synthetic", "groups": [{"index": 0, "config": "g.toml", "static": {}}], "axes": []}
    f0, fa = np.asarray(fail_zero, bool), np.asarray(fail_analytic, bool)
    outcome = {"hypotheses": np.asarray(hypotheses, bool), "fail_zero": f0, "fail_analytic": fa,
               "fail_top": np.zeros(n, bool), "critical": np.where(f0, 0.02, 0.0), "critical_low": np.where(f0, 0.019, 0.0),
               "top": np.full(n, 0.04), "analytic": np.full(n, 0.021), "discrete": np.full(n, 0.024),
               "linear_max": np.full(n, 0.025)}
    return sweep.Results(tmp_path, manifest, np.arange(n), np.zeros(n, np.int32), {}, {}, outcome, [])


def test_prop7_report_counts_failures_among_the_draws_that_fail_at_r_0(tmp_path):
    """40 draws within the hypotheses, 5 fail at r = 0, 1 of those fails at the analytic r: 1/40 over all draws,
    1/5 among the informative ones, each with its own one-sided Clopper–Pearson bound."""
    f0 = np.zeros(40, bool)
    f0[:5] = True
    fa = np.zeros(40, bool)
    fa[0] = True
    report = verify.analyze_prop7(_prop7_results(tmp_path, f0, fa, np.ones(40, bool)))
    assert (report.inside.k, report.inside.n) == (1, 40)
    assert (report.inside_informative.k, report.inside_informative.n) == (1, 5)
    assert report.inside_informative.upper == pytest.approx(stats.upper_bound(1, 5))
    assert report.inside_informative.upper > 3 * report.inside.upper  # the informative bound is the honest, wider one
    assert report.outside_informative.n == 0
    cell = report.cells[0]
    assert (cell["fail_analytic_informative"].k, cell["fail_analytic_informative"].n) == (1, 5)
    text = report.table()
    assert "Among the draws that fail at r = 0" in text and "1/5 (≤" in text
    assert report.as_dict()["inside_informative"]["n"] == 5
    assert any("contradicts" in p for p in report.problems())


def test_prop7_check_fails_without_an_informative_draw(tmp_path):
    """No draw fails at r = 0: zero failures at the analytic r say nothing about r, and the check says so."""
    report = verify.analyze_prop7(_prop7_results(tmp_path, np.zeros(20, bool), np.zeros(20, bool), np.ones(20, bool)))
    assert report.inside.k == 0 and report.inside_informative.n == 0
    problems = report.problems()
    assert len(problems) == 1 and "says nothing about r" in problems[0]
    assert "FAILED" in report.table() and "none fails at r = 0" in report.table()
    ok = verify.analyze_prop7(_prop7_results(tmp_path, np.arange(20) < 4, np.zeros(20, bool), np.ones(20, bool)))
    assert ok.problems() == [] and "Check: passed." in ok.table()
