"""experiments/mjx_certify_restriction.py's pure parts: input checks, the LIP-to-MJX gap, the summary (no MJX compile).

The MJX rollouts themselves are exercised by tests/test_tune_physics.py (opt-in, ISMPC_MJX_SMOKE=1)."""

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import mjx_certify_restriction as mcr  # noqa: E402

from ismpc_jax import stats, tune  # noqa: E402


def lip_record(**changes):
    """A result.json of `ismpc tune --target-failure 0.05` (the layout report.result_record writes), certified."""
    rnd = {"index": 1, "theta": [0.01125], "r": 0.01125, "first_draw": 32, "draws": 200, "failures": 0,
           "upper": stats.upper_bound(0, 200, tune.per_round_confidence(0.95, 3)),
           "confidence": tune.per_round_confidence(0.95, 3), "certified": True, "seconds": 1.0, "rate": 0.0,
           "key_indices": [32, 232]}
    rec = {"verdict": "certified", "params": ["robust.restriction_slope"],
           "tuned": {"theta": [0.01125], "r": 0.01125, "step": 7}, "certified": {"theta": [0.01125], "r": 0.01125},
           "target_failure": 0.05, "confidence": 0.95, "upper_bound": rnd["upper"],
           "certification": {"verdict": "certified", "target_failure": 0.05, "confidence": 0.95, "rounds_max": 3,
                             "seed": 0, "rounds": [rnd]}}
    rec.update(changes)
    return rec


@pytest.fixture
def lip_path(tmp_path):
    path = tmp_path / "result.json"
    path.write_text(json.dumps(lip_record()))
    return path


def test_the_committed_lip_result_loads_and_is_certified():
    lip = mcr.load_lip_result(mcr.LIP_RESULT)
    assert lip["verdict"] == "certified" and 0 < lip["certified"]["r"] < 0.025
    bound = mcr.lip_bound(lip)
    assert bound["upper_bound"] <= bound["target_failure"] and bound["r"] == pytest.approx(lip["certified"]["r"])


def test_missing_or_foreign_result_is_a_clear_error(tmp_path, lip_path):
    with pytest.raises(mcr.CertifyError, match="does not exist.*ismpc tune"):
        mcr.load_lip_result(tmp_path / "nowhere" / "result.json")
    bad = tmp_path / "summary.json"
    bad.write_text(json.dumps({"tuned_r": 0.01}))
    with pytest.raises(mcr.CertifyError, match="lacks verdict.*--target-failure"):
        mcr.load_lip_result(bad)
    bad.write_text(json.dumps(lip_record(verdict="not certified")))
    with pytest.raises(mcr.CertifyError, match="only an r certified on the LIP"):
        mcr.load_lip_result(bad)
    bad.write_text(json.dumps(lip_record(params=["robust.restriction_slope", "robust.observer_poles"])))
    with pytest.raises(mcr.CertifyError, match="observer_poles.*do not act"):
        mcr.load_lip_result(bad)
    assert mcr.load_lip_result(lip_path)["certified"]["r"] == 0.01125


def test_target_and_confidence_must_be_the_lip_certificates(lip_path):
    lip = mcr.load_lip_result(lip_path)
    assert mcr.check_arguments(lip, None, None, 200, 3) == (0.05, 0.95)
    assert mcr.check_arguments(lip, 0.05, 0.95, 200, 3) == (0.05, 0.95)
    with pytest.raises(mcr.CertifyError, match=r"--target-failure 0.01 differs from the LIP certificate's ε = 0.05"):
        mcr.check_arguments(lip, 0.01, None, 200, 3)
    with pytest.raises(mcr.CertifyError, match=r"--confidence 0.99 differs"):
        mcr.check_arguments(lip, None, 0.99, 200, 3)
    with pytest.raises(mcr.CertifyError, match="--rounds 0"):
        mcr.check_arguments(lip, None, None, 200, 0)


def test_too_few_draws_says_how_many_are_needed(lip_path):
    lip = mcr.load_lip_result(lip_path)
    # 0.05 at 0.95 over 3 rounds: each round at 1 − 0.05/3, n >= ln(0.05/3)/ln(0.95) = 79.8
    need = mcr.needed_draws(0.05, 0.95, 3)
    assert need == 80 == math.ceil(math.log(0.05 / 3) / math.log(0.95))
    assert stats.upper_bound(0, need, 1 - 0.05 / 3) <= 0.05 < stats.upper_bound(0, need - 1, 1 - 0.05 / 3)
    with pytest.raises(mcr.CertifyError, match=r"--draws 79: too few.*needs --draws >= 80"):
        mcr.check_arguments(lip, None, None, 79, 3)
    assert mcr.check_arguments(lip, None, None, 80, 3) == (0.05, 0.95)
    assert mcr.check_arguments(lip, None, None, 2, 1, reduced=True) == (0.05, 0.95)  # allowed, labelled
    assert mcr.needed_draws(0.05, 0.95, 1) == 59


def test_gap_is_the_difference_of_rates_with_a_covering_interval():
    g = mcr.gap(0, 200, 30, 200)
    assert g["difference"] == pytest.approx(0.15)
    assert g["lip"]["ci"] == pytest.approx(list(stats.clopper_pearson(0, 200)))
    assert g["mjx"]["ci"] == pytest.approx(list(stats.clopper_pearson(30, 200)))
    lo, hi = g["difference_ci"]
    m = stats.clopper_pearson(30, 200, 0.975)
    l_ = stats.clopper_pearson(0, 200, 0.975)
    assert (lo, hi) == pytest.approx((m[0] - l_[1], m[1] - l_[0]))
    assert 0 < lo < 0.15 < hi  # the gap is significant here
    same = mcr.gap(3, 100, 3, 100)
    assert same["difference"] == 0 and same["difference_ci"][0] < 0 < same["difference_ci"][1]


def test_draw_table_matches_outcomes_by_key_and_reports_why():
    import numpy as np

    keys = np.asarray(tune.indexed_keys(0, 5, 3))
    padded = np.concatenate([keys, keys[:1]])  # count_failures pads the last chunk with the first key
    log = [{"theta": np.array([0.01]), "keys": padded,
            "survived": np.array([True, False, False, True]), "fallen": np.array([False, True, False, False]),
            "fall_time": np.array([-1.0, 3.1, -1.0, -1.0]), "mpc_failed": np.array([False, True, True, False]),
            "mpc_failed_time": np.array([-1.0, 2.9, 4.0, -1.0]), "force": np.array([1.0, 3.5, 2.0, 1.0]),
            "azimuth": np.array([0.0, math.pi / 2, math.pi, 0.0]), "start": np.array([2.1, 2.5, 2.9, 2.1])}]
    (rows,) = mcr.draw_table(log, [keys])
    assert [r["outcome"] for r in rows] == ["survived", "fell at 3.10 s, MPC failed at 2.90 s", "MPC failed at 4.00 s"]
    why = mcr.failure_reasons(rows)
    assert why == {"failures": 2, "fell": 1, "mpc_failed": 2, "mpc_failed_first": 2,
                   "failing_draws": [{"draw": 1, "force": 3.5, "azimuth_deg": 90.0, "start": 2.5,
                                      "outcome": "fell at 3.10 s, MPC failed at 2.90 s"},
                                     {"draw": 2, "force": 2.0, "azimuth_deg": 180.0, "start": 2.9,
                                      "outcome": "MPC failed at 4.00 s"}]}
    assert mcr.verdict_line(False, True, 80, 2).startswith("NOT CERTIFIED IN MJX (REDUCED: 2 draws")
    assert mcr.verdict_line(False, False, 80, 200) == "NOT CERTIFIED IN MJX"
    assert mcr.verdict_line(True, False, 80, 200) == "CERTIFIED IN MJX"


def test_bad_arguments_exit_2_before_anything_runs(tmp_path, lip_path, capsys):
    assert mcr.main([str(tmp_path / "missing.json"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert mcr.main([str(lip_path), "--target-failure", "0.01", "--out", str(tmp_path)]) == 2
    assert "differs from the LIP certificate" in capsys.readouterr().err
    assert mcr.main([str(lip_path), "--draws", "4", "--out", str(tmp_path)]) == 2
    assert "needs --draws >= 80" in capsys.readouterr().err
    assert mcr.main([str(lip_path), "--start", "5", "7", "--out", str(tmp_path)]) == 2
    assert "push must begin inside the walk" in capsys.readouterr().err
    assert not (tmp_path / mcr.NAME).exists()


def test_record_and_summary_report_both_bounds_the_gap_and_the_failing_draws(tmp_path, lip_path):
    """build_record on a made-up two-round MJX certificate: the gap is round 1's against the LIP's last round."""
    import argparse

    lip = mcr.load_lip_result(lip_path)
    level = tune.per_round_confidence(0.95, 3)
    rounds = tuple(tune.Round(j + 1, (r,), r, 2**30 + 100 * j, 100, k, stats.upper_bound(k, 100, level), level,
                              stats.upper_bound(k, 100, level) <= 0.05, 1.0)
                   for j, (r, k) in enumerate([(0.01125, 12), (0.0140625, 0)]))
    cert = tune.Certificate(0.05, 0.95, 3, rounds, 0)
    row = {"draw": 7, "force": 3.6, "azimuth_deg": 270.0, "start": 2.2, "survived": False, "fallen": False,
           "mpc_failed": True, "mpc_failed_time": 3.4, "fall_time": -1.0, "outcome": "MPC failed at 3.40 s"}
    ok = dict(row, draw=0, survived=True, mpc_failed=False, outcome="survived")
    tables = [[ok] * 88 + [row] * 12, [ok] * 100]
    args = argparse.Namespace(lip_result=lip_path, config=mcr.CONFIG, reduced=False)
    family = {"force_max": 3.77, "force_scale": 1.178, "mass": 5.3, "start": [2.0, 3.0], "ramp": 0.5, "told": 0.9}
    rec = mcr.build_record(lip, cert, tables, args=args, params=("robust.restriction_slope",), seed=0, family=family,
                           setting={"r": {"value": "0.01125", "reference": "0.071", "note": ""}}, margin=(1.25, 0.0025),
                           device="cpu", wall=1.0, command="python experiments/mjx_certify_restriction.py")
    assert rec["mjx"]["verdict"] == "certified" and rec["mjx"]["r"] == 0.0140625
    assert rec["mjx"]["headline"] == "CERTIFIED IN MJX" and rec["mjx"]["needed_draws"] == 80
    assert rec["gap"]["difference"] == pytest.approx(0.12) and rec["gap"]["lip"]["failures"] == 0
    assert rec["mjx"]["rounds"][0]["reasons"]["failures"] == 12 and rec["mjx"]["rounds"][0]["reasons"]["fell"] == 0
    assert rec["family"]["unknown_max"] == pytest.approx(0.1 * 3.77 / 5.3)
    text = mcr.summary_markdown(rec)
    assert "| MJX round 1 (Fig. 7.4 family) | 0.01125 | 100 | 12 | 0.1200" in text
    assert "**MJX verdict: CERTIFIED IN MJX**" in text and "p̂_MJX − p̂_LIP = +0.1200" in text
    assert "| 7 | 3.60 | 270 | 2.20 | MPC failed at 3.40 s |" in text and "REDUCED" not in text
    json.dumps(rec)  # writable as result.json


def test_persistent_push_draws_are_fig_7_4_forces_from_a_random_onset():
    """physics.push_draws(persistent=True): a constant force of |F| ≤ F_max at a uniform azimuth from an onset in the
    range, the pulse off; the same keys give the same pushes as the pulse form (no MJX compile: options only)."""
    import numpy as np

    pytest.importorskip("mujoco")
    from ismpc_jax.sim import options
    from ismpc_jax.tune import physics

    _, opts = options.load(mcr.CONFIG)
    keys = tune.indexed_keys(0, mcr.FIRST_DRAW, 64)
    held = physics.push_draws(opts, keys, 3.77, 2.0, 3.0, persistent=True)
    pulse = physics.push_draws(opts, keys, 3.77, 2.0, 3.0)
    f = np.asarray(held.force_constant)
    assert f.shape == (64, 2) and np.all(np.asarray(held.push_force) == 0)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), np.asarray(pulse.push_force), rtol=1e-6)
    np.testing.assert_allclose(np.mod(np.arctan2(f[:, 1], f[:, 0]), 2 * np.pi), np.asarray(pulse.push_direction),
                               rtol=1e-5, atol=1e-6)
    onset = np.asarray(held.force_onset)
    assert np.all((onset >= 2.0) & (onset <= 3.0)) and np.allclose(onset, np.asarray(pulse.push_start))
    assert np.linalg.norm(f, axis=1).max() <= 3.77 and np.linalg.norm(f, axis=1).max() > 3.0


def test_a_round_whose_lower_bound_exceeds_eps_refutes_it_at_any_size():
    """2/2 failures: the one-sided lower bound at 95 % is 0.05^(1/2) = 0.224 > ε = 0.05; 0/2 and 1/200 refute nothing."""
    assert mcr.exceeds(2, 2, 0.95, 0.05) == pytest.approx(0.05 ** 0.5)
    assert mcr.exceeds(0, 2, 0.95, 0.05) is None and mcr.exceeds(1, 200, 0.95, 0.05) is None
    assert mcr.exceeds(30, 200, 1 - 0.05 / 3, 0.05) == pytest.approx(stats.clopper_pearson(30, 200, 1 - 0.05 / 3,
                                                                                            "lower")[0])


def test_summary_from_rewrites_the_committed_reduced_summaries(tmp_path):
    """--summary-from on the committed reduced runs' result.json: the tables, the REDUCED label, the refutation."""
    import shutil

    for name, refuted in (("reduced_cpu", False), ("reduced_cpu_6s", True)):
        src = ROOT / "experiments" / "results" / "mjx_certify_restriction" / f"{name}.json"
        shutil.copy(src, tmp_path / "result.json")
        assert mcr.main(["--summary-from", str(tmp_path / "result.json")]) == 1  # not certified
        text = (tmp_path / "summary.md").read_text()
        assert "(REDUCED)" in text and "NOT CERTIFIED IN MJX (REDUCED" in text
        assert ("refutes ε" in text) is refuted
