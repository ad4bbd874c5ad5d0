"""Fig. 8.5 (planning side): side views of both Sect. 8.3 plans, the soles and the swing trajectories of R3.

The 3-D IS-MPC execution of Fig. 8.5 is not part of this script; it draws what the planner hands it: the
footstep heights and each swing's polynomial with its chosen apex, over the boxes projected on x–z.
Config: the hrp4 preset; 16 seeds per world in one vmapped call, the lowest solved seed drawn.

Checks (exit 1 otherwise): each world has a plan meeting R1–R3 by the independent checker; stairs: the swing
over the bar has an apex above the bar (> 0.03 m above the ground).

Run: ``python experiments/fig8_5_plan.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import _terrain_plans  # noqa: E402

NAME = "fig8_5_plan"


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float32", argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ismpc_jax import config
    from ismpc_jax.terrain_scenarios import SCENARIOS

    out = _common.results_dir(args.out, NAME)
    cfg = config.preset("hrp4")
    _common.write_config(out / "config.toml", cfg)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6))
    lines, failures, runs = [], [], {}
    for ax, (name, make) in zip(axes, SCENARIOS.items()):
        data, settings, info = _terrain_plans.solve(make(), cfg)
        lines.append(_terrain_plans.describe(name, data, info))
        if data is None:
            failures.append(f"{name}: no plan")
            continue
        failures += [f"{name}: {p}" for p in _terrain_plans.check(data, settings)]
        if name == "stairs":
            steps, apex = data["footsteps"], data["apex"]
            over = [j for j in range(2, len(steps)) if steps[j - 2, 0] < 0.8 and steps[j, 0] > 0.82]
            if not over:
                failures.append("stairs: no step over the bar")
            else:
                h = apex[over[0]]
                lines.append(f"stairs: the step over the bar (step {over[0]}) has apex {h:.2f} m")
                if h <= 0.03:
                    failures.append(f"stairs: the swing over the bar has apex {h:.2f} m")
        _terrain_plans.side_view(ax, data, settings, f"{name}: side view")
        runs[name] = data
    fig.tight_layout()
    fig.savefig(out / f"{NAME}.png", dpi=150)
    _common.savez(out / f"{NAME}.npz", runs)
    _common.finish(not failures, "\n".join(lines), failures)


if __name__ == "__main__":
    main()
