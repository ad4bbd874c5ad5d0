"""Fig. 7.7 in MJX: an unknown force F = 2 + 3.8 sin(0.45πt) N on x and y; nominal IS-MPC against the observer-based one.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model), 10 s as the LIP-level run. The thesis's
force (on its 4.5 kg NAO) is scaled by 5.3 / 4.5 for the 5.3 kg model (the same w = F/m), acts through the
whole-body CoM and fades in over 1 s from t = 1 s (docs/deviations.md#fade-in). Runs as in
mjx_fig7_6_observer_constant.py: nominal (the ``known`` program told w = 0, r = 0) and observer (no restriction),
each at feedback gain 0.1 and 0.

Verdict (exit 1 otherwise), at feedback gain 0.1: nominal loses balance or its MPC, observer survives.

    python experiments/mjx_fig7_7_observer_varying.py [--out results] [--duration 10]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_7_observer_varying"
PREFIX = "varying_"  # of its run names
BIAS, AMPLITUDE, FREQUENCY = 2.0, 3.8, 0.45 * math.pi  # [N], [N], [rad/s] the thesis's, on x and y
ONSET, RAMP = 1.0, 1.0  # [s]
DURATION = 10.0  # [s]


def instances(scale: float, onset: float = ONSET) -> list[common.Instance]:
    force = dict(force_constant=[BIAS * scale] * 2, force_amplitude=[AMPLITUDE * scale] * 2, force_frequency=FREQUENCY,
                 force_onset=onset, force_ramp=RAMP)
    return common.with_feedback([common.known("varying_nominal", 0.0, **force), common.observer("varying_observer", **force)])


def verdict(runs) -> list[str]:
    v = common.VERDICT
    return common.judge(runs, [f"varying_nominal/{v}"], [f"varying_observer/{v}"])


def write(runs, walls, out, start, note: str = "") -> tuple[list[str], str]:
    """The figure's table, verdict, files and plot under out (``note`` heads the text); (failures, text)."""
    failures = verdict(runs)
    scale = common.force_scale()
    rows = {}
    for fb, g in common.FEEDBACK.items():
        rows[f"varying_nominal/{fb}"] = f"nominal, feedback gain {g:g}"
        rows[f"varying_observer/{fb}"] = f"observer (poles −20 … −24), no restriction, gain {g:g}"
    header = [f"Force {BIAS} + {AMPLITUDE} sin(0.45πt) N (thesis, 4.5 kg) → ×{scale:.3f} (MJX model "
              f"{common.model_mass():.2f} kg, the same w) on x and y through the CoM, fading in over {RAMP} s from {ONSET} s. "
              "z̄_c 0.33, d 0.05, δ 0.05 every 0.01 s, T_c 1, T_p 2 (thesis)."]
    text = common.report(NAME, "Fig. 7.7 in MJX: unknown varying force, observer", runs, rows, header, walls, failures,
                         out, start, note)
    common.save(out, NAME, runs, text)
    names = [f"varying_{n}/{fb}" for fb in common.FEEDBACK for n in ("nominal", "observer")]
    common.plot(out / f"{NAME}.png", runs, names, 1, "Fig. 7.7 (MJX): unknown varying force (y shown)", common.model_mass())
    return failures, text


def main(argv=None) -> None:
    common.figure_main(__doc__, NAME, lambda: instances(common.force_scale()), write, argv, duration=DURATION)


if __name__ == "__main__":
    main()
