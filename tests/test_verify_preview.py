"""Study 2 of `ismpc verify` at reduced size: footstep sequences and their tail bound, no failure above (5.48),
and a check that fails when nothing fails below the bound."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, feasibility, footsteps, ismpc, lip, sweep, verify
from ismpc_jax.sweep import FamilyBatch, SweepError, materialize
from ismpc_jax.timeline import timeline

PREVIEW = verify.DEFAULT_SPECS["preview"]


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
    assert report.onset < 0  # failures begin below the bound
    # and there are some: horizons shorter than (5.48) do fail, so the check is not vacuous
    assert report.below.k == int((failed & (margin < 0)).sum()) > 0 and report.problems() == []
    for name in ("report.md", "report.json", "preview.png"):
        assert (tmp_path / "preview" / name).exists()


def _preview_results(tmp_path, margin, failed_step):
    """Synthetic results of the closed-loop task with the footseq family's T_p − T_p,min (no groups)."""
    n = len(margin)
    manifest = {"name": "synthetic", "groups": [], "axes": []}
    outcome = {"failed_step": np.asarray(failed_step), "xu_margin_at_failure": np.full(n, -1e-3)}
    derived = {"footseq.tp_margin": np.asarray(margin, float)}
    return sweep.Results(tmp_path, manifest, np.arange(n), np.zeros(n, np.int32), {}, derived, outcome, [])


def test_the_preview_check_fails_when_nothing_fails_below_the_bound(tmp_path):
    """Without failures below T_p,min the check would pass for any bound: it must fail, and say why."""
    margin = np.linspace(-0.5, 0.5, 20)
    vacuous = verify.analyze_preview(_preview_results(tmp_path, margin, np.full(20, -1)))
    assert vacuous.below.n == 10 and vacuous.below.k == 0 and vacuous.above.k == 0
    problems = vacuous.problems()
    assert len(problems) == 1 and "vacuous" in problems[0] and "T_p < T_p,min" in problems[0]
    assert "Check: FAILED" in vacuous.table() and vacuous.as_dict()["problems"] == problems
    # failures below the bound only: the check passes
    fails = np.where(margin < -0.2, 7, -1)
    ok = verify.analyze_preview(_preview_results(tmp_path, margin, fails))
    assert ok.below.k == int((margin < -0.2).sum()) > 0 and ok.problems() == [] and "Check: passed." in ok.table()
    # a failure above the bound contradicts Prop. 5
    fails[-1] = 7
    bad = verify.analyze_preview(_preview_results(tmp_path, margin, fails))
    assert bad.above.k == 1 and any("contradicts Prop. 5" in p for p in bad.problems())
    # nothing sampled below the bound at all: the check cannot show the bound is needed
    none_below = verify.analyze_preview(_preview_results(tmp_path, np.linspace(0.1, 0.5, 5), np.full(5, -1)))
    assert none_below.below.n == 0 and "no run has T_p < T_p,min" in none_below.problems()[0]
