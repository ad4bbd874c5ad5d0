"""`ismpc verify` at reduced size: Prop. 4 agreement away from the boundary, no failure above (5.48)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ismpc_jax import config, feasibility, footsteps, ismpc, lip, sweep, verify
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
