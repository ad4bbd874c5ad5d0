"""Fig. 6.5 in MJX: the HRP-4-like model walks the cusp with automatic footstep placement.

Config: configs/mjx_hrp4_afp_cusp.toml (the thesis's set hrp4-afp, configs/hrp4_afp_cusp.toml: v_x 0.2 m/s and
ω 0.2 rad/s; after a quarter turn (8.65 s: 7.85 s of walking after the 0.8 s initial double support) v_x −0.2 m/s;
after another quarter turn (16.5 s) ω 0; 20 s). Checks (exit 1 otherwise): the walk stays feasible and balanced,
the chosen footsteps satisfy (5.3) and θ_max (experiments/_mjx_ch6.py), the footsteps turn by the reference's turn
from the first step to the last support (π at full length; within 0.1 rad) and the robot walks backwards after
the cusp (the measured CoM moves against its heading between the two quarter turns). Prints REPRODUCED only at the
thesis's parameters and full duration. Writes results/mjx_fig6_5_cusp/.

    python experiments/mjx_fig6_5_cusp.py [--duration S] [--set mjx.feedback=com] [--dtype float64] [--out results]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _mjx_ch6  # noqa: E402

NAME = "mjx_fig6_5_cusp"
TURN_TOL = 0.1  # [rad]


def reference_turn(times, omega, start: float, end: float) -> float:
    """∫ ω dt [rad] of the piecewise-constant reference over [start, end] [s]."""
    import numpy as np

    edges = np.append(np.asarray(times, float), np.inf)
    return float(sum(w * max(0.0, min(end, b) - max(start, a)) for w, a, b in zip(omega, edges[:-1], edges[1:])))


def main(argv=None) -> None:
    import numpy as np

    args = _mjx_ch6.parse_args(__doc__, argv)
    cfg, opts, thesis = _mjx_ch6.load("mjx_hrp4_afp_cusp.toml", "hrp4_afp_cusp.toml", args)
    flat, wall = _mjx_ch6.run(cfg, opts)
    lines, failures = _mjx_ch6.common_checks(flat, cfg)
    times, omega = np.asarray(cfg.reference.times), np.asarray(cfg.reference.omega)
    end = float(flat["duration"])
    sup, _, begins = _mjx_ch6.supports(flat)
    # the footsteps turn from the first step on (the candidates integrate the reference from the support foot then,
    # Sect. 5.1.2; docs/deviations.md#cusp-quarter-turns): the reference's turn from then to the last support
    first = float(begins[1]) if len(sup) > 1 else end
    turn = reference_turn(times, omega, first, float(begins[-1]))
    heading = float(np.unwrap(sup[:, 2])[-1] - sup[0, 2])
    lines.append(f"footsteps turned {heading:.3f} rad (the reference from the first step at {first:.2f} s to the last "
                 f"support {turn:.3f}; the thesis's walk: two quarter turns, π = {math.pi:.3f})")
    if abs(heading - turn) > TURN_TOL:
        failures.append(f"the footsteps turned {heading:.3f} rad, the reference {turn:.3f} rad")
    if float(begins[-1]) < times[-1]:
        failures.append(f"the last support began ({float(begins[-1]):.2f} s) before the second quarter turn ended "
                        f"({times[-1]:.2f} s)")
    elif abs(heading - math.pi) > TURN_TOL:
        failures.append(f"the footsteps turned {heading:.3f} rad, not the two quarter turns' π")
    valid = flat["record_valid"].astype(bool)
    t, com = flat["record_time"][valid], flat["record_com"][valid]
    cusp = times[1] if times.size > 1 else np.inf
    back = (t > cusp + 1.0) & (t < min(times[2] if times.size > 2 else np.inf, end))
    numbers = {"wall_time_s": wall, "footstep_turn_rad": heading, "reference_turn_rad": turn}
    if back.sum() > 1:
        # the MPC's own heading along the way: the support footstep's θ; walking backwards: velocity · heading < 0
        vel = np.gradient(com[back, :2], t[back], axis=0)
        th = flat["record_support"][valid][back, 2]
        along = float(np.mean(vel[:, 0] * np.cos(th) + vel[:, 1] * np.sin(th)))
        numbers["backward_speed_after_cusp"] = along
        lines.append(f"mean CoM speed along the heading after the cusp {along:.3f} m/s (reference −0.2)")
        if not along < -0.1:
            failures.append(f"the robot did not walk backwards after the cusp (speed along heading {along:.3f} m/s)")
    else:
        failures.append(f"the run ended ({end:.2f} s) before the backward leg after the cusp ({cusp:.2f} s + 1 s)")
    lines.append(f"wall time {wall:.0f} s (compile included)")
    _mjx_ch6.write(args.out / NAME, cfg, opts, flat, numbers)
    _mjx_ch6.finish(f"Fig. 6.5 in MJX (HRP-4-like, cusp walk, automatic footstep placement, feedback {opts.feedback})",
                    lines, failures, _mjx_ch6.changed_parameters(cfg, thesis))


if __name__ == "__main__":
    main()
