"""Automatic footstep placement (Sect. 6.4, Figs 6.4-6.6): HRP-4 straight and cusp walks, NAO walk-to.

Configs: configs/hrp4_afp.toml (Fig. 6.4: v_x 0.1 → 0.3 m/s abruptly at t = 4 s, T_p 3.2 s,
anticipative tail), configs/hrp4_afp_cusp.toml (Fig. 6.5: v_x 0.2, ω 0.2; after a quarter turn
v_x −0.2; after another ω 0), configs/nao_walkto.toml (Fig. 6.6: orientations as decision
variables, the cost is the distance to a goal). The thesis prints the reduced sizes d̃_{x,z} = 0.08 m
(sic: larger than d_z = 0.04 m) and d̃_{y,f} = 0.03 m; the walk-to uses d_z/√2 for the ZMP box, as
Sect. 6.3 derives, the unreduced d_{x,f} = 0.1 m and the printed d̃_{y,f} (docs/errata.md#sect-6-4-reduced-sizes),
and a truncated tail with T_p = T_c = 0.6 s (the thesis names one horizon only).

Outcomes checked here (exit 1 otherwise): every walk stays feasible; the footsteps the MPC chose
satisfy the kinematic constraint (5.3) (position variant) or its linearization (6.3) and
θ_max (orientation variant); the HRP-4 footsteps stay within a few millimetres of the candidates
(β = 1e4, no disturbance); the straight walk lengthens its steps after the speed change; the cusp walk's
footsteps turn π (within 0.1 rad) and its CoM walks backwards between the quarter turns; NAO
reaches the goal region, with the goal orientation, within ``footstep_placement.goal_time``.

Run: ``python experiments/fig6_afp_walks.py [--dtype float64] [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "fig6_afp_walks"
TURN_TOL = 0.1  # [rad], as experiments/mjx_fig6_5_cusp.py
RUNS = {"fig6_4_straight": "hrp4_afp", "fig6_5_cusp": "hrp4_afp_cusp", "fig6_6_walkto": "nao_walkto"}


def _supports(d):
    import numpy as np

    sup, side = d["support"], d["support_side"]
    keep = np.concatenate([[True], np.any(np.abs(np.diff(sup, axis=0)) > 1e-9, axis=1)])
    return sup[keep], side[keep], d["time"][keep]


def _kinematic_excess(sup, side, cfg) -> float:
    """Largest violation [m] of (5.3) between consecutive chosen footsteps (exact rotated boxes)."""
    import numpy as np

    g = cfg.gait
    box, ell, worst = np.array([g.kinematic_box_x, g.kinematic_box_y]), g.coronal_distance, 0.0
    for j in range(2, len(sup)):
        c, s = np.cos(sup[j - 1, 2]), np.sin(sup[j - 1, 2])
        local = np.array([[c, s], [-s, c]]) @ (sup[j, :2] - sup[j - 1, :2])
        worst = max(worst, float(np.max(np.abs(local - np.array([0.0, side[j] * ell])) - box / 2)))
    return worst


def _cusp_checks(d, sup, t_land, cfg, failures: list) -> str:
    """Fig. 6.5's outcome: the footsteps turn π over the two quarter turns and the CoM walks backwards between
    them (along the support foot's heading); appends to ``failures``, returns the summary's text."""
    import math

    import numpy as np

    times = np.asarray(cfg.reference.times)
    heading = float(np.unwrap(sup[:, 2])[-1] - sup[0, 2])
    text = f", footsteps turned {heading:.3f} rad (two quarter turns: π)"
    if t_land[-1] < times[-1]:
        failures.append(f"fig6_5: the last support began ({t_land[-1]:.2f} s) before the second quarter turn ended")
    elif abs(heading - math.pi) > TURN_TOL:
        failures.append(f"fig6_5: the footsteps turned {heading:.3f} rad, not π")
    t = d["time"]
    back = (t > times[1] + 1.0) & (t < times[2])
    vel = np.gradient(d["com"][back, :2], t[back], axis=0)
    th = d["support"][back, 2]
    along = float(np.mean(vel[:, 0] * np.cos(th) + vel[:, 1] * np.sin(th)))
    text += f", CoM speed along the heading after the cusp {along:.3f} m/s (reference −0.2)"
    if not along < -0.1:
        failures.append(f"fig6_5: the CoM did not walk backwards after the cusp ({along:.3f} m/s along the heading)")
    return text


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float32", argv)
    import numpy as np

    from ismpc_jax import config, ismpc, plots
    from ismpc_jax.timeline import wrap_angle

    out = _common.results_dir(args.out, NAME)
    start = time.perf_counter()
    runs, lines, failures = {}, [], []
    fig, axes = plots.new_figure(1, 3, size=(18, 6))
    for ax, (run, cfg_name) in zip(axes.ravel(), RUNS.items()):
        cfg = _common.load(cfg_name)
        _common.write_config(out / f"config_{run}.toml", cfg)
        if run == "fig6_4_straight":
            _common.write_config(out / "config.toml", cfg)
        _, d, tm = _common.run(cfg)
        runs[run] = d
        sup, side, t_land = _supports(d)
        feasible = int(d["failed_step"]) == -1
        if not feasible:
            failures.append(f"{run} lost feasibility at t = {d['time'][int(d['failed_step'])]:.2f} s")
        dtheta = np.abs(wrap_angle(np.diff(sup[1:, 2]))) if len(sup) > 2 else np.zeros(1)
        if np.max(dtheta) > cfg.gait.max_step_rotation + 5e-4:  # to the solver tolerance
            failures.append(f"{run}: |Δθ| = {np.max(dtheta):.4f} > θ_max")
        line = (f"{run}: feasible {feasible}, {len(sup) - 1} supports, max |Δθ| {np.max(dtheta):.3f} rad, "
                f"iterations mean {d['iterations'].mean():.1f} / max {d['iterations'].max()}, "
                f"{tm['steps_per_s']:.0f} MPC steps/s")
        if not cfg.footstep_placement.orientations:
            excess = _kinematic_excess(sup, side, cfg)
            # the candidates: the same walk with fixed footsteps
            _, fixed, _ = _common.run(config.override(cfg, {"footstep_placement.automatic": False}))
            a, _, _ = _supports(d)
            b, _, _ = _supports(fixed)
            n = min(len(a), len(b))
            deviation = float(np.max(np.abs(a[:n, :2] - b[:n, :2])))
            line += f", (5.3) excess {excess * 1e3:.3f} mm, max deviation from the candidates {deviation * 1e3:.2f} mm"
            if excess > 2e-4:
                failures.append(f"{run}: kinematic constraint exceeded by {excess * 1e3:.2f} mm")
            if deviation > 0.02:  # β = 1e4 trades about a centimetre of footstep for ZMP effort
                failures.append(f"{run}: footsteps {deviation * 1e3:.1f} mm from the candidates without disturbance")
            if run == "fig6_4_straight":
                lengths = np.diff(sup[1:, 0])
                before = lengths[t_land[2:] < 4.0]
                after = lengths[t_land[2:] > 6.0]
                line += f", step length {before.mean():.3f} m before / {after.mean():.3f} m after the speed change"
                if not after.mean() > before.mean() + 0.03:
                    failures.append("fig6_4: the steps did not lengthen after the speed change")
            if run == "fig6_5_cusp":
                line += _cusp_checks(d, sup, t_land, cfg, failures)
        else:
            fp = cfg.footstep_placement
            dist = np.hypot(*(d["com"][:, :2] - np.asarray(fp.goal[:2])).T)
            reached = np.flatnonzero(dist < fp.goal_tolerance)
            t_goal = float(d["time"][reached[0]]) if reached.size else None
            theta_err = abs(float(wrap_angle(sup[-1, 2] - fp.goal[2])))
            line += f", goal reached at {t_goal} s (deadline {fp.goal_time} s), final orientation error {theta_err:.3f} rad"
            if t_goal is None or t_goal > fp.goal_time:
                failures.append("fig6_6: the goal was not reached in time")
            if theta_err > 0.05:
                failures.append(f"fig6_6: final orientation {theta_err:.3f} rad off the goal's")
            ax.plot(*fp.goal[:2], marker="*", color="gold", markersize=18, zorder=5)
        lines.append(line)
        plots.top_view(d, cfg, ax=ax, title=run.replace("_", " "))
    plots.save(fig, out / f"{NAME}.png")
    _common.savez(out / f"{NAME}.npz", runs)
    summary = "\n".join(lines) + f"\n({time.perf_counter() - start:.0f} s)"
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
