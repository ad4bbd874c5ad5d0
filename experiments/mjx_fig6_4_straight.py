"""Fig. 6.4 in MJX: the HRP-4-like model walks straight with automatic footstep placement, v_x 0.1 → 0.3 m/s at 4 s.

Config: configs/mjx_hrp4_afp.toml (the thesis's set hrp4-afp of configs/hrp4_afp.toml: z̄_c 0.78 m, d_z 0.04 m,
d_k 0.3 × 0.07 m, δ 0.01 s, T_c 1.6 s, T_p 3.2 s, anticipative tail, β 1e4, 10 s; plus the MJX walks' [mjx]
table). Checks (exit 1 otherwise): the walk stays feasible and balanced, the chosen footsteps satisfy (5.3) and
θ_max (experiments/_mjx_ch6.py), and the steps lengthen after the speed change (mean step length of the steps that
begin after 6 s at least 0.03 m longer than of those before 4 s, as in experiments/fig6_afp_walks.py).
Prints REPRODUCED only at the thesis's parameters and full duration. Writes results/mjx_fig6_4_straight/.

    python experiments/mjx_fig6_4_straight.py [--duration S] [--set mjx.feedback=com] [--dtype float64] [--out results]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _mjx_ch6  # noqa: E402

NAME = "mjx_fig6_4_straight"
CHANGE_TIME = 4.0  # [s] configs/hrp4_afp.toml's speed change (docs/deviations.md#hrp4-afp-timing)
SETTLED = 6.0  # [s] steps beginning after this are at the new speed
LENGTHENING = 0.03  # [m]


def step_lengths(flat: dict):
    """Step lengths [m] along x between consecutive chosen footsteps, and the times the steps began (S − 2,)."""
    import numpy as np

    sup, _, t = _mjx_ch6.supports(flat)
    return np.diff(sup[1:, 0]), t[2:]


def main(argv=None) -> None:
    args = _mjx_ch6.parse_args(__doc__, argv)
    cfg, opts, thesis = _mjx_ch6.load("mjx_hrp4_afp.toml", "hrp4_afp.toml", args)
    flat, wall = _mjx_ch6.run(cfg, opts)
    lines, failures = _mjx_ch6.common_checks(flat, cfg)
    lengths, begins = step_lengths(flat)
    before, after = lengths[begins < CHANGE_TIME], lengths[begins > SETTLED]
    numbers = {"wall_time_s": wall, "step_length_before": float(before.mean()) if before.size else None,
               "step_length_after": float(after.mean()) if after.size else None}
    if after.size and before.size:
        lines.append(f"step length {before.mean():.3f} m before {CHANGE_TIME:g} s / {after.mean():.3f} m after {SETTLED:g} s")
        if not after.mean() > before.mean() + LENGTHENING:
            failures.append(f"the steps did not lengthen after the speed change ({before.mean():.3f} → {after.mean():.3f} m)")
    else:
        failures.append(f"no steps after {SETTLED:g} s to compare (simulated {float(flat['duration']):.2f} s)")
    lines.append(f"wall time {wall:.0f} s (compile included)")
    _mjx_ch6.write(args.out / NAME, cfg, opts, flat, numbers)
    _mjx_ch6.finish(f"Fig. 6.4 in MJX (HRP-4-like, straight walk, automatic footstep placement, feedback {opts.feedback})",
                    lines, failures, _mjx_ch6.changed_parameters(cfg, thesis))


if __name__ == "__main__":
    main()
