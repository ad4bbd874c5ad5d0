"""Fig. 7.5: walking down a 2.3° slope known only to lie in 1°–2.6°; nominal IS-MPC against the restricted one.

Config: configs/nao_robust_slope.toml (nao-robust; δ 0.05 s re-solved every 0.01 s; w = g sin 2.3°
= 0.394 m/s² along +x; the controller uses the mid-range w_m = 0.31 m/s² with Δ_max = 0.14 m/s²,
a constant mid-range, so r from Corollary 1 (7.21) = 0.0296 m/s, not the thesis's 0.074, which
neither (7.21) nor (7.11) gives (docs/errata.md#sect-7-6-slope-r); saturated at d/2 because (7.7)
allows 0.025 m/s only).
Runs: "nominal" (the mid-range compensated, no restriction), "robust" (the config, r = 0.0296),
"thesis" (the thesis's printed r = 0.074 m/s, linear R clipped where the box closes), "linear_max"
(linear R at 0.025 m/s, the largest (7.7) allows) and "saturated_margin" (5 mm inside the edge).
Outcome checked (exit 1 otherwise): nominal goes infeasible, robust *and* thesis stay feasible (the
changed r alone does not make the verdict), and those outcomes agree with the region (7.9). The
script also checks slope_range(1°, 2.6°) against the config.

Run: ``python experiments/fig7_5_slope.py [--out results]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fig7_common as common  # noqa: E402
import fig7_4_push  # noqa: E402

NAME = "fig7_5_slope"
THESIS_SLOPE = 0.074  # [m/s] r printed in Sect. 7.6 "from Corollary 1"


def main(argv=None) -> None:
    from ismpc_jax import disturbances

    wm, dm = disturbances.slope_range(math.radians(1.0), math.radians(2.6))
    cfg = common.load("nao_robust_slope")
    # the config carries the thesis's rounded values; they must be those of the assumed range
    assert abs(cfg.disturbance.seen_bias[0] - float(wm)) < 0.005 and abs(cfg.robust.disturbance_range - float(dm)) < 0.005
    print(f"slope range 1°–2.6°: w_m = {float(wm):.4f}, Δ_max = {float(dm):.4f} m/s² (config: "
          f"{cfg.disturbance.seen_bias[0]:g}, {cfg.robust.disturbance_range:g}); true w = {9.81 * math.sin(math.radians(2.3)):.4f}")
    table = {
        "nominal": {"robust.restriction": "none"},
        "robust": {},
        "thesis": {"robust.restriction": "linear", "robust.slope_rule": "given", "robust.restriction_slope": THESIS_SLOPE},
        "linear_max": {"robust.restriction": "linear", "robust.slope_rule": "given", "robust.restriction_slope": 0.025},
        "saturated_margin": {"robust.restriction_margin": 0.005},
    }
    fig7_4_push.main(argv, NAME, "nao_robust_slope", "Fig. 7.5 (LIP): 2.3° slope assumed in 1°–2.6°", 0, table)


if __name__ == "__main__":
    main()
