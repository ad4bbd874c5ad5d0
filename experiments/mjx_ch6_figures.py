"""Figures of the Ch. 6 MJX runs (Figs 6.4-6.6): top view and time series of each run already written by
experiments/mjx_fig6_4_straight.py, mjx_fig6_5_cusp.py, mjx_fig6_6_walkto.py (their trajectory.npz, config.toml).

Writes <run>/top_view.png and <run>/time_series.png next to each run found under --runs, and prints the fraction of
the time the measured ZMP lies inside the MPC's ZMP box (experiments/_mjx_ch6.py::zmp_in_mpc_box). No MJX program.

    python experiments/mjx_ch6_figures.py [--runs results] [--dpi 80]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _mjx_ch6  # noqa: E402

RUNS = {"mjx_fig6_4_straight": "Fig. 6.4 in MJX: straight walk, v_x 0.1 → 0.3 m/s at 4 s",
        "mjx_fig6_5_cusp": "Fig. 6.5 in MJX: cusp",
        "mjx_fig6_6_walkto": "Fig. 6.6 in MJX: walk-to (1.2 m, 0.6 m, π/3)"}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=_mjx_ch6.ROOT / "results", help="folder holding the runs' folders")
    p.add_argument("--dpi", type=int, default=80)
    args = p.parse_args(argv)
    import numpy as np

    from ismpc_jax.sim import options, plots

    found = 0
    for name, title in RUNS.items():
        run = args.runs / name
        if not (run / "trajectory.npz").exists():
            continue
        found += 1
        flat = dict(np.load(run / "trajectory.npz"))
        cfg, _ = options.load(run / "config.toml")
        title = f"{title}, {float(flat['duration']):g} s"
        plots.save(plots.top_view(flat, float(cfg.robot.foot_length), float(cfg.robot.foot_width), title=title),
                   run / "top_view.png", dpi=args.dpi)
        plots.save(plots.time_series(flat, title=title), run / "time_series.png", dpi=args.dpi)
        box_all, box_ss = _mjx_ch6.zmp_in_mpc_box(flat)
        print(f"{name}: wrote top_view.png, time_series.png; measured ZMP inside the MPC's ZMP box {box_all:.1%} "
              f"of the time, {box_ss:.1%} of single support")
    if not found:
        sys.exit(f"no run found under {args.runs} (expected one of {', '.join(RUNS)})")


if __name__ == "__main__":
    main()
