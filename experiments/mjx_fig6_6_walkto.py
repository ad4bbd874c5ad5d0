"""Fig. 6.6 in MJX: the NAO-like model walks to a goal, footstep positions and orientations decision variables.

Config: configs/mjx_nao_walkto.toml (the thesis's set nao-walkto, configs/nao_walkto.toml: z̄_c 0.26 m, d_z 0.04 m,
T_s 0.3 = 0.2 + 0.1 s, T_c = T_p = 0.6 s, ℓ 0.125 m, θ_max π/16, the goal (1.2 m, 0.6 m, π/3); plus the MJX NAO
walk's [mjx] table and a 0.04 m swing height, which the thesis does not give). Checks (exit 1 otherwise): the walk
stays feasible and balanced, the chosen footsteps satisfy (5.3) and θ_max (experiments/_mjx_ch6.py), the measured
CoM reaches the goal region (within footstep_placement.goal_tolerance of the goal) by footstep_placement.goal_time,
and the last footstep's orientation is within 0.05 rad of the goal's. Prints REPRODUCED only at the thesis's
parameters and full duration. Writes results/mjx_fig6_6_walkto/.

    python experiments/mjx_fig6_6_walkto.py [--duration S] [--set mjx.feedback=com] [--dtype float64] [--out results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _mjx_ch6  # noqa: E402

NAME = "mjx_fig6_6_walkto"
ORIENTATION_TOL = 0.05  # [rad], as experiments/fig6_afp_walks.py


def goal_outcome(flat: dict, fp) -> tuple[float | None, float, float]:
    """(first time [s] the measured CoM is within the goal tolerance or None, closest distance [m], |θ error| [rad] of the last footstep)."""
    import numpy as np

    from ismpc_jax.timeline import wrap_angle

    valid = flat["record_valid"].astype(bool)
    dist = np.hypot(*(flat["record_com"][valid, :2] - np.asarray(fp.goal[:2])).T)
    reached = np.flatnonzero(dist < float(fp.goal_tolerance))
    t_goal = float(flat["record_time"][valid][reached[0]]) if reached.size else None
    sup, _, _ = _mjx_ch6.supports(flat)
    return t_goal, float(dist.min()), abs(float(wrap_angle(sup[-1, 2] - float(fp.goal[2]))))


def main(argv=None) -> None:
    args = _mjx_ch6.parse_args(__doc__, argv)
    cfg, opts, thesis = _mjx_ch6.load("mjx_nao_walkto.toml", "nao_walkto.toml", args)
    flat, wall = _mjx_ch6.run(cfg, opts)
    lines, failures = _mjx_ch6.common_checks(flat, cfg)
    fp = cfg.footstep_placement
    t_goal, closest, theta_err = goal_outcome(flat, fp)
    lines.append(f"goal {list(map(float, fp.goal))}: reached at {t_goal} s (deadline {float(fp.goal_time):g} s), closest "
                 f"{closest * 1e3:.0f} mm; last footstep's orientation error {theta_err:.3f} rad")
    if t_goal is None or t_goal > float(fp.goal_time):
        failures.append(f"the measured CoM did not reach the goal region in time (closest {closest * 1e3:.0f} mm)")
    if theta_err > ORIENTATION_TOL:
        failures.append(f"the last footstep is {theta_err:.3f} rad off the goal orientation")
    lines.append(f"wall time {wall:.0f} s (compile included)")
    _mjx_ch6.write(args.out / NAME, cfg, opts, flat, {"wall_time_s": wall, "goal_time_s": t_goal,
                                                    "goal_closest_m": closest, "orientation_error_rad": theta_err})
    _mjx_ch6.finish(f"Fig. 6.6 in MJX (NAO-like, walk-to with orientations, feedback {opts.feedback})",
                    lines, failures, _mjx_ch6.changed_parameters(cfg, thesis))


if __name__ == "__main__":
    main()
