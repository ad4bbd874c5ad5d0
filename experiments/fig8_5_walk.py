"""Figs 8.4–8.5 closed loop: the 3-D IS-MPC walking both Sect. 8.3 plans, top view with the CoM and ZMP traces,
side view of the heights over time.

The plans are fig8_4_plan.py's (the hrp4 preset's planner settings, 16 seeds in one vmapped call, the lowest
solved seed). Each is walked on the 3-D LIP (3.21) with configs/hrp4_stairs.toml's gait and MPC (η 3.6 s⁻¹,
T_s 0.8 s = 0.5 + 0.3 s, d̃ 0.08 m, d_zz 0.03 m, β 10, δ 0.1 s), the plan's swing apexes on the swing foot. No
humanoid model: the traces are the LIP's (experiments/mjx_stairs.py walks a humanoid in MJX).

Top view: map, footsteps, CoM and ZMP (x, y). Side view over time: the patch z_f (the centre of (8.1), sliding
in double support), the terrain under the CoM, z_z, z_c − z̄_c (z̄_c = g/η²) and the swing sole's height.

Checks (exit 1 otherwise): each plan meets R1–R3 by the independent checker; its closed loop is feasible
throughout (every QP solved), the ZMP inside (8.1) within 2 mm (x, y in the support frame, and z), and
|z_c − z_f − z̄_c| ≤ 30 mm.

Run: ``python experiments/fig8_5_walk.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _terrain_plans  # noqa: E402

NAME = "fig8_5_walk"


def checks(world, data, settings, lines) -> list[str]:
    """Walk the plan; its closed-loop failures; the walk's traces go into ``data`` (drawn and saved)."""
    import numpy as np

    from ismpc_jax import terrain_plots

    walked = _terrain_plans.walk(data)
    walk_cfg, records, margins, _ = walked
    failures = _terrain_plans.closed_loop(world, data, lines, walked=walked)
    trace = terrain_plots.walk_record(records, float(walk_cfg.robot.com_height))
    data.update({f"walk_{k}": np.asarray(v) for k, v in trace.items()})
    data.update({f"margin_{k}": np.asarray(v) for k, v in margins.items()})
    return failures


def draw(fig, axes, world, data, settings) -> None:
    from ismpc_jax import terrain_plots

    walk = {k[len("walk_"):]: v for k, v in data.items() if k.startswith("walk_")}
    image = terrain_plots.walk_top_view(axes[0], data, walk, settings, f"{world}: {len(data['footsteps']) - 2} steps, top view")
    fig.colorbar(image, ax=axes[0], label="height [m]")
    terrain_plots.walk_side_view(axes[1], data, walk, f"{world}: heights over time")


def main(argv=None) -> None:
    _terrain_plans.run_worlds(argv, __doc__, NAME, draw, checks, (16, 8), columns=2)


if __name__ == "__main__":
    main()
