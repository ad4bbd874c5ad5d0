"""Fig. 7.5 in MJX: walking down a 2.3° ramp known only to lie in 1°–2.6°; nominal IS-MPC against the restricted one.

Config: configs/mjx_nao_ch7.toml (Sect. 7.6 on the MJX NAO-like model). The ramp is gravity tilted by 2.3°, downhill
along +x, over the flat floor (``mjx.slope_mode = "gravity"``: the walk in the ramp's own frame), from t = 0; w =
g sin 2.3° = 0.394 m/s². The MPC is told the fixed mid-range w_m = 0.31 m/s² of the assumed range (Δ_max = 0.14, the
thesis's rounding of disturbances.slope_range(1°, 2.6°)). Runs (the ``known`` program, each at feedback gain 0.1
and 0):

- nominal: w_m compensated, no restriction (r = 0);
- robust: r from Corollary 1, (7.21) = 0.0296 m/s (docs/errata.md#sect-7-6-slope-r), saturated at d/2;
- thesis_r: the thesis's printed r = 0.074 m/s, saturated (the linear R clipped where the box closes).

Verdict (exit 1 otherwise), at feedback gain 0.1: nominal loses balance or its MPC; robust and thesis_r survive.

    python experiments/mjx_fig7_5_slope.py [--out results] [--duration 6]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mjx_fig7_common as common  # noqa: E402

NAME = "mjx_fig7_5_slope"
PREFIX = "slope_"  # of its run names
SLOPE = math.radians(2.3)
ASSUMED = (math.radians(1.0), math.radians(2.6))
W_M, DMAX = 0.31, 0.14  # [m/s²] the thesis's rounding of slope_range(1°, 2.6°)
R_THESIS = 0.074  # [m/s] printed in Sect. 7.6 "from Corollary 1"


def corollary1_slope() -> float:
    """r of (7.21) (constant mid-range) at Δ_max = 0.14, 𝒯_max = 0 [m/s]."""
    from ismpc_jax import lip, robust
    from ismpc_jax.sim import options

    cfg, _ = options.load(common.CONFIG)
    eta = lip.eta(cfg.robot.com_height, cfg.robot.gravity)
    return float(robust.min_restriction_slope(eta, cfg.mpc.sampling_time, cfg.mpc.control_horizon, DMAX, 0.0, True))


def instances() -> list[common.Instance]:
    slope = dict(slope=SLOPE, slope_direction=0.0)
    told = dict(gain=0.0, bias=(W_M, 0.0), dmax=DMAX)
    return common.with_feedback([
        common.known("slope_nominal", 0.0, **told, **slope),
        common.known("slope_robust", corollary1_slope(), **told, **slope),
        common.known("slope_thesis_r", R_THESIS, **told, **slope),
    ])


def verdict(runs) -> list[str]:
    v = common.VERDICT
    return common.judge(runs, [f"slope_nominal/{v}"], [f"slope_robust/{v}", f"slope_thesis_r/{v}"])


def write(runs, walls, out, start, note: str = "") -> tuple[list[str], str]:
    """The figure's table, verdict, files and plot under out (``note`` heads the text); (failures, text)."""
    failures = verdict(runs)
    from ismpc_jax import disturbances

    wm, dm = (float(x) for x in disturbances.slope_range(*ASSUMED))
    r21 = corollary1_slope()
    rows = {}
    for fb, g in common.FEEDBACK.items():
        rows[f"slope_nominal/{fb}"] = f"r = 0 (no restriction), feedback gain {g:g}"
        rows[f"slope_robust/{fb}"] = f"r = {r21:.4f} ((7.21)), saturated at d/2, gain {g:g}"
        rows[f"slope_thesis_r/{fb}"] = f"r = {R_THESIS} (thesis's printed), saturated, gain {g:g}"
    header = [f"Ramp 2.3° downhill along +x (w = {9.81 * math.sin(SLOPE):.3f} m/s²), assumed 1°–2.6°: w_m = {wm:.3f}, "
              f"Δ_max = {dm:.3f} m/s² (thesis 0.31, 0.14; used). r: thesis 0.074, (7.21) {r21:.4f} m/s. z̄_c 0.33, d 0.05, "
              "δ 0.05 every 0.01 s, T_c 1, T_p 2 (thesis)."]
    text = common.report(NAME, "Fig. 7.5 in MJX: 2.3° ramp", runs, rows, header, walls, failures, out, start, note)
    common.save(out, NAME, runs, text)
    names = [f"slope_{n}/{fb}" for fb in common.FEEDBACK for n in ("nominal", "robust")]
    common.plot(out / f"{NAME}.png", runs, names, 0, "Fig. 7.5 (MJX): 2.3° ramp", common.model_mass())
    return failures, text


def main(argv=None) -> None:
    def checked():
        from ismpc_jax import disturbances

        wm, dm = (float(x) for x in disturbances.slope_range(*ASSUMED))
        assert abs(wm - W_M) < 0.005 and abs(dm - DMAX) < 0.005, (wm, dm)
        return instances()

    common.figure_main(__doc__, NAME, checked, write, argv)


if __name__ == "__main__":
    main()
