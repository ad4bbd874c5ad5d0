"""`ismpc verify` at reduced size: Prop. 4 agreement off the boundary, no failure above (5.48), Prop. 7 / Corollary 1."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, disturbances, feasibility, footsteps, ismpc, lip, robust, sweep, verify
from ismpc_jax.sweep_spec import FamilyBatch, SweepError, materialize
from ismpc_jax.timeline import timeline

PREVIEW = verify.DEFAULT_SPECS["preview"]
REGIONS = verify.DEFAULT_SPECS["regions"]


def _footseq_batch(spec, n=4):
    group = spec.groups()[0]
    fam = verify.FOOTSEQ
    params = {k: np.full(n, float(spec.family_settings["footseq"].get(k, v))) for k, v in fam.params.items()}
    settings = {"count": spec.family_settings["footseq"]["count"]}
    return group, fam.apply(FamilyBatch(group.cfg, params, settings, spec.seed, np.arange(n)))


def test_footseq_sequences_and_their_tail_velocity_bound_match_the_timeline():
    spec = verify.load_spec_with(PREVIEW, {'axes."mpc.preview_horizon".values': [1.2], "config.simulation.duration": 3.0})
    group, out = _footseq_batch(spec, n=3)
    x, y = out.changes["footsteps.x"], out.changes["footsteps.y"]
    assert x.shape == y.shape == (3, 14)
    np.testing.assert_array_equal(x[:, :2], 0.0)
    np.testing.assert_allclose(y[:, 0], -y[:, 1])  # symmetric initial stance; entry 1 (right) supports first
    assert np.all(y[:, 1::2] < 0) and np.all(y[:, 0::2] > 0)
    steps = np.diff(x, axis=1)[:, 1:]
    assert np.all(np.abs(steps) <= 0.2) and np.all(np.abs(np.diff(y, axis=1)) >= 0.12 - 1e-12)
    # the bound is the largest velocity of the tail's midpoint at the end of the preview horizon over the run
    cfg = config.override(group.cfg, {"footsteps.x": x[0].tolist(), "footsteps.y": y[0].tolist()})
    model, state = ismpc.prepare(cfg), ismpc.initial_state(cfg)
    plan_fn = jax.jit(lambda g, t: footsteps.plan(cfg, g, t, given=model.given))
    adv = jax.jit(footsteps.advance)
    delta, P, period = cfg.mpc.sampling_time, cfg.mpc.preview_samples, cfg.mpc.period
    gait, t, worst = state.gait, 0.0, np.zeros(2)
    for _ in range(ismpc.steps_in(cfg)):
        plan = plan_fn(gait, jnp.asarray(t))
        tl = timeline(plan, t, delta, P)
        worst = np.maximum(worst, np.abs(np.asarray(tl.center[P] - tl.center[P - 1])) / delta)
        gait, t = adv(gait, plan, jnp.asarray(t + period)), t + period
    np.testing.assert_allclose([out.derived["v_x"][0], out.derived["v_y"][0]], worst, rtol=1e-9)
    eta = lip.eta(0.78)
    expect = max(float(feasibility.min_preview_horizon(eta, 0.8, 0.04, v)) for v in worst)
    assert out.derived["tp_min"][0] == pytest.approx(expect, rel=1e-12)
    assert out.derived["tp_margin"][0] == pytest.approx(1.2 - expect, rel=1e-12)


def test_footseq_needs_given_fixed_footsteps():
    spec = sweep.loads_spec('[sweep]\nbase = "nao"\nplugins = ["ismpc_jax.verify"]\n[family.footseq]\ncount = 6\n')
    with pytest.raises(SweepError, match="footseq: needs footsteps.mode = 'given'"):
        materialize(spec, spec.groups()[0], np.arange(1))
    with pytest.raises(SweepError, match=r"\[family.footseq\]: unknown key 'cout' \(did you mean 'count'\?\)"):
        sweep.loads_spec('[sweep]\nbase = "nao"\nplugins = ["ismpc_jax.verify"]\n[family.footseq]\ncout = 6\n')


def test_regions_agree_with_the_qp_except_at_the_boundary(tmp_path):
    spec = verify.load_spec_with(REGIONS, verify.QUICK["regions"])
    report, results = verify.regions(spec, tmp_path / "regions", progress=False)
    o = results.outcome
    dist, agree = o["distance"], o["agree"]
    assert results.index.size == 96 and np.all(o["box_angle_max"] == 0)  # Assumption 4 holds
    eps = 1e-7  # the quick check's solver tolerance
    decided = o["decided"]
    # a wrong decision (solved outside / certified infeasible inside) only within the tolerance of the boundary;
    # a QP left undecided by the iteration cap only close to it
    assert np.all(np.abs(dist[decided & ~agree]) < eps), np.sort(np.abs(dist[decided & ~agree]))
    assert np.all(np.abs(dist[~decided]) < 1000 * eps), np.sort(np.abs(dist[~decided]))
    far = np.abs(dist) >= 1000 * eps
    assert far.sum() > 40 and np.all(agree[far])
    assert report.far.k == report.far.n > 40 and report.wrong_ratio < 1.0
    assert report.overall.value > 0.7
    assert {b["label"] for b in report.bands}  # distance bands reported
    for name in ("report.md", "report.json", "regions.png"):
        assert (tmp_path / "regions" / name).exists()
    assert "Prop. 4" in (tmp_path / "regions" / "report.md").read_text()


def test_no_recursive_feasibility_failure_above_the_5_48_bound(tmp_path):
    spec = verify.load_spec_with(PREVIEW, verify.QUICK["preview"])
    report, results = verify.preview(spec, tmp_path / "preview", progress=False)
    margin = results.derived["footseq.tp_margin"]
    failed = results.outcome["failed_step"] > 0
    assert (margin >= 0).sum() >= 10 and (margin < 0).sum() >= 10  # both sides of the bound are sampled
    assert not np.any(failed & (margin >= 0))
    assert report.above.k == 0 and report.above.n == int((margin >= 0).sum())
    assert 0 < report.above.upper < 0.3  # one-sided 95 % upper bound on the failure rate above the bound
    assert report.initial_failures == 0
    assert report.onset != report.onset or report.onset < 0  # failures, if any, begin below the bound
    for name in ("report.md", "report.json", "preview.png"):
        assert (tmp_path / "preview" / name).exists()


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
