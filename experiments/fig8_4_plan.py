"""Fig. 8.4: the footstep plans of both Sect. 8.3 worlds (stairs, ditch), top view, with the exploration tree.

Config: the hrp4 preset (its [terrain] section is Sect. 8.3's planner setting). Each world is planned over
16 seeds in one vmapped call; the lowest solved seed's plan is drawn.

Checks (exit 1 otherwise): each world has a plan, and every step meets R1–R3 by the independent checker
(``ismpc_jax.planner.checker``, against the boxes); stairs: a step over the bar and the 0.18 m landing
reached; ditch: in through the left step, out through the right one.

Run: ``python experiments/fig8_4_plan.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import _terrain_plans  # noqa: E402

NAME = "fig8_4_plan"


def world_checks(name, data) -> list[str]:
    """The outcome Sect. 8.3 describes for each world."""
    import numpy as np

    steps = data["footsteps"]
    z = steps[:, 2]
    if name == "stairs":
        over = any(steps[j - 2, 0] < 0.8 and steps[j, 0] > 0.82 for j in range(2, len(steps)))
        out = [] if over else ["stairs: no step over the bar"]
        return out + ([] if np.isclose(z, 0.18).any() else ["stairs: the landing is not reached"])
    low = np.flatnonzero(np.isclose(z, -0.12))
    if not low.size:
        return ["ditch: the platform is not reached"]
    entry = steps[: low[0]][np.isclose(z[: low[0]], -0.06)]
    leave = steps[low[-1]:][np.isclose(z[low[-1]:], -0.06)]
    out = [] if len(entry) and np.all(entry[:, 1] > 0) else ["ditch: not entered through the left step"]
    return out + ([] if len(leave) and np.all(leave[:, 1] < 0) else ["ditch: not left through the right step"])


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float32", argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ismpc_jax import config
    from ismpc_jax.terrain_scenarios import SCENARIOS

    out = _common.results_dir(args.out, NAME)
    cfg = config.preset("hrp4")
    _common.write_config(out / "config.toml", cfg)
    fig, axes = plt.subplots(2, 1, figsize=(9, 8))
    lines, failures, runs = [], [], {}
    for ax, (name, make) in zip(axes, SCENARIOS.items()):
        data, settings, info = _terrain_plans.solve(make(), cfg)
        lines.append(_terrain_plans.describe(name, data, info))
        if data is None:
            failures.append(f"{name}: no plan")
            continue
        failures += [f"{name}: {p}" for p in _terrain_plans.check(data, settings)] + world_checks(name, data)
        image = _terrain_plans.top_view(ax, data, settings, f"{name}: {len(data['footsteps']) - 2} steps")
        fig.colorbar(image, ax=ax, label="height [m]")
        runs[name] = data
    fig.tight_layout()
    fig.savefig(out / f"{NAME}.png", dpi=150)
    _common.savez(out / f"{NAME}.npz", runs)
    _common.finish(not failures, "\n".join(lines), failures)


if __name__ == "__main__":
    main()
