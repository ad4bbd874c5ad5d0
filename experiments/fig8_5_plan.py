"""Fig. 8.5: side views of both Sect. 8.3 plans (soles, swing trajectories of R3), and the 3-D IS-MPC walking them.

It draws what the planner hands the controller: the footstep heights and each swing's polynomial with its
chosen apex, over the boxes projected on x–z. Config: the hrp4 preset for planning; 16 seeds per world in one
vmapped call, the lowest solved seed drawn. The closed loop walks that plan with configs/hrp4_stairs.toml's gait
and MPC (η 3.6, T_s 0.8 s, d̃ 0.08 m, d_zz 0.03 m, δ 0.1 s) on the LIP (no humanoid model; its CoM and ZMP
traces are drawn by fig8_5_walk.py).

Checks (exit 1 otherwise): each world has a plan meeting R1–R3 by the independent checker; stairs: the swing
over the bar has an apex above the bar (> 0.03 m above the ground); each plan's closed loop is feasible
throughout, its ZMP inside (8.1) within 2 mm, its CoM height within 30 mm of the patch under it plus z̄_c.

Run: ``python experiments/fig8_5_plan.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _terrain_plans  # noqa: E402

from ismpc_jax.planner import plots  # noqa: E402

NAME = "fig8_5_plan"


def bar_step(world, data, settings, lines) -> list[str]:
    """The swing over the bar of the stairs world must rise above it."""
    if world != "stairs":
        return []
    steps, apex = data["footsteps"], data["apex"]
    over = [j for j in range(2, len(steps)) if steps[j - 2, 0] < 0.8 and steps[j, 0] > 0.82]
    if not over:
        return ["stairs: no step over the bar"]
    h = apex[over[0]]
    lines.append(f"stairs: the step over the bar (step {over[0]}) has apex {h:.2f} m")
    return [] if h > 0.03 else [f"stairs: the swing over the bar has apex {h:.2f} m"]


def draw(fig, ax, world, data, settings) -> None:
    plots.side_view(ax, data, settings, f"{world}: side view")


def checks(world, data, settings, lines) -> list[str]:
    """The bar step, then the 3-D IS-MPC walking the plan (Fig. 8.5's execution)."""
    return bar_step(world, data, settings, lines) + _terrain_plans.closed_loop(world, data, lines)


def main(argv=None) -> None:
    _terrain_plans.run_worlds(argv, __doc__, NAME, draw, checks, (10, 6))


if __name__ == "__main__":
    main()
