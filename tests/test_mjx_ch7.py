"""Ch. 7's MJX figures (experiments/mjx_fig7_*.py) at reduced size: one compiled run per program, shared by the checks.

The figures' own instances (thesis forces scaled to the 5.3 kg model, thesis r values, feedback gain 0.1) with the
walk shortened to 2.5 s and the push and forces from 0.5 s (experiments/mjx_fig7_all.py --reduced): the ``known``
program (the nominal and restricted runs of Figs 7.4, 7.5, the nominal runs of 7.6, 7.7) and the ``observer``
program, each compiled once for the four figures.
"""

import os
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from ismpc_jax.config import ConfigError
from ismpc_jax.sim import options

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import mjx_fig7_4_push as fig4  # noqa: E402
import mjx_fig7_5_slope as fig5  # noqa: E402
import mjx_fig7_6_observer_constant as fig6  # noqa: E402
import mjx_fig7_7_observer_varying as fig7  # noqa: E402
import mjx_fig7_all as everything  # noqa: E402
import mjx_fig7_common as common  # noqa: E402


# The fixture compiles two MJX programs and runs 16 rollouts: 432 s of one CI worker (fresh clone, 2 cores,
# 2026-12-21), a third of the whole suite's budget. Opt-in, as tests/test_tune_physics.py: ISMPC_MJX_FIGURES=1.
figures = pytest.mark.skipif(not os.environ.get("ISMPC_MJX_FIGURES"),
                             reason="Ch. 7 MJX figures at reduced size (two MJX compiles, ~7 min): set ISMPC_MJX_FIGURES=1")


@pytest.fixture(scope="module")
def runs():
    jax.config.update("jax_enable_x64", True)
    out, walls = common.run(everything.instances(reduced=True), duration=everything.REDUCED_DURATION)
    assert set(walls) == {"known", "observer"}  # two compiled programs for the four figures
    return out


def test_the_mjx_known_scheme_refuses_a_midrange_it_cannot_form():
    cfg, opts = options.load(common.CONFIG)
    with pytest.raises(ConfigError, match="midrange"):
        options.override(cfg, opts, {"robust.compensation": "known", "disturbance.seen": "midrange"})


def _failed_at(d):
    return float(d["mpc_failed_time"]) if bool(d["mpc_failed"]) else None


# The reduced runs do not reproduce the thesis (experiments/results/mjx_ch7/summary.md); each test asserts the
# documented measured outcome, so that a change that reproduces a figure (or breaks one further) shows here.
@figures
def test_fig7_4_push_both_schemes_lose_the_mpc_the_restricted_one_later(runs):
    v = common.VERDICT
    nominal, robust = runs[f"push_nominal/{v}"], runs[f"push_robust/{v}"]
    assert not bool(nominal["fallen"]) and not bool(robust["fallen"])
    # nominal: within 0.5 s of the push's onset; the restriction (r = 0.071) holds 1.3 s longer, then fails too
    assert _failed_at(nominal) is not None and _failed_at(nominal) < everything.REDUCED_ONSET + 0.7
    assert _failed_at(robust) is not None and _failed_at(robust) > _failed_at(nominal) + 0.8
    assert fig4.verdict(runs) == [f"push_robust/{v} {common.outcome(robust)}"]


@figures
def test_fig7_5_slope_nominal_survives_the_reduced_walk(runs):
    v = common.VERDICT
    assert all(common.survived(runs[f"slope_{n}/{v}"]) for n in ("nominal", "robust", "thesis_r"))
    failures = fig5.verdict(runs)
    assert len(failures) == 1 and failures[0].startswith(f"slope_nominal/{v} survived")


@figures
def test_fig7_6_7_the_observer_loses_its_mpc_at_the_first_single_support(runs):
    """Poles −20 … −24 turn the measured CoP's jump at the first single support (0.5 s) into a ŵ the QP cannot take."""
    v = common.VERDICT
    for prefix, fig in (("constant", fig6), ("varying", fig7)):
        d = runs[f"{prefix}_observer/{v}"]
        t = _failed_at(d)
        assert t is not None and 0.5 < t < 0.8, (prefix, t)
        k = int(np.searchsorted(d["record_time"], t))
        # ŵ_x at the failure far above the true w = F/m there (the force is still fading in)
        true_w = abs(float(d["record_force"][k - 1, 0])) / common.model_mass()
        w_hat = abs(float(d["record_compensation"][k - 1, 0]))
        assert w_hat > 3 * true_w and w_hat > 0.2, (prefix, w_hat, true_w)
        assert any(f.startswith(f"{prefix}_observer/{v} MPC failed") for f in fig.verdict(runs))
    # nominal: survives the constant force's 2 s, loses its MPC under the varying one
    assert common.survived(runs[f"constant_nominal/{v}"])
    assert _failed_at(runs[f"varying_nominal/{v}"]) is not None
