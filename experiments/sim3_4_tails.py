"""Sims 3 and 4 (Sect. 5.6.5, Figs 5.11-5.12): the tail of the stability constraint and recursive feasibility.

Configs: configs/sim3_tails.toml (regular steps) run with the truncated, periodic and anticipative
tails; configs/sim4_tails.toml (two steps forward, two back on the same footprints) run with the
periodic and anticipative tails. T_c 0.8 s, T_p 1.6 s, anticipative residual truncated.

Outcome the thesis reports, checked here (exit 1 otherwise): in Sim 3 the truncated tail goes
infeasible and the periodic (and the anticipative) tail do not; in Sim 4 the periodic tail goes
infeasible and the anticipative one does not. A run "goes infeasible" when its QP fails (the
closed loop flags it and freezes). The failure is confirmed independently with Proposition 4:
``feasibility.region`` (exact for the discrete QP; all footsteps have θ = 0) is evaluated along
the run, and x_u must lie inside the region (to 1e-6 m) at every step before the failure and
outside it at the failing step. The failure time is marked in the figures.

dtype: float64 unless --dtype float32 (the infeasibility certificate of the ADMM solver needs it:
in float32 the same steps end at the iteration cap instead).

Run: ``python experiments/sim3_4_tails.py [--dtype float32] [--out results]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

NAME = "sim3_4_tails"
RUNS = {  # run: (config, tail, the thesis: goes infeasible?)
    "sim3_truncated": ("sim3_tails", "truncated", True),
    "sim3_periodic": ("sim3_tails", "periodic", False),
    "sim3_anticipative": ("sim3_tails", "anticipative", False),
    "sim4_periodic": ("sim4_tails", "periodic", True),
    "sim4_anticipative": ("sim4_tails", "anticipative", False),
}
TITLES = {"sim3": "Sim. 3 (Fig. 5.11), regular steps", "sim4": "Sim. 4 (Fig. 5.12), two forward, two back"}
TOL = 1e-6


def main(argv=None) -> None:
    args = _common.parse_args(__doc__.splitlines()[0], "float64", argv)
    import numpy as np

    from ismpc_jax import plots
    from ismpc_jax.qp import Status

    out = _common.results_dir(args.out, NAME)
    start = time.perf_counter()
    data, cfgs, lines, failures, timing = {}, {}, [], [], {}
    for run, (cfg_name, tail, want_fail) in RUNS.items():
        cfg = _common.load(cfg_name, {"mpc.tail": tail})
        _common.write_config(out / f"config_{run}.toml", cfg)
        if run == "sim3_truncated":
            _common.write_config(out / "config.toml", cfg)
        _, d, tm = _common.run(cfg)
        lo, hi = _common.region_along(cfg, d["zmp"])
        d = dict(d, region_lo=lo, region_hi=hi)
        data[run], cfgs[run], timing[run] = d, cfg, tm
        k = int(d["failed_step"])
        failed = k >= 0
        n = len(d["time"]) if k < 0 else k
        outside = np.maximum(lo - d["unstable"], d["unstable"] - hi)  # > 0: x_u outside the region
        inside_before = bool(np.all(outside[:n] <= TOL))
        text = f"{TITLES[run[:4]].split(',')[0]}, {tail} tail: "
        if failed:
            axis = "xy"[int(np.argmax(outside[k]))]
            text += (f"infeasible at t = {d['time'][k]:.2f} s (status {Status(int(d['status'][k])).name}); Prop. 4: x_u "
                     f"{outside[k].max() * 1e3:.2f} mm outside the region on {axis} at that step, inside before it "
                     f"({'yes' if inside_before else 'NO'}, largest excess {max(outside[:n].max(), 0) * 1e3:.3f} mm)")
            confirmed = inside_before and outside[k].max() > TOL
        else:
            text += (f"feasible for the whole {cfg.simulation.duration:g} s; x_u inside the region throughout "
                     f"({'yes' if inside_before else 'NO'}, margin {-outside.max() * 1e3:.2f} mm); "
                     f"max |x_c − x_z|, |y_c − y_z| = {np.abs(d['com'][:, 0] - d['zmp'][:, 0]).max():.4f}, "
                     f"{np.abs(d['com'][:, 1] - d['zmp'][:, 1]).max():.4f} m")
            confirmed = inside_before
        text += f"; region width along x {np.median(hi[:n, 0] - lo[:n, 0]) * 1e3:.2f} mm"
        lines.append(text)
        if failed != want_fail:
            failures.append(f"{run}: {'went infeasible' if failed else 'stayed feasible'}, the thesis: "
                            f"{'infeasible' if want_fail else 'feasible'}")
        if not confirmed:
            failures.append(f"{run}: Proposition 4 does not confirm the solver's verdict")
    _common.savez(out / f"{NAME}.npz", data)

    for sim in ("sim3", "sim4"):
        runs = [r for r in RUNS if r.startswith(sim)]
        fig = plots.gait_figure([(f"{TITLES[sim].split(',')[0]}: {RUNS[r][1]} tail", data[r]) for r in runs],
                                [cfgs[r] for r in runs])
        plots.save(fig, out / f"{sim}.png")
    all_runs = [(f"{TITLES[r[:4]].split(',')[0]}: {RUNS[r][1]} tail", data[r]) for r in RUNS]
    plots.save(plots.gait_figure(all_runs, [cfgs[r] for r in RUNS]), out / f"{NAME}.png")
    fig, axes = plots.new_figure(len(RUNS), 1, size=(9.0, 2.6 * len(RUNS)))
    for ax, (run, d) in zip(axes[:, 0], data.items()):
        k = int(d["failed_step"])
        n = len(d["time"]) if k < 0 else k + 1
        zlo, zhi = plots.zmp_bounds_xy(d)
        plots.feasibility(d["time"][:n], zlo[:n, 0], zhi[:n, 0], d["region_lo"][:n, 0], d["region_hi"][:n, 0],
                          d["unstable"][:n, 0], ax=ax, title=f"{TITLES[run[:4]].split(',')[0]}, {RUNS[run][1]} tail: "
                                                            "x_u and the feasibility region (Prop. 4)",
                          legend=(run == "sim3_truncated"))
        ax.set_xlim(0.0, cfgs[run].simulation.duration)
        plots.mark_failure(ax, plots.failure_time(d))
    plots.save(fig, out / f"{NAME}_regions.png")
    elapsed = time.perf_counter() - start
    times = ", ".join(f"{r} {t['compile_s']:.1f}+{t['run_s']:.1f} s" for r, t in timing.items())
    summary = (f"Sect. 5.6.5, {args.dtype}, T_c 0.8 s, T_p 1.6 s. " + ". ".join(lines)
               + f". Runtimes (compile+run): {times}; total {elapsed:.1f} s. Wrote {out}/.")
    _common.finish(not failures, summary, failures)


if __name__ == "__main__":
    main()
