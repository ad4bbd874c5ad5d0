"""The verdicts of experiments/fig9_2_two_mass.py and fig9_3_mass_fraction.py on the full-size numbers (no rollout)."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import fig9_2_two_mass as fig2  # noqa: E402
import fig9_3_mass_fraction as fig3  # noqa: E402


def _run(zmp_ss, model_ss):
    return {"zmp_error_ss_rms": zmp_ss, "model_error_ss_rms": model_ss}


def test_fig9_2_an_error_that_grows_is_a_rise_and_not_confirmed():
    # experiments/results/fig9_2_two_mass_full.md: 11.66 -> 16.02 mm, model error 11.58 -> 15.87 mm
    ok, why = fig2.verdict(_run(0.01166, 0.01158), _run(0.01602, 0.01587))
    assert not ok
    assert "a 37.4 % rise" in why and "a 37.0 % rise" in why and "-37" not in why


def test_fig9_2_the_thesis_reduction_is_confirmed_and_worded_as_one():
    ok, why = fig2.verdict(_run(0.010, 0.010), _run(0.0065, 0.007))
    assert ok and "a 35.0 % reduction" in why and "a 30.0 % reduction" in why
    assert not fig2.verdict(_run(0.010, 0.010), _run(0.0076, 0.007))[0]  # 24 %: beyond 35 ± 10 points


def test_fig9_3_the_best_fraction_is_judged_against_the_thesis_and_reported_against_the_leg():
    # experiments/results/fig9_3_mass_fraction_full.md: least single-support error at 10 %, the leg 22.5 %
    fractions = [round(0.05 * i, 2) for i in range(10)]
    errors = 1e-3 * np.array([11.22, 9.79, 8.77, 9.07, 10.66, 13.00, 15.79, 18.65, 21.30, 24.09])
    ok, why, best = fig3.verdict(fractions, errors, 0.2245)
    assert (ok, best) == (False, 0.1) and "8.77 mm at 10 %" in why
    assert "thesis's best fit 30 % (within 5 points: no)" in why and "22.4 % of its mass (within 5 points: no)" in why
    ok, why, best = fig3.verdict(fractions, np.roll(errors, 2), 0.2245)  # best at 20 %: near the leg, not the thesis
    assert (ok, best) == (False, 0.2) and "22.4 % of its mass (within 5 points: yes)" in why
    ok, _, best = fig3.verdict(fractions, np.roll(errors, 4), 0.2245)  # best at 30 %
    assert (ok, best) == (True, 0.3)
    assert fig3.verdict(fractions, errors[::-1], 0.2245)[0] is True  # best at 35 %: within one step of 30 %
