"""Fig. 7.6 in MJX: an unknown constant sagittal force while walking; nominal IS-MPC against the observer-based one.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model). The thesis's 3.8 N along +x (on its 4.5 kg
NAO: w = 0.84 m/s²) becomes 3.8 × 5.3 / 4.5 = 4.48 N through the whole-body CoM of the 5.3 kg model, the same w;
it fades in over 1 s from t = 1 s as at the LIP level (docs/deviations.md#fade-in). Runs, each at feedback gain 0.1
and 0:

- nominal: the ``known`` program told w = 0 (gain = bias = 0) with r = 0, which is nominal IS-MPC;
- observer: the ``observer`` program (Sect. 7.5: ŵ from the measured CoM and ZMP in (7.3)), no restriction, the
  poles −20 … −24 1/s of the LIP-level runs (the thesis says "simple pole placement").

Verdict (exit 1 otherwise), at feedback gain 0.1: nominal loses balance or its MPC, observer survives. Also
reported: the observer's mean ŵ over the last 2 s against the true w.

    python experiments/mjx_fig7_6_observer_constant.py [--out results] [--duration 6]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_6_observer_constant"
PREFIX = "constant_"  # of its run names
FORCE = (3.8, 0.0)  # [N] the thesis's, on its 4.5 kg NAO
ONSET, RAMP = 1.0, 1.0  # [s]


def instances(scale: float, onset: float = ONSET) -> list[common.Instance]:
    force = dict(force_constant=[f * scale for f in FORCE], force_onset=onset, force_ramp=RAMP)
    return common.with_feedback([common.known("constant_nominal", 0.0, **force), common.observer("constant_observer", **force)])


def verdict(runs) -> list[str]:
    v = common.VERDICT
    return common.judge(runs, [f"constant_nominal/{v}"], [f"constant_observer/{v}"])


def estimate(d, window: float = 2.0) -> np.ndarray:
    """Mean ŵ (2,) [m/s²] over the last ``window`` seconds before any failure."""
    t = d["record_time"]
    ok = d["record_valid"].astype(bool) & ~d["record_mpc_failed"].astype(bool)
    end = t[ok][-1] if ok.any() else t[-1]
    use = ok & (t >= end - window)
    return d["record_compensation"][use].mean(axis=0) if use.any() else np.full(2, np.nan)


def write(runs, walls, out, start, note: str = "") -> tuple[list[str], str]:
    """The figure's table, verdict, files and plot under out (``note`` heads the text); (failures, text)."""
    failures = verdict(runs)
    scale = common.force_scale()
    rows = {}
    for fb, g in common.FEEDBACK.items():
        rows[f"constant_nominal/{fb}"] = f"nominal, feedback gain {g:g}"
        rows[f"constant_observer/{fb}"] = f"observer (poles −20 … −24), no restriction, gain {g:g}"
    w = np.asarray(FORCE) / common.THESIS_MASS
    header = [f"Force {FORCE[0]} N (thesis, 4.5 kg) → {FORCE[0] * scale:.2f} N (MJX model {common.model_mass():.2f} kg: "
              f"w = {w[0]:.3f} m/s², as thesis) along +x through the CoM, fading in over {RAMP} s from {ONSET} s. "
              "z̄_c 0.33, d 0.05, δ 0.05 every 0.01 s, T_c 1, T_p 2 (thesis)."]
    for fb in common.FEEDBACK:
        if f"constant_observer/{fb}" not in runs:  # a reduced run without the open-loop variants
            continue
        e = estimate(runs[f"constant_observer/{fb}"])
        header.append(f"- constant_observer/{fb}: mean ŵ over its last 2 s = ({e[0]:.3f}, {e[1]:.3f}) m/s², true w = "
                      f"({w[0]:.3f}, {w[1]:.3f})")
    text = common.report(NAME, "Fig. 7.6 in MJX: unknown constant force, observer", runs, rows, header, walls, failures,
                         out, start, note)
    common.save(out, NAME, runs, text)
    names = [f"constant_{n}/{fb}" for fb in common.FEEDBACK for n in ("nominal", "observer")]
    common.plot(out / f"{NAME}.png", runs, names, 0, "Fig. 7.6 (MJX): unknown constant force", common.model_mass())
    return failures, text


def main(argv=None) -> None:
    common.figure_main(__doc__, NAME, lambda: instances(common.force_scale()), write, argv)


if __name__ == "__main__":
    main()
