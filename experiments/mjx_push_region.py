"""Where a --push walk of mjx_walks_10s.py stands in Prop. 4's feasibility region (7.9), MPC step by MPC step.

Reads a results folder of ``mjx_walks_10s.py --push`` (push_summary_<robot>.json: every instance's resolved config;
push_trace_<robot>.npz: the per-MPC-step records) and recomputes, at each recorded step t_k, the region
[x_u^m, x_u^M] (fig7_common.region_along: the box of the step's plan, shrunk by the configured restriction R, shifted
by the compensated w) at the MPC's own ZMP x_z^k, against the unstable component x_u = x_c + ẋ_c/η of the state the
MPC solved from (after ``mjx.feedback``) and of the measured one. The QP (box + stability constraint (7.3)) is
feasible exactly when x_u is inside the region (Prop. 4, for unrotated boxes: the table gives the largest angle), so
a failed QP with x_u outside says the stability constraint cannot be met inside the restricted box.
Prints, per instance: the first step with x_u outside, the smallest margin before it (per axis), and the mean
measured − MPC x_u over the preceding window. ``--lip`` adds the same MPC (the instance's config, the push's w, the
told share) on the exact LIP plant, whose state it solves from (the thesis's Sect. 7.6 setting): what the scheme does
without the humanoid's tracking and model errors; ``--lip-slopes`` also runs the last instance's MPC on the LIP at each
given restriction slope r. docs/mjx_models.md#walks-under-push-why.

    python experiments/mjx_push_region.py RESULTS_DIR [--robot hrp4] [--window 2.5 10] [--lip] [--lip-slopes R ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def margins(cfg, record: dict, steps: int) -> dict[str, np.ndarray]:
    """Per step k < ``steps``: region lo, hi (K, 2) [m] and x_u of the MPC's and of the measured state (K, 2) [m], from
    the ``record_*`` arrays of one instance."""
    import fig7_common

    from ismpc_jax import lip

    eta = float(lip.eta(cfg.robot.com_height, cfg.robot.gravity))
    # the gait advances on time alone (footsteps from the reference velocity): fig7_common's scan is the rollout's plan
    lo, hi = fig7_common.region_along(cfg, {"zmp": record["record_mpc_state"][:steps, :, 2],
                                            "compensation": record["record_compensation"][:steps]})
    unstable = lambda s: s[:steps, :, 0] + s[:steps, :, 1] / eta  # noqa: E731
    return {"lo": np.asarray(lo), "hi": np.asarray(hi), "xu": unstable(record["record_mpc_state"]),
            "xu_measured": unstable(record["record_measured_state"])}


def report(name: str, record: dict, m: dict, window: tuple[float, float]) -> str:
    """The markdown row of one instance: first step outside the region, smallest margin before it, measured − MPC x_u."""
    t = record["record_time"][: len(m["xu"])]
    status = record["record_mpc_status"][: len(t)]
    margin = np.minimum(m["xu"] - m["lo"], m["hi"] - m["xu"])  # (K, 2) [m], < 0: outside
    outside = np.flatnonzero((margin < 0).any(axis=1) & (t >= window[0]))
    end = outside[0] if outside.size else len(t)
    inside = (t >= window[0]) & (t <= window[1]) & (np.arange(len(t)) < end)
    drift = (m["xu_measured"] - m["xu"])[inside]
    if not inside.any():  # the run failed before the window
        return f"| {name} | nothing measured in the window {window[0]:g}–{window[1]:g} s before a failure | | | | | |"
    first = (f"{t[end]:.3f} s (axis {'xy'[int(np.argmin(margin[end]))]}, by {-margin[end].min() * 1e3:.3f} mm, "
             f"QP status {int(status[end])})") if outside.size else "never"
    low = [f"{margin[inside, a].min() * 1e3:.3f}" for a in range(2)]
    where = [f"{t[inside][np.argmin(margin[inside, a])]:.3f}" for a in range(2)]
    failed = np.flatnonzero(record["record_mpc_failed"])
    failed_at = f"{t[failed[0]]:.3f} s" if failed.size else "none"
    return (f"| {name} | {failed_at} | {first} | x {low[0]} mm ({where[0]} s), y {low[1]} mm ({where[1]} s) | "
            f"x {drift[:, 0].mean() * 1e3:+.2f}, y {drift[:, 1].mean() * 1e3:+.2f} mm | "
            f"{(m['hi'] - m['lo'])[inside, 1].min() * 1e3:.2f} mm | "
            f"{np.abs(record['record_box_angle'][: len(t)]).max():.3f} |")


def lip_config(cfg, summary: dict):
    """The instance's config with the run's push as its LIP disturbance (the MJX run's w = F / model mass)."""
    from ismpc_jax import config

    w = summary["force_y_N"] / summary["model_mass_kg"]  # the LIP's force is w × robot.mass
    return config.override(cfg, {"simulation.duration": summary["duration_s"],
                                 "disturbance.force": [0.0, w * float(cfg.robot.mass)],
                                 "disturbance.onset": summary["onset_s"], "disturbance.ramp": summary["ramp_s"]})


def lip_outcome(cfg, summary: dict) -> str:
    """The instance's MPC on the exact LIP plant (ismpc.simulate) under the run's push: its outcome, as fig7_common says."""
    import fig7_common

    return fig7_common.failure_text(fig7_common.run(lip_config(cfg, summary))[0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, help="a mjx_walks_10s.py --push output folder")
    p.add_argument("--robot", default="hrp4")
    p.add_argument("--window", type=float, nargs=2, default=(2.5, 10.0), help="[s]: the steps the margins and means span (the push's onset to the end)")
    p.add_argument("--lip", action="store_true", help="also run each instance's MPC on the exact LIP plant")
    p.add_argument("--lip-slopes", type=float, nargs="*", default=[],
                   help="[m/s]: the last instance's MPC on the LIP at each restriction slope r")
    args = p.parse_args(argv)
    import jax

    from ismpc_jax.sim import options

    summary = json.loads((args.results / f"push_summary_{args.robot}.json").read_text())
    if summary["dtype"] == "float64":  # the precision of the run
        jax.config.update("jax_enable_x64", True)
    trace = np.load(args.results / f"push_trace_{args.robot}.npz")
    lines = ["| instance | MPC failed | x_u first outside (7.9)'s region | smallest margin before it | "
             "measured − MPC x_u, mean over the window | y region width, min | largest box angle at t_k [rad] |"
             + (" the same MPC on the LIP |" if args.lip else ""), "|---" * (8 if args.lip else 7) + "|"]
    for name in summary["instances"]:
        key = name.replace("/", "_")
        record = {k.split("__", 1)[1]: trace[k] for k in trace.files if k.startswith(key + "__")}
        cfg, _ = options.loads(summary["configs"][name])
        failed = np.flatnonzero(record["record_mpc_failed"])
        steps = int(failed[0]) + 1 if failed.size else len(record["record_time"])
        row = report(name, record, margins(cfg, record, steps), tuple(args.window))
        lines.append(row + (f" {lip_outcome(cfg, summary)} |" if args.lip else ""))
    if args.lip_slopes:
        from ismpc_jax import config

        lines += ["", f"{name} on the LIP, by restriction slope r:", "", "| r [m/s] | outcome |", "|---|---|"]
        lines += [f"| {r:g} | {lip_outcome(config.override(cfg, {'robust.restriction_slope': r}), summary)} |"
                  for r in args.lip_slopes]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
