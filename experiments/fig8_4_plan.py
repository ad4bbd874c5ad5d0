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
import _terrain_plans  # noqa: E402

from ismpc_jax.planner import plots  # noqa: E402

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


def draw(fig, ax, world, data, settings) -> None:
    image = plots.top_view(ax, data, settings, f"{world}: {len(data['footsteps']) - 2} steps")
    fig.colorbar(image, ax=ax, label="height [m]")


def main(argv=None) -> None:
    _terrain_plans.run_worlds(argv, __doc__, NAME, draw, lambda world, data, settings, lines: world_checks(world, data),
                              (9, 8))


if __name__ == "__main__":
    main()
