"""Fig. 7.4 in MJX: a lateral push from t = 2.5 s while walking; nominal IS-MPC against the restricted one.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model). The thesis's 3.2 N along +y (w = 0.71
m/s² on its 4.5 kg NAO) becomes 3.2 × 5.3 / 4.5 = 3.77 N through the whole-body CoM of the 5.3 kg model, the same
w. As at the LIP level (experiments/fig7_4_push.py, docs/deviations.md#fig-7-4-push) the push rises over 0.5 s and
the MPC is told 90 % of it (|w − w_m| ≤ 0.071 ≤ Δ_max = 0.08 m/s²). Runs (one compiled program, the ``known`` one
of mjx_fig7_common.py, each at feedback gain 0.1 and 0):

- nominal: the told w compensated, no restriction (r = 0);
- robust: the thesis's r = 0.071 m/s, "given by Proposition 7" ((7.11) with 𝒯_max gives it), saturated at d/2
  (the linear R(t) = r t clipped where the box closes; (7.7) allows r ≤ d/(2T_c) = 0.025 m/s only);
- robust_77: r = 0.025 m/s, the largest (7.7) allows.

Verdict (exit 1 otherwise), at feedback gain 0.1: nominal loses balance or its MPC, robust survives (the thesis's
outcome); robust_77 and the open-loop runs are reported beside it.

    python experiments/mjx_fig7_4_push.py [--out results] [--duration 6]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_4_push"
PREFIX = "push_"  # of its run names
FORCE = 3.2  # [N] the thesis's, on its 4.5 kg NAO
ONSET, RAMP = 2.5, 0.5  # [s]
TOLD = 0.9  # share of w the MPC is told
DMAX = 0.08  # [m/s²]
R_THESIS = 0.071  # [m/s]


def max_slope() -> float:
    """r of (7.7), d/(2 T_c) [m/s], at the config's d and T_c."""
    from ismpc_jax.sim import options

    cfg, _ = options.load(common.CONFIG)
    return cfg.robot.zmp_box_y / (2 * cfg.mpc.control_horizon)


def prop7_slope() -> float:
    """r of (7.11) with the tail bound (7.19) at Δ_max = 0.08 and v_z^max = 0.5 m/s (the LIP config's), [m/s]."""
    from ismpc_jax import config, lip, robust
    from ismpc_jax.sim import options

    cfg, _ = options.load(common.CONFIG)
    cfg = config.override(cfg, {"robust.slope_rule": "prop7", "robust.disturbance_range": DMAX,
                                "robust.tail_velocity_max": 0.5})
    return float(robust.restriction_slope(cfg, lip.eta(cfg.robot.com_height, cfg.robot.gravity)))


def instances(scale: float, onset: float = ONSET) -> list[common.Instance]:
    force = dict(force_constant=[0.0, FORCE * scale], force_onset=onset, force_ramp=RAMP)
    return common.with_feedback([
        common.known("push_nominal", 0.0, TOLD, dmax=DMAX, **force),
        common.known("push_robust", R_THESIS, TOLD, dmax=DMAX, **force),
        common.known("push_robust_77", max_slope(), TOLD, dmax=DMAX, **force),
    ])


def verdict(runs) -> list[str]:
    v = common.VERDICT
    return common.judge(runs, [f"push_nominal/{v}"], [f"push_robust/{v}"])


def write(runs, walls, out, start, note: str = "") -> tuple[list[str], str]:
    """The figure's table, verdict, files and plot under out (``note`` heads the text); (failures, text)."""
    failures = verdict(runs)
    scale = common.force_scale()
    r77, r711 = max_slope(), prop7_slope()
    rows = {}
    for fb, g in common.FEEDBACK.items():
        rows[f"push_nominal/{fb}"] = f"r = 0 (no restriction), feedback gain {g:g}"
        rows[f"push_robust/{fb}"] = f"r = {R_THESIS} (thesis), saturated at d/2, gain {g:g}"
        rows[f"push_robust_77/{fb}"] = f"r = {r77:.3f} ((7.7)'s largest), gain {g:g}"
    mass = common.model_mass()
    header = [f"Push {FORCE} N (thesis, 4.5 kg) → {FORCE * scale:.2f} N (MJX model {mass:.2f} kg: w = "
              f"{FORCE / common.THESIS_MASS:.3f} m/s², as thesis) along +y through the CoM from {ONSET} s, rising over "
              f"{RAMP} s; the MPC is told {TOLD:.0%} of w; Δ_max = {DMAX} (thesis). r: thesis 0.071, (7.11) with 𝒯_max "
              f"{r711:.4f}, (7.7) allows ≤ {r77:.4f} m/s. z̄_c 0.33, d 0.05, δ 0.05 every 0.01 s, T_c 1, T_p 2 (thesis)."]
    text = common.report(NAME, "Fig. 7.4 in MJX: lateral push", runs, rows, header, walls, failures, out, start, note)
    common.save(out, NAME, runs, text)
    names = [f"push_{n}/{fb}" for fb in common.FEEDBACK for n in ("nominal", "robust")]
    common.plot(out / f"{NAME}.png", runs, names, 1, "Fig. 7.4 (MJX): lateral push", mass)
    return failures, text


def main(argv=None) -> None:
    common.figure_main(__doc__, NAME, lambda: instances(common.force_scale()), write, argv)


if __name__ == "__main__":
    main()
