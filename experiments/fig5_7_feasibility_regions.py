"""Fig. 5.7: the feasibility region of Proposition 4 along a single step and along a sequence of steps.

Configs: configs/fig5_7_single_step.toml and fig5_7_steps.toml (parameter set feasibility-region,
docs/parameters.md#feasibility-region: z̄_c 0.78 m, d_x 0.04 m, T_c 0.5 s, T_p 1 s, anticipative tail with truncated residual;
given footsteps with θ = 0, Assumption 4). The closed loop runs, and at every MPC step the region
[x_u^m, x_u^M] is computed with ``feasibility.region`` from the footstep plan's timeline and the
ZMP at t_k (exact for the discrete QP).

Checks (exit 1 otherwise):
* the runs stay feasible, and the closed loop's x_u lies inside the region at every step, on x and
  on y (to 1e-6 m);
* the width along x (``feasibility.region`` along the run) is checked against the thesis's
  d(1 − e^{−ηT_c}) (5.44), computed here from η, d and T_c: it may be smaller by at most dηδ/2, the
  bound on the share of the current ZMP sample z_0, which the discrete QP does not choose
  (docs/deviations.md#discrete-region-width); and it must equal (5.44) less that share in closed form,
  d[1 − (1 − e^{−ηδ})/(ηδ)] (η∫₀^δ e^{−ητ}(1 − τ/δ)dτ of the piecewise-linear ZMP), to 1e-9 m in
  float64;
* the region anticipates each step: when the ZMP box starts to slide (double support), the region's
  midpoint is already part of the way (reported, as a fraction of the step) toward the next box.

dtype: float64 unless --dtype float32 (then the width tolerance is 1e-6 m).

Run: ``python experiments/fig5_7_feasibility_regions.py [--dtype float32] [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "fig5_7_feasibility_regions"
RUNS = {"single_step": ("fig5_7_single_step", "a single step"), "steps": ("fig5_7_steps", "a sequence of steps")}
TOL = 1e-6


def anticipation(box_centre, region_mid):
    """For each slide of the ZMP box along x: how far (fraction of the step) the region's midpoint is ahead
    of the box centre at the sample the slide starts. > 0: the region anticipates the step."""
    import numpy as np

    moving = np.abs(np.diff(box_centre)) > 1e-9
    starts = np.nonzero(moving & ~np.concatenate([[False], moving[:-1]]))[0]
    out = []
    for s in starts:
        e = s
        while e + 1 < len(moving) and moving[e + 1]:
            e += 1
        step = box_centre[e + 1] - box_centre[s]
        if abs(step) > 1e-6:
            out.append(float((region_mid[s] - box_centre[s]) / step))
    return out


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float64", argv)
    import numpy as np

    from ismpc_jax import feasibility, plots

    width_tol = 1e-9 if args.dtype == "float64" else 1e-6
    out = _common.results_dir(args.out, NAME)
    start = time.perf_counter()
    fig, axes = plots.new_figure(2, 1, size=(9.0, 7.0))
    data, lines, failures = {}, [], []
    for row, (run, (cfg_name, title)) in enumerate(RUNS.items()):
        cfg = _common.load(cfg_name)
        _common.write_config(out / f"config_{run}.toml", cfg)
        if row == 0:
            _common.write_config(out / "config.toml", cfg)
        _, d, tm = _common.run(cfg)
        lo, hi = _common.region_along(cfg, d["zmp"])
        m = cfg.mpc
        eta = float(np.sqrt(cfg.robot.gravity / cfg.robot.com_height))
        dx = float(cfg.robot.zmp_box_x)
        w_discrete = float(feasibility.discrete_width(eta, m.sampling_time, m.control_samples, m.tail, dx))
        w_thesis = float(feasibility.region_width(eta, dx, m.control_horizon))
        width = hi[:, 0] - lo[:, 0]  # the x box keeps its size d throughout, so this is over every step
        xu = d["unstable"]
        failed = int(d["failed_step"]) >= 0
        n = int(d["failed_step"]) if failed else len(xu)  # the steps that solved
        outside = np.maximum(lo - xu, xu - hi)[:n]
        # midpoint velocity (x, y) once walking: the initial box over both feet hands over to the first foot in one jump
        walking = d["support_side"][:-1] != 0
        v_max = np.max(np.abs(np.diff(d["box_center"], axis=0))[walking], axis=0) / m.period
        tp_needed = [float(feasibility.min_preview_horizon(eta, m.control_horizon, dx, v)) for v in v_max]
        zlo, zhi = plots.zmp_bounds_xy(d)
        leads = anticipation(d["box_center"][:, 0], (lo[:, 0] + hi[:, 0]) / 2)
        x = eta * m.sampling_time
        share = dx * (1 - (1 - np.exp(-x)) / x)  # z_0's share of (5.44), ≤ dηδ/2
        w_expected = w_thesis - share
        short = w_thesis - width  # how much the discrete region undercuts (5.44)
        width_err = float(np.max(np.abs(width - w_expected)))
        in_bound = bool(np.all(short >= -width_tol) and np.all(short <= dx * x / 2 + width_tol))
        ok_width = in_bound and width_err <= width_tol
        ok_inside = bool(np.all(outside <= TOL))
        ok_lead = bool(leads) and min(leads) > 0
        if failed:
            failures.append(f"{run}: the closed loop went infeasible at t = {d['time'][int(d['failed_step'])]:.2f} s")
        if not ok_width:
            failures.append(f"{run}: region width {width.min():.6e}-{width.max():.6e} m against (5.44) "
                            f"{w_thesis:.6e} m: undercut {short.min():.3e}-{short.max():.3e} m, allowed 0-{dx * x / 2:.3e} "
                            f"(dηδ/2); closed form {w_expected:.6e} m, off by {width_err:.1e} m")
        if not ok_inside:
            failures.append(f"{run}: x_u leaves the region by {outside.max():.2e} m")
        if not ok_lead:
            failures.append(f"{run}: the region does not move ahead of the ZMP constraint")
        lines.append(
            f"{title}: feasible {not failed} with T_p = {m.preview_horizon:g} s (the sufficient (5.48) asks "
            f"{tp_needed[0]:.2f} s on x, {tp_needed[1]:.2f} s on y, for midpoint velocities up to "
            f"{v_max[0]:.2f}, {v_max[1]:.2f} m/s after the initial double support); width along x {width.min() * 1e3:.4f}-{width.max() * 1e3:.4f} mm "
            f"against (5.44) d(1 − e^(−ηT_c)) = {w_thesis * 1e3:.4f} mm: smaller by {short.min() * 1e3:.4f}-{short.max() * 1e3:.4f} mm, "
            f"within 0-dηδ/2 = {dx * x / 2 * 1e3:.4f} mm {'yes' if in_bound else 'NO'}; closed form (5.44) − z_0's share "
            f"{w_expected * 1e3:.4f} mm (largest difference {width_err:.1e} m; feasibility.discrete_width {w_discrete * 1e3:.4f} mm), "
            f"d = {dx * 1e3:.0f} mm; x_u inside the region at all "
            f"{n} steps: {'yes' if ok_inside else 'NO'} (smallest margin x {-outside[:, 0].max() * 1e3:.2f} mm, "
            f"y {-outside[:, 1].max() * 1e3:.2f} mm); when the ZMP constraint starts to slide, the region midpoint is "
            f"already {', '.join(f'{100 * v:.0f}' for v in leads)} % of each step ahead of it")
        data[run] = dict(d, region_lo=lo, region_hi=hi, width_discrete=w_discrete, width_thesis=w_thesis, leads=np.asarray(leads))
        plots.feasibility(d["time"], zlo[:, 0], zhi[:, 0], lo[:, 0], hi[:, 0], xu[:, 0], ax=axes[row, 0],
                          title=f"Fig. 5.7: {title} (T_c {m.control_horizon:g} s, T_p {m.preview_horizon:g} s, "
                                f"anticipative tail); width {w_discrete * 1e3:.2f} mm", legend=(row == 0))
    _common.savez(out / f"{NAME}.npz", data)
    plots.save(fig, out / f"{NAME}.png")
    elapsed = time.perf_counter() - start
    summary = f"Fig. 5.7, {args.dtype}. " + ". ".join(lines) + f". Total {elapsed:.1f} s. Wrote {out}/."
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
